/* can_node: one hil node's bus I/O and pacing in C (see the header). */
#define _POSIX_C_SOURCE 200809L

#include "can_node.h"

#include <errno.h>
#include <netinet/in.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>

/* ------------------------------------------------------------------------------------- msgpack (wire) */

/* python-can pack_message: msgpack.packb of an 11-key dict in this order, use_bin_type=True (data as bin),
 * the smallest integer encodings msgpack chooses, the timestamp as float64, channel None. */
typedef struct {
    uint8_t *out;
    int32_t n, capacity;
} Writer;

static void put(Writer *w, const void *bytes, int32_t count)
{
    if (w->n + count > w->capacity) {
        w->n = w->capacity + 1;                  /* marks the overflow */
        return;
    }
    memcpy(w->out + w->n, bytes, (size_t)count);
    w->n += count;
}

static void put_byte(Writer *w, uint8_t b) { put(w, &b, 1); }

static void put_key(Writer *w, const char *key)
{
    int32_t length = (int32_t)strlen(key);       /* every key is shorter than 32: fixstr */
    put_byte(w, (uint8_t)(0xA0 | length));
    put(w, key, length);
}

static void put_big_endian(Writer *w, uint64_t value, int bytes)
{
    uint8_t b[8];
    for (int i = 0; i < bytes; i++)
        b[i] = (uint8_t)(value >> (8 * (bytes - 1 - i)));
    put(w, b, bytes);
}

static void put_uint(Writer *w, uint64_t v)
{
    if (v < 0x80) {
        put_byte(w, (uint8_t)v);
    } else if (v <= 0xFF) {
        put_byte(w, 0xCC);
        put_big_endian(w, v, 1);
    } else if (v <= 0xFFFF) {
        put_byte(w, 0xCD);
        put_big_endian(w, v, 2);
    } else if (v <= 0xFFFFFFFFu) {
        put_byte(w, 0xCE);
        put_big_endian(w, v, 4);
    } else {
        put_byte(w, 0xCF);
        put_big_endian(w, v, 8);
    }
}

static void put_bool(Writer *w, int v) { put_byte(w, v ? 0xC3 : 0xC2); }

int32_t can_wire_pack(const CanWireMessage *m, double timestamp, uint8_t *out, int32_t capacity)
{
    Writer w = {out, 0, capacity};
    uint64_t bits;
    memcpy(&bits, &timestamp, sizeof bits);
    put_byte(&w, 0x80 | 11);
    put_key(&w, "timestamp");
    put_byte(&w, 0xCB);
    put_big_endian(&w, bits, 8);
    put_key(&w, "arbitration_id");
    put_uint(&w, m->frame_id);
    put_key(&w, "is_extended_id");
    put_bool(&w, m->extended);
    put_key(&w, "is_remote_frame");
    put_bool(&w, m->remote);
    put_key(&w, "is_error_frame");
    put_bool(&w, m->error);
    put_key(&w, "channel");
    put_byte(&w, 0xC0);
    put_key(&w, "dlc");
    put_uint(&w, (uint64_t)m->length);           /* python-can: dlc = len(data) */
    put_key(&w, "data");
    put_byte(&w, 0xC4);
    put_byte(&w, (uint8_t)m->length);
    put(&w, m->data, m->length);
    put_key(&w, "is_fd");
    put_bool(&w, m->fd);
    put_key(&w, "bitrate_switch");
    put_bool(&w, m->fd);                         /* bus.Transport.transmit: bitrate_switch = fd */
    put_key(&w, "error_state_indicator");
    put_bool(&w, 0);
    return w.n > capacity ? 0 : w.n;
}

enum { V_NIL, V_BOOL, V_INT, V_FLOAT, V_BIN, V_STR };

typedef struct {
    int type;
    int64_t i;
    const uint8_t *p;
    uint32_t n;
} Value;

typedef struct {
    const uint8_t *in;
    int32_t n, at;
} Reader;

static int take(Reader *r, int32_t count, const uint8_t **p)
{
    if (count < 0 || r->at + count > r->n)
        return -1;
    *p = r->in + r->at;
    r->at += count;
    return 0;
}

static int take_big_endian(Reader *r, int bytes, uint64_t *v)
{
    const uint8_t *p;
    if (take(r, bytes, &p))
        return -1;
    *v = 0;
    for (int i = 0; i < bytes; i++)
        *v = (*v << 8) | p[i];
    return 0;
}

