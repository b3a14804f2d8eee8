/* Rigid serial-chain dynamics for n <= RIGID_MAX_DOF joints (revolute or prismatic), plant (1) / (13) of seed
 * rigid_master_slave_coordination:  M(q) q'' + C(q, q') q' + g(q) + f(q') = tau.
 *
 * Pure functions over a const model; no allocation, no I/O. The kinematics of a configuration is computed once
 * into a caller-provided RigidKinematics and reused by the *_k functions, so a controller that needs M, C(q,x)y
 * and g at the same q pays for one kinematic pass.
 *
 * Conventions. Frame i (link i) = frame i-1 * fixed transform (rot, origin) * joint motion, where the joint
 * motion is a rotation by q_i about `axis` (revolute) or a translation by q_i along `axis` (prismatic), `axis`
 * expressed in frame i. Frame 0 is the base (world). Matrices are row-major. */
#ifndef RIGID_SERIAL_CHAIN_H
#define RIGID_SERIAL_CHAIN_H

#define RIGID_MAX_DOF 7   /* every array is sized by this at compile time (URDF robots up to 7 joints) */

typedef enum { RIGID_REVOLUTE = 0, RIGID_PRISMATIC = 1 } RigidJointType;

typedef enum {
    RIGID_OK = 0,
    RIGID_ERR_DOF = 1,        /* n < 1 or n > RIGID_MAX_DOF */
    RIGID_ERR_AXIS = 2,       /* joint axis not of unit length */
    RIGID_ERR_MASS = 3,       /* negative or non-finite mass / rotor inertia */
    RIGID_ERR_NOT_SPD = 4,    /* the mass matrix is not symmetric positive definite at this q */
    RIGID_ERR_UNREACHABLE = 5,/* inverse kinematics: target outside the workspace or at a singularity */
    RIGID_ERR_ARGUMENT = 6    /* a required pointer is NULL */
} RigidStatus;

typedef struct {
    RigidJointType type;
    double axis[3];          /* unit joint axis in frame i */
    double rot[9];           /* fixed rotation of frame i (before joint motion) in the parent frame */
    double origin[3];        /* fixed origin of frame i in the parent frame */
    double mass;             /* link mass [kg] */
    double com[3];           /* centre of mass in frame i [m] */
    double inertia[9];       /* inertia tensor about the centre of mass, frame i axes [kg m^2] */
    double rotor_inertia;    /* reflected actuator inertia J_motor * N^2, added to M[i][i] [kg m^2 or kg] */
} RigidJoint;

struct RigidChainCode;   /* straight-line code generated for one robot (rigid/chain_code.h) */

typedef struct {
    int n;
    RigidJoint joint[RIGID_MAX_DOF];
    double gravity[3];       /* gravitational acceleration in the base frame, e.g. (0, 0, -9.81) [m/s^2] */
    const struct RigidChainCode *code;   /* NULL: the generic recursions below; else the generated code of
                                          * exactly this model (rigid_chain_code_attach), same results */
} RigidModel;

/* Friction (14), per joint: f = Bv q' + Bf1 tanh(w1 q') + Bf2 tanh(w2 q')  (1 - 2/(1 + e^(2wx)) = tanh(wx)). */
typedef struct {
    double Bv[RIGID_MAX_DOF], Bf1[RIGID_MAX_DOF], Bf2[RIGID_MAX_DOF], w1[RIGID_MAX_DOF], w2[RIGID_MAX_DOF];
} RigidFriction;

/* Poses of one configuration: relative (link i in its parent) and absolute (link i in the base). */
typedef struct {
    double R[RIGID_MAX_DOF][9], p[RIGID_MAX_DOF][3];    /* frame i in frame i-1 */
    double Rw[RIGID_MAX_DOF][9], pw[RIGID_MAX_DOF][3];  /* frame i in the base */
    double q[RIGID_MAX_DOF];                            /* the configuration */
} RigidKinematics;

/* RIGID_OK or the first problem found (see RigidStatus). */
RigidStatus rigid_model_check(const RigidModel *model);
const char *rigid_status_message(RigidStatus status);

/* Rotation about a unit axis (Rodrigues), row-major; used by builders and tests. */
void rigid_axis_rotation(const double axis[3], double angle, double R[9]);

void rigid_kinematics(const RigidModel *model, const double *q, RigidKinematics *kin);

/* Recursive Newton-Euler: tau = M q'' + C(q,q') q' (+ g(q) when with_gravity). Friction not included. */
void rigid_inverse_dynamics_k(const RigidModel *model, const RigidKinematics *kin, const double *qd,
                              const double *qdd, int with_gravity, double *tau);
void rigid_inverse_dynamics(const RigidModel *model, const double *q, const double *qd, const double *qdd,
                            int with_gravity, double *tau);

/* Mass matrix (n x n row-major) from the link Jacobians, M = sum_k m_k Jv'Jv + Jw' I Jw, plus rotor diagonal. */
void rigid_mass_matrix_k(const RigidModel *model, const RigidKinematics *kin, double *M);
void rigid_mass_matrix(const RigidModel *model, const double *q, double *M);

/* Quadratic velocity term c(q, v) = C(q, v) v (RNEA with q'' = 0, no gravity). */
void rigid_bias_k(const RigidModel *model, const RigidKinematics *kin, const double *v, double *c);
void rigid_bias(const RigidModel *model, const double *q, const double *v, double *c);

/* Christoffel product C(q, x) y = 1/4 [c(q, x + y) - c(q, x - y)]  (symmetric in x and y), in one pass of the
 * RNEA as a symmetric bilinear form (cheaper than the two passes of the identity; equal to rounding). */
void rigid_coriolis_product_k(const RigidModel *model, const RigidKinematics *kin, const double *x,
                              const double *y, double *out);
void rigid_coriolis_product(const RigidModel *model, const double *q, const double *x, const double *y,
                            double *out);

/* Christoffel Coriolis matrix C(q, qd) (n x n row-major): column j = C(q, qd) e_j, so M' - 2C is skew. */
void rigid_coriolis_matrix(const RigidModel *model, const double *q, const double *qd, double *C);

/* Gravity vector g(q) = dU/dq. */
void rigid_gravity_k(const RigidModel *model, const RigidKinematics *kin, double *g);
void rigid_gravity(const RigidModel *model, const double *q, double *g);

/* Friction (14) for n joints; friction may be NULL (no friction: f = 0). */
void rigid_friction(const RigidFriction *friction, int n, const double *qd, double *f);

/* q'' = M^-1 (tau - C(q,q') q' - g(q) - f(q')); friction may be NULL. RIGID_ERR_NOT_SPD if M is not SPD. */
RigidStatus rigid_forward_dynamics(const RigidModel *model, const RigidFriction *friction, const double *q,
                                   const double *qd, const double *tau, double *qdd);

/* Kinetic + potential energy 1/2 q'M q' + U(q), U = -sum_k m_k gravity . c_k (zero at the base origin). */
double rigid_energy(const RigidModel *model, const double *q, const double *qd);

/* Small dense SPD solve (n <= RIGID_MAX_DOF): Cholesky factor L (row-major, lower) of M, then x = M^-1 b. */
RigidStatus rigid_cholesky(int n, const double *M, double *L);
void rigid_cholesky_solve(int n, const double *L, const double *b, double *x);
/* rigid_cholesky_solve of two right-hand sides in one sweep over L (the same results) */
void rigid_cholesky_solve2(int n, const double *L, const double *b1, const double *b2, double *x1, double *x2);
#endif
