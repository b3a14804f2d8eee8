#include "rigid/chain_ik.h"
#include <math.h>
#include <string.h>

static void mat_vec3(const double R[9], const double v[3], double out[3])
{
    int r;
    for (r = 0; r < 3; r++) out[r] = R[3 * r] * v[0] + R[3 * r + 1] * v[1] + R[3 * r + 2] * v[2];
}

static void cross(const double a[3], const double b[3], double out[3])
{
    out[0] = a[1] * b[2] - a[2] * b[1];
    out[1] = a[2] * b[0] - a[0] * b[2];
    out[2] = a[0] * b[1] - a[1] * b[0];
}

void chain_tip_position(const RigidKinematics *kin, int n, const double tip[3], double x[3])
{
    double d[3];
    int k;
    mat_vec3(kin->Rw[n - 1], tip, d);
    for (k = 0; k < 3; k++) x[k] = kin->pw[n - 1][k] + d[k];
}

/* Column i of the Jacobian of a point p fixed to a link at or after joint i: z_i x (p - o_i) (revolute, the axis
 * passes through the origin o_i of frame i) or z_i (prismatic). */
static void column(const RigidModel *model, const RigidKinematics *kin, int i, const double p[3], double out[3])
{
    double z[3], d[3];
    int k;
    mat_vec3(kin->Rw[i], model->joint[i].axis, z);
    if (model->joint[i].type == RIGID_PRISMATIC) {
        for (k = 0; k < 3; k++) out[k] = z[k];
        return;
    }
    for (k = 0; k < 3; k++) d[k] = p[k] - kin->pw[i][k];
    cross(z, d, out);
}

void chain_tip_jacobian(const RigidModel *model, const RigidKinematics *kin, const double tip[3], double *J)
{
    double x[3], c[3];
    int i, k, n = model->n;
    chain_tip_position(kin, n, tip, x);
    for (i = 0; i < n; i++) {
        column(model, kin, i, x, c);
        for (k = 0; k < 3; k++) J[k * n + i] = c[k];
    }
}

/* Velocity of a point p fixed to link `last`: sum_{k <= last} column_k(p) q'_k. */
static void point_velocity(const RigidModel *model, const RigidKinematics *kin, int last, const double p[3],
                           const double *qd, double v[3])
{
    double c[3];
    int i, k;
    v[0] = v[1] = v[2] = 0.0;
    for (i = 0; i <= last; i++) {
        column(model, kin, i, p, c);
        for (k = 0; k < 3; k++) v[k] += c[k] * qd[i];
    }
}

void chain_tip_bias_acceleration(const RigidModel *model, const RigidKinematics *kin, const double tip[3],
                                 const double *qd, double a[3])
{
    /* J' q' = sum_i q'_i d/dt column_i: z_i' = w_i x z_i (w_i: angular velocity of frame i); revolute
     * d/dt [z_i x (x - o_i)] = z_i' x (x - o_i) + z_i x (x' - o_i'), prismatic d/dt z_i = z_i'. */
    double x[3], xv[3], w[3] = {0.0, 0.0, 0.0};
    int i, k, n = model->n;
    chain_tip_position(kin, n, tip, x);
    point_velocity(model, kin, n - 1, x, qd, xv);
    a[0] = a[1] = a[2] = 0.0;
    for (i = 0; i < n; i++) {
        double z[3], zd[3], t1[3], t2[3], d[3], dv[3], ov[3];
        mat_vec3(kin->Rw[i], model->joint[i].axis, z);
        if (model->joint[i].type == RIGID_REVOLUTE)
            for (k = 0; k < 3; k++) w[k] += z[k] * qd[i];
        cross(w, z, zd);
        if (model->joint[i].type == RIGID_PRISMATIC) {
            for (k = 0; k < 3; k++) a[k] += zd[k] * qd[i];
            continue;
        }
        point_velocity(model, kin, i, kin->pw[i], qd, ov);
        for (k = 0; k < 3; k++) {
            d[k] = x[k] - kin->pw[i][k];
            dv[k] = xv[k] - ov[k];
        }
        cross(zd, d, t1);
        cross(z, dv, t2);
        for (k = 0; k < 3; k++) a[k] += (t1[k] + t2[k]) * qd[i];
    }
}