static int read_value(Reader *r, Value *v)
{
    const uint8_t *p;
    uint64_t u;
    if (take(r, 1, &p))
        return -1;
    uint8_t t = p[0];
    v->type = V_INT;
    if (t < 0x80) { v->i = t; return 0; }
    if (t >= 0xE0) { v->i = (int8_t)t; return 0; }
    if ((t & 0xE0) == 0xA0) { v->type = V_STR; v->n = t & 0x1F; return take(r, (int32_t)v->n, &v->p); }
    switch (t) {
    case 0xC0: v->type = V_NIL; return 0;
    case 0xC2: case 0xC3: v->type = V_BOOL; v->i = t == 0xC3; return 0;
    case 0xC4: case 0xC5: case 0xC6: case 0xD9: case 0xDA: case 0xDB: {
        int bytes = (t == 0xC4 || t == 0xD9) ? 1 : (t == 0xC5 || t == 0xDA) ? 2 : 4;
        if (take_big_endian(r, bytes, &u) || u > 0x7FFFFFFF)
            return -1;
        v->type = t <= 0xC6 ? V_BIN : V_STR;
        v->n = (uint32_t)u;
        return take(r, (int32_t)v->n, &v->p);
    }
    case 0xCA: v->type = V_FLOAT; return take(r, 4, &v->p);
    case 0xCB: v->type = V_FLOAT; return take(r, 8, &v->p);
    case 0xCC: case 0xCD: case 0xCE: case 0xCF: {
        int bytes = 1 << (t - 0xCC);
        if (take_big_endian(r, bytes, &u) || u > (uint64_t)INT64_MAX)
            return -1;
        v->i = (int64_t)u;
        return 0;
    }
    case 0xD0: case 0xD1: case 0xD2: case 0xD3: {
        int bytes = 1 << (t - 0xD0);
        if (take_big_endian(r, bytes, &u))
            return -1;
        if (bytes < 8 && (u >> (8 * bytes - 1)) & 1)
            u |= ~(uint64_t)0 << (8 * bytes);            /* sign extension */
        v->i = (int64_t)u;
        return 0;
    }
    default: return -1;                                  /* arrays, maps, ext: not in a CAN message */
    }
}

static int key_is(const Value *key, const char *name)
{
    return key->type == V_STR && key->n == strlen(name) && memcmp(key->p, name, key->n) == 0;
}

static int flag_of(const Value *v, int32_t *out)
{
    if (v->type == V_NIL) { *out = 0; return 0; }
    if (v->type != V_BOOL && v->type != V_INT)
        return -1;
    *out = v->i != 0;
    return 0;
}

int can_wire_unpack(const uint8_t *in, int32_t length, CanWireMessage *m)
{
    Reader r = {in, length, 0};
    const uint8_t *p;
    uint64_t entries;
    if (take(&r, 1, &p))
        return -1;
    if ((p[0] & 0xF0) == 0x80)
        entries = p[0] & 0x0F;
    else if (p[0] == 0xDE && !take_big_endian(&r, 2, &entries))
        ;
    else
        return -1;
    memset(m, 0, sizeof *m);
    int have_id = 0, have_data = 0;
    for (uint64_t e = 0; e < entries; e++) {
        Value key, value;
        if (read_value(&r, &key) || read_value(&r, &value))
            return -1;
        if (key_is(&key, "arbitration_id")) {
            if (value.type != V_INT || value.i < 0 || value.i > 0x1FFFFFFF)
                return -1;
            m->frame_id = (uint32_t)value.i;
            have_id = 1;
        } else if (key_is(&key, "data")) {
            if (value.type == V_NIL) {
                m->length = 0;
            } else {
                if (value.type != V_BIN || value.n > CAN_MAX_BYTES)
                    return -1;
                m->length = (int32_t)value.n;
                memcpy(m->data, value.p, value.n);
            }
            have_data = 1;
        } else if (key_is(&key, "is_extended_id")) {
            if (flag_of(&value, &m->extended)) return -1;
        } else if (key_is(&key, "is_remote_frame")) {
            if (flag_of(&value, &m->remote)) return -1;
        } else if (key_is(&key, "is_error_frame")) {
            if (flag_of(&value, &m->error)) return -1;
        } else if (key_is(&key, "is_fd")) {
            if (flag_of(&value, &m->fd)) return -1;
        }
    }
    if (!have_id || !have_data || r.at != r.n)
        return -1;
    if (!m->fd && m->length > 8)                         /* python-can's check=True refuses it too */
        return -1;
    if (!m->extended && m->frame_id > 0x7FF)
        return -1;
    return 0;
}

