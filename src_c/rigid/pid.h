/* Independent joint PID of the master robot (seed rigid_master_slave_coordination §5, Table 2), sampled with
 * period h:   tau = Kp (q_d - q) + Kd (q_d' - q') + Ki * integral(q_d - q).
 *
 * Sampling: at sample k the output uses the integral accumulated over the previous samples,
 *   tau_k = sat(Kp e_k + Kd ed_k + Ki I_k),   I_{k+1} = clamp(I_k + h e_k)     (forward-Euler integral).
 * Anti-windup, both optional per joint (a limit <= 0 disables it):
 *   - output clamping: |tau_k| <= tau_max;
 *   - conditional integration: while the output is clamped, the integral is not advanced in the direction
 *     that drives the output further into the limit;
 *   - integral clamping: |I| <= integral_max (in m*s or rad*s). */
#ifndef RIGID_PID_H
#define RIGID_PID_H
#include "rigid/serial_chain.h"

typedef struct {
    int n;
    double Kp[RIGID_MAX_DOF], Kd[RIGID_MAX_DOF], Ki[RIGID_MAX_DOF];
    double tau_max[RIGID_MAX_DOF];       /* output limit, <= 0: none */
    double integral_max[RIGID_MAX_DOF];  /* integral limit, <= 0: none */
} PidGains;

typedef struct {
    double integral[RIGID_MAX_DOF];      /* integral of e = q_d - q */
} PidState;

PidState pid_state_zero(void);

/* e = q_d - q, ed = q_d' - q' (n entries). Writes tau (n entries) and the state after the sample (next may
 * alias state). */
void pid_step(const PidGains *gains, const PidState *state, const double *e, const double *ed, double h,
              double *tau, PidState *next);
#endif
