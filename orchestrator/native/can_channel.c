/* can_channel: a CAN route in C, step for step what orchestrator/can/route.py + faults.py do (see the header).
 *
 * Sets of sample indices (seen, gaps) are rings indexed by n mod 256: every index the receiver asks about lies
 * in the counter window (newest - 256, newest], and an older index with the same residue is outside it, so
 * "slot holds n" answers exactly what the Python sets answer. */
#include "can_channel.h"

#include <math.h>
#include <string.h>

#define TIME_EPS 1e-9
#define NO_SAMPLE INT64_MIN

uint8_t can_crc8(const uint8_t *data, int32_t length)
{
    uint8_t crc = 0xFF;
    for (int32_t i = 0; i < length; i++) {
        crc ^= data[i];
        for (int b = 0; b < 8; b++)
            crc = (uint8_t)((crc & 0x80) ? ((crc << 1) ^ 0x1D) : (crc << 1));
    }
    return (uint8_t)(crc ^ 0xFF);
}

void can_route_reset(NativeRoute *r)
{
    r->next_draw = 0;
    r->queue_length = 0;
    r->held = 0;
    r->order = 0;
    r->last_n = -1;
    r->last_delivered = -1;
    r->last_fresh = r->start_time;
    r->fault_time = 0.0;
    r->prev_now = 0.0;
    r->fault = r->valid_run = r->has_prev = r->has_last_counts = 0;
    r->early = 0;
    r->early_kept = 0;
    for (int i = 0; i < CAN_SEQ_MODULO; i++)
        r->seen[i] = r->gaps[i] = NO_SAMPLE;
    r->n_ages = 0;
    memset(r->sender, 0, sizeof r->sender);
    memset(r->receiver, 0, sizeof r->receiver);
    r->bus_frames = 0;
}

/* ------------------------------------------------------------------------------------------------ frames */

static int64_t count_max(const NativeRoute *r) { return ((int64_t)1 << (r->count_bits - 1)) - 1; }

/* dbc.py layout: little-endian two's complement counts, Seq at L-2, CRC over 0..L-2 at L-1. */
static void encode(const NativeRoute *r, const int64_t *counts, int64_t seq, uint8_t *data)
{
    int32_t bytes = r->count_bits / 8;
    memset(data, 0, (size_t)r->length);
    for (int32_t j = 0; j < r->n_signals; j++) {
        uint64_t raw = (uint64_t)counts[j];
        for (int32_t b = 0; b < bytes; b++)
            data[j * bytes + b] = (uint8_t)(raw >> (8 * b));
    }
    data[r->length - 2] = (uint8_t)(seq & 0xFF);
    data[r->length - 1] = can_crc8(data, r->length - 1);
}

/* 0: valid (counts, seq filled); else the receiver counter that refuses it */
static int decode(const NativeRoute *r, const uint8_t *data, int32_t *counts, int64_t *seq)
{
    if (can_crc8(data, r->length - 1) != data[r->length - 1])
        return RX_CRC_ERRORS;
    int32_t bytes = r->count_bits / 8;
    int64_t sentinel = -((int64_t)1 << (r->count_bits - 1));
    int saturated = 0;
    for (int32_t j = 0; j < r->n_signals; j++) {
        uint64_t raw = 0;
        for (int32_t b = 0; b < bytes; b++)
            raw |= (uint64_t)data[j * bytes + b] << (8 * b);
        int64_t value = (int64_t)raw;
        if (r->count_bits < 64 && (raw >> (r->count_bits - 1)) & 1)
            value = (int64_t)(raw | (~(uint64_t)0 << r->count_bits));   /* sign extension */
        if (value == sentinel)
            saturated = 1;
        counts[j] = (int32_t)value;
    }
    *seq = data[r->length - 2];
    return saturated ? RX_SATURATED : 0;
}

/* ---------------------------------------------------------------------------------------- fault injection */

static int push(NativeRoute *r, double due, const uint8_t *data)
{
    if (r->queue_length >= r->queue_capacity)
        return CAN_QUEUE_FULL;
    CanQueued *q = &r->queue[r->queue_length++];
    q->due = due;
    q->order = r->order++;
    memcpy(q->data, data, (size_t)r->length);
    return CAN_OK;
}

