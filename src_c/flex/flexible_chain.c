#include "flex/flexible_chain.h"
#include "flex/flex1_closed.h"
#include "rigid/chain_code.h"
#include <math.h>
#include <stddef.h>
#include <string.h>

/* ---- jet vectors (3) and matrices (3x3 row-major) ---- */

static void jv_cross(const Jet a[3], const Jet b[3], Jet c[3])
{
    c[0] = jet_sub(jet_mul(a[1], b[2]), jet_mul(a[2], b[1]));
    c[1] = jet_sub(jet_mul(a[2], b[0]), jet_mul(a[0], b[2]));
    c[2] = jet_sub(jet_mul(a[0], b[1]), jet_mul(a[1], b[0]));
}

/* constant vector x jet vector */
static void cv_cross(const double a[3], const Jet b[3], Jet c[3])
{
    c[0] = jet_sub(jet_scale(b[2], a[1]), jet_scale(b[1], a[2]));
    c[1] = jet_sub(jet_scale(b[0], a[2]), jet_scale(b[2], a[0]));
    c[2] = jet_sub(jet_scale(b[1], a[0]), jet_scale(b[0], a[1]));
}

static Jet cv_dot(const double a[3], const Jet b[3])
{
    return jet_add(jet_add(jet_scale(b[0], a[0]), jet_scale(b[1], a[1])), jet_scale(b[2], a[2]));
}

/* y = A x, A a jet matrix */
static void jm_vec(const Jet A[9], const Jet x[3], Jet y[3])
{
    int i;
    for (i = 0; i < 3; i++)
        y[i] = jet_add(jet_add(jet_mul(A[3 * i], x[0]), jet_mul(A[3 * i + 1], x[1])), jet_mul(A[3 * i + 2], x[2]));
}

/* y = A' x */
static void jm_t_vec(const Jet A[9], const Jet x[3], Jet y[3])
{
    int i;
    for (i = 0; i < 3; i++)
        y[i] = jet_add(jet_add(jet_mul(A[i], x[0]), jet_mul(A[3 + i], x[1])), jet_mul(A[6 + i], x[2]));
}

/* y = A x, A constant */
static void cm_vec(const double A[9], const Jet x[3], Jet y[3])
{
    int i;
    for (i = 0; i < 3; i++)
        y[i] = jet_add(jet_add(jet_scale(x[0], A[3 * i]), jet_scale(x[1], A[3 * i + 1])), jet_scale(x[2], A[3 * i + 2]));
}

/* ---- kinematics along the motion q(t) = q + qd t + qdd t^2 / 2 ---- */

static void jet_kinematics(const RigidModel *model, const Jet *q, FlexJetKinematics *kin)
{
    int i, r, c;
    if (model->code != NULL && model->code->jet_kinematics != NULL) {
        model->code->jet_kinematics(q, kin);
        return;
    }
    for (i = 0; i < model->n; i++) kin->q[i] = q[i];
    for (i = 0; i < model->n; i++) {
        const RigidJoint *j = &model->joint[i];
        if (j->type == RIGID_REVOLUTE) {
            /* Rodrigues on jets: Rq = c I + s [axis]x + (1 - c) axis axis' */
            Jet s, co, v, Rq[9];
            const double *a = j->axis;
            jet_sincos(q[i], &s, &co);
            v = jet_sub(jet_const(1.0), co);
            for (r = 0; r < 3; r++)
                for (c = 0; c < 3; c++) Rq[3 * r + c] = jet_scale(v, a[r] * a[c]);
            for (r = 0; r < 3; r++) Rq[4 * r] = jet_add(Rq[4 * r], co);
            Rq[1] = jet_sub(Rq[1], jet_scale(s, a[2])); Rq[2] = jet_add(Rq[2], jet_scale(s, a[1]));
            Rq[3] = jet_add(Rq[3], jet_scale(s, a[2])); Rq[5] = jet_sub(Rq[5], jet_scale(s, a[0]));
            Rq[6] = jet_sub(Rq[6], jet_scale(s, a[1])); Rq[7] = jet_add(Rq[7], jet_scale(s, a[0]));
            for (r = 0; r < 3; r++)
                for (c = 0; c < 3; c++)
                    kin->R[i][3 * r + c] = jet_add(jet_add(jet_scale(Rq[c], j->rot[3 * r]),
                                                           jet_scale(Rq[3 + c], j->rot[3 * r + 1])),
                                                   jet_scale(Rq[6 + c], j->rot[3 * r + 2]));
            for (r = 0; r < 3; r++) kin->p[i][r] = jet_const(j->origin[r]);
        } else {
            for (r = 0; r < 9; r++) kin->R[i][r] = jet_const(j->rot[r]);
            for (r = 0; r < 3; r++) {
                double d = j->rot[3 * r] * j->axis[0] + j->rot[3 * r + 1] * j->axis[1] + j->rot[3 * r + 2] * j->axis[2];
                kin->p[i][r] = jet_add(jet_const(j->origin[r]), jet_scale(q[i], d));
            }
        }
    }
}

