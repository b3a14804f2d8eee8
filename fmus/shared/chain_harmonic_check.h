/* The harmonic trajectory parameters of a generated (URDF) master, rigid or flexible: q_d,j(t) = traj_offset_j +
 * sum_k traj_a<k>_j sin(k w t) (src_c/rigid/trajectory.h), and its check against the URDF limits (q_min, q_max,
 * qd_max) for every t at initialization (shared by chain_master_trajectory.h and chain_flex_trajectory.h). */
#ifndef CHAIN_HARMONIC_CHECK_H
#define CHAIN_HARMONIC_CHECK_H
#include <string.h>
#include "rigid/trajectory.h"

static JointHarmonicTrajectory joint_harmonic_of(const ModelData *d)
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

static Status check_trajectory(ModelInstance *inst)
{
    ModelData *d = fmu_data(inst);
    JointHarmonicTrajectory traj = joint_harmonic_of(d);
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
