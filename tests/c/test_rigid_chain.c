/* Unit tests of src_c/rigid/serial_chain: mass matrix, Christoffel Coriolis terms, gravity, friction (14),
 * forward dynamics, energy. References are independent: the closed form of arm2 in spec robots.md (written
 * out here), Christoffel symbols from finite differences of M, finite differences of the potential energy,
 * and conservation of energy. */
#include "rigid/robots.h"
#include "numerics/rk4.h"
#include "test_rigid_util.h"
#include "unit.h"

#define NMAX RIGID_MAX_DOF

/* ---- models under test: arm2, cft4 (without rotor inertia too), random chains ---- */

static int model_count(void) { return 11; }

static void model_by_index(int k, RigidModel *m)
{
    Arm2Params a = arm2_slave_params_default();
    Cft4Params c = cft4_master_params_default();
    int i;
    if (k == 0) { rigid_model_arm2(&a, m); return; }
    if (k == 1) { rigid_model_cft4(&c, m); return; }
    if (k == 2) {
        for (i = 0; i < 4; i++) c.motor_inertia[i] = 0.0;
        rigid_model_cft4(&c, m);
        return;
    }
    if (k >= 8) { random_chain(k - 3, m); return; }   /* 5, 6, 7 joints (RIGID_MAX_DOF) */
    random_chain(1 + (k - 3) % 4, m);
    if (k == 7) random_chain(4, m);
}

static double max_abs_diff(int n, const double *a, const double *b)
{
    double d = 0.0;
    int i;
    for (i = 0; i < n; i++) d = fmax(d, fabs(a[i] - b[i]));
    return d;
}

static double max_abs(int n, const double *a)
{
    double d = 0.0;
    int i;
    for (i = 0; i < n; i++) d = fmax(d, fabs(a[i]));
    return d;
}

/* ---- M symmetric positive definite ---- */

static void test_mass_matrix_spd(void)
{
    RigidModel m;
    double q[NMAX], M[NMAX * NMAX], L[NMAX * NMAX], x[NMAX];
    int k, trial, i, j;
    lcg_state = 1u;
    for (k = 0; k < model_count(); k++) {
        model_by_index(k, &m);
        for (trial = 0; trial < 50; trial++) {
            double xMx = 0.0;
            random_vector(m.n, -3, 3, q);
            rigid_mass_matrix(&m, q, M);
            for (i = 0; i < m.n; i++)
                for (j = 0; j < m.n; j++) CHECK_CLOSE(M[i * m.n + j], M[j * m.n + i], 1e-12);
            CHECK(rigid_cholesky(m.n, M, L) == RIGID_OK);
            random_vector(m.n, -1, 1, x);
            for (i = 0; i < m.n; i++)
                for (j = 0; j < m.n; j++) xMx += x[i] * M[i * m.n + j] * x[j];
            CHECK(xMx > 0.0);
        }
    }
}

/* ---- M from inverse dynamics with unit accelerations (q' = 0, no gravity) ---- */

static void test_mass_matrix_from_unit_accelerations(void)
{
    RigidModel m;
    double q[NMAX], M[NMAX * NMAX], zero[NMAX] = {0, 0, 0, 0}, e[NMAX] = {0, 0, 0, 0}, col[NMAX];
    int k, trial, i, j;
    lcg_state = 2u;
    for (k = 0; k < model_count(); k++) {
        model_by_index(k, &m);
        for (trial = 0; trial < 20; trial++) {
            random_vector(m.n, -3, 3, q);
            rigid_mass_matrix(&m, q, M);
            for (j = 0; j < m.n; j++) {
                e[j] = 1.0;
                rigid_inverse_dynamics(&m, q, zero, e, 0, col);
                for (i = 0; i < m.n; i++) CHECK_CLOSE(col[i], M[i * m.n + j], 1e-12 * (1 + fabs(M[i * m.n + i])));
                e[j] = 0.0;
            }
        }
    }
}

/* ---- Christoffel terms ---- */

