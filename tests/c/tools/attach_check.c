/* Prints 1 when the model an FMU builds at its start values runs on generated chain code, else 0
 * (tests/robot/test_codegen.py; compiled over the FMU's staged sources with -DFAMILY="x_family.h", -DFLEX for
 * the flexible families). */
#include <stdio.h>
#include <string.h>
#include "fmi/fmu_model.h"
#include "model_variables.h"
#include FAMILY

int main(void)
{
    static ModelData d;
#ifdef FLEX
    FlexModel m;
    memset(&d, 0, sizeof d);
    model_set_start_values(&d);
    model_of(&d, &m);
    printf("%d\n", m.links.code != NULL);
#else
    const RigidModel *m;   /* the rigid families' model_of: a pointer to the model of the parameters */
    memset(&d, 0, sizeof d);
    model_set_start_values(&d);
    model_of(&d, &m);
    printf("%d\n", m->code != NULL);
#endif
    return 0;
}
