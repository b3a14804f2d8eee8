/* Generic-chain family adapter (robots from a URDF, `orchestrator robot build`): the chain parameters of a
 * generated variable table (shared/chain_links.h) -> RigidModel, so generated and hand-written robots differ only
 * in data. Plants add the friction (14) parameters of their tables (shared/rigid_plant_role.h). */
#ifndef CHAIN_FAMILY_H
#define CHAIN_FAMILY_H
#include "rigid/chain_code.h"   /* before chain_links.h: its N macro */
#include "chain_links.h"
#include "rigid/sampled.h"
#include "sensors/encoder.h"

/* The model of the parameters, checked, with the generated code when they are the defaults; built again only
 * after they change (RigidChainCodeCache). *model points into the cache (no copy): valid until the next parameter
 * set or state restore. */
static RigidStatus model_of(ModelData *d, const RigidModel **model)
{
    RigidChainCodeCache *c = &d->internal.chain_code;
    if (!c->valid) {
        int i;
        chain_links_of(d, &c->model);
        rigid_chain_code_attach(&c->model);
        c->code = -1;
        for (i = 0; c->model.code != NULL && rigid_chain_codes[i] != NULL; i++)
            if (rigid_chain_codes[i] == c->model.code) c->code = i;
        c->model.code = NULL;
        c->status = rigid_model_check(&c->model);
        c->model.code = c->code >= 0 ? rigid_chain_codes[c->code] : NULL;
        c->valid = 1;
    }
    *model = &c->model;
    return (RigidStatus)c->status;
}

#endif