/* dM/dq_i by central differences. */
static void mass_matrix_partial(const RigidModel *m, const double *q, int i, double h, double *dM)
{
    double qp[NMAX], qm[NMAX], Mp[NMAX * NMAX], Mm[NMAX * NMAX];
    int k;
    for (k = 0; k < m->n; k++) qp[k] = qm[k] = q[k];
    qp[i] += h;
    qm[i] -= h;
    rigid_mass_matrix(m, qp, Mp);
    rigid_mass_matrix(m, qm, Mm);
    for (k = 0; k < m->n * m->n; k++) dM[k] = (Mp[k] - Mm[k]) / (2 * h);
}

/* C(q,x)y from the Christoffel symbols of the first kind, Gamma_ijk = 1/2 (dM_kj/dq_i + dM_ki/dq_j - dM_ij/dq_k). */
static void christoffel_product(const RigidModel *m, const double *q, const double *x, const double *y, double *out)
{
    double dM[NMAX][NMAX * NMAX];
    int n = m->n, i, j, k;
    for (i = 0; i < n; i++) mass_matrix_partial(m, q, i, 1e-5, dM[i]);
    for (k = 0; k < n; k++) {
        out[k] = 0.0;
        for (i = 0; i < n; i++)
            for (j = 0; j < n; j++)
                out[k] += 0.5 * (dM[i][k * n + j] + dM[j][k * n + i] - dM[k][i * n + j]) * x[i] * y[j];
    }
}

static void test_coriolis_against_christoffel_symbols(void)
{
    RigidModel m;
    double q[NMAX], x[NMAX], y[NMAX], c1[NMAX], c2[NMAX], ref[NMAX], s[NMAX], d[NMAX], cs[NMAX], cd[NMAX];
    int k, trial, i;
    lcg_state = 3u;
    for (k = 0; k < model_count(); k++) {
        model_by_index(k, &m);
        for (trial = 0; trial < 20; trial++) {
            random_vector(m.n, -3, 3, q);
            random_vector(m.n, -2, 2, x);
            random_vector(m.n, -2, 2, y);
            rigid_coriolis_product(&m, q, x, y, c1);
            christoffel_product(&m, q, x, y, ref);
            /* central differences with h = 1e-5: error ~ h^2 |M'''| ~ 1e-9 */
            CHECK(max_abs_diff(m.n, c1, ref) < 1e-7 * (1 + max_abs(m.n, ref)));
            /* the one-pass bilinear form against the polarization 1/4 [c(x + y) - c(x - y)] by two RNEA passes */
            for (i = 0; i < m.n; i++) {
                s[i] = x[i] + y[i];
                d[i] = x[i] - y[i];
            }
            rigid_bias(&m, q, s, cs);
            rigid_bias(&m, q, d, cd);
            for (i = 0; i < m.n; i++) c2[i] = 0.25 * (cs[i] - cd[i]);
            CHECK(max_abs_diff(m.n, c1, c2) < 1e-12 * (1 + max_abs(m.n, c2)));
            /* symmetry C(q,x)y = C(q,y)x */
            rigid_coriolis_product(&m, q, y, x, c2);
            CHECK(max_abs_diff(m.n, c1, c2) < 1e-12 * (1 + max_abs(m.n, c1)));
            /* c(q,v) = C(q,v) v: the RNEA quadratic term equals the Christoffel quadratic form */
            rigid_bias(&m, q, x, c1);
            christoffel_product(&m, q, x, x, ref);
            CHECK(max_abs_diff(m.n, c1, ref) < 1e-7 * (1 + max_abs(m.n, ref)));
        }
    }
}

