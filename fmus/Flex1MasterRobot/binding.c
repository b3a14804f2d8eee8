/* Flex1MasterRobot: flexible-joint link (1)-(3), the n = 1 flexible chain, under feedback linearization
 * (9)-(12) and the tracking law (15) (shared/flex_master_role.h). The controller uses the true state and is
 * evaluated at every RK4 stage (continuous-time master). */
#include "fmi/fmu_model.h"
#include "flex1_family.h"

static void trajectory_of(const ModelData *d, FlexTrajectory *traj)
{
    traj[0].offset = d->q_d_offset;
    traj[0].amplitude = d->q_d_amplitude;
    traj[0].omega = d->q_d_omega;
}

#include "flex_master_role.h"
