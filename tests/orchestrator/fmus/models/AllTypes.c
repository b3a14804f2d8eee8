/* Every FMI 3 variable type but clocks (FMI 2: Real, Integer, Boolean, String, Enumeration): after each step
 * every output y_<Type> is its input u_<Type>. */
#include "testfmu.h"
#include "vars.h"

TfStatus tf_initialize(TfModel *m)
{
    (void)m;
    return TF_OK;
}

TfStatus tf_do_step(TfModel *m, double t, double h, int *terminate, double *end_time)
{
    (void)t; (void)h; (void)terminate; (void)end_time;
    for (size_t vr = 0; vr + 1 < m->n_vars; vr += 2) {     /* (u, y) pairs in the variable table */
        TfType type = m->v[vr + 1].type;
        m->v[vr + 1] = m->v[vr];
        m->v[vr + 1].type = type;
        m->v[vr + 1].settable = 0;
    }
    return TF_OK;
}