static void test_polarization_identity(void)
{
    RigidModel m;
    double q[NMAX], x[NMAX], y[NMAX], s[NMAX], d[NMAX], cs[NMAX], cd[NMAX], cxy[NMAX], pol[NMAX];
    int k, trial, i;
    lcg_state = 4u;
    for (k = 0; k < model_count(); k++) {
        model_by_index(k, &m);
        for (trial = 0; trial < 20; trial++) {
            random_vector(m.n, -3, 3, q);
            random_vector(m.n, -2, 2, x);
            random_vector(m.n, -2, 2, y);
            for (i = 0; i < m.n; i++) { s[i] = x[i] + y[i]; d[i] = x[i] - y[i]; }
            rigid_bias(&m, q, s, cs);
            rigid_bias(&m, q, d, cd);
            for (i = 0; i < m.n; i++) pol[i] = 0.25 * (cs[i] - cd[i]);
            /* the Christoffel product from the Coriolis matrix: C(q, x) y */
            {
                double C[NMAX * NMAX];
                int j;
                rigid_coriolis_matrix(&m, q, x, C);
                for (i = 0; i < m.n; i++) {
                    cxy[i] = 0.0;
                    for (j = 0; j < m.n; j++) cxy[i] += C[i * m.n + j] * y[j];
                }
            }
            CHECK(max_abs_diff(m.n, cxy, pol) < 1e-12 * (1 + max_abs(m.n, pol)));
        }
    }
}

/* M' - 2C skew-symmetric, M' = sum_i dM/dq_i q'_i by central differences along q'. */
static void test_skew_symmetry(void)
{
    RigidModel m;
    double q[NMAX], qd[NMAX], qp[NMAX], qm[NMAX], Mp[NMAX * NMAX], Mm[NMAX * NMAX], C[NMAX * NMAX];
    double h = 1e-6;
    int k, trial, i, j;
    lcg_state = 5u;
    for (k = 0; k < model_count(); k++) {
        model_by_index(k, &m);
        for (trial = 0; trial < 20; trial++) {
            double worst = 0.0, scale = 0.0;
            random_vector(m.n, -3, 3, q);
            random_vector(m.n, -2, 2, qd);
            for (i = 0; i < m.n; i++) { qp[i] = q[i] + h * qd[i]; qm[i] = q[i] - h * qd[i]; }
            rigid_mass_matrix(&m, qp, Mp);
            rigid_mass_matrix(&m, qm, Mm);
            rigid_coriolis_matrix(&m, q, qd, C);
            for (i = 0; i < m.n; i++)
                for (j = 0; j < m.n; j++) {
                    double Nij = (Mp[i * m.n + j] - Mm[i * m.n + j]) / (2 * h) - 2 * C[i * m.n + j];
                    double Nji = (Mp[j * m.n + i] - Mm[j * m.n + i]) / (2 * h) - 2 * C[j * m.n + i];
                    worst = fmax(worst, fabs(Nij + Nji));
                    scale = fmax(scale, fabs(C[i * m.n + j]));
                }
            CHECK(worst < 1e-6 * (1 + scale));
        }
    }
}

/* ---- gravity ---- */

static void test_gravity(void)
{
    RigidModel m;
    double q[NMAX], g[NMAX], g_rnea[NMAX], zero[NMAX] = {0, 0, 0, 0}, qp[NMAX], qm[NMAX];
    double h = 1e-6;
    int k, trial, i, j;
    lcg_state = 6u;
    for (k = 0; k < model_count(); k++) {
        model_by_index(k, &m);
        for (trial = 0; trial < 20; trial++) {
            random_vector(m.n, -3, 3, q);
            rigid_gravity(&m, q, g);
            rigid_inverse_dynamics(&m, q, zero, zero, 1, g_rnea);
            CHECK(max_abs_diff(m.n, g, g_rnea) < 1e-12 * (1 + max_abs(m.n, g)));
            /* g = dU/dq, U from rigid_energy at q' = 0 */
            for (i = 0; i < m.n; i++) {
                for (j = 0; j < m.n; j++) qp[j] = qm[j] = q[j];
                qp[i] += h;
                qm[i] -= h;
                CHECK_CLOSE((rigid_energy(&m, qp, zero) - rigid_energy(&m, qm, zero)) / (2 * h), g[i], 1e-6);
            }
        }
    }
}

