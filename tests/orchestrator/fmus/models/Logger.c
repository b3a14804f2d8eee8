/* Logs one message at every level when leaving initialization (info only with logging on), and an info
 * message at every step. */
#include "testfmu.h"
#include "vars.h"

TfStatus tf_initialize(TfModel *m)
{
    tf_log(m, TF_OK, "initialized (info)");
    tf_log(m, TF_WARNING, "a warning");
    tf_log(m, TF_DISCARD, "a discard-level message");
    tf_log(m, TF_ERROR, "an error-level message (the call still succeeds)");
    tf_log(m, TF_FATAL, "a fatal-level message (the call still succeeds)");
    return TF_OK;
}

TfStatus tf_do_step(TfModel *m, double t, double h, int *terminate, double *end_time)
{
    (void)terminate; (void)end_time;
    m->v[VR_steps].integer++;
    m->v[VR_y].real = t + h;
    tf_log(m, TF_OK, "step %d to t=%g", (int)m->v[VR_steps].integer, t + h);
    return TF_OK;
}
