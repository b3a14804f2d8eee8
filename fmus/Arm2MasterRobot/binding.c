/* Arm2MasterRobot: the 2-link arm under a sampled joint PID tracking the arm2 trajectory of robots.md
 * (shared/rigid_master_role.h). */
#include "fmi/fmu_model.h"
#include "arm2_family.h"
#include "rigid/trajectory.h"

static RigidStatus desired(const ModelData *d, double t, double *q, double *qd, double *qdd)
{
    arm2_desired_joint(d->traj_omega, t, q, qd, qdd);
    return RIGID_OK;
}

static Status check_trajectory(ModelInstance *inst)
{
    (void)inst;   /* every q_d(t) of robots.md is a valid configuration of the planar arm */
    return STATUS_OK;
}

#include "rigid_master_role.h"
