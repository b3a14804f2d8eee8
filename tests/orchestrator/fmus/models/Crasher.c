/* Kills the process it runs in (abort) when a step reaches crash_at > 0: a crashing worker for the sweep tests.
 * With a marker file name: only while the file does not exist (it is created first), so one crash in all. */
#include <stdio.h>
#include <stdlib.h>

#include "testfmu.h"
#include "vars.h"

TfStatus tf_initialize(TfModel *m)
{
    (void)m;
    return TF_OK;
}

TfStatus tf_do_step(TfModel *m, double t, double h, int *terminate, double *end_time)
{
    (void)terminate;
    (void)end_time;
    double crash_at = m->v[VR_crash_at].real;
    if (crash_at > 0.0 && t + h >= crash_at) {
        const char *marker = m->v[VR_marker].text;
        if (marker[0] == '\0')
            abort();
        FILE *f = fopen(marker, "r");
        if (f == NULL) {
            f = fopen(marker, "w");
            if (f != NULL)
                fclose(f);
            abort();
        }
        fclose(f);
    }
    m->v[VR_y].real = t + h;
    return TF_OK;
}
