/* Flex1 family adapter: the §8 link of a Flex1 variable table -> the n = 1 flexible chain (robots.md flex1). */
#ifndef FLEX1_FAMILY_H
#define FLEX1_FAMILY_H
#include "flex/flexible_chain.h"
#include "rigid/chain_code.h"

#define N 1

static FlexStatus model_of(const ModelData *d, FlexModel *model)
{
    Flex1Params p;
    p.M = d->M; p.K = d->K; p.B = d->B; p.m = d->m; p.l = d->l; p.J = d->J; p.g0 = d->g0;
    FlexStatus s = flex_model_flex1(&p, model);
    rigid_chain_code_attach(&model->links);   /* the generated code when the parameters are the defaults */
    return s;
}
#endif
