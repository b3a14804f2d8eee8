/* Cft4MasterRobot: the CFT surrogate under a sampled joint PID (Table 2) tracking the Cartesian trajectory (15)
 * (Table 1) through the inverse kinematics (shared/rigid_master_role.h). */
#include "fmi/fmu_model.h"
#include "cft4_family.h"
#include "rigid/trajectory.h"

static void trajectory_of(const ModelData *d, Cft4Trajectory *traj, Cft4Kinematics *kin)
{
    int i, j;
    const double *a[5] = {d->traj_a0, d->traj_a1, d->traj_a2, d->traj_a3, d->traj_a4};
    for (j = 0; j < 4; j++) {
        for (i = 0; i < 5; i++) traj->a[j][i] = a[i][j];
        traj->sf[j] = d->traj_sf[j];
    }
    traj->omega_hz = d->traj_omega_hz;
    kin->l4 = d->l4;
    kin->l5 = d->l5;
    kin->delta1 = d->delta1;
    kin->delta2 = d->delta2;
    kin->elbow = 1;   /* q5 > 0: the branch of Table 4 */
}

static RigidStatus desired(const ModelData *d, double t, double *q, double *qd, double *qdd)
{
    Cft4Trajectory traj;
    Cft4Kinematics kin;
    trajectory_of(d, &traj, &kin);
    return cft4_desired_joint(&traj, &kin, t, q, qd, qdd);
}

/* The trajectory must stay inside the workspace: checked over its longest period, 1 / (omega min s_f). */
static Status check_trajectory(ModelInstance *inst)
{
    const ModelData *d = fmu_data(inst);
    double q[4], qd[4], qdd[4], sf_min = d->traj_sf[0], period;
    int i, k, samples = 500;   /* 20 ms apart over the 10 s period: (15) has no content above 1.6 Hz */
    for (i = 1; i < 4; i++) if (d->traj_sf[i] < sf_min) sf_min = d->traj_sf[i];
    period = (d->traj_omega_hz > 0 && sf_min > 0) ? 1.0 / (d->traj_omega_hz * sf_min) : 0.0;
    for (k = 0; k <= samples; k++) {
        double t = period * k / samples;
        RigidStatus s = desired(d, t, q, qd, qdd);
        if (s != RIGID_OK) {
            fmu_log_error(inst, "traj_a0..traj_a4, l4, l5, delta1, delta2: the desired trajectory (15) leaves the "
                                "workspace at t = %g s: %s", t, rigid_status_message(s));
            return STATUS_ERROR;
        }
        if (period == 0.0) break;
    }
    return STATUS_OK;
}

#include "rigid_master_role.h"
