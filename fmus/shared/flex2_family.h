/* Flex2 family adapter: the two-link flexible-joint arm of robots.md flex2 = the arm2 link chain (same M, C, g)
 * with a flexible joint K, B, J (diagonal) at each joint. */
#ifndef FLEX2_FAMILY_H
#define FLEX2_FAMILY_H
#include <string.h>
#include "rigid/chain_code.h"
#include "flex/flexible_chain.h"
#include "rigid/robots.h"

#define N 2

static FlexStatus model_of(const ModelData *d, FlexModel *model)
{
    Arm2Params p;
    int i;
    memset(&p, 0, sizeof p);
    memset(model, 0, sizeof *model);
    p.m1 = d->m1; p.m2 = d->m2; p.l1 = d->l1; p.lc1 = d->lc1; p.lc2 = d->lc2; p.I1 = d->I1; p.I2 = d->I2;
    p.g0 = d->g0;
    if (rigid_model_arm2(&p, &model->links) != RIGID_OK) return FLEX_ERR_LINKS;
    rigid_chain_code_attach(&model->links);   /* the generated code when the parameters are the defaults */
    for (i = 0; i < N; i++) {
        model->K[i] = d->K[i];
        model->B[i] = d->B[i];
        model->J[i] = d->J[i];
    }
    return FLEX_OK;
}
#endif
