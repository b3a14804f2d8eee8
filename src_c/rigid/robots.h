/* The two rigid robot families of spec robots.md as RigidModels: arm2 (planar 2-link arm in a vertical plane)
 * and cft4 (surrogate of the CFT transposer robot of seed rigid_master_slave_coordination §5; every number is
 * documented in docs/cft4_surrogate.md). Flat parameter structs, builders, default parameter sets. */
#ifndef RIGID_ROBOTS_H
#define RIGID_ROBOTS_H
#include "rigid/serial_chain.h"

/* arm2: links in the x-y plane, joint axes z, gravity -y; q1 from the horizontal, q2 relative to link 1. */
typedef struct {
    double m1, m2, l1, lc1, lc2, I1, I2, g0;   /* robots.md; I1, I2 about the centres of mass */
    RigidFriction friction;                     /* (14); zero by default */
} Arm2Params;

/* cft4 joints (q1, q2, q4, q5) of the paper -> indices 0..3 (contract: 1..4).
 * q1 prismatic along the base x axis (translation of the whole robot) [m];
 * q2 revolute about the vertical z axis (rotation of the arm) [rad];
 * q4 shoulder, q5 elbow, revolute about the horizontal axis -y of the turret frame, so that the tool is at
 *   height z = l4 sin q4 + l5 sin(q4 + q5) and reach r = l4 cos q4 + l5 cos(q4 + q5) from the shoulder. */
typedef struct {
    double l4, l5;              /* link lengths [m] */
    double delta1, delta2;      /* offsets x_c4 = q1 + delta1 [m], x_c3 = q2 + delta2 [rad] */
    double shoulder_height;     /* shoulder above the carriage origin [m]; does not enter the dynamics */
    double m1;                  /* carriage: everything that translates with q1 but does not rotate [kg] */
    double m2, c2, I2;          /* turret: mass, radial COM offset [m], inertia about its vertical COM axis */
    double m4, c4, I4;          /* upper arm: mass, COM distance from the shoulder, inertia about COM (bending) */
    double m5, c5, I5;          /* forearm: mass, COM distance from the elbow, inertia about COM (bending) */
    double m_tool;              /* passive tool + payload, a point mass at the end of the forearm [kg] */
    double motor_inertia[4];    /* rotor inertia of each servomotor [kg m^2] */
    double gear_ratio[4];       /* motor shaft angle per unit joint motion: rad/m (q1) or rad/rad */
    double encoder_ppr;         /* encoder pulses per motor revolution (quadrature: 4 counts per pulse) */
    double g0;                  /* gravitational acceleration [m/s^2] */
    RigidFriction friction;     /* (14) per joint */
} Cft4Params;

/* Inverse-kinematics data of cft4 (trajectory.h). elbow = +1 selects q5 > 0, the branch of Table 4. */
typedef struct {
    double l4, l5, delta1, delta2;
    int elbow;
} Cft4Kinematics;

Arm2Params arm2_master_params_default(void);
Arm2Params arm2_slave_params_default(void);
Cft4Params cft4_master_params_default(void);
Cft4Params cft4_slave_params_default(void);

RigidStatus rigid_model_arm2(const Arm2Params *params, RigidModel *model);
RigidStatus rigid_model_cft4(const Cft4Params *params, RigidModel *model);

Cft4Kinematics cft4_kinematics(const Cft4Params *params);
/* Encoder resolution of each cft4 joint [m or rad per count] from encoder_ppr and gear_ratio. */
void cft4_encoder_resolution(const Cft4Params *params, double resolution[4]);
#endif
