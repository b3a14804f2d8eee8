/* The plant role shared by the rigid families (Arm2, Cft4): the robot (13) with friction (14), integrated with
 * RK4 over each communication step under a held torque. Included after a family adapter that defines N and
 * model_of(d, model). Used by the slave plants and, with a PID in front, the master robots. */
#ifndef RIGID_PLANT_ROLE_H
#define RIGID_PLANT_ROLE_H
#include "divergence.h"

/* The robot (model_of: a pointer, no copy) and its friction (14) from the plant's variable table. */
static RigidStatus plant_of(ModelData *d, const RigidModel **model, RigidFriction *friction)
{
    int i;
    memset(friction, 0, sizeof *friction);
    for (i = 0; i < N; i++) {
        friction->Bv[i] = d->Bv[i];
        friction->Bf1[i] = d->Bf1[i];
        friction->w1[i] = d->w1[i];
        friction->Bf2[i] = d->Bf2[i];
        friction->w2[i] = d->w2[i];
    }
    return model_of(d, model);
}

static Status check_plant(ModelInstance *inst)
{
    const RigidModel *model;
    RigidFriction friction;
    RigidStatus s = plant_of(fmu_data(inst), &model, &friction);
    if (s == RIGID_OK) s = rigid_model_check(model);
    if (s != RIGID_OK) {
        fmu_log_error(inst, "robot parameters (masses, lengths, inertias): %s", rigid_status_message(s));
        return STATUS_ERROR;
    }
    return STATUS_OK;
}

static void initialize_plant(ModelData *d)
{
    int i;
    for (i = 0; i < N; i++) {
        d->internal.q[i] = d->q0[i];
        d->internal.qd[i] = d->qd0[i];
    }
}

static void plant_outputs(ModelData *d)
{
    int i;
    for (i = 0; i < N; i++) {
        d->q[i] = encoder_measure(d->internal.q[i], d->encoder_resolution[i]);
        d->count[i] = encoder_count(d->internal.q[i], d->encoder_resolution[i]);
        d->qd[i] = d->internal.qd[i];
    }
}

/* The plant state at t leaves any robot's bound (divergence.h): logged, 1. */
static int plant_diverged(ModelInstance *inst, double t)
{
    const ModelData *d = fmu_data(inst);
    return state_diverged(inst, t, "q", d->internal.q, N, DIVERGE_FINITE) ||
           state_diverged(inst, t, "qd", d->internal.qd, N, DIVERGE_SPEED);
}

static Status step_plant(ModelInstance *inst, double t, double h, const double *tau)
{
    ModelData *d = fmu_data(inst);
    const RigidModel *model;
    RigidFriction friction;
    Rk4Workspace w;
    RigidStatus s = plant_of(d, &model, &friction);
    if (plant_diverged(inst, t)) return STATUS_ERROR;
    if (s == RIGID_OK)
        s = rigid_plant_step(model, &friction, d->internal.q, d->internal.qd, tau, h, d->n_substeps, &w);
    if (s != RIGID_OK) {
        fmu_log_error(inst, "doStep at t = %g: forward dynamics failed: %s", t, rigid_status_message(s));
        return STATUS_ERROR;
    }
    return plant_diverged(inst, t + h) ? STATUS_ERROR : STATUS_OK;
}
#endif
