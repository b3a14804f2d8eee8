/* Shared by the LS-BUS node FMUs (CanEncoderTx, CanEncoderRx): appending operations to a Binary, the
 * Configuration sent at start, and CAN fault confinement (ISO 11898-1: TEC +8 per transmit error, -1 per
 * success; REC +1 per receive error, -1 per valid frame; error passive at 128, bus off at TEC 256). */
#ifndef LSBUS_NODE_H
#define LSBUS_NODE_H
#include <string.h>

#include "lsbus/lsbus_ops.h"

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
