/* Generic-chain family adapter (robots from a URDF, `orchestrator robot build`): the chain parameters of a
 * generated variable table (shared/chain_links.h) -> RigidModel, so generated and hand-written robots differ only
 * in data. Plants add the friction (14) parameters of their tables (shared/rigid_plant_role.h). */
#ifndef CHAIN_FAMILY_H
#define CHAIN_FAMILY_H
#include "rigid/chain_code.h"   /* before chain_links.h: its N macro */
#include "chain_links.h"
#include "rigid/sampled.h"
#include "sensors/encoder.h"

static RigidStatus model_of(ModelData *d, RigidModel *model)
{
    chain_links_of(d, model);
    /* the generated code when the parameters are the defaults; searched again only when they change */
    rigid_chain_code_attach_cached(model, &d->internal.chain_code);
    return rigid_model_check(model);
}

#endif
