#include "sensors/encoder.h"
#include <math.h>

int32_t encoder_count(double x, double resolution)
{
    double c;
    if (!(resolution > 0.0) || !isfinite(resolution)) return 0;
    c = floor(x / resolution + 0.5);
    if (isnan(c)) return 0;          /* never converted: NaN has no int value (the caller reports it) */
    if (c > 2147483647.0) return INT32_MAX;
    if (c < -2147483648.0) return INT32_MIN;
    return (int32_t)c;
}

double encoder_measure(double x, double resolution)
{
    if (!(resolution > 0.0) || !isfinite(resolution)) return x;
    if (!isfinite(x)) return x;       /* a non-finite position stays visible as such (divergence check) */
    return (double)encoder_count(x, resolution) * resolution;
}

double encoder_resolution_from_ppr(double pulses_per_rev, double gear_ratio)
{
    return 6.283185307179586 / (4.0 * pulses_per_rev * gear_ratio);
}
