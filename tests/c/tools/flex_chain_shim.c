/* ctypes entry points into src_c/flex for the Python oracle tests (tests/flex/): M, M', M'', N, N', N'' of the
 * flex2 arm (the arm2 link chain of robots.md) along a motion, from flex_derivatives. Test-only. */
#include "flex/flexible_chain.h"
#include "rigid/robots.h"
#include <string.h>

/* arm = m1, m2, l1, lc1, lc2, I1, I2, g0; out = M, M', M'' (row-major 2x2 each), N, N', N'' (2 each): 18 values. */
int flex2_derivatives(const double *arm, const double *q, const double *qd, const double *qdd, const double *qddd,
                      double *out)
{
    Arm2Params p;
    FlexModel m;
    FlexWorkspace ws;
    FlexDerivatives d;
    int k, i;
    memset(&p, 0, sizeof p);
    memset(&m, 0, sizeof m);
    p.m1 = arm[0]; p.m2 = arm[1]; p.l1 = arm[2]; p.lc1 = arm[3]; p.lc2 = arm[4]; p.I1 = arm[5]; p.I2 = arm[6];
    p.g0 = arm[7];
    if (rigid_model_arm2(&p, &m.links) != RIGID_OK) return 1;
    flex_derivatives(&m, &ws, q, qd, qdd, qddd, &d);
    for (k = 0; k < 3; k++) {
        for (i = 0; i < 4; i++) out[4 * k + i] = d.M[k][i];
        for (i = 0; i < 2; i++) out[12 + 2 * k + i] = d.N[k][i];
    }
    return 0;
}
