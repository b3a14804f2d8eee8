/* Sampled-data stepping of the rigid robots over one communication step (no allocation, no I/O):
 * the plant (13) under a torque held over the step, and the slave observers (4), (6) with held measurements. */
#ifndef RIGID_SAMPLED_H
#define RIGID_SAMPLED_H
#include "numerics/rk4.h"
#include "rigid/slave_controller.h"

/* Plant (13): q, qd (n each) advanced over h with `substeps` RK4 steps, torque tau held. friction may be NULL.
 * RIGID_ERR_NOT_SPD if M(q) stops being positive definite at some stage (the state is then left unchanged). */
RigidStatus rigid_plant_step(const RigidModel *model, const RigidFriction *friction, double *q, double *qd,
                             const double *tau, double h, int substeps, Rk4Workspace *w);

/* Observers (4), (6): z (4n) advanced over one sampling period h, measurements q_m, q_s held.
 * tau_deficit (NULL or n entries): the torque commanded minus the torque (2) demanded at the sample (an actuator
 * limit), held over the step. The loop then obeys M_s e'' + C_s e' + Kd e^d + Kp e = tau_deficit instead of the
 * closed loop behind (4), (6), so e^d' and q^sd' gain M_s^-1(q_s) tau_deficit: the observers keep modelling the
 * torque the plant receives, and their error dynamics stay those of the unsaturated design. q_s held: the
 * kinematics, M_s(q_s) and its factor are computed once for every observer evaluation of the step. */
RigidStatus rigid_slave_step(const RigidModel *model, const RigidSlaveGains *gains, double *z, const double *q_m,
                             const double *q_s, const double *tau_deficit, double h, int substeps, Rk4Workspace *w);
/* rigid_slave_step over a frame of rigid_slave_frame(model, q_s) (RIGID_OK status). */
RigidStatus rigid_slave_step_f(const RigidModel *model, const RigidSlaveFrame *frame, const RigidSlaveGains *gains,
                               double *z, const double *q_m, const double *q_s, const double *tau_deficit, double h,
                               int substeps, Rk4Workspace *w);
/* rigid_slave_step_f with c_ed0 = C_s(q_s, q^sd) e^d at the z given (out->c_ed of rigid_slave_outputs_f at this z
 * and frame, or NULL): the first observer evaluation, at that z, reuses it. The same numbers. */
RigidStatus rigid_slave_step_fc(const RigidModel *model, const RigidSlaveFrame *frame, const RigidSlaveGains *gains,
                                double *z, const double *q_m, const double *q_s, const double *tau_deficit,
                                const double *c_ed0, double h, int substeps, Rk4Workspace *w);
#endif
