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
    const RigidSlaveGains *gains;
    const double *q_m, *q_s;
    const double *deficit_accel;   /* M_s^-1(q_s) tau_deficit, or NULL */
    RigidStatus *status;
} SlaveContext;

static void slave_rhs(const void *ctx, double t, const double *z, double *dz)
{
    const SlaveContext *c = (const SlaveContext *)ctx;
    RigidStatus s;
    int i;
    (void)t;
    s = rigid_slave_observer_derivatives(c->model, c->gains, z, c->q_m, c->q_s, dz);
    if (s == RIGID_OK && c->deficit_accel != NULL)   /* e'' and q_s'' of the saturated loop (sampled.h) */
        for (i = 0; i < c->model->n; i++) {
            dz[c->model->n + i] += c->deficit_accel[i];
            dz[3 * c->model->n + i] += c->deficit_accel[i];
        }
    if (s != RIGID_OK) {
        if (*c->status == RIGID_OK) *c->status = s;
        for (i = 0; i < 4 * c->model->n; i++) dz[i] = 0.0;
    }
}

RigidStatus rigid_slave_step(const RigidModel *model, const RigidSlaveGains *gains, double *z, const double *q_m,
                             const double *q_s, const double *tau_deficit, double h, int substeps, Rk4Workspace *w)
{
    double x[4 * RIGID_MAX_DOF], accel[RIGID_MAX_DOF];
    RigidStatus status = RIGID_OK;
    SlaveContext ctx;
    int i, nz = 4 * model->n, any = 0;
    for (i = 0; i < nz; i++) x[i] = z[i];
    ctx.model = model;
    ctx.gains = gains;
    ctx.q_m = q_m;
    ctx.q_s = q_s;
    ctx.deficit_accel = NULL;
    ctx.status = &status;
    for (i = 0; tau_deficit != NULL && i < model->n; i++) any |= tau_deficit[i] != 0.0;
    if (any) {   /* q_s is held over the step, so M_s(q_s)^-1 tau_deficit is too */
        RigidKinematics kin;
        double M[RIGID_MAX_DOF * RIGID_MAX_DOF], L[RIGID_MAX_DOF * RIGID_MAX_DOF];
        rigid_kinematics(model, q_s, &kin);
        rigid_mass_matrix_k(model, &kin, M);
        status = rigid_cholesky(model->n, M, L);
        if (status != RIGID_OK) return status;
        rigid_cholesky_solve(model->n, L, tau_deficit, accel);
        ctx.deficit_accel = accel;
    }
    rk4_integrate(slave_rhs, &ctx, 0.0, h, substeps, nz, x, w);
    if (status != RIGID_OK) return status;
    for (i = 0; i < nz; i++) z[i] = x[i];
    return RIGID_OK;
}
