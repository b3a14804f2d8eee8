#include "sensors/encoder.h"
#include <math.h>

int32_t encoder_count(double x, double resolution)
{
    if (!(resolution > 0.0)) return 0;
    double c = floor(x / resolution + 0.5);
    if (c > 2147483647.0) return INT32_MAX;
    if (c < -2147483648.0) return INT32_MIN;
    return (int32_t)c;
}

double encoder_measure(double x, double resolution)
{
    if (!(resolution > 0.0)) return x;
    return (double)encoder_count(x, resolution) * resolution;
}

double encoder_resolution_from_ppr(double pulses_per_rev, double gear_ratio)
{
    return 6.283185307179586 / (4.0 * pulses_per_rev * gear_ratio);
}
