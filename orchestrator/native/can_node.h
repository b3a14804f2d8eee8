/* can_node: the hot path of one `orchestrator hil` node process in C (orchestrator/can/hil.py, realtime.py).
 *
 * Per communication point, inside the native stepping loop (stepper.c): the routes sent here sample, encode
 * and fault-inject as can_channel.c does, and their due frames go onto the bus's UDP multicast socket (opened
 * by python-can) as python-can's udp_multicast writes them (a msgpack map, can/interfaces/udp_multicast/
 * utils.py pack_message), so python-can tools and Python-path nodes interoperate; the routes received here
 * drain the socket (own looped-back frames dropped, unknown ids counted as foreign, as bus.NodeTransport) and
 * judge each frame as route.RouteReceiver. Pacing as realtime.Pacer: absolute deadlines origin + phase + n*h
 * on CLOCK_MONOTONIC (clock_nanosleep TIMER_ABSTIME, never spinning), wake-up and work per point, misses.
 * Tx/Rx frames go into a log buffer Python writes after the run. Never allocates, never prints. */
#ifndef ROBOSYNC_CAN_NODE_H
#define ROBOSYNC_CAN_NODE_H

#include <stdint.h>

#include "can_channel.h"

#define CAN_NODE_MAX_KEYS 32         /* frame keys (id, extended) this node sends or receives */
#define CAN_NODE_INBOX 256           /* frames one receiving route may collect between two of its points (a node
                                      * stalled for 100 ms at a 0.5 ms period: 200; early ones wait there too) */
#define CAN_NODE_WIRE 512            /* bytes of one packed frame (about 220 for 64 data bytes) */

typedef struct {
    int32_t length, fd;
    uint8_t data[CAN_MAX_BYTES];
} CanFrame;

typedef struct {
    double time;                     /* the run's clock (as the Python path stamps frames) */
    uint32_t frame_id;
    int32_t extended, fd, is_rx, length;
    uint8_t data[CAN_MAX_BYTES];
} CanLogEntry;

typedef struct {
    /* configuration (filled by orchestrator/can/native_channel.py) */
    int32_t socket_fd;               /* the bus's socket; -1: none (frames counted and logged only) */
    int32_t connected;               /* 1: send() on a connected socket (tests), 0: sendto the group */
    int32_t paced;                   /* 1: wall clock and sleeping; 0: simulation time t0 + n*h, no sleeping */
    int32_t bus_fd;                  /* the bus carries CAN FD (python-can's fd flag) */
    int32_t n_keys;
    uint32_t key_id[CAN_NODE_MAX_KEYS];
    int32_t key_extended[CAN_NODE_MAX_KEYS];
    int32_t key_own[CAN_NODE_MAX_KEYS];      /* sent by this node: its looped-back copies are dropped */
    int32_t key_receives[CAN_NODE_MAX_KEYS]; /* a route received here collects it (inbox[key]) */
    uint32_t group_address;          /* IPv4 group, network byte order */
    int32_t port;
    int64_t origin_ns, phase_ns, step_ns;    /* CLOCK_MONOTONIC of step 0, this node's phase, the period */
    int64_t wake_margin_ns;          /* sleep until this long before a deadline, then stay awake until it */
    double start_time;
    int64_t total_steps;
    double *wake, *work;             /* per point (total_steps + 1): s after the origin; NULL when not paced */
    CanLogEntry *log;                /* NULL: no log */
    int64_t log_capacity;
    /* state */
    int32_t started;
    int64_t n_log, log_lost, misses;
    int64_t sent, received, foreign, send_errors, inbox_lost;
    int32_t inbox_length[CAN_NODE_MAX_KEYS];
    CanFrame inbox[CAN_NODE_MAX_KEYS][CAN_NODE_INBOX];
} NativeNode;

/* One decoded udp_multicast message (the fields the adapter reads). */
typedef struct {
    uint32_t frame_id;
    int32_t extended, remote, error, fd, length;
    uint8_t data[CAN_MAX_BYTES];
} CanWireMessage;

/* python-can's udp_multicast packing of a data frame; returns the byte count (0 if `capacity` is short). */
int32_t can_wire_pack(const CanWireMessage *m, double timestamp, uint8_t *out, int32_t capacity);

/* 0 and `m` filled if `in` is such a message (any key order, extra keys ignored), else -1. */
int can_wire_unpack(const uint8_t *in, int32_t length, CanWireMessage *m);

/* The run's clock at point n: the wall clock (paced) or t0 + n*h. */
double can_node_now(const NativeNode *node, int64_t n, double t0, double h);

/* A route's send and receive at point `step`, at `now` (as can_route_transfer, across processes). */
int can_node_route(NativeNode *node, NativeRoute *r, int64_t step, double now, const double *values,
                   double *positions, int *delivered);

/* Pacing: before point 0 (sleep until it), after the transfers of point n (work, miss), before stepping from
 * point n (sleep until the deadline of n + 1, its wake-up). No-ops when not paced. */
void can_node_start(NativeNode *node);
void can_node_end_point(NativeNode *node, int64_t n);
void can_node_sleep(NativeNode *node, int64_t n);

#endif
