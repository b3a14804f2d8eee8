/* The slave-controller role shared by the rigid families (Arm2, Cft4): FMI glue of (2), (4), (6), (8).
 * Included after a family adapter that defines N and model_of(d, model) (here: the controller's own model of
 * the slave). The variable names (q_m, q_s, tau, e, e_hat, ..., Kp, e_hat0, ...) are the same in both families'
 * variable tables. */
#ifndef RIGID_SLAVE_CONTROLLER_ROLE_H
#define RIGID_SLAVE_CONTROLLER_ROLE_H
#include "divergence.h"
#include "safe_ramp.h"
#include "torque_guard.h"
#include "stuck_residual.h"

static RigidSlaveGains gains_of(const ModelData *d)
{
    RigidSlaveGains g;
    int i;
    memset(&g, 0, sizeof g);
    for (i = 0; i < N; i++) {
        g.Kp[i] = d->Kp[i];
        g.Kd[i] = d->Kd[i];
        g.Lp1[i] = d->Lp1[i];
        g.Lp2[i] = d->Lp2[i];
    }
    return g;
}

/* rigid_slave_frame(model, q_s), reused while q_s is byte for byte the last one (q_s is held from the outputs at a
 * communication point to the step after it) and no parameter was set (MODEL_PARAMETERS_SET: model is the one of
 * the parameters). */
static RigidStatus frame_of(ModelData *d, const RigidModel *model, const double *q_s, const RigidSlaveFrame **frame)
{
    int i;
    *frame = &d->internal.frame.frame;
    if (d->internal.frame.valid && memcmp(q_s, d->internal.frame.q_s, N * sizeof *q_s) == 0)
        return (RigidStatus)d->internal.frame.status;
    d->internal.frame.valid = 1;
    d->internal.frame.c_valid = 0;
    for (i = 0; i < N; i++) d->internal.frame.q_s[i] = q_s[i];
    d->internal.frame.status = rigid_slave_frame(model, q_s, &d->internal.frame.frame);
    return (RigidStatus)d->internal.frame.status;
}

Status model_check_parameters(ModelInstance *inst)
{
    ModelData *d = fmu_data(inst);
    const RigidModel *model;
    RigidStatus s = model_of(d, &model);
    int i;
    if (!guard_valid(inst, &d->internal.guard, N)) return STATUS_ERROR;
    if (s == RIGID_OK) s = rigid_model_check(model);
    if (s != RIGID_OK) {
        fmu_log_error(inst, "controller's model of the slave: %s", rigid_status_message(s));
        return STATUS_ERROR;
    }
    for (i = 0; i < N; i++) {
        if (!(d->Kp[i] > 0 && d->Kd[i] > 0 && d->Lp1[i] > 0 && d->Lp2[i] > 0)) {
            fmu_log_warning(inst, "Kp[%d], Kd[%d], Lp1[%d], Lp2[%d] = %g, %g, %g, %g: Assumption 1 needs positive "
                                  "gains; the coordination error may not stay bounded", i + 1, i + 1, i + 1, i + 1,
                            d->Kp[i], d->Kd[i], d->Lp1[i], d->Lp2[i]);
            return STATUS_WARNING;
        }
    }
    return STATUS_OK;
}

void model_initialize(ModelInstance *inst)
{
    ModelData *d = fmu_data(inst);
    double *z = d->internal.z;
    int i;
    for (i = 0; i < N; i++) {
        z[i] = d->e_hat0[i];
        z[N + i] = d->ed_hat0[i];
        z[2 * N + i] = d->qs_hat0[i];
        z[3 * N + i] = d->qsd_hat0[i];
        d->internal.tau_last_valid[i] = 0.0;
        d->internal.tau_deficit[i] = 0.0;
    }
    guard_reset(&d->internal.guard);
    d->internal.fault_elapsed = 0.0;
    d->internal.status = RIGID_OK;
}

/* Safe behaviour: ramp to gravity compensation at the held estimate (safe_ramp.h). */
static void safe_torque(ModelData *d, const RigidModel *model)
{
    double g[RIGID_MAX_DOF];
    rigid_gravity(model, d->internal.z + 2 * N, g);
    safe_ramp(N, d->internal.tau_last_valid, g, d->internal.fault_elapsed, d->fault_ramp_time, d->tau);
}

