/* State of the actuator limit and stuck-measurement monitor (torque_guard.h), part of ModelInternal. */
#ifndef TORQUE_GUARD_STATE_H
#define TORQUE_GUARD_STATE_H
#include "rigid/serial_chain.h"

enum { GUARD_Q_S = 0, GUARD_Q_M = 1, GUARD_SIGNALS = 2 };

typedef struct {
    double last_q[GUARD_SIGNALS][RIGID_MAX_DOF];     /* samples at the previous communication point */
    double still_time[GUARD_SIGNALS][RIGID_MAX_DOF]; /* time at the limit since the sample last changed */
    double last_t;                                   /* time of the previous communication point */
    double stuck_value;                              /* the frozen sample that raised safe mode */
    int saturated[RIGID_MAX_DOF];                    /* |tau_j| at its limit at the current outputs */
    int last_saturated[RIGID_MAX_DOF];               /* ... at the previous communication point */
    int warned[RIGID_MAX_DOF];                       /* saturation of joint j already logged */
    int have_last;                                   /* a previous communication point exists */
    int stuck;                                       /* 1: in safe mode raised by the monitor */
    int stuck_joint, stuck_signal;
    /* residual test of a still q_s (torque_guard.h, guard_window_*) */
    double quantum[RIGID_MAX_DOF];                   /* smallest nonzero change of q_s_j seen (0: none yet) */
    double last_tau[RIGID_MAX_DOF];                  /* output at the previous point, held over the interval */
    double win_p1[RIGID_MAX_DOF];                    /* int_a^m (s-a) tau ds, then divided by m - a */
    double win_q0[RIGID_MAX_DOF], win_q1[RIGID_MAX_DOF]; /* int_m^t tau ds, int_m^t (s-m) tau ds */
    double win_a, win_m;                             /* window start (first still sample) and middle sample */
    int win_open, win_mid;                           /* a window is open; its middle sample is reached */
} TorqueGuard;
#endif
