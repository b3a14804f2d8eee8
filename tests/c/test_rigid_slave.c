/* Unit tests of src_c/rigid/slave_controller: observers (4), (6), estimates (8), control (2).
 * References: the arm2 closed form of spec robots.md written out here, the identity q^mdd = d/dt(q^sd - e^d),
 * and the paper's claims (exact convergence for a resting master; bounded errors that shrink as Kp grows). */
#include "rigid/defaults.h"
#include "rigid/robots.h"
#include "rigid/sampled.h"
#include "rigid/slave_controller.h"
#include "rigid/trajectory.h"
#include "numerics/rk4.h"
#include "sensors/encoder.h"
#include "test_rigid_util.h"
#include "unit.h"
#include <string.h>

#define NMAX RIGID_MAX_DOF

static RigidSlaveGains gains_uniform(double kp, double kd, double lp1, double lp2)
{
    RigidSlaveGains g;
    int i;
    for (i = 0; i < NMAX; i++) { g.Kp[i] = kp; g.Kd[i] = kd; g.Lp1[i] = lp1; g.Lp2[i] = lp2; }
    return g;
}

/* Table 3 of the paper */
static RigidSlaveGains gains_table3(void)
{
    RigidSlaveGains g = gains_uniform(8000, 100, 500, 100000);
    g.Kp[0] = 10000;
    g.Kd[0] = 1200;
    return g;
}

static double rel_diff(double a, double b) { return fabs(a - b) / (1.0 + fabs(a) + fabs(b)); }

/* (8): the closed form equals d/dt (q^sd - e^d) from the observer right-hand sides */
static void test_qmdd_identity(void)
{
    Arm2Params a = arm2_slave_params_default();
    Cft4Params c = cft4_slave_params_default();
    RigidModel models[2];
    RigidSlaveGains gains[2];
    int k, trial, i;
    rigid_model_arm2(&a, &models[0]);
    rigid_model_cft4(&c, &models[1]);
    gains[0] = gains_uniform(400, 40, 50, 2000);
    gains[1] = gains_table3();
    lcg_state = 21u;
    for (k = 0; k < 2; k++) {
        const RigidModel *m = &models[k];
        int n = m->n;
        for (trial = 0; trial < 50; trial++) {
            double z[4 * NMAX], qm[NMAX], qs[NMAX], dz[4 * NMAX], qmd[NMAX], qmdd[NMAX];
            random_vector(4 * n, -1, 1, z);
            random_vector(n, -2, 2, qm);
            random_vector(n, -2, 2, qs);
            CHECK(rigid_slave_observer_derivatives(m, &gains[k], z, qm, qs, dz) == RIGID_OK);
            CHECK(rigid_slave_estimates(m, &gains[k], z, qm, qs, qmd, qmdd) == RIGID_OK);
            for (i = 0; i < n; i++) {
                CHECK(rel_diff(qmdd[i], dz[3 * n + i] - dz[n + i]) < 1e-12);
                CHECK_CLOSE(qmd[i], z[3 * n + i] - z[n + i], 0.0);
            }
        }
    }
}

/* ---- arm2 closed form (robots.md), independent of the serial chain ---- */

static void arm2_terms(const Arm2Params *p, const double q[2], const double v[2], double M[4], double C[4],
                       double g[2])
{
    double a1 = p->m1 * p->lc1 * p->lc1 + p->m2 * (p->l1 * p->l1 + p->lc2 * p->lc2) + p->I1 + p->I2;
    double a2 = p->m2 * p->l1 * p->lc2, a3 = p->m2 * p->lc2 * p->lc2 + p->I2;
    double c2 = cos(q[1]), s2 = sin(q[1]);
    M[0] = a1 + 2 * a2 * c2; M[1] = a3 + a2 * c2; M[2] = M[1]; M[3] = a3;
    C[0] = -a2 * s2 * v[1]; C[1] = -a2 * s2 * (v[0] + v[1]); C[2] = a2 * s2 * v[0]; C[3] = 0.0;
    g[0] = (p->m1 * p->lc1 + p->m2 * p->l1) * p->g0 * cos(q[0]) + p->m2 * p->lc2 * p->g0 * cos(q[0] + q[1]);
    g[1] = p->m2 * p->lc2 * p->g0 * cos(q[0] + q[1]);
}

