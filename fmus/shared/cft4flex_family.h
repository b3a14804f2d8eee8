/* Cft4Flex family adapter: the CFT surrogate (docs/cft4_surrogate.md) with elastic belts (docs/cft4_flex.md):
 * the cft4 link chain without the reflected rotor inertias (they move to the motor side), J = J_m N^2 per joint,
 * belt stiffness K and motor damping B per joint, in joint coordinates (q1 prismatic: N/m, N s/m, kg). */
#ifndef CFT4FLEX_FAMILY_H
#define CFT4FLEX_FAMILY_H
#include <string.h>
#include "rigid/chain_code.h"
#include "flex/flexible_chain.h"
#include "rigid/robots.h"

#define N 4

static FlexStatus model_of(const ModelData *d, FlexModel *model)
{
    Cft4Params p;
    int i;
    memset(&p, 0, sizeof p);
    memset(model, 0, sizeof *model);
    p.l4 = d->l4; p.l5 = d->l5; p.shoulder_height = d->shoulder_height;
    p.m1 = d->m1; p.m2 = d->m2; p.c2 = d->c2; p.I2 = d->I2; p.m4 = d->m4; p.c4 = d->c4; p.I4 = d->I4;
    p.m5 = d->m5; p.c5 = d->c5; p.I5 = d->I5; p.m_tool = d->m_tool; p.g0 = d->g0;
    for (i = 0; i < N; i++) p.gear_ratio[i] = d->gear_ratio[i];   /* motor_inertia stays 0: links only */
    if (rigid_model_cft4(&p, &model->links) != RIGID_OK) return FLEX_ERR_LINKS;
    rigid_chain_code_attach(&model->links);   /* the generated code when the parameters are the defaults */
    for (i = 0; i < N; i++) {
        model->K[i] = d->K[i];
        model->B[i] = d->B[i];
        model->J[i] = d->motor_inertia[i] * d->gear_ratio[i] * d->gear_ratio[i];   /* reflected rotor inertia */
    }
    return FLEX_OK;
}
#endif
