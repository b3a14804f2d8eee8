#include "rigid/sampled.h"
#include <stddef.h>

typedef struct {
    const RigidModel *model;
    const RigidFriction *friction;
    const double *tau;
    RigidStatus *status;     /* first failure seen in any stage */
} PlantContext;

static void plant_rhs(const void *ctx, double t, const double *x, double *dx)
{
    const PlantContext *c = (const PlantContext *)ctx;
    int n = c->model->n, i;
    RigidStatus s;
    (void)t;
    for (i = 0; i < n; i++) dx[i] = x[n + i];
    s = rigid_forward_dynamics(c->model, c->friction, x, x + n, c->tau, dx + n);
    if (s != RIGID_OK) {
        if (*c->status == RIGID_OK) *c->status = s;
        for (i = 0; i < n; i++) dx[n + i] = 0.0;
    }
}

RigidStatus rigid_plant_step(const RigidModel *model, const RigidFriction *friction, double *q, double *qd,
                             const double *tau, double h, int substeps, Rk4Workspace *w)
{
    double x[2 * RIGID_MAX_DOF];
    RigidStatus status = RIGID_OK;
    PlantContext ctx;
    int n = model->n, i;
    for (i = 0; i < n; i++) {
        x[i] = q[i];
        x[n + i] = qd[i];
    }
    ctx.model = model;
    ctx.friction = friction;
    ctx.tau = tau;
    ctx.status = &status;
    rk4_integrate(plant_rhs, &ctx, 0.0, h, substeps, 2 * n, x, w);
    if (status != RIGID_OK) return status;
    for (i = 0; i < n; i++) {
        q[i] = x[i];
        qd[i] = x[n + i];
    }
    return RIGID_OK;
}

typedef struct {
    const RigidModel *model;
    const RigidSlaveFrame *frame;
    const RigidSlaveGains *gains;
    const double *q_m, *q_s;
    const double *deficit_accel;   /* M_s^-1(q_s) tau_deficit, or NULL */
    const double *c_ed0;           /* C_s(q_s, q^sd) e^d at the first evaluation's z (rk4's k1 at the entry), or NULL */
    int *first;                    /* 1 until the first evaluation */
} SlaveContext;

static void slave_rhs(const void *ctx, double t, const double *z, double *dz)
{
    const SlaveContext *c = (const SlaveContext *)ctx;
    int i;
    (void)t;
    /* cannot fail: the frame (the only failure, M_s not SPD) was checked by the caller */
    (void)rigid_slave_observer_derivatives_fc(c->model, c->frame, c->gains, z, c->q_m, c->q_s,
                                              *c->first ? c->c_ed0 : NULL, dz);
    *c->first = 0;
    if (c->deficit_accel != NULL)   /* e'' and q_s'' of the saturated loop (sampled.h) */
        for (i = 0; i < c->model->n; i++) {
            dz[c->model->n + i] += c->deficit_accel[i];
            dz[3 * c->model->n + i] += c->deficit_accel[i];
        }
}

RigidStatus rigid_slave_step_f(const RigidModel *model, const RigidSlaveFrame *frame, const RigidSlaveGains *gains,
                               double *z, const double *q_m, const double *q_s, const double *tau_deficit, double h,
                               int substeps, Rk4Workspace *w)
{
    return rigid_slave_step_fc(model, frame, gains, z, q_m, q_s, tau_deficit, NULL, h, substeps, w);
}

RigidStatus rigid_slave_step_fc(const RigidModel *model, const RigidSlaveFrame *frame, const RigidSlaveGains *gains,
                                double *z, const double *q_m, const double *q_s, const double *tau_deficit,
                                const double *c_ed0, double h, int substeps, Rk4Workspace *w)
{
    double accel[RIGID_MAX_DOF];
    SlaveContext ctx;
    int i, any = 0, first = 1;
    if (model == NULL || frame == NULL || gains == NULL || z == NULL || q_m == NULL || q_s == NULL || w == NULL)
        return RIGID_ERR_ARGUMENT;
    if (model->n < 1 || model->n > RIGID_MAX_DOF) return RIGID_ERR_DOF;
    ctx.model = model;
    ctx.frame = frame;
    ctx.gains = gains;
    ctx.q_m = q_m;
    ctx.q_s = q_s;
    ctx.deficit_accel = NULL;
    ctx.c_ed0 = c_ed0;
    ctx.first = &first;
    for (i = 0; tau_deficit != NULL && i < model->n; i++) any |= tau_deficit[i] != 0.0;
    if (any) {   /* q_s is held over the step, so M_s(q_s)^-1 tau_deficit is too */
        rigid_cholesky_solve(model->n, frame->L, tau_deficit, accel);
        ctx.deficit_accel = accel;
    }
    rk4_integrate(slave_rhs, &ctx, 0.0, h, substeps, 4 * model->n, z, w);
    return RIGID_OK;
}

RigidStatus rigid_slave_step(const RigidModel *model, const RigidSlaveGains *gains, double *z, const double *q_m,
                             const double *q_s, const double *tau_deficit, double h, int substeps, Rk4Workspace *w)
{
    RigidSlaveFrame frame;
    RigidStatus status = rigid_slave_frame(model, q_s, &frame);
    return status != RIGID_OK ? status
                              : rigid_slave_step_f(model, &frame, gains, z, q_m, q_s, tau_deficit, h, substeps, w);
}
