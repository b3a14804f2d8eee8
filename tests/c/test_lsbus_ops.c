/* FMI-LS-BUS CAN operation codec (src_c/lsbus/lsbus_ops.c): byte layouts written out from the standard's
 * tables (docs/4_4_1_can.adoc, v1.0.0), round trips of every operation, refusals of malformed buffers. */
#include <string.h>

#include "lsbus/lsbus_ops.h"
#include "unit.h"

static int same_op(const lsbus_op *a, const lsbus_op *b) {
    if (a->op != b->op || a->id != b->id || a->ide != b->ide || a->rtr != b->rtr || a->brs != b->brs ||
        a->esi != b->esi || a->sec != b->sec || a->sdt != b->sdt || a->vcid != b->vcid || a->af != b->af ||
        a->data_length != b->data_length || a->error_code != b->error_code || a->error_flag != b->error_flag ||
        a->is_sender != b->is_sender || a->config_kind != b->config_kind || a->baud_rate != b->baud_rate ||
        a->arbitration_lost_behavior != b->arbitration_lost_behavior || a->status != b->status)
        return 0;
    return a->data_length == 0 || memcmp(a->data, b->data, a->data_length) == 0;
}

static void check_bytes(const lsbus_op *op, const uint8_t *expected, size_t n) {
    uint8_t buf[64];
    size_t written = 0, next = 0;
    lsbus_op back;
    CHECK(lsbus_encode(op, buf, sizeof buf, &written) == LSBUS_OK);
    CHECK(written == n);
    CHECK(memcmp(buf, expected, n) == 0);
    CHECK(lsbus_decode(expected, n, 0, &back, &next) == LSBUS_OK);
    CHECK(next == n);
    CHECK(same_op(op, &back));
}