/* ---- arm2: everything against the closed form of robots.md ---- */

typedef struct { double a1, a2, a3, m1, m2, l1, lc1, lc2, g0; } Arm2Closed;

static Arm2Closed arm2_closed(const Arm2Params *p)
{
    Arm2Closed c;
    c.a1 = p->m1 * p->lc1 * p->lc1 + p->m2 * (p->l1 * p->l1 + p->lc2 * p->lc2) + p->I1 + p->I2;
    c.a2 = p->m2 * p->l1 * p->lc2;
    c.a3 = p->m2 * p->lc2 * p->lc2 + p->I2;
    c.m1 = p->m1; c.m2 = p->m2; c.l1 = p->l1; c.lc1 = p->lc1; c.lc2 = p->lc2; c.g0 = p->g0;
    return c;
}

static void arm2_closed_terms(const Arm2Closed *c, const double q[2], const double qd[2], double M[4], double C[4],
                              double g[2])
{
    double c2 = cos(q[1]), s2 = sin(q[1]);
    M[0] = c->a1 + 2 * c->a2 * c2; M[1] = c->a3 + c->a2 * c2;
    M[2] = c->a3 + c->a2 * c2;     M[3] = c->a3;
    C[0] = -c->a2 * s2 * qd[1]; C[1] = -c->a2 * s2 * (qd[0] + qd[1]);
    C[2] = c->a2 * s2 * qd[0];  C[3] = 0.0;
    g[0] = (c->m1 * c->lc1 + c->m2 * c->l1) * c->g0 * cos(q[0]) + c->m2 * c->lc2 * c->g0 * cos(q[0] + q[1]);
    g[1] = c->m2 * c->lc2 * c->g0 * cos(q[0] + q[1]);
}

static void test_arm2_closed_form(void)
{
    Arm2Params params[2];
    RigidModel m;
    int p, trial, i;
    params[0] = arm2_master_params_default();
    params[1] = arm2_slave_params_default();
    lcg_state = 7u;
    for (p = 0; p < 2; p++) {
        Arm2Closed cf = arm2_closed(&params[p]);
        CHECK(rigid_model_arm2(&params[p], &m) == RIGID_OK);
        for (trial = 0; trial < 50; trial++) {
            double q[2], qd[2], tau[2], M[4], C[4], g[2], Mc[4], Cc[4], gc[2], qdd[2], qdd_ref[2], r[2], det;
            random_vector(2, -3, 3, q);
            random_vector(2, -3, 3, qd);
            random_vector(2, -20, 20, tau);
            arm2_closed_terms(&cf, q, qd, Mc, Cc, gc);
            rigid_mass_matrix(&m, q, M);
            rigid_coriolis_matrix(&m, q, qd, C);
            rigid_gravity(&m, q, g);
            CHECK(max_abs_diff(4, M, Mc) < 1e-13);
            CHECK(max_abs_diff(4, C, Cc) < 1e-12);
            CHECK(max_abs_diff(2, g, gc) < 1e-12);
            /* forward dynamics: q'' = M^-1 (tau - C q' - g) with the explicit 2x2 inverse */
            for (i = 0; i < 2; i++) r[i] = tau[i] - Cc[2 * i] * qd[0] - Cc[2 * i + 1] * qd[1] - gc[i];
            det = Mc[0] * Mc[3] - Mc[1] * Mc[2];
            qdd_ref[0] = (Mc[3] * r[0] - Mc[1] * r[1]) / det;
            qdd_ref[1] = (-Mc[2] * r[0] + Mc[0] * r[1]) / det;
            CHECK(rigid_forward_dynamics(&m, NULL, q, qd, tau, qdd) == RIGID_OK);
            CHECK(max_abs_diff(2, qdd, qdd_ref) < 1e-10 * (1 + max_abs(2, qdd_ref)));
        }
    }
}

/* ---- friction (14) ---- */

