/* Private state of the rigid plant and master FMUs (binding.h of each includes it). */
#ifndef RIGID_PLANT_STATE_H
#define RIGID_PLANT_STATE_H
#include "rigid/pid.h"
#include "rigid/chain_code.h"
typedef struct {
    double q[RIGID_MAX_DOF], qd[RIGID_MAX_DOF];   /* plant state */
    PidState pid;                                 /* master only: integral of the tracking error */
    double tau_servo[RIGID_MAX_DOF];              /* master only: PID torque held since the last servo tick */
    RigidChainCodeCache chain_code;               /* chain_family.h: the model of the parameters */
} ModelInternal;
/* A restored FMU state recomputes the code attachment (src_c/fmi/instance.c). */
#define MODEL_STATE_RESTORED(internal) \
    do { memset(&(internal)->chain_code, 0, sizeof (internal)->chain_code); } while (0)
/* A stored parameter rebuilds the model (chain_family.h). */
#define MODEL_PARAMETERS_SET(internal) ((internal)->chain_code.valid = 0)
#endif
