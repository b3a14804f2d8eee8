/* The master-robot role of the flexible families: the plant role under feedback linearization (9)-(12) and the
 * tracking law (15), evaluated from the true state at every RK4 stage (continuous-time master). Included after
 * a family adapter that defines N, model_of(d, model) and trajectory_of(d, traj), and optionally
 * FLEX_MASTER_CHECK_TRAJECTORY(inst) (the generated masters' limit check). Gains k0m..k3m are the same
 * for every joint. */
#ifndef FLEX_MASTER_ROLE_H
#define FLEX_MASTER_ROLE_H
#include "flex_plant_role.h"

static FlexStatus master_of(const ModelData *d, FlexMaster *m)
{
    int i;
    memset(m, 0, sizeof *m);
    for (i = 0; i < N; i++) {
        m->k[i][0] = d->k0m;
        m->k[i][1] = d->k1m;
        m->k[i][2] = d->k2m;
        m->k[i][3] = d->k3m;
    }
    trajectory_of(d, m->traj);
    return model_of(d, &m->plant);
}

Status model_check_parameters(ModelInstance *inst)
{
    ModelData *d = fmu_data(inst);
    double coeff[5] = {1.0, d->k3m, d->k2m, d->k1m, d->k0m};
    Status s = check_plant(inst);
    if (s >= STATUS_ERROR) return s;
#ifdef FLEX_MASTER_CHECK_TRAJECTORY
    s = FLEX_MASTER_CHECK_TRAJECTORY(inst);
    if (s >= STATUS_ERROR) return s;
#endif
    if (!polynomial_is_hurwitz(coeff, 4)) {
        fmu_log_warning(inst, "k0m..k3m: s^4 + k3m s^3 + k2m s^2 + k1m s + k0m is not Hurwitz: the master's "
                              "tracking error (15) will not converge");
        return STATUS_WARNING;
    }
    return STATUS_OK;
}

void model_initialize(ModelInstance *inst) { initialize_plant(fmu_data(inst)); }

void model_update_outputs(ModelInstance *inst)
{
    ModelData *d = fmu_data(inst);
    FlexMaster m;
    FlexWorkspace ws;
    int i;
    plant_outputs(d);
    if (master_of(d, &m) != FLEX_OK || flex_master_torque(&m, &ws, d->time, d->internal.x, d->tau) != FLEX_OK)
        for (i = 0; i < N; i++) d->tau[i] = 0.0;   /* reported by doStep */
    for (i = 0; i < N; i++) {
        double ref[5];
        flex_trajectory(&m.traj[i], d->time, ref);
        d->q_ref[i] = ref[0];
    }
}

/* The tracking law (15) is continuous-time (evaluated at every RK4 stage): a servo tick has nothing to sample. */
Status model_servo_sample(ModelInstance *inst, double t, double period)
{
    (void)inst; (void)t; (void)period;
    return STATUS_OK;
}

Status model_do_step(ModelInstance *inst, double t, double h)
{
    ModelData *d = fmu_data(inst);
    FlexMaster m;
    if (master_of(d, &m) != FLEX_OK) {
        fmu_log_error(inst, "doStep at t = %g: invalid robot parameters", t);
        return STATUS_ERROR;
    }
    return step_flex(inst, t, h, &m.plant, &m, d->tau_ext);
}
#endif
