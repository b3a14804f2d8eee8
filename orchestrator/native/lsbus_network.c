/* An FMI-LS-BUS network stepped by the native loop: orchestrator/lsbus/network.py (Network.event,
 * NetworkPartition.step, Fmi3Calls) in C, the same FMI calls in the same order with the same arithmetic, so
 * the results are the Python importer's bit for bit. The integrated bus is src_c/lsbus/can_bus.c, the bus
 * operations are coded by src_c/lsbus/lsbus_ops.c. No allocation, no I/O. */
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "lsbus_network.h"
#include "../../src_c/lsbus/lsbus_ops.h"

#define BUS_EVENTS 64            /* bus.py EVENTS */

static int failed(NativeNetwork *net, int error, int member, int function, int status, double t)
{
    net->error = error;
    net->error_member = member;
    net->error_function = function;
    net->error_status = status;
    net->error_time = t;
    return 1;
}

/* Fmi3Calls._check: a status above Warning fails */
static int check(NativeNetwork *net, int member, int function, int status, double t)
{
    return status > fmi3Warning ? failed(net, NET_E_STATUS, member, function, status, t) : 0;
}

static double eps(double t)
{
    double a = fabs(t);
    return 1e-12 * (a > 1.0 ? a : 1.0);   /* fmax(1, |t|) (also for NaN: 1), without a call into libm */
}

/* ------------------------------------------------------------------------------------------- FMI calls */

static int set_clock(NativeNetwork *net, int m, fmi3ValueReference vr, double t)
{
    NetMember *c = &net->members[m];
    fmi3Clock active = fmi3ClockActive;
    return check(net, m, NET_F_SET_CLOCK, ((fmi3SetClockTYPE *)c->set_clock)(c->component, &vr, 1, &active), t);
}

static int enter_event_mode(NativeNetwork *net, double t)
{
    for (int32_t m = 0; m < net->n_members; m++) {
        NetMember *c = &net->members[m];
        if (check(net, m, NET_F_ENTER_EVENT, ((fmi3EnterEventModeTYPE *)c->enter_event_mode)(c->component), t))
            return 1;
    }
    net->in_event = 1;
    return 0;
}

static int read_intervals(NativeNetwork *net, double t);

/* fmi3UpdateDiscreteStates until no member needs another, the countdown intervals again, then fmi3EnterStepMode
 * (Network.leave_event_mode) */
static int leave_event_mode(NativeNetwork *net, double t)
{
    for (int32_t m = 0; m < net->n_members; m++) {
        NetMember *c = &net->members[m];
        fmi3Boolean *f = c->flags;
        int k = 0;
        for (; k < NET_MAX_ITERATIONS; k++) {
            int status = ((fmi3UpdateDiscreteStatesTYPE *)c->update_discrete_states)(
                c->component, &f[0], &f[1], &f[2], &f[3], &f[4], &c->time_value);
            if (check(net, m, NET_F_UPDATE, status, t))
                return 1;
            if (f[1])
                return failed(net, NET_E_TERMINATE, m, NET_F_UPDATE, status, t);
            if (!f[0])
                break;
        }
        if (k == NET_MAX_ITERATIONS)
            return failed(net, NET_E_DISCRETE, m, NET_F_UPDATE, 0, t);
    }
    if (read_intervals(net, t))
        return 1;
    for (int32_t m = 0; m < net->n_members; m++) {
        NetMember *c = &net->members[m];
        if (check(net, m, NET_F_ENTER_STEP, ((fmi3EnterStepModeTYPE *)c->enter_step_mode)(c->component), t))
            return 1;
    }
    net->in_event = 0;
    return 0;
}

/* ------------------------------------------------------------------------------------------- the inbox */

static uint8_t *inbox_space(NativeNetwork *net, int32_t j, size_t size, double t)
{
    if (net->inbox_length[j] < 0) {                  /* (first part for j: its place in the order) */
        net->inbox_length[j] = 0;
        net->inbox_order[net->n_inbox++] = j;
    }
    if ((size_t)net->inbox_length[j] + size > NET_INBOX_BYTES) {
        net->error_terminal = j;
        failed(net, NET_E_INBOX, net->terminals[j].member, NET_F_SET_BINARY, 0, t);
        return NULL;
    }
    uint8_t *at = net->inbox[j] + net->inbox_length[j];
    net->inbox_length[j] += (int32_t)size;
    return at;
}

