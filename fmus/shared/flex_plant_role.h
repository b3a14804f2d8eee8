/* The plant role shared by the flexible families (Flex1, Flex2, Cft4Flex): the reduced model (1)-(3) integrated
 * with RK4 over each communication step. Included after a family adapter that defines N and
 * model_of(d, model) -> FlexStatus. Used by the slave plants (torque held) and the master robots. */
#ifndef FLEX_PLANT_ROLE_H
#define FLEX_PLANT_ROLE_H
#include <string.h>
#include "sensors/encoder.h"
#include "divergence.h"

static Status check_plant(ModelInstance *inst)
{
    FlexModel model;
    FlexStatus s = model_of(fmu_data(inst), &model);
    if (s == FLEX_OK) s = flex_model_check(&model);
    if (s != FLEX_OK) {
        fmu_log_error(inst, "robot parameters: %s", flex_status_message(s));
        return STATUS_ERROR;
    }
    return STATUS_OK;
}

static void initialize_plant(ModelData *d)
{
    int i;
    for (i = 0; i < N; i++) {
        d->internal.x[i] = d->q0[i];
        d->internal.x[N + i] = d->qd0[i];
        d->internal.x[2 * N + i] = d->theta0[i];
        d->internal.x[3 * N + i] = d->thetad0[i];
    }
}

static void plant_outputs(ModelData *d)
{
    const double *x = d->internal.x;
    int i;
    for (i = 0; i < N; i++) {
        d->q[i] = encoder_measure(x[i], d->encoder_resolution[i]);
        d->count[i] = encoder_count(x[i], d->encoder_resolution[i]);
        d->qd[i] = x[N + i];
        d->theta[i] = x[2 * N + i];
        d->thetad[i] = x[3 * N + i];
    }
}

/* RK4 context of the flexible plants and masters: the model, an optional master law, the held torque. */
typedef struct {
    const FlexModel *model;
    const FlexMaster *master;     /* NULL: plant under the held torque tau */
    FlexWorkspace *ws;
    const double *tau;            /* held torque (plant) or tau_ext (master) */
    FlexStatus *status;
} FlexPlantContext;

static void flex_plant_rhs(const void *ctx, double t, const double *x, double *dx)
{
    const FlexPlantContext *c = (const FlexPlantContext *)ctx;
    double tau[FLEX_MAX_DOF] = {0.0};
    FlexStatus s = FLEX_OK;
    int i;
    if (c->master != NULL) {
        s = flex_master_derivatives(c->master, c->ws, t, x, c->tau, dx);
    } else {
        for (i = 0; i < N; i++) tau[i] = c->tau[i];
        s = flex_plant_derivatives(c->model, c->ws, x, tau, dx);
    }
    if (s != FLEX_OK) {
        for (i = 0; i < 4 * N; i++) dx[i] = 0.0;
        if (*c->status == FLEX_OK) *c->status = s;
    }
}

/* The state x = (q, q', theta, theta') at t leaves any robot's bound (divergence.h): logged, 1. */
static int flex_diverged(ModelInstance *inst, double t, const double *x)
{
    return state_diverged(inst, t, "q", x, N, DIVERGE_POSITION)
        || state_diverged(inst, t, "qd", x + N, N, DIVERGE_SPEED)
        || state_diverged(inst, t, "theta", x + 2 * N, N, DIVERGE_POSITION)
        || state_diverged(inst, t, "thetad", x + 3 * N, N, DIVERGE_SPEED);
}

/* One communication step; master may be NULL (plant). */
static Status step_flex(ModelInstance *inst, double t, double h, const FlexModel *model, const FlexMaster *master,
                        const double *tau)
{
    ModelData *d = fmu_data(inst);
    FlexWorkspace ws;
    Rk4Workspace w;
    FlexStatus status = FLEX_OK;
    FlexPlantContext ctx;
    double x[4 * FLEX_MAX_DOF];
    ctx.model = model;
    ctx.master = master;
    ctx.ws = &ws;
    ctx.tau = tau;
    ctx.status = &status;
    memcpy(x, d->internal.x, sizeof x);
    if (flex_diverged(inst, t, x)) return STATUS_ERROR;
    rk4_integrate(flex_plant_rhs, &ctx, t, h, d->n_substeps, 4 * N, x, &w);
    if (status != FLEX_OK) {
        fmu_log_error(inst, "doStep at t = %g: %s", t, flex_status_message(status));
        return STATUS_ERROR;
    }
    memcpy(d->internal.x, x, sizeof x);
    return flex_diverged(inst, t + h, x) ? STATUS_ERROR : STATUS_OK;
}
#endif
