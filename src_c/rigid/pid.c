#include "rigid/pid.h"

PidState pid_state_zero(void)
{
    PidState s;
    int i;
    for (i = 0; i < RIGID_MAX_DOF; i++) s.integral[i] = 0.0;
    return s;
}

static double clamp_abs(double x, double limit)
{
    if (!(limit > 0.0)) return x;
    if (x > limit) return limit;
    if (x < -limit) return -limit;
    return x;
}

void pid_step(const PidGains *gains, const PidState *state, const double *e, const double *ed, double h,
              double *tau, PidState *next)
{
    int i;
    for (i = 0; i < gains->n; i++) {
        double integral = state->integral[i];
        double raw = gains->Kp[i] * e[i] + gains->Kd[i] * ed[i] + gains->Ki[i] * integral;
        double out = clamp_abs(raw, gains->tau_max[i]);
        /* conditional integration: no integration that pushes a clamped output further out */
        int winding = out != raw && ((raw > 0.0 && gains->Ki[i] * e[i] > 0.0) || (raw < 0.0 && gains->Ki[i] * e[i] < 0.0));
        tau[i] = out;
        if (!winding) integral += h * e[i];
        next->integral[i] = clamp_abs(integral, gains->integral_max[i]);
    }
}
