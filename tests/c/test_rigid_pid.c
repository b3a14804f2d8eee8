/* Unit tests of src_c/rigid/pid: the sampled PID law, its anti-windup, and the arm2 master loop (robots.md
 * gains) tracking its trajectory. */
#include "rigid/defaults.h"
#include "rigid/pid.h"
#include "rigid/robots.h"
#include "rigid/trajectory.h"
#include "numerics/rk4.h"
#include "sensors/encoder.h"
#include "unit.h"
#include <string.h>

static PidGains gains_2(double kp, double kd, double ki)
{
    PidGains g;
    memset(&g, 0, sizeof g);
    g.n = 2;
    g.Kp[0] = g.Kp[1] = kp;
    g.Kd[0] = g.Kd[1] = kd;
    g.Ki[0] = g.Ki[1] = ki;
    return g;
}

/* unsaturated: tau_k = Kp e + Kd ed + Ki * (k h e) for a constant error (forward-Euler integral) */
static void test_linear_law(void)
{
    PidGains g = gains_2(400, 40, 100);
    PidState s = pid_state_zero();
    double e[2] = {0.01, -0.02}, ed[2] = {0.5, 0.1}, tau[2], h = 5e-4;
    int k, i;
    for (k = 0; k < 100; k++) {
        pid_step(&g, &s, e, ed, h, tau, &s);
        for (i = 0; i < 2; i++) CHECK_CLOSE(tau[i], 400 * e[i] + 40 * ed[i] + 100 * (k * h * e[i]), 1e-12);
    }
    for (i = 0; i < 2; i++) CHECK_CLOSE(s.integral[i], 100 * h * e[i], 1e-15);
}

static void test_anti_windup(void)
{
    PidGains g = gains_2(400, 0, 100);
    PidState s = pid_state_zero();
    double e[2] = {1.0, -1.0}, ed[2] = {0, 0}, tau[2], h = 5e-4;
    int k;
    g.tau_max[0] = g.tau_max[1] = 300.0;   /* Kp e = 400 > 300: saturated from the first sample */
    for (k = 0; k < 1000; k++) pid_step(&g, &s, e, ed, h, tau, &s);
    CHECK_CLOSE(tau[0], 300.0, 0.0);
    CHECK_CLOSE(tau[1], -300.0, 0.0);
    /* conditional integration: the integral did not wind up while saturated */
    CHECK_CLOSE(s.integral[0], 0.0, 0.0);
    CHECK_CLOSE(s.integral[1], 0.0, 0.0);
    /* the error reverses: the output leaves saturation at once */
    e[0] = -0.1;
    pid_step(&g, &s, e, ed, h, tau, &s);
    CHECK_CLOSE(tau[0], -40.0, 1e-12);
    /* integral clamp */
    g.tau_max[0] = 0.0;
    g.integral_max[0] = 0.002;
    s = pid_state_zero();
    e[0] = 1.0;
    for (k = 0; k < 100; k++) pid_step(&g, &s, e, ed, h, tau, &s);
    CHECK_CLOSE(s.integral[0], 0.002, 0.0);
}

/* arm2 master: M q'' + C q' + g = tau_PID, held over each 0.5 ms sample, plant by RK4 (2 substeps) */
typedef struct { const RigidModel *m; const RigidFriction *friction; double tau[4]; } PlantContext;

static void plant_rhs(const void *ctx, double t, const double *x, double *dx)
{
    const PlantContext *c = (const PlantContext *)ctx;
    (void)t;
    dx[0] = x[2];
    dx[1] = x[3];
    rigid_forward_dynamics(c->m, c->friction, x, x + 2, c->tau, dx + 2);
}

static void plant4_rhs(const void *ctx, double t, const double *x, double *dx)
{
    const PlantContext *c = (const PlantContext *)ctx;
    int i;
    (void)t;
    for (i = 0; i < 4; i++) dx[i] = x[4 + i];
    rigid_forward_dynamics(c->m, c->friction, x, x + 4, c->tau, dx + 4);
}

/* cft4 master: Table 2 PID sampled at 2 kHz (velocity: true, or backward difference of the encoder position),
 * plant with friction (14), RK4 with 2 substeps, tracking (15) through the inverse kinematics from Table 4. */
