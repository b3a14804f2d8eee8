/* Default gains and initial values of the rigid robot families: the paper's Tables 2-5 for cft4 (seed
 * rigid_master_slave_coordination §5, verbatim) and spec robots.md for arm2. Robot parameters: robots.h. */
#ifndef RIGID_DEFAULTS_H
#define RIGID_DEFAULTS_H
#include "rigid/pid.h"
#include "rigid/slave_controller.h"

/* Master PID: Table 2 (cft4), robots.md (arm2); no output or integral limit (the paper gives none). */
PidGains cft4_master_pid_gains_default(void);
PidGains arm2_master_pid_gains_default(void);

/* Slave controller (2), (4), (6): Table 3 with Lambda1 = Lp1, Lambda2 = Lp2 (cft4), robots.md (arm2). */
RigidSlaveGains cft4_slave_gains_default(void);
RigidSlaveGains arm2_slave_gains_default(void);

/* Initial positions (all velocities and e^, e^d, q^sd zero, paper §5 / robots.md):
 * cft4: master Table 4, slave Table 5, slave observer q^s(0) Table 5;
 * arm2: master at q_d(0) = (0.5, 0.8), slave q_m(0) + (0.1, -0.1), q^s(0) = q_s(0) + (0.05, 0.05). */
void cft4_initial_positions(double q_master[4], double q_slave[4], double qs_hat[4]);
void arm2_initial_positions(double q_master[2], double q_slave[2], double qs_hat[2]);
#endif
