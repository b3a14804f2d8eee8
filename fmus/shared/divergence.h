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
/* |an observer's estimate of a joint speed| (the rigid slave controllers' (4), (6)): a high-gain observer peaks far
 * above the true speeds in a transient (the Cft4 controller alone at 1.5 x its stable step: 1.2e4 rad/s after four
 * steps), so 1e4 x DIVERGED_SPEED; a divergent loop passes it long before the torque (2) overflows */
#define DIVERGED_ESTIMATE 1.0e8

enum { DIVERGE_FINITE = 0, DIVERGE_SPEED = 1, DIVERGE_POSITION = 2, DIVERGE_ESTIMATE = 3 };

/* 1 (with a logged error) when x[0..n-1], named name[1..n], has an element that is not finite or, by kind, beyond
 * DIVERGED_SPEED (DIVERGE_SPEED), DIVERGED_POSITION (DIVERGE_POSITION) or DIVERGED_ESTIMATE (DIVERGE_ESTIMATE). */
static int state_diverged(ModelInstance *inst, double t, const char *name, const double *x, int n, int kind)
{
    double bound = kind == DIVERGE_SPEED ? DIVERGED_SPEED : kind == DIVERGE_ESTIMATE ? DIVERGED_ESTIMATE
                                                                                     : DIVERGED_POSITION;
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
                          bound, kind == DIVERGE_POSITION ? "turns this far" : "moves this fast");
            return 1;
        }
    }
    return 0;
}
#endif
