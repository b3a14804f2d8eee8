/* Closed form of the one-joint flexible chain (issue 24 item 2; seed flexible_joint_synchronization §8): one
 * revolute link has a constant inertia M and no Coriolis term, so N(q, q') = g(q) = A sin q + B cos q and, along
 * a motion, M' = M'' = 0, N' = g'(q) q', N'' = g''(q) q'^2 + g'(q) q'' with g'' = -g. This replaces the Taylor jets
 * of flexible_chain.c for n = 1 (selected there by flex1_closed_applies). Pure, header-only (static functions).
 *
 * Coefficients from the joint's data (serial_chain.h conventions: frame 1 = rot * Rot(axis, q), centre of mass c in
 * frame 1, U = -m gravity . (origin + rot Rot(axis, q) c)): with c_par = (axis . c) axis, c_perp = c - c_par,
 * Rot(axis, q) c = c_par + cos q c_perp + sin q (axis x c), so
 *   g(q) = dU/dq = m gravity . rot c_perp sin q - m gravity . rot (axis x c) cos q,
 *   M = axis' I axis + m |axis x c|^2 + rotor_inertia   (I about the centre of mass, frame-1 axes).
 * For flex1 (axis z, c = (l/2, 0, 0), gravity (g0, 0, 0)): M = p.M, g = 1/2 m g0 l sin q (robots.md). */
#ifndef FLEX_FLEX1_CLOSED_H
#define FLEX_FLEX1_CLOSED_H
#include <math.h>
#include "rigid/serial_chain.h"

typedef struct { double M, A, B; } Flex1Closed;   /* M, and g(q) = A sin q + B cos q */

/* 1 when the closed form holds: one revolute joint. */
static int flex1_closed_applies(const RigidModel *links)
{
    return links->n == 1 && links->joint[0].type == RIGID_REVOLUTE;
}

static Flex1Closed flex1_closed_of(const RigidModel *links)
{
    const RigidJoint *j = &links->joint[0];
    const double *u = j->axis, *c = j->com, *R = j->rot, *gr = links->gravity;
    double along = u[0] * c[0] + u[1] * c[1] + u[2] * c[2], perp[3], uxc[3], Iu[3], gR[3];
    Flex1Closed f;
    int k;
    uxc[0] = u[1] * c[2] - u[2] * c[1];
    uxc[1] = u[2] * c[0] - u[0] * c[2];
    uxc[2] = u[0] * c[1] - u[1] * c[0];
    for (k = 0; k < 3; k++) {
        perp[k] = c[k] - along * u[k];
        Iu[k] = j->inertia[3 * k] * u[0] + j->inertia[3 * k + 1] * u[1] + j->inertia[3 * k + 2] * u[2];
        gR[k] = gr[0] * R[k] + gr[1] * R[3 + k] + gr[2] * R[6 + k];   /* rot' gravity: gravity in frame 1's parent */
    }
    f.M = u[0] * Iu[0] + u[1] * Iu[1] + u[2] * Iu[2] +
          j->mass * (uxc[0] * uxc[0] + uxc[1] * uxc[1] + uxc[2] * uxc[2]) + j->rotor_inertia;
    f.A = j->mass * (gR[0] * perp[0] + gR[1] * perp[1] + gR[2] * perp[2]);
    f.B = -j->mass * (gR[0] * uxc[0] + gR[1] * uxc[1] + gR[2] * uxc[2]);
    return f;
}

/* g(q), g'(q) = dg/dq. */
static void flex1_closed_gravity(const Flex1Closed *f, double q, double *g, double *dg)
{
    double s = sin(q), c = cos(q);
    *g = f->A * s + f->B * c;
    *dg = f->A * c - f->B * s;
}

/* M, M', M'' (= 0) and N, N', N'' along q(t) with q(0) = q, q'(0) = qd, q''(0) = qdd (flex_derivatives). */
static void flex1_closed_derivatives(const Flex1Closed *f, double q, double qd, double qdd, double M[3], double N[3])
{
    double g, dg;
    flex1_closed_gravity(f, q, &g, &dg);
    M[0] = f->M;
    M[1] = M[2] = 0.0;
    N[0] = g;
    N[1] = dg * qd;
    N[2] = -g * qd * qd + dg * qdd;
}

/* Feedback linearization (10)-(12) for n = 1 (flex_feedback_terms): K, the stiffness; spring = q - theta,
 * spring_rate = q' - theta'. q'' = -(g + K spring) / M, q''' = -(N' + K spring_rate) / M,
 * alpha = 2 M' q''' + (M'' + K) q'' + N'' = K q'' + N''. */
static void flex1_closed_feedback(const Flex1Closed *f, double K, double q, double qd, double spring,
                                  double spring_rate, double *qdd, double *qddd, double *alpha)
{
    double g, dg;
    flex1_closed_gravity(f, q, &g, &dg);
    *qdd = -(g + K * spring) / f->M;
    *qddd = -(dg * qd + K * spring_rate) / f->M;
    *alpha = K * *qdd - g * qd * qd + dg * *qdd;
}

/* Link acceleration of (1) for n = 1 under the link torque tau: q'' = (tau - g(q)) / M. */
static double flex1_closed_accel(const Flex1Closed *f, double q, double tau)
{
    double g, dg;
    flex1_closed_gravity(f, q, &g, &dg);
    return (tau - g) / f->M;
}
#endif
