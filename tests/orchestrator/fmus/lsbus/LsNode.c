/* LsNode: a small FMI 3 Co-Simulation CAN node with one FMI-LS-BUS network terminal `CanBus` (Tx_Data,
 * Tx_Clock, Rx_Data, Rx_Clock), for the orchestrator's LS-BUS importer tests. Written from the text of
 * FMI-LS-BUS 1.0 (operations: 4-byte op code, 4-byte total length, arguments, little endian).
 *
 * Tx: with COUNTDOWN undefined, Tx_Clock is a triggered output clock: every doStep that reaches a multiple of
 * `period` (0: every doStep) ends with eventHandlingNeeded, and in that event Tx_Clock is active; with COUNTDOWN
 * defined, Tx_Clock is a countdown input clock whose interval `period` the importer reads with
 * fmi3GetIntervalDecimal; with LATE_INTERVAL also defined, the interval is known only after fmi3UpdateDiscreteStates
 * of the event (qualifier NotYetKnown before, like a bus FMU that evaluates its inputs there). The frame (CAN Transmit, id `frame_id`, 4 data bytes = `value` little endian) is built
 * when Tx_Data is read, from the inputs set in that event. `send` = false: the node never sends.
 * Rx: every CAN Transmit with id `rx_id` (-1: any id) sets `received_value` and `rx_time` and counts `received`;
 * Confirm counts `confirmed`, Bus Error `bus_errors`; a malformed buffer is an fmi3Error with a message. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

enum { VR_TIME, VR_VALUE, VR_FRAME_ID, VR_RX_ID, VR_SEND, VR_PERIOD, VR_RECEIVED_VALUE, VR_RECEIVED,
       VR_CONFIRMED, VR_BUS_ERRORS, VR_RX_TIME, VR_TX_DATA, VR_TX_CLOCK, VR_RX_DATA, VR_RX_CLOCK, VR_COUNT };

#define MAX_DATA 2048

typedef struct {
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback log;
    int event_mode_used, in_event_mode;
    double time, next_send;
    int value, frame_id, rx_id, send, received_value, received, confirmed, bus_errors;
    double period, rx_time;
    int tx_active, tx_read, interval_reported, updated;
    unsigned char tx[MAX_DATA];
    size_t n_tx;
    unsigned char rx[MAX_DATA];
    size_t n_rx;
    int rx_clock;
} Node;

static void logf_(Node *n, fmi3Status status, const char *text)
{
    if (n->log)
        n->log(n->environment, status, status == fmi3OK ? "info" : "error", text);
}

static unsigned u32(const unsigned char *p) { return p[0] | p[1] << 8 | p[2] << 16 | (unsigned)p[3] << 24; }
static void put32(unsigned char *p, unsigned v) { p[0] = v; p[1] = v >> 8; p[2] = v >> 16; p[3] = v >> 24; }

/* the operations of Rx_Data, once Rx_Clock ticked */
static fmi3Status process_rx(Node *n)
{
    size_t at = 0;
    char text[160];
    if (!n->rx_clock)
        return fmi3OK;
    n->rx_clock = 0;
    while (at < n->n_rx) {
        unsigned code, total;
        if (n->n_rx - at < 8) {
            snprintf(text, sizeof text, "Rx_Data: %zu bytes left at offset %zu, a header needs 8", n->n_rx - at, at);
            logf_(n, fmi3Error, text);
            return fmi3Error;
        }
        code = u32(n->rx + at);
        total = u32(n->rx + at + 4);
        if (total < 8 || total > n->n_rx - at) {
            snprintf(text, sizeof text, "Rx_Data: Total Length %u at offset %zu does not fit", total, at);
            logf_(n, fmi3Error, text);
            return fmi3Error;
        }
        if (code == 0x10 && total >= 16) {                 /* CAN Transmit: ID, Ide, Rtr, DataLength, Data */
            unsigned id = u32(n->rx + at + 8), length = n->rx[at + 14] | n->rx[at + 15] << 8;
            if (n->rx_id < 0 || id == (unsigned)n->rx_id) {
                unsigned char d[4] = {0, 0, 0, 0};
                memcpy(d, n->rx + at + 16, length < 4 ? length : 4);
                n->received_value = (int)u32(d);
                n->received++;
                n->rx_time = n->time;
            }
        } else if (code == 0x20) {
            n->confirmed++;
        } else if (code == 0x31) {
            n->bus_errors++;
        }
        at += total;
    }
    n->n_rx = 0;
    return fmi3OK;
}

