/* Private state of CanBusSimulation (plain data: saved with the FMU state). */
#ifndef CAN_BUS_SIMULATION_BINDING_H
#define CAN_BUS_SIMULATION_BINDING_H
#include <stdint.h>

#include "lsbus/can_bus.h"

typedef struct {
    can_bus bus;
    BinaryValue pending[16];      /* operations for each node, until its Tx_Clock ticks */
    int32_t configured[16];       /* the node sent CAN_BAUDRATE */
    uint32_t baud[16], data_baud[16];
    double reported[16];          /* the tick last reported by fmi3GetIntervalDecimal (-1: none) */
    int32_t running;              /* configuration complete: the bus transmits */
    double start;
    int32_t started;
    int32_t refused;
} ModelInternal;
#endif