static void solve2(const double M[4], const double b[2], double x[2])
{
    double det = M[0] * M[3] - M[1] * M[2];
    x[0] = (M[3] * b[0] - M[1] * b[1]) / det;
    x[1] = (-M[2] * b[0] + M[0] * b[1]) / det;
}

static void test_against_arm2_closed_form(void)
{
    Arm2Params p = arm2_slave_params_default();
    RigidModel m;
    RigidSlaveGains k = gains_uniform(400, 40, 50, 2000);
    int trial, i;
    rigid_model_arm2(&p, &m);
    k.Kp[1] = 300; k.Kd[1] = 30; k.Lp1[1] = 60; k.Lp2[1] = 1500;   /* unequal gains catch index mix-ups */
    lcg_state = 22u;
    for (trial = 0; trial < 50; trial++) {
        double z[8], qm[2], qs[2], M[4], C[4], g[2], e[2], et[2], eqt[2], b[2], w[2], qmdd[2], qmd[2];
        double dz_ref[8], tau_ref[2];
        RigidSlaveOutput out;
        const double *eh = z, *edh = z + 2, *qsh = z + 4, *qsdh = z + 6;
        random_vector(8, -1, 1, z);
        random_vector(2, -2, 2, qm);
        random_vector(2, -2, 2, qs);
        arm2_terms(&p, qs, qsdh, M, C, g);
        for (i = 0; i < 2; i++) { e[i] = qs[i] - qm[i]; et[i] = e[i] - eh[i]; eqt[i] = qs[i] - qsh[i]; }
        /* (4) */
        for (i = 0; i < 2; i++) b[i] = C[2 * i] * edh[0] + C[2 * i + 1] * edh[1] + k.Kd[i] * edh[i] + k.Kp[i] * eh[i];
        solve2(M, b, w);
        for (i = 0; i < 2; i++) { dz_ref[i] = edh[i] + k.Lp1[i] * et[i]; dz_ref[2 + i] = -w[i] + k.Lp2[i] * et[i]; }
        /* (6) */
        for (i = 0; i < 2; i++) b[i] = C[2 * i] * edh[0] + C[2 * i + 1] * edh[1] + k.Kd[i] * edh[i] + k.Kp[i] * e[i];
        solve2(M, b, w);
        for (i = 0; i < 2; i++) { dz_ref[4 + i] = qsdh[i] + k.Lp1[i] * eqt[i]; dz_ref[6 + i] = -w[i] + k.Lp2[i] * eqt[i]; }
        /* (8) */
        for (i = 0; i < 2; i++) b[i] = k.Kp[i] * et[i];
        solve2(M, b, w);
        for (i = 0; i < 2; i++) { qmdd[i] = -w[i] - k.Lp2[i] * et[i] + k.Lp2[i] * eqt[i]; qmd[i] = qsdh[i] - edh[i]; }
        /* (2) */
        for (i = 0; i < 2; i++)
            tau_ref[i] = M[2 * i] * qmdd[0] + M[2 * i + 1] * qmdd[1] + C[2 * i] * qmd[0] + C[2 * i + 1] * qmd[1] + g[i]
                       - k.Kd[i] * edh[i] - k.Kp[i] * e[i];
        CHECK(rigid_slave_evaluate(&m, &k, z, qm, qs, &out) == RIGID_OK);
        for (i = 0; i < 8; i++) CHECK(rel_diff(out.dz[i], dz_ref[i]) < 1e-12);
        for (i = 0; i < 2; i++) {
            double tau1[2];
            CHECK(rel_diff(out.qmdd[i], qmdd[i]) < 1e-12);
            CHECK(rel_diff(out.tau[i], tau_ref[i]) < 1e-12);
            CHECK(rigid_slave_torque(&m, &k, z, qm, qs, tau1) == RIGID_OK);
            CHECK_CLOSE(tau1[i], out.tau[i], 0.0);
        }
        {   /* the outputs alone (the FMUs' read of the outputs) over a frame: the same numbers, dz untouched */
            RigidSlaveFrame frame;
            RigidSlaveOutput only;
            for (i = 0; i < 8; i++) only.dz[i] = -7.0;
            CHECK(rigid_slave_frame(&m, qs, &frame) == RIGID_OK);
            CHECK(rigid_slave_outputs_f(&m, &frame, &k, z, qm, qs, &only) == RIGID_OK);
            for (i = 0; i < 8; i++) CHECK(only.dz[i] == -7.0);
            for (i = 0; i < 2; i++) {
                CHECK(rel_diff(only.tau[i], tau_ref[i]) < 1e-12);
                CHECK(memcmp(&only.tau[i], &out.tau[i], sizeof(double)) == 0);
                CHECK(memcmp(&only.qmd[i], &out.qmd[i], sizeof(double)) == 0);
                CHECK(memcmp(&only.qmdd[i], &out.qmdd[i], sizeof(double)) == 0);
            }
        }
    }
}

