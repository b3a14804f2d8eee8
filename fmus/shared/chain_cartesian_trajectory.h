/* Cartesian trajectory of the generated (URDF) rigid masters (`orchestrator robot build --trajectory cartesian`):
 * the tip point (tip_point_x/y/z in frame n) follows x_d,a(t) = cart_offset_a + sum_k cart_a<k>_a sin(k w t) per
 * axis a = x, y, z of the base frame; the joint references q_d, q_d', q_d'' of the PID come from the inverse
 * kinematics of src_c/rigid/chain_ik.h with the hold posture traj_offset (IK start and null-space hold).
 * The check at initialization, as for Cft4: one period sampled 500 times; the IK must converge and q_d, q_d'
 * stay inside the URDF limits q_min, q_max, qd_max. Included after chain_family.h, before rigid_master_role.h. */
#ifndef CHAIN_CARTESIAN_TRAJECTORY_H
#define CHAIN_CARTESIAN_TRAJECTORY_H
#include <math.h>
#include "rigid/chain_ik.h"

#define CARTESIAN_CHECK_SAMPLES 500

static void cartesian_path(const ModelData *d, double t, double x[3], double xd[3], double xdd[3])
{
    const double c[3] = {d->cart_offset_x, d->cart_offset_y, d->cart_offset_z};
    const double a[3][3] = {{d->cart_a1_x, d->cart_a1_y, d->cart_a1_z}, {d->cart_a2_x, d->cart_a2_y, d->cart_a2_z},
                            {d->cart_a3_x, d->cart_a3_y, d->cart_a3_z}};
    int axis, k;
    for (axis = 0; axis < 3; axis++) {
        x[axis] = c[axis];
        xd[axis] = xdd[axis] = 0.0;
        for (k = 1; k <= 3; k++) {
            double w = k * d->traj_omega, s = sin(w * t);
            x[axis] += a[k - 1][axis] * s;
            xd[axis] += a[k - 1][axis] * w * cos(w * t);
            xdd[axis] -= a[k - 1][axis] * w * w * s;
        }
    }
}

static RigidStatus desired(ModelData *d, double t, double *q, double *qd, double *qdd)
{
    const double tip[3] = {d->tip_point_x, d->tip_point_y, d->tip_point_z};
    const RigidModel *model;
    ChainIkTask task;
    double x[3], xd[3], xdd[3];
    RigidStatus s = model_of(d, &model);
    if (s == RIGID_OK) s = chain_ik_task(model, tip, d->traj_offset, &task);
    if (s != RIGID_OK) return s;
    cartesian_path(d, t, x, xd, xdd);
    return chain_ik_desired(model, &task, x, xd, xdd, q, qd, qdd);
}

static Status check_trajectory(ModelInstance *inst)
{
    ModelData *d = fmu_data(inst);
    double q[RIGID_MAX_DOF], qd[RIGID_MAX_DOF], qdd[RIGID_MAX_DOF], x[3], xd[3], xdd[3];
    double period = d->traj_omega > 0.0 ? 2.0 * 3.14159265358979323846 / d->traj_omega : 0.0;
    int k, j;
    for (k = 0; k <= CARTESIAN_CHECK_SAMPLES; k++) {
        double t = period * k / CARTESIAN_CHECK_SAMPLES;
        RigidStatus s = desired(d, t, q, qd, qdd);
        if (s != RIGID_OK) {
            cartesian_path(d, t, x, xd, xdd);
            fmu_log_error(inst, "Cartesian trajectory: no joint position for x_d(t = %g s) = (%g, %g, %g) m from the "
                                "hold posture traj_offset: %s", t, x[0], x[1], x[2], rigid_status_message(s));
            return STATUS_ERROR;
        }
        for (j = 0; j < N; j++) {
            if (!(q[j] >= d->q_min[j] && q[j] <= d->q_max[j]) ||
                (d->qd_max[j] > 0.0 && !(fabs(qd[j]) <= d->qd_max[j]))) {
                fmu_log_error(inst, "Cartesian trajectory: at t = %g s joint %d leaves the joint limits: q_d = %g, "
                                    "q_d' = %g against [%g, %g], |qd| <= %g", t, j + 1, q[j], qd[j], d->q_min[j],
                              d->q_max[j], d->qd_max[j]);
                return STATUS_ERROR;
            }
        }
        if (period == 0.0) break;
    }
    return STATUS_OK;
}
#endif
