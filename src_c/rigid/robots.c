#include "rigid/robots.h"
#include "sensors/encoder.h"
#include <math.h>
#include <stddef.h>
#include <string.h>

static const double IDENTITY[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};

static void set_joint(RigidJoint *j, RigidJointType type, double ax, double ay, double az, double ox, double oy,
                      double oz)
{
    memset(j, 0, sizeof *j);
    j->type = type;
    j->axis[0] = ax;
    j->axis[1] = ay;
    j->axis[2] = az;
    memcpy(j->rot, IDENTITY, sizeof IDENTITY);
    j->origin[0] = ox;
    j->origin[1] = oy;
    j->origin[2] = oz;
}

static void set_diag_inertia(RigidJoint *j, double ixx, double iyy, double izz)
{
    j->inertia[0] = ixx;
    j->inertia[4] = iyy;
    j->inertia[8] = izz;
}

/* ---- arm2 (robots.md) ---- */

Arm2Params arm2_master_params_default(void)
{
    Arm2Params p;
    memset(&p, 0, sizeof p);
    p.m1 = 1.5; p.m2 = 1.0; p.l1 = 0.45; p.lc1 = 0.20; p.lc2 = 0.15; p.I1 = 0.12; p.I2 = 0.05; p.g0 = 9.81;
    return p;
}

Arm2Params arm2_slave_params_default(void)
{
    Arm2Params p;
    memset(&p, 0, sizeof p);
    p.m1 = 1.8; p.m2 = 1.1; p.l1 = 0.45; p.lc1 = 0.22; p.lc2 = 0.16; p.I1 = 0.13; p.I2 = 0.055; p.g0 = 9.81;
    return p;
}

RigidStatus rigid_model_arm2(const Arm2Params *p, RigidModel *model)
{
    if (p == NULL || model == NULL) return RIGID_ERR_ARGUMENT;
    memset(model, 0, sizeof *model);
    model->n = 2;
    /* planar links in x-y, axes z; I1, I2 about z (slender links: no other inertia enters planar motion) */
    set_joint(&model->joint[0], RIGID_REVOLUTE, 0, 0, 1, 0, 0, 0);
    model->joint[0].mass = p->m1;
    model->joint[0].com[0] = p->lc1;
    set_diag_inertia(&model->joint[0], 0, 0, p->I1);
    set_joint(&model->joint[1], RIGID_REVOLUTE, 0, 0, 1, p->l1, 0, 0);
    model->joint[1].mass = p->m2;
    model->joint[1].com[0] = p->lc2;
    set_diag_inertia(&model->joint[1], 0, 0, p->I2);
    model->gravity[1] = -p->g0;
    return rigid_model_check(model);
}

/* ---- cft4 surrogate (docs/cft4_surrogate.md) ---- */

/* l4, l5 solve  l4 sin q4 + l5 sin(q4+q5) = a01,  l4 cos q4 + l5 cos(q4+q5) = a02  for the Table 4 pose
 * (q4, q5) = (-0.9615, 2.1473) and Table 1 (a01, a02) = (-0.1343, 0.2766); delta1 = a04 - q1(0) = -0.265 + 0.095,
 * delta2 = a03 - q2(0) = 2.4 + 0.4 (docs/cft4_surrogate.md, computed by docs/cft4_surrogate.py). */
#define CFT4_L4 0.36593466370197690
#define CFT4_L5 0.17887903922856480
#define CFT4_DELTA1 (-0.17)
#define CFT4_DELTA2 2.8

static void cft4_friction_master(RigidFriction *f)
{
    static const double Bv[4] = {350.0, 10.0, 5.0, 3.0}, Bf1[4] = {20.0, 2.0, 3.0, 2.0}, w1[4] = {100, 50, 50, 50};
    static const double Bf2[4] = {10.0, 1.0, 1.5, 1.0}, w2[4] = {10, 5, 5, 5};
    memcpy(f->Bv, Bv, sizeof Bv);
    memcpy(f->Bf1, Bf1, sizeof Bf1);
    memcpy(f->w1, w1, sizeof w1);
    memcpy(f->Bf2, Bf2, sizeof Bf2);
    memcpy(f->w2, w2, sizeof w2);
}

