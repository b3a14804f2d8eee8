/* CanEncoderTx: FMI-LS-BUS CAN node sending encoder counts (README.md). Tx_Clock is a triggered output clock:
 * the frames of a step go out at its end (eventHandlingNeeded), Rx_Data brings Confirm / Arbitration Lost /
 * Bus Error from a bus simulation. The frame layout is src_c/lsbus/encoder_frame.h (orchestrator/can/encoders.dbc). */
#include <math.h>
#include <string.h>

#include "fmi/fmu_model.h"
#include "lsbus/encoder_frame.h"
#include "lsbus_key.h"
#include "lsbus_node.h"

#define TERMINAL (fmu_data(inst)->terminal[0])

static uint32_t id32_of(const ModelData *d)
{
    return (uint32_t)d->frame_id | (d->extended ? ENC_EXTENDED_FLAG : 0u);
}

Status model_check_parameters(ModelInstance *inst)
{
    ModelData *d = fmu_data(inst);
    if (!d->extended && d->frame_id > 0x7FF) {
        fmu_log_error(inst, "frame_id = %d needs extended = true (standard identifiers are <= 0x7FF)", d->frame_id);
        return STATUS_ERROR;
    }
    if (d->n > enc_frame_capacity(d->fd, d->auth)) {
        fmu_log_error(inst, "n = %d joints do not fit a %s frame (at most %d)", d->n,
                      d->fd ? (d->auth ? "authenticated CAN FD" : "CAN FD") : "classic CAN",
                      enc_frame_capacity(d->fd, d->auth));
        return STATUS_ERROR;
    }
    if (d->auth) {
        char why[200];
        if (!d->fd) {
            fmu_log_error(inst, "auth = true needs fd = true (the MAC travels in a CAN FD frame)");
            return STATUS_ERROR;
        }
        d->internal.key_length = (uint32_t)lsbus_load_key(d->internal.key, why, sizeof why);
        if (!d->internal.key_length) {
            fmu_log_error(inst, "%s", why);
            return STATUS_ERROR;
        }
    }
    return STATUS_OK;
}

void model_initialize(ModelInstance *inst)
{
    ModelData *d = fmu_data(inst);
    uint8_t key[64];
    uint32_t key_length = d->internal.key_length;
    memcpy(key, d->internal.key, sizeof key);
    memset(&d->internal, 0, sizeof d->internal);
    memcpy(d->internal.key, key, sizeof key);
    d->internal.key_length = key_length;
    d->internal.status = LSBUS_ERROR_ACTIVE;
    d->frames = d->confirmed = d->lost_arbitrations = d->bus_errors = d->dropped = 0;
    d->can_status = LSBUS_ERROR_ACTIVE;
    /* the Configuration goes out in the first Event Mode, right after initialization */
    TERMINAL.Tx_Data.size = 0;
    lsbus_append_configuration(&TERMINAL.Tx_Data, (uint32_t)d->baud_rate, d->fd, (uint32_t)d->data_baud_rate,
                               d->arbitration_lost == 1 ? LSBUS_BUFFER_AND_RETRANSMIT : LSBUS_DISCARD_AND_NOTIFY);
    TERMINAL.Tx_Clock = 1;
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
    while (offset < rx->size) {
        lsbus_op op;
        size_t next;
        int rc = lsbus_decode(rx->data, rx->size, offset, &op, &next), changed = 0;
        if (rc != LSBUS_OK) {
            fmu_log_warning(inst, "Rx_Data: operation at offset %zu refused (%s): the rest of the %u bytes is "
                            "ignored", offset, lsbus_strerror(rc), (unsigned)rx->size);
            break;
        }
        offset = next;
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

void model_update_outputs(ModelInstance *inst)
{
    if (TERMINAL.Rx_Clock) receive(inst);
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
            send_frame(inst);
        }
    } else {
        send_frame(inst);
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

Status model_update_discrete_states(ModelInstance *inst)
{
    TERMINAL.Tx_Data.size = 0;   /* read by the importer in this event */
    TERMINAL.Tx_Clock = 0;
    return STATUS_OK;
}

void model_enter_step_mode(ModelInstance *inst)
{
    (void)inst;
}

Status model_clock_interval(ModelInstance *inst, unsigned vr, double *interval, int *qualifier)
{
    (void)vr; (void)interval; (void)qualifier;
    fmu_log_error(inst, "fmi3GetIntervalDecimal: this FMU has only triggered clocks");
    return STATUS_ERROR;
}

Status model_servo_sample(ModelInstance *inst, double t, double period)
{
    (void)inst; (void)t; (void)period;
    return STATUS_OK;
}