RigidStatus chain_ik_task(const RigidModel *model, const double tip[3], const double *q_hold, ChainIkTask *task)
{
    RigidKinematics kin;
    double J[3 * RIGID_MAX_DOF], basis[RIGID_MAX_DOF][RIGID_MAX_DOF];
    int n, i, k, m, found = 0, rank = 0;
    if (model == NULL || tip == NULL || q_hold == NULL || task == NULL) return RIGID_ERR_ARGUMENT;
    n = model->n;
    if (n < 3 || n > RIGID_MAX_DOF) return RIGID_ERR_DOF;
    memset(task, 0, sizeof *task);
    task->n = n;
    task->r = n - 3;
    for (k = 0; k < 3; k++) task->tip[k] = tip[k];
    for (i = 0; i < n; i++) task->q_hold[i] = q_hold[i];
    rigid_kinematics(model, q_hold, &kin);
    chain_tip_jacobian(model, &kin, tip, J);
    /* Gram-Schmidt (twice) over the rows of J, then over e_1..e_n: the vectors after the rows span null(J) */
    for (m = 0; m < 3 + n && found < n; m++) {
        double v[RIGID_MAX_DOF], norm = 0.0, scale = 0.0;
        int pass;
        for (i = 0; i < n; i++) v[i] = m < 3 ? J[m * n + i] : (i == m - 3 ? 1.0 : 0.0);
        for (i = 0; i < n; i++) scale += v[i] * v[i];
        scale = sqrt(scale);
        for (pass = 0; pass < 2; pass++)
            for (k = 0; k < found; k++) {
                double dot = 0.0;
                for (i = 0; i < n; i++) dot += basis[k][i] * v[i];
                for (i = 0; i < n; i++) v[i] -= dot * basis[k][i];
            }
        for (i = 0; i < n; i++) norm += v[i] * v[i];
        norm = sqrt(norm);
        if (!(norm > 1e-9 * (scale > 0.0 ? scale : 1.0))) continue;
        for (i = 0; i < n; i++) basis[found][i] = v[i] / norm;
        if (m < 3) rank++;
        found++;
    }
    if (rank < 3 || found != n) return RIGID_ERR_UNREACHABLE;
    for (k = 0; k < task->r; k++)
        for (i = 0; i < n; i++) task->Z[k][i] = basis[3 + k][i];
    return RIGID_OK;
}

/* The extended Jacobian A = [J; Z^T] (n x n, row-major) at the kinematics kin, and the residual
 * F = [x(q) - x_d; Z^T (q - q_hold)]. */
static void extended(const RigidModel *model, const ChainIkTask *task, const RigidKinematics *kin, const double *q,
                     const double x_d[3], double *A, double *F)
{
    double J[3 * RIGID_MAX_DOF], x[3];
    int n = task->n, i, k;
    chain_tip_jacobian(model, kin, task->tip, J);
    for (i = 0; i < 3 * n; i++) A[i] = J[i];
    for (k = 0; k < task->r; k++)
        for (i = 0; i < n; i++) A[(3 + k) * n + i] = task->Z[k][i];
    if (F == NULL) return;
    chain_tip_position(kin, n, task->tip, x);
    for (k = 0; k < 3; k++) F[k] = x[k] - x_d[k];
    for (k = 0; k < task->r; k++) {
        F[3 + k] = 0.0;
        for (i = 0; i < n; i++) F[3 + k] += task->Z[k][i] * (q[i] - task->q_hold[i]);
    }
}

