/* Private state of the rigid plant and master FMUs (binding.h of each includes it). */
#ifndef RIGID_PLANT_STATE_H
#define RIGID_PLANT_STATE_H
#include "rigid/pid.h"
#include "rigid/chain_code.h"
typedef struct {
    double q[RIGID_MAX_DOF], qd[RIGID_MAX_DOF];   /* plant state */
    PidState pid;                                 /* master only: integral of the tracking error */
    double tau_servo[RIGID_MAX_DOF];              /* master only: PID torque held since the last servo tick */
    struct {                                      /* master only: q_d, q_d', q_d'' at time t (rigid_master_role.h) */
        int valid;                                /* 0 (all-zero state): none; a parameter set drops it */
        double t, q[RIGID_MAX_DOF], qd[RIGID_MAX_DOF], qdd[RIGID_MAX_DOF];
    } desired;
    RigidChainCodeCache chain_code;               /* chain_family.h: the model of the parameters */
} ModelInternal;
/* A serialized state carries no code address (the model's pointer into rigid_chain_codes; restored states drop
 * it and rebuild from the index anyway). */
#define MODEL_STATE_SERIALIZED(internal) ((internal)->chain_code.model.code = NULL)
/* A restored FMU state recomputes the code attachment and the desired motion (src_c/fmi/instance.c). */
#define MODEL_STATE_RESTORED(internal) \
    do { memset(&(internal)->chain_code, 0, sizeof (internal)->chain_code); \
         memset(&(internal)->desired, 0, sizeof (internal)->desired); } while (0)
/* A stored parameter rebuilds the model (chain_family.h) and the desired motion. */
#define MODEL_PARAMETERS_SET(internal) ((internal)->chain_code.valid = (internal)->desired.valid = 0)
#endif
