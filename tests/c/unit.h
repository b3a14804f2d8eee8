/* Minimal assertion helpers for the C unit tests of src_c/ (one binary per test file). */
#ifndef UNIT_H
#define UNIT_H
#include <math.h>
#include <stdio.h>

static int unit_failures = 0;
static int unit_checks = 0;

#define CHECK(cond) do { unit_checks++; if (!(cond)) { unit_failures++; \
    fprintf(stderr, "%s:%d: CHECK failed: %s\n", __FILE__, __LINE__, #cond); } } while (0)

/* |a - b| <= tol, printing both values on failure */
#define CHECK_CLOSE(a, b, tol) do { double a_ = (a), b_ = (b); unit_checks++; \
    if (!(fabs(a_ - b_) <= (tol))) { unit_failures++; \
    fprintf(stderr, "%s:%d: CHECK_CLOSE failed: %s = %.17g, %s = %.17g, tol %.3g\n", \
            __FILE__, __LINE__, #a, a_, #b, b_, (double)(tol)); } } while (0)

#define UNIT_DONE() (printf("%d checks, %d failed\n", unit_checks, unit_failures), unit_failures ? 1 : 0)
#endif
