/* Flex1SlaveController: observers (21), (23)-(24) and control law (17)-(20), sampled at the communication step.
 * Safe behaviour on sensor_fault: observers frozen, torque ramped linearly from its last valid value to the
 * torque that holds the link at rest at q_hat (gravity), over fault_ramp_time; the law resumes when it clears. */
#include "fmi/fmu_model.h"

static FlexSlaveController controller_of(const ModelData *d)
{
    FlexSlaveController c;
    FlexJointParams p = {d->M, d->K, d->B, d->m, d->l, d->J, d->g0};
    c.model = p;
    c.k[0] = d->k0; c.k[1] = d->k1; c.k[2] = d->k2; c.k[3] = d->k3;
    c.gamma[0] = d->gamma1; c.gamma[1] = d->gamma2; c.gamma[2] = d->gamma3; c.gamma[3] = d->gamma4;
    c.mu[0] = d->mu1; c.mu[1] = d->mu2; c.mu[2] = d->mu3; c.mu[3] = d->mu4;
    return c;
}

Status model_check_parameters(ModelInstance *inst)
{
    FlexSlaveController c = controller_of(fmu_data(inst));
    double lambda[9];
    flex_lambda_coefficients(&c, lambda);
    if (!polynomial_is_hurwitz(lambda, 8)) {
        fmu_log_warning(inst, "k0..k3, gamma1..gamma4: lambda(s) of (39) is not Hurwitz (k0=%g, k1=%g, k2=%g, k3=%g, "
                              "gamma1=%g, gamma2=%g, gamma3=%g, gamma4=%g): the synchronization error will not "
                              "stay bounded", c.k[0], c.k[1], c.k[2], c.k[3], c.gamma[0], c.gamma[1], c.gamma[2],
                        c.gamma[3]);
        return STATUS_WARNING;
    }
    return STATUS_OK;
}

void model_initialize(ModelInstance *inst)
{
    ModelData *d = fmu_data(inst);
    double *z = d->internal.z;
    z[FLEX_Z_E_HAT] = d->e_hat0[0];
    z[FLEX_Z_W1] = d->w1_0[0];
    z[FLEX_Z_W2] = d->w2_0[0];
    z[FLEX_Z_W3] = d->w3_0[0];
    z[FLEX_Z_Q_HAT] = d->q_hat0[0];
    z[FLEX_Z_QD_HAT] = d->qd_hat0[0];
    z[FLEX_Z_THETA_HAT] = d->theta_hat0[0];
    z[FLEX_Z_THETAD_HAT] = d->thetad_hat0[0];
    d->internal.fault_elapsed = 0.0;
    d->internal.tau_last_valid = 0.0;
}

void model_update_outputs(ModelInstance *inst)
{
    ModelData *d = fmu_data(inst);
    const double *z = d->internal.z;
    FlexSlaveController c = controller_of(d);
    if (d->sensor_fault) {
        double hold = flex_holding_torque(&c.model, z[FLEX_Z_Q_HAT]);
        double s = d->internal.fault_elapsed / d->fault_ramp_time;
        d->tau[0] = d->internal.tau_last_valid + (hold - d->internal.tau_last_valid) * (s < 1.0 ? s : 1.0);
    } else {
        d->tau[0] = flex_slave_torque(&c, z, d->q_m[0], d->q_s[0]);
    }
    d->safe_mode = d->sensor_fault ? 1 : 0;
    d->e[0] = d->q_s[0] - d->q_m[0];
    d->e_hat[0] = z[FLEX_Z_E_HAT];
    d->w1[0] = z[FLEX_Z_W1];
    d->w2[0] = z[FLEX_Z_W2];
    d->w3[0] = z[FLEX_Z_W3];
    d->q_hat[0] = z[FLEX_Z_Q_HAT];
    d->qd_hat[0] = z[FLEX_Z_QD_HAT];
    d->theta_hat[0] = z[FLEX_Z_THETA_HAT];
    d->thetad_hat[0] = z[FLEX_Z_THETAD_HAT];
}

Status model_do_step(ModelInstance *inst, double t, double h)
{
    ModelData *d = fmu_data(inst);
    FlexSlaveController c;
    Rk4Workspace w;
    (void)t;
    if (d->sensor_fault) {   /* observers held, torque ramping (see model_update_outputs) */
        d->internal.fault_elapsed += h;
        return STATUS_OK;
    }
    c = controller_of(d);
    d->internal.tau_last_valid = d->tau[0];
    d->internal.fault_elapsed = 0.0;
    flex_slave_step(&c, d->internal.z, d->q_m[0], d->q_s[0], d->tau[0], d->observer_held_torque, h, d->n_substeps, &w);
    return STATUS_OK;
}
