/* Unit tests of the tip kinematics and inverse kinematics of src_c/rigid/chain_ik.c on random chains (revolute
 * and prismatic joints, random axes, rotations, offsets; n = 3..7), run under ASan/UBSan by `make ctests`:
 * the Jacobian and J' q' against central differences of the tip position, the IK solution's forward kinematics
 * against its target, the null-space hold, q_d' and q_d'' against the Jacobian and central differences along a
 * path, and the refusals. (pinocchio is the oracle in tests/robot/test_cartesian.py.) */
#include <string.h>
#include "rigid/chain_ik.h"
#include "test_rigid_util.h"
#include "unit.h"

static void tip_at(const RigidModel *m, const double *q, const double tip[3], double x[3])
{
    RigidKinematics kin;
    rigid_kinematics(m, q, &kin);
    chain_tip_position(&kin, m->n, tip, x);
}

static void jacobian_at(const RigidModel *m, const double *q, const double tip[3], double *J)
{
    RigidKinematics kin;
    rigid_kinematics(m, q, &kin);
    chain_tip_jacobian(m, &kin, tip, J);
}

static void test_jacobian_and_bias(const RigidModel *m, const double tip[3], const double *q, const double *qd)
{
    double J[3 * RIGID_MAX_DOF], Jp[3 * RIGID_MAX_DOF], Jm[3 * RIGID_MAX_DOF], a[3], xp[3], xm[3];
    double qp[RIGID_MAX_DOF], qm[RIGID_MAX_DOF];
    const double eps = 1e-6;
    RigidKinematics kin;
    int n = m->n, i, k, r;
    jacobian_at(m, q, tip, J);
    for (i = 0; i < n; i++) {
        memcpy(qp, q, sizeof qp);
        memcpy(qm, q, sizeof qm);
        qp[i] += eps;
        qm[i] -= eps;
        tip_at(m, qp, tip, xp);
        tip_at(m, qm, tip, xm);
        for (k = 0; k < 3; k++) CHECK_CLOSE((xp[k] - xm[k]) / (2 * eps), J[k * n + i], 1e-8);
    }
    /* J' q' = d/ds [J(q + s q') q'] at s = 0 */
    for (i = 0; i < n; i++) {
        qp[i] = q[i] + eps * qd[i];
        qm[i] = q[i] - eps * qd[i];
    }
    jacobian_at(m, qp, tip, Jp);
    jacobian_at(m, qm, tip, Jm);
    rigid_kinematics(m, q, &kin);
    chain_tip_bias_acceleration(m, &kin, tip, qd, a);
    for (r = 0; r < 3; r++) {
        double fd = 0.0;
        for (i = 0; i < n; i++) fd += (Jp[r * n + i] - Jm[r * n + i]) / (2 * eps) * qd[i];
        CHECK_CLOSE(fd, a[r], 1e-7);
    }
}

