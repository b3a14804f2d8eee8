/* CAN frame bit length (ISO 11898-1 frame layout) and the bus model of can_bus.h. */
#include "can_bus.h"

#include <math.h>
#include <string.h>

#include "lsbus_ops.h"

#define MAX_RAW_BITS (39 + 64 * 8)                 /* SOF .. end of the data field, extended FD 64 bytes */
#define MAX_STUFFED_BITS (MAX_RAW_BITS + MAX_RAW_BITS / 4 + 32)
#define TAIL_BITS 13u                              /* CRC delimiter, ACK slot, ACK delimiter, EOF 7, IFS 3 */

uint32_t can_crc_bits(const uint8_t *bits, size_t nbits, int width, uint32_t init) {
    uint32_t poly, mask, crc = init;
    size_t i;
    switch (width) {
    case 15: poly = 0x4599u; break;
    case 17: poly = 0x1685Bu; break;
    case 21: poly = 0x102899u; break;
    default: return 0;
    }
    mask = (1u << width) - 1u;
    for (i = 0; i < nbits; i++) {
        uint32_t next = (uint32_t)(bits[i] & 1u) ^ ((crc >> (width - 1)) & 1u);
        crc = (crc << 1) & mask;
        if (next) crc ^= poly;
    }
    return crc;
}

/* CRC-15/CAN eight bits at a time: CRC15_BYTE[b] is the register b << 7 shifted eight times through 0x4599 */
static const uint16_t CRC15_BYTE[256] = {
    0x0000, 0x4599, 0x4EAB, 0x0B32, 0x58CF, 0x1D56, 0x1664, 0x53FD, 0x7407, 0x319E, 0x3AAC, 0x7F35,
    0x2CC8, 0x6951, 0x6263, 0x27FA, 0x2D97, 0x680E, 0x633C, 0x26A5, 0x7558, 0x30C1, 0x3BF3, 0x7E6A,
    0x5990, 0x1C09, 0x173B, 0x52A2, 0x015F, 0x44C6, 0x4FF4, 0x0A6D, 0x5B2E, 0x1EB7, 0x1585, 0x501C,
    0x03E1, 0x4678, 0x4D4A, 0x08D3, 0x2F29, 0x6AB0, 0x6182, 0x241B, 0x77E6, 0x327F, 0x394D, 0x7CD4,
    0x76B9, 0x3320, 0x3812, 0x7D8B, 0x2E76, 0x6BEF, 0x60DD, 0x2544, 0x02BE, 0x4727, 0x4C15, 0x098C,
    0x5A71, 0x1FE8, 0x14DA, 0x5143, 0x73C5, 0x365C, 0x3D6E, 0x78F7, 0x2B0A, 0x6E93, 0x65A1, 0x2038,
    0x07C2, 0x425B, 0x4969, 0x0CF0, 0x5F0D, 0x1A94, 0x11A6, 0x543F, 0x5E52, 0x1BCB, 0x10F9, 0x5560,
    0x069D, 0x4304, 0x4836, 0x0DAF, 0x2A55, 0x6FCC, 0x64FE, 0x2167, 0x729A, 0x3703, 0x3C31, 0x79A8,
    0x28EB, 0x6D72, 0x6640, 0x23D9, 0x7024, 0x35BD, 0x3E8F, 0x7B16, 0x5CEC, 0x1975, 0x1247, 0x57DE,
    0x0423, 0x41BA, 0x4A88, 0x0F11, 0x057C, 0x40E5, 0x4BD7, 0x0E4E, 0x5DB3, 0x182A, 0x1318, 0x5681,
    0x717B, 0x34E2, 0x3FD0, 0x7A49, 0x29B4, 0x6C2D, 0x671F, 0x2286, 0x2213, 0x678A, 0x6CB8, 0x2921,
    0x7ADC, 0x3F45, 0x3477, 0x71EE, 0x5614, 0x138D, 0x18BF, 0x5D26, 0x0EDB, 0x4B42, 0x4070, 0x05E9,
    0x0F84, 0x4A1D, 0x412F, 0x04B6, 0x574B, 0x12D2, 0x19E0, 0x5C79, 0x7B83, 0x3E1A, 0x3528, 0x70B1,
    0x234C, 0x66D5, 0x6DE7, 0x287E, 0x793D, 0x3CA4, 0x3796, 0x720F, 0x21F2, 0x646B, 0x6F59, 0x2AC0,
    0x0D3A, 0x48A3, 0x4391, 0x0608, 0x55F5, 0x106C, 0x1B5E, 0x5EC7, 0x54AA, 0x1133, 0x1A01, 0x5F98,
    0x0C65, 0x49FC, 0x42CE, 0x0757, 0x20AD, 0x6534, 0x6E06, 0x2B9F, 0x7862, 0x3DFB, 0x36C9, 0x7350,
    0x51D6, 0x144F, 0x1F7D, 0x5AE4, 0x0919, 0x4C80, 0x47B2, 0x022B, 0x25D1, 0x6048, 0x6B7A, 0x2EE3,
    0x7D1E, 0x3887, 0x33B5, 0x762C, 0x7C41, 0x39D8, 0x32EA, 0x7773, 0x248E, 0x6117, 0x6A25, 0x2FBC,
    0x0846, 0x4DDF, 0x46ED, 0x0374, 0x5089, 0x1510, 0x1E22, 0x5BBB, 0x0AF8, 0x4F61, 0x4453, 0x01CA,
    0x5237, 0x17AE, 0x1C9C, 0x5905, 0x7EFF, 0x3B66, 0x3054, 0x75CD, 0x2630, 0x63A9, 0x689B, 0x2D02,
    0x276F, 0x62F6, 0x69C4, 0x2C5D, 0x7FA0, 0x3A39, 0x310B, 0x7492, 0x5368, 0x16F1, 0x1DC3, 0x585A,
    0x0BA7, 0x4E3E, 0x450C, 0x0095};

