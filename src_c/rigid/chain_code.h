/* Straight-line code of one robot's chain, generated at build time (orchestrator/robot/codegen.py) from the
 * numbers of its RigidModel: the same functions as serial_chain.h, same results to rounding. A model uses it
 * when model->code points here; rigid_chain_code_attach (in the generated file) sets that pointer for a model
 * equal in every number to one it was generated for, and clears it otherwise. */
#ifndef RIGID_CHAIN_CODE_H
#define RIGID_CHAIN_CODE_H
#include "flex/flexible_chain.h"
#include "rigid/serial_chain.h"
#include <string.h>

typedef struct RigidChainCode {
    const RigidModel *model;                                             /* the model it was generated for */
    void (*kinematics)(const double *q, RigidKinematics *kin);           /* R, p, Rw, pw and q */
    /* the rest over the poses of kinematics (one pass per configuration, as the generic *_k functions) */
    void (*rnea)(const RigidKinematics *kin, const double *qd, const double *qdd, double *tau);    /* gravity */
    void (*rnea0)(const RigidKinematics *kin, const double *qd, const double *qdd, double *tau);   /* without */
    void (*nle)(const RigidKinematics *kin, const double *qd, double *tau);     /* C(q, q') q' + g(q) */
    void (*bias)(const RigidKinematics *kin, const double *qd, double *tau);    /* C(q, q') q' */
    void (*gravity)(const RigidKinematics *kin, double *tau);                   /* g(q) */
    void (*coriolis)(const RigidKinematics *kin, const double *x, const double *y, double *out);   /* C(q,x)y */
    void (*mass_matrix)(const RigidKinematics *kin, double *M);   /* n x n row-major, rotor inertias in; from
                                                                   * the Jacobians, as the generic */
    void (*crba)(const RigidKinematics *kin, double *M);          /* the same M by composite bodies */
    RigidStatus (*aba)(const RigidKinematics *kin, const double *qd, const double *tau, double *qdd);
                                                                  /* articulated bodies; RIGID_ERR_NOT_SPD */
    void (*jet_kinematics)(const Jet *q, FlexJetKinematics *kin);       /* poses along a motion (jets) */
    void (*jet_rnea)(const FlexJetKinematics *kin, const Jet *qd, const Jet *qdd, Jet *tau);   /* with gravity */
    void (*local_kinematics)(const double *q, RigidKinematics *kin);   /* q, R, p only (Rw, pw not written): set
                                                                        * only beside a mass_matrix by composite
                                                                        * bodies, for rigid_forward_dynamics */
} RigidChainCode;

/* Defined by the generated file; NULL-terminated list of its robots. */
extern const RigidChainCode *const rigid_chain_codes[];
/* model->code = the generated code of a model equal to *model, or NULL. */
void rigid_chain_code_attach(RigidModel *model);

/* The attachment of the last model seen, so a per-step rebuild of an unchanged model skips the number-by-number
 * search: `code` is an index into rigid_chain_codes (-1: none), not a pointer, so a serialized FMU state stays
 * valid in another process. All-zero bytes (n = 0) match no model. */
typedef struct {
    RigidModel model;   /* byte copy, code NULL */
    int code;
} RigidChainCodeCache;

/* rigid_chain_code_attach, reusing the cache when *model is byte for byte the cached one (model->code NULL and
 * its padding zeroed, as chain_links_of leaves it). */
static inline void rigid_chain_code_attach_cached(RigidModel *model, RigidChainCodeCache *cache)
{
    int i;
    model->code = NULL;
    if (memcmp(model, &cache->model, sizeof *model) == 0) {
        if (cache->code == -1) return;
        for (i = 0; rigid_chain_codes[i] != NULL; i++)
            if (i == cache->code) {
                model->code = rigid_chain_codes[i];
                return;
            }
    }
    memcpy(&cache->model, model, sizeof *model);
    rigid_chain_code_attach(model);
    cache->code = -1;
    for (i = 0; model->code != NULL && rigid_chain_codes[i] != NULL; i++)
        if (rigid_chain_codes[i] == model->code) cache->code = i;
}
#endif
