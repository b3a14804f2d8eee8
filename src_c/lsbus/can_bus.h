/* One CAN bus timing model, shared by CanBusSimulation.fmu and the orchestrator's integrated bus (ctypes):
 * frame bit length per the ISO 11898-1 frame layout, and a bus with arbitration, confirmation, seeded error
 * injection and load accounting. Pure C: no malloc, no I/O, no FMI. Contract: src_c/lsbus/README.md. */
#ifndef CAN_BUS_H
#define CAN_BUS_H
#include <stddef.h>
#include <stdint.h>

#include "lsbus_ops.h"

/* Exported from the native library (Makefile: -DLSBUS_API=...), hidden inside an FMU. */
#ifndef LSBUS_API
#define LSBUS_API
#endif

#define CAN_BUS_MAX_NODES 16
#define CAN_BUS_QUEUE_CAPACITY 64
#define CAN_BUS_DEFAULT_MAX_ATTEMPTS 16

/* A classic or FD data (or classic remote) frame. */
typedef struct {
    uint32_t id;
    uint8_t ide;                 /* 29-bit identifier */
    uint8_t rtr;                 /* classic remote frame (no data field; length = requested DLC's bytes) */
    uint8_t fd;                  /* CAN FD frame */
    uint8_t brs;                 /* FD: bit-rate switch (data phase at the data baud rate) */
    uint8_t esi;                 /* FD: error state indicator */
    uint16_t length;             /* data bytes: <= 8 classic, an FD length (0..8,12,..,64) for FD */
    uint8_t data[64];
} can_frame;

/* The bit length of a frame, SOF to the end of the 3-bit intermission, stuff bits included. */
typedef struct {
    uint32_t total;              /* nominal + data */
    uint32_t nominal;            /* bits at the nominal (arbitration) rate */
    uint32_t data;               /* bits at the data rate (FD with BRS: ESI .. last CRC bit), else 0 */
    uint32_t stuff;              /* dynamic stuff bits (and, FD, fixed stuff bits) */
    uint32_t crc;                /* the CRC sequence sent (CRC-15, -17 or -21) */
} can_frame_bits;

/* Result codes beyond lsbus_ops.h's (negative). */
enum can_bus_result {
    CAN_BUS_E_FRAME = -20,       /* a frame the model does not have (length, id range, FD flags) */
    CAN_BUS_E_NODE = -21,        /* node index out of range */
    CAN_BUS_E_QUEUE_FULL = -22,  /* CAN_BUS_QUEUE_CAPACITY frames wait already */
    CAN_BUS_E_BUS_OFF = -23,     /* the node reported BUS_OFF: it must not transmit */
    CAN_BUS_E_TIME = -24         /* time going backwards, or not finite */
};

/* Bit length of `f`; 0 on success, CAN_BUS_E_FRAME if f is not a frame of the model. */
LSBUS_API int can_frame_bit_length(const can_frame *f, can_frame_bits *out);

/* Seconds on the bus: nominal / baud_rate + data / data_baud_rate (data_baud_rate 0: baud_rate).
 * baud_rate 0 = ideal bus: 0 s. */
LSBUS_API double can_frame_duration(const can_frame_bits *bits, uint32_t baud_rate, uint32_t data_baud_rate);

/* The CRC registers of ISO 11898-1 over `nbits` bits of `bits` (one bit per byte, 0/1). */
LSBUS_API uint32_t can_crc_bits(const uint8_t *bits, size_t nbits, int width, uint32_t init);

/* Event produced by the bus for the importer / bus FMU to turn into operations. */
enum can_bus_event_kind {
    CAN_EV_DELIVERED = 1,        /* frame went through: Confirm to `node`, the Transmit to every other node */
    CAN_EV_BUS_ERROR = 2,        /* error on the attempt: Bus Error to `node` (Is Sender) and the others */
    CAN_EV_ARBITRATION_LOST = 3, /* `node` lost arbitration and asked for DISCARD_AND_NOTIFY: frame dropped */
    CAN_EV_DROPPED = 4           /* `node`'s frame given up after max_attempts failed attempts */
};

typedef struct {
    int32_t kind;                /* enum can_bus_event_kind */
    int32_t node;                /* the sender */
    uint8_t error_code;          /* CAN_EV_BUS_ERROR: enum lsbus_error_code */
    uint8_t pad[3];
    uint32_t attempt;            /* 1 = first transmission */
    double time;                 /* end of the frame on the bus (or the arbitration instant) */
    double start;                /* start of the frame on the bus (SOF) */
    can_frame frame;
} can_bus_event;

