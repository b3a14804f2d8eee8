/* Trajectory of the flexible generated masters (included after chain_flex_family.h, before flex_master_role.h). */
#ifndef CHAIN_FLEX_TRAJECTORY_H
#define CHAIN_FLEX_TRAJECTORY_H

/* Master trajectory per joint: q_d,j = q_d_offset_j + q_d_amplitude_j sin(q_d_omega_j t). */
static void trajectory_of(const ModelData *d, FlexTrajectory *traj)
{
    int i;
    for (i = 0; i < N; i++) {
        traj[i].offset = d->q_d_offset[i];
        traj[i].amplitude = d->q_d_amplitude[i];
        traj[i].omega = d->q_d_omega[i];
    }
}
#endif
