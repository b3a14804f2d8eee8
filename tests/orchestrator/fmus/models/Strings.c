/* A string parameter and a string input joined into a string output (and its length). */
#include <stdio.h>
#include <string.h>

#include "testfmu.h"
#include "vars.h"

TfStatus tf_initialize(TfModel *m)
{
    (void)m;
    return TF_OK;
}

TfStatus tf_do_step(TfModel *m, double t, double h, int *terminate, double *end_time)
{
    int n;
    (void)t; (void)h; (void)terminate; (void)end_time;
    n = snprintf(m->v[VR_message].text, TF_TEXT, "%s, %s", m->v[VR_greeting].text, m->v[VR_name].text);
    if (n < 0 || n >= TF_TEXT) {
        tf_log(m, TF_ERROR, "message longer than %d bytes", TF_TEXT - 1);
        return TF_ERROR;
    }
    m->v[VR_length].integer = n;
    return TF_OK;
}
