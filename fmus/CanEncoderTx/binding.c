/* CanEncoderTx: FMI-LS-BUS CAN node sending encoder counts (README.md). Tx_Clock is a triggered output clock:
 * it ticks at the end of a step holding a frame (eventHandlingNeeded); with Event Mode the frame is built at the
 * first read of the event (Tx_Clock or Tx_Data, after the importer set this event's inputs) from count as it is
 * then, once per tick. Rx_Data brings Confirm / Arbitration Lost / Bus Error from a bus simulation. The frame layout is src_c/lsbus/encoder_frame.h (orchestrator/can/encoders.dbc). */
#include <math.h>
#include <string.h>

#include "fmi/fmu_model.h"
#include "lsbus_node.h"

#define TERMINAL (fmu_data(inst)->terminal[0])

static uint32_t id32_of(const ModelData *d)
{
    return (uint32_t)d->frame_id | (d->extended ? ENC_EXTENDED_FLAG : 0u);
}

Status model_check_parameters(ModelInstance *inst)
{
    ModelData *d = fmu_data(inst);
    return lsbus_node_check(inst, d->frame_id, d->extended, d->n, d->fd, d->auth, d->internal.key,
                            &d->internal.key_length);
}

void model_initialize(ModelInstance *inst)
{
    ModelData *d = fmu_data(inst);
    LSBUS_RESET_KEEPING_KEY(d->internal);
    d->internal.status = LSBUS_ERROR_ACTIVE;
    d->internal.pending = 0;
    d->frames = d->confirmed = d->lost_arbitrations = d->bus_errors = d->dropped = 0;
    d->can_status = LSBUS_ERROR_ACTIVE;
    /* the Configuration goes out in the first Event Mode, right after initialization, with the frame of the start
     * time (count as set there): a sample at every communication point t_0, t_1, ... */
    TERMINAL.Tx_Data.size = 0;
    lsbus_append_configuration(&TERMINAL.Tx_Data, (uint32_t)d->baud_rate, d->fd, (uint32_t)d->data_baud_rate,
                               d->arbitration_lost == 1 ? LSBUS_BUFFER_AND_RETRANSMIT : LSBUS_DISCARD_AND_NOTIFY);
    TERMINAL.Tx_Clock = 1;
    if (fmu_event_mode_used(inst)) d->internal.pending = 1;
}

static void set_status(ModelInstance *inst, CanErrorState *e)
{
    ModelData *d = fmu_data(inst);
    d->internal.tec = e->tec;
    d->internal.rec = e->rec;
    d->internal.status = e->status;
    d->can_status = e->status;
}

/* Rx_Data of this event: the bus's answers to our frames. */
static void receive(ModelInstance *inst)
{
    ModelData *d = fmu_data(inst);
    BinaryValue *rx = &TERMINAL.Rx_Data;
    CanErrorState e;
    size_t offset = 0;
    e.tec = d->internal.tec; e.rec = d->internal.rec; e.status = d->internal.status;
    lsbus_op op;
    while (lsbus_next_op(inst, rx, &offset, &op)) {
        int changed = 0;
        if (op.op == LSBUS_OP_CONFIRM && op.id == (uint32_t)d->frame_id) {
            d->confirmed++;
            changed = can_error_event(&e, 0, 0, 1, 0);
        } else if (op.op == LSBUS_OP_ARBITRATION_LOST && op.id == (uint32_t)d->frame_id) {
            d->lost_arbitrations++;
            if (d->arbitration_lost == 2) d->internal.resend = 1;
            else if (d->arbitration_lost == 3) d->dropped++;
        } else if (op.op == LSBUS_OP_BUS_ERROR) {
            if (op.is_sender) d->bus_errors++;
            changed = can_error_event(&e, op.is_sender, !op.is_sender, 0, 0);
        }   /* frames of other nodes, Configuration, Status, Wakeup: not for an encoder sender */
        if (changed) {
            set_status(inst, &e);
            if (lsbus_append_status(&TERMINAL.Tx_Data, e.status) == 0) d->internal.event_needed = 1;
        }
    }
    set_status(inst, &e);
    TERMINAL.Rx_Clock = 0;   /* consumed */
}

