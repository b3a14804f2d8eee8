#include "fmi/internal_rate.h"

#include <math.h>

#define RATE_TOLERANCE 1e-9          /* relative: h / P within this of an integer counts as a whole multiple */
#define MAX_INTERNAL_STEPS 1.0e6     /* per communication step (500 s at 0.5 ms): beyond this the call is refused, not run */

/* The integer nearest to x when x is within RATE_TOLERANCE (relative) of it, else -1. */
static double whole(double x)
{
    double n = floor(x + 0.5);
    return fabs(x - n) <= RATE_TOLERANCE * (n > 1.0 ? n : 1.0) ? n : -1.0;
}

static Status warn_unstable_step(ModelInstance *inst, double h, const char *function)
{
    if (!(MODEL_STABLE_STEP_MAX > 0.0) || !(h > MODEL_STABLE_STEP_MAX * (1.0 + RATE_TOLERANCE))) return STATUS_OK;
    fmu_log_warning(inst, "%s: communicationStepSize = %g s is above %g s, the largest step at which the default "
                          "gains keep the sampled loop stable (see the FMU documentation, `orchestrator tune`): "
                          "the loop may diverge", function, h, (double)MODEL_STABLE_STEP_MAX);
    return STATUS_WARNING;
}

Status internal_rate_do_step(ModelInstance *inst, double h, int new_step_size, const char *function)
{
    const double t = inst->s.time, start = inst->s.start_time;
    const double period = MODEL_INTERNAL_STEP(&inst->s.data);
    double multiple, origin, n, k;
    Status status = new_step_size ? warn_unstable_step(inst, h, function) : STATUS_OK, s;
    if (MODEL_INTERNAL_STEP_KIND == INTERNAL_STEP_NONE || !(period > 0.0)) {
        s = model_do_step(inst, t, h);
        return s > status ? s : status;
    }
    if (h / period > MAX_INTERNAL_STEPS) {
        fmu_log_error(inst, "%s: communicationStepSize = %g s would take more than %g internal steps of %s = %g s",
                      function, h, MAX_INTERNAL_STEPS, MODEL_INTERNAL_STEP_NAME, period);
        return STATUS_ERROR;
    }
    multiple = whole(h / period);
    origin = whole((t - start) / period);       /* the communication point on the internal grid start + k P */
    if (multiple >= 1.0 && origin >= 0.0) {
        for (k = 0; k < multiple; k++) {
            s = model_do_step(inst, start + (origin + k) * period, period);
            if (s > status) status = s;
            if (status >= STATUS_ERROR) return status;
        }
        return status;
    }
    if (MODEL_INTERNAL_STEP_KIND == INTERNAL_STEP_SERVO) {
        fmu_log_error(inst, "%s: communicationStepSize = %.17g s %s servo_period = %g s: the servo runs at its own "
                            "period, so use a step of k * servo_period (k = 1, 2, ...) or set servo_period to a "
                            "divisor of the step", function, h,
                      multiple >= 1.0 ? "is a multiple, but the communication point is not on the grid of"
                                      : "is not a whole multiple of", period);
        return STATUS_ERROR;
    }
    n = ceil(h / period * (1.0 - RATE_TOLERANCE));   /* max_step: equal internal steps no longer than P */
    if (n < 1.0) n = 1.0;
    for (k = 0; k < n; k++) {
        s = model_do_step(inst, t + k * (h / n), h / n);
        if (s > status) status = s;
        if (status >= STATUS_ERROR) return status;
    }
    return status;
}