/* faults.FaultInjector.submit with the next row of draws */
static int submit(NativeRoute *r, const uint8_t *frame, double now)
{
    if (r->next_draw >= r->n_draws)
        return CAN_NO_DRAWS;
    const double *u = r->draws + CAN_DRAWS * r->next_draw++;
    r->sender[TX_SUBMITTED]++;
    for (int32_t w = 0; w < r->n_silent; w++) {
        if (r->silent[2 * w] <= now && now < r->silent[2 * w + 1]) {
            r->sender[TX_SILENCED]++;
            return CAN_OK;
        }
    }
    if (u[0] < r->drop) {
        r->sender[TX_DROPPED]++;
        return CAN_OK;
    }
    uint8_t data[CAN_MAX_BYTES];
    memcpy(data, frame, (size_t)r->length);
    if (u[3] < r->corrupt) {
        int64_t bits = 8 * (int64_t)r->length;
        int64_t bit = (int64_t)(u[5] * 8 * (double)r->length);
        if (bit > bits - 1)
            bit = bits - 1;
        data[bit / 8] ^= (uint8_t)(1u << (bit % 8));
        r->sender[TX_CORRUPTED]++;
    }
    double due = now + r->latency + u[4] * r->jitter;
    int copies = u[1] < r->duplicate ? 2 : 1;
    r->sender[TX_DUPLICATED] += copies - 1;
    int status;
    if (r->held) {
        for (int c = 0; c < copies; c++)
            if ((status = push(r, due, data)) != CAN_OK)
                return status;
        status = push(r, due > r->held_frame.due ? due : r->held_frame.due, r->held_frame.data);
        r->held = 0;
        return status;
    }
    if (u[2] < r->reorder) {
        r->sender[TX_REORDERED]++;
        r->held = 1;
        r->held_frame.due = due;
        memcpy(r->held_frame.data, data, (size_t)r->length);
        copies--;
    }
    for (int c = 0; c < copies; c++)
        if ((status = push(r, due, data)) != CAN_OK)
            return status;
    return CAN_OK;
}

/* index of the queued frame first in (due, order), or -1 if none is due at `now` */
static int32_t next_due(const NativeRoute *r, double now)
{
    int32_t best = -1;
    for (int32_t i = 0; i < r->queue_length; i++) {
        const CanQueued *q = &r->queue[i];
        if (best < 0 || q->due < r->queue[best].due || (q->due == r->queue[best].due && q->order < r->queue[best].order))
            best = i;
    }
    return (best >= 0 && r->queue[best].due <= now + TIME_EPS) ? best : -1;
}

/* --------------------------------------------------------------------------------------------- receiving */

static int64_t unwrap(const NativeRoute *r, int64_t seq, double now)
{
    int64_t newest = (int64_t)floor((now - r->start_time) / r->period + 1e-6) + r->slack_periods;
    int64_t back = (newest - seq) % CAN_SEQ_MODULO;
    if (back < 0)
        back += CAN_SEQ_MODULO;
    return newest - back;
}

static int seen(const NativeRoute *r, int64_t n) { return r->seen[n & (CAN_SEQ_MODULO - 1)] == n; }
static void mark_seen(NativeRoute *r, int64_t n) { r->seen[n & (CAN_SEQ_MODULO - 1)] = n; }

static int implausible(const NativeRoute *r, const int32_t *counts, int64_t n)
{
    if (r->n_rates == 0 || !r->has_last_counts)
        return 0;
    double periods = (double)(n - r->last_delivered);
    for (int32_t j = 0; j < r->n_signals; j++) {
        double change = fabs((double)counts[j] - (double)r->last_counts[j]);
        if (change > r->count_rates[j] * periods + 1)
            return 1;
    }
    return 0;
}

/* RouteReceiver._ahead */
int can_route_ahead(const NativeRoute *r, const uint8_t *data, int32_t length, int32_t fd, double now, int64_t point)
{
    int32_t counts[CAN_MAX_SIGNALS];
    int64_t seq;
    if ((fd != 0) != (r->frame_fd != 0) || length != r->length || decode(r, data, counts, &seq))
        return 0;
    return unwrap(r, seq, now) > point;
}

