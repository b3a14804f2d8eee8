/* A ball falling under gravity and bouncing on the floor: the state events (floor contacts) are located
 * exactly inside doStep (free fall is a parabola), so results do not depend on the communication step. */
#include <math.h>

#include "testfmu.h"
#include "vars.h"

TfStatus tf_initialize(TfModel *m)
{
    if (!(m->v[VR_g].real > 0.0) || !(m->v[VR_e].real >= 0.0 && m->v[VR_e].real < 1.0)) {
        tf_log(m, TF_ERROR, "g must be > 0 and e in [0, 1)");
        return TF_ERROR;
    }
    return TF_OK;
}

TfStatus tf_do_step(TfModel *m, double t, double h, int *terminate, double *end_time)
{
    double g = m->v[VR_g].real, e = m->v[VR_e].real;
    double x = m->v[VR_h].real, v = m->v[VR_v].real, left = h;
    (void)t; (void)terminate; (void)end_time;
    while (left > 0.0) {
        double hit = (v + sqrt(v * v + 2.0 * g * x)) / g;      /* x + v s - g s^2 / 2 = 0 */
        if (x <= 0.0 && v <= 0.0 && fabs(v) < 1e-6) {         /* at rest on the floor */
            x = 0.0; v = 0.0;
            break;
        }
        if (hit > left) {
            x += v * left - 0.5 * g * left * left;
            v -= g * left;
            break;
        }
        v = -e * (v - g * hit);
        x = 0.0;
        left -= hit;
        m->v[VR_bounces].integer++;
        tf_log(m, TF_OK, "bounce %d at t=%.9g", (int)m->v[VR_bounces].integer, t + h - left);
    }
    m->v[VR_h].real = x;
    m->v[VR_v].real = v;
    return TF_OK;
}
