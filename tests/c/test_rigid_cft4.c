/* Unit tests of the cft4 surrogate and the trajectories: the paper's Tables 1 and 4 as facts (the Table 4 master
 * pose maps onto a0 of Table 1), inverse kinematics, (15) and its derivatives, the surrogate's dynamic model
 * against a planar closed form, parameter sets, encoder resolution. */
#include "rigid/defaults.h"
#include "rigid/robots.h"
#include "rigid/trajectory.h"
#include "test_rigid_util.h"
#include "unit.h"

static const double TABLE4_MASTER[4] = {-0.095, -0.4, -0.9615, 2.1473};
static const double TABLE1_A0[4] = {-0.1343, 0.2766, 2.4, -0.265};

static void test_table4_pose_maps_to_a0(void)
{
    Cft4Params p = cft4_master_params_default();
    Cft4Kinematics k = cft4_kinematics(&p);
    double xc[4], q[4];
    int j;
    cft4_forward_kinematics(&k, TABLE4_MASTER, xc);
    for (j = 0; j < 4; j++) CHECK_CLOSE(xc[j], TABLE1_A0[j], 1e-14);
    /* robots.md: l4 ~ 0.366, l5 ~ 0.179 */
    CHECK_CLOSE(k.l4, 0.366, 5e-4);
    CHECK_CLOSE(k.l5, 0.179, 5e-4);
    /* the elbow branch of Table 4 */
    CHECK(cft4_inverse_kinematics(&k, TABLE1_A0, NULL, NULL, q, NULL, NULL) == RIGID_OK);
    for (j = 0; j < 4; j++) CHECK_CLOSE(q[j], TABLE4_MASTER[j], 1e-12);
    /* the trajectory starts at a0 (all sines vanish at t = 0) */
    {
        Cft4Trajectory tr = cft4_trajectory_default();
        double qd[4], qdd[4];
        CHECK(cft4_desired_joint(&tr, &k, 0.0, q, qd, qdd) == RIGID_OK);
        for (j = 0; j < 4; j++) CHECK_CLOSE(q[j], TABLE4_MASTER[j], 1e-12);
    }
}

static void test_trajectory15(void)
{
    Cft4Trajectory tr = cft4_trajectory_default();
    double eps = 1e-5;
    int j, s;
    lcg_state = 31u;
    CHECK_CLOSE(tr.a[2][1], 0.15, 0.0);
    CHECK_CLOSE(tr.sf[3], 0.25, 0.0);
    for (s = 0; s < 20; s++) {
        double t = lcg_uniform(0, 20);
        for (j = 0; j < 4; j++) {
            double x, xd, xdd, xp, xdp, xddp, xm, xdm, xddm, x_per, d1, d2;
            trajectory15(tr.a[j], tr.sf[j], tr.omega_hz, t, &x, &xd, &xdd);
            trajectory15(tr.a[j], tr.sf[j], tr.omega_hz, t + eps, &xp, &xdp, &xddp);
            trajectory15(tr.a[j], tr.sf[j], tr.omega_hz, t - eps, &xm, &xdm, &xddm);
            CHECK_CLOSE((xp - xm) / (2 * eps), xd, 1e-7);
            CHECK_CLOSE((xdp - xdm) / (2 * eps), xdd, 1e-6);
            /* period 1 / (s_f omega): 2.5 s for j = 1..3, 10 s for the translation */
            trajectory15(tr.a[j], tr.sf[j], tr.omega_hz, t + 1.0 / (tr.sf[j] * tr.omega_hz), &x_per, &d1, &d2);
            CHECK_CLOSE(x_per, x, 1e-12);
        }
    }
}

static void test_inverse_kinematics_along_trajectory(void)
{
    Cft4Params p = cft4_master_params_default();
    Cft4Kinematics k = cft4_kinematics(&p);
    Cft4Trajectory tr = cft4_trajectory_default();
    double eps = 1e-5, min_s5 = 1.0;
    int s, j, ok = 1;
    /* one full period of the slowest coordinate, 10 s, every 10 ms: reachable, away from the singularity */
    for (s = 0; s <= 1000; s++) {
        double t = 0.01 * s, q[4], qd[4], qdd[4], xc[4], qp[4], qm[4], v1[4], v2[4];
        if (cft4_desired_joint(&tr, &k, t, q, qd, qdd) != RIGID_OK) { ok = 0; continue; }
        min_s5 = fmin(min_s5, sin(q[3]));
        cft4_forward_kinematics(&k, q, xc);
        {
            double ref[4], rd[4], rdd[4];
            cft4_cartesian_desired(&tr, t, ref, rd, rdd);
            for (j = 0; j < 4; j++) CHECK_CLOSE(xc[j], ref[j], 1e-12);
        }
        if (s % 50 == 0) {
            cft4_desired_joint(&tr, &k, t + eps, qp, v1, v2);
            cft4_desired_joint(&tr, &k, t - eps, qm, v1, v2);
            for (j = 0; j < 4; j++) CHECK_CLOSE((qp[j] - qm[j]) / (2 * eps), qd[j], 1e-7);
            {
                double qdp[4], qdm[4], a1[4], a2[4];
                cft4_desired_joint(&tr, &k, t + eps, a1, qdp, a2);
                cft4_desired_joint(&tr, &k, t - eps, a1, qdm, a2);
                for (j = 0; j < 4; j++) CHECK_CLOSE((qdp[j] - qdm[j]) / (2 * eps), qdd[j], 1e-5);
            }
        }
    }
    CHECK(ok);
    CHECK(min_s5 > 0.3);
    printf("cft4 trajectory: min sin(q5) over 10 s = %.4f\n", min_s5);
}