void model_update_outputs(ModelInstance *inst)
{
    ModelData *d = fmu_data(inst);
    const double *z = d->internal.z;
    const RigidModel *model;
    RigidSlaveGains gains = gains_of(d);
    RigidSlaveOutput out;
    int i;
    int safe = d->sensor_fault || d->internal.guard.stuck;
    d->internal.status = model_of(d, &model);
    if (d->internal.status == RIGID_OK && safe) {
        safe_torque(d, model);
    } else if (d->internal.status == RIGID_OK) {
        const RigidSlaveFrame *frame;
        d->internal.status = frame_of(d, model, d->q_s, &frame);
        if (d->internal.status == RIGID_OK)   /* (8), (2): the observer derivatives are doStep's */
            d->internal.status = rigid_slave_outputs_f(model, frame, &gains, z, d->q_m, d->q_s, &out);
        for (i = 0; i < N && d->internal.status == RIGID_OK; i++) {
            d->tau[i] = out.tau[i];
            d->qmd_hat[i] = out.qmd[i];
            d->qmdd_hat[i] = out.qmdd[i];
        }
        if (d->internal.status == RIGID_OK) {   /* the Coriolis product at (frame, z), for doStep */
            memcpy(d->internal.frame.c_z, z, 4 * N * sizeof *z);
            memcpy(d->internal.frame.c_ed, out.c_ed, N * sizeof *out.c_ed);
            d->internal.frame.c_valid = 1;
        }
    }
    d->safe_mode = safe ? 1 : 0;
    guard_clamp(&d->internal.guard, N, d->tau_max, d->tau, d->internal.tau_deficit);   /* actuator limit */
    for (i = 0; i < N; i++) {
        d->e[i] = d->q_s[i] - d->q_m[i];
        d->e_hat[i] = z[i];
        d->ed_hat[i] = z[N + i];
        d->qs_hat[i] = z[2 * N + i];
        d->qsd_hat[i] = z[3 * N + i];
    }
}

/* The observer state (4), (6) at t leaves any robot's bound (divergence.h: the estimates of q_s and e finite, those
 * of the speeds within DIVERGED_ESTIMATE): logged, 1. The outputs are deferred
 * (MODEL_DEFERRED_OUTPUTS, rigid_controller_state.h), so doStep reports a divergence from its state, before the
 * torque (2) computed from it can overflow; a non-finite output is still the error of the call that computes it
 * (src_c/fmi/instance.c). Named by the outputs that copy the state. */
static int observers_diverged(ModelInstance *inst, double t)
{
    const double *z = fmu_data(inst)->internal.z;
    return state_diverged(inst, t, "e_hat", z, N, DIVERGE_FINITE) ||
           state_diverged(inst, t, "ed_hat", z + N, N, DIVERGE_ESTIMATE) ||
           state_diverged(inst, t, "qs_hat", z + 2 * N, N, DIVERGE_FINITE) ||
           state_diverged(inst, t, "qsd_hat", z + 3 * N, N, DIVERGE_ESTIMATE);
}

Status model_do_step(ModelInstance *inst, double t, double h)
{
    ModelData *d = fmu_data(inst);
    const RigidModel *model = NULL;
    RigidSlaveGains gains = gains_of(d);
    Rk4Workspace w;
    RigidStatus s = (RigidStatus)d->internal.status;
    int i;
    int was_stuck = d->internal.guard.stuck;
    if (s == RIGID_OK) s = model_of(d, &model);
    if (s == RIGID_OK && guard_window_step(&d->internal.guard, N, t, d->q_s, d->tau, d->stuck_timeout,
                                           !d->sensor_fault && !was_stuck)) {   /* q_s still for stuck_timeout */
        double grav[RIGID_MAX_DOF], M[RIGID_MAX_DOF * RIGID_MAX_DOF];
        rigid_gravity(model, d->q_s, grav);
        rigid_mass_matrix(model, d->q_s, M);
        guard_window_decide(inst, &d->internal.guard, N, t, d->q_s, grav, M, d->stuck_torque);
    }
    if (s == RIGID_OK && guard_step(inst, &d->internal.guard, N, t, d->q_s, d->q_m, d->tau, d->tau_max,
                                    d->stuck_timeout) && !was_stuck && !d->sensor_fault) {
        for (i = 0; i < N; i++) d->internal.tau_last_valid[i] = d->tau[i];   /* the ramp starts here */
        d->internal.fault_elapsed = 0.0;
    }
    if (s == RIGID_OK && (d->sensor_fault || d->internal.guard.stuck)) {   /* observers held, torque ramping */
        d->internal.fault_elapsed += h;
        return STATUS_OK;
    }
    if (s == RIGID_OK) {
        const RigidSlaveFrame *frame;
        for (i = 0; i < N; i++) d->internal.tau_last_valid[i] = d->tau[i];
        d->internal.fault_elapsed = 0.0;
        /* kinematics, M_s(q_s) and its factor once for the step's observer evaluations (sampled.c), the ones of
         * the outputs at this q_s */
        s = frame_of(d, model, d->q_s, &frame);
        if (s == RIGID_OK) {   /* the outputs' C_s(q_s, q^sd) e^d when at this frame and z (a frame rebuilt drops it) */
            const double *c_ed = d->internal.frame.c_valid &&
                                 memcmp(d->internal.frame.c_z, d->internal.z, 4 * N * sizeof(double)) == 0
                                 ? d->internal.frame.c_ed : NULL;
            s = rigid_slave_step_fc(model, frame, &gains, d->internal.z, d->q_m, d->q_s, d->internal.tau_deficit,
                                    c_ed, h, d->n_substeps, &w);
        }
    }
    if (s != RIGID_OK) {
        fmu_log_error(inst, "doStep at t = %g: the controller's model failed: %s", t, rigid_status_message(s));
        return STATUS_ERROR;
    }
    return observers_diverged(inst, t + h) ? STATUS_ERROR : STATUS_OK;
}
#endif
