/* Trajectory of the flexible generated masters (included after chain_flex_family.h, before flex_master_role.h):
 * the harmonic series of the rigid generated masters, same parameters (traj_offset, traj_a1..a3, traj_omega) and
 * the same limit check (chain_harmonic_check.h); (15) gets q_d..q_d'''' analytically (flex_trajectory). */
#ifndef CHAIN_FLEX_TRAJECTORY_H
#define CHAIN_FLEX_TRAJECTORY_H
#include "chain_harmonic_check.h"

#define FLEX_MASTER_CHECK_TRAJECTORY check_trajectory

static void trajectory_of(const ModelData *d, FlexTrajectory *traj)
{
    int i;
    for (i = 0; i < N; i++) {
        traj[i].offset = d->traj_offset[i];
        traj[i].amplitude = d->traj_a1[i];
        traj[i].a2 = d->traj_a2[i];
        traj[i].a3 = d->traj_a3[i];
        traj[i].omega = d->traj_omega;
    }
}
#endif