/* ---- closed loop: arm2 slave plant (exact model, no friction) with a prescribed master motion ---- */

typedef struct {
    const RigidModel *plant;
    const RigidSlaveGains *gains;
    int moving_master;        /* 0: master at rest at q_m0; 1: master on the arm2 trajectory */
    double qm0[2];
} LoopContext;

static void master_position(const LoopContext *c, double t, double qm[2])
{
    double qd[2], qdd[2];
    if (c->moving_master) arm2_desired_joint(ARM2_TRAJECTORY_OMEGA, t, qm, qd, qdd);
    else { qm[0] = c->qm0[0]; qm[1] = c->qm0[1]; }
}

/* x = (q_s, q_s', z): the continuous-time design, controller evaluated at every RK4 stage */
static void loop_rhs(const void *ctx, double t, const double *x, double *dx)
{
    const LoopContext *c = (const LoopContext *)ctx;
    RigidSlaveOutput out;
    double qm[2];
    int i;
    master_position(c, t, qm);
    rigid_slave_evaluate(c->plant, c->gains, x + 4, qm, x, &out);
    for (i = 0; i < 2; i++) dx[i] = x[2 + i];
    rigid_forward_dynamics(c->plant, NULL, x, x + 2, out.tau, dx + 2);
    for (i = 0; i < 8; i++) dx[4 + i] = out.dz[i];
}

/* max |e| over [t_from, t_end] */
static double run_loop(const LoopContext *c, double t_end, double t_from, double h)
{
    Rk4Workspace w;
    double x[12] = {0}, qm[2], worst = 0.0;
    int s, steps = (int)(t_end / h + 0.5), i;
    master_position(c, 0.0, qm);
    /* robots.md: slave at rest at q_m(0) + (0.1, -0.1); q^s = q_s(0) + 0.05; e^ = e^d = q^sd = 0 */
    x[0] = qm[0] + 0.1;
    x[1] = qm[1] - 0.1;
    x[8] = x[0] + 0.05;
    x[9] = x[1] + 0.05;
    for (s = 0; s < steps; s++) {
        rk4_step(loop_rhs, c, s * h, h, 12, x, &w);
        if ((s + 1) * h >= t_from) {
            master_position(c, (s + 1) * h, qm);
            for (i = 0; i < 2; i++) worst = fmax(worst, fabs(x[i] - qm[i]));
        }
        if (!isfinite(x[0])) return INFINITY;
    }
    return worst;
}

static void test_closed_loop_resting_master(void)
{
    Arm2Params p = arm2_slave_params_default();
    RigidModel m;
    RigidSlaveGains k = gains_uniform(400, 40, 50, 2000);
    LoopContext c = {0, 0, 0, {0.5, 0.8}};
    rigid_model_arm2(&p, &m);
    c.plant = &m;
    c.gains = &k;
    /* exact model, q_m' = q_m'' = 0: the origin of the error dynamics attracts (Theorem 1 with zero bound) */
    CHECK(run_loop(&c, 10.0, 8.0, 5e-4) < 1e-6);
}

