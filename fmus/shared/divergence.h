/* A divergence reported as a divergence (issue 25): the plant state of a master or plant leaves the bound of any
 * robot or becomes non-finite. Checked before and after every internal step, so the error names the variable, its
 * value and the time before a secondary check of the dynamics (M(q) positive definite) can trip on the state. */
#ifndef DIVERGENCE_H
#define DIVERGENCE_H
#include <math.h>

#define DIVERGED_SPEED 1.0e4   /* |joint speed| in rad/s (m/s for a prismatic joint): no robot moves this fast */

/* 1 (with a logged error) when x[0..n-1], named name[1..n], has an element that is not finite or, when speed is set,
 * beyond DIVERGED_SPEED. */
static int state_diverged(ModelInstance *inst, double t, const char *name, const double *x, int n, int speed)
{
    int i;
    for (i = 0; i < n; i++) {
        if (!isfinite(x[i])) {
            fmu_log_error(inst, "doStep at t = %g: the solution diverged: %s[%d] = %g is not finite", t, name, i + 1,
                          x[i]);
            return 1;
        }
        if (speed && fabs(x[i]) > DIVERGED_SPEED) {
            fmu_log_error(inst, "doStep at t = %g: the solution diverged: %s[%d] = %g, beyond %g (no robot joint "
                                "moves this fast): the loop is unstable at this step or with these gains", t, name,
                          i + 1, x[i], DIVERGED_SPEED);
            return 1;
        }
    }
    return 0;
}
#endif
