/* CanEncoderRx: FMI-LS-BUS CAN node receiving encoder counts (README.md). Rx_Data is judged when Rx_Clock
 * ticks: foreign identifiers, format / length / CRC-8 (corrupted), MAC (auth_errors), sequence (lost,
 * duplicated, reordered), saturation and max_velocity (implausible); only a valid, newer frame is used. */
#include <math.h>
#include <string.h>

#include "fmi/fmu_model.h"
#include "lsbus/encoder_frame.h"
#include "lsbus_key.h"
#include "lsbus_node.h"

#define TERMINAL (fmu_data(inst)->terminal[0])
#define BIT(set, n) (((set)[((uint64_t)(n) & 255u) >> 3] >> ((uint64_t)(n) & 7u)) & 1u)
#define SET_BIT(set, n, v) ((set)[((uint64_t)(n) & 255u) >> 3] = (uint8_t)(((set)[((uint64_t)(n) & 255u) >> 3] & \
    ~(1u << ((uint64_t)(n) & 7u))) | ((unsigned)(v) << ((uint64_t)(n) & 7u))))

Status model_check_parameters(ModelInstance *inst)
{
    ModelData *d = fmu_data(inst);
    unsigned j;
    if (!d->extended && d->frame_id > 0x7FF) {
        fmu_log_error(inst, "frame_id = %d needs extended = true (standard identifiers are <= 0x7FF)", d->frame_id);
        return STATUS_ERROR;
    }
    if (d->n > enc_frame_capacity(d->fd, d->auth)) {
        fmu_log_error(inst, "n = %d joints do not fit a %s frame (at most %d)", d->n, d->fd ? "CAN FD" : "classic CAN",
                      enc_frame_capacity(d->fd, d->auth));
        return STATUS_ERROR;
    }
    for (j = 0; j < (unsigned)d->n; j++) {
        if (d->scale[j] == 0.0) {
            fmu_log_error(inst, "scale[%u] = 0: the counts would give no position", j + 1);
            return STATUS_ERROR;
        }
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
    d->internal.last_n = -1;
    d->internal.status = LSBUS_ERROR_ACTIVE;
    memset(d->q, 0, sizeof d->q);
    memset(d->count, 0, sizeof d->count);
    d->fault = 0;
    d->received = d->corrupted = d->lost = d->duplicated = d->reordered = d->implausible = d->foreign = 0;
    d->auth_errors = 0;
    TERMINAL.Tx_Data.size = 0;
    lsbus_append_configuration(&TERMINAL.Tx_Data, (uint32_t)d->baud_rate, d->fd, (uint32_t)d->data_baud_rate,
                               LSBUS_BUFFER_AND_RETRANSMIT);
    TERMINAL.Tx_Clock = 1;
}

/* Advances the window of seen / lost samples to newest = n. */
static void advance_to(ModelInternal *r, int64_t n, int32_t *lost)
{
    int64_t k;
    for (k = r->last_n + 1; k < n; k++) {
        SET_BIT(r->seen, k, 0);
        SET_BIT(r->gap, k, 1);
        (*lost)++;
    }
    SET_BIT(r->seen, n, 1);
    SET_BIT(r->gap, n, 0);
    r->last_n = n;
}

static void judge(ModelInstance *inst, const lsbus_op *op)
{
    ModelData *d = fmu_data(inst);
    ModelInternal *r = &d->internal;
    int32_t counts[ENC_FD_BYTES / 4];
    uint8_t seq = 0;
    int64_t n;
    int rc;
    unsigned j, diff;
    double now = d->time;
    if (op->id != (uint32_t)d->frame_id || op->ide != (uint8_t)d->extended) {
        d->foreign++;
        return;
    }
    d->received++;
    if ((op->op == LSBUS_OP_CAN_FD_TRANSMIT) != (d->fd != 0)) {
        d->corrupted++;
        return;
    }
    rc = enc_frame_decode(op->data, op->data_length, d->fd, d->n, counts, &seq);
    if (rc == ENC_E_LENGTH || rc == ENC_E_CRC) {
        d->corrupted++;
        return;
    }
    /* the full sample index: the sequence byte relative to the newest valid frame (half a window each way) */
    if (r->last_n < 0) {
        n = seq;
    } else {
        diff = (unsigned)((seq - (unsigned)(r->last_n & 255)) & 255u);
        n = diff < 128 ? r->last_n + (int64_t)diff : r->last_n - (int64_t)(256u - diff);
    }
    if (d->auth && enc_frame_verify(op->data, op->data_length, r->key, r->key_length,
                                    (uint32_t)d->frame_id | (d->extended ? ENC_EXTENDED_FLAG : 0u),
                                    (uint64_t)(n < 0 ? 0 : n)) != ENC_OK) {
        d->auth_errors++;
        return;
    }
    if (n < 0 || (r->last_n >= 0 && n <= r->last_n)) {   /* not newer */
        if (n >= 0 && n > r->last_n - 256 && !BIT(r->seen, n)) {
            d->reordered++;
            SET_BIT(r->seen, n, 1);
            if (BIT(r->gap, n)) { SET_BIT(r->gap, n, 0); d->lost--; }
        } else if (d->auth) {
            d->auth_errors++;                                /* a replay */
        } else {
            d->duplicated++;
        }
        return;
    }
    advance_to(r, n, &d->lost);
    if (rc == ENC_E_SATURATED) {
        d->implausible++;
        return;
    }
    if (r->has_counts) {
        double dt = now - r->last_plausible;
        for (j = 0; j < (unsigned)d->n; j++) {
            double allowed = d->max_velocity[j] * dt / fabs(d->scale[j]) + 1.0;
            if (d->max_velocity[j] > 0.0 && fabs((double)counts[j] - (double)d->count[j]) > allowed) {
                d->implausible++;
                return;
            }
        }
    }
    for (j = 0; j < (unsigned)d->n; j++) {
        d->count[j] = counts[j];
        d->q[j] = (double)counts[j] * d->scale[j];
    }
    r->has_counts = 1;
    r->last_plausible = now;
    r->last_valid = now;
}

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
        if (op.op == LSBUS_OP_CAN_TRANSMIT || op.op == LSBUS_OP_CAN_FD_TRANSMIT) {
            judge(inst, &op);
            changed = can_error_event(&e, 0, 0, 0, 1);
        } else if (op.op == LSBUS_OP_CAN_XL_TRANSMIT) {
            d->foreign++;
        } else if (op.op == LSBUS_OP_BUS_ERROR) {
            changed = can_error_event(&e, op.is_sender, !op.is_sender, 0, 0);
        }
        if (changed) lsbus_append_status(&TERMINAL.Tx_Data, e.status);
    }
    d->internal.tec = e.tec; d->internal.rec = e.rec; d->internal.status = e.status;
    TERMINAL.Rx_Clock = 0;   /* consumed */
}

void model_update_outputs(ModelInstance *inst)
{
    ModelData *d = fmu_data(inst);
    if (!d->internal.started) {   /* the start time (model_initialize runs before the time is set) */
        d->internal.started = 1;
        d->internal.last_valid = d->time;
    }
    if (TERMINAL.Rx_Clock) receive(inst);
    d->fault = d->timeout > 0.0 && d->time - d->internal.last_valid > d->timeout * (1.0 + 1e-12);
}

Status model_do_step(ModelInstance *inst, double t, double h)
{
    (void)t; (void)h;
    if (!fmu_event_mode_used(inst)) TERMINAL.Tx_Data.size = 0;
    return STATUS_OK;
}

int model_event_needed(ModelInstance *inst)
{
    return TERMINAL.Tx_Data.size > 0;   /* a Status change waiting */
}

Status model_update_discrete_states(ModelInstance *inst)
{
    TERMINAL.Tx_Data.size = 0;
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
