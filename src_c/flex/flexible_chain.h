/* Flexible-joint serial chain of n <= FLEX_MAX_DOF joints (seed flexible_joint_synchronization §2-§4):
 * the reduced model (1)-(3) over the rigid chain's M(q), N(q, q') = C(q, q') q' + g(q), K, J, B diagonal;
 * the exact time derivatives M', M'', N', N'' along a motion (Taylor-mode jets run through the Newton-Euler
 * recursion, flex/jet.h); feedback linearization (9)-(12); the master tracking law (15); the slave observers
 * (21), (23)-(24) and the slave law (17)-(20), gains k*I per joint (Assumption 4).
 * Pure functions over a const model and a caller-owned workspace: no allocation, no I/O.
 * Vectors are n long; matrices n x n row-major. The flex1 link of §8 is the n = 1 chain (flex_model_flex1); one
 * revolute joint dispatches to the closed form of flex/flex1_closed.h. */
#ifndef FLEX_FLEXIBLE_CHAIN_H
#define FLEX_FLEXIBLE_CHAIN_H

#include "flex/jet.h"
#include "numerics/rk4.h"
#include "rigid/serial_chain.h"

#define FLEX_MAX_DOF RIGID_MAX_DOF

typedef enum {
    FLEX_OK = 0,
    FLEX_ERR_LINKS = 1,        /* the rigid link chain is invalid (rigid_model_check says why) */
    FLEX_ERR_JOINTS = 2,       /* K and J must be finite and > 0, B finite and >= 0 */
    FLEX_ERR_NOT_SPD = 3,      /* M(q) is not symmetric positive definite at this q */
    FLEX_ERR_ARGUMENT = 4      /* NULL pointer */
} FlexStatus;

typedef struct {
    RigidModel links;             /* the rigid chain of the links: M(q), C(q, q') q', g(q) */
    double K[FLEX_MAX_DOF];       /* joint stiffness, K = diag(K) [N m/rad or N/m] */
    double B[FLEX_MAX_DOF];       /* rotor viscous friction, B = diag(B) */
    double J[FLEX_MAX_DOF];       /* rotor inertia, J = diag(J) [kg m^2 or kg] */
} FlexModel;

/* Link poses along a motion, as jets (flex/jet.h). */
typedef struct {
    Jet R[FLEX_MAX_DOF][9], p[FLEX_MAX_DOF][3];
    Jet q[FLEX_MAX_DOF];   /* the motion q(t) */
} FlexJetKinematics;

/* Scratch memory of the chain algorithms; no state survives between calls. */
typedef struct {
    FlexJetKinematics kin;
    RigidKinematics rigid_kin;
    double L[FLEX_MAX_DOF * FLEX_MAX_DOF];
} FlexWorkspace;

/* M, M', M'' and N, N', N'' along a motion (total time derivatives). */
typedef struct {
    double M[3][FLEX_MAX_DOF * FLEX_MAX_DOF];
    double N[3][FLEX_MAX_DOF];
} FlexDerivatives;

FlexStatus flex_model_check(const FlexModel *model);
const char *flex_status_message(FlexStatus status);

/* ---- the chain along a motion q(t) with q(0) = q, q'(0) = qd, q''(0) = qdd, q'''(0) = qddd ---- */

/* M(q), M' = sum_k dM/dq_k q'_k, M'' = d/dt M' (columns of M from the recursion on jets with unit
 * accelerations, no velocity, no gravity). */
void flex_mass_derivatives(const FlexModel *model, FlexWorkspace *ws, const double *q, const double *qd,
                           const double *qdd, double M[3][FLEX_MAX_DOF * FLEX_MAX_DOF]);
/* N = C(q, q') q' + g(q) and N', N'' (the recursion on jets with zero link acceleration, with gravity). */
void flex_bias_derivatives(const FlexModel *model, FlexWorkspace *ws, const double *q, const double *qd,
                           const double *qdd, const double *qddd, double N[3][FLEX_MAX_DOF]);
