/* A plain C FMI-LS-BUS importer for the LS-BUS FMUs (CanEncoderTx, CanEncoderRx, optionally CanBusSimulation):
 * loads their FMI 3 binaries, runs Tx -> Rx directly or through the bus (countdown Tx clocks) with Event Mode,
 * clocks and binaries, saves / serializes / restores the receiver's state once, and prints the receiver's
 * counters and last count. Used by the sanitizer, valgrind and cross-platform tests (tests/lsbus) and for the
 * cost per frame (benchmarks/bench_lsbus.py). Value references come on the command line (from modelDescription).
 *
 *   lsbus_host STEPS H  TX_LIB TX_TOKEN TX_COUNT TX_PERIOD TX_TERM  RX_LIB RX_TOKEN RX_RECEIVED RX_COUNT RX_TERM
 *              [BUS_LIB BUS_TOKEN BUS_TERM1]
 * TERM: the value reference of the terminal's Rx_Data (Rx_Clock, Tx_Data, Tx_Clock follow it). */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3FunctionTypes.h"
#include "portable.h"

typedef struct {
    SharedLibrary lib;
    fmi3Instance inst;
    fmi3InstantiateCoSimulationTYPE *instantiate;
    fmi3FreeInstanceTYPE *free_instance;
    fmi3EnterInitializationModeTYPE *enter_init;
    fmi3ExitInitializationModeTYPE *exit_init;
    fmi3EnterEventModeTYPE *enter_event;
    fmi3EnterStepModeTYPE *enter_step;
    fmi3UpdateDiscreteStatesTYPE *update;
    fmi3DoStepTYPE *do_step;
    fmi3GetBinaryTYPE *get_binary;
    fmi3SetBinaryTYPE *set_binary;
    fmi3GetClockTYPE *get_clock;
    fmi3SetClockTYPE *set_clock;
    fmi3GetIntervalDecimalTYPE *get_interval;
    fmi3SetInt32TYPE *set_int32;
    fmi3GetInt32TYPE *get_int32;
    fmi3SetFloat64TYPE *set_float64;
    fmi3TerminateTYPE *terminate;
    fmi3GetFMUStateTYPE *get_state;
    fmi3SetFMUStateTYPE *set_state;
    fmi3FreeFMUStateTYPE *free_state;
    fmi3SerializedFMUStateSizeTYPE *state_size;
    fmi3SerializeFMUStateTYPE *serialize;
    fmi3DeserializeFMUStateTYPE *deserialize;
} Fmu;

static int failures = 0;

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message)
{
    (void)env; (void)category;
    if (status >= fmi3Error) fprintf(stderr, "FMU error: %s\n", message ? message : "");
}

#define CHECK(call) do { if ((call) > fmi3Warning) { fprintf(stderr, "%s:%d: %s failed\n", __FILE__, __LINE__, #call); \
    failures++; exit(2); } } while (0)

#define LOAD(f, member, name) do { void *p_ = library_symbol((f)->lib, name); if (!p_) { \
    fprintf(stderr, "missing %s\n", name); exit(2); } memcpy(&(f)->member, &p_, sizeof p_); } while (0)

static void load(Fmu *f, const char *path, const char *token, const char *name)
{
    f->lib = library_open(path);
    if (!f->lib) { fprintf(stderr, "cannot load %s: %s\n", path, library_error()); exit(2); }
    LOAD(f, instantiate, "fmi3InstantiateCoSimulation"); LOAD(f, free_instance, "fmi3FreeInstance");
    LOAD(f, enter_init, "fmi3EnterInitializationMode"); LOAD(f, exit_init, "fmi3ExitInitializationMode");
    LOAD(f, enter_event, "fmi3EnterEventMode"); LOAD(f, enter_step, "fmi3EnterStepMode");
    LOAD(f, update, "fmi3UpdateDiscreteStates"); LOAD(f, do_step, "fmi3DoStep");
    LOAD(f, get_binary, "fmi3GetBinary"); LOAD(f, set_binary, "fmi3SetBinary");
    LOAD(f, get_clock, "fmi3GetClock"); LOAD(f, set_clock, "fmi3SetClock");
    LOAD(f, get_interval, "fmi3GetIntervalDecimal"); LOAD(f, set_int32, "fmi3SetInt32");
    LOAD(f, get_int32, "fmi3GetInt32"); LOAD(f, set_float64, "fmi3SetFloat64"); LOAD(f, terminate, "fmi3Terminate");
    LOAD(f, get_state, "fmi3GetFMUState"); LOAD(f, set_state, "fmi3SetFMUState"); LOAD(f, free_state, "fmi3FreeFMUState");
    LOAD(f, state_size, "fmi3SerializedFMUStateSize"); LOAD(f, serialize, "fmi3SerializeFMUState");
    LOAD(f, deserialize, "fmi3DeserializeFMUState");
    f->inst = f->instantiate(name, token, "", fmi3False, fmi3False, fmi3True, fmi3False, NULL, 0, NULL, logger, NULL);
    if (!f->inst) { fprintf(stderr, "cannot instantiate %s\n", name); exit(2); }
}

