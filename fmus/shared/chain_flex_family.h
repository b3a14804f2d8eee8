/* Flexible generated family adapter (`orchestrator robot build --flexible`): the link chain of the table
 * (shared/chain_links.h) with the reduced flexible-joint model (1)-(3): per joint stiffness K, motor damping B,
 * rotor inertia J (diagonal). Used with the flex role templates (shared/flex_*_role.h). */
#ifndef CHAIN_FLEX_FAMILY_H
#define CHAIN_FLEX_FAMILY_H
#include "flex/flexible_chain.h"
#include "rigid/chain_code.h"   /* before chain_links.h: its N macro */
#include "chain_links.h"

static FlexStatus model_of(const ModelData *d, FlexModel *model)
{
    int i;
    memset(model, 0, sizeof *model);
    chain_links_of(d, &model->links);
    rigid_chain_code_attach(&model->links);   /* the generated code when the parameters are the defaults */
    for (i = 0; i < N; i++) {
        model->K[i] = d->K[i];
        model->B[i] = d->B[i];
        model->J[i] = d->J[i];
    }
    return flex_model_check(model);
}

#endif