/* Returns 0 (skipped) when the hold posture is near a singularity of the task: |q_d'| > 50 |x_d'| there. */
static int test_inverse_kinematics(const RigidModel *m, const double tip[3], const double *hold)
{
    ChainIkTask task;
    double x0[3], x[3], xd[3], xdd[3], xr[3], J[3 * RIGID_MAX_DOF];
    double q[RIGID_MAX_DOF], qd[RIGID_MAX_DOF], qdd[RIGID_MAX_DOF], qp[RIGID_MAX_DOF], qm[RIGID_MAX_DOF];
    double qdp[RIGID_MAX_DOF], qdm[RIGID_MAX_DOF], dummy[RIGID_MAX_DOF];
    const double eps = 1e-6;
    int n = m->n, i, k, r, iterations = -1;
    if (chain_ik_task(m, tip, hold, &task) != RIGID_OK) return 0;   /* a random chain may be singular there */
    {
        const double unit[3] = {1.0, 1.0, 1.0}, zero[3] = {0.0, 0.0, 0.0};
        tip_at(m, hold, tip, x0);
        if (chain_ik_desired(m, &task, x0, unit, zero, q, qd, qdd) != RIGID_OK) return 0;
        for (i = 0; i < n; i++) if (fabs(qd[i]) > 50.0) return 0;
    }
    CHECK(task.r == n - 3);
    jacobian_at(m, hold, tip, J);
    for (k = 0; k < task.r; k++)                 /* Z: orthonormal, in the null space of J(q_hold) */
        for (r = 0; r < 3 + task.r; r++) {
            double dot = 0.0;
            for (i = 0; i < n; i++) dot += task.Z[k][i] * (r < 3 ? J[r * n + i] : task.Z[r - 3][i]);
            CHECK_CLOSE(dot, r == 3 + k ? 1.0 : 0.0, 1e-12);
        }
    /* a reachable target of the held slice: x = x(q_true), q_true = q_hold + J(q_hold)^T w (so Z^T (q_true -
     * q_hold) = 0); the IK must give back q_true (locally unique) */
    {
        double w[3] = {0.3, -0.2, 0.25}, norm = 0.0, q_true[RIGID_MAX_DOF];
        for (i = 0; i < n; i++) {
            q_true[i] = 0.0;
            for (r = 0; r < 3; r++) q_true[i] += J[r * n + i] * w[r];
            norm += q_true[i] * q_true[i];
        }
        for (i = 0; i < n; i++) q_true[i] = hold[i] + 0.05 * q_true[i] / sqrt(norm);
        tip_at(m, q_true, tip, x);
        CHECK(chain_ik_solve(m, &task, x, q, &iterations) == RIGID_OK);
        CHECK(iterations > 0 && iterations <= CHAIN_IK_MAX_ITERATIONS);
        for (i = 0; i < n; i++) CHECK_CLOSE(q[i], q_true[i], 1e-9);
    }
    tip_at(m, q, tip, xr);
    for (k = 0; k < 3; k++) CHECK_CLOSE(xr[k], x[k], 1e-11);
    for (k = 0; k < task.r; k++) {
        double held = 0.0;
        for (i = 0; i < n; i++) held += task.Z[k][i] * (q[i] - hold[i]);
        CHECK_CLOSE(held, 0.0, 1e-11);
    }
    /* along the straight path x(s) = x + s xd: q_d' = dq/ds, and J q_d' = x_d' */
    for (k = 0; k < 3; k++) {
        xd[k] = 0.01 * (k - 1);
        xdd[k] = 0.0;
    }
    CHECK(chain_ik_desired(m, &task, x, xd, xdd, q, qd, qdd) == RIGID_OK);
    jacobian_at(m, q, tip, J);
    for (r = 0; r < 3; r++) {
        double v = 0.0;
        for (i = 0; i < n; i++) v += J[r * n + i] * qd[i];
        CHECK_CLOSE(v, xd[r], 1e-11);
    }
    for (k = 0; k < 3; k++) xr[k] = x[k] + eps * xd[k];
    CHECK(chain_ik_desired(m, &task, xr, xd, xdd, qp, qdp, dummy) == RIGID_OK);
    for (k = 0; k < 3; k++) xr[k] = x[k] - eps * xd[k];
    CHECK(chain_ik_desired(m, &task, xr, xd, xdd, qm, qdm, dummy) == RIGID_OK);
    for (i = 0; i < n; i++) {
        CHECK_CLOSE((qp[i] - qm[i]) / (2 * eps), qd[i], 1e-7);
        CHECK_CLOSE((qdp[i] - qdm[i]) / (2 * eps), qdd[i], 1e-6);   /* x'' = 0: q'' from J' q' alone */
    }
    for (k = 0; k < 3; k++) xr[k] = x0[k] + 1e3;                     /* out of reach */
    CHECK(chain_ik_solve(m, &task, xr, q, NULL) == RIGID_ERR_UNREACHABLE);
    return 1;
}

int main(void)
{
    const double tip[3] = {0.05, -0.03, 0.12};
    int n, trial, used = 0;
    for (n = 3; n <= RIGID_MAX_DOF; n++)
        for (trial = 0; trial < 5; trial++) {
            RigidModel m;
            double q[RIGID_MAX_DOF], qd[RIGID_MAX_DOF];
            lcg_state = 1000u + 37u * (unsigned long)n + (unsigned long)trial;
            random_chain(n, &m);
            random_vector(n, -1, 1, q);
            random_vector(n, -1, 1, qd);
            test_jacobian_and_bias(&m, tip, q, qd);
            used += test_inverse_kinematics(&m, tip, q);
        }
    printf("inverse kinematics checked on %d of 25 random chains (the others near a singularity)\n", used);
    CHECK(used >= 18);
    {
        RigidModel m;
        ChainIkTask task;
        double q[2] = {0.1, 0.2};
        random_chain(2, &m);
        CHECK(chain_ik_task(&m, tip, q, &task) == RIGID_ERR_DOF);
        CHECK(chain_ik_task(NULL, tip, q, &task) == RIGID_ERR_ARGUMENT);
    }
    return UNIT_DONE();
}