/* Both of the above; for one revolute joint the closed form (flex1_closed.h), which the two above, always the
 * jets, serve as reference for. */
void flex_derivatives(const FlexModel *model, FlexWorkspace *ws, const double *q, const double *qd,
                      const double *qdd, const double *qddd, FlexDerivatives *out);

/* ---- reduced model (1)-(3); plant state x = [q, q', theta, theta'], 4n entries ---- */

/* (1)-(2): dx under motor torque tau. */
FlexStatus flex_plant_derivatives(const FlexModel *model, FlexWorkspace *ws, const double *x, const double *tau,
                                  double *dx);
/* Kinetic + spring + gravity energy (conserved with tau = 0, B = 0). */
double flex_energy(const FlexModel *model, const double *x);
/* Motor torque that holds the link at rest at q: K (theta - q) = g(q). */
void flex_holding_torque(const FlexModel *model, const double *q, double *tau);
/* Rotor position theta = q + K^-1 g(q) at which the springs hold the links at rest at q. */
void flex_rest_rotor_position(const FlexModel *model, const double *q, double *theta);

/* ---- feedback linearization (9)-(12) ---- */

typedef struct {
    double qdd[FLEX_MAX_DOF];                 /* (11) */
    double qddd[FLEX_MAX_DOF];                /* (12) */
    double alpha[FLEX_MAX_DOF];               /* (10) */
    double M[FLEX_MAX_DOF * FLEX_MAX_DOF];    /* M(q) */
} FlexFeedback;

/* q'', q''' by (11)-(12) and alpha by (10) at link position q, link velocity qd, and spring deflections
 * spring = q - theta, spring_rate = q' - theta' (the master passes its true state; the slave (17)-(18) passes
 * q_s, q^d, q^ - theta^, q^d - theta^d). */
FlexStatus flex_feedback_terms(const FlexModel *model, FlexWorkspace *ws, const double *q, const double *qd,
                               const double *spring, const double *spring_rate, FlexFeedback *out);
/* (9): tau = K (theta - q) + B theta' + J K^-1 [M v + alpha], with theta - q = -spring. */
void flex_linearizing_torque(const FlexModel *model, const FlexFeedback *fb, const double *spring,
                             const double *thetad, const double *v, double *tau);

/* ---- master: trajectory q_d,j(t) = offset_j + amplitude_j sin(omega_j t) + a2_j sin(2 omega_j t)
 *      + a3_j sin(3 omega_j t) (hand-written masters: a2 = a3 = 0), tracking law (15) ---- */

typedef struct { double offset, amplitude, omega, a2, a3; } FlexTrajectory;

/* d[k] = k-th time derivative of q_d at t, k = 0..4 (analytic, per harmonic). */
void flex_trajectory(const FlexTrajectory *traj, double t, double d[5]);

typedef struct {
    FlexModel plant;
    double k[FLEX_MAX_DOF][4];            /* k0m..k3m of (15), per joint */
    FlexTrajectory traj[FLEX_MAX_DOF];
} FlexMaster;

/* (15) then (9): the master's torque from its true state x at time t. */
FlexStatus flex_master_torque(const FlexMaster *master, FlexWorkspace *ws, double t, const double *x, double *tau);
/* (1)-(2) of the master under (9), (15), with tau_ext added to the motor torque: one evaluation of (10)-(12). */
FlexStatus flex_master_derivatives(const FlexMaster *master, FlexWorkspace *ws, double t, const double *x,
                                   const double *tau_ext, double *dx);

/* ---- slave controller: observers (21), (23)-(24), control (17)-(20) ----
 * Observer state z, 8n entries in blocks of n: e^, w1, w2, w3 (21), q^, q^d, theta^, theta^d (23)-(24). */