static int inbox_add(NativeNetwork *net, int32_t j, const uint8_t *data, size_t size, double t)
{
    uint8_t *at = inbox_space(net, j, size, t);
    if (at == NULL)
        return 1;
    if (size)
        memcpy(at, data, size);
    return 0;
}

static int inbox_encode(NativeNetwork *net, int32_t j, const lsbus_op *op, double t)
{
    uint8_t buffer[LSBUS_HEADER_SIZE + 96];
    size_t written = 0;
    int r = lsbus_encode(op, buffer, sizeof buffer, &written);
    if (r != LSBUS_OK) {
        net->error_code = r;
        net->error_value = 3;
        return failed(net, NET_E_BUS, net->terminals[j].member, NET_F_SET_BINARY, 0, t);
    }
    return inbox_add(net, j, buffer, written, t);
}

/* ------------------------------------------------------------------------------------------- the event */

/* which: 0 can_bus_submit, 1 can_bus_set_arbitration_lost_behavior, 2 can_bus_advance (bus.py CBus._check) */
static int bus_error(NativeNetwork *net, int32_t i, int code, int which, double t)
{
    net->error_code = code;
    net->error_value = which;
    net->error_terminal = i;
    return failed(net, NET_E_BUS, i >= 0 ? net->terminals[i].member : -1, NET_F_GET_BINARY, 0, t);
}

/* Network._route: Tx_Data of terminal i to its partner, or its frames to the integrated bus */
static int route(NativeNetwork *net, int32_t i, const uint8_t *data, size_t size, double t)
{
    if (size == 0)
        return 0;
    if (net->composition != NET_INTEGRATED) {
        int32_t j = net->terminals[i].partner;
        return j >= 0 ? inbox_add(net, j, data, size, t) : 0;
    }
    size_t offset = 0;
    lsbus_op op;
    while (offset < size) {                          /* decode_all first: a bad buffer hands nothing on */
        size_t next = offset;
        int r = lsbus_decode(data, size, offset, &op, &next);
        if (r == LSBUS_OK && (op.op == LSBUS_OP_FORMAT_ERROR || op.op == LSBUS_OP_CAN_XL_TRANSMIT ||
                              op.op == LSBUS_OP_WAKEUP))
            r = LSBUS_E_UNKNOWN_OP;                  /* (operations orchestrator/can/lsbus.py does not read) */
        if (r != LSBUS_OK) {
            net->error_code = r;
            net->error_terminal = i;
            net->error_value = (double)offset;
            return failed(net, NET_E_DECODE, net->terminals[i].member, NET_F_GET_BINARY, 0, t);
        }
        offset = next;
    }
    for (offset = 0; offset < size;) {
        size_t next = offset;
        lsbus_decode(data, size, offset, &op, &next);
        offset = next;
        if (op.op == LSBUS_OP_CAN_TRANSMIT || op.op == LSBUS_OP_CAN_FD_TRANSMIT) {
            can_frame f;
            int r = can_frame_from_op(&op, &f);      /* (decode leaves the other kind's flags 0) */
            if (r == 0)
                r = can_bus_submit(net->bus, t, i, &f);
            if (r < 0)
                return bus_error(net, i, r, 0, t);
            net->frames++;
        } else if (op.op == LSBUS_OP_CONFIGURATION && op.config_kind == LSBUS_ARBITRATION_LOST_BEHAVIOR) {
            int r = can_bus_set_arbitration_lost_behavior(net->bus, i, op.arbitration_lost_behavior);
            if (r < 0)
                return bus_error(net, i, r, 1, t);
        }
    }
    return 0;
}

