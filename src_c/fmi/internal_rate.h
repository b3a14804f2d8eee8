/* Internal rate of an FMU, independent of the communication step (fmus/fmubuild.py: servo_period, max_step). */
#ifndef FMI_INTERNAL_RATE_H
#define FMI_INTERNAL_RATE_H

#include "fmi/instance.h"

enum { INTERNAL_STEP_NONE = 0, INTERNAL_STEP_SERVO = 1, INTERNAL_STEP_MAXIMUM = 2 };

/* Advances the model from the FMU time over the communication step h in internal steps:
 *   servo_period P: h must be a whole multiple of P (relative tolerance 1e-9); model_do_step runs h / P times
 *                   with step P at the times start + k P of the FMU's internal grid;
 *   max_step P:     ceil(h / P) equal internal steps (at the grid times start + k P when h is a whole multiple
 *                   of P, so that any whole multiple gives the trajectory of stepping at P);
 *   none:           one model_do_step over h.
 * Logs a warning when h exceeds MODEL_STABLE_STEP_MAX (largest stable step of the default gains) the first
 * time that step size is used. Returns the model's status, or STATUS_ERROR with a logged message. */
Status internal_rate_do_step(ModelInstance *inst, double h, int new_step_size, const char *function);
#endif
