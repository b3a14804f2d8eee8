#include "rigid/serial_chain.h"
#include "rigid/chain_code.h"
#include <math.h>
#include <stddef.h>

/* ---- 3-vector / 3x3 helpers (row-major) ---- */

static void mat_vec(const double A[9], const double x[3], double y[3])
{
    y[0] = A[0] * x[0] + A[1] * x[1] + A[2] * x[2];
    y[1] = A[3] * x[0] + A[4] * x[1] + A[5] * x[2];
    y[2] = A[6] * x[0] + A[7] * x[1] + A[8] * x[2];
}

static void mat_t_vec(const double A[9], const double x[3], double y[3])
{
    y[0] = A[0] * x[0] + A[3] * x[1] + A[6] * x[2];
    y[1] = A[1] * x[0] + A[4] * x[1] + A[7] * x[2];
    y[2] = A[2] * x[0] + A[5] * x[1] + A[8] * x[2];
}

static void mat_mul(const double A[9], const double B[9], double C[9])
{
    int i, j;
    for (i = 0; i < 3; i++)
        for (j = 0; j < 3; j++) C[3 * i + j] = A[3 * i] * B[j] + A[3 * i + 1] * B[3 + j] + A[3 * i + 2] * B[6 + j];
}

static void cross(const double a[3], const double b[3], double c[3])
{
    c[0] = a[1] * b[2] - a[2] * b[1];
    c[1] = a[2] * b[0] - a[0] * b[2];
    c[2] = a[0] * b[1] - a[1] * b[0];
}

static double dot(const double a[3], const double b[3]) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

/* ---- model checks ---- */

RigidStatus rigid_model_check(const RigidModel *model)
{
    int i;
    if (model == NULL) return RIGID_ERR_ARGUMENT;
    if (model->n < 1 || model->n > RIGID_MAX_DOF) return RIGID_ERR_DOF;
    for (i = 0; i < model->n; i++) {
        const RigidJoint *j = &model->joint[i];
        if (!(fabs(dot(j->axis, j->axis) - 1.0) < 1e-9)) return RIGID_ERR_AXIS;
        if (!(j->mass >= 0.0) || !isfinite(j->mass)) return RIGID_ERR_MASS;
        if (!(j->rotor_inertia >= 0.0) || !isfinite(j->rotor_inertia)) return RIGID_ERR_MASS;
    }
    return RIGID_OK;
}

const char *rigid_status_message(RigidStatus status)
{
    switch (status) {
    case RIGID_OK: return "ok";
    case RIGID_ERR_DOF: return "number of joints must be between 1 and RIGID_MAX_DOF (7)";
    case RIGID_ERR_AXIS: return "joint axis must be a unit vector";
    case RIGID_ERR_MASS: return "link masses and rotor inertias must be finite and non-negative";
    case RIGID_ERR_NOT_SPD: return "mass matrix is not symmetric positive definite";
    case RIGID_ERR_UNREACHABLE: return "inverse kinematics: target outside the workspace or at a singularity";
    case RIGID_ERR_ARGUMENT: return "a required argument is NULL";
    }
    return "unknown status";
}

void rigid_axis_rotation(const double axis[3], double angle, double R[9])
{
    double c = cos(angle), s = sin(angle), v = 1.0 - c;
    double x = axis[0], y = axis[1], z = axis[2];
    R[0] = c + x * x * v;     R[1] = x * y * v - z * s; R[2] = x * z * v + y * s;
    R[3] = y * x * v + z * s; R[4] = c + y * y * v;     R[5] = y * z * v - x * s;
    R[6] = z * x * v - y * s; R[7] = z * y * v + x * s; R[8] = c + z * z * v;
}

/* ---- kinematics ---- */

