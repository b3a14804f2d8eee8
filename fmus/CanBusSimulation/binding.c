/* CanBusSimulation: FMI-LS-BUS CAN bus simulation FMU on the timing model of src_c/lsbus/can_bus.h (README.md).
 * Per event: the operations of every node whose Rx_Clock ticked go to the bus (Transmit), its configuration
 * (Configuration, Status) or the other nodes (Wakeup); the bus runs to the current time; the operations it
 * produces wait per node until that node's countdown Tx_Clock ticks. All Tx_Clocks announce the bus's next
 * event (interval 0 when operations wait). */
#include <math.h>
#include <string.h>

#include "fmi/fmu_model.h"
#include "lsbus/can_bus.h"
#include "lsbus/lsbus_ops.h"

#define MAX_NODES MODEL_NUM_TERMINALS

static int append(BinaryValue *b, const lsbus_op *op)
{
    size_t written = 0;
    if (lsbus_encode(op, b->data + b->size, MODEL_BINARY_MAX_SIZE - b->size, &written) != LSBUS_OK) return -1;
    b->size += (uint32_t)written;
    return 0;
}

Status model_check_parameters(ModelInstance *inst)
{
    (void)inst;
    return STATUS_OK;
}

void model_initialize(ModelInstance *inst)
{
    ModelData *d = fmu_data(inst);
    int k;
    memset(&d->internal, 0, sizeof d->internal);
    can_bus_init(&d->internal.bus, d->nodes, (uint32_t)d->baud_rate, 0, d->error_probability, (uint64_t)d->seed);
    d->internal.bus.max_attempts = (uint32_t)d->max_attempts;
    for (k = 0; k < MAX_NODES; k++) d->internal.reported[k] = -1.0;
    d->internal.running = !d->wait_for_configuration;
    d->frames = d->bus_errors = d->arbitration_lost = d->dropped = 0;
    d->bus_load = 0.0;
    d->bus_baud_rate = d->internal.running ? d->baud_rate : -1;
}

static void refuse(ModelInstance *inst, int node, const uint8_t *bad, size_t length, const char *why)
{
    ModelData *d = fmu_data(inst);
    size_t written;
    BinaryValue *b = &d->internal.pending[node];
    fmu_log_warning(inst, "Node%d.Rx_Data: %s: answered with a Format Error", node + 1, why);
    if (lsbus_encode_format_error(bad, length, b->data + b->size, MODEL_BINARY_MAX_SIZE - b->size, &written) ==
        LSBUS_OK)
        b->size += (uint32_t)written;
}

static void take_operations(ModelInstance *inst, int node, double now)
{
    ModelData *d = fmu_data(inst);
    ModelInternal *m = &d->internal;
    BinaryValue *rx = &d->terminal[node].Rx_Data;
    size_t offset = 0;
    while (offset < rx->size) {
        lsbus_op op;
        size_t next;
        int rc = lsbus_decode(rx->data, rx->size, offset, &op, &next), k;
        if (rc != LSBUS_OK) {
            refuse(inst, node, rx->data + offset, rx->size - offset, lsbus_strerror(rc));
            break;
        }
        if (op.op == LSBUS_OP_CAN_TRANSMIT || op.op == LSBUS_OP_CAN_FD_TRANSMIT) {
            can_frame f;
            can_frame_from_op(&op, &f);
            rc = can_bus_submit(&m->bus, now, node, &f);
            if (rc != 0) {
                d->dropped++;
                fmu_log_warning(inst, "Node%d: frame 0x%X not queued (%s)", node + 1, (unsigned)op.id,
                                rc == CAN_BUS_E_QUEUE_FULL ? "queue full" : rc == CAN_BUS_E_BUS_OFF ? "node is bus off"
                                                                                           : "not a frame of the bus");
            }
        } else if (op.op == LSBUS_OP_CAN_XL_TRANSMIT) {
            d->dropped++;
            refuse(inst, node, rx->data + offset, next - offset, "CAN XL frames are not simulated");
        } else if (op.op == LSBUS_OP_CONFIGURATION) {
            if (op.config_kind == LSBUS_CAN_BAUDRATE) {
                m->configured[node] = 1;
                m->baud[node] = op.baud_rate;
            } else if (op.config_kind == LSBUS_CAN_FD_BAUDRATE) {
                m->data_baud[node] = op.baud_rate;
            } else if (op.config_kind == LSBUS_ARBITRATION_LOST_BEHAVIOR) {
                can_bus_set_arbitration_lost_behavior(&m->bus, node, op.arbitration_lost_behavior);
            }
        } else if (op.op == LSBUS_OP_STATUS) {
            can_bus_set_status(&m->bus, node, op.status);
        } else if (op.op == LSBUS_OP_WAKEUP) {
            for (k = 0; k < d->nodes; k++)
                if (k != node) append(&m->pending[k], &op);
        }   /* Confirm, Bus Error, Arbitration Lost, Format Error from a node: nothing to do */
        offset = next;
    }
    d->terminal[node].Rx_Clock = 0;   /* consumed */
}

