/* Truncated Taylor series ("jets") for Taylor-mode differentiation of the chain recursions.
 * A jet x(t) = c[0] + c[1] t + c[2] t^2 (truncated after JET_LEN terms) carries a quantity and its first time
 * derivatives along a motion: c[k] = x^(k)(0) / k!. Sums, products and sin/cos of jets are exact up to the
 * truncation order, so running a recursion on jets yields exact (analytic) time derivatives of its result. */
#ifndef FLEX_JET_H
#define FLEX_JET_H
#include <math.h>

#define JET_LEN 3   /* value, first and second derivative: enough for M'' and N'' of (10) */

typedef struct { double c[JET_LEN]; } Jet;

static inline Jet jet_const(double x)
{
    Jet r;
    int k;
    r.c[0] = x;
    for (k = 1; k < JET_LEN; k++) r.c[k] = 0.0;
    return r;
}

static inline Jet jet_add(Jet a, Jet b)
{
    int k;
    for (k = 0; k < JET_LEN; k++) a.c[k] += b.c[k];
    return a;
}

static inline Jet jet_sub(Jet a, Jet b)
{
    int k;
    for (k = 0; k < JET_LEN; k++) a.c[k] -= b.c[k];
    return a;
}

static inline Jet jet_scale(Jet a, double s)
{
    int k;
    for (k = 0; k < JET_LEN; k++) a.c[k] *= s;
    return a;
}

/* Cauchy product, truncated. */
static inline Jet jet_mul(Jet a, Jet b)
{
    Jet r;
    int k, i;
    for (k = 0; k < JET_LEN; k++) {
        double s = 0.0;
        for (i = 0; i <= k; i++) s += a.c[i] * b.c[k - i];
        r.c[k] = s;
    }
    return r;
}

/* sin and cos of a jet: s' = cos(a) a', c' = -sin(a) a', as coefficient recurrences
 * s_k = 1/k sum_{j=1..k} j a_j c_{k-j},  c_k = -1/k sum_{j=1..k} j a_j s_{k-j}. */
static inline void jet_sincos(Jet a, Jet *s, Jet *c)
{
    int k, j;
    s->c[0] = sin(a.c[0]);
    c->c[0] = cos(a.c[0]);
    for (k = 1; k < JET_LEN; k++) {
        double ss = 0.0, cc = 0.0;
        for (j = 1; j <= k; j++) {
            ss += j * a.c[j] * c->c[k - j];
            cc -= j * a.c[j] * s->c[k - j];
        }
        s->c[k] = ss / k;
        c->c[k] = cc / k;
    }
}
#endif
