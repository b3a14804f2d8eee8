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

/* The model of an FMU's parameters with its code attachment, built once after they change (chain_family.h):
 * `code` is an index into rigid_chain_codes (-1: none); model.code is the pointer of that index, set only by the
 * build, never trusted from a state. All-zero bytes (valid = 0): rebuild at the next use, as after a parameter set
 * (MODEL_PARAMETERS_SET) or a restored FMU state (MODEL_STATE_RESTORED), which so never supplies the pointer. */
typedef struct {
    RigidModel model;   /* code: rigid_chain_codes[code], or NULL */
    int code;
    int status;         /* rigid_model_check(&model) */
    int valid;
} RigidChainCodeCache;
#endif