/* ---- recursive Newton-Euler on jets (the recursion of rigid/serial_chain.c, link frames) ---- */

typedef struct { Jet w[3], wd[3], a[3]; } JetMotion;

static void jet_link_motion(const RigidJoint *j, const Jet R[9], const Jet p[3], const JetMotion *parent, Jet qd,
                            Jet qdd, JetMotion *m)
{
    Jet t1[3], t2[3], ab[3], zqd[3];
    int k;
    jv_cross(parent->wd, p, t1);
    jv_cross(parent->w, p, t2);
    jv_cross(parent->w, t2, ab);
    for (k = 0; k < 3; k++) ab[k] = jet_add(ab[k], jet_add(parent->a[k], t1[k]));
    jm_t_vec(R, ab, m->a);
    jm_t_vec(R, parent->w, m->w);
    jm_t_vec(R, parent->wd, m->wd);
    for (k = 0; k < 3; k++) zqd[k] = jet_scale(qd, j->axis[k]);
    jv_cross(m->w, zqd, t1);
    if (j->type == RIGID_REVOLUTE) {
        for (k = 0; k < 3; k++) {
            m->w[k] = jet_add(m->w[k], zqd[k]);
            m->wd[k] = jet_add(m->wd[k], jet_add(jet_scale(qdd, j->axis[k]), t1[k]));
        }
    } else {
        for (k = 0; k < 3; k++) m->a[k] = jet_add(m->a[k], jet_add(jet_scale(qdd, j->axis[k]), jet_scale(t1[k], 2.0)));
    }
}

static void jet_link_wrench(const RigidJoint *j, const JetMotion *m, Jet F[3], Jet Nm[3])
{
    Jet t1[3], t2[3], ac[3], Iw[3], Iwd[3];
    int k;
    cv_cross(j->com, m->wd, t1);   /* wd x com = -(com x wd) */
    cv_cross(j->com, m->w, t2);    /* w x com = -(com x w) */
    for (k = 0; k < 3; k++) {
        t1[k] = jet_scale(t1[k], -1.0);
        t2[k] = jet_scale(t2[k], -1.0);
    }
    jv_cross(m->w, t2, ac);
    for (k = 0; k < 3; k++) F[k] = jet_scale(jet_add(m->a[k], jet_add(t1[k], ac[k])), j->mass);
    cm_vec(j->inertia, m->w, Iw);
    cm_vec(j->inertia, m->wd, Iwd);
    jv_cross(m->w, Iw, t1);
    for (k = 0; k < 3; k++) Nm[k] = jet_add(Iwd[k], t1[k]);
}

/* tau(t) = M(q) q'' + C(q, q') q' (+ g(q)) along jets of q (in kin), q' and q''. */
static void jet_inverse_dynamics(const RigidModel *model, const FlexJetKinematics *kin, const Jet *qd,
                                 const Jet *qdd, int with_gravity, Jet *tau)
{
    Jet F[FLEX_MAX_DOF][3], Nm[FLEX_MAX_DOF][3], f[3], nt[3];
    JetMotion motion;
    int n = model->n, i, k;
    if (model->code != NULL && model->code->jet_rnea != NULL && with_gravity) {   /* generated: with gravity */
        model->code->jet_rnea(kin, qd, qdd, tau);
        return;
    }
    for (k = 0; k < 3; k++) {
        motion.w[k] = motion.wd[k] = jet_const(0.0);
        motion.a[k] = jet_const(with_gravity ? -model->gravity[k] : 0.0);   /* base acceleration -g */
        f[k] = nt[k] = jet_const(0.0);
    }
    for (i = 0; i < n; i++) {
        JetMotion next;
        jet_link_motion(&model->joint[i], kin->R[i], kin->p[i], &motion, qd[i], qdd[i], &next);
        motion = next;
        jet_link_wrench(&model->joint[i], &motion, F[i], Nm[i]);
    }
    for (i = n - 1; i >= 0; i--) {
        const RigidJoint *j = &model->joint[i];
        Jet fc[3], nc[3], t1[3];
        for (k = 0; k < 3; k++) fc[k] = nc[k] = jet_const(0.0);
        if (i + 1 < n) {
            jm_vec(kin->R[i + 1], f, fc);
            jm_vec(kin->R[i + 1], nt, nc);
            jv_cross(kin->p[i + 1], fc, t1);
            for (k = 0; k < 3; k++) nc[k] = jet_add(nc[k], t1[k]);
        }
        cv_cross(j->com, F[i], t1);
        for (k = 0; k < 3; k++) {
            f[k] = jet_add(F[i][k], fc[k]);
            nt[k] = jet_add(Nm[i][k], jet_add(nc[k], t1[k]));
        }
        tau[i] = jet_add(j->type == RIGID_REVOLUTE ? cv_dot(j->axis, nt) : cv_dot(j->axis, f),
                         jet_scale(qdd[i], j->rotor_inertia));
    }
}