static void test_inverse_kinematics_errors(void)
{
    Cft4Params p = cft4_master_params_default();
    Cft4Kinematics k = cft4_kinematics(&p);
    double far[4] = {0.0, 0.6, 0.0, 0.0}, near[4] = {0.0, 0.1, 0.0, 0.0}, q[4];
    CHECK(cft4_inverse_kinematics(&k, far, NULL, NULL, q, NULL, NULL) == RIGID_ERR_UNREACHABLE);
    CHECK(cft4_inverse_kinematics(&k, near, NULL, NULL, q, NULL, NULL) == RIGID_ERR_UNREACHABLE);
    CHECK(cft4_inverse_kinematics(NULL, near, NULL, NULL, q, NULL, NULL) == RIGID_ERR_ARGUMENT);
    /* other elbow branch: same tool position, q5 < 0 */
    k.elbow = -1;
    CHECK(cft4_inverse_kinematics(&k, TABLE1_A0, NULL, NULL, q, NULL, NULL) == RIGID_OK);
    CHECK(q[3] < 0.0);
    {
        double xc[4];
        int j;
        cft4_forward_kinematics(&k, q, xc);
        for (j = 0; j < 4; j++) CHECK_CLOSE(xc[j], TABLE1_A0[j], 1e-12);
    }
}

/* The surrogate's dynamics against closed forms of its structure (docs/cft4_surrogate.md):
 * M11 = total translating mass + reflected rotor mass; g1 = g2 = 0; the vertical-plane arm's gravity. */
static void test_cft4_model_closed_form(void)
{
    Cft4Params p = cft4_master_params_default();
    RigidModel m;
    int trial;
    CHECK(rigid_model_cft4(&p, &m) == RIGID_OK);
    lcg_state = 32u;
    for (trial = 0; trial < 30; trial++) {
        double q[4], M[16], g[4], m_total = p.m1 + p.m2 + p.m4 + p.m5 + p.m_tool;
        double g5, g4, a5 = p.m5 * p.c5 + p.m_tool * p.l5;
        random_vector(4, -3, 3, q);
        rigid_mass_matrix(&m, q, M);
        rigid_gravity(&m, q, g);
        CHECK_CLOSE(M[0], m_total + p.motor_inertia[0] * p.gear_ratio[0] * p.gear_ratio[0], 1e-12);
        CHECK_CLOSE(g[0], 0.0, 1e-12);
        CHECK_CLOSE(g[1], 0.0, 1e-12);
        g5 = a5 * p.g0 * cos(q[2] + q[3]);
        g4 = g5 + ((p.m5 + p.m_tool) * p.l4 + p.m4 * p.c4) * p.g0 * cos(q[2]);
        CHECK_CLOSE(g[2], g4, 1e-12);
        CHECK_CLOSE(g[3], g5, 1e-12);
        /* elbow inertia: I5 + m5 c5^2 + m_tool l5^2 + reflected rotor */
        CHECK_CLOSE(M[15], p.I5 + p.m5 * p.c5 * p.c5 + p.m_tool * p.l5 * p.l5
                               + p.motor_inertia[3] * p.gear_ratio[3] * p.gear_ratio[3], 1e-12);
    }
}

static double rel_change(double a, double b) { return fabs(b - a) / fabs(a); }