void rigid_kinematics(const RigidModel *model, const double *q, RigidKinematics *kin)
{
    int i, k;
    if (model->code != NULL) {
        model->code->kinematics(q, kin);
        return;
    }
    for (i = 0; i < model->n; i++) kin->q[i] = q[i];
    for (i = 0; i < model->n; i++) {
        const RigidJoint *j = &model->joint[i];
        if (j->type == RIGID_REVOLUTE) {
            double Rq[9];
            rigid_axis_rotation(j->axis, q[i], Rq);
            mat_mul(j->rot, Rq, kin->R[i]);
            for (k = 0; k < 3; k++) kin->p[i][k] = j->origin[k];
        } else {
            double d[3];
            for (k = 0; k < 9; k++) kin->R[i][k] = j->rot[k];
            mat_vec(j->rot, j->axis, d);
            for (k = 0; k < 3; k++) kin->p[i][k] = j->origin[k] + d[k] * q[i];
        }
        if (i == 0) {
            for (k = 0; k < 9; k++) kin->Rw[0][k] = kin->R[0][k];
            for (k = 0; k < 3; k++) kin->pw[0][k] = kin->p[0][k];
        } else {
            double d[3];
            mat_mul(kin->Rw[i - 1], kin->R[i], kin->Rw[i]);
            mat_vec(kin->Rw[i - 1], kin->p[i], d);
            for (k = 0; k < 3; k++) kin->pw[i][k] = kin->pw[i - 1][k] + d[k];
        }
    }
}

/* ---- recursive Newton-Euler (link frames) ---- */

/* Backward recursion from the link wrenches F, N: tau_i = the force or moment along joint i's axis (no rotor
 * inertia). f, nt hold the force and moment exerted on link i+1, in frame i+1. */
static void rnea_backward(const RigidModel *model, const RigidKinematics *kin, double F[][3], double N[][3],
                          double *tau)
{
    double f[3] = {0, 0, 0}, nt[3] = {0, 0, 0};
    int n = model->n, i, k;
    for (i = n - 1; i >= 0; i--) {
        const RigidJoint *j = &model->joint[i];
        double fc[3] = {0, 0, 0}, nc[3] = {0, 0, 0}, t1[3];
        if (i + 1 < n) {
            mat_vec(kin->R[i + 1], f, fc);
            mat_vec(kin->R[i + 1], nt, nc);
            cross(kin->p[i + 1], fc, t1);
            for (k = 0; k < 3; k++) nc[k] += t1[k];
        }
        cross(j->com, F[i], t1);
        for (k = 0; k < 3; k++) {
            f[k] = F[i][k] + fc[k];
            nt[k] = N[i][k] + nc[k] + t1[k];
        }
        tau[i] = j->type == RIGID_REVOLUTE ? dot(j->axis, nt) : dot(j->axis, f);
    }
}

/* Motion of one link from its parent's (all in the respective own frames). */
typedef struct { double w[3], wd[3], a[3]; } LinkMotion;

/* Forward recursion for link i: angular velocity, angular acceleration, origin acceleration. */
static LinkMotion rnea_link_motion(const RigidJoint *j, const double R[9], const double p[3], const LinkMotion *parent,
                                   double qd, double qdd)
{
    LinkMotion m;
    double t1[3], t2[3], ab[3], zqd[3];
    int k;
    /* origin acceleration carried by the parent: a_p + wd_p x p + w_p x (w_p x p), in frame i */
    cross(parent->wd, p, t1);
    cross(parent->w, p, t2);
    cross(parent->w, t2, ab);
    for (k = 0; k < 3; k++) ab[k] += parent->a[k] + t1[k];
    mat_t_vec(R, ab, m.a);
    mat_t_vec(R, parent->w, m.w);
    mat_t_vec(R, parent->wd, m.wd);
    for (k = 0; k < 3; k++) zqd[k] = j->axis[k] * qd;
    cross(m.w, zqd, t1);
    if (j->type == RIGID_REVOLUTE) {
        for (k = 0; k < 3; k++) {
            m.w[k] += zqd[k];
            m.wd[k] += j->axis[k] * qdd + t1[k];
        }
    } else {
        /* sliding: relative acceleration plus Coriolis 2 w x v_rel */
        for (k = 0; k < 3; k++) m.a[k] += j->axis[k] * qdd + 2.0 * t1[k];
    }
    return m;
}

