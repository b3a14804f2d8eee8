/* FMI 2.0 Co-Simulation adapter over the shared instance core (instance.c). */
#include "fmi2Functions.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fmi/instance.h"

/* The call sequence as data: the states in which each function may be called. */
typedef enum {
    F_SetDebugLogging, F_SetupExperiment, F_EnterInitializationMode, F_ExitInitializationMode, F_Terminate,
    F_Reset, F_Get, F_Set, F_GetFMUstate, F_SetFMUstate, F_FreeFMUstate, F_SerializedFMUstateSize,
    F_SerializeFMUstate, F_DeSerializeFMUstate, F_GetDirectionalDerivative, F_SetRealInputDerivatives,
    F_GetRealOutputDerivatives, F_DoStep, F_CancelStep, F_GetStatus, F_COUNT
} Fmi2Function;

#define ALL_BUT_FATAL (STATE_ANY & ~STATE_FATAL)
#define VALUES_READABLE (STATE_INITIALIZATION | STATE_STEP | STATE_TERMINATED | STATE_ERROR)

static const struct { const char *name; unsigned allowed; } CALLS[F_COUNT] = {
    [F_SetDebugLogging]          = {"fmi2SetDebugLogging", ALL_BUT_FATAL},
    [F_SetupExperiment]          = {"fmi2SetupExperiment", STATE_INSTANTIATED},
    [F_EnterInitializationMode]  = {"fmi2EnterInitializationMode", STATE_INSTANTIATED},
    [F_ExitInitializationMode]   = {"fmi2ExitInitializationMode", STATE_INITIALIZATION},
    [F_Terminate]                = {"fmi2Terminate", STATE_STEP},
    [F_Reset]                    = {"fmi2Reset", ALL_BUT_FATAL},
    [F_Get]                      = {"fmi2Get", VALUES_READABLE},
    [F_Set]                      = {"fmi2Set", ALL_BUT_FATAL},   /* per-variable rules in instance_set */
    [F_GetFMUstate]              = {"fmi2GetFMUstate", ALL_BUT_FATAL},
    [F_SetFMUstate]              = {"fmi2SetFMUstate", ALL_BUT_FATAL},
    [F_FreeFMUstate]             = {"fmi2FreeFMUstate", ALL_BUT_FATAL},
    [F_SerializedFMUstateSize]   = {"fmi2SerializedFMUstateSize", ALL_BUT_FATAL},
    [F_SerializeFMUstate]        = {"fmi2SerializeFMUstate", ALL_BUT_FATAL},
    [F_DeSerializeFMUstate]      = {"fmi2DeSerializeFMUstate", ALL_BUT_FATAL},
    [F_GetDirectionalDerivative] = {"fmi2GetDirectionalDerivative", STATE_INITIALIZATION | STATE_STEP},
    [F_SetRealInputDerivatives]  = {"fmi2SetRealInputDerivatives", STATE_INSTANTIATED | STATE_INITIALIZATION | STATE_STEP},
    [F_GetRealOutputDerivatives] = {"fmi2GetRealOutputDerivatives", STATE_STEP | STATE_TERMINATED | STATE_ERROR},
    [F_DoStep]                   = {"fmi2DoStep", STATE_STEP},
    [F_CancelStep]               = {"fmi2CancelStep", STATE_STEP},
    [F_GetStatus]                = {"fmi2GetStatus", STATE_STEP | STATE_TERMINATED | STATE_ERROR},
};

/* the state check inline (most calls pass it); instance_check_state only to log a refused call */
#define BEGIN(function)                                                            \
    ModelInstance *inst = (ModelInstance *)c;                                      \
    if (!inst) return fmi2Error;                                                   \
    if (!(inst->s.state & CALLS[function].allowed) &&                              \
        instance_check_state(inst, CALLS[function].allowed, CALLS[function].name)) \
        return fmi2Error

static fmi2Status to_fmi2(Status s)
{
    return (fmi2Status)s;   /* the enums share their order: OK, Warning, Discard, Error, Fatal */
}

