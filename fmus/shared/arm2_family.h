/* Arm2 family adapter: the robot parameters of an Arm2 variable table -> RigidModel (robots.md arm2).
 * Plants add the friction (14) parameters of their tables (shared/rigid_plant_role.h). */
#ifndef ARM2_FAMILY_H
#define ARM2_FAMILY_H
#include <string.h>
#include "rigid/chain_code.h"
#include "rigid/robots.h"
#include "rigid/sampled.h"
#include "sensors/encoder.h"

#define N 2

static Arm2Params arm2_params_of(const ModelData *d)
{
    Arm2Params p;
    memset(&p, 0, sizeof p);
    p.m1 = d->m1; p.m2 = d->m2; p.l1 = d->l1; p.lc1 = d->lc1; p.lc2 = d->lc2; p.I1 = d->I1; p.I2 = d->I2;
    p.g0 = d->g0;
    return p;
}

/* Built at each call into the state's scratch (the roles read the model through a pointer, chain_family.h). */
static RigidStatus model_of(ModelData *d, const RigidModel **model)
{
    Arm2Params p = arm2_params_of(d);
    RigidModel *m = &d->internal.chain_code.model;
    RigidStatus s = rigid_model_arm2(&p, m);
    rigid_chain_code_attach(m);   /* the generated code when the parameters are the defaults */
    *model = m;
    return s;
}

#endif
