/* FMI 3.0 Co-Simulation glue of the test FMUs (scalars only; Model Exchange, Scheduled Execution, clocks
 * and state functions refused). */
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "testfmu.h"

typedef struct {
    TfModel model;
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback log_message;
    int terminated;
} Instance;

static void log_to_host(TfModel *model, TfStatus status, const char *category, const char *message)
{
    Instance *inst = (Instance *)model->host;
    if (inst->log_message)
        inst->log_message(inst->environment, (fmi3Status)status, category, message);
}

static int is_type(const TfValue *v, TfType a, TfType b) { return v && (v->type == a || v->type == b); }

/* Get/Set of one numeric type: values live in `field` of TfValue (Int64 also moves Enumerations). */
#define NUMERIC_ACCESS(Name, ctype, tftype, also, field, stored)                                             \
    fmi3Status fmi3Get##Name(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, ctype values[], \
                             size_t n_values)                                                               \
    {                                                                                                       \
        if (n_values < nvr) return fmi3Error;                                                               \
        for (size_t i = 0; i < nvr; i++) {                                                                  \
            TfValue *v = tf_value(&((Instance *)instance)->model, vr[i], 0, "fmi3Get" #Name);                            \
            if (!is_type(v, tftype, also)) return fmi3Error;                                                \
            values[i] = (ctype)v->field;                                                                    \
        }                                                                                                   \
        return fmi3OK;                                                                                      \
    }                                                                                                       \
    fmi3Status fmi3Set##Name(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,              \
                             const ctype values[], size_t n_values)                                         \
    {                                                                                                       \
        if (n_values < nvr) return fmi3Error;                                                               \
        for (size_t i = 0; i < nvr; i++) {                                                                  \
            TfValue *v = tf_value(&((Instance *)instance)->model, vr[i], 1, "fmi3Set" #Name);                            \
            if (!is_type(v, tftype, also)) return fmi3Error;                                                \
            v->field = (stored)values[i];                                                                   \
        }                                                                                                   \
        return fmi3OK;                                                                                      \
    }

NUMERIC_ACCESS(Float64, fmi3Float64, TF_FLOAT64, TF_FLOAT64, real, double)
NUMERIC_ACCESS(Float32, fmi3Float32, TF_FLOAT32, TF_FLOAT32, real, double)
NUMERIC_ACCESS(Int8, fmi3Int8, TF_INT8, TF_INT8, integer, int64_t)
NUMERIC_ACCESS(UInt8, fmi3UInt8, TF_UINT8, TF_UINT8, unsigned_integer, uint64_t)
NUMERIC_ACCESS(Int16, fmi3Int16, TF_INT16, TF_INT16, integer, int64_t)
NUMERIC_ACCESS(UInt16, fmi3UInt16, TF_UINT16, TF_UINT16, unsigned_integer, uint64_t)
NUMERIC_ACCESS(Int32, fmi3Int32, TF_INT32, TF_INT32, integer, int64_t)
NUMERIC_ACCESS(UInt32, fmi3UInt32, TF_UINT32, TF_UINT32, unsigned_integer, uint64_t)
NUMERIC_ACCESS(Int64, fmi3Int64, TF_INT64, TF_ENUMERATION, integer, int64_t)
NUMERIC_ACCESS(UInt64, fmi3UInt64, TF_UINT64, TF_UINT64, unsigned_integer, uint64_t)
NUMERIC_ACCESS(Boolean, fmi3Boolean, TF_BOOLEAN, TF_BOOLEAN, boolean, int)

fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3String values[],
                         size_t n_values)
{
    if (n_values < nvr) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        TfValue *v = tf_value(&((Instance *)instance)->model, vr[i], 0, "fmi3GetString");
        if (!is_type(v, TF_STRING, TF_STRING)) return fmi3Error;
        values[i] = v->text;
    }
    return fmi3OK;
}

fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const fmi3String values[], size_t n_values)
{
    if (n_values < nvr) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        TfValue *v = tf_value(&((Instance *)instance)->model, vr[i], 1, "fmi3SetString");
        if (!is_type(v, TF_STRING, TF_STRING) || !values[i] || strlen(values[i]) >= TF_TEXT) return fmi3Error;
        strcpy(v->text, values[i]);
    }
    return fmi3OK;
}

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, size_t sizes[],
                         fmi3Binary values[], size_t n_values)
{
    if (n_values < nvr) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        TfValue *v = tf_value(&((Instance *)instance)->model, vr[i], 0, "fmi3GetBinary");
        if (!is_type(v, TF_BINARY, TF_BINARY)) return fmi3Error;
        values[i] = v->bytes;
        sizes[i] = v->n_bytes;
    }
    return fmi3OK;
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const size_t sizes[],
                         const fmi3Binary values[], size_t n_values)
{
    if (n_values < nvr) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        TfValue *v = tf_value(&((Instance *)instance)->model, vr[i], 1, "fmi3SetBinary");
        if (!is_type(v, TF_BINARY, TF_BINARY) || sizes[i] > TF_TEXT || (sizes[i] && !values[i])) return fmi3Error;
        memcpy(v->bytes, values[i], sizes[i]);
        v->n_bytes = sizes[i];
    }
    return fmi3OK;
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean on, size_t n, const fmi3String categories[])
{
    (void)n; (void)categories;
    ((Instance *)instance)->model.logging_on = on;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String resources, fmi3Boolean visible,
                                         fmi3Boolean logging_on, fmi3Boolean event_mode_used,
                                         fmi3Boolean early_return_allowed, const fmi3ValueReference required[],
                                         size_t n_required, fmi3InstanceEnvironment environment,
                                         fmi3LogMessageCallback log_message,
                                         fmi3IntermediateUpdateCallback intermediate_update)
{
    Instance *inst;
    (void)name; (void)token; (void)resources; (void)visible; (void)early_return_allowed; (void)required;
    (void)n_required; (void)intermediate_update;
    if (event_mode_used)
        return NULL;
    inst = (Instance *)calloc(1, sizeof *inst);
    if (!inst)
        return NULL;
    inst->environment = environment;
    inst->log_message = log_message;
    tf_init_model(&inst->model, inst, log_to_host, logging_on);
    return inst;
}

void fmi3FreeInstance(fmi3Instance instance) { free(instance); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean tolerance_defined, fmi3Float64 tolerance,
                                       fmi3Float64 start, fmi3Boolean stop_defined, fmi3Float64 stop)
{
    (void)instance; (void)tolerance_defined; (void)tolerance; (void)start; (void)stop_defined; (void)stop;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    return (fmi3Status)tf_initialize(&((Instance *)instance)->model);
}

fmi3Status fmi3Terminate(fmi3Instance instance) { (void)instance; return fmi3OK; }

fmi3Status fmi3Reset(fmi3Instance instance)
{
    Instance *inst = (Instance *)instance;
    tf_reset_model(&inst->model);
    inst->terminated = 0;
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 t, fmi3Float64 h, fmi3Boolean no_set_prior,
                      fmi3Boolean *event_handling_needed, fmi3Boolean *terminate_simulation,
                      fmi3Boolean *early_return, fmi3Float64 *last_successful_time)
{
    Instance *inst = (Instance *)instance;
    int terminate = 0;
    double end_time = t + h;
    TfStatus status;
    (void)no_set_prior;
    *event_handling_needed = fmi3False;
    *early_return = fmi3False;
    *terminate_simulation = fmi3False;
    *last_successful_time = t;
    if (inst->terminated) {
        tf_log(&inst->model, TF_ERROR, "fmi3DoStep: the simulation was terminated");
        return fmi3Error;
    }
    status = tf_do_step(&inst->model, t, h, &terminate, &end_time);
    inst->model.step_count++;
    if (terminate) {            /* FMI 3: the step is completed, then terminateSimulation */
        inst->terminated = 1;
        *terminate_simulation = fmi3True;
        *last_successful_time = t + h;
        return fmi3OK;
    }
    *last_successful_time = t + h;
    return (fmi3Status)status;
}

/* ---------------------------------------------------------------- not supported by the test FMUs */
#define REFUSED(i) do { if (i) tf_log(&((Instance *)(i))->model, TF_ERROR, "%s is not supported", __func__); \
                        return fmi3Error; } while (0)

fmi3Status fmi3EnterEventMode(fmi3Instance i) { REFUSED(i); }
fmi3Status fmi3EnterStepMode(fmi3Instance i) { REFUSED(i); }
fmi3Status fmi3GetClock(fmi3Instance i, const fmi3ValueReference vr[], size_t n, fmi3Clock v[])
{ (void)vr; (void)n; (void)v; REFUSED(i); }
fmi3Status fmi3SetClock(fmi3Instance i, const fmi3ValueReference vr[], size_t n, const fmi3Clock v[])
{ (void)vr; (void)n; (void)v; REFUSED(i); }
fmi3Status fmi3GetIntervalDecimal(fmi3Instance i, const fmi3ValueReference vr[], size_t n, fmi3Float64 v[],
                                  fmi3IntervalQualifier q[])
{ (void)vr; (void)n; (void)v; (void)q; REFUSED(i); }
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance i, fmi3Boolean *a, fmi3Boolean *b, fmi3Boolean *c, fmi3Boolean *d,
                                    fmi3Boolean *e, fmi3Float64 *f)
{ (void)a; (void)b; (void)c; (void)d; (void)e; (void)f; REFUSED(i); }
#include "fmi3_refused.inc"