/* RouteReceiver._judge: 1 if delivered (counts filled) */
int can_route_judge(NativeRoute *r, const uint8_t *data, int32_t length, int32_t fd, double now, int32_t *counts,
                    int *error)
{
    int64_t *c = r->receiver;
    int64_t seq;
    c[RX_RECEIVED]++;
    if ((fd != 0) != (r->frame_fd != 0)) {                 /* a CAN FD frame on a classic route or the reverse */
        c[RX_FORMAT_ERRORS]++;
        r->valid_run = 0;
        return 0;
    }
    if (length != r->length) {
        c[RX_LENGTH_ERRORS]++;
        r->valid_run = 0;
        return 0;
    }
    int refused = decode(r, data, counts, &seq);
    if (refused) {
        c[refused]++;
        r->valid_run = 0;
        return 0;
    }
    int64_t n = unwrap(r, seq, now);
    if (seen(r, n)) {
        c[RX_DUPLICATES]++;
        return 0;
    }
    if (n < r->last_n) {
        c[RX_OUT_OF_ORDER]++;
        mark_seen(r, n);
        if (r->gaps[n & (CAN_SEQ_MODULO - 1)] == n) {
            r->gaps[n & (CAN_SEQ_MODULO - 1)] = NO_SAMPLE;
            c[RX_MISSING]--;
        }
        return 0;
    }
    if (implausible(r, counts, n)) {
        c[RX_IMPLAUSIBLE]++;
        r->valid_run = 0;
        return 0;
    }
    int64_t gap = n - r->last_n - 1;
    if (gap > 0) {
        c[RX_MISSING] += gap;
        int64_t first = r->last_n + 1 > n - CAN_SEQ_MODULO ? r->last_n + 1 : n - CAN_SEQ_MODULO;
        for (int64_t g = first; g < n; g++)
            r->gaps[g & (CAN_SEQ_MODULO - 1)] = g;
    }
    r->last_n = n;
    mark_seen(r, n);
    double sample_time = r->start_time + (double)n * r->period;
    double age = now - (sample_time + r->sender_phase);
    if (age > r->max_age + TIME_EPS) {
        c[RX_LATE]++;
        r->valid_run = 0;
        return 0;
    }
    if (r->n_ages >= r->ages_capacity) {
        *error = CAN_AGES_FULL;
        return 0;
    }
    c[RX_DELIVERED]++;
    r->valid_run++;
    memcpy(r->last_counts, counts, sizeof(int32_t) * (size_t)r->n_signals);
    r->has_last_counts = 1;
    r->last_delivered = n;
    r->last_fresh = sample_time;
    r->ages[r->n_ages++] = age;
    return 1;
}

/* ------------------------------------------------------------------------------------------ one point */

static int sample(NativeRoute *r, int64_t step, double now, const double *values)
{
    int64_t n = step / r->period_steps;
    int64_t counts[CAN_MAX_SIGNALS];
    int64_t limit = count_max(r);
    int64_t saturated = 0;
    for (int32_t j = 0; j < r->n_signals; j++) {
        double x = r->encoding_fixed ? values[j] / r->scales[j] : values[j];
        if (!isfinite(x))
            return CAN_NOT_FINITE;
        double rounded = nearbyint(x);                     /* Python round(): half to even */
        if (!r->encoding_fixed && rounded != values[j])
            r->sender[TX_NON_INTEGER]++;
        if (rounded > (double)limit || rounded < -(double)limit) {
            counts[j] = -((int64_t)1 << (r->count_bits - 1));   /* the sentinel */
            saturated++;
        } else {
            counts[j] = (int64_t)rounded;
        }
    }
    uint8_t data[CAN_MAX_BYTES];
    encode(r, counts, n % CAN_SEQ_MODULO, data);
    r->sender[TX_SAMPLES]++;
    r->sender[TX_SATURATED] += saturated;
    return submit(r, data, now);
}

int can_route_send(NativeRoute *r, int64_t step, double now, const double *values)
{
    return step % r->period_steps == 0 ? sample(r, step, now, values) : CAN_OK;
}

int can_route_pop_due(NativeRoute *r, double now, uint8_t *data)
{
    int32_t i = next_due(r, now);
    if (i < 0)
        return 0;
    memcpy(data, r->queue[i].data, (size_t)r->length);
    r->queue[i] = r->queue[--r->queue_length];
    return 1;
}

void can_route_end_point(NativeRoute *r, double now, int delivered, const int32_t *newest, double *positions)
{
    if (r->fault && r->has_prev)
        r->fault_time += now - r->prev_now;
    r->prev_now = now;
    r->has_prev = 1;
    int stale = now - r->last_fresh > r->timeout + TIME_EPS;
    if (r->fault) {
        if (!stale && r->valid_run >= r->recovery_frames)
            r->fault = 0;
    } else if (stale) {
        r->fault = 1;
        r->valid_run = 0;
        r->receiver[RX_TIMEOUTS]++;
    }
    if (delivered)
        for (int32_t j = 0; j < r->n_signals; j++)
            positions[j] = (double)newest[j] * r->scales[j];
}

int can_route_transfer(NativeRoute *r, int64_t step, double now, const double *values, double *positions,
                       int *delivered)
{
    int status;
    *delivered = 0;
    if ((status = can_route_send(r, step, now, values)) != CAN_OK)
        return status;
    int32_t newest[CAN_MAX_SIGNALS], counts[CAN_MAX_SIGNALS];
    uint8_t data[CAN_MAX_BYTES];
    while (can_route_pop_due(r, now, data)) {              /* released frames, straight to the receiver */
        r->bus_frames++;
        if (can_route_judge(r, data, r->length, r->frame_fd, now, counts, &status)) {
            memcpy(newest, counts, sizeof(int32_t) * (size_t)r->n_signals);
            *delivered = 1;
        }
        if (status != CAN_OK)
            return status;
    }
    can_route_end_point(r, now, *delivered, newest, positions);
    return CAN_OK;
}
