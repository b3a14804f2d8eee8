/* Classical fixed-step 4th-order Runge-Kutta integrator (no allocation: the caller owns the workspace). */
#ifndef NUMERICS_RK4_H
#define NUMERICS_RK4_H

#define RK4_MAX_DIM 64

/* dx/dt = f(ctx, t, x); must write all n entries of dxdt. */
typedef void (*OdeRhs)(const void *ctx, double t, const double *x, double *dxdt);

typedef struct {
    double k1[RK4_MAX_DIM], k2[RK4_MAX_DIM], k3[RK4_MAX_DIM], k4[RK4_MAX_DIM], stage[RK4_MAX_DIM];
} Rk4Workspace;

/* One RK4 step of size h from t: x is replaced by x(t + h). n <= RK4_MAX_DIM. */
void rk4_step(OdeRhs f, const void *ctx, double t, double h, int n, double *x, Rk4Workspace *w);

/* `steps` RK4 steps of size h / steps over [t, t + h]. Sub-step times are t + i*(h/steps), never accumulated. */
void rk4_integrate(OdeRhs f, const void *ctx, double t, double h, int steps, int n, double *x, Rk4Workspace *w);
#endif
