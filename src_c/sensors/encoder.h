/* Incremental encoder model: positions quantized to an integer number of counts. */
#ifndef SENSORS_ENCODER_H
#define SENSORS_ENCODER_H
#include <stdint.h>

/* Encoder counts for position x with `resolution` units per count; 0 when resolution <= 0 (ideal sensor).
 * Counts saturate at the int32 range; a NaN position gives 0 and is never converted to int (encoder_measure
 * returns it unchanged, so the FMU's divergence check reports it). */
int32_t encoder_count(double x, double resolution);

/* The measured position: count * resolution, or x itself for an ideal sensor (resolution <= 0). */
double encoder_measure(double x, double resolution);

/* Resolution of an encoder with `pulses_per_rev` pulses (quadrature: 4 counts per pulse) on a shaft turning
 * `gear_ratio` times per unit of joint motion (rad or m): units per count. */
double encoder_resolution_from_ppr(double pulses_per_rev, double gear_ratio);
#endif