typedef struct { Fmu *from; unsigned from_term; Fmu *to; unsigned to_term; int countdown; } Link;

/* Moves active Tx_Data to the linked Rx_Data; due: countdown clocks to tick now. Returns 1 if anything moved. */
static int route(Link *links, int n, int *due)
{
    int i, moved = 0;
    for (i = 0; i < n; i++) {
        Link *l = &links[i];
        fmi3ValueReference tx_clock = l->from_term + 3, tx_data = l->from_term + 2;
        fmi3ValueReference rx_data = l->to_term, rx_clock = l->to_term + 1;
        fmi3Clock active = fmi3ClockInactive, tick = fmi3ClockActive;
        fmi3Binary value = NULL;
        size_t size = 0;
        if (l->countdown) {
            if (!due[i]) continue;
            CHECK(l->from->set_clock(l->from->inst, &tx_clock, 1, &tick));
            due[i] = 0;
            active = fmi3ClockActive;
        } else {
            CHECK(l->from->get_clock(l->from->inst, &tx_clock, 1, &active));
        }
        if (!active) continue;
        CHECK(l->from->get_binary(l->from->inst, &tx_data, 1, &size, &value, 1));
        CHECK(l->to->set_binary(l->to->inst, &rx_data, 1, &size, &value, 1));
        CHECK(l->to->set_clock(l->to->inst, &rx_clock, 1, &tick));
        moved = 1;
    }
    return moved;
}

static void event(Fmu **all, int nfmu, Link *links, int nlinks, int *due, double now, double *next_tick)
{
    int i, k;
    for (k = 0; k < 50 && route(links, nlinks, due); k++) {}
    for (i = 0; i < nlinks; i++) {
        if (links[i].countdown) {
            fmi3ValueReference clock = links[i].from_term + 3;
            fmi3Float64 interval = 0.0;
            fmi3IntervalQualifier q = fmi3IntervalNotYetKnown;
            CHECK(links[i].from->get_interval(links[i].from->inst, &clock, 1, &interval, &q));
            if (q == fmi3IntervalChanged) next_tick[i] = now + interval;
        }
    }
    for (i = 0; i < nfmu; i++) {
        fmi3Boolean a, b, c, d, e;
        fmi3Float64 t;
        CHECK(all[i]->update(all[i]->inst, &a, &b, &c, &d, &e, &t));
    }
    for (i = 0; i < nfmu; i++) CHECK(all[i]->enter_step(all[i]->inst));
}