/* ------------------------------------------------------------------------------------------- the bus */

static int32_t key_of(const NativeNode *node, uint32_t id, int32_t extended)
{
    for (int32_t k = 0; k < node->n_keys; k++)
        if (node->key_id[k] == id && (node->key_extended[k] != 0) == (extended != 0))
            return k;
    return -1;
}

static void log_frame(NativeNode *node, double now, uint32_t id, int32_t extended, int32_t fd, int32_t is_rx,
                      const uint8_t *data, int32_t length)
{
    if (node->log == NULL)
        return;
    if (node->n_log >= node->log_capacity) {
        node->log_lost++;
        return;
    }
    CanLogEntry *e = &node->log[node->n_log++];
    e->time = now;
    e->frame_id = id;
    e->extended = extended;
    e->fd = fd;
    e->is_rx = is_rx;
    e->length = length;
    memcpy(e->data, data, (size_t)length);
}

static void to_inbox(NativeNode *node, int32_t key, const uint8_t *data, int32_t length, int32_t fd)
{
    if (node->inbox_length[key] >= CAN_NODE_INBOX) {
        node->inbox_lost++;
        return;
    }
    CanFrame *f = &node->inbox[key][node->inbox_length[key]++];
    f->length = length;
    f->fd = fd;
    memcpy(f->data, data, (size_t)length);
}

/* bus.Transport.transmit + NodeTransport._sent: on the wire, logged as Tx, and at once to a route received here */
static void transmit(NativeNode *node, const NativeRoute *r, const uint8_t *data, double now)
{
    if (r->frame_fd && !node->bus_fd) {                  /* python-can refuses FD on a classic bus */
        node->send_errors++;
        return;
    }
    CanWireMessage m;
    memset(&m, 0, sizeof m);
    m.frame_id = r->frame_id;
    m.extended = r->extended;
    m.fd = r->frame_fd;
    m.length = r->length;
    memcpy(m.data, data, (size_t)r->length);
    uint8_t wire[CAN_NODE_WIRE];
    int32_t bytes = can_wire_pack(&m, now, wire, CAN_NODE_WIRE);
    if (node->socket_fd >= 0) {
        ssize_t sent;
        if (node->connected) {
            sent = send(node->socket_fd, wire, (size_t)bytes, MSG_DONTWAIT);
        } else {
            struct sockaddr_in group;
            memset(&group, 0, sizeof group);
            group.sin_family = AF_INET;
            group.sin_port = htons((uint16_t)node->port);
            group.sin_addr.s_addr = node->group_address;
            sent = sendto(node->socket_fd, wire, (size_t)bytes, MSG_DONTWAIT, (const struct sockaddr *)&group,
                          sizeof group);
        }
        if (sent != bytes) {                             /* a full socket buffer loses the frame, counted */
            node->send_errors++;
            return;
        }
    }
    node->sent++;
    log_frame(node, now, r->frame_id, r->extended, r->frame_fd, 0, data, r->length);
    int32_t key = r->node_slot;
    if (key >= 0 && node->key_receives[key]) {
        node->received++;
        to_inbox(node, key, data, r->length, r->frame_fd);
    }
}

/* bus.NodeTransport poll: everything that has arrived, own frames dropped, by key into the inboxes */
static void poll_bus(NativeNode *node, double now)
{
    if (node->socket_fd < 0)
        return;
    uint8_t wire[CAN_NODE_WIRE * 8];
    for (;;) {
        ssize_t got = recv(node->socket_fd, wire, sizeof wire, MSG_DONTWAIT);
        if (got < 0) {
            if (errno == EINTR)
                continue;
            return;                                      /* EAGAIN: drained */
        }
        CanWireMessage m;
        if (can_wire_unpack(wire, (int32_t)got, &m) != 0) {
            node->foreign++;                             /* not a python-can message */
            continue;
        }
        if (m.fd && !node->bus_fd)
            continue;                                    /* python-can drops FD frames on a classic bus */
        int32_t key = key_of(node, m.frame_id, m.extended);
        if (key >= 0 && node->key_own[key])
            continue;                                    /* our own frame, looped back */
        if (m.error || m.remote || key < 0 || !node->key_receives[key]) {
            node->foreign++;
            continue;
        }
        node->received++;
        to_inbox(node, key, m.data, m.length, m.fd);
        log_frame(node, now, m.frame_id, m.extended, m.fd, 1, m.data, m.length);
    }
}

