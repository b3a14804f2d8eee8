/* Private state of the rigid slave-controller FMUs (binding.h of each includes it). */
#ifndef RIGID_CONTROLLER_STATE_H
#define RIGID_CONTROLLER_STATE_H
#include "rigid/slave_controller.h"
#include "torque_guard_state.h"
#include "rigid/chain_code.h"
typedef struct {
    double z[4 * RIGID_MAX_DOF];          /* e_hat, ed_hat, qs_hat, qsd_hat */
    double tau_last_valid[RIGID_MAX_DOF]; /* torque at the last communication point with valid measurements */
    double tau_deficit[RIGID_MAX_DOF];    /* commanded - demanded torque at the limit (sampled.h) */
    double fault_elapsed;                 /* time spent in the safe behaviour */
    TorqueGuard guard;                    /* actuator limit and stuck-measurement monitor (torque_guard.h) */
    int status;                           /* RigidStatus of the last evaluation */
    struct {                              /* rigid_slave_frame of the last q_s: update_outputs and doStep */
        int valid;                        /* 0 (all-zero state): none; a parameter set drops it */
        double q_s[RIGID_MAX_DOF];
        RigidSlaveFrame frame;
        int status;
        int c_valid;                      /* c_ed below is C_s(q_s, q^sd) e^d at this frame and z = c_z (the */
        double c_z[4 * RIGID_MAX_DOF];    /* outputs' evaluation), for the step's first observer evaluation */
        double c_ed[RIGID_MAX_DOF];
    } frame;
    RigidChainCodeCache chain_code;               /* chain_family.h: the model of the parameters */
} ModelInternal;
/* A serialized state carries no code address (the model's pointer into rigid_chain_codes; restored states drop
 * it and rebuild from the index anyway). */
#define MODEL_STATE_SERIALIZED(internal) ((internal)->chain_code.model.code = NULL)
/* A restored FMU state recomputes the frame and the code attachment (src_c/fmi/instance.c): a state written
 * elsewhere cannot supply them. */
#define MODEL_STATE_RESTORED(internal) \
    do { memset(&(internal)->frame, 0, sizeof (internal)->frame); \
         memset(&(internal)->chain_code, 0, sizeof (internal)->chain_code); } while (0)
/* The outputs of a step wait for their next use (src_c/fmi/instance.c): doStep checks the observer state. */
#define MODEL_DEFERRED_OUTPUTS 1
/* A stored parameter rebuilds the model (chain_family.h) and the frame. */
#define MODEL_PARAMETERS_SET(internal) ((internal)->chain_code.valid = (internal)->frame.valid = 0)
#endif
