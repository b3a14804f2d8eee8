/* Flex1MasterRobot: flexible-joint link (1)-(3) under feedback linearization (9)-(12) and the tracking law (15).
 * The controller uses the true state and is evaluated at every RK4 stage (continuous-time master). */
#include "fmi/fmu_model.h"
#include "sensors/encoder.h"

typedef struct {
    FlexMaster master;
    double tau_ext;
} MasterContext;

static FlexMaster master_of(const ModelData *d)
{
    FlexMaster m;
    FlexJointParams p = {d->M, d->K, d->B, d->m, d->l, d->J, d->g0};
    m.plant = p;
    m.k[0] = d->k0m;
    m.k[1] = d->k1m;
    m.k[2] = d->k2m;
    m.k[3] = d->k3m;
    m.traj.offset = d->q_d_offset;
    m.traj.amplitude = d->q_d_amplitude;
    m.traj.omega = d->q_d_omega;
    return m;
}

static void master_rhs(const void *ctx, double t, const double *x, double *dx)
{
    const MasterContext *c = (const MasterContext *)ctx;
    double tau = flex_master_torque(&c->master, t, x) + c->tau_ext;
    flex_plant_derivatives(&c->master.plant, x, tau, dx);
}

Status model_check_parameters(ModelInstance *inst)
{
    ModelData *d = fmu_data(inst);
    double coeff[5] = {1.0, d->k3m, d->k2m, d->k1m, d->k0m};
    if (!polynomial_is_hurwitz(coeff, 4)) {
        fmu_log_warning(inst, "k0m..k3m: s^4 + k3m s^3 + k2m s^2 + k1m s + k0m is not Hurwitz: the master's "
                              "tracking error (15) will not converge");
        return STATUS_WARNING;
    }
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
    FlexMaster m = master_of(d);
    double ref[5];
    flex_trajectory(&m.traj, d->time, ref);
    d->q[0] = encoder_measure(x[FLEX_Q], d->encoder_resolution[0]);
    d->count[0] = encoder_count(x[FLEX_Q], d->encoder_resolution[0]);
    d->qd[0] = x[FLEX_QD];
    d->theta[0] = x[FLEX_THETA];
    d->thetad[0] = x[FLEX_THETAD];
    d->q_ref[0] = ref[0];
    d->tau[0] = flex_master_torque(&m, d->time, x);
}

Status model_do_step(ModelInstance *inst, double t, double h)
{
    ModelData *d = fmu_data(inst);
    MasterContext ctx;
    Rk4Workspace w;
    ctx.master = master_of(d);
    ctx.tau_ext = d->tau_ext[0];
    rk4_integrate(master_rhs, &ctx, t, h, d->n_substeps, FLEX_NX, d->internal.x, &w);
    return STATUS_OK;
}