/* Newton and Euler equations of a link: force F = m a_c and moment N = I wd + w x I w about its COM. */
static void rnea_link_wrench(const RigidJoint *j, const LinkMotion *m, double F[3], double N[3])
{
    double t1[3], t2[3], ac[3], Iw[3], Iwd[3];
    int k;
    cross(m->wd, j->com, t1);
    cross(m->w, j->com, t2);
    cross(m->w, t2, ac);
    for (k = 0; k < 3; k++) F[k] = j->mass * (m->a[k] + t1[k] + ac[k]);
    mat_vec(j->inertia, m->w, Iw);
    mat_vec(j->inertia, m->wd, Iwd);
    cross(m->w, Iw, t1);
    for (k = 0; k < 3; k++) N[k] = Iwd[k] + t1[k];
}

void rigid_inverse_dynamics_k(const RigidModel *model, const RigidKinematics *kin, const double *qd,
                              const double *qdd, int with_gravity, double *tau)
{
    double F[RIGID_MAX_DOF][3], N[RIGID_MAX_DOF][3];
    LinkMotion motion = {{0, 0, 0}, {0, 0, 0}, {0, 0, 0}};
    int n = model->n, i, k;
    if (model->code != NULL) {   /* q'' = 0 (C q' + g, C q'): the shorter generated functions */
        const RigidChainCode *c = model->code;
        void (*at_rest)(const RigidKinematics *, const double *, double *) = with_gravity ? c->nle : c->bias;
        void (*full)(const RigidKinematics *, const double *, const double *, double *) = with_gravity ? c->rnea : c->rnea0;
        for (i = 0; i < n && qdd[i] == 0.0; i++) {}
        if (at_rest != NULL && i == n) {
            at_rest(kin, qd, tau);
            return;
        }
        if (full != NULL) {
            full(kin, qd, qdd, tau);
            return;
        }
    }
    /* base acceleration -g replaces the gravity force on every link */
    if (with_gravity) for (k = 0; k < 3; k++) motion.a[k] = -model->gravity[k];
    for (i = 0; i < n; i++) {
        motion = rnea_link_motion(&model->joint[i], kin->R[i], kin->p[i], &motion, qd[i], qdd[i]);
        rnea_link_wrench(&model->joint[i], &motion, F[i], N[i]);
    }
    rnea_backward(model, kin, F, N, tau);
    for (i = 0; i < n; i++) tau[i] += model->joint[i].rotor_inertia * qdd[i];
}

void rigid_inverse_dynamics(const RigidModel *model, const double *q, const double *qd, const double *qdd,
                            int with_gravity, double *tau)
{
    RigidKinematics kin;
    rigid_kinematics(model, q, &kin);
    rigid_inverse_dynamics_k(model, &kin, qd, qdd, with_gravity, tau);
}

/* ---- mass matrix and gravity from the link Jacobians (independent of the RNEA) ---- */

/* World joint axis z_j. */
static void joint_axis_world(const RigidModel *model, const RigidKinematics *kin, int j, double z[3])
{
    mat_vec(kin->Rw[j], model->joint[j].axis, z);
}

static void com_world(const RigidModel *model, const RigidKinematics *kin, int k, double c[3])
{
    double d[3];
    mat_vec(kin->Rw[k], model->joint[k].com, d);
    c[0] = kin->pw[k][0] + d[0];
    c[1] = kin->pw[k][1] + d[1];
    c[2] = kin->pw[k][2] + d[2];
}