static void build_tx(Node *n)
{
    unsigned char *p = n->tx;
    put32(p, 0x10);
    put32(p + 4, 20);
    put32(p + 8, (unsigned)n->frame_id);
    p[12] = 0;              /* Ide */
    p[13] = 0;              /* Rtr */
    p[14] = 4;
    p[15] = 0;
    put32(p + 16, (unsigned)n->value);
    n->n_tx = 20;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String resources, fmi3Boolean visible,
                                         fmi3Boolean logging_on, fmi3Boolean event_mode_used,
                                         fmi3Boolean early_return_allowed, const fmi3ValueReference required[],
                                         size_t n_required, fmi3InstanceEnvironment environment,
                                         fmi3LogMessageCallback log_message,
                                         fmi3IntermediateUpdateCallback intermediate_update)
{
    Node *n = (Node *)calloc(1, sizeof *n);
    (void)name; (void)token; (void)resources; (void)visible; (void)logging_on; (void)early_return_allowed;
    (void)required; (void)n_required; (void)intermediate_update;
    if (!n)
        return NULL;
    n->environment = environment;
    n->log = log_message;
    n->event_mode_used = event_mode_used;
    n->frame_id = 0x101;
    n->rx_id = -1;
    n->send = 1;
    n->period = 0.0;
    return n;
}

