/* FMI 2.0 Co-Simulation glue of the test FMUs (Model Exchange and state functions refused). */
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "testfmu.h"

typedef struct {
    TfModel model;
    fmi2CallbackFunctions callbacks;
    char name[128];
    double time;
    int terminated;
    double last_time;
} Instance;

static void log_to_host(TfModel *model, TfStatus status, const char *category, const char *message)
{
    Instance *inst = (Instance *)model->host;
    if (inst->callbacks.logger)   /* the logger takes a format: pass the text as an argument */
        inst->callbacks.logger(inst->callbacks.componentEnvironment, inst->name, (fmi2Status)status, category,
                               "%s", message);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String categories[])
{
    (void)n; (void)categories;
    ((Instance *)c)->model.logging_on = on;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *callbacks, fmi2Boolean visible, fmi2Boolean logging_on)
{
    Instance *inst;
    (void)guid; (void)resources; (void)visible;
    if (type != fmi2CoSimulation || !callbacks)
        return NULL;
    inst = (Instance *)calloc(1, sizeof *inst);
    if (!inst)
        return NULL;
    inst->callbacks = *callbacks;
    strncpy(inst->name, name ? name : "", sizeof inst->name - 1);
    tf_init_model(&inst->model, inst, log_to_host, logging_on);
    return inst;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolerance_defined, fmi2Real tolerance,
                               fmi2Real start, fmi2Boolean stop_defined, fmi2Real stop)
{
    (void)tolerance_defined; (void)tolerance; (void)stop_defined; (void)stop;
    ((Instance *)c)->time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    return (fmi2Status)tf_initialize(&inst->model);
}
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    tf_reset_model(&inst->model);
    inst->terminated = 0;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real values[])
{
    for (size_t i = 0; i < n; i++) {
        TfValue *v = tf_value(&((Instance *)c)->model, vr[i], 0, "fmi2GetReal");
        if (!v || v->type != TF_FLOAT64) return fmi2Error;
        values[i] = v->real;
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer values[])
{
    for (size_t i = 0; i < n; i++) {
        TfValue *v = tf_value(&((Instance *)c)->model, vr[i], 0, "fmi2GetInteger");
        if (!v || (v->type != TF_INT32 && v->type != TF_ENUMERATION)) return fmi2Error;
        values[i] = (fmi2Integer)v->integer;
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean values[])
{
    for (size_t i = 0; i < n; i++) {
        TfValue *v = tf_value(&((Instance *)c)->model, vr[i], 0, "fmi2GetBoolean");
        if (!v || v->type != TF_BOOLEAN) return fmi2Error;
        values[i] = v->boolean ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String values[])
{
    for (size_t i = 0; i < n; i++) {
        TfValue *v = tf_value(&((Instance *)c)->model, vr[i], 0, "fmi2GetString");
        if (!v || v->type != TF_STRING) return fmi2Error;
        values[i] = v->text;
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real values[])
{
    for (size_t i = 0; i < n; i++) {
        TfValue *v = tf_value(&((Instance *)c)->model, vr[i], 1, "fmi2SetReal");
        if (!v || v->type != TF_FLOAT64) return fmi2Error;
        v->real = values[i];
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer values[])
{
    for (size_t i = 0; i < n; i++) {
        TfValue *v = tf_value(&((Instance *)c)->model, vr[i], 1, "fmi2SetInteger");
        if (!v || (v->type != TF_INT32 && v->type != TF_ENUMERATION)) return fmi2Error;
        v->integer = values[i];
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean values[])
{
    for (size_t i = 0; i < n; i++) {
        TfValue *v = tf_value(&((Instance *)c)->model, vr[i], 1, "fmi2SetBoolean");
        if (!v || v->type != TF_BOOLEAN) return fmi2Error;
        v->boolean = values[i] != fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String values[])
{
    for (size_t i = 0; i < n; i++) {
        TfValue *v = tf_value(&((Instance *)c)->model, vr[i], 1, "fmi2SetString");
        if (!v || v->type != TF_STRING || !values[i] || strlen(values[i]) >= TF_TEXT) return fmi2Error;
        strcpy(v->text, values[i]);
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_set_prior)
{
    Instance *inst = (Instance *)c;
    int terminate = 0;
    double end_time = t + h;
    TfStatus status;
    (void)no_set_prior;
    if (inst->terminated) {
        tf_log(&inst->model, TF_ERROR, "fmi2DoStep: the simulation was terminated at t=%g", inst->last_time);
        return fmi2Error;
    }
    status = tf_do_step(&inst->model, t, h, &terminate, &end_time);
    inst->model.step_count++;
    if (terminate) {            /* FMI 2: fmi2Discard, fmi2Terminated, fmi2LastSuccessfulTime */
        inst->terminated = 1;
        inst->last_time = end_time;
        return fmi2Discard;
    }
    inst->time = t + h;
    return (fmi2Status)status;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    (void)c; (void)s; *value = fmi2OK;
    return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    Instance *inst = (Instance *)c;
    if (s != fmi2LastSuccessfulTime) return fmi2Discard;
    *value = inst->terminated ? inst->last_time : inst->time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)c; (void)s; (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    if (s != fmi2Terminated) return fmi2Discard;
    *value = ((Instance *)c)->terminated ? fmi2True : fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)c; (void)s; (void)value;
    return fmi2Discard;
}

/* ---------------------------------------------------------------- not supported by the test FMUs */
#define REFUSED(c) do { tf_log(&((Instance *)(c))->model, TF_ERROR, "%s is not supported", __func__); \
                        return fmi2Error; } while (0)

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; REFUSED(c); }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)s; REFUSED(c); }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; REFUSED(c); }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) { (void)s; (void)n; REFUSED(c); }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n)
{ (void)s; (void)b; (void)n; REFUSED(c); }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s)
{ (void)s; (void)b; (void)n; REFUSED(c); }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[], fmi2Real dz[])
{ (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz; REFUSED(c); }
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[])
{ (void)vr; (void)n; (void)order; (void)value; REFUSED(c); }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real value[])
{ (void)vr; (void)n; (void)order; (void)value; REFUSED(c); }
fmi2Status fmi2CancelStep(fmi2Component c) { REFUSED(c); }
fmi2Status fmi2EnterEventMode(fmi2Component c) { REFUSED(c); }
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *e) { (void)e; REFUSED(c); }
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { REFUSED(c); }
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean n, fmi2Boolean *e, fmi2Boolean *t)
{ (void)n; (void)e; (void)t; REFUSED(c); }
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) { (void)t; REFUSED(c); }
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t n) { (void)x; (void)n; REFUSED(c); }
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real d[], size_t n) { (void)d; (void)n; REFUSED(c); }
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real e[], size_t n) { (void)e; (void)n; REFUSED(c); }
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t n) { (void)x; (void)n; REFUSED(c); }
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t n) { (void)x; (void)n; REFUSED(c); }