static void linear_jacobian_column(const RigidModel *model, const RigidKinematics *kin, int j, const double z[3],
                                   const double c[3], double jv[3])
{
    if (model->joint[j].type == RIGID_REVOLUTE) {
        double r[3] = {c[0] - kin->pw[j][0], c[1] - kin->pw[j][1], c[2] - kin->pw[j][2]};
        cross(z, r, jv);
    } else {
        jv[0] = z[0];
        jv[1] = z[1];
        jv[2] = z[2];
    }
}

void rigid_mass_matrix_k(const RigidModel *model, const RigidKinematics *kin, double *M)
{
    int n = model->n, i, j, k;
    double z[RIGID_MAX_DOF][3];
    if (model->code != NULL && model->code->mass_matrix != NULL) {
        model->code->mass_matrix(kin, M);
        return;
    }
    for (i = 0; i < n * n; i++) M[i] = 0.0;
    for (j = 0; j < n; j++) joint_axis_world(model, kin, j, z[j]);
    for (k = 0; k < n; k++) {
        const RigidJoint *link = &model->joint[k];
        double c[3], Jv[RIGID_MAX_DOF][3], Jw[RIGID_MAX_DOF][3], IJ[RIGID_MAX_DOF][3], tmp[3];
        com_world(model, kin, k, c);
        for (j = 0; j <= k; j++) {
            linear_jacobian_column(model, kin, j, z[j], c, Jv[j]);
            if (model->joint[j].type == RIGID_REVOLUTE) {
                /* angular column in link-k coordinates, so the link inertia is used as given */
                mat_t_vec(kin->Rw[k], z[j], Jw[j]);
            } else {
                Jw[j][0] = Jw[j][1] = Jw[j][2] = 0.0;
            }
            mat_vec(link->inertia, Jw[j], tmp);
            IJ[j][0] = tmp[0];
            IJ[j][1] = tmp[1];
            IJ[j][2] = tmp[2];
        }
        for (i = 0; i <= k; i++)
            for (j = 0; j <= i; j++) {
                double mij = link->mass * dot(Jv[i], Jv[j]) + dot(Jw[i], IJ[j]);
                M[i * n + j] += mij;
                if (i != j) M[j * n + i] += mij;
            }
    }
    for (i = 0; i < n; i++) M[i * n + i] += model->joint[i].rotor_inertia;
}

void rigid_mass_matrix(const RigidModel *model, const double *q, double *M)
{
    RigidKinematics kin;
    rigid_kinematics(model, q, &kin);
    rigid_mass_matrix_k(model, &kin, M);
}

void rigid_gravity_k(const RigidModel *model, const RigidKinematics *kin, double *g)
{
    int n = model->n, j, k;
    double z[RIGID_MAX_DOF][3];
    if (model->code != NULL && model->code->gravity != NULL) {
        model->code->gravity(kin, g);
        return;
    }
    for (j = 0; j < n; j++) {
        joint_axis_world(model, kin, j, z[j]);
        g[j] = 0.0;
    }
    /* g_j = dU/dq_j = -sum_k m_k gravity . dc_k/dq_j */
    for (k = 0; k < n; k++) {
        double c[3], jv[3];
        com_world(model, kin, k, c);
        for (j = 0; j <= k; j++) {
            linear_jacobian_column(model, kin, j, z[j], c, jv);
            g[j] -= model->joint[k].mass * dot(model->gravity, jv);
        }
    }
}

void rigid_gravity(const RigidModel *model, const double *q, double *g)
{
    RigidKinematics kin;
    rigid_kinematics(model, q, &kin);
    rigid_gravity_k(model, &kin, g);
}

/* ---- velocity terms ---- */

void rigid_bias_k(const RigidModel *model, const RigidKinematics *kin, const double *v, double *c)
{
    double zero[RIGID_MAX_DOF] = {0};
    if (model->code != NULL && model->code->bias != NULL) {
        model->code->bias(kin, v, c);
        return;
    }
    rigid_inverse_dynamics_k(model, kin, v, zero, 0, c);
}

void rigid_bias(const RigidModel *model, const double *q, const double *v, double *c)
{
    RigidKinematics kin;
    rigid_kinematics(model, q, &kin);
    rigid_bias_k(model, &kin, v, c);
}

