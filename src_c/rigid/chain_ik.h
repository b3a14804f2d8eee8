/* Tip kinematics and numerical inverse kinematics of a serial chain (rigid/serial_chain.h) for the Cartesian
 * trajectory option of the generated (URDF) rigid masters: x_d(t) -> q_d, q_d', q_d'' (the joint references
 * of the PID of the master). Pure functions, no allocation, fixed iteration cap.
 *
 * The tip is a point fixed in frame n (tip[3] in frame n coordinates). Its task is the position only (3
 * coordinates): chains with n > 3 joints are redundant by r = n - 3. The redundancy is resolved by holding the
 * null-space coordinates of the hold posture q_hold: with Z (n x r) an orthonormal basis of the null space of
 * J(q_hold), q_d(t) solves the square system
 *     x(q) = x_d(t),   Z^T (q - q_hold) = 0                                  (extended Jacobian A = [J; Z^T])
 * by damped least squares (Levenberg-Marquardt) from q_hold, so q_d is a pure, smooth function of t near q_hold,
 * and q_d' = A^-1 [x_d'; 0], q_d'' = A^-1 [x_d'' - J' q_d'; 0] are its exact derivatives. At q_hold,
 * A^-1 [v; 0] = J^+ v (the pseudo-inverse: Z is orthogonal to the rows of J there). */
#ifndef RIGID_CHAIN_IK_H
#define RIGID_CHAIN_IK_H
#include "rigid/serial_chain.h"

#define CHAIN_IK_MAX_ITERATIONS 60
#define CHAIN_IK_TOLERANCE 1e-12     /* |x(q) - x_d| + |Z^T (q - q_hold)| at convergence [m, rad] */
#define CHAIN_IK_DAMPING 1e-6        /* lambda^2 of the damped least squares step far from the solution, */
#define CHAIN_IK_DAMPING_SCALE 1e-3  /* scaled by min(1, |residual| / this) near it */
#define CHAIN_IK_MAX_STEP 0.25       /* largest joint step per iteration [rad or m] */

/* x = position of the tip point in the base frame. */
void chain_tip_position(const RigidKinematics *kin, int n, const double tip[3], double x[3]);
/* J (3 x n, row-major): x' = J q'. */
void chain_tip_jacobian(const RigidModel *model, const RigidKinematics *kin, const double tip[3], double *J);
/* a = J'(q, q') q': the tip acceleration at q'' = 0. */
void chain_tip_bias_acceleration(const RigidModel *model, const RigidKinematics *kin, const double tip[3],
                                 const double *qd, double a[3]);

typedef struct {
    int n, r;                                  /* joints (3 <= n <= RIGID_MAX_DOF), redundancy r = n - 3 */
    double tip[3];
    double q_hold[RIGID_MAX_DOF];
    double Z[RIGID_MAX_DOF - 3][RIGID_MAX_DOF];   /* orthonormal null-space basis of J(q_hold), rows */
} ChainIkTask;

/* The task of a tip point and a hold posture. RIGID_ERR_DOF for n < 3, RIGID_ERR_UNREACHABLE when J(q_hold)
 * has rank < 3 (a singular hold posture). */
RigidStatus chain_ik_task(const RigidModel *model, const double tip[3], const double *q_hold, ChainIkTask *task);
/* q with x(q) = x and Z^T (q - q_hold) = 0 from q_hold; *iterations (may be NULL) receives the iterations used.
 * RIGID_ERR_UNREACHABLE when it does not converge within CHAIN_IK_MAX_ITERATIONS (target out of reach or the
 * extended Jacobian singular on the way). */
RigidStatus chain_ik_solve(const RigidModel *model, const ChainIkTask *task, const double x[3], double *q,
                           int *iterations);
/* q_d, q_d', q_d'' of a tip path x, x', x'' (q then q', q'' through the extended Jacobian). */
RigidStatus chain_ik_desired(const RigidModel *model, const ChainIkTask *task, const double x[3],
                             const double xd[3], const double xdd[3], double *q, double *qd, double *qdd);
#endif