/* y = (A^T A + damping I)^-1 A^T b. */
static RigidStatus least_squares(int n, const double *A, const double *b, double damping, double *y)
{
    double N[RIGID_MAX_DOF * RIGID_MAX_DOF], L[RIGID_MAX_DOF * RIGID_MAX_DOF], rhs[RIGID_MAX_DOF];
    int i, j, k;
    for (i = 0; i < n; i++) {
        rhs[i] = 0.0;
        for (k = 0; k < n; k++) rhs[i] += A[k * n + i] * b[k];
        for (j = 0; j < n; j++) {
            double s = 0.0;
            for (k = 0; k < n; k++) s += A[k * n + i] * A[k * n + j];
            N[i * n + j] = s + (i == j ? damping : 0.0);
        }
    }
    if (rigid_cholesky(n, N, L) != RIGID_OK) return RIGID_ERR_UNREACHABLE;
    rigid_cholesky_solve(n, L, rhs, y);
    return RIGID_OK;
}

RigidStatus chain_ik_solve(const RigidModel *model, const ChainIkTask *task, const double x[3], double *q,
                           int *iterations)
{
    RigidKinematics kin;
    double A[RIGID_MAX_DOF * RIGID_MAX_DOF], F[RIGID_MAX_DOF], dq[RIGID_MAX_DOF];
    int n, i, it;
    if (model == NULL || task == NULL || x == NULL || q == NULL) return RIGID_ERR_ARGUMENT;
    n = task->n;
    if (n != model->n || n < 3) return RIGID_ERR_DOF;
    for (i = 0; i < n; i++) q[i] = task->q_hold[i];
    for (it = 0; it <= CHAIN_IK_MAX_ITERATIONS; it++) {
        double residual = 0.0, largest = 0.0, damping;
        rigid_kinematics(model, q, &kin);
        extended(model, task, &kin, q, x, A, F);
        for (i = 0; i < n; i++) residual += F[i] * F[i];
        if (!isfinite(residual)) break;
        if (sqrt(residual) <= CHAIN_IK_TOLERANCE) {
            if (iterations != NULL) *iterations = it;
            return RIGID_OK;
        }
        /* damping lambda^2 fading with the residual: Gauss-Newton (quadratic) near the solution */
        damping = CHAIN_IK_DAMPING * fmin(1.0, sqrt(residual) / CHAIN_IK_DAMPING_SCALE);
        if (it == CHAIN_IK_MAX_ITERATIONS || least_squares(n, A, F, damping, dq) != RIGID_OK) break;
        for (i = 0; i < n; i++) if (fabs(dq[i]) > largest) largest = fabs(dq[i]);
        for (i = 0; i < n; i++) q[i] -= largest > CHAIN_IK_MAX_STEP ? dq[i] * CHAIN_IK_MAX_STEP / largest : dq[i];
    }
    if (iterations != NULL) *iterations = it;
    return RIGID_ERR_UNREACHABLE;
}

RigidStatus chain_ik_desired(const RigidModel *model, const ChainIkTask *task, const double x[3],
                             const double xd[3], const double xdd[3], double *q, double *qd, double *qdd)
{
    RigidKinematics kin;
    double A[RIGID_MAX_DOF * RIGID_MAX_DOF], b[RIGID_MAX_DOF] = {0.0}, bias[3];
    int k;
    RigidStatus s = chain_ik_solve(model, task, x, q, NULL);
    if (s != RIGID_OK) return s;
    rigid_kinematics(model, q, &kin);
    extended(model, task, &kin, q, x, A, NULL);
    for (k = 0; k < 3; k++) b[k] = xd[k];
    if (least_squares(task->n, A, b, 0.0, qd) != RIGID_OK) return RIGID_ERR_UNREACHABLE;   /* A qd = [x'; 0] */
    chain_tip_bias_acceleration(model, &kin, task->tip, qd, bias);
    for (k = 0; k < 3; k++) b[k] = xdd[k] - bias[k];
    return least_squares(task->n, A, b, 0.0, qdd) != RIGID_OK ? RIGID_ERR_UNREACHABLE : RIGID_OK;
}
