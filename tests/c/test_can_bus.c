/* CAN timing model (src_c/lsbus/can_bus.c): frame bit lengths against frames worked out by hand from the
 * ISO 11898-1 frame layout and against the published bounds, CRC check values of the CRC catalogue,
 * arbitration order, confirmation/delivery, seeded error injection, bus load. */
#include <string.h>

#include "lsbus/can_bus.h"
#include "lsbus/lsbus_ops.h"
#include "unit.h"

static can_frame frame(uint32_t id, int ide, int fd, int brs, uint16_t length, uint8_t fill) {
    can_frame f;
    memset(&f, 0, sizeof f);
    f.id = id; f.ide = (uint8_t)ide; f.fd = (uint8_t)fd; f.brs = (uint8_t)brs; f.length = length;
    memset(f.data, fill, length);
    return f;
}

/* Independent classic-frame reference: the fields as a list of bits, the CRC by polynomial long division of
 * M(x) * x^15 by g(x) = x^15+x^14+x^10+x^8+x^7+x^4+x^3+1, then the longest-run stuffing rule applied to the
 * sent stream (a stuff bit whenever the last five sent bits are equal). */
static int ref_classic_bits(const can_frame *f) {
    int m[700], n = 0, k, i, rem[700], sent[900], s = 0;
    const int g[16] = {1, 1, 0, 0, 0, 1, 0, 1, 1, 0, 0, 1, 1, 0, 0, 1};   /* x^15 .. x^0 */
    m[n++] = 0;
    if (f->ide) {
        for (k = 10; k >= 0; k--) m[n++] = (int)((f->id >> (18 + k)) & 1);
        m[n++] = 1; m[n++] = 1;
        for (k = 17; k >= 0; k--) m[n++] = (int)((f->id >> k) & 1);
        m[n++] = 0; m[n++] = 0; m[n++] = 0;                          /* RTR, r1, r0 */
    } else {
        for (k = 10; k >= 0; k--) m[n++] = (int)((f->id >> k) & 1);
        m[n++] = 0; m[n++] = 0; m[n++] = 0;                          /* RTR, IDE, r0 */
    }
    for (k = 3; k >= 0; k--) m[n++] = (f->length >> k) & 1;
    for (i = 0; i < f->length; i++) for (k = 7; k >= 0; k--) m[n++] = (f->data[i] >> k) & 1;
    for (i = 0; i < n; i++) rem[i] = m[i];
    for (i = n; i < n + 15; i++) rem[i] = 0;
    for (i = 0; i < n; i++)
        if (rem[i]) for (k = 0; k < 16; k++) rem[i + k] ^= g[k];
    for (i = 0; i < 15; i++) m[n + i] = rem[n + i];
    n += 15;
    for (i = 0; i < n; i++) {
        sent[s++] = m[i];
        if (s >= 5) {
            int j, equal = 1;
            for (j = 1; j < 5; j++) if (sent[s - 1 - j] != sent[s - 1]) equal = 0;
            if (equal) { sent[s] = !sent[s - 1]; s++; }
        }
    }
    return s + 13;
}