static void test_friction(void)
{
    RigidFriction f;
    double v[4] = {-0.3, 0.0, 0.02, 1.5}, out[4], out_neg[4], vn[4];
    int i;
    memset(&f, 0, sizeof f);
    for (i = 0; i < 4; i++) {
        f.Bv[i] = 1.0 + i; f.Bf1[i] = 2.0 + 0.5 * i; f.Bf2[i] = 0.7; f.w1[i] = 30.0 + 10 * i; f.w2[i] = 3.0;
        vn[i] = -v[i];
    }
    rigid_friction(&f, 4, v, out);
    rigid_friction(&f, 4, vn, out_neg);
    for (i = 0; i < 4; i++) {
        /* (14) as printed */
        double ref = f.Bv[i] * v[i] + f.Bf1[i] * (1 - 2 / (1 + exp(2 * f.w1[i] * v[i])))
                   + f.Bf2[i] * (1 - 2 / (1 + exp(2 * f.w2[i] * v[i])));
        CHECK_CLOSE(out[i], ref, 1e-12);
        CHECK_CLOSE(out_neg[i], -out[i], 1e-12);
    }
    /* no overflow for huge w v: the Coulomb terms saturate at Bf1 + Bf2 */
    f.w1[0] = 1e6; f.w2[0] = 1e6; v[0] = 10.0;
    rigid_friction(&f, 1, v, out);
    CHECK(isfinite(out[0]));
    CHECK_CLOSE(out[0], f.Bv[0] * 10.0 + f.Bf1[0] + f.Bf2[0], 1e-12);
    rigid_friction(NULL, 4, v, out);
    CHECK(max_abs(4, out) == 0.0);
    /* zero Coulomb coefficients (+0 and -0): exactly the viscous term, the sign of zero kept, NaN still NaN */
    memset(&f, 0, sizeof f);
    f.Bv[0] = 2.0; f.Bf1[0] = -0.0; f.w1[0] = 50.0; f.w2[0] = 1e300;
    f.Bv[1] = 0.0; f.Bf1[1] = -0.0; f.w1[1] = 5.0;
    v[0] = 0.3; v[1] = 0.2;
    rigid_friction(&f, 2, v, out);
    CHECK(out[0] == 2.0 * 0.3);
    CHECK(out[1] == 0.0 && !signbit(out[1]));   /* 0*0.2 + (-0)*tanh(1) + 0*tanh(0) = +0 */
    v[0] = NAN;
    rigid_friction(&f, 1, v, out);
    CHECK(isnan(out[0]));
}

/* ---- Cholesky kernels (unrolled for n = 6, 7): the textbook factor and solves, written out here ---- */

static void reference_solve(int n, const double *M, const double *b, double *x)
{
    double L[NMAX * NMAX] = {0}, y[NMAX];
    int i, j, k;
    for (j = 0; j < n; j++) {
        double d = M[j * n + j];
        for (k = 0; k < j; k++) d -= L[j * n + k] * L[j * n + k];
        L[j * n + j] = sqrt(d);
        for (i = j + 1; i < n; i++) {
            double s = M[i * n + j];
            for (k = 0; k < j; k++) s -= L[i * n + k] * L[j * n + k];
            L[i * n + j] = s / L[j * n + j];
        }
    }
    for (i = 0; i < n; i++) {
        double s = b[i];
        for (k = 0; k < i; k++) s -= L[i * n + k] * y[k];
        y[i] = s / L[i * n + i];
    }
    for (i = n - 1; i >= 0; i--) {
        double s = y[i];
        for (k = i + 1; k < n; k++) s -= L[k * n + i] * x[k];
        x[i] = s / L[i * n + i];
    }
}

