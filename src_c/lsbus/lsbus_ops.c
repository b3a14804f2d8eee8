/* FMI-LS-BUS 1.0 CAN operation codec (see lsbus_ops.h). */
#include "lsbus_ops.h"

#include <string.h>

static void put_u16(uint8_t *p, uint32_t v) { p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8); }
static void put_u32(uint8_t *p, uint32_t v) {
    p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8); p[2] = (uint8_t)(v >> 16); p[3] = (uint8_t)(v >> 24);
}
static uint32_t get_u16(const uint8_t *p) { return (uint32_t)p[0] | ((uint32_t)p[1] << 8); }
static uint32_t get_u32(const uint8_t *p) {
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

int lsbus_is_fd_length(uint32_t length) {
    return length <= 8 || length == 12 || length == 16 || length == 20 || length == 24 || length == 32 ||
           length == 48 || length == 64;
}

static int is_bool(uint32_t v) { return v == 0 || v == 1; }
static int id_ok(uint32_t id, uint32_t ide) { return id <= (ide ? 0x1FFFFFFFu : 0x7FFu); }

/* Fixed part of each operation (header included); data-carrying ops add DL. 0 = unknown. */
static uint32_t fixed_size(uint32_t op, uint32_t config_kind) {
    switch (op) {
    case LSBUS_OP_FORMAT_ERROR: return 10;
    case LSBUS_OP_CAN_TRANSMIT: return 16;
    case LSBUS_OP_CAN_FD_TRANSMIT: return 17;
    case LSBUS_OP_CAN_XL_TRANSMIT: return 22;
    case LSBUS_OP_CONFIRM: case LSBUS_OP_ARBITRATION_LOST: return 12;
    case LSBUS_OP_BUS_ERROR: return 15;
    case LSBUS_OP_CONFIGURATION: return config_kind == LSBUS_ARBITRATION_LOST_BEHAVIOR ? 10 : 13;
    case LSBUS_OP_STATUS: return 9;
    case LSBUS_OP_WAKEUP: return 8;
    default: return 0;
    }
}

static int carries_data(uint32_t op) {
    return op == LSBUS_OP_FORMAT_ERROR || op == LSBUS_OP_CAN_TRANSMIT || op == LSBUS_OP_CAN_FD_TRANSMIT ||
           op == LSBUS_OP_CAN_XL_TRANSMIT;
}

uint32_t lsbus_encoded_size(const lsbus_op *op) {
    uint32_t fixed;
    if (!op) return 0;
    fixed = fixed_size(op->op, op->config_kind);
    if (!fixed) return 0;
    return fixed + (carries_data(op->op) ? op->data_length : 0u);
}

/* The argument checks shared by encode and decode. */
static int check_values(const lsbus_op *op) {
    switch (op->op) {
    case LSBUS_OP_CAN_TRANSMIT:
        if (!is_bool(op->ide) || !is_bool(op->rtr) || !id_ok(op->id, op->ide) || op->data_length > 8)
            return LSBUS_E_BAD_VALUE;
        return LSBUS_OK;
    case LSBUS_OP_CAN_FD_TRANSMIT:
        if (!is_bool(op->ide) || !is_bool(op->brs) || !is_bool(op->esi) || !id_ok(op->id, op->ide) ||
            !lsbus_is_fd_length(op->data_length))
            return LSBUS_E_BAD_VALUE;
        return LSBUS_OK;
    case LSBUS_OP_CAN_XL_TRANSMIT:
        if (!is_bool(op->ide) || !is_bool(op->sec) || !id_ok(op->id, op->ide) || op->data_length < 1 ||
            op->data_length > 2048)
            return LSBUS_E_BAD_VALUE;
        return LSBUS_OK;
    case LSBUS_OP_BUS_ERROR:
        if (op->error_code < LSBUS_BIT_ERROR || op->error_code > LSBUS_BROKEN_ERROR_FRAME ||
            (op->error_flag != LSBUS_PRIMARY_ERROR_FLAG && op->error_flag != LSBUS_SECONDARY_ERROR_FLAG) ||
            !is_bool(op->is_sender))
            return LSBUS_E_BAD_VALUE;
        return LSBUS_OK;
    case LSBUS_OP_CONFIGURATION:
        if (op->config_kind < LSBUS_CAN_BAUDRATE || op->config_kind > LSBUS_ARBITRATION_LOST_BEHAVIOR)
            return LSBUS_E_BAD_VALUE;
        if (op->config_kind == LSBUS_ARBITRATION_LOST_BEHAVIOR &&
            op->arbitration_lost_behavior != LSBUS_BUFFER_AND_RETRANSMIT &&
            op->arbitration_lost_behavior != LSBUS_DISCARD_AND_NOTIFY)
            return LSBUS_E_BAD_VALUE;
        return LSBUS_OK;
    case LSBUS_OP_STATUS:
        return op->status >= LSBUS_ERROR_ACTIVE && op->status <= LSBUS_BUS_OFF ? LSBUS_OK : LSBUS_E_BAD_VALUE;
    default:
        return LSBUS_OK;
    }
}

int lsbus_encode(const lsbus_op *op, uint8_t *buf, size_t capacity, size_t *written) {
    uint32_t size;
    int rc;
    uint8_t *a;
    if (!op || !buf || !written) return LSBUS_E_ARGUMENT;
    size = lsbus_encoded_size(op);
    if (!size) return LSBUS_E_UNKNOWN_OP;
    if ((rc = check_values(op)) != LSBUS_OK) return rc;
    if (carries_data(op->op) && op->data_length && !op->data) return LSBUS_E_ARGUMENT;
    if (size > capacity) return LSBUS_E_NO_SPACE;
    put_u32(buf, op->op);
    put_u32(buf + 4, size);
    a = buf + LSBUS_HEADER_SIZE;
    switch (op->op) {
    case LSBUS_OP_FORMAT_ERROR:
        put_u16(a, op->data_length); a += 2; break;
    case LSBUS_OP_CAN_TRANSMIT:
        put_u32(a, op->id); a[4] = op->ide; a[5] = op->rtr; put_u16(a + 6, op->data_length); a += 8; break;
    case LSBUS_OP_CAN_FD_TRANSMIT:
        put_u32(a, op->id); a[4] = op->ide; a[5] = op->brs; a[6] = op->esi; put_u16(a + 7, op->data_length);
        a += 9; break;
    case LSBUS_OP_CAN_XL_TRANSMIT:
        put_u32(a, op->id); a[4] = op->ide; a[5] = op->sec; a[6] = op->sdt; a[7] = op->vcid;
        put_u32(a + 8, op->af); put_u16(a + 12, op->data_length); a += 14; break;
    case LSBUS_OP_CONFIRM: case LSBUS_OP_ARBITRATION_LOST:
        put_u32(a, op->id); break;
    case LSBUS_OP_BUS_ERROR:
        put_u32(a, op->id); a[4] = op->error_code; a[5] = op->error_flag; a[6] = op->is_sender; break;
    case LSBUS_OP_CONFIGURATION:
        a[0] = op->config_kind;
        if (op->config_kind == LSBUS_ARBITRATION_LOST_BEHAVIOR) a[1] = op->arbitration_lost_behavior;
        else put_u32(a + 1, op->baud_rate);
        break;
    case LSBUS_OP_STATUS:
        a[0] = op->status; break;
    default:  /* Wakeup: no arguments */
        break;
    }
    if (carries_data(op->op) && op->data_length) memcpy(a, op->data, op->data_length);
    *written = size;
    return LSBUS_OK;
}

int lsbus_decode(const uint8_t *buf, size_t length, size_t offset, lsbus_op *op, size_t *next) {
    const uint8_t *p, *a;
    uint32_t code, total, fixed, dl = 0;
    if (!buf || !op || !next || offset > length) return LSBUS_E_ARGUMENT;
    memset(op, 0, sizeof *op);
    if (length - offset < LSBUS_HEADER_SIZE) return LSBUS_E_SHORT_HEADER;
    p = buf + offset;
    code = get_u32(p);
    total = get_u32(p + 4);
    op->op = code;
    if (total < LSBUS_HEADER_SIZE || total > length - offset) return LSBUS_E_PAST_END;
    a = p + LSBUS_HEADER_SIZE;
    if (code == LSBUS_OP_CONFIGURATION && total > LSBUS_HEADER_SIZE) op->config_kind = a[0];
    fixed = fixed_size(code, op->config_kind);
    if (!fixed) return LSBUS_E_UNKNOWN_OP;
    if (code == LSBUS_OP_CONFIGURATION && total == LSBUS_HEADER_SIZE) return LSBUS_E_BAD_LENGTH;
    if (total < fixed) return LSBUS_E_BAD_LENGTH;
    switch (code) {
    case LSBUS_OP_FORMAT_ERROR:
        dl = get_u16(a); a += 2; break;
    case LSBUS_OP_CAN_TRANSMIT:
        op->id = get_u32(a); op->ide = a[4]; op->rtr = a[5]; dl = get_u16(a + 6); a += 8; break;
    case LSBUS_OP_CAN_FD_TRANSMIT:
        op->id = get_u32(a); op->ide = a[4]; op->brs = a[5]; op->esi = a[6]; dl = get_u16(a + 7); a += 9; break;
    case LSBUS_OP_CAN_XL_TRANSMIT:
        op->id = get_u32(a); op->ide = a[4]; op->sec = a[5]; op->sdt = a[6]; op->vcid = a[7];
        op->af = get_u32(a + 8); dl = get_u16(a + 12); a += 14; break;
    case LSBUS_OP_CONFIRM: case LSBUS_OP_ARBITRATION_LOST:
        op->id = get_u32(a); break;
    case LSBUS_OP_BUS_ERROR:
        op->id = get_u32(a); op->error_code = a[4]; op->error_flag = a[5]; op->is_sender = a[6]; break;
    case LSBUS_OP_CONFIGURATION:
        if (op->config_kind == LSBUS_ARBITRATION_LOST_BEHAVIOR) op->arbitration_lost_behavior = a[1];
        else if (op->config_kind >= LSBUS_CAN_BAUDRATE && op->config_kind <= LSBUS_CAN_XL_BAUDRATE)
            op->baud_rate = get_u32(a + 1);
        break;
    case LSBUS_OP_STATUS:
        op->status = a[0]; break;
    default:
        break;
    }
    if (total != fixed + dl) return LSBUS_E_BAD_LENGTH;
    op->data_length = (uint16_t)dl;
    if (carries_data(code)) {
        op->data = a;
        op->data_offset = (uint32_t)(a - buf);
    }
    {
        int rc = check_values(op);
        if (rc != LSBUS_OK) return rc;
    }
    *next = offset + total;
    return LSBUS_OK;
}

int lsbus_encode_format_error(const uint8_t *bad, size_t bad_length, uint8_t *buf, size_t capacity,
                              size_t *written) {
    lsbus_op op;
    size_t room;
    if (!buf || !written || (bad_length && !bad)) return LSBUS_E_ARGUMENT;
    if (capacity < 10) return LSBUS_E_NO_SPACE;
    room = capacity - 10;
    if (bad_length > room) bad_length = room;
    if (bad_length > 0xFFFFu) bad_length = 0xFFFFu;
    memset(&op, 0, sizeof op);
    op.op = LSBUS_OP_FORMAT_ERROR;
    op.data_length = (uint16_t)bad_length;
    op.data = bad;
    return lsbus_encode(&op, buf, capacity, written);
}

size_t lsbus_op_sizeof(void) { return sizeof(lsbus_op); }

const char *lsbus_strerror(int result) {
    switch (result) {
    case LSBUS_OK: return "ok";
    case LSBUS_E_SHORT_HEADER: return "short header: fewer than 8 bytes left for an operation header";
    case LSBUS_E_PAST_END: return "Length below 8 or past the end of the buffer";
    case LSBUS_E_UNKNOWN_OP: return "unknown OP code";
    case LSBUS_E_BAD_LENGTH: return "Length does not match the operation's layout";
    case LSBUS_E_BAD_VALUE: return "argument out of range (boolean, enum value, id or data length)";
    case LSBUS_E_NO_SPACE: return "output buffer too small";
    case LSBUS_E_ARGUMENT: return "invalid argument";
    default: return "unknown result code";
    }
}
