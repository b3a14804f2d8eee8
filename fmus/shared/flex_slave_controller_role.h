/* The slave-controller role of the flexible families: observers (21), (23)-(24) and control law (17)-(20),
 * sampled at the communication step, with the controller's own model of the slave. Included after a family
 * adapter that defines N and model_of(d, model). Gains k0..k3, gamma1..gamma4, mu1..mu4 are the same for every
 * joint (Assumption 4: k I, gamma I, mu I).
 * Safe behaviour on sensor_fault: observers frozen, torque ramped linearly from its last valid value to the
 * torque that holds the links at rest at q_hat (g(q_hat)), over fault_ramp_time; the law resumes when it clears. */
#ifndef FLEX_SLAVE_CONTROLLER_ROLE_H
#define FLEX_SLAVE_CONTROLLER_ROLE_H
#include "safe_ramp.h"
#include "torque_guard.h"
#include <string.h>

static FlexStatus controller_of(const ModelData *d, FlexSlaveController *c)
{
    int i;
    memset(c, 0, sizeof *c);
    for (i = 0; i < N; i++) {
        FlexSlaveGains *g = &c->gain[i];
        g->k[0] = d->k0; g->k[1] = d->k1; g->k[2] = d->k2; g->k[3] = d->k3;
        g->gamma[0] = d->gamma1; g->gamma[1] = d->gamma2; g->gamma[2] = d->gamma3; g->gamma[3] = d->gamma4;
        g->mu[0] = d->mu1; g->mu[1] = d->mu2; g->mu[2] = d->mu3; g->mu[3] = d->mu4;
        c->tau_max[i] = d->tau_max[i];
    }
    return model_of(d, &c->model);
}

Status model_check_parameters(ModelInstance *inst)
{
    FlexSlaveController c;
    FlexStatus s = controller_of(fmu_data(inst), &c);
    double lambda[9];
    if (!guard_valid(inst, &fmu_data(inst)->internal.guard, N)) return STATUS_ERROR;
    if (s == FLEX_OK) s = flex_model_check(&c.model);
    if (s != FLEX_OK) {
        fmu_log_error(inst, "controller's model of the slave: %s", flex_status_message(s));
        return STATUS_ERROR;
    }
    flex_lambda_coefficients(&c.gain[0], lambda);
    if (!polynomial_is_hurwitz(lambda, 8)) {
        const FlexSlaveGains *g = &c.gain[0];
        fmu_log_warning(inst, "k0..k3, gamma1..gamma4: lambda(s) of (39) is not Hurwitz (k0=%g, k1=%g, k2=%g, k3=%g, "
                              "gamma1=%g, gamma2=%g, gamma3=%g, gamma4=%g): the synchronization error will not "
                              "stay bounded", g->k[0], g->k[1], g->k[2], g->k[3], g->gamma[0], g->gamma[1],
                        g->gamma[2], g->gamma[3]);
        return STATUS_WARNING;
    }
    return STATUS_OK;
}

void model_initialize(ModelInstance *inst)
{
    ModelData *d = fmu_data(inst);
    double *z = d->internal.z;
    int i;
    for (i = 0; i < N; i++) {
        z[FLEX_Z_E_HAT * N + i] = d->e_hat0[i];
        z[FLEX_Z_W1 * N + i] = d->w1_0[i];
        z[FLEX_Z_W2 * N + i] = d->w2_0[i];
        z[FLEX_Z_W3 * N + i] = d->w3_0[i];
        z[FLEX_Z_Q_HAT * N + i] = d->q_hat0[i];
        z[FLEX_Z_QD_HAT * N + i] = d->qd_hat0[i];
        z[FLEX_Z_THETA_HAT * N + i] = d->theta_hat0[i];
        z[FLEX_Z_THETAD_HAT * N + i] = d->thetad_hat0[i];
        d->internal.tau_last_valid[i] = 0.0;
    }
    guard_reset(&d->internal.guard);
    d->internal.fault_elapsed = 0.0;
    d->internal.status = FLEX_OK;
}

