/* Cft4 family adapter: the robot parameters of a Cft4 variable table -> RigidModel of the CFT surrogate
 * (docs/cft4_surrogate.md).
 * Plants add the friction (14) parameters of their tables (shared/rigid_plant_role.h). */
#ifndef CFT4_FAMILY_H
#define CFT4_FAMILY_H
#include <string.h>
#include "rigid/chain_code.h"
#include "rigid/robots.h"
#include "rigid/sampled.h"
#include "sensors/encoder.h"

#define N 4

static Cft4Params cft4_params_of(const ModelData *d)
{
    Cft4Params p;
    int i;
    memset(&p, 0, sizeof p);
    p.l4 = d->l4; p.l5 = d->l5; p.shoulder_height = d->shoulder_height;
    p.m1 = d->m1; p.m2 = d->m2; p.c2 = d->c2; p.I2 = d->I2; p.m4 = d->m4; p.c4 = d->c4; p.I4 = d->I4;
    p.m5 = d->m5; p.c5 = d->c5; p.I5 = d->I5; p.m_tool = d->m_tool; p.g0 = d->g0;
    for (i = 0; i < N; i++) {
        p.motor_inertia[i] = d->motor_inertia[i];
        p.gear_ratio[i] = d->gear_ratio[i];
    }
    return p;
}

/* Built at each call into the state's scratch (the roles read the model through a pointer, chain_family.h). */
static RigidStatus model_of(ModelData *d, const RigidModel **model)
{
    Cft4Params p = cft4_params_of(d);
    RigidModel *m = &d->internal.chain_code.model;
    RigidStatus s = rigid_model_cft4(&p, m);
    rigid_chain_code_attach(m);   /* the generated code when the parameters are the defaults */
    *model = m;
    return s;
}

#endif
