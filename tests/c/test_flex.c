/* Unit tests of src_c/flex: jets, M', M'', N', N'' of the chain against high-order finite differences of the
 * rigid chain's own M and N (n = 1..RIGID_MAX_DOF, random chains with revolute and prismatic joints),
 * feedback linearization q'''' = v for nonlinear chains, energy, trajectory, Routh-Hurwitz. */
#include "flex/flexible_chain.h"
#include "rigid/robots.h"
#include "unit.h"
#include <string.h>

static unsigned long rng_state = 12345u;
static double uniform(double lo, double hi)
{
    rng_state = rng_state * 6364136223846793005ul + 1442695040888963407ul;
    return lo + (hi - lo) * (double)((rng_state >> 11) & ((1ul << 53) - 1)) / (double)(1ul << 53);
}

static void random_unit(double a[3])
{
    double s;
    do {
        a[0] = uniform(-1, 1); a[1] = uniform(-1, 1); a[2] = uniform(-1, 1);
        s = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
    } while (s < 0.2);
    a[0] /= s; a[1] /= s; a[2] /= s;
}

/* A random chain of n joints (every third one prismatic), random fixed transforms, masses, inertias, rotors. */
static void random_model(int n, FlexModel *m)
{
    int i, k;
    memset(m, 0, sizeof *m);
    m->links.n = n;
    m->links.gravity[2] = -9.81;
    m->links.gravity[0] = 1.3;
    for (i = 0; i < n; i++) {
        RigidJoint *j = &m->links.joint[i];
        double ax[3], I[3];
        j->type = (i % 3 == 2) ? RIGID_PRISMATIC : RIGID_REVOLUTE;
        random_unit(j->axis);
        random_unit(ax);
        rigid_axis_rotation(ax, uniform(-3, 3), j->rot);
        for (k = 0; k < 3; k++) {
            j->origin[k] = uniform(-0.5, 0.5);
            j->com[k] = uniform(-0.3, 0.3);
            I[k] = uniform(0.01, 0.2);
        }
        /* inertia R diag(I) R' about a random principal frame */
        {
            double R[9];
            int r, c;
            random_unit(ax);
            rigid_axis_rotation(ax, uniform(-3, 3), R);
            for (r = 0; r < 3; r++)
                for (c = 0; c < 3; c++)
                    j->inertia[3 * r + c] = R[3 * r] * I[0] * R[3 * c] + R[3 * r + 1] * I[1] * R[3 * c + 1]
                                          + R[3 * r + 2] * I[2] * R[3 * c + 2];
        }
        j->mass = uniform(0.5, 3.0);
        j->rotor_inertia = uniform(0.0, 0.05);
        m->K[i] = uniform(50, 200);
        m->B[i] = uniform(0, 3);
        m->J[i] = uniform(0.01, 0.05);
    }
}

static void random_vec(int n, double lo, double hi, double *x)
{
    int i;
    for (i = 0; i < n; i++) x[i] = uniform(lo, hi);
}

static void test_jet_sincos(void)
{
    /* x(t) = 0.7 + 1.3 t + 0.4 t^2: d/dt sin x = cos x x', d2/dt2 sin x = -sin x x'^2 + cos x x'' */
    Jet a = {{0.7, 1.3, 0.4}}, s, c;
    double x = 0.7, xd = 1.3, xdd = 0.8;
    jet_sincos(a, &s, &c);
    CHECK_CLOSE(s.c[1], cos(x) * xd, 1e-15);
    CHECK_CLOSE(2.0 * s.c[2], -sin(x) * xd * xd + cos(x) * xdd, 1e-14);
    CHECK_CLOSE(2.0 * c.c[2], -cos(x) * xd * xd - sin(x) * xdd, 1e-14);
    CHECK_CLOSE(jet_mul(a, a).c[2], 2 * 0.7 * 0.4 + 1.3 * 1.3, 1e-15);
}

/* q(t) = q + qd t + qdd t^2/2 + qddd t^3/6 and its derivative */
static void path(int n, const double *q, const double *qd, const double *qdd, const double *qddd, double t,
                 double *qt, double *qdt)
{
    int i;
    for (i = 0; i < n; i++) {
        qt[i] = q[i] + qd[i] * t + qdd[i] * t * t / 2 + qddd[i] * t * t * t / 6;
        qdt[i] = qd[i] + qdd[i] * t + qddd[i] * t * t / 2;
    }
}

