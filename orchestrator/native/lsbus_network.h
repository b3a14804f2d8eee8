/* One FMI-LS-BUS network stepped by the native loop (lsbus_network.c): the importer's event sequence of
 * orchestrator/lsbus/network.py, call for call, for the three compositions (direct, bus FMU, integrated bus on
 * src_c/lsbus/can_bus.c). Python fills the structure (orchestrator/_clib.py NativeNetwork). */
#ifndef LSBUS_NETWORK_H
#define LSBUS_NETWORK_H
#include <stdint.h>

#include "fmi3FunctionTypes.h"

#include "../../src_c/lsbus/can_bus.h"

#define NET_MAX_TERMINALS 32     /* nodes + bus FMU terminals */
#define NET_MAX_MEMBERS 32
#define NET_INBOX_BYTES 4096     /* Rx_Data of one terminal in one hand-over */
#define NET_MAX_ITERATIONS 64    /* network.py MAX_ITERATIONS */

enum { NET_DIRECT = 0, NET_BUS_FMU = 1, NET_INTEGRATED = 2 };

/* What failed (NativeNetwork.error); Python words it as network.py does. */
enum {
    NET_OK = 0,
    NET_E_STATUS = 1,        /* an FMI call returned above Warning: function, status */
    NET_E_TERMINATE = 2,     /* terminateSimulation in doStep / updateDiscreteStates */
    NET_E_DISCRETE = 3,      /* still needs discrete-state updates after NET_MAX_ITERATIONS */
    NET_E_ITERATIONS = 4,    /* Tx_Clocks still active after NET_MAX_ITERATIONS hand-overs */
    NET_E_DECODE = 5,        /* Tx_Data not LS-BUS operations the importer reads: code (lsbus_result), offset */
    NET_E_BUS = 6,           /* the integrated bus refused: code (can_bus_result / lsbus_result) */
    NET_E_INTERVAL = 7,      /* a countdown interval < 0 or not finite: value */
    NET_E_INBOX = 8          /* more than NET_INBOX_BYTES of Rx_Data for one terminal */
};

/* FMI functions of the calls, for the error (NativeNetwork.error_function) */
enum { NET_F_ENTER_EVENT = 0, NET_F_ENTER_STEP, NET_F_UPDATE, NET_F_GET_CLOCK, NET_F_SET_CLOCK, NET_F_GET_BINARY,
       NET_F_SET_BINARY, NET_F_INTERVAL, NET_F_DO_STEP };

typedef void (*NetFunction)(void);

typedef struct {
    void *component;                     /* fmi3Instance */
    NetFunction enter_event_mode, enter_step_mode, update_discrete_states, get_clock, set_clock, get_binary,
        set_binary, get_interval_decimal, do_step;
    fmi3Boolean flags[8];                /* shared by doStep and updateDiscreteStates, as network.py Fmi3Calls */
    fmi3Float64 time_value;
} NetMember;

typedef struct {
    int32_t member;                      /* index into NativeNetwork.members */
    int32_t countdown;                   /* Tx_Clock a countdown input clock (else a triggered output clock) */
    int32_t partner;                     /* direct / bus FMU: the terminal its Tx_Data goes to, -1: none */
    fmi3ValueReference tx_data, tx_clock, rx_data, rx_clock;
} NetTerminal;

typedef struct {
    int32_t composition;                 /* NET_DIRECT, NET_BUS_FMU, NET_INTEGRATED */
    int32_t n_nodes;                     /* the network's own terminals (the bus FMU's come after them) */
    int32_t n_terminals, n_members;
    NetTerminal terminals[NET_MAX_TERMINALS];
    NetMember members[NET_MAX_MEMBERS];
    can_bus *bus;                        /* NET_INTEGRATED: the bus Python owns (orchestrator/lsbus/bus.py) */
    double *ticked;                      /* n_terminals recorded Tx_Clock columns (1: ticked at the last event) */
    /* state */
    int32_t in_event;
    int32_t has_tick[NET_MAX_TERMINALS];
    double next_tick[NET_MAX_TERMINALS];
    uint64_t tick_order[NET_MAX_TERMINALS];   /* insertion order of the ticks (network.py's dict order) */
    uint64_t ticks_set;
    double time;
    int64_t frames, delivered;
    /* the failure */
    int32_t error, error_member, error_terminal, error_function, error_status, error_code;
    double error_time, error_value;
    /* one hand-over's Rx_Data (inbox order: network.py's dict order) */
    int32_t n_inbox;
    int32_t inbox_order[NET_MAX_TERMINALS];
    int32_t inbox_length[NET_MAX_TERMINALS];
    uint8_t inbox[NET_MAX_TERMINALS][NET_INBOX_BYTES];
} NativeNetwork;

/* The event at a communication point (NetworkChannel.send): runs if the network is in Event Mode. 0 or 1. */
int lsbus_network_point(NativeNetwork *net, double t);

/* NetworkPartition.step(time, step): 0, or 1 with net->error set. */
int lsbus_network_step(NativeNetwork *net, double time, double step);

#endif
