/* The master-robot role of the rigid families: the plant role driven by an independent joint PID tracking q_d(t).
 * Included by a binding.c that defines N, plant_of(d, model, friction), desired(d, t, q, qd, qdd) -> RigidStatus
 * and check_trajectory(inst).
 * The PID uses the measured (encoder-quantized) position and the true velocity. It runs on the servo clock
 * (servo_period, src_c/fmi/internal_rate.h): sampled at each tick, its torque held until the next. */
#ifndef RIGID_MASTER_ROLE_H
#define RIGID_MASTER_ROLE_H
#include "rigid_plant_role.h"
#include "rigid/pid.h"

static PidGains pid_of(const ModelData *d)
{
    PidGains g;
    int i;
    memset(&g, 0, sizeof g);
    g.n = N;
    for (i = 0; i < N; i++) {
        g.Kp[i] = d->Kp[i];
        g.Kd[i] = d->Kd[i];
        g.Ki[i] = d->Ki[i];
        g.tau_max[i] = d->tau_max[i];
        g.integral_max[i] = d->integral_max[i];
    }
    return g;
}

/* desired(d, t, ...), kept for the last t (bytes equal; a parameter set or restored state drops it): the outputs at
 * a servo tick and the tick's sample in the doStep after them read q_d at the same t. */
static RigidStatus desired_at(ModelData *d, double t, double *q, double *qd, double *qdd)
{
    RigidStatus s = RIGID_OK;
    int i;
    if (!d->internal.desired.valid || memcmp(&d->internal.desired.t, &t, sizeof t) != 0) {
        s = desired(d, t, d->internal.desired.q, d->internal.desired.qd, d->internal.desired.qdd);
        d->internal.desired.valid = s == RIGID_OK;
        d->internal.desired.t = t;
    }
    for (i = 0; i < N; i++) {   /* (as desired left them, also on a failure) */
        q[i] = d->internal.desired.q[i];
        qd[i] = d->internal.desired.qd[i];
        qdd[i] = d->internal.desired.qdd[i];
    }
    return s;
}

/* PID torque at time t and the integral state after the sample of length h. */
static RigidStatus pid_torque(ModelData *d, double t, double h, double *q_d, double *tau, PidState *next)
{
    double qd_d[RIGID_MAX_DOF], qdd_d[RIGID_MAX_DOF], e[RIGID_MAX_DOF], ed[RIGID_MAX_DOF];
    PidGains g = pid_of(d);
    RigidStatus s = desired_at(d, t, q_d, qd_d, qdd_d);
    int i;
    if (s != RIGID_OK) return s;
    for (i = 0; i < N; i++) {
        e[i] = q_d[i] - encoder_measure(d->internal.q[i], d->encoder_resolution[i]);
        ed[i] = qd_d[i] - d->internal.qd[i];
    }
    pid_step(&g, &d->internal.pid, e, ed, h, tau, next);
    return RIGID_OK;
}

Status model_check_parameters(ModelInstance *inst)
{
    Status s = check_plant(inst);
    return s >= STATUS_ERROR ? s : check_trajectory(inst);
}

void model_initialize(ModelInstance *inst)
{
    ModelData *d = fmu_data(inst);
    initialize_plant(d);
    d->internal.pid = pid_state_zero();
}

void model_update_outputs(ModelInstance *inst)
{
    ModelData *d = fmu_data(inst);
    PidState unused;
    double qd_d[RIGID_MAX_DOF], qdd_d[RIGID_MAX_DOF];
    int i;
    plant_outputs(d);
    if (!fmu_servo_holding(inst)) {   /* on a tick: the torque of the sample due now */
        (void)pid_torque(d, d->time, 0.0, d->q_ref, d->tau, &unused);   /* failures are reported by doStep */
        return;
    }
    (void)desired_at(d, d->time, d->q_ref, qd_d, qdd_d);
    for (i = 0; i < N; i++) d->tau[i] = d->internal.tau_servo[i];   /* between ticks: the torque held */
}

/* The servo tick at t: the PID torque from the state at t, held until the next tick, and the integral after the
 * sample of one period. */
Status model_servo_sample(ModelInstance *inst, double t, double period)
{
    ModelData *d = fmu_data(inst);
    double q_d[RIGID_MAX_DOF];
    PidState next;
    RigidStatus s = pid_torque(d, t, period, q_d, d->internal.tau_servo, &next);
    if (s != RIGID_OK) {
        fmu_log_error(inst, "doStep at t = %g: desired trajectory: %s", t, rigid_status_message(s));
        return STATUS_ERROR;
    }
    d->internal.pid = next;
    return STATUS_OK;
}

/* The plant from t over h under the held servo torque plus the external torque. */
Status model_do_step(ModelInstance *inst, double t, double h)
{
    ModelData *d = fmu_data(inst);
    double tau[RIGID_MAX_DOF];
    int i;
    for (i = 0; i < N; i++) tau[i] = d->internal.tau_servo[i] + d->tau_ext[i];
    return step_plant(inst, t, h, tau);
}
#endif