/* M', M'', N', N'' from jets against 6th-order central differences of the rigid chain's M(q(t)), N(q(t), q'(t)). */
static void test_derivatives_against_finite_differences(void)
{
    static const double w1[7] = {-1, 9, -45, 0, 45, -9, 1}, w2[7] = {2, -27, 270, -490, 270, -27, 2};
    int n, trial;
    for (n = 1; n <= RIGID_MAX_DOF; n++) {
        for (trial = 0; trial < 10; trial++) {
            FlexModel m;
            FlexWorkspace ws;
            FlexDerivatives d;
            double q[FLEX_MAX_DOF], qd[FLEX_MAX_DOF], qdd[FLEX_MAX_DOF], qddd[FLEX_MAX_DOF];
            double Mfd[2][FLEX_MAX_DOF * FLEX_MAX_DOF] = {{0}}, Nfd[2][FLEX_MAX_DOF] = {{0}}, M0[FLEX_MAX_DOF * FLEX_MAX_DOF];
            double N0[FLEX_MAX_DOF], zero[FLEX_MAX_DOF] = {0}, h = 1e-3, scaleM = 0, scaleN = 0;
            int s, i;
            random_model(n, &m);
            random_vec(n, -2, 2, q);
            random_vec(n, -2, 2, qd);
            random_vec(n, -3, 3, qdd);
            random_vec(n, -5, 5, qddd);
            flex_derivatives(&m, &ws, q, qd, qdd, qddd, &d);
            for (s = -3; s <= 3; s++) {
                double qt[FLEX_MAX_DOF], qdt[FLEX_MAX_DOF], Mt[FLEX_MAX_DOF * FLEX_MAX_DOF], Nt[FLEX_MAX_DOF];
                path(n, q, qd, qdd, qddd, s * h, qt, qdt);
                rigid_mass_matrix(&m.links, qt, Mt);
                rigid_inverse_dynamics(&m.links, qt, qdt, zero, 1, Nt);
                for (i = 0; i < n * n; i++) {
                    Mfd[0][i] += w1[s + 3] * Mt[i] / (60 * h);
                    Mfd[1][i] += w2[s + 3] * Mt[i] / (180 * h * h);
                }
                for (i = 0; i < n; i++) {
                    Nfd[0][i] += w1[s + 3] * Nt[i] / (60 * h);
                    Nfd[1][i] += w2[s + 3] * Nt[i] / (180 * h * h);
                }
            }
            rigid_mass_matrix(&m.links, q, M0);
            rigid_inverse_dynamics(&m.links, q, qd, zero, 1, N0);
            for (i = 0; i < n * n; i++) scaleM = fmax(scaleM, fabs(M0[i]) + fabs(Mfd[1][i]));
            for (i = 0; i < n; i++) scaleN = fmax(scaleN, fabs(N0[i]) + fabs(Nfd[1][i]));
            for (i = 0; i < n * n; i++) {
                CHECK_CLOSE(d.M[0][i], M0[i], 1e-13 * scaleM);   /* jet recursion = Jacobian mass matrix */
                CHECK_CLOSE(d.M[1][i], Mfd[0][i], 1e-8 * scaleM);
                CHECK_CLOSE(d.M[2][i], Mfd[1][i], 1e-6 * scaleM);
            }
            for (i = 0; i < n; i++) {
                CHECK_CLOSE(d.N[0][i], N0[i], 1e-12 * scaleN);
                CHECK_CLOSE(d.N[1][i], Nfd[0][i], 1e-8 * scaleN);
                CHECK_CLOSE(d.N[2][i], Nfd[1][i], 1e-6 * scaleN);
            }
        }
    }
}

/* flex_feedback_terms computes (12) and (10) from jets of M(q) a + N along the motion (two recursions);
 * the same from the explicit M', M'', N', N'' of flex_derivatives (column recursions), on random chains. */