typedef struct {
    fmi2CallbackFunctions callbacks;
} Fmi2AdapterData;

static void log_sink(ModelInstance *inst, Status status, const char *category, const char *message)
{
    Fmi2AdapterData *a = (Fmi2AdapterData *)inst->adapter_data;
    char escaped[2048];
    size_t i, j = 0;
    if (!a || !a->callbacks.logger) return;
    for (i = 0; message[i] && j + 2 < sizeof escaped; i++) {   /* the logger takes a printf format */
        if (message[i] == '%') escaped[j++] = '%';
        escaped[j++] = message[i];
    }
    escaped[j] = '\0';
    a->callbacks.logger(a->callbacks.componentEnvironment, inst->name, (fmi2Status)status, category, escaped);
}

static void *alloc_memory(ModelInstance *inst, size_t size)
{
    Fmi2AdapterData *a = (Fmi2AdapterData *)inst->adapter_data;
    if (a && a->callbacks.allocateMemory) return a->callbacks.allocateMemory(1, size);
    return calloc(1, size);
}

static void free_memory(ModelInstance *inst, void *ptr)
{
    Fmi2AdapterData *a = (Fmi2AdapterData *)inst->adapter_data;
    if (a && a->callbacks.freeMemory) a->callbacks.freeMemory(ptr);
    else free(ptr);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    size_t i;
    BEGIN(F_SetDebugLogging);
    for (i = 0; i < nCategories; i++) {
        if (!categories[i] || (strcmp(categories[i], "logEvents") && strcmp(categories[i], "logStatusWarning")
                               && strcmp(categories[i], "logStatusError"))) {
            fmu_log_error(inst, "fmi2SetDebugLogging: unknown log category \"%s\"", categories[i] ? categories[i] : "(null)");
            return fmi2Error;
        }
    }
    inst->logging_on = loggingOn ? 1 : 0;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    Fmi2AdapterData *a;
    ModelInstance *inst;
    const char *name = instanceName ? instanceName : "";
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions) return NULL;
    if (fmuType != fmi2CoSimulation || !fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, name, fmi2Error, "logStatusError",
                              fmuType != fmi2CoSimulation ? "fmi2Instantiate: only Co-Simulation is supported"
                                                          : "fmi2Instantiate: GUID does not match the modelDescription");
        return NULL;
    }
    a = (Fmi2AdapterData *)calloc(1, sizeof *a);
    if (!a) return NULL;
    a->callbacks = *functions;
    inst = instance_new(name, log_sink, alloc_memory, free_memory, a);
    if (!inst) {
        free(a);
        return NULL;
    }
    inst->logging_on = loggingOn ? 1 : 0;
    return inst;
}

void fmi2FreeInstance(fmi2Component c)
{
    ModelInstance *inst = (ModelInstance *)c;
    if (!inst) return;
    free(inst->adapter_data);
    instance_delete(inst);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    BEGIN(F_SetupExperiment);
    (void)toleranceDefined;
    (void)tolerance;
    if (!isfinite(startTime) || (stopTimeDefined && !(stopTime >= startTime))) {
        fmu_log_error(inst, "fmi2SetupExperiment: invalid start time %g or stop time %g", startTime, stopTime);
        return fmi2Error;
    }
    inst->s.start_time = startTime;
    inst->s.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    BEGIN(F_EnterInitializationMode);
    return to_fmi2(instance_enter_initialization(inst, inst->s.start_time));
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    BEGIN(F_ExitInitializationMode);
    return to_fmi2(instance_exit_initialization(inst, CALLS[F_ExitInitializationMode].name));
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    BEGIN(F_Terminate);
    return to_fmi2(instance_terminate(inst));
}