/* u x (v x p) + v x (u x p): twice the symmetric part of the bilinear w x (w x p) */
static void cross2_sym(const double u[3], const double v[3], const double p[3], double out[3])
{
    double t1[3], t2[3], a[3], b[3];
    cross(v, p, t1);
    cross(u, t1, a);
    cross(u, p, t2);
    cross(v, t2, b);
    out[0] = a[0] + b[0];
    out[1] = a[1] + b[1];
    out[2] = a[2] + b[2];
}

/* C(q, x) y in one pass: the RNEA with q'' = 0 and no gravity as the symmetric bilinear form B(x, y) with
 * B(v, v) = c(q, v). Velocities w^x, w^y are linear in x, y; every quadratic term u(v) x s(v) becomes
 * u^x x s^y + u^y x s^x, i.e. the recursion carries 2B (halved at the end, exactly). */
void rigid_coriolis_product_k(const RigidModel *model, const RigidKinematics *kin, const double *x,
                              const double *y, double *out)
{
    double F[RIGID_MAX_DOF][3], N[RIGID_MAX_DOF][3];
    double wx[3] = {0, 0, 0}, wy[3] = {0, 0, 0}, wd[3] = {0, 0, 0}, a[3] = {0, 0, 0};
    int n = model->n, i, k;
    if (model->code != NULL && model->code->coriolis != NULL) {
        model->code->coriolis(kin, x, y, out);
        return;
    }
    for (i = 0; i < n; i++) {
        const RigidJoint *j = &model->joint[i];
        const double *R = kin->R[i], *p = kin->p[i];
        double t1[3], ab[3], zx[3], zy[3], px[3], py[3], Ix[3], Iy[3];
        cross(wd, p, t1);
        cross2_sym(wx, wy, p, ab);
        for (k = 0; k < 3; k++) ab[k] += a[k] + t1[k];
        mat_t_vec(R, ab, a);
        mat_t_vec(R, wd, t1);
        for (k = 0; k < 3; k++) wd[k] = t1[k];
        mat_t_vec(R, wx, t1);
        for (k = 0; k < 3; k++) wx[k] = t1[k];
        mat_t_vec(R, wy, t1);
        for (k = 0; k < 3; k++) wy[k] = t1[k];
        for (k = 0; k < 3; k++) {
            zx[k] = j->axis[k] * x[i];
            zy[k] = j->axis[k] * y[i];
        }
        cross(wx, zy, px);
        cross(wy, zx, py);
        if (j->type == RIGID_REVOLUTE) {
            for (k = 0; k < 3; k++) {
                wx[k] += zx[k];
                wy[k] += zy[k];
                wd[k] += px[k] + py[k];
            }
        } else {
            for (k = 0; k < 3; k++) a[k] += 2.0 * (px[k] + py[k]);
        }
        cross(wd, j->com, t1);
        cross2_sym(wx, wy, j->com, ab);
        for (k = 0; k < 3; k++) F[i][k] = j->mass * (a[k] + t1[k] + ab[k]);
        mat_vec(j->inertia, wx, Ix);
        mat_vec(j->inertia, wy, Iy);
        mat_vec(j->inertia, wd, t1);
        cross(wx, Iy, px);
        cross(wy, Ix, py);
        for (k = 0; k < 3; k++) N[i][k] = t1[k] + (px[k] + py[k]);
    }
    rnea_backward(model, kin, F, N, out);   /* linear: 2B, halved */
    for (i = 0; i < n; i++) out[i] *= 0.5;
}

void rigid_coriolis_product(const RigidModel *model, const double *q, const double *x, const double *y,
                            double *out)
{
    RigidKinematics kin;
    rigid_kinematics(model, q, &kin);
    rigid_coriolis_product_k(model, &kin, x, y, out);
}