typedef struct {
    can_frame frame;
    double queued;               /* submission time */
    uint64_t order;              /* submission order (tie-break) */
    uint32_t attempt;
    int32_t node;
} can_bus_pending;

typedef struct {
    /* configuration (set by can_bus_init, changeable between calls) */
    uint32_t baud_rate, data_baud_rate;          /* bit/s; baud_rate 0 = ideal (no transmission time) */
    double error_probability;                    /* per attempt: P(bit error seen by the sender) */
    uint32_t max_attempts;                       /* attempts before a frame is dropped (>= 1) */
    int32_t nodes;                               /* nodes on the bus, 1..CAN_BUS_MAX_NODES */
    uint8_t arbitration_lost_behavior[CAN_BUS_MAX_NODES];   /* enum lsbus_arbitration_lost_behavior */
    uint8_t status[CAN_BUS_MAX_NODES];                       /* enum lsbus_status_kind */
    /* state */
    uint64_t rng;                                /* splitmix64 state */
    double now;                                  /* time of the last advance */
    double free_at;                              /* the bus is idle from this time on */
    int32_t busy;                                /* a frame is on the bus: `current` */
    can_bus_pending current;
    double current_start, current_end;
    int32_t current_error;                       /* the current attempt will fail */
    uint32_t current_bits;                       /* its bit length */
    uint32_t waiting;
    can_bus_pending queue[CAN_BUS_QUEUE_CAPACITY];
    uint64_t submitted;
    /* accounting */
    double busy_time;                            /* seconds the bus carried frames (errored attempts too) */
    uint64_t bits;                               /* bits on the bus */
    uint64_t delivered, bus_errors, arbitration_lost, dropped;
} can_bus;

/* Resets the bus: nodes 1..16, seed of the error draws. Returns 0 or CAN_BUS_E_NODE. */
LSBUS_API int can_bus_init(can_bus *bus, int32_t nodes, uint32_t baud_rate, uint32_t data_baud_rate,
                 double error_probability, uint64_t seed);

/* A node's Transmit at time t (>= the last advance). The frame waits for the next arbitration. */
LSBUS_API int can_bus_submit(can_bus *bus, double t, int32_t node, const can_frame *frame);

/* Configuration / Status operations of a node. */
LSBUS_API int can_bus_set_arbitration_lost_behavior(can_bus *bus, int32_t node, uint8_t behavior);
LSBUS_API int can_bus_set_status(can_bus *bus, int32_t node, uint8_t status);

/* Runs the bus up to time t: completes frames ending at or before t, arbitrates among waiting frames whenever
 * the bus is idle. Writes up to `capacity` events in time order; returns their number, or a negative result.
 * If the events did not fit, the bus stops at the last event written: call again with the same t. */
LSBUS_API int can_bus_advance(can_bus *bus, double t, can_bus_event *events, int capacity);

/* Time of the next event the bus will produce without new input: the end of the frame on the bus, or the
 * arbitration instant of waiting frames; a negative value if the bus is idle with nothing waiting. */
LSBUS_API double can_bus_next_event_time(const can_bus *bus);

/* Bus load over [0, t]: busy_time / t (0 for t <= 0). Counts only frames completed by the last advance. */
LSBUS_API double can_bus_load(const can_bus *bus, double t);

/* The uniform draw in [0, 1) that decides an attempt's error: splitmix64, top 53 bits (exposed for tests). */
LSBUS_API double can_bus_draw(uint64_t *state);

/* The frame of a CAN or CAN FD Transmit operation (as lsbus_decode gives it); CAN_BUS_E_FRAME for any other
 * operation or more than 64 data bytes. */
LSBUS_API int can_frame_from_op(const lsbus_op *op, can_frame *f);

/* The CAN (FD) Transmit operation of a frame; op->data points into f. */
LSBUS_API void can_frame_to_op(const can_frame *f, lsbus_op *op);

/* sizeof(can_bus), sizeof(can_bus_event), sizeof(can_frame), for ctypes. */
LSBUS_API size_t can_bus_sizeof(void);
LSBUS_API size_t can_bus_event_sizeof(void);
LSBUS_API size_t can_frame_sizeof(void);

#endif
