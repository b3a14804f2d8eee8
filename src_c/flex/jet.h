/* Truncated Taylor series ("jets") for Taylor-mode differentiation of the chain recursions.
 * A jet x(t) = c[0] + c[1] t + c[2] t^2 (truncated after JET_LEN terms) carries a quantity and its first time
 * derivatives along a motion: c[k] = x^(k)(0) / k!. Sums, products and sin/cos of jets are exact up to the
 * truncation order, so running a recursion on jets yields exact (analytic) time derivatives of its result. */
#ifndef FLEX_JET_H
#define FLEX_JET_H
#include <math.h>

#define JET_LEN 3   /* value, first and second derivative: enough for M'' and N'' of (10) */

typedef struct { double c[JET_LEN]; } Jet;

#if JET_LEN != 3
#error "the jet operations below are written out for JET_LEN = 3"
#endif

/* The operations are written out term by term (no loops over the coefficients: compilers then keep the jets in
 * registers, about twice as fast); each keeps the operation order of the textbook recurrences, starting from an
 * exact 0.0 as the summations do. */
static inline Jet jet_const(double x)
{
    Jet r;
    r.c[0] = x;
    r.c[1] = 0.0;
    r.c[2] = 0.0;
    return r;
}

static inline Jet jet_add(Jet a, Jet b)
{
    a.c[0] += b.c[0];
    a.c[1] += b.c[1];
    a.c[2] += b.c[2];
    return a;
}

static inline Jet jet_sub(Jet a, Jet b)
{
    a.c[0] -= b.c[0];
    a.c[1] -= b.c[1];
    a.c[2] -= b.c[2];
    return a;
}

static inline Jet jet_scale(Jet a, double s)
{
    a.c[0] *= s;
    a.c[1] *= s;
    a.c[2] *= s;
    return a;
}

/* Cauchy product, truncated: r_k = sum_{i=0..k} a_i b_{k-i}. */
static inline Jet jet_mul(Jet a, Jet b)
{
    Jet r;
    r.c[0] = 0.0 + a.c[0] * b.c[0];
    r.c[1] = 0.0 + a.c[0] * b.c[1] + a.c[1] * b.c[0];
    r.c[2] = 0.0 + a.c[0] * b.c[2] + a.c[1] * b.c[1] + a.c[2] * b.c[0];
    return r;
}

/* sin and cos of a jet: s' = cos(a) a', c' = -sin(a) a', as coefficient recurrences
 * s_k = 1/k sum_{j=1..k} j a_j c_{k-j},  c_k = -1/k sum_{j=1..k} j a_j s_{k-j}. */
static inline void jet_sincos(Jet a, Jet *s, Jet *c)
{
    s->c[0] = sin(a.c[0]);
    c->c[0] = cos(a.c[0]);
    s->c[1] = (0.0 + 1 * a.c[1] * c->c[0]) / 1;
    c->c[1] = (0.0 - 1 * a.c[1] * s->c[0]) / 1;
    s->c[2] = (0.0 + 1 * a.c[1] * c->c[1] + 2 * a.c[2] * c->c[0]) / 2;
    c->c[2] = (0.0 - 1 * a.c[1] * s->c[1] - 2 * a.c[2] * s->c[0]) / 2;
}
#endif