/* The bus rate: the lowest node's CAN_BAUDRATE once every node in use configured one. */
static void configure(ModelInstance *inst)
{
    ModelData *d = fmu_data(inst);
    ModelInternal *m = &d->internal;
    int k, first = -1;
    if (m->running) return;
    for (k = 0; k < d->nodes; k++) {
        if (!m->configured[k]) return;
        if (first < 0) first = k;
    }
    for (k = 0; k < d->nodes; k++)
        if (m->baud[k] != m->baud[first] || (m->data_baud[k] && m->data_baud[first] && m->data_baud[k] != m->data_baud[first]))
            fmu_log_warning(inst, "Node%d configured %u bit/s (data %u), Node%d %u (data %u): the bus runs at "
                            "Node%d's rates", k + 1, m->baud[k], m->data_baud[k], first + 1, m->baud[first],
                            m->data_baud[first], first + 1);
    m->bus.baud_rate = m->baud[first];
    for (k = 0; k < d->nodes; k++)
        if (m->data_baud[k]) { m->bus.data_baud_rate = m->data_baud[k]; break; }
    m->running = 1;
    d->bus_baud_rate = (int32_t)m->bus.baud_rate;
}

static void deliver(ModelInstance *inst, const can_bus_event *ev)
{
    ModelData *d = fmu_data(inst);
    ModelInternal *m = &d->internal;
    lsbus_op op;
    int k;
    memset(&op, 0, sizeof op);
    op.id = ev->frame.id;
    if (ev->kind == CAN_EV_DELIVERED) {
        d->frames++;
        op.op = LSBUS_OP_CONFIRM;
        append(&m->pending[ev->node], &op);
        can_frame_to_op(&ev->frame, &op);
        for (k = 0; k < d->nodes; k++)
            if (k != ev->node && append(&m->pending[k], &op) != 0)
                fmu_log_warning(inst, "Node%d: Tx buffer full, frame 0x%X not delivered", k + 1, (unsigned)op.id);
    } else if (ev->kind == CAN_EV_BUS_ERROR) {
        d->bus_errors++;
        op.op = LSBUS_OP_BUS_ERROR;
        op.error_code = ev->error_code;
        for (k = 0; k < d->nodes; k++) {
            op.is_sender = (uint8_t)(k == ev->node);
            op.error_flag = k == ev->node ? LSBUS_PRIMARY_ERROR_FLAG : LSBUS_SECONDARY_ERROR_FLAG;
            append(&m->pending[k], &op);
        }
    } else if (ev->kind == CAN_EV_ARBITRATION_LOST) {
        d->arbitration_lost++;
        op.op = LSBUS_OP_ARBITRATION_LOST;
        append(&m->pending[ev->node], &op);
    } else if (ev->kind == CAN_EV_DROPPED) {
        d->dropped++;
        fmu_log_info(inst, "frame 0x%X of Node%d dropped after %u attempts", (unsigned)ev->frame.id, ev->node + 1,
                     ev->attempt);
    }
}

