/* Trajectory of the generated (URDF) rigid master robots: q_d,j(t) = traj_offset_j + sum_k traj_a<k>_j sin(k w t)
 * (src_c/rigid/trajectory.h), checked against the URDF limits for every t before the run (chain_harmonic_check.h).
 * Included by a generated binding.c after chain_family.h, before rigid_master_role.h. */
#ifndef CHAIN_MASTER_TRAJECTORY_H
#define CHAIN_MASTER_TRAJECTORY_H
#include "chain_harmonic_check.h"

static RigidStatus desired(const ModelData *d, double t, double *q, double *qd, double *qdd)
{
    JointHarmonicTrajectory traj = joint_harmonic_of(d);
    joint_harmonic_desired(&traj, t, q, qd, qdd);
    return RIGID_OK;
}
#endif
