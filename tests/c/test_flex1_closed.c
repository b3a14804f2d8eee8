/* The n = 1 closed form (src_c/flex/flex1_closed.h) against the generic Taylor jets of the chain
 * (flex_mass_derivatives, flex_bias_derivatives: the Newton-Euler recursion on jets, not dispatched to the closed
 * form): M, M', M'' and N, N', N'' at 100 random states, and the feedback terms (10)-(12) written from the jets,
 * to 1e-12 relative; for the flex1 link of §8 (robots.md: M constant, N = 1/2 m g0 l sin q) and for random
 * one-joint chains (any axis, fixed rotation, centre of mass, inertia tensor, rotor inertia, gravity). */
#include "flex/flexible_chain.h"
#include "flex/flex1_closed.h"
#include "unit.h"
#include <stdlib.h>
#include <string.h>

static double uniform(double lo, double hi)
{
    return lo + (hi - lo) * ((double)rand() / (double)RAND_MAX);
}

/* |a - b| <= 1e-12 scale, scale = the size of the terms that make b */
#define CHECK_REL(a, b, scale) CHECK_CLOSE(a, b, 1e-12 * (scale))

static void random_joint(FlexModel *m)
{
    RigidJoint *j = &m->links.joint[0];
    double axis[3], norm, angle, A[9];
    int k;
    memset(m, 0, sizeof *m);
    m->links.n = 1;
    j->type = RIGID_REVOLUTE;
    for (k = 0; k < 3; k++) axis[k] = uniform(-1.0, 1.0);
    norm = sqrt(axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]);
    for (k = 0; k < 3; k++) j->axis[k] = axis[k] / norm;
    for (k = 0; k < 3; k++) axis[k] = uniform(-1.0, 1.0);
    norm = sqrt(axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]);
    for (k = 0; k < 3; k++) axis[k] /= norm;
    angle = uniform(-3.0, 3.0);
    rigid_axis_rotation(axis, angle, j->rot);
    for (k = 0; k < 3; k++) {
        j->origin[k] = uniform(-0.5, 0.5);
        j->com[k] = uniform(-0.5, 0.5);
        m->links.gravity[k] = uniform(-10.0, 10.0);
    }
    j->mass = uniform(0.1, 5.0);
    for (k = 0; k < 9; k++) A[k] = uniform(-0.3, 0.3);
    /* inertia = A A' + 0.01 I: symmetric positive definite */
    {
        int r, c, i;
        for (r = 0; r < 3; r++)
            for (c = 0; c < 3; c++) {
                double s = r == c ? 0.01 : 0.0;
                for (i = 0; i < 3; i++) s += A[3 * r + i] * A[3 * c + i];
                j->inertia[3 * r + c] = s;
            }
    }
    j->rotor_inertia = uniform(0.0, 0.1);
    m->K[0] = uniform(10.0, 200.0);
    m->B[0] = uniform(0.0, 5.0);
    m->J[0] = uniform(0.01, 0.1);
}

static void compare(const FlexModel *m, const char *what)
{
    FlexWorkspace ws;
    Flex1Closed f = flex1_closed_of(&m->links);
    double q = uniform(-4.0, 4.0), qd = uniform(-5.0, 5.0), qdd = uniform(-20.0, 20.0), qddd = uniform(-50.0, 50.0);
    double spring = uniform(-0.3, 0.3), spring_rate = uniform(-2.0, 2.0), K = m->K[0];
    double Mj[3][FLEX_MAX_DOF * FLEX_MAX_DOF], Nj[3][FLEX_MAX_DOF], Mc[3], Nc[3], g, dg, gscale, mscale;
    double a_qdd, a_qddd, a_alpha, j_qdd, j_qddd, j_alpha, zero = 0.0;
    int k;
    flex_mass_derivatives(m, &ws, &q, &qd, &qdd, Mj);
    flex_bias_derivatives(m, &ws, &q, &qd, &qdd, &qddd, Nj);
    flex1_closed_derivatives(&f, q, qd, qdd, Mc, Nc);
    gscale = fabs(f.A) + fabs(f.B);
    mscale = f.M;
    for (k = 0; k < 3; k++) CHECK_REL(Mc[k], Mj[k][0], mscale);
    CHECK_REL(Nc[0], Nj[0][0], gscale);
    CHECK_REL(Nc[1], Nj[1][0], gscale * fabs(qd));
    CHECK_REL(Nc[2], Nj[2][0], gscale * (qd * qd + fabs(qdd)));
    /* (10)-(12) from the jets: q'' = -(N + K s) / M; q''' = -(M' q'' + N' + K s') / M along (q', q'');
     * alpha = 2 M' q''' + (M'' + K) q'' + N'' along (q', q'', q''') */
    j_qdd = -(Nj[0][0] + K * spring) / Mj[0][0];
    flex_mass_derivatives(m, &ws, &q, &qd, &j_qdd, Mj);
    flex_bias_derivatives(m, &ws, &q, &qd, &j_qdd, &zero, Nj);
    j_qddd = -(Mj[1][0] * j_qdd + Nj[1][0] + K * spring_rate) / Mj[0][0];
    flex_bias_derivatives(m, &ws, &q, &qd, &j_qdd, &j_qddd, Nj);
    j_alpha = 2.0 * Mj[1][0] * j_qddd + (Mj[2][0] + K) * j_qdd + Nj[2][0];
    flex1_closed_feedback(&f, K, q, qd, spring, spring_rate, &a_qdd, &a_qddd, &a_alpha);
    flex1_closed_gravity(&f, q, &g, &dg);
    CHECK_REL(a_qdd, j_qdd, (gscale + K * fabs(spring)) / mscale);
    CHECK_REL(a_qddd, j_qddd, (gscale * fabs(qd) + K * fabs(spring_rate)) / mscale);
    CHECK_REL(a_alpha, j_alpha, K * fabs(j_qdd) + gscale * (qd * qd + fabs(j_qdd)));
    /* and the chain's forward dynamics (1) */
    {
        double tau = uniform(-50.0, 50.0), acc;
        RigidStatus s = rigid_forward_dynamics(&m->links, NULL, &q, &qd, &tau, &acc);
        CHECK(s == RIGID_OK);
        CHECK_REL(flex1_closed_accel(&f, q, tau), acc, (fabs(tau) + gscale) / mscale);
    }
    if (unit_failures) fprintf(stderr, "  (%s)\n", what);
}

int main(void)
{
    Flex1Params p = {0.5, 75.0, 2.0, 1.4, 1.0, 0.04, 9.81};   /* robots.md flex1 (master) */
    FlexModel m;
    Flex1Closed f;
    int i;
    srand(24);
    CHECK(flex_model_flex1(&p, &m) == FLEX_OK && flex1_closed_applies(&m.links));
    f = flex1_closed_of(&m.links);
    /* §8: M as given, N = 1/2 m g0 l sin q */
    CHECK_CLOSE(f.M, p.M, 1e-15);
    CHECK_CLOSE(f.A, 0.5 * p.m * p.g0 * p.l, 1e-14);
    CHECK_CLOSE(f.B, 0.0, 1e-15);
    for (i = 0; i < 100; i++) compare(&m, "flex1");
    for (i = 0; i < 100; i++) {
        random_joint(&m);
        CHECK(flex_model_check(&m) == FLEX_OK);
        compare(&m, "random joint");
    }
    m.links.joint[0].type = RIGID_PRISMATIC;
    CHECK(!flex1_closed_applies(&m.links));
    random_joint(&m);
    m.links.n = 2;
    CHECK(!flex1_closed_applies(&m.links));
    return UNIT_DONE();
}