static void test_closed_loop_error_shrinks_with_kp(void)
{
    Arm2Params p = arm2_slave_params_default();
    RigidModel m;
    RigidSlaveGains low = gains_uniform(400, 40, 50, 2000), high = gains_uniform(1600, 40, 50, 2000);
    LoopContext c = {0, 0, 1, {0, 0}};
    double e_low, e_high;
    rigid_model_arm2(&p, &m);
    c.plant = &m;
    c.gains = &low;
    e_low = run_loop(&c, 10.0, 5.0, 5e-4);
    c.gains = &high;
    e_high = run_loop(&c, 10.0, 5.0, 5e-4);
    printf("arm2 moving master, ultimate max|e| (5..10 s): Kp=400: %.3g, Kp=1600: %.3g\n", e_low, e_high);
    CHECK(isfinite(e_low) && isfinite(e_high));
    /* bounded coordination error after the transient, smaller with larger Kp (paper §5, Theorem 1) */
    CHECK(e_low < 0.1);
    CHECK(e_high < e_low);
}

/* ---- sampled cft4 loop at 2 kHz: Table 3 gains, Table 5 initial values, friction in the plant ---- */

typedef struct { const RigidModel *plant; const RigidFriction *friction; double tau[4]; } PlantContext;
typedef struct { const RigidModel *model; const RigidSlaveGains *gains; double qm[4], qs[4]; } ObserverContext;

static void plant_rhs(const void *ctx, double t, const double *x, double *dx)
{
    const PlantContext *c = (const PlantContext *)ctx;
    int i;
    (void)t;
    for (i = 0; i < 4; i++) dx[i] = x[4 + i];
    rigid_forward_dynamics(c->plant, c->friction, x, x + 4, c->tau, dx + 4);
}

static void observer_rhs(const void *ctx, double t, const double *z, double *dz)
{
    const ObserverContext *c = (const ObserverContext *)ctx;
    (void)t;
    rigid_slave_observer_derivatives(c->model, c->gains, z, c->qm, c->qs, dz);
}

/* master motion prescribed as the desired trajectory (15) through the inverse kinematics */
static double run_cft4_sampled(double t_end, double t_from, int quantize)
{
    Cft4Params sp = cft4_slave_params_default(), mp = cft4_master_params_default();
    Cft4Kinematics kin = cft4_kinematics(&mp);
    Cft4Trajectory tr = cft4_trajectory_default();
    RigidModel plant;
    RigidSlaveGains k = cft4_slave_gains_default();
    PlantContext pc;
    ObserverContext oc;
    RigidSlaveOutput out;
    Rk4Workspace w;
    double x[8] = {0}, z[16] = {0}, q_master0[4];   /* at rest; e^ = e^d = q^sd = 0 */
    double res_s[4], res_m[4], h = 5e-4, worst = 0.0, v[4], a[4];
    int s, i, steps = (int)(t_end / h + 0.5);
    cft4_initial_positions(q_master0, x, z + 8);   /* Table 5: q_s(0), q^s(0) */
    rigid_model_cft4(&sp, &plant);
    cft4_encoder_resolution(&sp, res_s);
    cft4_encoder_resolution(&mp, res_m);
    pc.plant = &plant;
    pc.friction = &sp.friction;
    oc.model = &plant;
    oc.gains = &k;
    for (s = 0; s < steps; s++) {
        double t = s * h;
        if (cft4_desired_joint(&tr, &kin, t, oc.qm, v, a) != RIGID_OK) return INFINITY;
        for (i = 0; i < 4; i++) {
            oc.qs[i] = quantize ? encoder_measure(x[i], res_s[i]) : x[i];
            if (quantize) oc.qm[i] = encoder_measure(oc.qm[i], res_m[i]);
            if (t >= t_from) worst = fmax(worst, fabs(x[i] - oc.qm[i]));
        }
        /* sample: tau from (z_k, y_k), held; observers over [t, t + h] with y_k held, one RK4 step */
        if (rigid_slave_evaluate(&plant, &k, z, oc.qm, oc.qs, &out) != RIGID_OK) return INFINITY;
        for (i = 0; i < 4; i++) pc.tau[i] = out.tau[i];
        rk4_step(observer_rhs, &oc, t, h, 16, z, &w);
        rk4_integrate(plant_rhs, &pc, t, h, 2, 8, x, &w);
        if (!isfinite(x[0]) || !isfinite(z[0])) return INFINITY;
    }
    return worst;
}