static uint32_t put_bits(uint8_t *raw, uint32_t n, uint32_t value, int count) {
    int k;
    for (k = count - 1; k >= 0; k--) raw[n++] = (uint8_t)((value >> k) & 1u);
    return n;
}

static uint32_t fd_dlc(uint32_t length) {
    static const uint16_t codes[16] = {0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64};
    uint32_t c;
    for (c = 0; c < 16; c++) if (codes[c] == length) return c;
    return 16;
}

/* Whether f is a frame of the model (identifier range, lengths, FD flags). */
static int frame_valid(const can_frame *f) {
    if (f->ide > 1 || f->id > (f->ide ? 0x1FFFFFFFu : 0x7FFu)) return 0;
    return f->fd ? !f->rtr && lsbus_is_fd_length(f->length) : f->length <= 8 && !f->brs && !f->esi;
}

int can_frame_bit_length(const can_frame *f, can_frame_bits *out) {
    uint8_t raw[MAX_RAW_BITS + 21], st[MAX_STUFFED_BITS];
    uint32_t n = 0, data_from, m = 0, stuff = 0, stuff_data = 0, i, run = 0, nominal, data_bits, dlc;
    uint8_t last = 2;
    if (!f || !out) return CAN_BUS_E_FRAME;
    memset(out, 0, sizeof *out);
    if (!frame_valid(f)) return CAN_BUS_E_FRAME;
    dlc = f->fd ? fd_dlc(f->length) : f->length;
    /* the unstuffed bits, SOF to the end of the data field (ISO 11898-1 frame formats CBFF/CEFF/FBFF/FEFF) */
    raw[n++] = 0;                                             /* SOF */
    if (f->ide) {
        n = put_bits(raw, n, f->id >> 18, 11);                /* base identifier */
        raw[n++] = 1; raw[n++] = 1;                           /* SRR, IDE */
        n = put_bits(raw, n, f->id & 0x3FFFFu, 18);           /* identifier extension */
    } else {
        n = put_bits(raw, n, f->id, 11);
    }
    if (f->fd) {
        raw[n++] = 0;                                         /* RRS */
        if (!f->ide) raw[n++] = 0;                            /* IDE */
        raw[n++] = 1; raw[n++] = 0;                           /* FDF, res */
        raw[n++] = f->brs ? 1 : 0;                            /* BRS: its sample point switches the rate */
        data_from = n;                                        /* ESI: first bit of the data phase */
        raw[n++] = f->esi ? 1 : 0;
    } else {
        raw[n++] = f->rtr ? 1 : 0;                            /* RTR */
        if (f->ide) raw[n++] = 0;                             /* r1 */
        else raw[n++] = 0;                                    /* IDE */
        raw[n++] = 0;                                         /* r0 (classic) */
        data_from = 0xFFFFFFFFu;
    }
    n = put_bits(raw, n, dlc, 4);
    if (!f->fd) {                                             /* CRC-15 over SOF .. data, unstuffed: */
        out->crc = can_crc_bits(raw, n, 15, 0);               /* the bits to DLC one by one, the data bytes */
        if (!f->rtr)
            for (i = 0; i < f->length; i++)
                out->crc = ((out->crc << 8) & 0x7FFFu) ^ CRC15_BYTE[((out->crc >> 7) ^ f->data[i]) & 0xFFu];
    }
    if (!f->rtr)
        for (i = 0; i < f->length; i++) n = put_bits(raw, n, f->data[i], 8);
    if (!f->fd) n = put_bits(raw, n, out->crc, 15);
    /* dynamic stuffing: after five equal bits a complement bit (classic: through the CRC sequence) */
    for (i = 0; i < n; i++) {
        if (run == 5) {
            uint8_t s = (uint8_t)!last;
            st[m++] = s; stuff++;
            if (f->fd && f->brs && i >= data_from) stuff_data++;
            last = s; run = 1;
        }
        st[m++] = raw[i];
        run = raw[i] == last ? run + 1 : 1;                   /* (no branch on the data) */
        last = raw[i];
    }
    if (!f->fd) {
        if (run == 5) { stuff++; m++; }                       /* a stuff bit after the last CRC bit */
        out->total = m + TAIL_BITS;
        out->nominal = out->total;
        out->data = 0;
        out->stuff = stuff;
        return 0;
    }
    {   /* FD: stuff count (Gray code of the dynamic stuff bits mod 8, even parity), CRC-17/21 over the
           stuffed bits and the stuff count, fixed stuff bits before the stuff count and after every 4 bits */
        static const uint8_t gray[8] = {0, 1, 3, 2, 6, 7, 5, 4};
        uint32_t g = gray[stuff % 8u], parity = ((g >> 2) ^ (g >> 1) ^ g) & 1u;
        int width = f->length > 16 ? 21 : 17;
        uint32_t fixed = width == 21 ? 7u : 6u;
        uint32_t stuffed_arbitration = 0;
        m = put_bits(st, m, (g << 1) | parity, 4);
        out->crc = can_crc_bits(st, m, width, 1u << (width - 1));
        /* the bits up to BRS, with their stuff bits */
        stuffed_arbitration = data_from + (stuff - stuff_data);
        if (!f->brs) stuffed_arbitration = m;                 /* no switch: everything at the nominal rate */
        data_bits = m - stuffed_arbitration + fixed + (uint32_t)width;
        nominal = stuffed_arbitration + TAIL_BITS;
        if (!f->brs) { nominal += data_bits; data_bits = 0; }
        out->nominal = nominal;
        out->data = data_bits;
        out->total = nominal + data_bits;
        out->stuff = stuff + fixed;
    }
    return 0;
}