/* Network._bus_events: the bus's events due at t as Confirm / Transmit / Bus Error / Arbitration Lost */
static int bus_events(NativeNetwork *net, double t)
{
    can_bus_event events[BUS_EVENTS];
    for (;;) {
        int count = can_bus_advance(net->bus, t, events, BUS_EVENTS);
        if (count < 0)
            return bus_error(net, -1, count, 2, t);
        for (int e = 0; e < count; e++) {
            const can_bus_event *ev = &events[e];
            const can_frame *f = &ev->frame;
            lsbus_op op;
            memset(&op, 0, sizeof op);
            op.id = f->id;
            if (ev->kind == CAN_EV_DELIVERED) {
                net->delivered++;
                op.op = LSBUS_OP_CONFIRM;
                if (inbox_encode(net, ev->node, &op, t))
                    return 1;
                can_frame_to_op(f, &op);
                for (int32_t j = 0; j < net->n_nodes; j++)
                    if (j != ev->node && inbox_encode(net, j, &op, t))
                        return 1;
            } else if (ev->kind == CAN_EV_BUS_ERROR) {
                op.op = LSBUS_OP_BUS_ERROR;
                op.error_code = ev->error_code;
                for (int32_t j = 0; j < net->n_nodes; j++) {
                    op.error_flag = j == ev->node ? LSBUS_PRIMARY_ERROR_FLAG : LSBUS_SECONDARY_ERROR_FLAG;
                    op.is_sender = j == ev->node;
                    if (inbox_encode(net, j, &op, t))
                        return 1;
                }
            } else if (ev->kind == CAN_EV_ARBITRATION_LOST) {
                op.op = LSBUS_OP_ARBITRATION_LOST;
                if (inbox_encode(net, ev->node, &op, t))
                    return 1;
            }
        }
        if (count < BUS_EVENTS)
            return 0;
    }
}

/* Network._read_intervals: a countdown clock's next tick (qualifier Changed) */
static int read_intervals(NativeNetwork *net, double t)
{
    for (int32_t i = 0; i < net->n_terminals; i++) {
        const NetTerminal *term = &net->terminals[i];
        if (!term->countdown)
            continue;
        NetMember *c = &net->members[term->member];
        fmi3ValueReference vr = term->tx_clock;
        fmi3Float64 interval = 0.0;
        fmi3IntervalQualifier qualifier = fmi3IntervalNotYetKnown;
        int status = ((fmi3GetIntervalDecimalTYPE *)c->get_interval_decimal)(c->component, &vr, 1, &interval,
                                                                             &qualifier);
        if (check(net, term->member, NET_F_INTERVAL, status, t))
            return 1;
        if (qualifier == fmi3IntervalChanged) {
            if (!(interval >= 0) || !isfinite(interval)) {
                net->error_terminal = i;
                net->error_value = interval;
                return failed(net, NET_E_INTERVAL, term->member, NET_F_INTERVAL, 0, t);
            }
            if (!net->has_tick[i]) {
                net->has_tick[i] = 1;
                net->tick_order[i] = net->ticks_set++;
            }
            net->next_tick[i] = t + interval;
        }
    }
    return 0;
}

static int any_tick_due(const NativeNetwork *net, double t)
{
    for (int32_t i = 0; i < net->n_terminals; i++)
        if (net->has_tick[i] && net->next_tick[i] <= t + eps(t))
            return 1;
    return 0;
}