fmi2Status fmi2Reset(fmi2Component c)
{
    BEGIN(F_Reset);
    instance_reset(inst);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    BEGIN(F_Get);
    return to_fmi2(instance_get(inst, TYPE_FLOAT64, vr, nvr, value, nvr, 0, "fmi2GetReal"));
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    BEGIN(F_Get);
    return to_fmi2(instance_get(inst, TYPE_INT32, vr, nvr, value, nvr, 0, "fmi2GetInteger"));
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    BEGIN(F_Get);
    return to_fmi2(instance_get(inst, TYPE_BOOLEAN, vr, nvr, value, nvr, 0, "fmi2GetBoolean"));
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    BEGIN(F_Get);
    (void)vr;
    (void)value;
    if (nvr == 0) return fmi2OK;
    fmu_log_error(inst, "fmi2GetString: this FMU has no String variables (vr %u)", vr ? vr[0] : 0u);
    return fmi2Error;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    BEGIN(F_Set);
    return to_fmi2(instance_set(inst, TYPE_FLOAT64, vr, nvr, value, nvr, 0, "fmi2SetReal"));
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{
    BEGIN(F_Set);
    return to_fmi2(instance_set(inst, TYPE_INT32, vr, nvr, value, nvr, 0, "fmi2SetInteger"));
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{
    BEGIN(F_Set);
    return to_fmi2(instance_set(inst, TYPE_BOOLEAN, vr, nvr, value, nvr, 0, "fmi2SetBoolean"));
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{
    BEGIN(F_Set);
    (void)value;
    if (nvr == 0) return fmi2OK;
    fmu_log_error(inst, "fmi2SetString: this FMU has no String variables (vr %u)", vr ? vr[0] : 0u);
    return fmi2Error;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    BEGIN(F_GetFMUstate);
    return to_fmi2(instance_get_state(inst, (void **)FMUstate));
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    BEGIN(F_SetFMUstate);
    return to_fmi2(instance_set_state(inst, FMUstate, "fmi2SetFMUstate"));
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    BEGIN(F_FreeFMUstate);
    if (FMUstate) {
        instance_free_state(inst, *FMUstate);
        *FMUstate = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    BEGIN(F_SerializedFMUstateSize);
    (void)FMUstate;
    if (!size) return fmi2Error;
    *size = instance_serialized_size();
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size)
{
    BEGIN(F_SerializeFMUstate);
    return to_fmi2(instance_serialize(inst, FMUstate, (unsigned char *)serializedState, size, "fmi2SerializeFMUstate"));
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    BEGIN(F_DeSerializeFMUstate);
    return to_fmi2(instance_deserialize(inst, (const unsigned char *)serializedState, size, (void **)FMUstate,
                                        "fmi2DeSerializeFMUstate"));
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    BEGIN(F_GetDirectionalDerivative);
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    fmu_log_error(inst, "fmi2GetDirectionalDerivative: not provided (providesDirectionalDerivative=false)");
    return fmi2Error;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    BEGIN(F_SetRealInputDerivatives);
    (void)vr; (void)nvr; (void)order; (void)value;
    fmu_log_error(inst, "fmi2SetRealInputDerivatives: inputs are held constant (canInterpolateInputs=false)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    BEGIN(F_GetRealOutputDerivatives);
    (void)vr; (void)nvr; (void)order; (void)value;
    fmu_log_error(inst, "fmi2GetRealOutputDerivatives: not provided (MaxOutputDerivativeOrder=0)");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    BEGIN(F_DoStep);
    (void)noSetFMUStatePriorToCurrentPoint;
    return to_fmi2(instance_do_step(inst, currentCommunicationPoint, communicationStepSize, "fmi2DoStep"));
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    BEGIN(F_CancelStep);
    fmu_log_error(inst, "fmi2CancelStep: doStep is synchronous, there is nothing to cancel");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    BEGIN(F_GetStatus);
    (void)s;
    (void)value;
    fmu_log_error(inst, "fmi2GetStatus: doStep never returns fmi2Pending");
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    BEGIN(F_GetStatus);
    if (s != fmi2LastSuccessfulTime || !value) return fmi2Discard;
    *value = inst->s.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    BEGIN(F_GetStatus);
    (void)s;
    (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    BEGIN(F_GetStatus);
    if (s != fmi2Terminated || !value) return fmi2Discard;
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    BEGIN(F_GetStatus);
    (void)s;
    (void)value;
    return fmi2Discard;
}
