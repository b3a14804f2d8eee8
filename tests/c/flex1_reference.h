/* Independent reference for the Flex1 regression test: the 1-DOF flexible-joint numerics of §8 as they were
 * before the flexible family moved onto the chain (constant M, N = 1/2 m g0 l sin q, hand-written N', N'').
 * Test-only code: the FMUs use src_c/flex/flexible_chain.c (n = 1 chain). */
#ifndef FLEX1_REFERENCE_H
#define FLEX1_REFERENCE_H

#include "numerics/rk4.h"

typedef struct {
    double M;   /* link inertia [kg m^2] */
    double K;   /* joint stiffness [N m/rad] */
    double B;   /* rotor viscous friction B_v [N m s/rad] */
    double m;   /* link mass [kg] */
    double l;   /* link length [m] */
    double J;   /* rotor inertia [kg m^2] */
    double g0;  /* gravity [m/s^2] */
} RefFlexJointParams;

/* Plant state layout. */
enum { REF_FLEX_Q = 0, REF_FLEX_QD = 1, REF_FLEX_THETA = 2, REF_FLEX_THETAD = 3, REF_FLEX_NX = 4 };

/* N(q) and its time derivatives N', N'' along a motion (q, q', q''). */
double ref_flex_gravity(const RefFlexJointParams *p, double q);
double ref_flex_gravity_d1(const RefFlexJointParams *p, double q, double qd);
double ref_flex_gravity_d2(const RefFlexJointParams *p, double q, double qd, double qdd);

/* (11): link acceleration; (12): link jerk (M' = 0 here). */
double ref_flex_link_accel(const RefFlexJointParams *p, double q, double theta);
double ref_flex_link_jerk(const RefFlexJointParams *p, double q, double qd, double thetad);

/* (9)-(10): the motor torque that makes q'''' = v, from the full state. */
double ref_flex_linearizing_torque(const RefFlexJointParams *p, const double x[REF_FLEX_NX], double v);

/* (1)-(3): state derivative under motor torque tau. */
void ref_flex_plant_derivatives(const RefFlexJointParams *p, const double x[REF_FLEX_NX], double tau, double dx[REF_FLEX_NX]);

/* Total energy (kinetic + spring + gravity potential, V = -1/2 m g0 l cos q); conserved when tau = 0, B = 0. */
double ref_flex_energy(const RefFlexJointParams *p, const double x[REF_FLEX_NX]);

/* Motor torque that holds the link at rest at q (static equilibrium: K (theta - q) = N(q)). */
double ref_flex_holding_torque(const RefFlexJointParams *p, double q);

/* ---- Master: trajectory q_d(t) = offset + amplitude sin(omega t) and tracking law (15). ---- */
typedef struct { double offset, amplitude, omega; } RefFlexTrajectory;

/* d[k] = k-th time derivative of q_d at t, k = 0..4. */
void ref_flex_trajectory(const RefFlexTrajectory *traj, double t, double d[5]);

typedef struct {
    RefFlexJointParams plant;
    double k[4];            /* k0m..k3m of (15) */
    RefFlexTrajectory traj;
} RefFlexMaster;

/* (15) then (9): the master's torque from its true state at time t. */
double ref_flex_master_torque(const RefFlexMaster *master, double t, const double x[REF_FLEX_NX]);

/* ---- Slave controller: observers (21), (23)-(24), control (17)-(20). ---- */
enum {
    REF_FLEX_Z_E_HAT = 0, REF_FLEX_Z_W1, REF_FLEX_Z_W2, REF_FLEX_Z_W3,          /* (21) */
    REF_FLEX_Z_Q_HAT, REF_FLEX_Z_QD_HAT, REF_FLEX_Z_THETA_HAT, REF_FLEX_Z_THETAD_HAT, /* (23)-(24) */
    REF_FLEX_NZ
};

typedef struct {
    RefFlexJointParams model;  /* the controller's own model of the slave (may differ from the plant) */
    double k[4];            /* k0..k3 */
    double gamma[4];        /* gamma1..gamma4 */
    double mu[4];           /* mu1..mu4 */
} RefFlexSlaveController;

/* (20) with (21)'s estimates of e', e'', e''' : the outer-loop input v. */
double ref_flex_slave_outer_input(const RefFlexSlaveController *c, const double z[REF_FLEX_NZ], double q_m, double q_s);

/* (17)-(18): the slave torque from the observer state and the measured positions. */
double ref_flex_slave_torque(const RefFlexSlaveController *c, const double z[REF_FLEX_NZ], double q_m, double q_s);

/* (21), (23)-(24): observer derivatives with the torque tau seen by the rotor observer. */
void ref_flex_slave_observer_derivatives(const RefFlexSlaveController *c, const double z[REF_FLEX_NZ], double q_m,
                                     double q_s, double tau, double dz[REF_FLEX_NZ]);

/* Integrates the observers over one sampling period h. held_torque = 0: the rotor observer sees tau_s
 * recomputed from each RK4 stage (continuous-time design); held_torque != 0: it sees tau_held, the torque
 * applied to the plant over the period. held_measurements = 0: a stage at time t after the sample sees
 * q_s + t qd_hat and e + t w1; != 0: the samples q_m, q_s. */
void ref_flex_slave_step(const RefFlexSlaveController *c, double z[REF_FLEX_NZ], double q_m, double q_s, double tau_held,
                     int held_torque, int held_measurements, double h, int substeps, Rk4Workspace *w);

/* ---- Tuning (§7) ---- */
/* Coefficients of lambda(s) of (39), highest power first: c[0] s^8 + ... + c[8]. */
void ref_flex_lambda_coefficients(const RefFlexSlaveController *c, double coeff[9]);
/* Routh-Hurwitz test of a real polynomial (coeff[0] > 0 expected), degree <= 8: 1 if all roots have Re < 0. */
int ref_polynomial_is_hurwitz(const double *coeff, int degree);
#endif