static void test_cholesky_kernels(void)
{
    double A[NMAX * NMAX], M[NMAX * NMAX], L[NMAX * NMAX], b1[NMAX], b2[NMAX], x1[NMAX], x2[NMAX], r1[NMAX],
           r2[NMAX], s1[NMAX], s2[NMAX];
    unsigned seed = 12345;
    int n, i, j, k, trial;
    for (n = 1; n <= NMAX; n++)
        for (trial = 0; trial < 20; trial++) {
            for (i = 0; i < n * n; i++) A[i] = (seed = seed * 1103515245u + 12345u, (seed >> 8) / 16777216.0 - 0.5);
            for (i = 0; i < n; i++) {   /* M = A A^T + n I: symmetric positive definite */
                for (j = 0; j < n; j++) {
                    double s = i == j ? n : 0.0;
                    for (k = 0; k < n; k++) s += A[i * n + k] * A[j * n + k];
                    M[i * n + j] = s;
                }
                b1[i] = A[i] + 1.0;
                b2[i] = A[n * n - 1 - i] - 2.0;
            }
            CHECK(rigid_cholesky(n, M, L) == RIGID_OK);
            rigid_cholesky_solve(n, L, b1, x1);
            rigid_cholesky_solve(n, L, b2, x2);
            rigid_cholesky_solve2(n, L, b1, b2, s1, s2);
            reference_solve(n, M, b1, r1);
            reference_solve(n, M, b2, r2);
            /* the same operations in the same order: the same bits */
            CHECK(memcmp(x1, r1, n * sizeof *x1) == 0 && memcmp(x2, r2, n * sizeof *x2) == 0);
            CHECK(memcmp(s1, x1, n * sizeof *s1) == 0 && memcmp(s2, x2, n * sizeof *s2) == 0);
            for (i = 0; i < n; i++) {   /* M x = b */
                double e = -b1[i];
                for (j = 0; j < n; j++) e += M[i * n + j] * x1[j];
                CHECK(fabs(e) < 1e-12 * (1 + n));
            }
        }
    M[0] = -1.0;   /* not positive definite */
    CHECK(rigid_cholesky(NMAX, M, L) == RIGID_ERR_NOT_SPD);
}

/* forward and inverse dynamics (+ friction) are inverse to each other */
static void test_forward_inverse_consistency(void)
{
    RigidModel m;
    Cft4Params c = cft4_master_params_default();
    double q[NMAX], qd[NMAX], tau[NMAX], qdd[NMAX], back[NMAX], f[NMAX];
    int k, trial, i;
    lcg_state = 8u;
    for (k = 0; k < model_count(); k++) {
        model_by_index(k, &m);
        for (trial = 0; trial < 20; trial++) {
            random_vector(m.n, -3, 3, q);
            random_vector(m.n, -2, 2, qd);
            random_vector(m.n, -10, 10, tau);
            CHECK(rigid_forward_dynamics(&m, &c.friction, q, qd, tau, qdd) == RIGID_OK);
            rigid_inverse_dynamics(&m, q, qd, qdd, 1, back);
            rigid_friction(&c.friction, m.n, qd, f);
            for (i = 0; i < m.n; i++) back[i] += f[i];
            CHECK(max_abs_diff(m.n, back, tau) < 1e-9 * (1 + max_abs(m.n, tau)));
        }
    }
}

/* a single vertical prismatic joint: M = m + rotor, g = m g0, textbook */
static void test_prismatic_textbook(void)
{
    RigidModel m;
    double q = 0.3, qd = 2.0, tau = 50.0, qdd, M, g;
    memset(&m, 0, sizeof m);
    m.n = 1;
    m.joint[0].type = RIGID_PRISMATIC;
    m.joint[0].axis[2] = 1.0;
    m.joint[0].rot[0] = m.joint[0].rot[4] = m.joint[0].rot[8] = 1.0;
    m.joint[0].mass = 2.5;
    m.joint[0].rotor_inertia = 0.5;
    m.joint[0].com[0] = 0.1;
    m.gravity[2] = -9.81;
    rigid_mass_matrix(&m, &q, &M);
    rigid_gravity(&m, &q, &g);
    CHECK_CLOSE(M, 3.0, 1e-15);
    CHECK_CLOSE(g, 2.5 * 9.81, 1e-12);
    CHECK(rigid_forward_dynamics(&m, NULL, &q, &qd, &tau, &qdd) == RIGID_OK);
    CHECK_CLOSE(qdd, (50.0 - 2.5 * 9.81) / 3.0, 1e-12);
}