static void test_parameter_sets(void)
{
    Cft4Params ma = cft4_master_params_default(), sl = cft4_slave_params_default();
    Arm2Params am = arm2_master_params_default(), as = arm2_slave_params_default();
    double res[4];
    int i;
    /* robots.md arm2 table, verbatim */
    CHECK_CLOSE(am.m1, 1.5, 0.0); CHECK_CLOSE(am.lc2, 0.15, 0.0); CHECK_CLOSE(am.I1, 0.12, 0.0);
    CHECK_CLOSE(as.m1, 1.8, 0.0); CHECK_CLOSE(as.lc1, 0.22, 0.0); CHECK_CLOSE(as.I2, 0.055, 0.0);
    /* master and slave: same structure, inertial and friction values 10-20 % apart */
    CHECK_CLOSE(sl.l4, ma.l4, 0.0);
    CHECK_CLOSE(sl.l5, ma.l5, 0.0);
    CHECK(rel_change(ma.m1, sl.m1) >= 0.1 && rel_change(ma.m1, sl.m1) <= 0.2);
    CHECK(rel_change(ma.I4, sl.I4) >= 0.1 && rel_change(ma.I4, sl.I4) <= 0.2);
    for (i = 0; i < 4; i++) {
        CHECK(rel_change(ma.friction.Bv[i], sl.friction.Bv[i]) >= 0.1);
        CHECK(rel_change(ma.friction.Bv[i], sl.friction.Bv[i]) <= 0.2);
    }
    /* encoders: 2000 PPR x 4 on the motor shaft; at most 0.5 mm per count at the tool in every direction */
    cft4_encoder_resolution(&ma, res);
    CHECK(res[0] > 0.0 && res[0] <= 0.5e-3);
    for (i = 1; i < 4; i++) CHECK(res[i] > 0.0 && res[i] * (ma.l4 + ma.l5) <= 0.5e-3);
    CHECK_CLOSE(res[2], 6.283185307179586 / (8000.0 * ma.gear_ratio[2]), 1e-18);
}

/* Tables 2, 4, 5 and robots.md transcribed independently here */
static void test_default_gains_and_initial_values(void)
{
    static const double kp[4] = {11000, 10000, 40000, 40000}, kd[4] = {50, 50, 600, 600}, ki[4] = {2000, 1000, 1000, 1000};
    static const double qs0[4] = {-0.079, 0.0, -1.0355, 2.1165}, qhat0[4] = {-0.07, 0.1, -1.0, 2.0};
    PidGains g = cft4_master_pid_gains_default(), a = arm2_master_pid_gains_default();
    double qm[4], qs[4], qh[4];
    int i;
    CHECK(g.n == 4 && a.n == 2);
    cft4_initial_positions(qm, qs, qh);
    for (i = 0; i < 4; i++) {
        CHECK_CLOSE(g.Kp[i], kp[i], 0.0);
        CHECK_CLOSE(g.Kd[i], kd[i], 0.0);
        CHECK_CLOSE(g.Ki[i], ki[i], 0.0);
        CHECK(!(g.tau_max[i] > 0.0) && !(g.integral_max[i] > 0.0));
        CHECK_CLOSE(qm[i], TABLE4_MASTER[i], 0.0);
        CHECK_CLOSE(qs[i], qs0[i], 0.0);
        CHECK_CLOSE(qh[i], qhat0[i], 0.0);
    }
    CHECK_CLOSE(a.Kp[0], 400, 0.0); CHECK_CLOSE(a.Kp[1], 300, 0.0);
    CHECK_CLOSE(a.Kd[0], 40, 0.0);  CHECK_CLOSE(a.Kd[1], 30, 0.0);
    CHECK_CLOSE(a.Ki[0], 100, 0.0); CHECK_CLOSE(a.Ki[1], 80, 0.0);
    arm2_initial_positions(qm, qs, qh);
    CHECK_CLOSE(qm[0], 0.5, 0.0); CHECK_CLOSE(qm[1], 0.8, 0.0);
    CHECK_CLOSE(qs[0], 0.6, 1e-15); CHECK_CLOSE(qs[1], 0.7, 1e-15);
    CHECK_CLOSE(qh[0], 0.65, 1e-15); CHECK_CLOSE(qh[1], 0.75, 1e-15);
}

static void test_arm2_trajectory(void)
{
    double q[2], qd[2], qdd[2], qp[2], qdp[2], a[2], qm[2], qdm[2], eps = 1e-5;
    int s, j;
    arm2_desired_joint(ARM2_TRAJECTORY_OMEGA, 0.0, q, qd, qdd);
    CHECK_CLOSE(q[0], 0.5, 1e-15);
    CHECK_CLOSE(q[1], 0.8, 1e-15);
    lcg_state = 33u;
    for (s = 0; s < 20; s++) {
        double t = lcg_uniform(0, 20);
        arm2_desired_joint(ARM2_TRAJECTORY_OMEGA, t, q, qd, qdd);
        arm2_desired_joint(ARM2_TRAJECTORY_OMEGA, t + eps, qp, qdp, a);
        arm2_desired_joint(ARM2_TRAJECTORY_OMEGA, t - eps, qm, qdm, a);
        for (j = 0; j < 2; j++) {
            CHECK_CLOSE((qp[j] - qm[j]) / (2 * eps), qd[j], 1e-8);
            CHECK_CLOSE((qdp[j] - qdm[j]) / (2 * eps), qdd[j], 1e-7);
        }
    }
}

int main(void)
{
    test_table4_pose_maps_to_a0();
    test_trajectory15();
    test_inverse_kinematics_along_trajectory();
    test_inverse_kinematics_errors();
    test_cft4_model_closed_form();
    test_parameter_sets();
    test_default_gains_and_initial_values();
    test_arm2_trajectory();
    return UNIT_DONE();
}