/* Jets of a motion: x(t) = x0 + x1 t + x2 t^2 / 2 (second coefficient x2 / 2). */
static void motion_jets(int n, const double *x0, const double *x1, const double *x2, Jet *x)
{
    int i;
    for (i = 0; i < n; i++) {
        x[i] = jet_const(x0[i]);
        x[i].c[1] = x1[i];
        x[i].c[2] = x2 != NULL ? 0.5 * x2[i] : 0.0;
    }
}

void flex_mass_derivatives(const FlexModel *model, FlexWorkspace *ws, const double *q, const double *qd,
                           const double *qdd, double M[3][FLEX_MAX_DOF * FLEX_MAX_DOF])
{
    Jet qj[FLEX_MAX_DOF], zero[FLEX_MAX_DOF], unit[FLEX_MAX_DOF], col[FLEX_MAX_DOF];
    int n = model->links.n, i, j;
    motion_jets(n, q, qd, qdd, qj);
    jet_kinematics(&model->links, qj, &ws->kin);
    for (i = 0; i < FLEX_MAX_DOF; i++) zero[i] = unit[i] = jet_const(0.0);
    for (j = 0; j < n; j++) {
        /* column j of M(q(t)): tau for q' = 0, q'' = e_j, no gravity */
        unit[j] = jet_const(1.0);
        jet_inverse_dynamics(&model->links, &ws->kin, zero, unit, 0, col);
        unit[j] = jet_const(0.0);
        for (i = 0; i < n; i++) {
            M[0][i * n + j] = col[i].c[0];
            M[1][i * n + j] = col[i].c[1];
            M[2][i * n + j] = 2.0 * col[i].c[2];
        }
    }
}

/* N jets with the kinematics of q already in ws->kin. */
static void bias_jets(const FlexModel *model, FlexWorkspace *ws, const double *qd, const double *qdd,
                      const double *qddd, double N[3][FLEX_MAX_DOF])
{
    Jet qdj[FLEX_MAX_DOF] = {{{0.0}}}, zero[FLEX_MAX_DOF], out[FLEX_MAX_DOF];
    int n = model->links.n, i;
    motion_jets(n, qd, qdd, qddd, qdj);
    for (i = 0; i < FLEX_MAX_DOF; i++) zero[i] = jet_const(0.0);
    jet_inverse_dynamics(&model->links, &ws->kin, qdj, zero, 1, out);
    for (i = 0; i < n; i++) {
        N[0][i] = out[i].c[0];
        N[1][i] = out[i].c[1];
        N[2][i] = 2.0 * out[i].c[2];
    }
}

void flex_bias_derivatives(const FlexModel *model, FlexWorkspace *ws, const double *q, const double *qd,
                           const double *qdd, const double *qddd, double N[3][FLEX_MAX_DOF])
{
    Jet qj[FLEX_MAX_DOF];
    motion_jets(model->links.n, q, qd, qdd, qj);
    jet_kinematics(&model->links, qj, &ws->kin);
    bias_jets(model, ws, qd, qdd, qddd, N);
}

void flex_derivatives(const FlexModel *model, FlexWorkspace *ws, const double *q, const double *qd,
                      const double *qdd, const double *qddd, FlexDerivatives *out)
{
    if (flex1_closed_applies(&model->links)) {   /* n = 1: closed form (flex1_closed.h) */
        Flex1Closed f = flex1_closed_of(&model->links);
        double M[3], N[3];
        int k;
        flex1_closed_derivatives(&f, q[0], qd[0], qdd[0], M, N);
        for (k = 0; k < 3; k++) {
            out->M[k][0] = M[k];
            out->N[k][0] = N[k];
        }
        return;
    }
    flex_mass_derivatives(model, ws, q, qd, qdd, out->M);   /* leaves the kinematics of q(t) in ws */
    bias_jets(model, ws, qd, qdd, qddd, out->N);
}

/* ---- model checks ---- */

FlexStatus flex_model_check(const FlexModel *model)
{
    int i;
    if (model == NULL) return FLEX_ERR_ARGUMENT;
    if (rigid_model_check(&model->links) != RIGID_OK) return FLEX_ERR_LINKS;
    for (i = 0; i < model->links.n; i++) {
        if (!(model->K[i] > 0.0) || !isfinite(model->K[i])) return FLEX_ERR_JOINTS;
        if (!(model->J[i] > 0.0) || !isfinite(model->J[i])) return FLEX_ERR_JOINTS;
        if (!(model->B[i] >= 0.0) || !isfinite(model->B[i])) return FLEX_ERR_JOINTS;
    }
    return FLEX_OK;
}