static void test_cft4_sampled_loop(void)
{
    double ideal = run_cft4_sampled(5.0, 2.5, 0), quantized = run_cft4_sampled(5.0, 2.5, 1);
    printf("cft4 sampled 2 kHz, Table 3 gains, friction: max|e| (2.5..5 s) ideal sensors %.3g, encoders %.3g\n",
           ideal, quantized);
    /* stable at 0.5 ms with one RK4 step per sample (docs/cft4_surrogate.md); bounded errors after the transient */
    CHECK(isfinite(ideal) && isfinite(quantized));
    CHECK(ideal < 0.02);
    CHECK(quantized < 0.02);
}

/* rigid_slave_step (kinematics, M_s(q_s) and its factor once per step) against RK4 over the derivatives of
 * rigid_slave_observer_derivatives, each evaluation with its own M_s, plus M_s^-1 tau_deficit (sampled.h): the same
 * numbers, bit for bit; a q_s where M_s is not SPD leaves z as it was */
typedef struct { ObserverContext o; double accel[4]; } DeficitContext;

static void deficit_rhs(const void *ctx, double t, const double *z, double *dz)
{
    const DeficitContext *c = (const DeficitContext *)ctx;
    int i;
    observer_rhs(&c->o, t, z, dz);
    for (i = 0; i < 4; i++) {
        dz[4 + i] += c->accel[i];
        dz[12 + i] += c->accel[i];
    }
}

static void test_slave_step_equals_rk4_of_the_derivatives(void)
{
    Cft4Params sp = cft4_slave_params_default();
    RigidModel m;
    RigidSlaveGains k = cft4_slave_gains_default();
    DeficitContext dc;
    Rk4Workspace w;
    double z[16], zref[16], deficit[4] = {3.0, -1.5, 0.25, 0.0}, M[16], L[16], zero[16] = {0};
    int i, with;
    rigid_model_cft4(&sp, &m);
    dc.o.model = &m;
    dc.o.gains = &k;
    for (i = 0; i < 4; i++) {
        dc.o.qm[i] = 0.1 * (i + 1);
        dc.o.qs[i] = 0.1 * (i + 1) + 0.01 * (i - 1.5);
    }
    for (with = 0; with < 2; with++) {
        for (i = 0; i < 16; i++) z[i] = zref[i] = 0.02 * (i % 5) - 0.03;
        rigid_mass_matrix(&m, dc.o.qs, M);
        CHECK(rigid_cholesky(4, M, L) == RIGID_OK);
        rigid_cholesky_solve(4, L, with ? deficit : zero, dc.accel);
        rk4_integrate(deficit_rhs, &dc, 0.0, 5e-4, 2, 16, zref, &w);
        CHECK(rigid_slave_step(&m, &k, z, dc.o.qm, dc.o.qs, with ? deficit : NULL, 5e-4, 2, &w) == RIGID_OK);
        for (i = 0; i < 16; i++) CHECK_CLOSE(z[i], zref[i], 0.0);
        {   /* the outputs' C_s(q_s, q^sd) e^d at the entry z for the first evaluation (the FMU's doStep): the same
             * bits; a wrong one given changes them (it is used) */
            RigidSlaveFrame frame;
            RigidSlaveOutput out;
            double z0[16], zc[16], zw[16], wrong[4];
            for (i = 0; i < 16; i++) z0[i] = zc[i] = zw[i] = 0.02 * (i % 5) - 0.03;
            CHECK(rigid_slave_frame(&m, dc.o.qs, &frame) == RIGID_OK);
            CHECK(rigid_slave_outputs_f(&m, &frame, &k, z0, dc.o.qm, dc.o.qs, &out) == RIGID_OK);
            CHECK(rigid_slave_step_fc(&m, &frame, &k, zc, dc.o.qm, dc.o.qs, with ? deficit : NULL, out.c_ed, 5e-4, 2,
                                      &w) == RIGID_OK);
            for (i = 0; i < 16; i++) CHECK(memcmp(&zc[i], &zref[i], sizeof(double)) == 0);
            for (i = 0; i < 4; i++) wrong[i] = out.c_ed[i] + 1.0;
            CHECK(rigid_slave_step_fc(&m, &frame, &k, zw, dc.o.qm, dc.o.qs, with ? deficit : NULL, wrong, 5e-4, 2,
                                      &w) == RIGID_OK);
            CHECK(zw[4] != zref[4]);
        }
    }
    sp.m1 = sp.m2 = sp.m4 = sp.m5 = sp.m_tool = sp.I2 = sp.I4 = sp.I5 = 0.0;
    for (i = 0; i < 4; i++) sp.motor_inertia[i] = 0.0;
    rigid_model_cft4(&sp, &m);
    for (i = 0; i < 16; i++) zref[i] = z[i];
    CHECK(rigid_slave_step(&m, &k, z, dc.o.qm, dc.o.qs, NULL, 5e-4, 2, &w) == RIGID_ERR_NOT_SPD);
    for (i = 0; i < 16; i++) CHECK_CLOSE(z[i], zref[i], 0.0);
}

