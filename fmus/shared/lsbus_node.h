/* Shared by the LS-BUS node FMUs (CanEncoderTx, CanEncoderRx): appending operations to a Binary, the
 * Configuration sent at start, and CAN fault confinement (ISO 11898-1: TEC +8 per transmit error, -1 per
 * success; REC +1 per receive error, -1 per valid frame; error passive at 128, bus off at TEC 256). */
#ifndef LSBUS_NODE_H
#define LSBUS_NODE_H
#include <string.h>

#include "lsbus/encoder_frame.h"
#include "lsbus/lsbus_ops.h"
#include "lsbus_key.h"

/* The parameter checks of both nodes: the identifier's range, n against the frame's capacity, and with auth the
 * key (loaded into key / key_length). */
static Status lsbus_node_check(ModelInstance *inst, int32_t frame_id, int extended, int32_t n, int fd, int auth,
                               uint8_t *key, uint32_t *key_length)
{
    if (!extended && frame_id > 0x7FF) {
        fmu_log_error(inst, "frame_id = %d needs extended = true (standard identifiers are <= 0x7FF)", frame_id);
        return STATUS_ERROR;
    }
    if (n > enc_frame_capacity(fd, auth)) {
        fmu_log_error(inst, "n = %d joints do not fit a %s frame (at most %d)", n,
                      fd ? (auth ? "authenticated CAN FD" : "CAN FD") : "classic CAN", enc_frame_capacity(fd, auth));
        return STATUS_ERROR;
    }
    if (auth) {
        char why[200];
        if (!fd) {
            fmu_log_error(inst, "auth = true needs fd = true (the MAC travels in a CAN FD frame)");
            return STATUS_ERROR;
        }
        *key_length = (uint32_t)lsbus_load_key(key, why, sizeof why);
        if (!*key_length) {
            fmu_log_error(inst, "%s", why);
            return STATUS_ERROR;
        }
    }
    return STATUS_OK;
}

/* The next operation of a received binary: 1 and *op, or 0 at the end or at a malformed operation (logged: the
 * rest is ignored). */
static int lsbus_next_op(ModelInstance *inst, const BinaryValue *rx, size_t *offset, lsbus_op *op)
{
    size_t next;
    int rc;
    if (*offset >= rx->size) return 0;
    rc = lsbus_decode(rx->data, rx->size, *offset, op, &next);
    if (rc != LSBUS_OK) {
        fmu_log_warning(inst, "Rx_Data: operation at offset %zu refused (%s): the rest of the %u bytes is ignored",
                        *offset, lsbus_strerror(rc), (unsigned)rx->size);
        return 0;
    }
    *offset = next;
    return 1;
}

/* Zeroes a node's ModelInternal but keeps the key loaded by the parameter check. */
#define LSBUS_RESET_KEEPING_KEY(internal) do {                                       \
        uint8_t key_[sizeof (internal).key];                                          \
        uint32_t key_length_ = (internal).key_length;                                 \
        memcpy(key_, (internal).key, sizeof key_);                                    \
        memset(&(internal), 0, sizeof (internal));                                    \
        memcpy((internal).key, key_, sizeof key_);                                    \
        (internal).key_length = key_length_;                                          \
    } while (0)

/* Appends `op` to the binary; 0, or -1 if it does not fit (nothing written). */
static int lsbus_append(BinaryValue *b, const lsbus_op *op)
{
    size_t written = 0;
    if (lsbus_encode(op, b->data + b->size, MODEL_BINARY_MAX_SIZE - b->size, &written) != LSBUS_OK) return -1;
    b->size += (uint32_t)written;
    return 0;
}

/* The Configuration operations a node sends before its first frame: CAN_BAUDRATE, for CAN FD also
 * CAN_FD_BAUDRATE, and the arbitration-lost behaviour (1 buffer and retransmit, 2 discard and notify). */
static int lsbus_append_configuration(BinaryValue *b, uint32_t baud, int fd, uint32_t data_baud, int behavior)
{
    lsbus_op op;
    int rc = 0;
    memset(&op, 0, sizeof op);
    op.op = LSBUS_OP_CONFIGURATION;
    op.config_kind = LSBUS_CAN_BAUDRATE;
    op.baud_rate = baud;
    rc |= lsbus_append(b, &op);
    if (fd) {
        op.config_kind = LSBUS_CAN_FD_BAUDRATE;
        op.baud_rate = data_baud;
        rc |= lsbus_append(b, &op);
    }
    op.config_kind = LSBUS_ARBITRATION_LOST_BEHAVIOR;
    op.arbitration_lost_behavior = (uint8_t)behavior;
    rc |= lsbus_append(b, &op);
    return rc;
}

typedef struct {
    int32_t tec, rec, status;   /* status: enum lsbus_status_kind */
} CanErrorState;

/* Applies one event; returns 1 if the node state changed (a Status operation is due). */
static int can_error_event(CanErrorState *e, int transmit_error, int receive_error, int transmit_ok, int receive_ok)
{
    int32_t before = e->status;
    if (e->status == LSBUS_BUS_OFF) return 0;   /* no recovery modelled: bus off until reset */
    if (transmit_error) e->tec += 8;
    if (receive_error && e->rec < 255) e->rec += 1;
    if (transmit_ok && e->tec > 0) e->tec -= 1;
    if (receive_ok && e->rec > 0) e->rec -= 1;
    e->status = e->tec >= 256 ? LSBUS_BUS_OFF : (e->tec >= 128 || e->rec >= 128) ? LSBUS_ERROR_PASSIVE
                                                                                  : LSBUS_ERROR_ACTIVE;
    return e->status != before;
}

static int lsbus_append_status(BinaryValue *b, int32_t status)
{
    lsbus_op op;
    memset(&op, 0, sizeof op);
    op.op = LSBUS_OP_STATUS;
    op.status = (uint8_t)status;
    return lsbus_append(b, &op);
}
#endif