const char *flex_status_message(FlexStatus status)
{
    switch (status) {
    case FLEX_OK: return "ok";
    case FLEX_ERR_LINKS: return "invalid link chain (masses, inertias, axes or number of joints)";
    case FLEX_ERR_JOINTS: return "joint stiffness K and rotor inertia J must be finite and > 0, damping B >= 0";
    case FLEX_ERR_NOT_SPD: return "link mass matrix M(q) is not symmetric positive definite";
    case FLEX_ERR_ARGUMENT: return "a required argument is NULL";
    }
    return "unknown status";
}

/* ---- reduced model (1)-(3) ---- */

FlexStatus flex_plant_derivatives(const FlexModel *model, FlexWorkspace *ws, const double *x, const double *tau,
                                  double *dx)
{
    int n = model->links.n, i;
    const double *q = x, *qd = x + n, *theta = x + 2 * n, *thetad = x + 3 * n;
    double spring_torque[FLEX_MAX_DOF] = {0.0};
    (void)ws;
    for (i = 0; i < n; i++) spring_torque[i] = model->K[i] * (theta[i] - q[i]);
    /* (1): M q'' + N = K (theta - q) */
    if (flex1_closed_applies(&model->links)) {
        Flex1Closed f = flex1_closed_of(&model->links);
        if (!(f.M > 0.0)) return FLEX_ERR_NOT_SPD;
        dx[n] = flex1_closed_accel(&f, q[0], spring_torque[0]);
    } else if (rigid_forward_dynamics(&model->links, NULL, q, qd, spring_torque, dx + n) != RIGID_OK) {
        return FLEX_ERR_NOT_SPD;
    }
    for (i = 0; i < n; i++) {
        dx[i] = qd[i];
        dx[2 * n + i] = thetad[i];
        dx[3 * n + i] = (tau[i] - spring_torque[i] - model->B[i] * thetad[i]) / model->J[i];   /* (2) */
    }
    return FLEX_OK;
}

double flex_energy(const FlexModel *model, const double *x)
{
    int n = model->links.n, i;
    double e = rigid_energy(&model->links, x, x + n);
    for (i = 0; i < n; i++) {
        double dq = x[i] - x[2 * n + i];
        e += 0.5 * model->J[i] * x[3 * n + i] * x[3 * n + i] + 0.5 * model->K[i] * dq * dq;
    }
    return e;
}

void flex_holding_torque(const FlexModel *model, const double *q, double *tau)
{
    rigid_gravity(&model->links, q, tau);
}

void flex_rest_rotor_position(const FlexModel *model, const double *q, double *theta)
{
    double g[FLEX_MAX_DOF];
    int i;
    rigid_gravity(&model->links, q, g);
    for (i = 0; i < model->links.n; i++) theta[i] = q[i] + g[i] / model->K[i];
}

/* ---- feedback linearization (9)-(12) ---- */

static void mat_vec_n(int n, const double *A, const double *x, double *y)
{
    int i, j;
    for (i = 0; i < n; i++) {
        double s = 0.0;
        for (j = 0; j < n; j++) s += A[i * n + j] * x[j];
        y[i] = s;
    }
}

/* Jets of the generalized force along the motion, tau(t) = M(q(t)) a(t) + N(q(t), q'(t)), with the kinematics of
 * q(t) = q + qd t + qdd t^2/2 already in ws->kin, q'(t) = qd + qdd t + qddd t^2/2, a(t) = a0 + a1 t. */
static void force_jets(const FlexModel *model, FlexWorkspace *ws, const double *qd, const double *qdd,
                       const double *qddd, const double *a0, const double *a1, Jet *tau)
{
    Jet qdj[FLEX_MAX_DOF], aj[FLEX_MAX_DOF];
    int n = model->links.n, i;
    motion_jets(n, qd, qdd, qddd, qdj);
    for (i = 0; i < FLEX_MAX_DOF; i++) aj[i] = jet_const(0.0);
    motion_jets(n, a0, a1, NULL, aj);
    jet_inverse_dynamics(&model->links, &ws->kin, qdj, aj, 1, tau);
}