static void test_feedback_terms_equal_the_explicit_derivatives(void)
{
    int n, trial, i, j;
    for (n = 1; n <= RIGID_MAX_DOF; n++) {
        for (trial = 0; trial < 5; trial++) {
            FlexModel m;
            FlexWorkspace ws;
            FlexFeedback fb;
            FlexDerivatives d;
            double q[FLEX_MAX_DOF], qd[FLEX_MAX_DOF], s[FLEX_MAX_DOF], r[FLEX_MAX_DOF], scale = 1.0;
            random_model(n, &m);
            random_vec(n, -2, 2, q);
            random_vec(n, -2, 2, qd);
            random_vec(n, -0.05, 0.05, s);
            random_vec(n, -0.5, 0.5, r);
            CHECK(flex_feedback_terms(&m, &ws, q, qd, s, r, &fb) == FLEX_OK);
            flex_derivatives(&m, &ws, q, qd, fb.qdd, fb.qddd, &d);
            for (i = 0; i < n; i++) {
                double lhs = d.N[0][i] + m.K[i] * s[i], jerk = d.N[1][i] + m.K[i] * r[i], alpha = d.N[2][i];
                alpha += m.K[i] * fb.qdd[i];
                for (j = 0; j < n; j++) {
                    lhs += d.M[0][i * n + j] * fb.qdd[j];                                   /* (11) */
                    jerk += d.M[1][i * n + j] * fb.qdd[j] + d.M[0][i * n + j] * fb.qddd[j];   /* (12) */
                    alpha += 2.0 * d.M[1][i * n + j] * fb.qddd[j] + d.M[2][i * n + j] * fb.qdd[j];   /* (10) */
                }
                scale = fmax(scale, fabs(fb.alpha[i]));
                CHECK_CLOSE(lhs, 0.0, 1e-10 * (1.0 + fabs(d.N[0][i]) + m.K[i] * fabs(s[i])));
                CHECK_CLOSE(jerk, 0.0, 1e-9 * (1.0 + fabs(d.N[1][i]) + m.K[i] * fabs(r[i])));
                CHECK_CLOSE(fb.alpha[i], alpha, 1e-10 * scale);
            }
        }
    }
}

typedef struct { const FlexModel *m; FlexWorkspace *ws; const double *v; } LinearizedContext;

static void linearized_rhs(const void *ctx, double t, const double *x, double *dx)
{
    const LinearizedContext *c = (const LinearizedContext *)ctx;
    int n = c->m->links.n, i;
    double spring[FLEX_MAX_DOF] = {0}, rate[FLEX_MAX_DOF] = {0}, tau[FLEX_MAX_DOF] = {0};
    FlexFeedback fb;
    (void)t;
    for (i = 0; i < n; i++) {
        spring[i] = x[i] - x[2 * n + i];
        rate[i] = x[n + i] - x[3 * n + i];
    }
    flex_feedback_terms(c->m, c->ws, x, x + n, spring, rate, &fb);
    flex_linearizing_torque(c->m, &fb, spring, x + 3 * n, c->v, tau);
    flex_plant_derivatives(c->m, c->ws, x, tau, dx);
}

/* With tau of (9), q'''' = v: q(t) is the quartic Taylor polynomial of the initial state, for every joint of a
 * nonlinear chain (M' and M'' matter). */
static void check_linearization(const FlexModel *m, const double *x0, const double *v, double T, double tol)
{
    FlexWorkspace ws;
    LinearizedContext ctx = {m, &ws, v};
    FlexFeedback fb;
    Rk4Workspace w;
    double x[4 * FLEX_MAX_DOF], spring[FLEX_MAX_DOF] = {0}, rate[FLEX_MAX_DOF] = {0}, h = 1e-4;
    int n = m->links.n, i, steps = (int)(T / h + 0.5);
    for (i = 0; i < 4 * n; i++) x[i] = x0[i];
    for (i = 0; i < n; i++) {
        spring[i] = x0[i] - x0[2 * n + i];
        rate[i] = x0[n + i] - x0[3 * n + i];
    }
    CHECK(flex_feedback_terms(m, &ws, x0, x0 + n, spring, rate, &fb) == FLEX_OK);
    for (i = 0; i < steps; i++) rk4_step(linearized_rhs, &ctx, i * h, h, 4 * n, x, &w);
    for (i = 0; i < n; i++) {
        double poly = x0[i] + x0[n + i] * T + fb.qdd[i] * T * T / 2 + fb.qddd[i] * T * T * T / 6
                    + v[i] * T * T * T * T / 24;
        CHECK_CLOSE(x[i], poly, tol);
    }
}