int main(void) {
    static uint8_t big[2048];
    uint8_t buf[4096];
    size_t written, next;
    lsbus_op op, back;
    uint8_t data[2] = {0xAA, 0xBB};
    size_t i;

    /* byte layouts written out by hand from the standard's tables */
    memset(&op, 0, sizeof op);
    op.op = LSBUS_OP_CAN_TRANSMIT; op.id = 0x101; op.data_length = 2; op.data = data;
    { const uint8_t e[] = {0x10, 0, 0, 0, 18, 0, 0, 0, 0x01, 0x01, 0, 0, 0, 0, 2, 0, 0xAA, 0xBB};
      check_bytes(&op, e, sizeof e); }
    memset(&op, 0, sizeof op);
    op.op = LSBUS_OP_CAN_FD_TRANSMIT; op.id = 0x12345678 & 0x1FFFFFFF; op.ide = 1; op.brs = 1; op.esi = 0;
    op.data_length = 2; op.data = data;
    { const uint8_t e[] = {0x11, 0, 0, 0, 19, 0, 0, 0, 0x78, 0x56, 0x34, 0x12, 1, 1, 0, 2, 0, 0xAA, 0xBB};
      check_bytes(&op, e, sizeof e); }
    memset(&op, 0, sizeof op);
    op.op = LSBUS_OP_CAN_XL_TRANSMIT; op.id = 0x7FF; op.sec = 1; op.sdt = 3; op.vcid = 9; op.af = 0xDEADBEEF;
    op.data_length = 2; op.data = data;
    { const uint8_t e[] = {0x12, 0, 0, 0, 24, 0, 0, 0, 0xFF, 0x07, 0, 0, 0, 1, 3, 9, 0xEF, 0xBE, 0xAD, 0xDE,
                           2, 0, 0xAA, 0xBB};
      check_bytes(&op, e, sizeof e); }
    memset(&op, 0, sizeof op);
    op.op = LSBUS_OP_CONFIRM; op.id = 0x201;
    { const uint8_t e[] = {0x20, 0, 0, 0, 12, 0, 0, 0, 0x01, 0x02, 0, 0}; check_bytes(&op, e, sizeof e); }
    op.op = LSBUS_OP_ARBITRATION_LOST;
    { const uint8_t e[] = {0x30, 0, 0, 0, 12, 0, 0, 0, 0x01, 0x02, 0, 0}; check_bytes(&op, e, sizeof e); }
    memset(&op, 0, sizeof op);
    op.op = LSBUS_OP_BUS_ERROR; op.id = 5; op.error_code = LSBUS_CRC_ERROR; op.error_flag = LSBUS_SECONDARY_ERROR_FLAG;
    op.is_sender = 1;
    { const uint8_t e[] = {0x31, 0, 0, 0, 15, 0, 0, 0, 5, 0, 0, 0, 4, 2, 1}; check_bytes(&op, e, sizeof e); }
    memset(&op, 0, sizeof op);
    op.op = LSBUS_OP_CONFIGURATION; op.config_kind = LSBUS_CAN_BAUDRATE; op.baud_rate = 500000;
    { const uint8_t e[] = {0x40, 0, 0, 0, 13, 0, 0, 0, 1, 0x20, 0xA1, 0x07, 0}; check_bytes(&op, e, sizeof e); }
    op.config_kind = LSBUS_CAN_FD_BAUDRATE; op.baud_rate = 2000000;
    { const uint8_t e[] = {0x40, 0, 0, 0, 13, 0, 0, 0, 2, 0x80, 0x84, 0x1E, 0}; check_bytes(&op, e, sizeof e); }
    memset(&op, 0, sizeof op);
    op.op = LSBUS_OP_CONFIGURATION; op.config_kind = LSBUS_ARBITRATION_LOST_BEHAVIOR;
    op.arbitration_lost_behavior = LSBUS_DISCARD_AND_NOTIFY;
    { const uint8_t e[] = {0x40, 0, 0, 0, 10, 0, 0, 0, 4, 2}; check_bytes(&op, e, sizeof e); }
    memset(&op, 0, sizeof op);
    op.op = LSBUS_OP_STATUS; op.status = LSBUS_ERROR_PASSIVE;
    { const uint8_t e[] = {0x41, 0, 0, 0, 9, 0, 0, 0, 2}; check_bytes(&op, e, sizeof e); }
    memset(&op, 0, sizeof op);
    op.op = LSBUS_OP_WAKEUP;
    { const uint8_t e[] = {0x42, 0, 0, 0, 8, 0, 0, 0}; check_bytes(&op, e, sizeof e); }
    memset(&op, 0, sizeof op);
    op.op = LSBUS_OP_FORMAT_ERROR; op.data_length = 2; op.data = data;
    { const uint8_t e[] = {0x01, 0, 0, 0, 12, 0, 0, 0, 2, 0, 0xAA, 0xBB}; check_bytes(&op, e, sizeof e); }

    /* round trips at the limits: every FD length, the largest XL frame, extended ids */
    for (i = 0; i <= 64; i++) {
        memset(&op, 0, sizeof op);
        op.op = LSBUS_OP_CAN_FD_TRANSMIT; op.id = 0x1FFFFFFF; op.ide = 1; op.data_length = (uint16_t)i;
        op.data = big;
        CHECK((lsbus_encode(&op, buf, sizeof buf, &written) == LSBUS_OK) == lsbus_is_fd_length((uint32_t)i));
    }
    for (i = 0; i < sizeof big; i++) big[i] = (uint8_t)(i * 7);
    memset(&op, 0, sizeof op);
    op.op = LSBUS_OP_CAN_XL_TRANSMIT; op.id = 0x400; op.data_length = 2048; op.data = big;
    CHECK(lsbus_encode(&op, buf, sizeof buf, &written) == LSBUS_OK && written == 22 + 2048);
    CHECK(lsbus_decode(buf, written, 0, &back, &next) == LSBUS_OK && same_op(&op, &back));
    CHECK(back.data == buf + 22 && back.data_offset == 22);

    /* several operations back to back */
    {
        uint8_t two[64];
        size_t w1, w2;
        lsbus_op a, b;
        memset(&a, 0, sizeof a); a.op = LSBUS_OP_CONFIRM; a.id = 1;
        memset(&b, 0, sizeof b); b.op = LSBUS_OP_STATUS; b.status = LSBUS_BUS_OFF;
        CHECK(lsbus_encode(&a, two, sizeof two, &w1) == LSBUS_OK);
        CHECK(lsbus_encode(&b, two + w1, sizeof two - w1, &w2) == LSBUS_OK);
        CHECK(lsbus_decode(two, w1 + w2, 0, &back, &next) == LSBUS_OK && next == 12 && same_op(&a, &back));
        CHECK(lsbus_decode(two, w1 + w2, next, &back, &next) == LSBUS_OK && next == 21 && same_op(&b, &back));
    }

    /* refusals */
    {
        const uint8_t confirm[] = {0x20, 0, 0, 0, 12, 0, 0, 0, 1, 0, 0, 0};
        uint8_t bad[32];
        next = 99;
        CHECK(lsbus_decode(confirm, 7, 0, &back, &next) == LSBUS_E_SHORT_HEADER && next == 99);
        CHECK(lsbus_decode(confirm, 11, 0, &back, &next) == LSBUS_E_PAST_END && back.op == 0x20);
        memcpy(bad, confirm, 12); bad[4] = 7;                      /* Length below the header */
        CHECK(lsbus_decode(bad, 12, 0, &back, &next) == LSBUS_E_PAST_END);
        memcpy(bad, confirm, 12); bad[0] = 0x99;                   /* unknown OP code */
        CHECK(lsbus_decode(bad, 12, 0, &back, &next) == LSBUS_E_UNKNOWN_OP && back.op == 0x99);
        memcpy(bad, confirm, 12); bad[0] = 0x42;                   /* Wakeup with 4 bytes of arguments */
        CHECK(lsbus_decode(bad, 12, 0, &back, &next) == LSBUS_E_BAD_LENGTH);
        {   /* CAN Transmit whose DL disagrees with Length, a DL of 9, Ide = 2, a standard id > 0x7FF */
            uint8_t t[] = {0x10, 0, 0, 0, 18, 0, 0, 0, 0x01, 0x01, 0, 0, 0, 0, 3, 0, 0xAA, 0xBB};
            CHECK(lsbus_decode(t, sizeof t, 0, &back, &next) == LSBUS_E_BAD_LENGTH);
            t[14] = 2; t[12] = 2;
            CHECK(lsbus_decode(t, sizeof t, 0, &back, &next) == LSBUS_E_BAD_VALUE);
            t[12] = 0; t[9] = 0x08;
            CHECK(lsbus_decode(t, sizeof t, 0, &back, &next) == LSBUS_E_BAD_VALUE);
        }
        {   /* FD length 9 (not a CAN FD length) */
            uint8_t t[17 + 9];
            memset(t, 0, sizeof t); t[0] = 0x11; t[4] = 26; t[15] = 9;
            CHECK(lsbus_decode(t, sizeof t, 0, &back, &next) == LSBUS_E_BAD_VALUE);
        }
        {   /* Configuration: kind 5, behaviour 3, and a baud-rate kind with Length 10 */
            uint8_t c[] = {0x40, 0, 0, 0, 10, 0, 0, 0, 5, 1};
            CHECK(lsbus_decode(c, sizeof c, 0, &back, &next) == LSBUS_E_BAD_LENGTH);
            c[8] = 4; c[9] = 3;
            CHECK(lsbus_decode(c, sizeof c, 0, &back, &next) == LSBUS_E_BAD_VALUE);
            c[8] = 1;
            CHECK(lsbus_decode(c, sizeof c, 0, &back, &next) == LSBUS_E_BAD_LENGTH);
        }
        {   /* Bus Error code 7, Status 4 */
            uint8_t e[] = {0x31, 0, 0, 0, 15, 0, 0, 0, 5, 0, 0, 0, 7, 1, 0};
            uint8_t s[] = {0x41, 0, 0, 0, 9, 0, 0, 0, 4};
            CHECK(lsbus_decode(e, sizeof e, 0, &back, &next) == LSBUS_E_BAD_VALUE);
            CHECK(lsbus_decode(s, sizeof s, 0, &back, &next) == LSBUS_E_BAD_VALUE);
        }
        /* encode refusals */
        memset(&op, 0, sizeof op);
        op.op = LSBUS_OP_CAN_TRANSMIT; op.data_length = 9; op.data = big;
        CHECK(lsbus_encode(&op, buf, sizeof buf, &written) == LSBUS_E_BAD_VALUE);
        op.data_length = 8;
        CHECK(lsbus_encode(&op, buf, 23, &written) == LSBUS_E_NO_SPACE);
        op.op = 0x77;
        CHECK(lsbus_encode(&op, buf, sizeof buf, &written) == LSBUS_E_UNKNOWN_OP);
        /* a Format Error carries the refused operation */
        CHECK(lsbus_encode_format_error(confirm, 11, buf, sizeof buf, &written) == LSBUS_OK && written == 21);
        CHECK(lsbus_decode(buf, written, 0, &back, &next) == LSBUS_OK && back.op == LSBUS_OP_FORMAT_ERROR &&
              back.data_length == 11 && memcmp(back.data, confirm, 11) == 0);
        CHECK(strcmp(lsbus_strerror(LSBUS_E_SHORT_HEADER), lsbus_strerror(LSBUS_E_PAST_END)) != 0);
    }
    return UNIT_DONE();
}
