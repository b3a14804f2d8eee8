/* Unit tests of src_c/flex: feedback linearization, energy, trajectory, Routh-Hurwitz. */
#include "flex/flexible_joint.h"
#include "unit.h"

static const FlexJointParams MASTER = {0.5, 75.0, 2.0, 1.4, 1.0, 0.04, 9.81};

typedef struct { const FlexJointParams *p; double v; } LinearizedContext;

static void linearized_rhs(const void *ctx, double t, const double *x, double *dx)
{
    const LinearizedContext *c = (const LinearizedContext *)ctx;
    (void)t;
    flex_plant_derivatives(c->p, x, flex_linearizing_torque(c->p, x, c->v), dx);
}

/* With tau of (9), q'''' = v: q(t) is the quartic Taylor polynomial of the initial state. */
static void test_feedback_linearization(void)
{
    LinearizedContext ctx = {&MASTER, 0.3};
    double x[FLEX_NX] = {1.0, 0.2, 1.1, -0.1}, x0[FLEX_NX];
    double qdd0, qddd0, t = 0.0, h = 1e-4, T = 2.0, poly;
    Rk4Workspace w;
    int i;
    for (i = 0; i < FLEX_NX; i++) x0[i] = x[i];
    qdd0 = flex_link_accel(&MASTER, x0[FLEX_Q], x0[FLEX_THETA]);
    qddd0 = flex_link_jerk(&MASTER, x0[FLEX_Q], x0[FLEX_QD], x0[FLEX_THETAD]);
    for (i = 0; i < (int)(T / h + 0.5); i++) { rk4_step(linearized_rhs, &ctx, t, h, FLEX_NX, x, &w); t = (i + 1) * h; }
    poly = x0[FLEX_Q] + x0[FLEX_QD] * T + qdd0 * T * T / 2 + qddd0 * T * T * T / 6 + ctx.v * T * T * T * T / 24;
    CHECK_CLOSE(x[FLEX_Q], poly, 1e-8);
}

static void zero_torque_rhs(const void *ctx, double t, const double *x, double *dx)
{
    (void)t;
    flex_plant_derivatives((const FlexJointParams *)ctx, x, 0.0, dx);
}

static void test_energy_conservation(void)
{
    FlexJointParams p = MASTER;
    double x[FLEX_NX] = {1.0, 0.0, 1.3, 0.5}, e0, h = 1e-4;
    Rk4Workspace w;
    int i;
    p.B = 0.0;
    e0 = flex_energy(&p, x);
    for (i = 0; i < 100000; i++) rk4_step(zero_torque_rhs, &p, i * h, h, FLEX_NX, x, &w);
    /* RK4 local error ~ h^5 * omega^5 with omega ~ sqrt(K/M) ~ 15 rad/s: drift far below 1e-8 relative */
    CHECK_CLOSE(flex_energy(&p, x), e0, 1e-8 * fabs(e0) + 1e-10);
}

static void test_trajectory_derivatives(void)
{
    FlexTrajectory traj = {1.0, 0.5, 1.3};
    double d[5], dp[5], dm[5], t = 0.7, eps = 1e-5;
    int k;
    flex_trajectory(&traj, t, d);
    flex_trajectory(&traj, t + eps, dp);
    flex_trajectory(&traj, t - eps, dm);
    for (k = 0; k < 4; k++) CHECK_CLOSE((dp[k] - dm[k]) / (2 * eps), d[k + 1], 1e-8);
}

static void test_master_converges_to_trajectory(void)
{
    FlexMaster master = {MASTER, {1.0, 3.0, 6.0, 3.0}, {1.0, 0.5, 1.0}};
    double x[FLEX_NX] = {1.0, 0.0, 1.1, 0.0}, d[5], h = 5e-4;
    int i;
    for (i = 0; i < 60000; i++) {
        /* integrate with the torque re-evaluated at every stage through a local rhs */
        double k1[4], k2[4], k3[4], k4[4], s[4], t = i * h;
        int j;
        flex_plant_derivatives(&master.plant, x, flex_master_torque(&master, t, x), k1);
        for (j = 0; j < 4; j++) s[j] = x[j] + 0.5 * h * k1[j];
        flex_plant_derivatives(&master.plant, s, flex_master_torque(&master, t + 0.5 * h, s), k2);
        for (j = 0; j < 4; j++) s[j] = x[j] + 0.5 * h * k2[j];
        flex_plant_derivatives(&master.plant, s, flex_master_torque(&master, t + 0.5 * h, s), k3);
        for (j = 0; j < 4; j++) s[j] = x[j] + h * k3[j];
        flex_plant_derivatives(&master.plant, s, flex_master_torque(&master, t + h, s), k4);
        for (j = 0; j < 4; j++) x[j] += h / 6 * (k1[j] + 2 * k2[j] + 2 * k3[j] + k4[j]);
    }
    flex_trajectory(&master.traj, 60000 * h, d);
    /* the slowest pole of s^4+3s^3+6s^2+3s+1 is -0.277 +- 0.387j: after 30 s the initial error (order 1 in
     * e'', e''') has decayed by about exp(-0.277*30) = 2.5e-4 */
    CHECK_CLOSE(x[FLEX_Q], d[0], 3e-3);
}

static void test_hurwitz(void)
{
    double binom8[9] = {1, 8, 28, 56, 70, 56, 28, 8, 1};   /* (s+1)^8 */
    double stable3[4] = {1, 2, 1, 1};                       /* 2*1 > 1*1 */
    double unstable3[4] = {1, 1, 1, 2};                     /* 1*1 < 2 */
    double unstable2[3] = {1, -1, 1};
    FlexSlaveController c = {{0.4, 100, 5, 1, 1, 0.02, 9.81}, {65, 40, 10, 4}, {40, 700, 4000, 1000}, {1, 5, 1, 5}};
    double lam[9];
    CHECK(polynomial_is_hurwitz(binom8, 8));
    CHECK(polynomial_is_hurwitz(stable3, 3));
    CHECK(!polynomial_is_hurwitz(unstable3, 3));
    CHECK(!polynomial_is_hurwitz(unstable2, 2));
    flex_lambda_coefficients(&c, lam);
    CHECK_CLOSE(lam[8], 65.0 * 1000.0, 0.0);
    CHECK(polynomial_is_hurwitz(lam, 8));  /* the paper's §8 gains */
}

int main(void)
{
    test_feedback_linearization();
    test_energy_conservation();
    test_trajectory_derivatives();
    test_master_converges_to_trajectory();
    test_hurwitz();
    return UNIT_DONE();
}