static void send_frame(ModelInstance *inst)
{
    ModelData *d = fmu_data(inst);
    lsbus_op op;
    uint8_t frame[ENC_FD_BYTES];
    int length = enc_frame_encode(d->count, d->n, d->fd, d->internal.sample,
                                  d->auth ? d->internal.key : NULL, d->internal.key_length, id32_of(d), frame);
    d->internal.sample++;
    if (length < 0 || d->internal.status == LSBUS_BUS_OFF) {
        d->dropped++;
        return;
    }
    memset(&op, 0, sizeof op);
    op.op = d->fd ? LSBUS_OP_CAN_FD_TRANSMIT : LSBUS_OP_CAN_TRANSMIT;
    op.id = (uint32_t)d->frame_id;
    op.ide = (uint8_t)d->extended;
    op.brs = (uint8_t)d->fd;
    op.data_length = (uint16_t)length;
    op.data = frame;
    if (lsbus_append(&TERMINAL.Tx_Data, &op) != 0) {
        d->dropped++;
        return;
    }
    memcpy(d->internal.last_frame, frame, (size_t)length);
    d->internal.last_length = length;
    d->frames++;
    d->internal.event_needed = 1;
}

/* In Event Mode: the frames due at this tick, from the count of now (a second read gets the same bytes). */
static void build_pending(ModelInstance *inst)
{
    ModelData *d = fmu_data(inst);
    if (d->internal.pending > 0 && fmu_in_event_mode(inst)) {
        int32_t k, pending = d->internal.pending;
        d->internal.pending = 0;
        for (k = 0; k < pending; k++) send_frame(inst);
        d->internal.event_needed = 0;   /* the event is already under way */
    }
}

void model_update_outputs(ModelInstance *inst)
{
    build_pending(inst);
    if (TERMINAL.Rx_Clock) receive(inst);
}

/* A frame due: built now without Event Mode (nobody else reads it), else at the event's first read. */
static void frame_due(ModelInstance *inst)
{
    ModelData *d = fmu_data(inst);
    if (!fmu_event_mode_used(inst)) {
        send_frame(inst);
        return;
    }
    d->internal.pending++;
    d->internal.event_needed = 1;
}

Status model_do_step(ModelInstance *inst, double t, double h)
{
    ModelData *d = fmu_data(inst);
    double end = t + h;
    if (!fmu_event_mode_used(inst)) TERMINAL.Tx_Data.size = 0;   /* nobody collects it in Event Mode */
    if (!d->internal.started) {
        d->internal.started = 1;
        d->internal.start = t;
    }
    if (d->internal.resend && d->internal.last_length > 0 && d->internal.status != LSBUS_BUS_OFF) {
        lsbus_op op;
        memset(&op, 0, sizeof op);
        op.op = d->fd ? LSBUS_OP_CAN_FD_TRANSMIT : LSBUS_OP_CAN_TRANSMIT;
        op.id = (uint32_t)d->frame_id;
        op.ide = (uint8_t)d->extended;
        op.brs = (uint8_t)d->fd;
        op.data_length = (uint16_t)d->internal.last_length;
        op.data = d->internal.last_frame;
        if (lsbus_append(&TERMINAL.Tx_Data, &op) == 0) d->frames++;
        else d->dropped++;
        d->internal.event_needed = 1;
    }
    d->internal.resend = 0;
    if (d->period > 0.0) {   /* ticks start + k period, k >= 1, in (t, t + h] (within 1e-9 of a period) */
        while (d->internal.start + (double)(d->internal.ticks + 1) * d->period <= end + 1e-9 * d->period) {
            d->internal.ticks++;
            frame_due(inst);
        }
    } else {
        frame_due(inst);
    }
    if (d->internal.event_needed) TERMINAL.Tx_Clock = 1;
    return STATUS_OK;
}

int model_event_needed(ModelInstance *inst)
{
    ModelData *d = fmu_data(inst);
    int needed = d->internal.event_needed;
    d->internal.event_needed = 0;
    return needed;
}

/* an event whose Tx_Data nobody read: its frames are built (sequence counter, frames) and dropped with it */
#define LSBUS_NODE_FLUSH(inst) build_pending(inst)
#include "lsbus_node_hooks.h"
