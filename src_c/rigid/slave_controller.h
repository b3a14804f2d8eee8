/* Slave coordination controller of seed rigid_master_slave_coordination, generic over the controller's own
 * RigidModel of the slave (M_s, C_s, g_s; may differ from the plant), reading of spec equations.md §R:
 *
 *   e = q_s - q_m (measured), e~ = e - e^, e~q = q_s - q^s
 *   e^'   = e^d + Lp1 e~                                                   (4)
 *   e^d'  = -M_s^-1(q_s) [C_s(q_s, q^sd) e^d + Kd e^d + Kp e^] + Lp2 e~
 *   q^s'  = q^sd + Lp1 e~q                                                 (6)
 *   q^sd' = -M_s^-1(q_s) [C_s(q_s, q^sd) e^d + Kd e^d + Kp e ] + Lp2 e~q
 *   q^md  = q^sd - e^d,   q^mdd = -(M_s^-1 Kp + Lp2) e~ + Lp2 e~q          (8)
 *   tau_s = M_s q^mdd + C_s(q_s, q^sd) q^md + g_s(q_s) - Kd e^d - Kp e     (2)
 *
 * with Lambda1 = Lp1, Lambda2 = Lp2 (Assumption 1); all gains diagonal. No friction compensation.
 * Observer state z (4n): z[0..n) = e^, z[n..2n) = e^d, z[2n..3n) = q^s, z[3n..4n) = q^sd. */
#ifndef RIGID_SLAVE_CONTROLLER_H
#define RIGID_SLAVE_CONTROLLER_H
#include "rigid/serial_chain.h"

#define RIGID_SLAVE_NZ(n) (4 * (n))

typedef struct {
    double Kp[RIGID_MAX_DOF], Kd[RIGID_MAX_DOF], Lp1[RIGID_MAX_DOF], Lp2[RIGID_MAX_DOF];
} RigidSlaveGains;

/* Everything the controller computes at one (z, q_m, q_s), from one kinematic pass. */
typedef struct {
    double dz[4 * RIGID_MAX_DOF];       /* observer derivatives (4), (6) */
    double qmd[RIGID_MAX_DOF];          /* estimate of q_m' (8) */
    double qmdd[RIGID_MAX_DOF];         /* estimate of q_m'' (8), closed form */
    double tau[RIGID_MAX_DOF];          /* control (2) */
    double c_ed[RIGID_MAX_DOF];         /* C_s(q_s, q^sd) e^d, shared by (4), (6) and (2) */
} RigidSlaveOutput;

/* What the controller needs of its model at one q_s: the kinematics, M_s(q_s) and its Cholesky factor. q_s is
 * held over a sampling period, so one frame serves every observer evaluation of the step (the same numbers as
 * computing them in each evaluation). */
typedef struct {
    RigidKinematics kin;
    double M[RIGID_MAX_DOF * RIGID_MAX_DOF], L[RIGID_MAX_DOF * RIGID_MAX_DOF];
} RigidSlaveFrame;

/* RIGID_OK, or RIGID_ERR_NOT_SPD when M_s(q_s) is not positive definite (outputs then unspecified). */
RigidStatus rigid_slave_frame(const RigidModel *model, const double *q_s, RigidSlaveFrame *frame);

RigidStatus rigid_slave_observer_derivatives(const RigidModel *model, const RigidSlaveGains *gains, const double *z,
                                             const double *q_m, const double *q_s, double *dz);
RigidStatus rigid_slave_estimates(const RigidModel *model, const RigidSlaveGains *gains, const double *z,
                                  const double *q_m, const double *q_s, double *qmd, double *qmdd);
RigidStatus rigid_slave_torque(const RigidModel *model, const RigidSlaveGains *gains, const double *z,
                               const double *q_m, const double *q_s, double *tau);
/* All of the above at once (one kinematic pass, one Cholesky factorization, three RNEA passes). */
RigidStatus rigid_slave_evaluate(const RigidModel *model, const RigidSlaveGains *gains, const double *z,
                                 const double *q_m, const double *q_s, RigidSlaveOutput *out);
/* rigid_slave_evaluate over a frame of rigid_slave_frame(model, q_s). */
RigidStatus rigid_slave_evaluate_f(const RigidModel *model, const RigidSlaveFrame *frame, const RigidSlaveGains *gains,
                                   const double *z, const double *q_m, const double *q_s, RigidSlaveOutput *out);
/* The outputs alone over a frame: out->qmd, qmdd (8) and tau (2) as rigid_slave_evaluate_f gives them, out->dz not
 * written (no observer solve). */
RigidStatus rigid_slave_outputs_f(const RigidModel *model, const RigidSlaveFrame *frame, const RigidSlaveGains *gains,
                                  const double *z, const double *q_m, const double *q_s, RigidSlaveOutput *out);
/* rigid_slave_observer_derivatives over a frame of rigid_slave_frame(model, q_s): no kinematics, M_s or
 * factorization computed. */
RigidStatus rigid_slave_observer_derivatives_f(const RigidModel *model, const RigidSlaveFrame *frame,
                                               const RigidSlaveGains *gains, const double *z, const double *q_m,
                                               const double *q_s, double *dz);
/* The same with c_ed = C_s(q_s, q^sd) e^d at this z and frame already known (out->c_ed of an evaluation at them):
 * the same numbers without the Coriolis pass. */
RigidStatus rigid_slave_observer_derivatives_fc(const RigidModel *model, const RigidSlaveFrame *frame,
                                                const RigidSlaveGains *gains, const double *z, const double *q_m,
                                                const double *q_s, const double *c_ed, double *dz);
#endif
