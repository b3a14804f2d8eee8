/* One flexible-joint link in a vertical plane: the reduced model (1)-(3) with the 1-DOF structure of §8
 * (constant M, N(q) = 1/2 m g0 l sin q), its feedback linearization (9)-(12), the master tracking law (15),
 * the slave observers (21), (23)-(24) and the slave control law (17)-(20).
 * Pure functions: no allocation, no I/O. Seed: flexible_joint_synchronization. */
#ifndef FLEX_FLEXIBLE_JOINT_H
#define FLEX_FLEXIBLE_JOINT_H

#include "numerics/rk4.h"

typedef struct {
    double M;   /* link inertia [kg m^2] */
    double K;   /* joint stiffness [N m/rad] */
    double B;   /* rotor viscous friction B_v [N m s/rad] */
    double m;   /* link mass [kg] */
    double l;   /* link length [m] */
    double J;   /* rotor inertia [kg m^2] */
    double g0;  /* gravity [m/s^2] */
} FlexJointParams;

/* Plant state layout. */
enum { FLEX_Q = 0, FLEX_QD = 1, FLEX_THETA = 2, FLEX_THETAD = 3, FLEX_NX = 4 };

/* N(q) and its time derivatives N', N'' along a motion (q, q', q''). */
double flex_gravity(const FlexJointParams *p, double q);
double flex_gravity_d1(const FlexJointParams *p, double q, double qd);
double flex_gravity_d2(const FlexJointParams *p, double q, double qd, double qdd);

/* (11): link acceleration; (12): link jerk (M' = 0 here). */
double flex_link_accel(const FlexJointParams *p, double q, double theta);
double flex_link_jerk(const FlexJointParams *p, double q, double qd, double thetad);

/* (9)-(10): the motor torque that makes q'''' = v, from the full state. */
double flex_linearizing_torque(const FlexJointParams *p, const double x[FLEX_NX], double v);

/* (1)-(3): state derivative under motor torque tau. */
void flex_plant_derivatives(const FlexJointParams *p, const double x[FLEX_NX], double tau, double dx[FLEX_NX]);

/* Total energy (kinetic + spring + gravity potential, V = -1/2 m g0 l cos q); conserved when tau = 0, B = 0. */
double flex_energy(const FlexJointParams *p, const double x[FLEX_NX]);

/* Motor torque that holds the link at rest at q (static equilibrium: K (theta - q) = N(q)). */
double flex_holding_torque(const FlexJointParams *p, double q);

/* ---- Master: trajectory q_d(t) = offset + amplitude sin(omega t) and tracking law (15). ---- */
typedef struct { double offset, amplitude, omega; } FlexTrajectory;

/* d[k] = k-th time derivative of q_d at t, k = 0..4. */
void flex_trajectory(const FlexTrajectory *traj, double t, double d[5]);

typedef struct {
    FlexJointParams plant;
    double k[4];            /* k0m..k3m of (15) */
    FlexTrajectory traj;
} FlexMaster;

/* (15) then (9): the master's torque from its true state at time t. */
double flex_master_torque(const FlexMaster *master, double t, const double x[FLEX_NX]);

/* ---- Slave controller: observers (21), (23)-(24), control (17)-(20). ---- */
enum {
    FLEX_Z_E_HAT = 0, FLEX_Z_W1, FLEX_Z_W2, FLEX_Z_W3,          /* (21) */
    FLEX_Z_Q_HAT, FLEX_Z_QD_HAT, FLEX_Z_THETA_HAT, FLEX_Z_THETAD_HAT, /* (23)-(24) */
    FLEX_NZ
};

typedef struct {
    FlexJointParams model;  /* the controller's own model of the slave (may differ from the plant) */
    double k[4];            /* k0..k3 */
    double gamma[4];        /* gamma1..gamma4 */
    double mu[4];           /* mu1..mu4 */
} FlexSlaveController;

/* (20) with (21)'s estimates of e', e'', e''' : the outer-loop input v. */
double flex_slave_outer_input(const FlexSlaveController *c, const double z[FLEX_NZ], double q_m, double q_s);

/* (17)-(18): the slave torque from the observer state and the measured positions. */
double flex_slave_torque(const FlexSlaveController *c, const double z[FLEX_NZ], double q_m, double q_s);

/* (21), (23)-(24): observer derivatives with the torque tau seen by the rotor observer. */
void flex_slave_observer_derivatives(const FlexSlaveController *c, const double z[FLEX_NZ], double q_m,
                                     double q_s, double tau, double dz[FLEX_NZ]);

/* Integrates the observers over one sampling period h (measurements held). held_torque = 0: the rotor
 * observer sees tau_s recomputed from each RK4 stage (continuous-time design); held_torque != 0: it sees
 * tau_held, the torque applied to the plant over the period. */
void flex_slave_step(const FlexSlaveController *c, double z[FLEX_NZ], double q_m, double q_s, double tau_held,
                     int held_torque, double h, int substeps, Rk4Workspace *w);

/* ---- Tuning (§7) ---- */
/* Coefficients of lambda(s) of (39), highest power first: c[0] s^8 + ... + c[8]. */
void flex_lambda_coefficients(const FlexSlaveController *c, double coeff[9]);
/* Routh-Hurwitz test of a real polynomial (coeff[0] > 0 expected), degree <= 8: 1 if all roots have Re < 0. */
int polynomial_is_hurwitz(const double *coeff, int degree);
#endif