int main(void) {
    can_frame_bits b;
    can_frame f;
    uint64_t seed;
    int i;

    /* CRC catalogue (reveng) check values over "123456789": CRC-15/CAN 0x059E, CRC-17/CAN-FD 0x04F03,
       CRC-21/CAN-FD 0x0ED841 (init 0) */
    {
        uint8_t bits[72];
        const char *msg = "123456789";
        for (i = 0; i < 72; i++) bits[i] = (uint8_t)((msg[i / 8] >> (7 - i % 8)) & 1);
        CHECK(can_crc_bits(bits, 72, 15, 0) == 0x059Eu);
        CHECK(can_crc_bits(bits, 72, 17, 0) == 0x04F03u);
        CHECK(can_crc_bits(bits, 72, 21, 0) == 0x0ED841u);
    }

    /* By hand: classic, id 0, no data. SOF..DLC = 19 dominant bits, CRC-15 of zeros = 0: 34 zeros, a stuff bit
       before bits 6, 11, 16, 21, 26, 31 = 6; + CRC delimiter, ACK, ACK delimiter, EOF 7, IFS 3 = 53. */
    f = frame(0, 0, 0, 0, 0, 0);
    CHECK(can_frame_bit_length(&f, &b) == 0);
    CHECK(b.total == 53 && b.stuff == 6 && b.nominal == 53 && b.data == 0 && b.crc == 0);
    CHECK(ref_classic_bits(&f) == 53);
    /* By hand: FD, id 0, no data, no BRS. SOF, id, RRS, IDE = 14 zeros (stuff before bits 6, 11), FDF 1, res,
       BRS, ESI, DLC = 7 zeros (stuff before the 6th): 22 + 3 stuff; stuff count 3 -> Gray 010 + parity 1;
       fixed stuff bits 6, CRC-17: 25 + 4 + 6 + 17 + 13 = 65. */
    f = frame(0, 0, 1, 0, 0, 0);
    CHECK(can_frame_bit_length(&f, &b) == 0);
    CHECK(b.total == 65 && b.nominal == 65 && b.data == 0 && b.stuff == 3 + 6);
    /* The same with BRS: FDF 1, res 0, BRS 1 break the zeros, ESI + DLC = 5 zeros end the dynamic part (no
       stuff bit there: the fixed one takes its place). Arbitration: 17 + 2 stuff + 13 tail = 32 nominal bits;
       data phase: ESI, DLC (5) + stuff count 4 + fixed stuff 6 + CRC-17 = 32. */
    f = frame(0, 0, 1, 1, 0, 0);
    CHECK(can_frame_bit_length(&f, &b) == 0);
    CHECK(b.nominal == 32 && b.data == 32 && b.total == 64);
    /* 500 kbit/s nominal, 2 Mbit/s data: 32/500e3 + 32/2e6 s */
    CHECK(can_frame_duration(&b, 500000, 2000000) == 32.0 / 500000.0 + 32.0 / 2000000.0);
    CHECK(can_frame_duration(&b, 0, 2000000) == 0.0);
    /* CRC-21 above 16 data bytes: one more fixed stuff bit and 4 more CRC bits than CRC-17 */
    {
        can_frame_bits b16, b20;
        can_frame f16 = frame(0x555, 0, 1, 1, 16, 0x55), f20 = frame(0x555, 0, 1, 1, 20, 0x55);
        CHECK(can_frame_bit_length(&f16, &b16) == 0 && can_frame_bit_length(&f20, &b20) == 0);
        /* alternating data: no dynamic stuff bits in the data; 4 more bytes = 32 bits, +4 CRC, +1 fixed */
        CHECK(b20.data - b16.data == 32 + 4 + 1 && b20.nominal == b16.nominal);
    }
    /* the classic 11-bit 8-byte frame against the reference and the bounds 8n+47 <= bits <=
       8n + 47 + floor((34 + 8n - 1) / 4) (= 111..135 for n = 8; Davis et al. 2007, eq. 2 with IFS);
       29-bit: 8n + 67 .. 8n + 67 + floor((54 + 8n - 1) / 4) */
    seed = 12345;
    for (i = 0; i < 2000; i++) {
        int n = i % 9, k, ide = (i / 9) % 2, bits;
        f = frame(0, ide, 0, 0, (uint16_t)n, 0);
        f.id = (uint32_t)(can_bus_draw(&seed) * (ide ? 0x20000000 : 0x800));
        for (k = 0; k < n; k++) f.data[k] = (uint8_t)(can_bus_draw(&seed) * 256);
        if (i % 7 == 0) memset(f.data, i % 2 ? 0xFF : 0x00, 8);        /* worst stuffing */
        CHECK(can_frame_bit_length(&f, &b) == 0);
        bits = ref_classic_bits(&f);
        CHECK((int)b.total == bits);
        if (ide) CHECK(b.total >= 8u * n + 67 && b.total <= 8u * n + 67 + (54 + 8u * n - 1) / 4);
        else CHECK(b.total >= 8u * n + 47 && b.total <= 8u * n + 47 + (34 + 8u * n - 1) / 4);
    }
    /* our encoder frame 0x101, 8 bytes: its length equals the reference's */
    {
        const uint8_t d[8] = {0x10, 0x27, 0x00, 0xF0, 0xD8, 0xFF, 0x05, 0x9C};
        f = frame(0x101, 0, 0, 0, 8, 0);
        memcpy(f.data, d, 8);
        CHECK(can_frame_bit_length(&f, &b) == 0 && (int)b.total == ref_classic_bits(&f));
    }
    /* refusals */
    f = frame(0x800, 0, 0, 0, 0, 0);
    CHECK(can_frame_bit_length(&f, &b) == CAN_BUS_E_FRAME);
    f = frame(1, 0, 0, 0, 9, 0);
    CHECK(can_frame_bit_length(&f, &b) == CAN_BUS_E_FRAME);
    f = frame(1, 0, 1, 0, 10, 0);
    CHECK(can_frame_bit_length(&f, &b) == CAN_BUS_E_FRAME);

    /* splitmix64 of seed 0: first output 0xE220A8397B1DCDAF (Vigna's reference) */
    seed = 0;
    CHECK(can_bus_draw(&seed) == (double)(0xE220A8397B1DCDAFull >> 11) / 9007199254740992.0);

    /* arbitration: three frames waiting at t = 0 go by identifier; a later low id does not pre-empt */
    {
        can_bus bus;
        can_bus_event ev[16];
        can_frame a = frame(0x300, 0, 0, 0, 8, 0x55), c = frame(0x100, 0, 0, 0, 8, 0x55),
                  d = frame(0x200, 0, 0, 0, 8, 0x55), e = frame(0x050, 0, 0, 0, 8, 0x55);
        can_frame_bits ba, bc, bd, be;
        double ta, tc, td, te;
        int n;
        can_frame_bit_length(&a, &ba); can_frame_bit_length(&c, &bc); can_frame_bit_length(&d, &bd);
        can_frame_bit_length(&e, &be);
        ta = ba.total / 500000.0; tc = bc.total / 500000.0; td = bd.total / 500000.0; te = be.total / 500000.0;
        CHECK(can_bus_init(&bus, 4, 500000, 0, 0.0, 1) == 0);
        CHECK(can_bus_submit(&bus, 0.0, 0, &a) == 0);
        CHECK(can_bus_submit(&bus, 0.0, 1, &c) == 0);
        CHECK(can_bus_submit(&bus, 0.0, 2, &d) == 0);
        CHECK(can_bus_next_event_time(&bus) == 0.0);
        n = can_bus_advance(&bus, 1e-5, ev, 16);                    /* 0x100 starts, not done */
        CHECK(n == 0 && bus.busy && bus.current.frame.id == 0x100);
        CHECK(can_bus_submit(&bus, 1e-5, 3, &e) == 0);               /* arrives while 0x100 is on the bus */
        n = can_bus_advance(&bus, 1.0, ev, 16);
        CHECK(n == 4);
        CHECK(ev[0].kind == CAN_EV_DELIVERED && ev[0].frame.id == 0x100 && ev[0].node == 1 && ev[0].time == tc);
        CHECK(ev[1].frame.id == 0x050 && ev[1].node == 3 && ev[1].time == tc + te);
        CHECK(ev[2].frame.id == 0x200 && ev[2].time == tc + te + td);
        CHECK(ev[3].frame.id == 0x300 && ev[3].time == tc + te + td + ta);
        CHECK(bus.delivered == 4 && bus.bus_errors == 0);
        CHECK_CLOSE(can_bus_load(&bus, 1.0), ta + tc + td + te, 1e-15);
        CHECK(bus.bits == (uint64_t)ba.total + bc.total + bd.total + be.total);
    }
    /* standard 0x100 beats extended with base 0x100 (SRR recessive); ideal bus: no time, still in order */
    {
        can_bus bus;
        can_bus_event ev[8];
        can_frame x = frame(0x100u << 18, 1, 0, 0, 1, 0), s = frame(0x100, 0, 0, 0, 1, 0);
        CHECK(can_bus_init(&bus, 2, 0, 0, 0.0, 1) == 0);
        CHECK(can_bus_submit(&bus, 0.5, 0, &x) == 0 && can_bus_submit(&bus, 0.5, 1, &s) == 0);
        CHECK(can_bus_advance(&bus, 0.5, ev, 8) == 2);
        CHECK(ev[0].frame.ide == 0 && ev[1].frame.ide == 1 && ev[0].time == 0.5 && ev[1].time == 0.5);
    }
    /* DISCARD_AND_NOTIFY: the loser is told at the arbitration instant and its frame is gone */
    {
        can_bus bus;
        can_bus_event ev[8];
        can_frame lo = frame(0x10, 0, 0, 0, 2, 0), hi = frame(0x20, 0, 0, 0, 2, 0);
        CHECK(can_bus_init(&bus, 2, 125000, 0, 0.0, 1) == 0);
        CHECK(can_bus_set_arbitration_lost_behavior(&bus, 1, LSBUS_DISCARD_AND_NOTIFY) == 0);
        CHECK(can_bus_submit(&bus, 0.0, 1, &hi) == 0 && can_bus_submit(&bus, 0.0, 0, &lo) == 0);
        CHECK(can_bus_advance(&bus, 1.0, ev, 8) == 2);
        CHECK(ev[0].kind == CAN_EV_ARBITRATION_LOST && ev[0].node == 1 && ev[0].time == 0.0);
        CHECK(ev[1].kind == CAN_EV_DELIVERED && ev[1].node == 0);
        CHECK(bus.arbitration_lost == 1 && bus.waiting == 0);
        /* not enough room for the events: the bus stops and resumes */
        CHECK(can_bus_submit(&bus, 1.0, 1, &hi) == 0 && can_bus_submit(&bus, 1.0, 0, &lo) == 0);
        CHECK(can_bus_advance(&bus, 2.0, ev, 0) == 0 && bus.waiting == 2);
        CHECK(can_bus_advance(&bus, 2.0, ev, 1) == 1 && ev[0].kind == CAN_EV_ARBITRATION_LOST);
        CHECK(can_bus_advance(&bus, 2.0, ev, 1) == 1 && ev[0].kind == CAN_EV_DELIVERED);
    }
    /* errors: the attempts fail exactly where the seeded draws fall below p; a failed frame is sent again */
    {
        can_bus bus;
        can_bus_event ev[64];
        uint64_t draws = 77;
        int expected_errors = 0, attempts = 0, delivered = 0, n, k, errors = 0;
        double p = 0.4;
        CHECK(can_bus_init(&bus, 2, 500000, 0, p, 77) == 0);
        for (k = 0; k < 10; k++) {
            f = frame(0x101, 0, 0, 0, 8, (uint8_t)k);
            CHECK(can_bus_submit(&bus, k * 1e-3, 0, &f) == 0);
            n = can_bus_advance(&bus, k * 1e-3 + 9e-4, ev, 64);
            for (i = 0; i < n; i++) {
                if (ev[i].kind == CAN_EV_BUS_ERROR) { errors++; CHECK(ev[i].error_code == LSBUS_BIT_ERROR); }
                if (ev[i].kind == CAN_EV_DELIVERED) { delivered++; CHECK(ev[i].frame.data[0] == k); }
            }
        }
        /* the same draws, replayed: each frame takes attempts until a draw >= p (16 at most) */
        for (k = 0; k < 10; k++) {
            int a = 0;
            while (a < 16) { a++; attempts++; if (can_bus_draw(&draws) < p) expected_errors++; else break; }
        }
        CHECK(errors == expected_errors && expected_errors > 0 && delivered == 10);
        CHECK(bus.bus_errors == (uint64_t)expected_errors);
    }
    /* p = 1: max_attempts Bus Errors, then the frame is dropped; a lone node gets ACK errors */
    {
        can_bus bus;
        can_bus_event ev[64];
        int n;
        CHECK(can_bus_init(&bus, 2, 0, 0, 1.0, 3) == 0);
        bus.max_attempts = 3;
        f = frame(1, 0, 0, 0, 0, 0);
        CHECK(can_bus_submit(&bus, 0.0, 0, &f) == 0);
        n = can_bus_advance(&bus, 0.0, ev, 64);
        CHECK(n == 4 && ev[0].kind == CAN_EV_BUS_ERROR && ev[2].attempt == 3 && ev[3].kind == CAN_EV_DROPPED);
        CHECK(can_bus_init(&bus, 2, 0, 0, 0.0, 3) == 0);
        CHECK(can_bus_set_status(&bus, 1, LSBUS_BUS_OFF) == 0);
        CHECK(can_bus_submit(&bus, 0.0, 1, &f) == CAN_BUS_E_BUS_OFF);
        CHECK(can_bus_submit(&bus, 0.0, 0, &f) == 0);
        n = can_bus_advance(&bus, 0.0, ev, 64);
        CHECK(n == 17 && ev[0].error_code == LSBUS_ACK_ERROR && ev[16].kind == CAN_EV_DROPPED);
        CHECK(can_bus_submit(&bus, -1.0, 0, &f) == CAN_BUS_E_TIME);
        CHECK(can_bus_submit(&bus, 0.0, 2, &f) == CAN_BUS_E_NODE);
        CHECK(can_bus_init(&bus, 17, 0, 0, 0.0, 3) == CAN_BUS_E_NODE);
    }
    /* queue capacity */
    {
        can_bus bus;
        CHECK(can_bus_init(&bus, 2, 500000, 0, 0.0, 3) == 0);
        f = frame(1, 0, 0, 0, 0, 0);
        for (i = 0; i < CAN_BUS_QUEUE_CAPACITY; i++) CHECK(can_bus_submit(&bus, 0.0, 0, &f) == 0);
        CHECK(can_bus_submit(&bus, 0.0, 0, &f) == CAN_BUS_E_QUEUE_FULL);
    }
    return UNIT_DONE();
}
