/* Desired trajectories of the rigid robots, with analytic first and second derivatives.
 *  - (15) of seed rigid_master_slave_coordination: x_cj,d(t) = a0 + sum_{i=1..4} a_i sin(2 i s_f pi omega t),
 *    Table 1 coefficients, s_f = (1, 1, 1, 0.25), omega = 0.4 Hz; joint targets of the cft4 surrogate through
 *    its inverse kinematics (docs/cft4_surrogate.md).
 *  - arm2 (spec robots.md): q_d = [0.5 + 0.4 sin wt + 0.1 sin 2wt, 0.8 + 0.3 sin wt - 0.1 sin 3wt]. */
#ifndef RIGID_TRAJECTORY_H
#define RIGID_TRAJECTORY_H
#include "rigid/robots.h"

typedef struct {
    double a[4][5];     /* a[j][i] = a_{i,j+1} of Table 1: j = 0 height x_c1 [m], 1 reach x_c2 [m],
                           2 rotation x_c3 [rad], 3 translation x_c4 [m] */
    double sf[4];       /* frequency scale factors s_f,j */
    double omega_hz;    /* fundamental frequency omega [Hz] (the paper's (15) uses 2 pi omega) */
} Cft4Trajectory;

#define ARM2_TRAJECTORY_OMEGA (2.0 * 3.14159265358979323846 * 0.4)   /* rad/s, robots.md */

/* (15) for one coordinate: x, x', x''. */
void trajectory15(const double a[5], double sf, double omega_hz, double t, double *x, double *xd, double *xdd);

Cft4Trajectory cft4_trajectory_default(void);   /* Table 1, s_f = (1, 1, 1, 0.25), omega = 0.4 Hz */
void cft4_cartesian_desired(const Cft4Trajectory *traj, double t, double xc[4], double xcd[4], double xcdd[4]);

/* Forward kinematics: q = (q1, q2, q4, q5) -> xc = (height, reach, rotation, translation). */
void cft4_forward_kinematics(const Cft4Kinematics *kin, const double q[4], double xc[4]);
/* Inverse kinematics with joint velocity and acceleration through the analytic Jacobian (any of xcd, xcdd,
 * qd, qdd may be NULL together with its counterpart). RIGID_ERR_UNREACHABLE outside the annulus
 * |l4 - l5| < |(z, r)| < l4 + l5 or too close to the elbow singularity sin q5 = 0. */
RigidStatus cft4_inverse_kinematics(const Cft4Kinematics *kin, const double xc[4], const double xcd[4],
                                    const double xcdd[4], double q[4], double qd[4], double qdd[4]);
/* q_d(t), q_d'(t), q_d''(t) of the cft4 master: (15) mapped through the inverse kinematics. */
RigidStatus cft4_desired_joint(const Cft4Trajectory *traj, const Cft4Kinematics *kin, double t, double q[4],
                               double qd[4], double qdd[4]);

void arm2_desired_joint(double omega, double t, double q[2], double qd[2], double qdd[2]);

/* Generated (URDF) robots: per joint q_d,j(t) = offset_j + sum_{k=1..3} a_k,j sin(k omega t), like (15) in joint
 * space. */
#define JOINT_HARMONICS 3
typedef struct {
    int n;
    double offset[RIGID_MAX_DOF];
    double a[JOINT_HARMONICS][RIGID_MAX_DOF];
    double omega;   /* rad/s */
} JointHarmonicTrajectory;

void joint_harmonic_desired(const JointHarmonicTrajectory *traj, double t, double *q, double *qd, double *qdd);
/* The limit check, exact for every t: |q_d - offset| <= sum |a_k|, |q_d'| <= omega sum k |a_k|.
 * Returns the first joint (0-based) whose bound leaves [lower, upper] or exceeds velocity_max (<= 0: no
 * velocity limit), -1 when all are inside. */
int joint_harmonic_violation(const JointHarmonicTrajectory *traj, const double *lower, const double *upper,
                             const double *velocity_max);
#endif
