/* Private state of CanEncoderRx (plain data: saved with the FMU state). */
#ifndef CAN_ENCODER_RX_BINDING_H
#define CAN_ENCODER_RX_BINDING_H
#include <stdint.h>

typedef struct {
    int64_t last_n;           /* sample index of the newest valid frame (-1: none) */
    uint8_t seen[32];         /* bit (n mod 256): sample n arrived, for n in (last_n - 256, last_n] */
    uint8_t gap[32];          /* bit (n mod 256): sample n was counted lost */
    double last_valid;        /* time of the newest valid frame (start time before the first) */
    double last_plausible;    /* time the last used counts arrived */
    int32_t has_counts, started;
    int32_t tec, rec, status;
    uint8_t key[64];
    uint32_t key_length;
} ModelInternal;
#endif