FlexStatus flex_feedback_terms(const FlexModel *model, FlexWorkspace *ws, const double *q, const double *qd,
                               const double *spring, const double *spring_rate, FlexFeedback *out)
{
    int n = model->links.n, i;
    double N0[FLEX_MAX_DOF], rhs[FLEX_MAX_DOF], zero[FLEX_MAX_DOF] = {0.0};
    Jet qj[FLEX_MAX_DOF] = {{{0.0}}}, tau[FLEX_MAX_DOF];   /* initialized: gcc cannot see motion_jets fill it */
    if (flex1_closed_applies(&model->links)) {   /* n = 1: constant M, N = g(q) (flex1_closed.h) */
        Flex1Closed f = flex1_closed_of(&model->links);
        if (!(f.M > 0.0)) return FLEX_ERR_NOT_SPD;
        out->M[0] = f.M;
        flex1_closed_feedback(&f, model->K[0], q[0], qd[0], spring[0], spring_rate[0], out->qdd, out->qddd,
                              out->alpha);
        return FLEX_OK;
    }
    /* (11): q'' = -M^-1 (N(q, q') + K (q - theta)), with the rigid chain's M(q) and N */
    rigid_kinematics(&model->links, q, &ws->rigid_kin);
    rigid_mass_matrix_k(&model->links, &ws->rigid_kin, out->M);
    if (rigid_cholesky(n, out->M, ws->L) != RIGID_OK) return FLEX_ERR_NOT_SPD;
    rigid_inverse_dynamics_k(&model->links, &ws->rigid_kin, qd, zero, 1, N0);
    for (i = 0; i < n; i++) rhs[i] = -(N0[i] + model->K[i] * spring[i]);
    rigid_cholesky_solve(n, ws->L, rhs, out->qdd);
    /* Along the motion, M(q) q'' + N = -K (q - theta). With a(t) = q'' held: d/dt [M a + N] = M' q'' + N'
     * (q''' does not enter), so (12): q''' = -M^-1 (M' q'' + N' + K (q' - theta')). */
    motion_jets(n, q, qd, out->qdd, qj);
    jet_kinematics(&model->links, qj, &ws->kin);
    force_jets(model, ws, qd, out->qdd, zero, out->qdd, zero, tau);
    for (i = 0; i < n; i++) rhs[i] = -(tau[i].c[1] + model->K[i] * spring_rate[i]);
    rigid_cholesky_solve(n, ws->L, rhs, out->qddd);
    /* With a(t) = q'' + q''' t: d2/dt2 [M a + N] = M'' q'' + 2 M' q''' + N'' (a'' = 0), so
     * (10): alpha = 2 M' q''' + (M'' + K) q'' + N'' = 2 c2 + K q''. */
    force_jets(model, ws, qd, out->qdd, out->qddd, out->qdd, out->qddd, tau);
    for (i = 0; i < n; i++) out->alpha[i] = 2.0 * tau[i].c[2] + model->K[i] * out->qdd[i];
    return FLEX_OK;
}

void flex_linearizing_torque(const FlexModel *model, const FlexFeedback *fb, const double *spring,
                             const double *thetad, const double *v, double *tau)
{
    int n = model->links.n, i;
    double Mv[FLEX_MAX_DOF];
    mat_vec_n(n, fb->M, v, Mv);
    for (i = 0; i < n; i++)   /* (9) */
        tau[i] = -model->K[i] * spring[i] + model->B[i] * thetad[i] + model->J[i] / model->K[i] * (Mv[i] + fb->alpha[i]);
}

/* ---- master ---- */

void flex_trajectory(const FlexTrajectory *traj, double t, double d[5])
{
    const double a[3] = {traj->amplitude, traj->a2, traj->a3};
    int k, m;
    d[0] = traj->offset;
    for (m = 1; m < 5; m++) d[m] = 0.0;
    for (k = 1; k <= 3; k++) {
        /* d^m/dt^m a sin(w t) = a w^m (s, c, -s, -c, s)[m] */
        double w, phase[5], wm = a[k - 1];
        if (wm == 0.0) continue;   /* no sin/cos for an absent harmonic (the master's RK4 stages call this) */
        w = k * traj->omega;
        phase[0] = phase[4] = sin(w * t);
        phase[1] = cos(w * t);
        phase[2] = -phase[0];
        phase[3] = -phase[1];
        for (m = 0; m < 5; m++) {
            d[m] += wm * phase[m];
            wm *= w;
        }
    }
}

/* (15) then (9); fb receives q'' of (11) as well. */
static FlexStatus master_torque(const FlexMaster *master, FlexWorkspace *ws, double t, const double *x, double *tau,
                                FlexFeedback *out)
{
    const FlexModel *p = &master->plant;
    int n = p->links.n, i;
    const double *q = x, *qd = x + n, *theta = x + 2 * n, *thetad = x + 3 * n;
    double spring[FLEX_MAX_DOF] = {0.0}, spring_rate[FLEX_MAX_DOF] = {0.0}, v[FLEX_MAX_DOF] = {0.0};
    FlexStatus s;
    for (i = 0; i < n; i++) {
        spring[i] = q[i] - theta[i];
        spring_rate[i] = qd[i] - thetad[i];
    }
    s = flex_feedback_terms(p, ws, q, qd, spring, spring_rate, out);
    if (s != FLEX_OK) return s;
    for (i = 0; i < n; i++) {
        const double *k = master->k[i];
        double d[5];
        flex_trajectory(&master->traj[i], t, d);
        v[i] = d[4] - k[3] * (out->qddd[i] - d[3]) - k[2] * (out->qdd[i] - d[2]) - k[1] * (qd[i] - d[1])
             - k[0] * (q[i] - d[0]);   /* (15) */
    }
    flex_linearizing_torque(p, out, spring, thetad, v, tau);   /* (9) */
    return FLEX_OK;
}