static double run_cft4_master(int difference_velocity, double t_end, double t_from, double worst_joint[4])
{
    Cft4Params p = cft4_master_params_default();
    Cft4Kinematics kin = cft4_kinematics(&p);
    Cft4Trajectory tr = cft4_trajectory_default();
    PidGains g = cft4_master_pid_gains_default();
    PidState s = pid_state_zero();
    RigidModel m;
    PlantContext c;
    Rk4Workspace w;
    double x[8] = {0}, res[4], q_prev[4], qs_hat_unused[4], q_slave_unused[4], h = 5e-4, worst = 0.0;
    int k, i, steps = (int)(t_end / h + 0.5);
    rigid_model_cft4(&p, &m);
    cft4_encoder_resolution(&p, res);
    cft4_initial_positions(x, q_slave_unused, qs_hat_unused);
    c.m = &m;
    c.friction = &p.friction;
    for (i = 0; i < 4; i++) { q_prev[i] = encoder_measure(x[i], res[i]); worst_joint[i] = 0.0; }
    for (k = 0; k < steps; k++) {
        double t = k * h, qd[4], vd[4], ad[4], e[4], ed[4];
        if (cft4_desired_joint(&tr, &kin, t, qd, vd, ad) != RIGID_OK) return INFINITY;
        for (i = 0; i < 4; i++) {
            double q_meas = encoder_measure(x[i], res[i]);
            double v = difference_velocity ? (q_meas - q_prev[i]) / h : x[4 + i];
            e[i] = qd[i] - q_meas;
            ed[i] = vd[i] - v;
            q_prev[i] = q_meas;
            if (t >= t_from) worst_joint[i] = fmax(worst_joint[i], fabs(qd[i] - x[i]));
        }
        pid_step(&g, &s, e, ed, h, c.tau, &s);
        rk4_integrate(plant4_rhs, &c, t, h, 2, 8, x, &w);
        if (!isfinite(x[0])) return INFINITY;
    }
    for (i = 0; i < 4; i++) worst = fmax(worst, worst_joint[i]);
    return worst;
}

static void test_cft4_master_sampled(void)
{
    double wt[4], wd[4], et = run_cft4_master(0, 5.0, 2.5, wt), ed = run_cft4_master(1, 5.0, 2.5, wd);
    printf("cft4 master, Table 2 PID at 2 kHz, max |q_d - q| over 2.5..5 s per joint:\n"
           "  true velocity  %.3g %.3g %.3g %.3g\n  difference     %.3g %.3g %.3g %.3g\n",
           wt[0], wt[1], wt[2], wt[3], wd[0], wd[1], wd[2], wd[3]);
    /* stable at 2 kHz with either velocity signal (docs/cft4_surrogate.md): errors bounded after the transient */
    CHECK(isfinite(et) && isfinite(ed));
    CHECK(et < 0.05);
    CHECK(ed < 0.05);
}

static void test_arm2_master_tracking(void)
{
    Arm2Params p = arm2_master_params_default();
    RigidModel m;
    PidGains g = arm2_master_pid_gains_default();
    PidState s = pid_state_zero();
    PlantContext c = {0, 0, {0, 0, 0, 0}};
    Rk4Workspace w;
    double x[4], qd_ref[2], vd_ref[2], ad_ref[2], e[2], ed[2], h = 5e-4, worst = 0.0;
    int k, i, steps = 40000;
    rigid_model_arm2(&p, &m);
    c.m = &m;
    arm2_desired_joint(ARM2_TRAJECTORY_OMEGA, 0.0, x, qd_ref, ad_ref);
    x[2] = x[3] = 0.0;
    for (k = 0; k < steps; k++) {
        double t = k * h;
        arm2_desired_joint(ARM2_TRAJECTORY_OMEGA, t, qd_ref, vd_ref, ad_ref);
        for (i = 0; i < 2; i++) { e[i] = qd_ref[i] - x[i]; ed[i] = vd_ref[i] - x[2 + i]; }
        if (t >= 10.0) worst = fmax(worst, fmax(fabs(e[0]), fabs(e[1])));
        pid_step(&g, &s, e, ed, h, c.tau, &s);
        rk4_integrate(plant_rhs, &c, t, h, 2, 4, x, &w);
    }
    printf("arm2 master PID: max |q_d - q| over 10..20 s = %.3g rad\n", worst);
    CHECK(isfinite(worst));
    /* no gravity compensation: the static error scale is |g|/Kp ~ 0.02 rad; the loop must stay within it */
    CHECK(worst < 0.05);
}

int main(void)
{
    test_linear_law();
    test_anti_windup();
    test_arm2_master_tracking();
    test_cft4_master_sampled();
    return UNIT_DONE();
}
