/* Generated chain code against the generic recursions (tests/robot/test_codegen.py): for every robot of the
 * generated file, N random states; prints one line per robot and function with the largest error relative to
 * the largest magnitude of the generic result. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include "flex/flexible_chain.h"
#include "rigid/chain_code.h"

static unsigned long long rng = 88172645463325252ULL;
static double uniform(double lo, double hi)
{
    rng ^= rng << 13;
    rng ^= rng >> 7;
    rng ^= rng << 17;
    return lo + (hi - lo) * (double)(rng >> 11) / 9007199254740992.0;
}

static double worst[16];
static const char *NAMES[] = {"kinematics", "rnea", "rnea0", "nle", "bias", "gravity", "mass_matrix", "aba",
                              "jet_rnea", "feedback", "coriolis", "crba", "local_kinematics"};

static void compare(int which, const double *a, const double *b, int len)
{
    double scale = 0.0, err = 0.0;
    int i;
    for (i = 0; i < len; i++) {
        if (fabs(b[i]) > scale) scale = fabs(b[i]);
        if (fabs(a[i] - b[i]) > err || a[i] != a[i]) err = a[i] != a[i] ? INFINITY : fabs(a[i] - b[i]);
    }
    err = scale > 0.0 ? err / scale : err;
    if (err > worst[which]) worst[which] = err;
}

int main(int argc, char **argv)
{
    int samples = argc > 1 ? atoi(argv[1]) : 100, r, s, i;
    for (r = 0; rigid_chain_codes[r] != NULL; r++) {
        RigidModel gen = *rigid_chain_codes[r]->model, ref = gen;
        FlexModel fgen, fref;
        FlexWorkspace ws;
        int n = gen.n;
        gen.code = rigid_chain_codes[r];
        ref.code = NULL;
        for (i = 0; i < 16; i++) worst[i] = 0.0;
        fgen.links = gen;
        fref.links = ref;
        for (i = 0; i < n; i++) fgen.K[i] = fref.K[i] = 100.0 * (i + 1), fgen.B[i] = fref.B[i] = 0.1,
            fgen.J[i] = fref.J[i] = 0.5;
        for (s = 0; s < samples; s++) {
            double q[7], qd[7], qdd[7], qddd[7], tau[7], a[49], b[49], spring[7], rate[7];
            RigidKinematics ka, kb;
            FlexFeedback fa, fb;
            double Na[3][FLEX_MAX_DOF], Nb[3][FLEX_MAX_DOF];
            for (i = 0; i < n; i++) {
                q[i] = uniform(-3.0, 3.0);
                qd[i] = uniform(-2.0, 2.0);
                qdd[i] = uniform(-5.0, 5.0);
                qddd[i] = uniform(-5.0, 5.0);
                tau[i] = uniform(-20.0, 20.0);
                spring[i] = uniform(-0.01, 0.01);
                rate[i] = uniform(-0.1, 0.1);
            }
            rigid_kinematics(&gen, q, &ka);
            rigid_kinematics(&ref, q, &kb);
            compare(0, &ka.Rw[0][0], &kb.Rw[0][0], 9 * n);
            compare(0, &ka.pw[0][0], &kb.pw[0][0], 3 * n);
            compare(0, &ka.R[0][0], &kb.R[0][0], 9 * n);
            compare(0, &ka.p[0][0], &kb.p[0][0], 3 * n);
            rigid_inverse_dynamics(&gen, q, qd, qdd, 1, a);
            rigid_inverse_dynamics(&ref, q, qd, qdd, 1, b);
            compare(1, a, b, n);
            rigid_inverse_dynamics(&gen, q, qd, qdd, 0, a);
            rigid_inverse_dynamics(&ref, q, qd, qdd, 0, b);
            compare(2, a, b, n);
            {
                double zero[7] = {0};
                rigid_inverse_dynamics_k(&gen, &ka, qd, zero, 1, a);
                rigid_inverse_dynamics_k(&ref, &kb, qd, zero, 1, b);
                compare(3, a, b, n);
            }
            rigid_bias(&gen, q, qd, a);
            rigid_bias(&ref, q, qd, b);
            compare(4, a, b, n);
            rigid_gravity(&gen, q, a);
            rigid_gravity(&ref, q, b);
            compare(5, a, b, n);
            rigid_mass_matrix(&gen, q, a);
            rigid_mass_matrix(&ref, q, b);
            compare(6, a, b, n * n);
            if (rigid_forward_dynamics(&gen, NULL, q, qd, tau, a) != rigid_forward_dynamics(&ref, NULL, q, qd, tau, b))
                worst[7] = INFINITY;
            compare(7, a, b, n);
            flex_bias_derivatives(&fgen, &ws, q, qd, qdd, qddd, Na);
            flex_bias_derivatives(&fref, &ws, q, qd, qdd, qddd, Nb);
            compare(8, Na[0], Nb[0], n);
            compare(8, Na[1], Nb[1], n);
            compare(8, Na[2], Nb[2], n);
            if (flex_feedback_terms(&fgen, &ws, q, qd, spring, rate, &fa) !=
                flex_feedback_terms(&fref, &ws, q, qd, spring, rate, &fb)) worst[9] = INFINITY;
            compare(9, fa.qdd, fb.qdd, n);
            compare(9, fa.qddd, fb.qddd, n);
            compare(9, fa.alpha, fb.alpha, n);
            if (gen.code->crba != NULL) {
                rigid_kinematics(&gen, q, &ka);
                gen.code->crba(&ka, a);
                rigid_mass_matrix(&ref, q, b);
                compare(11, a, b, n * n);
            }
            if (gen.code->local_kinematics != NULL) {   /* q, R, p of the generic; Rw, pw left as they were */
                gen.code->local_kinematics(q, &ka);
                compare(12, ka.q, kb.q, n);
                compare(12, &ka.R[0][0], &kb.R[0][0], 9 * n);
                compare(12, &ka.p[0][0], &kb.p[0][0], 3 * n);
            }
            rigid_coriolis_product(&gen, q, qd, qdd, a);
            rigid_coriolis_product(&ref, q, qd, qdd, b);
            compare(10, a, b, n);
        }
        for (i = 0; i < 13; i++) printf("%d %s %.3e\n", r, NAMES[i], worst[i]);
    }
    return 0;
}
