/* Counts time and ends the simulation at t_end (FMI 2: fmi2Discard + fmi2Terminated with
 * fmi2LastSuccessfulTime = t_end; FMI 3: terminateSimulation after the step reaching t_end). */
#include "testfmu.h"
#include "vars.h"

TfStatus tf_initialize(TfModel *m)
{
    (void)m;
    return TF_OK;
}

TfStatus tf_do_step(TfModel *m, double t, double h, int *terminate, double *end_time)
{
    double t_end = m->v[VR_t_end].real;
    double reached = t + h;
    if (reached >= t_end - 1e-9 * h) {
        reached = t_end;
        *terminate = 1;
        *end_time = t_end;
        tf_log(m, TF_DISCARD, "t_end = %g reached: ending the simulation", t_end);
    }
    m->v[VR_x].real = m->v[VR_rate].real * reached;
    m->v[VR_steps].integer++;
    return TF_OK;
}