int can_node_route(NativeNode *node, NativeRoute *r, int64_t step, double now, const double *values,
                   double *positions, int *delivered)
{
    int status = CAN_OK;
    *delivered = 0;
    if (r->sends) {
        uint8_t data[CAN_MAX_BYTES];
        if ((status = can_route_send(r, step, now, values)) != CAN_OK)
            return status;
        while (can_route_pop_due(r, now, data))
            transmit(node, r, data, now);
    }
    if (!r->receives)
        return CAN_OK;
    poll_bus(node, now);
    int32_t newest[CAN_MAX_SIGNALS], counts[CAN_MAX_SIGNALS];
    int32_t key = r->node_slot, kept = 0;
    int64_t point = step / r->period_steps;
    for (int32_t i = 0; i < node->inbox_length[key]; i++) {
        const CanFrame *f = &node->inbox[key][i];
        if (can_route_ahead(r, f->data, f->length, f->fd, now, point)) {   /* waits for its point, in order */
            r->early += i >= r->early_kept;
            if (kept != i)
                node->inbox[key][kept] = *f;
            kept++;
            continue;
        }
        if (can_route_judge(r, f->data, f->length, f->fd, now, counts, &status)) {
            memcpy(newest, counts, sizeof(int32_t) * (size_t)r->n_signals);
            *delivered = 1;
        }
        if (status != CAN_OK)
            return status;
    }
    node->inbox_length[key] = r->early_kept = kept;
    can_route_end_point(r, now, *delivered, newest, positions);
    return CAN_OK;
}

/* --------------------------------------------------------------------------------------------- pacing */

static int64_t clock_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000000 + ts.tv_nsec;
}

static void sleep_until(int64_t when_ns)
{
    struct timespec ts;
    ts.tv_sec = (time_t)(when_ns / 1000000000);
    ts.tv_nsec = (long)(when_ns % 1000000000);
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) == EINTR)
        ;
}

/* The deadline from a sleep that ends wake_margin_ns early: a vCPU that is awake when the deadline comes is not
 * woken by the host, whose wake-up latency (100-300 us p99 measured on the development VM) is then avoided.
 * The margin is bounded by the period (config.py), so the node still sleeps every point. */
static void wait_until(const NativeNode *node, int64_t deadline_ns)
{
    if (clock_ns() < deadline_ns - node->wake_margin_ns)
        sleep_until(deadline_ns - node->wake_margin_ns);
    while (node->wake_margin_ns > 0 && clock_ns() < deadline_ns)
        ;
}

static double since_origin(const NativeNode *node, int64_t t_ns) { return (double)(t_ns - node->origin_ns) * 1e-9; }

double can_node_now(const NativeNode *node, int64_t n, double t0, double h)
{
    return node->paced ? since_origin(node, clock_ns()) + node->start_time : t0 + (double)n * h;
}

void can_node_start(NativeNode *node)
{
    if (node->started)
        return;
    node->started = 1;
    if (!node->paced)
        return;
    int64_t first = node->origin_ns + node->phase_ns;
    wait_until(node, first);
    node->wake[0] = since_origin(node, clock_ns());
}

void can_node_end_point(NativeNode *node, int64_t n)
{
    if (!node->paced || n > node->total_steps)
        return;
    int64_t now = clock_ns();
    node->work[n] = since_origin(node, now) - node->wake[n];
    if (n < node->total_steps && now > node->origin_ns + node->phase_ns + (n + 1) * node->step_ns)
        node->misses++;                                  /* the work of point n ended after the next deadline */
}

void can_node_sleep(NativeNode *node, int64_t n)
{
    if (!node->paced || n >= node->total_steps)
        return;
    int64_t deadline = node->origin_ns + node->phase_ns + (n + 1) * node->step_ns;
    wait_until(node, deadline);                          /* sleeps; awake only for the last wake_margin */
    node->wake[n + 1] = since_origin(node, clock_ns());
}
