/* Cost per doStep of the stuck-measurement residual test (fmus/shared/stuck_residual.h) of the rigid slave
 * controllers: guard_window_step while q_s moves (every healthy moving loop) and while it stands still, and one
 * window end (g_s, M_s of the cft4 chain plus guard_window_decide). CPU time per call, median of 5. Not a test.
 * Built and run by benchmarks/residual_cost.py. */
#define _POSIX_C_SOURCE 199309L
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
typedef struct ModelInstance ModelInstance;
static long logged;
static void fmu_log_warning(ModelInstance *inst, const char *format, ...) { (void)inst; logged += format != NULL; }
static void fmu_log_error(ModelInstance *inst, const char *format, ...) { (void)inst; logged += format != NULL; }
#include "stuck_residual.h"
#include "rigid/robots.h"

static double cpu_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static int cmp(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

int main(void)
{
    Cft4Params p = cft4_slave_params_default();
    RigidModel model;
    TorqueGuard g;
    double q[4] = {0.1, 0.2, 0.3, 0.4}, tau[4] = {1, 2, 3, 4}, grav[4], M[16], runs[3][5], sink = 0;
    const double stuck_torque[4] = {60, 6, 9, 6};
    int r, k, i, calls = 2000000, ends = 200000;
    rigid_model_cft4(&p, &model);
    for (r = 0; r < 5; r++) {
        double t0;
        memset(&g, 0, sizeof g);
        t0 = cpu_now();
        for (k = 0; k < calls; k++) {   /* moving: q_s changes at every sample */
            q[k & 3] += 1e-6;
            sink += guard_window_step(&g, 4, k * 5e-4, q, tau, 0.2, 1);
            for (i = 0; i < 4; i++) g.last_q[GUARD_Q_S][i] = q[i];
            g.last_t = k * 5e-4;
            g.have_last = 1;
        }
        runs[0][r] = (cpu_now() - t0) / calls;
        t0 = cpu_now();
        for (k = 0; k < calls; k++) {   /* still: accumulating the window (never reaching its end) */
            sink += guard_window_step(&g, 4, g.last_t + 1e-9, q, tau, 1e9, 1);
            g.last_t += 1e-9;
        }
        runs[1][r] = (cpu_now() - t0) / calls;
        t0 = cpu_now();
        for (k = 0; k < ends; k++) {    /* a window end: g_s, M_s at q_s and the decision */
            rigid_gravity(&model, q, grav);
            rigid_mass_matrix(&model, q, M);
            g.win_m = g.win_a + 0.1;
            sink += guard_window_decide(NULL, &g, 4, g.win_a + 0.2, q, grav, M, stuck_torque);
        }
        runs[2][r] = (cpu_now() - t0) / ends;
    }
    for (i = 0; i < 3; i++) qsort(runs[i], 5, sizeof runs[i][0], cmp);
    (void)guard_reset; (void)guard_valid; (void)guard_clamp; (void)guard_step; (void)fmu_log_error;
    printf("{\"joints\": 4, \"moving_ns_per_step\": %.1f, \"still_ns_per_step\": %.1f, \"window_end_ns\": %.1f, "
           "\"sink\": %g}\n", 1e9 * runs[0][2], 1e9 * runs[1][2], 1e9 * runs[2][2], sink);
    return 0;
}
