/* Flex1SlavePlant: the reduced flexible-joint model (1)-(3) integrated with RK4, torque held over the step. */
#include "fmi/fmu_model.h"
#include "sensors/encoder.h"

typedef struct {
    FlexJointParams p;
    double tau;
} PlantContext;

static FlexJointParams plant_params(const ModelData *d)
{
    FlexJointParams p = {d->M, d->K, d->B, d->m, d->l, d->J, d->g0};
    return p;
}

static void plant_rhs(const void *ctx, double t, const double *x, double *dx)
{
    const PlantContext *c = (const PlantContext *)ctx;
    (void)t;
    flex_plant_derivatives(&c->p, x, c->tau, dx);
}

Status model_check_parameters(ModelInstance *inst)
{
    (void)inst;   /* every constraint is a range in variables.toml */
    return STATUS_OK;
}

void model_initialize(ModelInstance *inst)
{
    ModelData *d = fmu_data(inst);
    d->internal.x[FLEX_Q] = d->q0[0];
    d->internal.x[FLEX_QD] = d->qd0[0];
    d->internal.x[FLEX_THETA] = d->theta0[0];
    d->internal.x[FLEX_THETAD] = d->thetad0[0];
}

void model_update_outputs(ModelInstance *inst)
{
    ModelData *d = fmu_data(inst);
    const double *x = d->internal.x;
    d->q[0] = encoder_measure(x[FLEX_Q], d->encoder_resolution[0]);
    d->count[0] = encoder_count(x[FLEX_Q], d->encoder_resolution[0]);
    d->qd[0] = x[FLEX_QD];
    d->theta[0] = x[FLEX_THETA];
    d->thetad[0] = x[FLEX_THETAD];
}

Status model_do_step(ModelInstance *inst, double t, double h)
{
    ModelData *d = fmu_data(inst);
    PlantContext ctx;
    Rk4Workspace w;
    ctx.p = plant_params(d);
    ctx.tau = d->tau[0];
    rk4_integrate(plant_rhs, &ctx, t, h, d->n_substeps, FLEX_NX, d->internal.x, &w);
    return STATUS_OK;
}