Cft4Params cft4_master_params_default(void)
{
    Cft4Params p;
    int i;
    memset(&p, 0, sizeof p);
    p.l4 = CFT4_L4; p.l5 = CFT4_L5; p.delta1 = CFT4_DELTA1; p.delta2 = CFT4_DELTA2; p.shoulder_height = 0.35;
    p.m1 = 6.0;
    p.m2 = 3.0; p.c2 = 0.02; p.I2 = 0.03;
    p.m4 = 2.0; p.c4 = 0.17; p.I4 = 0.022;
    p.m5 = 1.0; p.c5 = 0.08; p.I5 = 0.003;
    p.m_tool = 0.5;
    for (i = 0; i < 4; i++) p.motor_inertia[i] = 1.0e-4;
    p.gear_ratio[0] = 100.0; p.gear_ratio[1] = 30.0; p.gear_ratio[2] = 50.0; p.gear_ratio[3] = 50.0;
    p.encoder_ppr = 2000.0;
    p.g0 = 9.81;
    cft4_friction_master(&p.friction);
    return p;
}

/* The slave: same structure; inertial parameters +15 %, viscous friction +15 %, Coulomb-like terms -15 %. */
Cft4Params cft4_slave_params_default(void)
{
    Cft4Params p = cft4_master_params_default();
    const double up = 1.15, down = 0.85;
    int i;
    p.m1 *= up; p.m2 *= up; p.I2 *= up; p.m4 *= up; p.I4 *= up; p.m5 *= up; p.I5 *= up; p.m_tool *= up;
    for (i = 0; i < 4; i++) {
        p.motor_inertia[i] *= up;
        p.friction.Bv[i] *= up;
        p.friction.Bf1[i] *= down;
        p.friction.Bf2[i] *= down;
    }
    return p;
}

RigidStatus rigid_model_cft4(const Cft4Params *p, RigidModel *model)
{
    double m5t, c5t, I5t;
    int i;
    if (p == NULL || model == NULL) return RIGID_ERR_ARGUMENT;
    memset(model, 0, sizeof *model);
    model->n = 4;
    /* q1: carriage translating along base x */
    set_joint(&model->joint[0], RIGID_PRISMATIC, 1, 0, 0, 0, 0, 0);
    model->joint[0].mass = p->m1;
    /* q2: turret about the vertical axis; its frame sits at shoulder height */
    set_joint(&model->joint[1], RIGID_REVOLUTE, 0, 0, 1, 0, 0, p->shoulder_height);
    model->joint[1].mass = p->m2;
    model->joint[1].com[0] = p->c2;
    set_diag_inertia(&model->joint[1], p->I2, p->I2, p->I2);
    /* q4: shoulder about -y (q4 > 0 raises the arm), upper arm along local x (slender: no axial inertia) */
    set_joint(&model->joint[2], RIGID_REVOLUTE, 0, -1, 0, 0, 0, 0);
    model->joint[2].mass = p->m4;
    model->joint[2].com[0] = p->c4;
    set_diag_inertia(&model->joint[2], 0, p->I4, p->I4);
    /* q5: elbow at the end of the upper arm; forearm + tool point mass at its end (parallel-axis theorem) */
    set_joint(&model->joint[3], RIGID_REVOLUTE, 0, -1, 0, p->l4, 0, 0);
    m5t = p->m5 + p->m_tool;
    c5t = m5t > 0.0 ? (p->m5 * p->c5 + p->m_tool * p->l5) / m5t : 0.0;
    I5t = p->I5 + p->m5 * (p->c5 - c5t) * (p->c5 - c5t) + p->m_tool * (p->l5 - c5t) * (p->l5 - c5t);
    model->joint[3].mass = m5t;
    model->joint[3].com[0] = c5t;
    set_diag_inertia(&model->joint[3], 0, I5t, I5t);
    /* reflected actuator inertia J_motor N^2 on each joint */
    for (i = 0; i < 4; i++) model->joint[i].rotor_inertia = p->motor_inertia[i] * p->gear_ratio[i] * p->gear_ratio[i];
    model->gravity[2] = -p->g0;
    return rigid_model_check(model);
}

Cft4Kinematics cft4_kinematics(const Cft4Params *p)
{
    Cft4Kinematics k;
    k.l4 = p->l4;
    k.l5 = p->l5;
    k.delta1 = p->delta1;
    k.delta2 = p->delta2;
    k.elbow = 1;
    return k;
}

void cft4_encoder_resolution(const Cft4Params *p, double resolution[4])
{
    int i;
    for (i = 0; i < 4; i++)
        resolution[i] = p->gear_ratio[i] > 0.0 && p->encoder_ppr > 0.0
                      ? encoder_resolution_from_ppr(p->encoder_ppr, p->gear_ratio[i]) : 0.0;
}