/* the defaults transcribe Table 3 and robots.md */
static void test_default_gains(void)
{
    RigidSlaveGains t3 = gains_table3(), c = cft4_slave_gains_default(), a = arm2_slave_gains_default();
    int i;
    for (i = 0; i < 4; i++) {
        CHECK_CLOSE(c.Kp[i], t3.Kp[i], 0.0);
        CHECK_CLOSE(c.Kd[i], t3.Kd[i], 0.0);
        CHECK_CLOSE(c.Lp1[i], t3.Lp1[i], 0.0);
        CHECK_CLOSE(c.Lp2[i], t3.Lp2[i], 0.0);
    }
    for (i = 0; i < 2; i++) {
        CHECK_CLOSE(a.Kp[i], 400.0, 0.0);
        CHECK_CLOSE(a.Kd[i], 40.0, 0.0);
        CHECK_CLOSE(a.Lp1[i], 50.0, 0.0);
        CHECK_CLOSE(a.Lp2[i], 2000.0, 0.0);
    }
}

static void test_errors(void)
{
    Arm2Params p = arm2_slave_params_default();
    RigidModel m;
    RigidSlaveGains k = gains_uniform(400, 40, 50, 2000);
    double z[8] = {0}, q[2] = {0, 0}, dz[8], tau[2];
    rigid_model_arm2(&p, &m);
    CHECK(rigid_slave_torque(&m, &k, z, q, q, NULL) == RIGID_ERR_ARGUMENT);
    CHECK(rigid_slave_observer_derivatives(NULL, &k, z, q, q, dz) == RIGID_ERR_ARGUMENT);
    p.m1 = p.m2 = p.I1 = p.I2 = 0.0;
    rigid_model_arm2(&p, &m);
    CHECK(rigid_slave_torque(&m, &k, z, q, q, tau) == RIGID_ERR_NOT_SPD);
}

int main(void)
{
    test_default_gains();
    test_qmdd_identity();
    test_against_arm2_closed_form();
    test_closed_loop_resting_master();
    test_closed_loop_error_shrinks_with_kp();
    test_cft4_sampled_loop();
    test_slave_step_equals_rk4_of_the_derivatives();
    test_errors();
    return UNIT_DONE();
}
