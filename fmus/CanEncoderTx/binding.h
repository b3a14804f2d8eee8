/* Private state of CanEncoderTx (plain data: saved with the FMU state). */
#ifndef CAN_ENCODER_TX_BINDING_H
#define CAN_ENCODER_TX_BINDING_H
#include <stdint.h>

typedef struct {
    uint64_t sample;          /* index of the next frame (its low byte is the sequence counter, all of it the MAC freshness) */
    uint64_t ticks;           /* period > 0: ticks start + k period already sent */
    double start;             /* time of the first step */
    int32_t started, event_needed, resend;
    int32_t pending;          /* Event Mode: frames due at this Tx_Clock tick, built from count at the first read */
    uint8_t last_frame[64];   /* the last frame sent (resent after Arbitration Lost with arbitration_lost = 2) */
    int32_t last_length;
    int32_t tec, rec, status; /* CanErrorState */
    uint8_t key[64];
    uint32_t key_length;
} ModelInternal;
#endif
