/* Private state of the flexible slave-controller FMUs (binding.h of each includes it). */
#ifndef FLEX_CONTROLLER_STATE_H
#define FLEX_CONTROLLER_STATE_H
#include "flex/flexible_chain.h"
#include "torque_guard_state.h"
typedef struct {
    double z[FLEX_Z_BLOCKS * FLEX_MAX_DOF];  /* e_hat, w1, w2, w3, q_hat, qd_hat, theta_hat, thetad_hat (blocks of n) */
    double tau_last_valid[FLEX_MAX_DOF];     /* torque at the last communication point with valid measurements */
    double fault_elapsed;                    /* time spent in the safe behaviour */
    TorqueGuard guard;                       /* actuator limit and stuck-measurement monitor (torque_guard.h) */
    int status;                              /* FlexStatus of the last evaluation */
} ModelInternal;
#endif