int main(int argc, char **argv)
{
    Fmu tx, rx, bus, *all[3];
    Link links[4];
    int nfmu = 2, nlinks = 2, due[4] = {0, 0, 0, 0}, k, have_bus = argc >= 16;
    double next_tick[4] = {-1, -1, -1, -1}, h, now = 0.0, t0, elapsed;
    long steps;
    unsigned tx_count, tx_period, tx_term, rx_received, rx_count, rx_term, bus_term = 0;
    int32_t counters[8], last = 0;
    if (argc != 13 && argc != 16) {
        fprintf(stderr, "usage: lsbus_host STEPS H TX_LIB TX_TOKEN TX_COUNT TX_PERIOD TX_TERM RX_LIB RX_TOKEN "
                        "RX_RECEIVED RX_COUNT RX_TERM [BUS_LIB BUS_TOKEN BUS_TERM1]\n");
        return 2;
    }
    steps = atol(argv[1]); h = atof(argv[2]);
    tx_count = (unsigned)atoi(argv[5]); tx_period = (unsigned)atoi(argv[6]); tx_term = (unsigned)atoi(argv[7]);
    rx_received = (unsigned)atoi(argv[10]); rx_count = (unsigned)atoi(argv[11]); rx_term = (unsigned)atoi(argv[12]);
    load(&tx, argv[3], argv[4], "tx");
    load(&rx, argv[8], argv[9], "rx");
    all[0] = &tx; all[1] = &rx;
    if (have_bus) {
        bus_term = (unsigned)atoi(argv[15]);
        load(&bus, argv[13], argv[14], "bus");
        all[nfmu++] = &bus;
        links[0] = (Link){&tx, tx_term, &bus, bus_term, 0};
        links[1] = (Link){&bus, bus_term, &tx, tx_term, 1};
        links[2] = (Link){&rx, rx_term, &bus, bus_term + 4, 0};
        links[3] = (Link){&bus, bus_term + 4, &rx, rx_term, 1};
        nlinks = 4;
        {   /* frames at the sample period, not at every (clipped) step */
            fmi3ValueReference vr = tx_period;
            fmi3Float64 period = h;
            CHECK(tx.set_float64(tx.inst, &vr, 1, &period, 1));
        }
    } else {
        links[0] = (Link){&tx, tx_term, &rx, rx_term, 0};
        links[1] = (Link){&rx, rx_term, &tx, tx_term, 0};
    }
    for (k = 0; k < nfmu; k++) {
        CHECK(all[k]->enter_init(all[k]->inst, fmi3False, 0.0, 0.0, fmi3False, 0.0));
        CHECK(all[k]->exit_init(all[k]->inst));
    }
    event(all, nfmu, links, nlinks, due, now, next_tick);
    t0 = monotonic_seconds();
    for (k = 0; k < steps; k++) {
        double grid_end = (double)(k + 1) * h;
        int32_t value = 7 * k - 3;
        fmi3ValueReference vr = tx_count;
        CHECK(tx.set_int32(tx.inst, &vr, 1, &value, 1));
        while (now < grid_end - 1e-12) {
            double target = grid_end;
            int i, need = 0, any_due = 0;
            for (i = 0; i < nlinks; i++)
                if (links[i].countdown && next_tick[i] >= now - 1e-15 && next_tick[i] < target) target = next_tick[i];
            if (target > now) {
                for (i = 0; i < nfmu; i++) {
                    fmi3Boolean event_needed = fmi3False, terminate = fmi3False, early = fmi3False;
                    fmi3Float64 last_time = 0.0;
                    CHECK(all[i]->do_step(all[i]->inst, now, target - now, fmi3True, &event_needed, &terminate,
                                          &early, &last_time));
                    need |= event_needed;
                }
                now = target;
            }
            for (i = 0; i < nlinks; i++)
                if (links[i].countdown && next_tick[i] >= 0.0 && next_tick[i] <= now + 1e-15) {
                    due[i] = 1;
                    next_tick[i] = -1.0;
                    any_due = 1;
                }
            if (need || any_due) {
                for (i = 0; i < nfmu; i++) CHECK(all[i]->enter_event(all[i]->inst));
                event(all, nfmu, links, nlinks, due, now, next_tick);
            }
        }
        if (k == steps / 2) {   /* the receiver's state: get, serialize, deserialize, set, free */
            fmi3FMUState state = NULL, copy = NULL;
            size_t size = 0;
            fmi3Byte *blob;
            CHECK(rx.get_state(rx.inst, &state));
            CHECK(rx.state_size(rx.inst, state, &size));
            blob = (fmi3Byte *)malloc(size);
            CHECK(rx.serialize(rx.inst, state, blob, size));
            CHECK(rx.deserialize(rx.inst, blob, size, &copy));
            CHECK(rx.set_state(rx.inst, copy));
            CHECK(rx.free_state(rx.inst, &state));
            CHECK(rx.free_state(rx.inst, &copy));
            free(blob);
        }
    }
    elapsed = monotonic_seconds() - t0;
    {
        fmi3ValueReference vrs[8];
        for (k = 0; k < 8; k++) vrs[k] = rx_received + (unsigned)k;
        CHECK(rx.get_int32(rx.inst, vrs, 8, counters, 8));
        vrs[0] = rx_count;
        CHECK(rx.get_int32(rx.inst, vrs, 1, &last, 1));
    }
    printf("received %d corrupted %d lost %d duplicated %d reordered %d implausible %d foreign %d auth_errors %d "
           "last %d\n", counters[0], counters[1], counters[2], counters[3], counters[4], counters[5], counters[6],
           counters[7], last);
    fprintf(stderr, "us_per_step %.3f\n", 1e6 * elapsed / (double)steps);
    for (k = 0; k < nfmu; k++) {
        CHECK(all[k]->terminate(all[k]->inst));
        all[k]->free_instance(all[k]->inst);
        library_close(all[k]->lib);
    }
    return failures ? 1 : 0;
}