/* ---- energy conservation without friction and torque: RK4 over 10 s ---- */

static void free_motion_rhs(const void *ctx, double t, const double *x, double *dx)
{
    const RigidModel *m = (const RigidModel *)ctx;
    double zero[NMAX] = {0, 0, 0, 0};
    int i;
    (void)t;
    for (i = 0; i < m->n; i++) dx[i] = x[m->n + i];
    rigid_forward_dynamics(m, NULL, x, x + m->n, zero, dx + m->n);
}

static void test_energy_conservation(void)
{
    RigidModel m;
    Rk4Workspace w;
    double x[2 * NMAX], h = 2.5e-4;
    int k, s, i, steps = 40000;
    lcg_state = 9u;
    for (k = 0; k < model_count(); k++) {
        double e0, e1, scale = 0.0, drift;
        if (k == 8 || k == 9) continue;   /* 5 and 6 joints: the 7-joint chain (k = 10) covers them, at less cost */
        model_by_index(k, &m);
        random_vector(m.n, -1, 1, x);
        random_vector(m.n, -1, 1, x + m.n);
        e0 = rigid_energy(&m, x, x + m.n);
        for (s = 0; s < steps; s++) rk4_step(free_motion_rhs, &m, s * h, h, 2 * m.n, x, &w);
        e1 = rigid_energy(&m, x, x + m.n);
        /* relative to the kinetic + potential energy swing bounded by |e0| + the gravity scale */
        for (i = 0; i < m.n; i++) scale += m.joint[i].mass * 9.81;
        drift = fabs(e1 - e0) / (fabs(e0) + scale);
        CHECK(isfinite(e1));
        CHECK(drift < 1e-7);
        if (k < 3) printf("model %d: energy drift over 10 s = %.3g (relative)\n", k, drift);
    }
}

/* ---- argument checks ---- */

static void test_model_check(void)
{
    RigidModel m;
    double q[NMAX] = {0, 0, 0, 0}, qd[NMAX] = {0, 0, 0, 0}, tau[NMAX] = {0, 0, 0, 0}, qdd[NMAX];
    Arm2Params a = arm2_master_params_default();
    CHECK(rigid_model_arm2(&a, &m) == RIGID_OK);
    m.n = RIGID_MAX_DOF + 1;
    CHECK(rigid_model_check(&m) == RIGID_ERR_DOF);
    m.n = 2;
    m.joint[1].axis[2] = 0.5;
    CHECK(rigid_model_check(&m) == RIGID_ERR_AXIS);
    m.joint[1].axis[2] = 1.0;
    m.joint[0].mass = -1.0;
    CHECK(rigid_model_check(&m) == RIGID_ERR_MASS);
    CHECK(rigid_model_check(NULL) == RIGID_ERR_ARGUMENT);
    CHECK(rigid_model_arm2(NULL, &m) == RIGID_ERR_ARGUMENT);
    /* massless chain: M singular, forward dynamics refuses */
    a.m1 = a.m2 = a.I1 = a.I2 = 0.0;
    rigid_model_arm2(&a, &m);
    CHECK(rigid_forward_dynamics(&m, NULL, q, qd, tau, qdd) == RIGID_ERR_NOT_SPD);
    CHECK(rigid_status_message(RIGID_ERR_NOT_SPD)[0] != '\0');
}

int main(void)
{
    test_mass_matrix_spd();
    test_mass_matrix_from_unit_accelerations();
    test_coriolis_against_christoffel_symbols();
    test_polarization_identity();
    test_skew_symmetry();
    test_gravity();
    test_arm2_closed_form();
    test_friction();
    test_cholesky_kernels();
    test_forward_inverse_consistency();
    test_prismatic_textbook();
    test_energy_conservation();
    test_model_check();
    return UNIT_DONE();
}
