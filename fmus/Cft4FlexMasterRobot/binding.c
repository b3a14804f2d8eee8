/* Cft4FlexMasterRobot: the CFT robot with elastic belts (1)-(3) under feedback linearization (9)-(12) with the full
 * M(q) and the tracking law (15) per joint (shared/flex_master_role.h); continuous-time master. */
#include "fmi/fmu_model.h"
#include "cft4flex_family.h"

static void trajectory_of(const ModelData *d, FlexTrajectory *traj)
{
    int i;
    for (i = 0; i < N; i++) {
        traj[i].offset = d->q_d_offset[i];
        traj[i].amplitude = d->q_d_amplitude[i];
        traj[i].omega = d->q_d_omega[i];
    }
}

#include "flex_master_role.h"
