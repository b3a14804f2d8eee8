/* A divergence reported as a divergence (issue 25): the plant state of a master or plant leaves the bound of any
 * robot or becomes non-finite. Checked before and after every internal step, so the error names the variable, its
 * value and the time before a secondary check of the dynamics (M(q) positive definite) can trip on the state. */
#ifndef DIVERGENCE_H
#define DIVERGENCE_H
#include <math.h>

#define DIVERGED_SPEED 1.0e4   /* |joint speed| in rad/s (m/s for a prismatic joint): no robot moves this fast */
/* |joint position| in rad (m), the flexible FMUs' links and rotors (issue 24): 159 turns, no arm's joint or rotor
 * (link side) turns this far; the n = 1 closed form (flex/flex1_closed.h) stays finite at any angle, so without it
 * a divergent flex1 loop could wind up its angles with sin, cos still finite */
#define DIVERGED_POSITION 1.0e3

enum { DIVERGE_FINITE = 0, DIVERGE_SPEED = 1, DIVERGE_POSITION = 2 };

/* 1 (with a logged error) when x[0..n-1], named name[1..n], has an element that is not finite or, by kind, beyond
 * DIVERGED_SPEED (DIVERGE_SPEED) or DIVERGED_POSITION (DIVERGE_POSITION). */
static int state_diverged(ModelInstance *inst, double t, const char *name, const double *x, int n, int kind)
{
    double bound = kind == DIVERGE_SPEED ? DIVERGED_SPEED : DIVERGED_POSITION;
    int i;
    for (i = 0; i < n; i++) {
        if (!isfinite(x[i])) {
            fmu_log_error(inst, "doStep at t = %g: the solution diverged: %s[%d] = %g is not finite", t, name, i + 1,
                          x[i]);
            return 1;
        }
        if (kind != DIVERGE_FINITE && fabs(x[i]) > bound) {
            fmu_log_error(inst, "doStep at t = %g: the solution diverged: %s[%d] = %g, beyond %g (no robot joint "
                                "%s): the loop is unstable at this step or with these gains", t, name, i + 1, x[i],
                          bound, kind == DIVERGE_SPEED ? "moves this fast" : "turns this far");
            return 1;
        }
    }
    return 0;
}
#endif
