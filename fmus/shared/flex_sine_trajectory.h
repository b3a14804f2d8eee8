/* One sine per joint for a flexible master (included after the family header, before flex_master_role.h):
 * q_d,j = q_d_offset_j + q_d_amplitude_j sin(q_d_omega_j t), the tracking reference of (15). */
#ifndef FLEX_SINE_TRAJECTORY_H
#define FLEX_SINE_TRAJECTORY_H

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