void model_update_outputs(ModelInstance *inst)
{
    ModelData *d = fmu_data(inst);
    ModelInternal *m = &d->internal;
    double now = d->time;
    int k, n;
    if (!m->started) {
        m->started = 1;
        m->start = now;
    }
    if (now < m->bus.now) now = m->bus.now;   /* a restored state or a rounding: time never goes back */
    for (k = 0; k < d->nodes; k++)   /* a countdown tick comes at t + interval: the announced instant up to rounding */
        if (d->terminal[k].Tx_Clock && m->reported[k] > now && m->reported[k] - now <= 1e-12 * (now > 1.0 ? now : 1.0))
            now = m->reported[k];
    for (k = 0; k < d->nodes; k++)
        if (d->terminal[k].Rx_Clock) take_operations(inst, k, now);
    configure(inst);
    if (m->running) {
        can_bus_event events[32];
        do {
            n = can_bus_advance(&m->bus, now, events, 32);
            for (k = 0; k < n; k++) deliver(inst, &events[k]);
        } while (n == 32);
    }
    for (k = 0; k < d->nodes; k++) {   /* a ticking Tx_Clock takes what waits for its node */
        BinaryValue *tx = &d->terminal[k].Tx_Data, *p = &m->pending[k];
        if (!d->terminal[k].Tx_Clock || p->size == 0) continue;
        if (tx->size + p->size <= MODEL_BINARY_MAX_SIZE) {
            memcpy(tx->data + tx->size, p->data, p->size);
            tx->size += p->size;
            p->size = 0;
        }
    }
    d->bus_load = can_bus_load(&m->bus, now - m->start);
}

/* The next instant the nodes must meet the bus: now if operations wait, else the bus's next event. */
static double next_tick(ModelInstance *inst, int node)
{
    ModelData *d = fmu_data(inst);
    ModelInternal *m = &d->internal;
    double t;
    if (m->pending[node].size > 0) return d->time;
    if (!m->running) return -1.0;
    t = can_bus_next_event_time(&m->bus);
    return t < 0.0 ? -1.0 : t < d->time ? d->time : t;
}

Status model_clock_interval(ModelInstance *inst, unsigned vr, double *interval, int *qualifier)
{
    ModelData *d = fmu_data(inst);
    ModelInternal *m = &d->internal;
    int k;
    double t;
    for (k = 0; k < MAX_NODES; k++)
        if (vr == VR_Node1_Tx_Clock + 4u * (unsigned)k) break;   /* the terminals' members: 4 value references each */
    if (k == MAX_NODES) {
        fmu_log_error(inst, "fmi3GetIntervalDecimal: value reference %u is not a Tx_Clock", vr);
        return STATUS_ERROR;
    }
    t = k < d->nodes ? next_tick(inst, k) : -1.0;
    if (t < 0.0) {
        *qualifier = 0;
        *interval = 0.0;
        m->reported[k] = -1.0;
        return STATUS_OK;
    }
    *interval = t - d->time;
    *qualifier = t == m->reported[k] ? 1 : 2;
    m->reported[k] = t;
    return STATUS_OK;
}

Status model_do_step(ModelInstance *inst, double t, double h)
{
    (void)inst; (void)t; (void)h;
    return STATUS_OK;
}

int model_event_needed(ModelInstance *inst)
{
    (void)inst;
    return 0;   /* countdown clocks: the importer schedules the events */
}

Status model_update_discrete_states(ModelInstance *inst)
{
    ModelData *d = fmu_data(inst);
    int k;
    for (k = 0; k < MAX_NODES; k++) {
        if (d->terminal[k].Tx_Clock) d->internal.reported[k] = -1.0;   /* ticked: the next tick is news */
        d->terminal[k].Tx_Data.size = 0;
    }
    return STATUS_OK;
}

void model_enter_step_mode(ModelInstance *inst)
{
    (void)inst;
}

Status model_servo_sample(ModelInstance *inst, double t, double period)
{
    (void)inst; (void)t; (void)period;
    return STATUS_OK;
}
