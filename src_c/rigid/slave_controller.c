#include "rigid/slave_controller.h"
#include <stddef.h>

enum { WANT_DZ = 1, WANT_ESTIMATES = 2, WANT_TORQUE = 4 };

typedef struct {
    int n;
    const double *e_hat, *ed_hat, *qs_hat, *qsd_hat;
    double e[RIGID_MAX_DOF], e_tilde[RIGID_MAX_DOF], eq_tilde[RIGID_MAX_DOF];
} SlaveSignals;

static SlaveSignals slave_signals(int n, const double *z, const double *q_m, const double *q_s)
{
    SlaveSignals s;
    int i;
    s.n = n;
    s.e_hat = z;
    s.ed_hat = z + n;
    s.qs_hat = z + 2 * n;
    s.qsd_hat = z + 3 * n;
    for (i = 0; i < RIGID_MAX_DOF; i++) s.e[i] = s.e_tilde[i] = s.eq_tilde[i] = 0.0;
    for (i = 0; i < n; i++) {
        s.e[i] = q_s[i] - q_m[i];                 /* (3) */
        s.e_tilde[i] = s.e[i] - s.e_hat[i];       /* (5) */
        s.eq_tilde[i] = q_s[i] - s.qs_hat[i];     /* (7) */
    }
    return s;
}

RigidStatus rigid_slave_frame(const RigidModel *model, const double *q_s, RigidSlaveFrame *frame)
{
    if (model == NULL || q_s == NULL || frame == NULL) return RIGID_ERR_ARGUMENT;
    if (model->n < 1 || model->n > RIGID_MAX_DOF) return RIGID_ERR_DOF;
    rigid_kinematics(model, q_s, &frame->kin);
    rigid_mass_matrix_k(model, &frame->kin, frame->M);
    return rigid_cholesky(model->n, frame->M, frame->L);
}

/* c_ed: C_s(q_s, q^sd) e^d at this z and frame when known, or NULL (computed here) */
static RigidStatus slave_compute(const RigidModel *model, const RigidSlaveFrame *frame, const RigidSlaveGains *k,
                                 const double *z, const double *q_m, const double *q_s, const double *c_ed, int want,
                                 RigidSlaveOutput *out)
{
    const RigidKinematics *kin;
    const double *M, *L;
    double *C_ed, rhs[RIGID_MAX_DOF] = {0}, sol[RIGID_MAX_DOF];
    SlaveSignals s;
    int n, i;
    if (model == NULL || frame == NULL || k == NULL || z == NULL || q_m == NULL || q_s == NULL || out == NULL)
        return RIGID_ERR_ARGUMENT;
    n = model->n;
    if (n < 1 || n > RIGID_MAX_DOF) return RIGID_ERR_DOF;
    s = slave_signals(n, z, q_m, q_s);
    kin = &frame->kin;
    M = frame->M;
    L = frame->L;
    /* C_s(q_s, q^sd) e^d, shared by both observers and (2) */
    C_ed = out->c_ed;
    for (i = n; i < RIGID_MAX_DOF; i++) C_ed[i] = 0.0;
    if (c_ed != NULL)
        for (i = 0; i < n; i++) C_ed[i] = c_ed[i];
    else
        rigid_coriolis_product_k(model, kin, s.qsd_hat, s.ed_hat, C_ed);

    if (want & WANT_DZ) {
        /* (4), and (6) with the measured e, not e^, in the Kp term: one sweep for both solves */
        double rhs6[RIGID_MAX_DOF] = {0}, sol6[RIGID_MAX_DOF];
        for (i = 0; i < n; i++) {
            rhs[i] = C_ed[i] + k->Kd[i] * s.ed_hat[i] + k->Kp[i] * s.e_hat[i];
            rhs6[i] = C_ed[i] + k->Kd[i] * s.ed_hat[i] + k->Kp[i] * s.e[i];
        }
        rigid_cholesky_solve2(n, L, rhs, rhs6, sol, sol6);
        for (i = 0; i < n; i++) {
            out->dz[i] = s.ed_hat[i] + k->Lp1[i] * s.e_tilde[i];
            out->dz[n + i] = -sol[i] + k->Lp2[i] * s.e_tilde[i];
            out->dz[2 * n + i] = s.qsd_hat[i] + k->Lp1[i] * s.eq_tilde[i];
            out->dz[3 * n + i] = -sol6[i] + k->Lp2[i] * s.eq_tilde[i];
        }
    }
    if (want & (WANT_ESTIMATES | WANT_TORQUE)) {
        /* (8): q^md = q^sd - e^d, q^mdd = -(M_s^-1 Kp + Lp2) e~ + Lp2 e~q */
        for (i = 0; i < n; i++) rhs[i] = k->Kp[i] * s.e_tilde[i];
        rigid_cholesky_solve(n, L, rhs, sol);
        for (i = 0; i < n; i++) {
            out->qmd[i] = s.qsd_hat[i] - s.ed_hat[i];
            out->qmdd[i] = -sol[i] - k->Lp2[i] * s.e_tilde[i] + k->Lp2[i] * s.eq_tilde[i];
        }
    }
    if (want & WANT_TORQUE) {
        /* (2), with C_s(q_s, q^sd) q^md = c(q_s, q^sd) - C_s(q_s, q^sd) e^d by bilinearity */
        double c_sd[RIGID_MAX_DOF], g[RIGID_MAX_DOF];
        rigid_bias_k(model, kin, s.qsd_hat, c_sd);
        rigid_gravity_k(model, kin, g);
        for (i = 0; i < n; i++) {
            double Mq = 0.0;
            int j;
            for (j = 0; j < n; j++) Mq += M[i * n + j] * out->qmdd[j];
            out->tau[i] = Mq + (c_sd[i] - C_ed[i]) + g[i] - k->Kd[i] * s.ed_hat[i] - k->Kp[i] * s.e[i];
        }
    }
    return RIGID_OK;
}

