/* Residual test of the stuck-measurement monitor for the rigid slave controllers (torque_limit.md, "Residual
 * test"): a still q_s whose torque the model's static balance cannot explain. Included after torque_guard.h. */
#ifndef STUCK_RESIDUAL_H
#define STUCK_RESIDUAL_H
#include "torque_guard.h"

/* Residual test of a still slave measurement (rigid controllers; torque_limit.md, "Residual test").
 * While q_s stays bitwise still from sample a on, the true position stays inside one encoder cell of width
 * quantum_k (the smallest nonzero change of q_s_k seen: an upper bound of the resolution). For samples a < m < b,
 * x(a)/(m-a) - x(m) (1/(m-a) + 1/(b-m)) + x(b)/(b-m) = int_a^b K(s) x''(s) ds with K the tent 0 -> 1 (at m) -> 0,
 * int K = (b-a)/2: the K-weighted mean acceleration is below A_k = 2 quantum_k (1/(m-a) + 1/(b-m)) / (b-a)
 * (8 quantum / T^2 for m in the middle). With M q'' + c + g + f = tau, the K-mean of tau - g_s(q_s) then stays
 * within the bound of guard_window_decide; a mean beyond it means q_s does not follow the torque. */
#define GUARD_MODEL_TOL 0.5   /* the controller's M_s, g_s within 50 % of the plant's (scenarios: 15-20 %) */

static void guard_window_open(TorqueGuard *g, int n, double t)
{
    int i;
    for (i = 0; i < n; i++) g->win_p1[i] = g->win_q0[i] = g->win_q1[i] = 0.0;
    g->win_a = t;
    g->win_m = t;
    g->win_mid = 0;
    g->win_open = 1;
}

/* At the start of each doStep, before guard_step (it reads the previous point). tau: outputs at t, held over the
 * coming interval; active = 0 (timeout off, safe behaviour) closes the window. Returns 1 when a window of
 * stuck_timeout with q_s still ends at t: the caller then evaluates g_s, M_s at q_s for guard_window_decide. */
static int guard_window_step(TorqueGuard *g, int n, double t, const double *q_s, const double *tau,
                             double stuck_timeout, int active)
{
    int i, still = g->have_last, done = 0;
    double t0 = g->last_t;
    for (i = 0; i < n && g->have_last; i++) {
        double dq = fabs(q_s[i] - g->last_q[GUARD_Q_S][i]);
        if (dq != 0.0) still = 0;
        if (dq > 0.0 && isfinite(dq) && (g->quantum[i] == 0.0 || dq < g->quantum[i])) g->quantum[i] = dq;
    }
    for (i = 0; i < n && active; i++) active = g->quantum[i] > 0.0;   /* every joint has moved once */
    if (!active || !(stuck_timeout > 0.0)) {
        g->win_open = 0;
    } else if (!still || !g->win_open) {
        guard_window_open(g, n, t);
    } else if (t > t0) {
        double a = g->win_a, m = g->win_m;
        for (i = 0; i < n; i++) {   /* tau held at last_tau over [t0, t] */
            if (!g->win_mid) {
                g->win_p1[i] += g->last_tau[i] * 0.5 * ((t - a) * (t - a) - (t0 - a) * (t0 - a));
            } else {
                g->win_q0[i] += g->last_tau[i] * (t - t0);
                g->win_q1[i] += g->last_tau[i] * 0.5 * ((t - m) * (t - m) - (t0 - m) * (t0 - m));
            }
        }
        if (!g->win_mid && t - a >= 0.5 * stuck_timeout) {
            for (i = 0; i < n; i++) g->win_p1[i] /= t - a;
            g->win_m = t;
            g->win_mid = 1;
        } else if (g->win_mid && t - a >= stuck_timeout * (1.0 - 1e-9)) {
            done = 1;
        }
    }
    for (i = 0; i < n; i++) g->last_tau[i] = tau[i];
    return done;
}

/* The end of a window at t (= b): grav = g_s(q_s), M = M_s(q_s) (n x n row-major), tau_static_j the torque the
 * model cannot explain at rest (friction breakaway, unmodelled loads). Joint j is stuck when the K-mean of
 * tau_j - grav_j exceeds tau_static_j + TOL |grav_j| + (1 + TOL) sum_k |M_jk| A_k; the next window starts at t.
 * Returns 1 (safe mode, logged) when some joint is. */
static int guard_window_decide(ModelInstance *inst, TorqueGuard *g, int n, double t, const double *q_s,
                               const double *grav, const double *M, const double *tau_static)
{
    double a = g->win_a, m = g->win_m, acc[RIGID_MAX_DOF], worst = 1.0, worst_r = 0.0, worst_b = 0.0;
    int i, k, joint = -1;
    for (k = 0; k < n; k++) acc[k] = 2.0 * g->quantum[k] * (1.0 / (m - a) + 1.0 / (t - m)) / (t - a);
    for (i = 0; i < n; i++) {
        double r = (g->win_p1[i] + g->win_q0[i] - g->win_q1[i] / (t - m)) / (0.5 * (t - a)) - grav[i];
        double b = tau_static[i] + GUARD_MODEL_TOL * fabs(grav[i]);
        for (k = 0; k < n; k++) b += (1.0 + GUARD_MODEL_TOL) * fabs(M[i * n + k]) * acc[k];
        if (b > 0.0 && fabs(r) > worst * b) {
            worst = fabs(r) / b;
            worst_r = r;
            worst_b = b;
            joint = i;
        }
    }
    guard_window_open(g, n, t);
    if (joint < 0) return 0;
    fmu_log_warning(inst, "t = %g: q_s (slave position) still since t = %g while the mean torque of joint %d is %g "
                          "off the model's static balance, beyond its bound %g (a motion within one count cannot "
                          "absorb it): measurement stuck, entering safe mode (observers frozen, torque ramped to "
                          "the holding torque)", t, a, joint + 1, worst_r, worst_b);
    g->stuck = 1;
    g->stuck_joint = joint;
    g->stuck_signal = GUARD_Q_S;
    g->stuck_value = q_s[joint];
    g->win_open = 0;
    return 1;
}
#endif