void model_update_outputs(ModelInstance *inst)
{
    ModelData *d = fmu_data(inst);
    const double *z = d->internal.z;
    FlexSlaveController c;
    FlexWorkspace ws;
    int i;
    FlexStatus s = controller_of(d, &c);
    int safe = d->sensor_fault || d->internal.guard.stuck;
    if (s == FLEX_OK && safe) {
        double hold[FLEX_MAX_DOF];
        flex_holding_torque(&c.model, z + FLEX_Z_Q_HAT * N, hold);
        safe_ramp(N, d->internal.tau_last_valid, hold, d->internal.fault_elapsed, d->fault_ramp_time, d->tau);
    } else if (s == FLEX_OK) {
        s = flex_slave_torque(&c, &ws, z, d->q_m, d->q_s, d->tau);
    }
    if (s != FLEX_OK)
        for (i = 0; i < N; i++) d->tau[i] = 0.0;   /* reported by doStep */
    d->internal.status = s;
    d->safe_mode = safe ? 1 : 0;
    guard_clamp(&d->internal.guard, N, d->tau_max, d->tau, NULL);   /* actuator limit */
    for (i = 0; i < N; i++) {
        d->e[i] = d->q_s[i] - d->q_m[i];
        d->e_hat[i] = z[FLEX_Z_E_HAT * N + i];
        d->w1[i] = z[FLEX_Z_W1 * N + i];
        d->w2[i] = z[FLEX_Z_W2 * N + i];
        d->w3[i] = z[FLEX_Z_W3 * N + i];
        d->q_hat[i] = z[FLEX_Z_Q_HAT * N + i];
        d->qd_hat[i] = z[FLEX_Z_QD_HAT * N + i];
        d->theta_hat[i] = z[FLEX_Z_THETA_HAT * N + i];
        d->thetad_hat[i] = z[FLEX_Z_THETAD_HAT * N + i];
    }
}

Status model_do_step(ModelInstance *inst, double t, double h)
{
    ModelData *d = fmu_data(inst);
    FlexSlaveController c;
    FlexWorkspace ws;
    Rk4Workspace w;
    double z[FLEX_Z_BLOCKS * FLEX_MAX_DOF];
    FlexStatus s = (FlexStatus)d->internal.status;
    int i;
    int was_stuck = d->internal.guard.stuck;
    if (s == FLEX_OK) s = controller_of(d, &c);
    if (s == FLEX_OK && guard_step(inst, &d->internal.guard, N, t, d->q_s, d->q_m, d->tau, d->tau_max,
                                   d->stuck_timeout) && !was_stuck && !d->sensor_fault) {
        for (i = 0; i < N; i++) d->internal.tau_last_valid[i] = d->tau[i];   /* the ramp starts here */
        d->internal.fault_elapsed = 0.0;
    }
    if (s == FLEX_OK && (d->sensor_fault || d->internal.guard.stuck)) {   /* observers held, torque ramping */
        d->internal.fault_elapsed += h;
        return STATUS_OK;
    }
    if (s == FLEX_OK) {
        unsigned hold = (d->observer_held_torque ? FLEX_HOLD_TORQUE : 0u) |
                        (d->observer_held_measurements ? FLEX_HOLD_MEASUREMENTS : 0u);
        memcpy(z, d->internal.z, sizeof z);
        s = flex_slave_step(&c, &ws, z, d->q_m, d->q_s, d->tau, hold, h, d->n_substeps, &w);
    }
    if (s != FLEX_OK) {
        fmu_log_error(inst, "doStep at t = %g: the controller's model failed: %s", t, flex_status_message(s));
        return STATUS_ERROR;
    }
    memcpy(d->internal.z, z, sizeof z);
    for (i = 0; i < N; i++) d->internal.tau_last_valid[i] = d->tau[i];
    d->internal.fault_elapsed = 0.0;
    return STATUS_OK;
}
#endif
