/* Trajectory of the generated (URDF) master robots: q_d,j(t) = traj_offset_j + sum_k traj_a<k>_j sin(k w t)
 * (src_c/rigid/trajectory.h), checked against the URDF limits (q_min, q_max, qd_max) for every t before the run.
 * Included by a generated binding.c after chain_family.h, before rigid_master_role.h. */
#ifndef CHAIN_MASTER_TRAJECTORY_H
#define CHAIN_MASTER_TRAJECTORY_H
#include "rigid/trajectory.h"

static JointHarmonicTrajectory trajectory_of(const ModelData *d)
{
    JointHarmonicTrajectory traj;
    int i;
    memset(&traj, 0, sizeof traj);
    traj.n = N;
    traj.omega = d->traj_omega;
    for (i = 0; i < N; i++) {
        traj.offset[i] = d->traj_offset[i];
        traj.a[0][i] = d->traj_a1[i];
        traj.a[1][i] = d->traj_a2[i];
        traj.a[2][i] = d->traj_a3[i];
    }
    return traj;
}

static RigidStatus desired(const ModelData *d, double t, double *q, double *qd, double *qdd)
{
    JointHarmonicTrajectory traj = trajectory_of(d);
    joint_harmonic_desired(&traj, t, q, qd, qdd);
    return RIGID_OK;
}

static Status check_trajectory(ModelInstance *inst)
{
    ModelData *d = fmu_data(inst);
    JointHarmonicTrajectory traj = trajectory_of(d);
    int j = joint_harmonic_violation(&traj, d->q_min, d->q_max, d->qd_max);
    if (j >= 0) {
        fmu_log_error(inst, "trajectory of joint %d leaves the joint limits: offset %g, amplitudes %g %g %g, "
                            "omega %g against [%g, %g], |qd| <= %g", j + 1, traj.offset[j], traj.a[0][j],
                      traj.a[1][j], traj.a[2][j], traj.omega, d->q_min[j], d->q_max[j], d->qd_max[j]);
        return STATUS_ERROR;
    }
    return STATUS_OK;
}
#endif