void fmi3FreeInstance(fmi3Instance instance) { free(instance); }
const char *fmi3GetVersion(void) { return fmi3Version; }
fmi3Status fmi3SetDebugLogging(fmi3Instance i, fmi3Boolean on, size_t n, const fmi3String c[])
{ (void)i; (void)on; (void)n; (void)c; return fmi3OK; }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean tolerance_defined, fmi3Float64 tolerance,
                                       fmi3Float64 start, fmi3Boolean stop_defined, fmi3Float64 stop)
{
    Node *n = (Node *)instance;
    (void)tolerance_defined; (void)tolerance; (void)stop_defined; (void)stop;
    n->time = start;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    Node *n = (Node *)instance;
    n->next_send = n->time + n->period;
    n->in_event_mode = n->event_mode_used;     /* FMI 3: with event mode, Event Mode follows initialization */
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    ((Node *)instance)->in_event_mode = 1;
    ((Node *)instance)->updated = 0;
    return fmi3OK;
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance)
{
    Node *n = (Node *)instance;
    fmi3Status status = process_rx(n);
    n->in_event_mode = 0;
    n->tx_active = 0;
    n->tx_read = 0;
    return status;
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *need_update, fmi3Boolean *terminate,
                                    fmi3Boolean *nominals, fmi3Boolean *values, fmi3Boolean *next_defined,
                                    fmi3Float64 *next_time)
{
    Node *n = (Node *)instance;
    *need_update = fmi3False;
    *terminate = fmi3False;
    *nominals = fmi3False;
    *values = fmi3False;
    *next_defined = fmi3False;
    *next_time = 0.0;
    n->updated = 1;
    return process_rx(n);
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 t, fmi3Float64 h, fmi3Boolean no_set_prior,
                      fmi3Boolean *event_handling_needed, fmi3Boolean *terminate_simulation,
                      fmi3Boolean *early_return, fmi3Float64 *last_successful_time)
{
    Node *n = (Node *)instance;
    (void)no_set_prior;
    *event_handling_needed = fmi3False;
    *terminate_simulation = fmi3False;
    *early_return = fmi3False;
    if (n->in_event_mode) {
        logf_(n, fmi3Error, "fmi3DoStep in Event Mode");
        return fmi3Error;
    }
    n->time = t + h;
    *last_successful_time = n->time;
#ifndef COUNTDOWN
    if (n->send && n->event_mode_used && n->time >= n->next_send - 1e-9 * (1.0 + n->period)) {
        n->tx_active = 1;
        *event_handling_needed = fmi3True;
        while (n->next_send <= n->time + 1e-9 * (1.0 + n->period))
            n->next_send += n->period > 0 ? n->period : h;
    }
#endif
    return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 v[], size_t nv)
{
    Node *n = (Node *)instance;
    process_rx(n);
    for (size_t i = 0; i < nvr && i < nv; i++) {
        if (vr[i] == VR_TIME) v[i] = n->time;
        else if (vr[i] == VR_PERIOD) v[i] = n->period;
        else if (vr[i] == VR_RX_TIME) v[i] = n->rx_time;
        else return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 v[],
                          size_t nv)
{
    Node *n = (Node *)instance;
    for (size_t i = 0; i < nvr && i < nv; i++) {
        if (vr[i] == VR_PERIOD && v[i] >= 0) n->period = v[i];
        else return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Int32 v[], size_t nv)
{
    Node *n = (Node *)instance;
    process_rx(n);
    for (size_t i = 0; i < nvr && i < nv; i++) {
        switch (vr[i]) {
        case VR_VALUE: v[i] = n->value; break;
        case VR_FRAME_ID: v[i] = n->frame_id; break;
        case VR_RX_ID: v[i] = n->rx_id; break;
        case VR_RECEIVED_VALUE: v[i] = n->received_value; break;
        case VR_RECEIVED: v[i] = n->received; break;
        case VR_CONFIRMED: v[i] = n->confirmed; break;
        case VR_BUS_ERRORS: v[i] = n->bus_errors; break;
        default: return fmi3Error;
        }
    }
    return fmi3OK;
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 v[],
                        size_t nv)
{
    Node *n = (Node *)instance;
    for (size_t i = 0; i < nvr && i < nv; i++) {
        if (vr[i] == VR_VALUE) n->value = v[i];
        else if (vr[i] == VR_FRAME_ID && v[i] >= 0 && v[i] <= 0x7FF) n->frame_id = v[i];
        else if (vr[i] == VR_RX_ID) n->rx_id = v[i];
        else return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Boolean v[],
                          size_t nv)
{
    Node *n = (Node *)instance;
    for (size_t i = 0; i < nvr && i < nv; i++) {
        if (vr[i] == VR_SEND) v[i] = n->send;
        else return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Boolean v[],
                          size_t nv)
{
    Node *n = (Node *)instance;
    for (size_t i = 0; i < nvr && i < nv; i++) {
        if (vr[i] == VR_SEND) n->send = v[i];
        else return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, size_t sizes[],
                         fmi3Binary v[], size_t nv)
{
    Node *n = (Node *)instance;
    for (size_t i = 0; i < nvr && i < nv; i++) {
        if (vr[i] != VR_TX_DATA) return fmi3Error;
        if (!n->tx_read) {
            if (n->tx_active) build_tx(n);
            else n->n_tx = 0;
            n->tx_read = 1;
        }
        v[i] = n->tx;
        sizes[i] = n->n_tx;
    }
    return fmi3OK;
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const size_t sizes[],
                         const fmi3Binary v[], size_t nv)
{
    Node *n = (Node *)instance;
    for (size_t i = 0; i < nvr && i < nv; i++) {
        if (vr[i] != VR_RX_DATA || sizes[i] > MAX_DATA || (sizes[i] && !v[i])) return fmi3Error;
        memcpy(n->rx, v[i], sizes[i]);
        n->n_rx = sizes[i];
    }
    return fmi3OK;
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Clock v[])
{
    Node *n = (Node *)instance;
    for (size_t i = 0; i < nvr; i++) {
#ifndef COUNTDOWN
        if (vr[i] != VR_TX_CLOCK) return fmi3Error;
        v[i] = n->tx_active && !n->tx_read;       /* an output clock is reported once */
#else
        (void)n; (void)vr; (void)v;
        return fmi3Error;
#endif
    }
    return fmi3OK;
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock v[])
{
    Node *n = (Node *)instance;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] == VR_RX_CLOCK) {
            if (v[i]) n->rx_clock = 1;
        }
#ifdef COUNTDOWN
        else if (vr[i] == VR_TX_CLOCK) {
            if (v[i] && n->send) { n->tx_active = 1; n->tx_read = 0; n->interval_reported = 0; }
        }
#endif
        else return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  fmi3Float64 v[], fmi3IntervalQualifier q[])
{
    Node *n = (Node *)instance;
    for (size_t i = 0; i < nvr; i++) {
#ifdef COUNTDOWN
        if (vr[i] != VR_TX_CLOCK) return fmi3Error;
#ifdef LATE_INTERVAL
        if (!n->updated) { q[i] = fmi3IntervalNotYetKnown; continue; }
#endif
        v[i] = n->period;
        q[i] = n->interval_reported || !n->send ? fmi3IntervalUnchanged : fmi3IntervalChanged;
        n->interval_reported = 1;
#else
        (void)n; (void)vr; (void)v; (void)q;
        return fmi3Error;
#endif
    }
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance) { (void)instance; return fmi3OK; }
fmi3Status fmi3Reset(fmi3Instance instance) { (void)instance; return fmi3Error; }

/* ---------------------------------------------------------------- not supported */
#define REFUSED(i) do { logf_((Node *)(i), fmi3Error, "not supported"); return fmi3Error; } while (0)
#define NUMERIC_REFUSED(Name, ctype)                                                                          \
    fmi3Status fmi3Get##Name(fmi3Instance i, const fmi3ValueReference vr[], size_t n, ctype v[], size_t m)    \
    { (void)vr; (void)n; (void)v; (void)m; REFUSED(i); }                                                      \
    fmi3Status fmi3Set##Name(fmi3Instance i, const fmi3ValueReference vr[], size_t n, const ctype v[], size_t m) \
    { (void)vr; (void)n; (void)v; (void)m; REFUSED(i); }
NUMERIC_REFUSED(Float32, fmi3Float32)
NUMERIC_REFUSED(Int8, fmi3Int8)
NUMERIC_REFUSED(UInt8, fmi3UInt8)
NUMERIC_REFUSED(Int16, fmi3Int16)
NUMERIC_REFUSED(UInt16, fmi3UInt16)
NUMERIC_REFUSED(UInt32, fmi3UInt32)
NUMERIC_REFUSED(Int64, fmi3Int64)
NUMERIC_REFUSED(UInt64, fmi3UInt64)
NUMERIC_REFUSED(String, fmi3String)

#include "fmi3_refused.inc"