enum {
    FLEX_Z_E_HAT = 0, FLEX_Z_W1, FLEX_Z_W2, FLEX_Z_W3,
    FLEX_Z_Q_HAT, FLEX_Z_QD_HAT, FLEX_Z_THETA_HAT, FLEX_Z_THETAD_HAT,
    FLEX_Z_BLOCKS
};

typedef struct {
    double k[4];       /* k0..k3 of (20) */
    double gamma[4];   /* gamma1..gamma4 of (21) */
    double mu[4];      /* mu1..mu4 of (23)-(24) */
} FlexSlaveGains;

typedef struct {
    FlexModel model;                      /* the controller's own model of the slave (may differ from the plant) */
    FlexSlaveGains gain[FLEX_MAX_DOF];    /* per joint (Assumption 4: the same for every joint by default) */
    double tau_max[FLEX_MAX_DOF];         /* actuator limit |tau_j| <= tau_max_j (0: none), flex_clamp_torque */
} FlexSlaveController;

/* Clamps tau to the controller's actuator limit (joints with tau_max_j = 0 are left alone). */
void flex_clamp_torque(const FlexSlaveController *c, double *tau);

/* (20) with (21)'s estimates of e', e'', e''' (q_m'''' unknown): the outer-loop input v. */
void flex_slave_outer_input(const FlexSlaveController *c, const double *z, const double *q_m, const double *q_s,
                            double *v);
/* (17)-(18): the slave torque from the observer state and the measured positions. */
FlexStatus flex_slave_torque(const FlexSlaveController *c, FlexWorkspace *ws, const double *z, const double *q_m,
                             const double *q_s, double *tau);
/* (21), (23)-(24): observer derivatives with the torque tau seen by the rotor observer. */
FlexStatus flex_slave_observer_derivatives(const FlexSlaveController *c, FlexWorkspace *ws, const double *z,
                                           const double *q_m, const double *q_s, const double *tau, double *dz);
/* What the observers see between two samples (flags of flex_slave_step; 0 = the continuous-time design). */
enum {
    FLEX_HOLD_TORQUE = 1,         /* the rotor observer (24) sees tau_held, not tau_s recomputed at each stage */
    FLEX_HOLD_MEASUREMENTS = 2    /* q_m, q_s held over the step, not extrapolated from the sample */
};
/* Integrates the observers over one sampling period h from the samples q_m, q_s taken at its start. The rotor
 * observer (24) sees the torque actually commanded: tau_held, or (17) recomputed at each stage and clamped by
 * flex_clamp_torque. Without
 * FLEX_HOLD_MEASUREMENTS, a stage at time s into the period sees q_s + s q^d and e + s w1 (the observers' own
 * estimates of q_s' (23) and e' (21)) instead of the samples: M(q_s), N(q_s, q^d) of (17)-(18), (23) and the
 * output errors e~, q~ then follow the motion inside the period, as in the continuous-time design. */
FlexStatus flex_slave_step(const FlexSlaveController *c, FlexWorkspace *ws, double *z, const double *q_m,
                           const double *q_s, const double *tau_held, unsigned hold, double h, int substeps,
                           Rk4Workspace *w);

/* ---- tuning (§7) ---- */
/* Coefficients of lambda(s) of (39), highest power first: c[0] s^8 + ... + c[8]. */
void flex_lambda_coefficients(const FlexSlaveGains *g, double coeff[9]);
/* Routh-Hurwitz test of a real polynomial (coeff[0] > 0 expected), degree <= 8: 1 if all roots have Re < 0. */
int polynomial_is_hurwitz(const double *coeff, int degree);

/* ---- robots (spec robots.md) ---- */

/* flex1 (§8): one link about z in the vertical x-y plane, mass m with its centre at l/2, inertia M about the
 * joint (I_zz = M - m l^2/4 about the centre), gravity g0 along +x so that N = 1/2 m g0 l sin q. */
typedef struct { double M, K, B, m, l, J, g0; } Flex1Params;
FlexStatus flex_model_flex1(const Flex1Params *p, FlexModel *model);
#endif
