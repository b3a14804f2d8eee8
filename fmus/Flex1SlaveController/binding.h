/* Private state of Flex1SlaveController. */
#ifndef BINDING_H
#define BINDING_H
#include "flex/flexible_joint.h"
typedef struct {
    double z[FLEX_NZ];        /* e_hat, w1, w2, w3, q_hat, qd_hat, theta_hat, thetad_hat */
    double tau_last_valid;    /* torque at the last communication point with valid measurements */
    double fault_elapsed;     /* time spent in the safe behaviour */
} ModelInternal;
#endif