/* Network.event: the LS-BUS exchange at t, every member in Event Mode */
static int event(NativeNetwork *net, double t)
{
    int asked[NET_MAX_TERMINALS], due[NET_MAX_TERMINALS];
    net->time = t;
    for (int32_t i = 0; i < net->n_terminals; i++) {
        net->ticked[i] = 0.0;
        asked[i] = 1;
    }
    for (int iteration = 0; iteration < NET_MAX_ITERATIONS; iteration++) {
        for (int32_t i = 0; i < net->n_terminals; i++)
            due[i] = net->has_tick[i] && net->next_tick[i] <= t + eps(t);
        for (;;) {                                   /* the due Tx_Clocks set in the order their ticks were set */
            int32_t first = -1;
            for (int32_t i = 0; i < net->n_terminals; i++)
                if (due[i] && net->has_tick[i] && (first < 0 || net->tick_order[i] < net->tick_order[first]))
                    first = i;
            if (first < 0)
                break;
            if (set_clock(net, net->terminals[first].member, net->terminals[first].tx_clock, t))
                return 1;
            net->has_tick[first] = 0;
        }
        net->n_inbox = 0;
        for (int32_t i = 0; i < net->n_terminals; i++)
            net->inbox_length[i] = -1;
        for (int32_t i = 0; i < net->n_terminals; i++) {
            if (!asked[i] && !due[i])
                continue;
            const NetTerminal *term = &net->terminals[i];
            NetMember *c = &net->members[term->member];
            fmi3ValueReference vr = term->tx_clock;
            if (term->countdown) {
                if (!due[i])
                    continue;
            } else {
                fmi3Clock active = fmi3ClockInactive;
                if (check(net, term->member, NET_F_GET_CLOCK,
                          ((fmi3GetClockTYPE *)c->get_clock)(c->component, &vr, 1, &active), t))
                    return 1;
                if (!active)
                    continue;
            }
            net->ticked[i] = 1.0;
            vr = term->tx_data;
            size_t size = 0;
            fmi3Binary value = NULL;
            if (check(net, term->member, NET_F_GET_BINARY,
                      ((fmi3GetBinaryTYPE *)c->get_binary)(c->component, &vr, 1, &size, &value, 1), t))
                return 1;
            if (route(net, i, value, value != NULL ? size : 0, t))
                return 1;
        }
        if (net->composition == NET_INTEGRATED && bus_events(net, t))
            return 1;
        for (int32_t k = 0; k < net->n_inbox; k++) {
            int32_t j = net->inbox_order[k];
            const NetTerminal *term = &net->terminals[j];
            NetMember *c = &net->members[term->member];
            fmi3ValueReference vr = term->rx_data;
            size_t size = (size_t)net->inbox_length[j];
            fmi3Binary value = net->inbox[j];
            if (check(net, term->member, NET_F_SET_BINARY,
                      ((fmi3SetBinaryTYPE *)c->set_binary)(c->component, &vr, 1, &size, &value, 1), t))
                return 1;
            if (set_clock(net, term->member, term->rx_clock, t))
                return 1;
        }
        if (read_intervals(net, t))
            return 1;
        for (int32_t i = 0; i < net->n_terminals; i++)
            asked[i] = net->inbox_length[i] >= 0;
        if (net->n_inbox == 0 && !any_tick_due(net, t))
            return 0;
    }
    return failed(net, NET_E_ITERATIONS, -1, 0, 0, t);
}

/* ------------------------------------------------------------------------------------------- time */

static double next_event(const NativeNetwork *net, double after)
{
    double best = INFINITY, limit = after + eps(after);
    for (int32_t i = 0; i < net->n_terminals; i++)
        if (net->has_tick[i] && net->next_tick[i] > limit && net->next_tick[i] < best)
            best = net->next_tick[i];
    if (net->composition == NET_INTEGRATED) {
        double next = can_bus_next_event_time(net->bus);
        if (next >= 0 && next > limit && next < best)
            best = next;
    }
    return best;
}

static int is_due(const NativeNetwork *net, double t)
{
    if (any_tick_due(net, t))
        return 1;
    if (net->composition == NET_INTEGRATED) {
        double next = can_bus_next_event_time(net->bus);
        return 0 <= next && next <= t + eps(t);
    }
    return 0;
}

int lsbus_network_point(NativeNetwork *net, double t)
{
    return net->in_event ? event(net, t) : 0;
}

/* NetworkPartition.step: the members stepped together from event to event */
int lsbus_network_step(NativeNetwork *net, double time, double step)
{
    if (net->in_event && leave_event_mode(net, time))
        return 1;
    double end = time + step, t = time;
    while (t < end - eps(end)) {
        double next = next_event(net, t);
        double target = next < end ? next : end;
        int needs = 0;
        for (int32_t m = 0; m < net->n_members; m++) {
            NetMember *c = &net->members[m];
            fmi3Boolean *f = c->flags;
            int status = ((fmi3DoStepTYPE *)c->do_step)(c->component, t, target - t, fmi3True, &f[0], &f[1], &f[2],
                                                        &c->time_value);
            if (check(net, m, NET_F_DO_STEP, status, t))
                return 1;
            if (f[1])
                return failed(net, NET_E_TERMINATE, m, NET_F_DO_STEP, status, t);
            needs = f[0] || needs;
        }
        t = target;
        if (needs || is_due(net, t)) {
            if (enter_event_mode(net, t))
                return 1;
            if (t < end - eps(end) && (event(net, t) || leave_event_mode(net, t)))
                return 1;
        }
    }
    return 0;
}