void rigid_coriolis_matrix(const RigidModel *model, const double *q, const double *qd, double *C)
{
    RigidKinematics kin;
    double e[RIGID_MAX_DOF] = {0}, col[RIGID_MAX_DOF];
    int n = model->n, i, j;
    rigid_kinematics(model, q, &kin);
    for (j = 0; j < n; j++) {
        e[j] = 1.0;
        rigid_coriolis_product_k(model, &kin, qd, e, col);
        for (i = 0; i < n; i++) C[i * n + j] = col[i];
        e[j] = 0.0;
    }
}

/* ---- friction (14), forward dynamics, energy ---- */

/* B tanh(x); for B = +-0 and finite x, B x: the same signed zero (tanh keeps the sign of x) without the tanh */
static double coulomb(double B, double x)
{
    return B == 0.0 && isfinite(x) ? B * x : B * tanh(x);
}

void rigid_friction(const RigidFriction *friction, int n, const double *qd, double *f)
{
    int i;
    for (i = 0; i < n; i++) {
        if (friction == NULL) {
            f[i] = 0.0;
            continue;
        }
        /* (14): 1 - 2/(1 + exp(2 w v)) = tanh(w v), written with tanh so large |w v| cannot overflow */
        f[i] = friction->Bv[i] * qd[i] + coulomb(friction->Bf1[i], friction->w1[i] * qd[i])
             + coulomb(friction->Bf2[i], friction->w2[i] * qd[i]);
    }
}

/* The Cholesky kernels are inlined with n a constant for the chains of the generated robots (6 and 7 joints), so
 * that their loops unroll: the same operations in the same order, faster. */
#if defined(__GNUC__) && !defined(__clang__)
#define FIXED_N_KERNEL static inline __attribute__((always_inline))
#define UNROLL _Pragma("GCC unroll 7")
#else   /* clang (the fuzz builds): a full unroll under UBSan took 25 s of compile for this file */
#define FIXED_N_KERNEL static
#define UNROLL
#endif

FIXED_N_KERNEL RigidStatus cholesky_n(const int n, const double *M, double *L)
{
    int i, j, k;
    UNROLL for (i = 0; i < n * n; i++) L[i] = 0.0;
    UNROLL for (j = 0; j < n; j++) {
        double d = M[j * n + j];
        UNROLL for (k = 0; k < j; k++) d -= L[j * n + k] * L[j * n + k];
        if (!(d > 0.0) || !isfinite(d)) return RIGID_ERR_NOT_SPD;
        L[j * n + j] = sqrt(d);
        UNROLL for (i = j + 1; i < n; i++) {
            double s = M[i * n + j];
            UNROLL for (k = 0; k < j; k++) s -= L[i * n + k] * L[j * n + k];
            L[i * n + j] = s / L[j * n + j];
        }
    }
    return RIGID_OK;
}

FIXED_N_KERNEL void cholesky_solve_n(const int n, const double *L, const double *b, double *x)
{
    double y[RIGID_MAX_DOF];
    int i, k;
    UNROLL for (i = 0; i < n; i++) {
        double s = b[i];
        UNROLL for (k = 0; k < i; k++) s -= L[i * n + k] * y[k];
        y[i] = s / L[i * n + i];
    }
    UNROLL for (i = n - 1; i >= 0; i--) {
        double s = y[i];
        UNROLL for (k = i + 1; k < n; k++) s -= L[k * n + i] * x[k];
        x[i] = s / L[i * n + i];
    }
}