FlexStatus flex_master_torque(const FlexMaster *master, FlexWorkspace *ws, double t, const double *x, double *tau)
{
    FlexFeedback fb;
    return master_torque(master, ws, t, x, tau, &fb);
}

FlexStatus flex_master_derivatives(const FlexMaster *master, FlexWorkspace *ws, double t, const double *x,
                                   const double *tau_ext, double *dx)
{
    const FlexModel *p = &master->plant;
    int n = p->links.n, i;
    double tau[FLEX_MAX_DOF];
    FlexFeedback fb;
    FlexStatus s = master_torque(master, ws, t, x, tau, &fb);
    if (s != FLEX_OK) return s;
    for (i = 0; i < n; i++) {   /* (1) with q'' of (11); (2) */
        double spring_torque = p->K[i] * (x[2 * n + i] - x[i]);
        dx[i] = x[n + i];
        dx[n + i] = fb.qdd[i];
        dx[2 * n + i] = x[3 * n + i];
        dx[3 * n + i] = (tau[i] + tau_ext[i] - spring_torque - p->B[i] * x[3 * n + i]) / p->J[i];
    }
    return FLEX_OK;
}

/* ---- slave controller ---- */

#define ZB(z, block, n) ((z) + (block) * (n))

void flex_slave_outer_input(const FlexSlaveController *c, const double *z, const double *q_m, const double *q_s,
                            double *v)
{
    int n = c->model.links.n, i;
    for (i = 0; i < n; i++) {
        const FlexSlaveGains *g = &c->gain[i];
        double e_tilde = (q_s[i] - q_m[i]) - ZB(z, FLEX_Z_E_HAT, n)[i];
        /* (20): the estimates of e', e'', e''' are the right-hand sides of (21); q_m'''' is unknown */
        v[i] = -g->k[3] * (ZB(z, FLEX_Z_W3, n)[i] + g->gamma[2] * e_tilde)
             - g->k[2] * (ZB(z, FLEX_Z_W2, n)[i] + g->gamma[1] * e_tilde)
             - g->k[1] * (ZB(z, FLEX_Z_W1, n)[i] + g->gamma[0] * e_tilde) - g->k[0] * ZB(z, FLEX_Z_E_HAT, n)[i];
    }
}

/* (17)-(18); also returns q''^ of (18), which is the q^d' of (23) without its correction term. */
static FlexStatus slave_torque_and_accel(const FlexSlaveController *c, FlexWorkspace *ws, const double *z,
                                         const double *q_m, const double *q_s, double *tau, double *qdd_hat)
{
    int n = c->model.links.n, i;
    const double *q_hat = ZB(z, FLEX_Z_Q_HAT, n), *qd_hat = ZB(z, FLEX_Z_QD_HAT, n);
    const double *theta_hat = ZB(z, FLEX_Z_THETA_HAT, n), *thetad_hat = ZB(z, FLEX_Z_THETAD_HAT, n);
    double spring[FLEX_MAX_DOF] = {0.0}, spring_rate[FLEX_MAX_DOF] = {0.0}, v[FLEX_MAX_DOF] = {0.0};
    FlexFeedback fb;
    FlexStatus s;
    for (i = 0; i < n; i++) {
        spring[i] = q_hat[i] - theta_hat[i];
        spring_rate[i] = qd_hat[i] - thetad_hat[i];
    }
    /* (18): q''^, q'''^ and alpha at (q_s, q^d, q''^, q'''^) */
    s = flex_feedback_terms(&c->model, ws, q_s, qd_hat, spring, spring_rate, &fb);
    if (s != FLEX_OK) return s;
    flex_slave_outer_input(c, z, q_m, q_s, v);
    flex_linearizing_torque(&c->model, &fb, spring, thetad_hat, v, tau);   /* (17) */
    if (qdd_hat != NULL) memcpy(qdd_hat, fb.qdd, (size_t)n * sizeof *qdd_hat);
    return FLEX_OK;
}

void flex_clamp_torque(const FlexSlaveController *c, double *tau)
{
    int i;
    for (i = 0; i < c->model.links.n; i++) {
        if (!(c->tau_max[i] > 0.0)) continue;
        if (tau[i] > c->tau_max[i]) tau[i] = c->tau_max[i];
        if (tau[i] < -c->tau_max[i]) tau[i] = -c->tau_max[i];
    }
}