static FlexModel flex2_master(void)
{
    Arm2Params a = arm2_master_params_default();
    FlexModel m;
    memset(&m, 0, sizeof m);
    rigid_model_arm2(&a, &m.links);
    m.K[0] = 75; m.K[1] = 50; m.B[0] = 2; m.B[1] = 1; m.J[0] = 0.04; m.J[1] = 0.02;
    return m;
}

static void test_feedback_linearization(void)
{
    FlexModel m = flex2_master();
    double x0[8] = {0.5, 0.8, 0.3, -0.4, 0.55, 0.85, 0.1, -0.2}, v[2] = {0.3, -0.5};
    double x3[12] = {0.2, -0.3, 0.1, 0.1, 0.2, -0.1, 0.25, -0.25, 0.1, 0.0, 0.1, 0.0}, v3[3] = {0.2, 0.1, -0.3};
    FlexModel r;
    Flex1Params p1 = {0.5, 75.0, 2.0, 1.4, 1.0, 0.04, 9.81};
    double x1[4] = {1.0, 0.2, 1.1, -0.1}, v1[1] = {0.3};
    check_linearization(&m, x0, v, 0.5, 1e-8);
    random_model(3, &r);
    check_linearization(&r, x3, v3, 0.3, 1e-8);
    flex_model_flex1(&p1, &m);
    check_linearization(&m, x1, v1, 2.0, 1e-8);
}

typedef struct { const FlexModel *m; FlexWorkspace *ws; } PlantContext;

static void zero_torque_rhs(const void *ctx, double t, const double *x, double *dx)
{
    const PlantContext *c = (const PlantContext *)ctx;
    double tau[FLEX_MAX_DOF] = {0};
    (void)t;
    flex_plant_derivatives(c->m, c->ws, x, tau, dx);
}

static void test_energy_conservation(void)
{
    FlexModel m = flex2_master();
    FlexWorkspace ws;
    PlantContext ctx = {&m, &ws};
    double x[8] = {0.5, 0.8, 0.0, 0.0, 0.7, 0.6, 0.5, 0.0}, e0, h = 1e-4;
    Rk4Workspace w;
    int i;
    m.B[0] = m.B[1] = 0.0;
    e0 = flex_energy(&m, x);
    for (i = 0; i < 20000; i++) rk4_step(zero_torque_rhs, &ctx, i * h, h, 8, x, &w);
    CHECK_CLOSE(flex_energy(&m, x), e0, 1e-8 * fabs(e0) + 1e-9);
}

static void test_rest_and_holding(void)
{
    FlexModel m = flex2_master();
    FlexWorkspace ws;
    double q[2] = {0.5, 0.8}, theta[2], tau[2], x[8], dx[8];
    flex_rest_rotor_position(&m, q, theta);
    flex_holding_torque(&m, q, tau);
    x[0] = q[0]; x[1] = q[1]; x[2] = x[3] = 0; x[4] = theta[0]; x[5] = theta[1]; x[6] = x[7] = 0;
    CHECK(flex_plant_derivatives(&m, &ws, x, tau, dx) == FLEX_OK);
    CHECK_CLOSE(dx[2], 0.0, 1e-12);
    CHECK_CLOSE(dx[3], 0.0, 1e-12);
    CHECK_CLOSE(dx[6], 0.0, 1e-12);
    CHECK_CLOSE(dx[7], 0.0, 1e-12);
}

static void test_flex1_chain(void)
{
    /* the n = 1 chain: M constant, N = 1/2 m g0 l sin q, N' and N'' as in equations.md */
    Flex1Params p = {0.5, 75.0, 2.0, 1.4, 1.0, 0.04, 9.81};
    FlexModel m;
    FlexWorkspace ws;
    FlexDerivatives d;
    double q = 0.9, qd = -0.7, qdd = 1.3, qddd = 2.0, c = 0.5 * 1.4 * 9.81 * 1.0;
    CHECK(flex_model_flex1(&p, &m) == FLEX_OK && flex_model_check(&m) == FLEX_OK);
    flex_derivatives(&m, &ws, &q, &qd, &qdd, &qddd, &d);
    CHECK_CLOSE(d.M[0][0], 0.5, 1e-15);
    CHECK_CLOSE(d.M[1][0], 0.0, 1e-15);
    CHECK_CLOSE(d.M[2][0], 0.0, 1e-15);
    CHECK_CLOSE(d.N[0][0], c * sin(q), 1e-14);
    CHECK_CLOSE(d.N[1][0], c * cos(q) * qd, 1e-14);
    CHECK_CLOSE(d.N[2][0], c * (cos(q) * qdd - sin(q) * qd * qd), 1e-14);
}

