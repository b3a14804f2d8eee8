/* Actuator limit and stuck-measurement monitor of every slave controller (rigid and flexible roles).
 *
 * Limit: the output is clamped to |tau_j| <= tau_max_j (tau_max_j = 0: no limit); a warning is logged the first
 * time joint j saturates after a reset. The observers are given the torque actually commanded (the roles say how).
 *
 * Monitor: at each communication point t_k, for joint j and signal s in {q_s, q_m}, the time spent at the limit
 * since the sample last changed restarts at 0 when s_j(t_k) != s_j(t_{k-1}) (bitwise) and otherwise grows by
 * t_k - t_{k-1} when |tau_j| was at its limit at t_{k-1} and at t_k. It counts intervals at the limit, not only
 * an unbroken one: a controller fed frozen measurements may swing its torque from one limit to the other (the
 * flexible ones alone do, every 0.08 s), and any interval at the limit with no motion is evidence that the
 * position does not follow the torque. When it reaches stuck_timeout (> 0) the controller
 * enters the safe behaviour of sensor_fault (observers frozen, torque ramped to the holding torque), raises
 * safe_mode and logs which joint and signal; it leaves when that sample differs from its frozen value, or on
 * reset. A healthy joint at its limit accelerates, so its position moves within a few samples. */
#ifndef TORQUE_GUARD_H
#define TORQUE_GUARD_H
#include <math.h>
#include <string.h>
#include "torque_guard_state.h"

static const char *const guard_signal_name[GUARD_SIGNALS] = {"q_s (slave position)", "q_m (master position)"};

static void guard_reset(TorqueGuard *g)
{
    memset(g, 0, sizeof *g);
}

static int guard_flag(int x)
{
    return x == 0 || x == 1;
}

/* A restored FMU state's monitor (model_check_parameters): flags 0/1, indices in range, times finite. */
static int guard_valid(ModelInstance *inst, const TorqueGuard *g, int n)
{
    int i, s, ok = guard_flag(g->have_last) && guard_flag(g->stuck) && g->stuck_signal >= 0 &&
                   g->stuck_signal < GUARD_SIGNALS && g->stuck_joint >= 0 && g->stuck_joint < n &&
                   isfinite(g->last_t) && isfinite(g->stuck_value) && guard_flag(g->win_open) &&
                   guard_flag(g->win_mid) && isfinite(g->win_a) && isfinite(g->win_m);
    for (i = 0; i < n && ok; i++) {
        ok = guard_flag(g->saturated[i]) && guard_flag(g->last_saturated[i]) && guard_flag(g->warned[i]) &&
             isfinite(g->quantum[i]) && g->quantum[i] >= 0.0 && isfinite(g->last_tau[i]) &&
             isfinite(g->win_p1[i]) && isfinite(g->win_q0[i]) && isfinite(g->win_q1[i]);
        for (s = 0; s < GUARD_SIGNALS && ok; s++)
            ok = isfinite(g->last_q[s][i]) && isfinite(g->still_time[s][i]) && g->still_time[s][i] >= 0.0;
    }
    if (!ok) fmu_log_error(inst, "the stuck-measurement monitor's state is invalid (a forged FMU state?)");
    return ok;
}

/* Clamps tau to the limit; deficit_j = tau_j(clamped) - tau_j(demanded); saturated_j = 1 at the limit. */
static void guard_clamp(TorqueGuard *g, int n, const double *tau_max, double *tau, double *deficit)
{
    int i;
    for (i = 0; i < n; i++) {
        double demanded = tau[i];
        g->saturated[i] = 0;
        if (deficit) deficit[i] = 0.0;
        if (!(tau_max[i] > 0.0)) continue;
        if (tau[i] > tau_max[i]) tau[i] = tau_max[i];
        if (tau[i] < -tau_max[i]) tau[i] = -tau_max[i];
        g->saturated[i] = fabs(demanded) >= tau_max[i];
        if (deficit && tau[i] != demanded) deficit[i] = tau[i] - demanded;
    }
}

/* Called at the start of each doStep, with the inputs and the outputs of communication point t. Logs the
 * first saturation of each joint; returns 1 while the monitor holds the controller in safe mode. */
static int guard_step(ModelInstance *inst, TorqueGuard *g, int n, double t, const double *q_s, const double *q_m,
                      const double *tau, const double *tau_max, double stuck_timeout)
{
    const double *q[GUARD_SIGNALS];
    int i, s;
    q[GUARD_Q_S] = q_s;
    q[GUARD_Q_M] = q_m;
    for (i = 0; i < n; i++)
        if (g->saturated[i] && !g->warned[i]) {
            fmu_log_warning(inst, "t = %g: joint %d saturates: tau[%d] = %g held at tau_max[%d] = %g (not logged "
                                  "again for this joint until reset)", t, i + 1, i + 1, tau[i], i + 1, tau_max[i]);
            g->warned[i] = 1;
        }
    if (g->stuck && q[g->stuck_signal][g->stuck_joint] != g->stuck_value) {
        fmu_log_warning(inst, "t = %g: %s of joint %d moves again: leaving safe mode", t,
                        guard_signal_name[g->stuck_signal], g->stuck_joint + 1);
        g->stuck = 0;
    }
    for (s = 0; s < GUARD_SIGNALS; s++)
        for (i = 0; i < n; i++) {
            if (!g->have_last || q[s][i] != g->last_q[s][i])
                g->still_time[s][i] = 0.0;
            else if (g->saturated[i] && g->last_saturated[i])
                g->still_time[s][i] += t - g->last_t;
            if (!g->stuck && stuck_timeout > 0.0 && g->still_time[s][i] >= stuck_timeout) {
                fmu_log_warning(inst, "t = %g: joint %d at its torque limit for %g s while %s stays at %.17g: "
                                      "measurement stuck, entering safe mode (observers frozen, torque ramped to "
                                      "the holding torque)", t, i + 1, g->still_time[s][i], guard_signal_name[s],
                                q[s][i]);
                g->stuck = 1;
                g->stuck_joint = i;
                g->stuck_signal = s;
                g->stuck_value = q[s][i];
            }
        }
    for (i = 0; i < n; i++) {
        g->last_q[GUARD_Q_S][i] = q_s[i];
        g->last_q[GUARD_Q_M][i] = q_m[i];
        g->last_saturated[i] = g->saturated[i];
    }
    g->last_t = t;
    g->have_last = 1;
    return g->stuck;
}

#endif