double can_frame_duration(const can_frame_bits *bits, uint32_t baud_rate, uint32_t data_baud_rate) {
    if (!bits || baud_rate == 0) return 0.0;
    if (data_baud_rate == 0) data_baud_rate = baud_rate;
    return (double)bits->nominal / (double)baud_rate + (double)bits->data / (double)data_baud_rate;
}

/* ---- the bus ---- */

double can_bus_draw(uint64_t *state) {   /* splitmix64 */
    uint64_t z = (*state += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    z ^= z >> 31;
    return (double)(z >> 11) * (1.0 / 9007199254740992.0);
}

size_t can_bus_sizeof(void) { return sizeof(can_bus); }
size_t can_bus_event_sizeof(void) { return sizeof(can_bus_event); }
size_t can_frame_sizeof(void) { return sizeof(can_frame); }

int can_frame_from_op(const lsbus_op *op, can_frame *f) {
    if (!op || !f) return LSBUS_E_ARGUMENT;
    if ((op->op != LSBUS_OP_CAN_TRANSMIT && op->op != LSBUS_OP_CAN_FD_TRANSMIT) || op->data_length > 64)
        return CAN_BUS_E_FRAME;
    memset(f, 0, sizeof *f);
    f->id = op->id;
    f->ide = op->ide;
    f->rtr = op->rtr;
    f->fd = op->op == LSBUS_OP_CAN_FD_TRANSMIT;
    f->brs = op->brs;
    f->esi = op->esi;
    f->length = op->data_length;
    memcpy(f->data, op->data, op->data_length);
    return 0;
}

void can_frame_to_op(const can_frame *f, lsbus_op *op) {
    op->op = f->fd ? LSBUS_OP_CAN_FD_TRANSMIT : LSBUS_OP_CAN_TRANSMIT;
    op->id = f->id;
    op->ide = f->ide;
    op->rtr = f->rtr;
    op->brs = f->brs;
    op->esi = f->esi;
    op->data_length = f->length;
    op->data = f->data;
}

int can_bus_init(can_bus *bus, int32_t nodes, uint32_t baud_rate, uint32_t data_baud_rate,
                 double error_probability, uint64_t seed) {
    int k;
    if (!bus) return LSBUS_E_ARGUMENT;
    if (nodes < 1 || nodes > CAN_BUS_MAX_NODES) return CAN_BUS_E_NODE;
    if (!(error_probability >= 0.0 && error_probability <= 1.0)) return LSBUS_E_BAD_VALUE;
    memset(bus, 0, sizeof *bus);
    bus->nodes = nodes;
    bus->baud_rate = baud_rate;
    bus->data_baud_rate = data_baud_rate;
    bus->error_probability = error_probability;
    bus->max_attempts = CAN_BUS_DEFAULT_MAX_ATTEMPTS;
    bus->rng = seed;
    for (k = 0; k < CAN_BUS_MAX_NODES; k++) {
        bus->arbitration_lost_behavior[k] = LSBUS_BUFFER_AND_RETRANSMIT;
        bus->status[k] = LSBUS_ERROR_ACTIVE;
    }
    return 0;
}

int can_bus_submit(can_bus *bus, double t, int32_t node, const can_frame *frame) {
    can_bus_pending *p;
    if (!bus || !frame) return LSBUS_E_ARGUMENT;
    if (node < 0 || node >= bus->nodes) return CAN_BUS_E_NODE;
    if (!isfinite(t) || t < bus->now) return CAN_BUS_E_TIME;
    if (bus->status[node] == LSBUS_BUS_OFF) return CAN_BUS_E_BUS_OFF;
    if (!frame_valid(frame)) return CAN_BUS_E_FRAME;    /* (its bit length: at its arbitration) */
    if (bus->waiting >= CAN_BUS_QUEUE_CAPACITY) return CAN_BUS_E_QUEUE_FULL;
    p = &bus->queue[bus->waiting++];
    p->frame = *frame;
    p->queued = t;
    p->order = bus->submitted++;
    p->attempt = 1;
    p->node = node;
    return 0;
}

int can_bus_set_arbitration_lost_behavior(can_bus *bus, int32_t node, uint8_t behavior) {
    if (!bus) return LSBUS_E_ARGUMENT;
    if (node < 0 || node >= bus->nodes) return CAN_BUS_E_NODE;
    if (behavior != LSBUS_BUFFER_AND_RETRANSMIT && behavior != LSBUS_DISCARD_AND_NOTIFY) return LSBUS_E_BAD_VALUE;
    bus->arbitration_lost_behavior[node] = behavior;
    return 0;
}

int can_bus_set_status(can_bus *bus, int32_t node, uint8_t status) {
    if (!bus) return LSBUS_E_ARGUMENT;
    if (node < 0 || node >= bus->nodes) return CAN_BUS_E_NODE;
    if (status < LSBUS_ERROR_ACTIVE || status > LSBUS_BUS_OFF) return LSBUS_E_BAD_VALUE;
    bus->status[node] = status;
    return 0;
}

/* The arbitration field as it goes on the wire, as one number: lower wins (dominant 0). */
static uint64_t arbitration_key(const can_bus *bus, const can_bus_pending *p) {
    const can_frame *f = &p->frame;
    uint64_t key;
    if (f->ide)
        key = ((uint64_t)(f->id >> 18) << 21) | (1u << 20) | (1u << 19) | ((uint64_t)(f->id & 0x3FFFFu) << 1) |
              (f->fd ? 0u : f->rtr);                           /* base, SRR, IDE, extension, RTR/RRS */
    else
        key = ((uint64_t)f->id << 21) | ((uint64_t)(f->fd ? 0u : f->rtr) << 20);   /* base, RTR/RRS, IDE 0 */
    /* an ERROR_PASSIVE node waits (suspend transmission): active nodes first */
    if (bus->status[p->node] == LSBUS_ERROR_PASSIVE) key |= (uint64_t)1 << 40;
    return key;
}

static int precedes(const can_bus *bus, const can_bus_pending *a, const can_bus_pending *b) {
    uint64_t ka = arbitration_key(bus, a), kb = arbitration_key(bus, b);
    if (ka != kb) return ka < kb;
    return a->order < b->order;
}

static void remove_at(can_bus *bus, uint32_t i) {
    memmove(&bus->queue[i], &bus->queue[i + 1], (bus->waiting - i - 1) * sizeof bus->queue[0]);
    bus->waiting--;
}

double can_bus_next_event_time(const can_bus *bus) {
    double first = INFINITY;
    uint32_t i;
    if (!bus) return -1.0;
    if (bus->busy) return bus->current_end;
    if (!bus->waiting) return -1.0;
    for (i = 0; i < bus->waiting; i++) if (bus->queue[i].queued < first) first = bus->queue[i].queued;
    return first > bus->free_at ? first : bus->free_at;
}

static void emit(can_bus_event *ev, int kind, const can_bus *bus, const can_bus_pending *p, double start,
                 double time, uint8_t code) {
    memset(ev, 0, sizeof *ev);
    ev->kind = kind;
    ev->node = p->node;
    ev->error_code = code;
    ev->attempt = p->attempt;
    ev->start = start;
    ev->time = time;
    ev->frame = p->frame;
    (void)bus;
}

int can_bus_advance(can_bus *bus, double t, can_bus_event *events, int capacity) {
    int n = 0;
    if (!bus || (capacity > 0 && !events) || capacity < 0) return LSBUS_E_ARGUMENT;
    if (!isfinite(t) || t < bus->now) return CAN_BUS_E_TIME;
    for (;;) {
        if (bus->busy) {
            can_bus_pending *p = &bus->current;
            int receivers = 0, k, failed;
            uint8_t code = LSBUS_BIT_ERROR;
            if (bus->current_end > t) break;
            for (k = 0; k < bus->nodes; k++)
                if (k != p->node && bus->status[k] != LSBUS_BUS_OFF) receivers++;
            failed = bus->current_error || receivers == 0;
            if (!bus->current_error && receivers == 0) code = LSBUS_ACK_ERROR;   /* nobody acknowledges */
            if (n + (failed && p->attempt >= bus->max_attempts ? 2 : 1) > capacity) break;
            bus->now = bus->current_end;
            bus->busy_time += bus->current_end - bus->current_start;
            bus->bits += bus->current_bits;
            bus->free_at = bus->current_end;
            bus->busy = 0;
            if (!failed) {
                emit(&events[n++], CAN_EV_DELIVERED, bus, p, bus->current_start, bus->current_end, 0);
                bus->delivered++;
                continue;
            }
            emit(&events[n++], CAN_EV_BUS_ERROR, bus, p, bus->current_start, bus->current_end, code);
            bus->bus_errors++;
            if (p->attempt >= bus->max_attempts) {
                emit(&events[n++], CAN_EV_DROPPED, bus, p, bus->current_start, bus->current_end, code);
                bus->dropped++;
            } else if (bus->waiting < CAN_BUS_QUEUE_CAPACITY) {    /* retransmission: back to arbitration */
                can_bus_pending *q = &bus->queue[bus->waiting++];
                *q = *p;
                q->attempt++;
                q->queued = bus->current_end;
            } else {
                bus->dropped++;                                      /* cannot happen: its slot was freed */
            }
            continue;
        }
        if (!bus->waiting) break;
        {
            double start = can_bus_next_event_time(bus);
            uint32_t i, winner = 0, losers = 0;
            int found = 0;
            can_frame_bits bits;
            if (start > t) break;
            for (i = 0; i < bus->waiting; i++) {
                if (bus->queue[i].queued > start) continue;
                if (!found || precedes(bus, &bus->queue[i], &bus->queue[winner])) winner = i;
                found = 1;
            }
            for (i = 0; i < bus->waiting; i++)
                if (i != winner && bus->queue[i].queued <= start &&
                    bus->arbitration_lost_behavior[bus->queue[i].node] == LSBUS_DISCARD_AND_NOTIFY)
                    losers++;
            if (n + (int)losers > capacity) break;
            bus->now = start;
            bus->current = bus->queue[winner];
            for (i = 0; i < bus->waiting; i++)                      /* losers that asked to be told */
                if (i != winner && bus->queue[i].queued <= start &&
                    bus->arbitration_lost_behavior[bus->queue[i].node] == LSBUS_DISCARD_AND_NOTIFY)
                    emit(&events[n++], CAN_EV_ARBITRATION_LOST, bus, &bus->queue[i], start, start, 0);
            for (i = bus->waiting; i-- > 0;) {
                if (i == winner || bus->queue[i].queued > start ||
                    bus->arbitration_lost_behavior[bus->queue[i].node] != LSBUS_DISCARD_AND_NOTIFY)
                    continue;
                bus->arbitration_lost++;
                if (i < winner) winner--;
                remove_at(bus, i);
            }
            remove_at(bus, winner);
            can_frame_bit_length(&bus->current.frame, &bits);
            bus->current_start = start;
            bus->current_end = start + can_frame_duration(&bits, bus->baud_rate, bus->data_baud_rate);
            bus->current_bits = bits.total;
            bus->current_error = can_bus_draw(&bus->rng) < bus->error_probability;
            bus->busy = 1;
        }
    }
    bus->now = t > bus->now ? t : bus->now;
    return n;
}

double can_bus_load(const can_bus *bus, double t) {
    if (!bus || !(t > 0.0)) return 0.0;
    return bus->busy_time / t;
}
