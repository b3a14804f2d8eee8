#include "numerics/rk4.h"

void rk4_step(OdeRhs f, const void *ctx, double t, double h, int n, double *x, Rk4Workspace *w)
{
    int i;
    f(ctx, t, x, w->k1);
    for (i = 0; i < n; i++) w->stage[i] = x[i] + 0.5 * h * w->k1[i];
    f(ctx, t + 0.5 * h, w->stage, w->k2);
    for (i = 0; i < n; i++) w->stage[i] = x[i] + 0.5 * h * w->k2[i];
    f(ctx, t + 0.5 * h, w->stage, w->k3);
    for (i = 0; i < n; i++) w->stage[i] = x[i] + h * w->k3[i];
    f(ctx, t + h, w->stage, w->k4);
    for (i = 0; i < n; i++) x[i] += h / 6.0 * (w->k1[i] + 2.0 * w->k2[i] + 2.0 * w->k3[i] + w->k4[i]);
}

void rk4_integrate(OdeRhs f, const void *ctx, double t, double h, int steps, int n, double *x, Rk4Workspace *w)
{
    int s;
    double dt;
    if (steps < 1) steps = 1;
    dt = h / steps;
    for (s = 0; s < steps; s++) rk4_step(f, ctx, t + s * dt, dt, n, x, w);
}