static void test_model_check(void)
{
    FlexModel m = flex2_master();
    CHECK(flex_model_check(&m) == FLEX_OK);
    m.K[1] = 0.0;
    CHECK(flex_model_check(&m) == FLEX_ERR_JOINTS);
    m = flex2_master();
    m.J[0] = NAN;
    CHECK(flex_model_check(&m) == FLEX_ERR_JOINTS);
    m = flex2_master();
    m.links.n = RIGID_MAX_DOF + 1;
    CHECK(flex_model_check(&m) == FLEX_ERR_LINKS);
    CHECK(flex_model_check(NULL) == FLEX_ERR_ARGUMENT);
}

static void test_trajectory_derivatives(void)
{
    FlexTrajectory single = {1.0, 0.5, 1.3, 0.0, 0.0}, harmonic = {1.0, 0.5, 1.3, -0.2, 0.07};
    double d[5], dp[5], dm[5], t = 0.7, eps = 1e-5;
    int k;
    flex_trajectory(&single, t, d);
    flex_trajectory(&single, t + eps, dp);
    flex_trajectory(&single, t - eps, dm);
    for (k = 0; k < 4; k++) CHECK_CLOSE((dp[k] - dm[k]) / (2 * eps), d[k + 1], 1e-8);
    /* the harmonic series against its closed form: q_d'''' = sum a_k (k w)^4 sin(k w t) */
    flex_trajectory(&harmonic, t, d);
    CHECK_CLOSE(d[0], 1.0 + 0.5 * sin(1.3 * t) - 0.2 * sin(2.6 * t) + 0.07 * sin(3.9 * t), 1e-15);
    CHECK_CLOSE(d[4], 0.5 * pow(1.3, 4) * sin(1.3 * t) - 0.2 * pow(2.6, 4) * sin(2.6 * t)
                      + 0.07 * pow(3.9, 4) * sin(3.9 * t), 1e-12);
    flex_trajectory(&harmonic, t + eps, dp);
    flex_trajectory(&harmonic, t - eps, dm);
    for (k = 0; k < 4; k++) CHECK_CLOSE((dp[k] - dm[k]) / (2 * eps), d[k + 1], 1e-7);
}

static void test_hurwitz(void)
{
    double binom8[9] = {1, 8, 28, 56, 70, 56, 28, 8, 1};   /* (s+1)^8 */
    double stable3[4] = {1, 2, 1, 1};                       /* 2*1 > 1*1 */
    double unstable3[4] = {1, 1, 1, 2};                     /* 1*1 < 2 */
    double unstable2[3] = {1, -1, 1};
    FlexSlaveGains g = {{65, 40, 10, 4}, {40, 700, 4000, 1000}, {1, 5, 1, 5}};
    double lam[9];
    CHECK(polynomial_is_hurwitz(binom8, 8));
    CHECK(polynomial_is_hurwitz(stable3, 3));
    CHECK(!polynomial_is_hurwitz(unstable3, 3));
    CHECK(!polynomial_is_hurwitz(unstable2, 2));
    flex_lambda_coefficients(&g, lam);
    CHECK_CLOSE(lam[8], 65.0 * 1000.0, 0.0);
    CHECK(polynomial_is_hurwitz(lam, 8));  /* the paper's §8 gains */
}

int main(void)
{
    test_jet_sincos();
    test_derivatives_against_finite_differences();
    test_feedback_terms_equal_the_explicit_derivatives();
    test_feedback_linearization();
    test_energy_conservation();
    test_rest_and_holding();
    test_flex1_chain();
    test_model_check();
    test_trajectory_derivatives();
    test_hurwitz();
    return UNIT_DONE();
}