FlexStatus flex_slave_torque(const FlexSlaveController *c, FlexWorkspace *ws, const double *z, const double *q_m,
                             const double *q_s, double *tau)
{
    return slave_torque_and_accel(c, ws, z, q_m, q_s, tau, NULL);
}

/* (21), (23)-(24) given q''^ = -M^-1(q_s) (N(q_s, q^d) + K (q^ - theta^)). */
static void observer_derivatives(const FlexSlaveController *c, const double *z, const double *q_m,
                                 const double *q_s, const double *tau, const double *qdd_hat, double *dz)
{
    const FlexModel *p = &c->model;
    int n = p->links.n, i;
    for (i = 0; i < n; i++) {
        const FlexSlaveGains *g = &c->gain[i];
        double e_tilde = (q_s[i] - q_m[i]) - ZB(z, FLEX_Z_E_HAT, n)[i];
        double q_tilde = q_s[i] - ZB(z, FLEX_Z_Q_HAT, n)[i];
        double spring_torque = p->K[i] * (ZB(z, FLEX_Z_THETA_HAT, n)[i] - ZB(z, FLEX_Z_Q_HAT, n)[i]);
        ZB(dz, FLEX_Z_E_HAT, n)[i] = ZB(z, FLEX_Z_W1, n)[i] + g->gamma[0] * e_tilde;   /* (21) */
        ZB(dz, FLEX_Z_W1, n)[i] = ZB(z, FLEX_Z_W2, n)[i] + g->gamma[1] * e_tilde;
        ZB(dz, FLEX_Z_W2, n)[i] = ZB(z, FLEX_Z_W3, n)[i] + g->gamma[2] * e_tilde;
        ZB(dz, FLEX_Z_W3, n)[i] = g->gamma[3] * e_tilde;
        ZB(dz, FLEX_Z_Q_HAT, n)[i] = ZB(z, FLEX_Z_QD_HAT, n)[i] + g->mu[0] * q_tilde;   /* (23) */
        ZB(dz, FLEX_Z_QD_HAT, n)[i] = qdd_hat[i] + g->mu[1] * q_tilde;
        ZB(dz, FLEX_Z_THETA_HAT, n)[i] = ZB(z, FLEX_Z_THETAD_HAT, n)[i] + g->mu[2] * q_tilde;   /* (24) */
        ZB(dz, FLEX_Z_THETAD_HAT, n)[i] =
            (tau[i] - spring_torque - p->B[i] * ZB(z, FLEX_Z_THETAD_HAT, n)[i]) / p->J[i] + g->mu[3] * q_tilde;
    }
}

FlexStatus flex_slave_observer_derivatives(const FlexSlaveController *c, FlexWorkspace *ws, const double *z,
                                           const double *q_m, const double *q_s, const double *tau, double *dz)
{
    const FlexModel *p = &c->model;
    int n = p->links.n, i;
    double spring_torque[FLEX_MAX_DOF] = {0.0}, qdd_hat[FLEX_MAX_DOF];
    (void)ws;
    for (i = 0; i < n; i++)
        spring_torque[i] = p->K[i] * (ZB(z, FLEX_Z_THETA_HAT, n)[i] - ZB(z, FLEX_Z_Q_HAT, n)[i]);
    /* (23): -M^-1(q_s) (N(q_s, q^d) + K (q^ - theta^)) */
    if (flex1_closed_applies(&p->links)) {
        Flex1Closed f = flex1_closed_of(&p->links);
        if (!(f.M > 0.0)) return FLEX_ERR_NOT_SPD;
        qdd_hat[0] = flex1_closed_accel(&f, q_s[0], spring_torque[0]);
    } else if (rigid_forward_dynamics(&p->links, NULL, q_s, ZB(z, FLEX_Z_QD_HAT, n), spring_torque, qdd_hat) !=
               RIGID_OK) {
        return FLEX_ERR_NOT_SPD;
    }
    observer_derivatives(c, z, q_m, q_s, tau, qdd_hat, dz);
    return FLEX_OK;
}

typedef struct {
    const FlexSlaveController *c;
    FlexWorkspace *ws;
    const double *q_m, *q_s, *tau_held;
    unsigned hold;
    FlexStatus *status;
} SlaveStepContext;