/* cholesky_solve_n for two right-hand sides in one sweep over L, each operation for operation as there */
FIXED_N_KERNEL void cholesky_solve2_n(const int n, const double *L, const double *b1, const double *b2, double *x1,
                                      double *x2)
{
    double y1[RIGID_MAX_DOF], y2[RIGID_MAX_DOF];
    int i, k;
    UNROLL for (i = 0; i < n; i++) {
        double s1 = b1[i], s2 = b2[i];
        UNROLL for (k = 0; k < i; k++) {
            s1 -= L[i * n + k] * y1[k];
            s2 -= L[i * n + k] * y2[k];
        }
        y1[i] = s1 / L[i * n + i];
        y2[i] = s2 / L[i * n + i];
    }
    UNROLL for (i = n - 1; i >= 0; i--) {
        double s1 = y1[i], s2 = y2[i];
        UNROLL for (k = i + 1; k < n; k++) {
            s1 -= L[k * n + i] * x1[k];
            s2 -= L[k * n + i] * x2[k];
        }
        x1[i] = s1 / L[i * n + i];
        x2[i] = s2 / L[i * n + i];
    }
}

RigidStatus rigid_cholesky(int n, const double *M, double *L)
{
    return n == 7 ? cholesky_n(7, M, L) : n == 6 ? cholesky_n(6, M, L) : cholesky_n(n, M, L);
}

void rigid_cholesky_solve(int n, const double *L, const double *b, double *x)
{
    if (n == 7) cholesky_solve_n(7, L, b, x);
    else if (n == 6) cholesky_solve_n(6, L, b, x);
    else cholesky_solve_n(n, L, b, x);
}

void rigid_cholesky_solve2(int n, const double *L, const double *b1, const double *b2, double *x1, double *x2)
{
    if (n == 7) cholesky_solve2_n(7, L, b1, b2, x1, x2);
    else if (n == 6) cholesky_solve2_n(6, L, b1, b2, x1, x2);
    else cholesky_solve2_n(n, L, b1, b2, x1, x2);
}

RigidStatus rigid_forward_dynamics(const RigidModel *model, const RigidFriction *friction, const double *q,
                                   const double *qd, const double *tau, double *qdd)
{
    RigidKinematics kin;
    double M[RIGID_MAX_DOF * RIGID_MAX_DOF], L[RIGID_MAX_DOF * RIGID_MAX_DOF];
    double zero[RIGID_MAX_DOF] = {0}, h[RIGID_MAX_DOF], f[RIGID_MAX_DOF], rhs[RIGID_MAX_DOF];
    RigidStatus status;
    int i, n = model->n;
    if (model->code != NULL && model->code->aba != NULL) {   /* articulated bodies: the same q'' without forming M */
        rigid_friction(friction, n, qd, f);
        for (i = 0; i < n; i++) rhs[i] = tau[i] - f[i];
        model->code->kinematics(q, &kin);
        return model->code->aba(&kin, qd, rhs, qdd);
    }
    if (model->code != NULL && model->code->local_kinematics != NULL)   /* M, h read no world pose */
        model->code->local_kinematics(q, &kin);
    else
        rigid_kinematics(model, q, &kin);
    rigid_mass_matrix_k(model, &kin, M);
    status = rigid_cholesky(n, M, L);
    if (status != RIGID_OK) return status;
    /* h = C(q,q')q' + g(q) in one RNEA pass with q'' = 0 */
    rigid_inverse_dynamics_k(model, &kin, qd, zero, 1, h);
    rigid_friction(friction, n, qd, f);
    for (i = 0; i < n; i++) rhs[i] = tau[i] - h[i] - f[i];
    rigid_cholesky_solve(n, L, rhs, qdd);
    return RIGID_OK;
}

double rigid_energy(const RigidModel *model, const double *q, const double *qd)
{
    RigidKinematics kin;
    double M[RIGID_MAX_DOF * RIGID_MAX_DOF], T = 0.0, U = 0.0;
    int n = model->n, i, j;
    rigid_kinematics(model, q, &kin);
    rigid_mass_matrix_k(model, &kin, M);
    for (i = 0; i < n; i++)
        for (j = 0; j < n; j++) T += 0.5 * qd[i] * M[i * n + j] * qd[j];
    for (i = 0; i < n; i++) {
        double c[3];
        com_world(model, &kin, i, c);
        U -= model->joint[i].mass * dot(model->gravity, c);
    }
    return T + U;
}
