/* Shared helpers of the rigid-joint C unit tests: a fixed-seed LCG and random serial chains. */
#ifndef TEST_RIGID_UTIL_H
#define TEST_RIGID_UTIL_H
#include <math.h>
#include <string.h>
#include "rigid/serial_chain.h"

/* Numerical Recipes LCG, fixed seed per test: reproducible "random" configurations. */
static unsigned long lcg_state = 12345u;
static inline double lcg_uniform(double lo, double hi)
{
    lcg_state = (1664525u * lcg_state + 1013904223u) & 0xffffffffu;
    return lo + (hi - lo) * (double)lcg_state / 4294967296.0;
}

static inline void random_unit(double v[3])
{
    double n;
    do {
        v[0] = lcg_uniform(-1, 1);
        v[1] = lcg_uniform(-1, 1);
        v[2] = lcg_uniform(-1, 1);
        n = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    } while (n < 0.2 || n > 1.0);
    v[0] /= n;
    v[1] /= n;
    v[2] /= n;
}

/* R diag(d) R^T with principal moments satisfying the triangle inequality (a physical rigid body). */
static inline void random_inertia(double I[9])
{
    double ax[3], R[9], d[3];
    int i, j, k;
    d[0] = lcg_uniform(0.01, 0.1);
    d[1] = lcg_uniform(0.01, 0.1);
    d[2] = lcg_uniform(fabs(d[0] - d[1]) + 0.001, d[0] + d[1]);
    random_unit(ax);
    rigid_axis_rotation(ax, lcg_uniform(-3, 3), R);
    for (i = 0; i < 3; i++)
        for (j = 0; j < 3; j++) {
            I[3 * i + j] = 0.0;
            for (k = 0; k < 3; k++) I[3 * i + j] += R[3 * i + k] * d[k] * R[3 * j + k];
        }
}

/* A chain of n joints with random types, axes, fixed transforms and link inertias; rotor inertia 0. */
static inline void random_chain(int n, RigidModel *m)
{
    int i, k;
    double ax[3];
    memset(m, 0, sizeof *m);
    m->n = n;
    for (i = 0; i < n; i++) {
        RigidJoint *j = &m->joint[i];
        j->type = lcg_uniform(0, 1) < 0.35 ? RIGID_PRISMATIC : RIGID_REVOLUTE;
        random_unit(j->axis);
        random_unit(ax);
        rigid_axis_rotation(ax, lcg_uniform(-3, 3), j->rot);
        for (k = 0; k < 3; k++) {
            j->origin[k] = lcg_uniform(-0.4, 0.4);
            j->com[k] = lcg_uniform(-0.2, 0.2);
        }
        j->mass = lcg_uniform(0.5, 3.0);
        random_inertia(j->inertia);
    }
    random_unit(ax);
    for (k = 0; k < 3; k++) m->gravity[k] = 9.81 * ax[k];
}

static inline void random_vector(int n, double lo, double hi, double *v)
{
    int i;
    for (i = 0; i < n; i++) v[i] = lcg_uniform(lo, hi);
}
#endif