static void slave_rhs(const void *ctx, double t, const double *z, double *dz)
{
    const SlaveStepContext *s = (const SlaveStepContext *)ctx;
    int n = s->c->model.links.n, i;
    double tau[FLEX_MAX_DOF], q_m_moved[FLEX_MAX_DOF], q_s_moved[FLEX_MAX_DOF];
    const double *applied = s->tau_held, *q_m = s->q_m, *q_s = s->q_s;
    FlexStatus st = FLEX_OK;
    if (!(s->hold & FLEX_HOLD_MEASUREMENTS)) {   /* t: time since the sample; q_s' ~ q^d (23), e' ~ w1 (21) */
        for (i = 0; i < n; i++) {
            q_s_moved[i] = s->q_s[i] + t * ZB(z, FLEX_Z_QD_HAT, n)[i];
            q_m_moved[i] = q_s_moved[i] - ((s->q_s[i] - s->q_m[i]) + t * ZB(z, FLEX_Z_W1, n)[i]);
        }
        q_m = q_m_moved;
        q_s = q_s_moved;
    }
    if (!(s->hold & FLEX_HOLD_TORQUE)) {   /* continuous-time design: tau_s of this stage; its q''^ serves (23) too */
        double qdd_hat[FLEX_MAX_DOF];
        st = slave_torque_and_accel(s->c, s->ws, z, q_m, q_s, tau, qdd_hat);
        applied = tau;
        if (st == FLEX_OK) {             /* tau is written only on success */
            flex_clamp_torque(s->c, tau);   /* (24) sees the torque the actuator gives */
            observer_derivatives(s->c, z, q_m, q_s, applied, qdd_hat, dz);
        }
    } else {
        st = flex_slave_observer_derivatives(s->c, s->ws, z, q_m, q_s, applied, dz);
    }
    if (st != FLEX_OK) {
        for (i = 0; i < FLEX_Z_BLOCKS * n; i++) dz[i] = 0.0;
        if (*s->status == FLEX_OK) *s->status = st;
    }
}

FlexStatus flex_slave_step(const FlexSlaveController *c, FlexWorkspace *ws, double *z, const double *q_m,
                           const double *q_s, const double *tau_held, unsigned hold, double h, int substeps,
                           Rk4Workspace *w)
{
    FlexStatus status = FLEX_OK;
    SlaveStepContext ctx;
    ctx.c = c;
    ctx.ws = ws;
    ctx.q_m = q_m;
    ctx.q_s = q_s;
    ctx.tau_held = tau_held;
    ctx.hold = hold;
    ctx.status = &status;
    rk4_integrate(slave_rhs, &ctx, 0.0, h, substeps, FLEX_Z_BLOCKS * c->model.links.n, z, w);
    return status;
}

/* ---- tuning (§7) ---- */

void flex_lambda_coefficients(const FlexSlaveGains *gains, double coeff[9])
{
    const double *k = gains->k, *g = gains->gamma;
    coeff[0] = 1.0;                                                          /* (39) */
    coeff[1] = g[0];
    coeff[2] = g[1];
    coeff[3] = g[2];
    coeff[4] = g[3] + k[1] * g[0] + k[2] * g[1] + k[3] * g[2];
    coeff[5] = k[0] * g[0] + k[1] * g[1] + k[2] * g[2] + k[3] * g[3];
    coeff[6] = k[0] * g[1] + k[1] * g[2] + k[2] * g[3];
    coeff[7] = k[0] * g[2] + k[1] * g[3];
    coeff[8] = k[0] * g[3];
}

int polynomial_is_hurwitz(const double *coeff, int degree)
{
    /* Routh array, rows of length cols; strict test: any non-positive first-column entry fails. */
    double r[10][6] = {{0.0}};
    int cols = degree / 2 + 1, i, j;
    if (degree < 1 || degree > 8 || !(coeff[0] > 0.0)) return 0;
    for (j = 0; j < cols; j++) {
        if (2 * j <= degree) r[0][j] = coeff[2 * j];
        if (2 * j + 1 <= degree) r[1][j] = coeff[2 * j + 1];
    }
    for (i = 2; i <= degree; i++) {
        if (!(r[i - 1][0] > 0.0)) return 0;
        for (j = 0; j < cols - 1; j++)
            r[i][j] = (r[i - 1][0] * r[i - 2][j + 1] - r[i - 2][0] * r[i - 1][j + 1]) / r[i - 1][0];
    }
    return r[degree][0] > 0.0;
}

/* ---- robots ---- */

FlexStatus flex_model_flex1(const Flex1Params *p, FlexModel *model)
{
    RigidJoint *j;
    if (p == NULL || model == NULL) return FLEX_ERR_ARGUMENT;
    memset(model, 0, sizeof *model);
    model->links.n = 1;
    j = &model->links.joint[0];
    j->type = RIGID_REVOLUTE;
    j->axis[2] = 1.0;
    j->rot[0] = j->rot[4] = j->rot[8] = 1.0;
    j->mass = p->m;
    j->com[0] = 0.5 * p->l;
    /* about the centre of mass; may be negative (a link of given M and m need not be a physical body):
     * only M = m l^2/4 + I_zz enters the dynamics and must be > 0 */
    j->inertia[8] = p->M - 0.25 * p->m * p->l * p->l;
    model->links.gravity[0] = p->g0;   /* +x: q = 0 hangs down, N = 1/2 m g0 l sin q */
    model->K[0] = p->K;
    model->B[0] = p->B;
    model->J[0] = p->J;
    return FLEX_OK;
}