/* slave_compute over a frame computed here (the functions without _f) */
static RigidStatus slave_compute_at(const RigidModel *model, const RigidSlaveGains *k, const double *z,
                                    const double *q_m, const double *q_s, int want, RigidSlaveOutput *out)
{
    RigidSlaveFrame frame;
    RigidStatus status;
    if (model == NULL || k == NULL || z == NULL || q_m == NULL || q_s == NULL || out == NULL)
        return RIGID_ERR_ARGUMENT;
    status = rigid_slave_frame(model, q_s, &frame);
    return status != RIGID_OK ? status : slave_compute(model, &frame, k, z, q_m, q_s, NULL, want, out);
}

RigidStatus rigid_slave_observer_derivatives(const RigidModel *model, const RigidSlaveGains *gains, const double *z,
                                             const double *q_m, const double *q_s, double *dz)
{
    RigidSlaveOutput out;
    RigidStatus status;
    int i;
    if (dz == NULL) return RIGID_ERR_ARGUMENT;
    status = slave_compute_at(model, gains, z, q_m, q_s, WANT_DZ, &out);
    if (status == RIGID_OK)
        for (i = 0; i < 4 * model->n; i++) dz[i] = out.dz[i];
    return status;
}

RigidStatus rigid_slave_estimates(const RigidModel *model, const RigidSlaveGains *gains, const double *z,
                                  const double *q_m, const double *q_s, double *qmd, double *qmdd)
{
    RigidSlaveOutput out;
    RigidStatus status;
    int i;
    if (qmd == NULL || qmdd == NULL) return RIGID_ERR_ARGUMENT;
    status = slave_compute_at(model, gains, z, q_m, q_s, WANT_ESTIMATES, &out);
    if (status == RIGID_OK)
        for (i = 0; i < model->n; i++) {
            qmd[i] = out.qmd[i];
            qmdd[i] = out.qmdd[i];
        }
    return status;
}

RigidStatus rigid_slave_torque(const RigidModel *model, const RigidSlaveGains *gains, const double *z,
                               const double *q_m, const double *q_s, double *tau)
{
    RigidSlaveOutput out;
    RigidStatus status;
    int i;
    if (tau == NULL) return RIGID_ERR_ARGUMENT;
    status = slave_compute_at(model, gains, z, q_m, q_s, WANT_TORQUE, &out);
    if (status == RIGID_OK)
        for (i = 0; i < model->n; i++) tau[i] = out.tau[i];
    return status;
}

RigidStatus rigid_slave_evaluate(const RigidModel *model, const RigidSlaveGains *gains, const double *z,
                                 const double *q_m, const double *q_s, RigidSlaveOutput *out)
{
    return slave_compute_at(model, gains, z, q_m, q_s, WANT_DZ | WANT_ESTIMATES | WANT_TORQUE, out);
}

RigidStatus rigid_slave_evaluate_f(const RigidModel *model, const RigidSlaveFrame *frame, const RigidSlaveGains *gains,
                                   const double *z, const double *q_m, const double *q_s, RigidSlaveOutput *out)
{
    return slave_compute(model, frame, gains, z, q_m, q_s, NULL, WANT_DZ | WANT_ESTIMATES | WANT_TORQUE, out);
}

RigidStatus rigid_slave_outputs_f(const RigidModel *model, const RigidSlaveFrame *frame, const RigidSlaveGains *gains,
                                  const double *z, const double *q_m, const double *q_s, RigidSlaveOutput *out)
{
    return slave_compute(model, frame, gains, z, q_m, q_s, NULL, WANT_ESTIMATES | WANT_TORQUE, out);
}

RigidStatus rigid_slave_observer_derivatives_f(const RigidModel *model, const RigidSlaveFrame *frame,
                                               const RigidSlaveGains *gains, const double *z, const double *q_m,
                                               const double *q_s, double *dz)
{
    return rigid_slave_observer_derivatives_fc(model, frame, gains, z, q_m, q_s, NULL, dz);
}

RigidStatus rigid_slave_observer_derivatives_fc(const RigidModel *model, const RigidSlaveFrame *frame,
                                                const RigidSlaveGains *gains, const double *z, const double *q_m,
                                                const double *q_s, const double *c_ed, double *dz)
{
    RigidSlaveOutput out;
    RigidStatus status;
    int i;
    if (dz == NULL) return RIGID_ERR_ARGUMENT;
    status = slave_compute(model, frame, gains, z, q_m, q_s, c_ed, WANT_DZ, &out);
    if (status == RIGID_OK)
        for (i = 0; i < 4 * model->n; i++) dz[i] = out.dz[i];
    return status;
}
