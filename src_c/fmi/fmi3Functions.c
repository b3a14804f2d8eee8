/* FMI 3.0 Co-Simulation adapter over the shared instance core (instance.c). Every FMI 3 function is exported
 * (importers look all of them up); the ones this FMU does not support return fmi3Error with a message. */
#include "fmi3Functions.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fmi/instance.h"

typedef enum {
    F_SetDebugLogging, F_EnterInitializationMode, F_ExitInitializationMode, F_EnterEventMode, F_Terminate, F_Reset,
    F_Get, F_Set, F_FMUState, F_EnterConfigurationMode, F_ExitConfigurationMode, F_EnterStepMode, F_DoStep,
    F_UpdateDiscreteStates, F_Clock, F_Interval, F_Unsupported, F_COUNT
} Fmi3Function;

/* FMI3_ARRAYS 1 (default): vectors are FMI 3 arrays addressed by their first value reference. 0 (fmubuild
 * --fmi3-scalar, for importers without array support): every element is a scalar variable q[1], q[2], ... with
 * its own value reference, as in FMI 2; then each value reference takes exactly one value. */
#ifndef FMI3_ARRAYS
#define FMI3_ARRAYS 1
#endif
#if FMI3_ARRAYS
#define SCALARS_MATCH(inst, nvr, nValues, function) 1
#else
#define SCALARS_MATCH(inst, nvr, nValues, function) scalars_match(inst, nvr, nValues, function)
static int scalars_match(ModelInstance *inst, size_t nvr, size_t nValues, const char *function)
{
    if (nvr == nValues) return 1;
    fmu_log_error(inst, "%s: %zu values given for %zu scalar value references", function, nValues, nvr);
    return 0;
}
#endif

#define ALL_BUT_FATAL (STATE_ANY & ~STATE_FATAL)
#define VALUES_READABLE (STATE_INITIALIZATION | STATE_STEP | STATE_TERMINATED | STATE_ERROR | STATE_EVENT)
/* Event Mode only with MODEL_HAS_EVENT_MODE (LS-BUS FMUs, hasEventMode="true"; eventModeUsed); Configuration
 * Mode only with structural parameters. */
#if MODEL_HAS_EVENT_MODE
#define EVENT_STATES STATE_EVENT
#define ENTER_EVENT_FROM STATE_STEP
#else
#define EVENT_STATES 0u
#define ENTER_EVENT_FROM 0u
#endif
#define CONFIGURABLE (MODEL_NUM_STRUCTURAL > 0 ? STATE_INSTANTIATED : 0u)
#define CONFIGURING (MODEL_NUM_STRUCTURAL > 0 ? STATE_CONFIGURATION : 0u)

/* The call sequence as data: the states in which each function may be called. */
static const struct { const char *name; unsigned allowed; } CALLS[F_COUNT] = {
    [F_SetDebugLogging]         = {"fmi3SetDebugLogging", ALL_BUT_FATAL},
    [F_EnterInitializationMode] = {"fmi3EnterInitializationMode", STATE_INSTANTIATED},
    [F_ExitInitializationMode]  = {"fmi3ExitInitializationMode", STATE_INITIALIZATION},
    [F_EnterEventMode]          = {"fmi3EnterEventMode", ENTER_EVENT_FROM},
    [F_Terminate]               = {"fmi3Terminate", STATE_STEP | EVENT_STATES},
    [F_Reset]                   = {"fmi3Reset", ALL_BUT_FATAL},
    [F_Get]                     = {"fmi3Get", VALUES_READABLE},
    [F_Set]                     = {"fmi3Set", ALL_BUT_FATAL},   /* per-variable rules in instance_set */
    [F_FMUState]                = {"fmi3FMUState", ALL_BUT_FATAL},
    [F_EnterConfigurationMode]  = {"fmi3EnterConfigurationMode", CONFIGURABLE},
    [F_ExitConfigurationMode]   = {"fmi3ExitConfigurationMode", CONFIGURING},
    [F_EnterStepMode]           = {"fmi3EnterStepMode", EVENT_STATES},
    [F_DoStep]                  = {"fmi3DoStep", STATE_STEP},
    [F_UpdateDiscreteStates]    = {"fmi3UpdateDiscreteStates", EVENT_STATES},
    [F_Clock]                   = {"fmi3GetClock/fmi3SetClock", EVENT_STATES},
    [F_Interval]                = {"fmi3GetIntervalDecimal", EVENT_STATES | (EVENT_STATES ? STATE_INITIALIZATION : 0u)},
    [F_Unsupported]             = {"fmi3", ALL_BUT_FATAL},
};

/* the state check inline (most calls pass it); instance_check_state only to log a refused call */
#define BEGIN(function)                                                                \
    ModelInstance *inst = (ModelInstance *)instance;                                  \
    if (!inst) return fmi3Error;                                                       \
    if (!(inst->s.state & CALLS[function].allowed) &&                                  \
        instance_check_state(inst, CALLS[function].allowed, CALLS[function].name))     \
        return fmi3Error

#define UNSUPPORTED(fname, why)                                       \
    do {                                                              \
        ModelInstance *inst_ = (ModelInstance *)instance;             \
        if (inst_) fmu_log_error(inst_, "%s: %s", fname, why);        \
        return fmi3Error;                                             \
    } while (0)

typedef struct {
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback log_message;
} Fmi3AdapterData;

static fmi3Status to_fmi3(Status s)
{
    return (fmi3Status)s;   /* same order: OK, Warning, Discard, Error, Fatal */
}

static void log_sink(ModelInstance *inst, Status status, const char *category, const char *message)
{
    Fmi3AdapterData *a = (Fmi3AdapterData *)inst->adapter_data;
    if (a && a->log_message) a->log_message(a->environment, (fmi3Status)status, category, message);
}

static void *alloc_memory(ModelInstance *inst, size_t size)
{
    (void)inst;
    return calloc(1, size);
}

static void free_memory(ModelInstance *inst, void *ptr)
{
    (void)inst;
    free(ptr);
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    size_t i;
    BEGIN(F_SetDebugLogging);
    for (i = 0; i < nCategories; i++) {
        if (!categories[i] || (strcmp(categories[i], "logEvents") && strcmp(categories[i], "logStatusWarning")
                               && strcmp(categories[i], "logStatusError"))) {
            fmu_log_error(inst, "fmi3SetDebugLogging: unknown log category \"%s\"", categories[i] ? categories[i] : "(null)");
            return fmi3Error;
        }
    }
    inst->logging_on = loggingOn ? 1 : 0;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                               "fmi3InstantiateModelExchange: this FMU supports Co-Simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate)
{
    Fmi3AdapterData *a;
    ModelInstance *inst;
    (void)resourcePath; (void)visible; (void)earlyReturnAllowed; (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables; (void)intermediateUpdate;
    if (!instantiationToken || strcmp(instantiationToken, MODEL_GUID) != 0 || (eventModeUsed && !MODEL_HAS_EVENT_MODE)) {
        if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                                   eventModeUsed ? "fmi3InstantiateCoSimulation: event mode is not supported"
                                                 : "fmi3InstantiateCoSimulation: instantiationToken does not match");
        return NULL;
    }
    a = (Fmi3AdapterData *)calloc(1, sizeof *a);
    if (!a) return NULL;
    a->environment = instanceEnvironment;
    a->log_message = logMessage;
    inst = instance_new(instanceName, log_sink, alloc_memory, free_memory, a);
    if (!inst) {
        free(a);
        return NULL;
    }
    inst->logging_on = loggingOn ? 1 : 0;
    inst->event_mode_used = eventModeUsed ? 1 : 0;
    return inst;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                               "fmi3InstantiateScheduledExecution: this FMU supports Co-Simulation only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance)
{
    ModelInstance *inst = (ModelInstance *)instance;
    if (!inst) return;
    free(inst->adapter_data);
    instance_delete(inst);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    BEGIN(F_EnterInitializationMode);
    (void)toleranceDefined;
    (void)tolerance;
    if (!isfinite(startTime) || (stopTimeDefined && !(stopTime >= startTime))) {
        fmu_log_error(inst, "fmi3EnterInitializationMode: invalid start time %g or stop time %g", startTime, stopTime);
        return fmi3Error;
    }
    return to_fmi3(instance_enter_initialization(inst, startTime));
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    BEGIN(F_ExitInitializationMode);
    return to_fmi3(instance_exit_initialization(inst, CALLS[F_ExitInitializationMode].name));
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    BEGIN(F_EnterEventMode);
    if (!inst->event_mode_used) {
        fmu_log_error(inst, "fmi3EnterEventMode: the FMU was instantiated with eventModeUsed = false");
        return fmi3Error;
    }
    inst->s.state = STATE_EVENT;
    inst->s.outputs_dirty = 1;   /* outputs of the event are computed from the inputs set in it */
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    BEGIN(F_Terminate);
    return to_fmi3(instance_terminate(inst));
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    BEGIN(F_Reset);
    instance_reset(inst);
    return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 values[],
                          size_t nValues)
{
    BEGIN(F_Get);
    if (!SCALARS_MATCH(inst, nvr, nValues, "fmi3GetFloat64")) return fmi3Error;
    return to_fmi3(instance_get(inst, TYPE_FLOAT64, vr, nvr, values, nValues, FMI3_ARRAYS, "fmi3GetFloat64"));
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues)
{
    BEGIN(F_Set);
    if (!SCALARS_MATCH(inst, nvr, nValues, "fmi3SetFloat64")) return fmi3Error;
    return to_fmi3(instance_set(inst, TYPE_FLOAT64, vr, nvr, values, nValues, FMI3_ARRAYS, "fmi3SetFloat64"));
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Int32 values[],
                        size_t nValues)
{
    BEGIN(F_Get);
    if (!SCALARS_MATCH(inst, nvr, nValues, "fmi3GetInt32")) return fmi3Error;
    return to_fmi3(instance_get(inst, TYPE_INT32, vr, nvr, values, nValues, FMI3_ARRAYS, "fmi3GetInt32"));
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 values[],
                        size_t nValues)
{
    BEGIN(F_Set);
    if (!SCALARS_MATCH(inst, nvr, nValues, "fmi3SetInt32")) return fmi3Error;
    return to_fmi3(instance_set(inst, TYPE_INT32, vr, nvr, values, nValues, FMI3_ARRAYS, "fmi3SetInt32"));
}

/* fmi3Boolean is a C bool, the core exchanges int: convert one value reference at a time. */
#define BOOL_CHUNK 64
fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Boolean values[],
                          size_t nValues)
{
    int buffer[BOOL_CHUNK];
    size_t i, k, out = 0;
    BEGIN(F_Get);
    if (nvr > 0 && (!vr || !values)) return fmi3Error;
    for (i = 0; i < nvr; i++) {
        size_t n;
        if (instance_get(inst, TYPE_BOOLEAN, &vr[i], 1, buffer, BOOL_CHUNK, 0, "fmi3GetBoolean")) return fmi3Error;
        n = 1;   /* Boolean variables of these FMUs are scalars */
        for (k = 0; k < n; k++, out++) {
            if (out >= nValues) return fmi3Error;
            values[out] = buffer[k] != 0;
        }
    }
    return out == nValues ? fmi3OK : fmi3Error;
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Boolean values[], size_t nValues)
{
    int buffer[BOOL_CHUNK];
    size_t i;
    BEGIN(F_Set);
    if (nvr > 0 && (!vr || !values)) return fmi3Error;
    if (nvr != nValues || nvr > BOOL_CHUNK) {
        fmu_log_error(inst, "fmi3SetBoolean: %zu values for %zu scalar Boolean variables", nValues, nvr);
        return fmi3Error;
    }
    for (i = 0; i < nvr; i++) buffer[i] = values[i] ? 1 : 0;
    return to_fmi3(instance_set(inst, TYPE_BOOLEAN, vr, nvr, buffer, nvr, 0, "fmi3SetBoolean"));
}

/* Types this FMU has no variables of: only empty calls succeed. */
#define NO_VARIABLES_GET(fname, T)                                                                         \
    fmi3Status fname(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, T values[],         \
                     size_t nValues)                                                                       \
    {                                                                                                      \
        BEGIN(F_Get);                                                                                      \
        (void)values; (void)nValues;                                                                       \
        if (nvr == 0) return fmi3OK;                                                                       \
        fmu_log_error(inst, "%s: unknown value reference %u (no variables of this type)", #fname, vr ? vr[0] : 0u); \
        return fmi3Error;                                                                                  \
    }
#define NO_VARIABLES_SET(fname, T)                                                                         \
    fmi3Status fname(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const T values[],   \
                     size_t nValues)                                                                       \
    {                                                                                                      \
        BEGIN(F_Set);                                                                                      \
        (void)values; (void)nValues;                                                                       \
        if (nvr == 0) return fmi3OK;                                                                       \
        fmu_log_error(inst, "%s: unknown value reference %u (no variables of this type)", #fname, vr ? vr[0] : 0u); \
        return fmi3Error;                                                                                  \
    }

NO_VARIABLES_GET(fmi3GetFloat32, fmi3Float32)
NO_VARIABLES_GET(fmi3GetInt8, fmi3Int8)
NO_VARIABLES_GET(fmi3GetUInt8, fmi3UInt8)
NO_VARIABLES_GET(fmi3GetInt16, fmi3Int16)
NO_VARIABLES_GET(fmi3GetUInt16, fmi3UInt16)
NO_VARIABLES_GET(fmi3GetUInt32, fmi3UInt32)
NO_VARIABLES_GET(fmi3GetInt64, fmi3Int64)
NO_VARIABLES_GET(fmi3GetUInt64, fmi3UInt64)
NO_VARIABLES_GET(fmi3GetString, fmi3String)
NO_VARIABLES_SET(fmi3SetFloat32, fmi3Float32)
NO_VARIABLES_SET(fmi3SetInt8, fmi3Int8)
NO_VARIABLES_SET(fmi3SetUInt8, fmi3UInt8)
NO_VARIABLES_SET(fmi3SetInt16, fmi3Int16)
NO_VARIABLES_SET(fmi3SetUInt16, fmi3UInt16)
NO_VARIABLES_SET(fmi3SetUInt32, fmi3UInt32)
NO_VARIABLES_SET(fmi3SetInt64, fmi3Int64)
NO_VARIABLES_SET(fmi3SetUInt64, fmi3UInt64)
NO_VARIABLES_SET(fmi3SetString, fmi3String)

#if MODEL_NUM_TERMINALS
fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[],
                         fmi3Binary values[], size_t nValues)
{
    BEGIN(F_Get);
    return to_fmi3(instance_get_binary(inst, vr, nvr, valueSizes, values, nValues, "fmi3GetBinary"));
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues)
{
    BEGIN(F_Set);
    return to_fmi3(instance_set_binary(inst, vr, nvr, valueSizes, values, nValues, "fmi3SetBinary"));
}

/* fmi3Clock is a C bool, the core exchanges int */
fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[])
{
    int buffer[BOOL_CHUNK];
    size_t i;
    BEGIN(F_Clock);
    if (nvr > BOOL_CHUNK || (nvr > 0 && !values)) {
        fmu_log_error(inst, "fmi3GetClock: %zu clocks in one call (at most %d), or NULL values", nvr, BOOL_CHUNK);
        return fmi3Error;
    }
    if (instance_get_clock(inst, vr, nvr, buffer, "fmi3GetClock")) return fmi3Error;
    for (i = 0; i < nvr; i++) values[i] = buffer[i] ? fmi3ClockActive : fmi3ClockInactive;
    return fmi3OK;
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[])
{
    int buffer[BOOL_CHUNK];
    size_t i;
    BEGIN(F_Clock);
    if (nvr > BOOL_CHUNK || (nvr > 0 && !values)) {
        fmu_log_error(inst, "fmi3SetClock: %zu clocks in one call (at most %d), or NULL values", nvr, BOOL_CHUNK);
        return fmi3Error;
    }
    for (i = 0; i < nvr; i++) buffer[i] = values[i] ? 1 : 0;
    return to_fmi3(instance_set_clock(inst, vr, nvr, buffer, "fmi3SetClock"));
}
#else
fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[],
                         fmi3Binary values[], size_t nValues)
{
    BEGIN(F_Get);
    (void)valueSizes; (void)values; (void)nValues;
    if (nvr == 0) return fmi3OK;
    fmu_log_error(inst, "fmi3GetBinary: unknown value reference %u (no Binary variables)", vr ? vr[0] : 0u);
    return fmi3Error;
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues)
{
    BEGIN(F_Set);
    (void)valueSizes; (void)values; (void)nValues;
    if (nvr == 0) return fmi3OK;
    fmu_log_error(inst, "fmi3SetBinary: unknown value reference %u (no Binary variables)", vr ? vr[0] : 0u);
    return fmi3Error;
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[])
{
    (void)vr; (void)nvr; (void)values;
    UNSUPPORTED("fmi3GetClock", "this FMU has no clocks");
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[])
{
    (void)vr; (void)nvr; (void)values;
    UNSUPPORTED("fmi3SetClock", "this FMU has no clocks");
}
#endif

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference vr, size_t *n)
{
    (void)vr; (void)n;
    UNSUPPORTED("fmi3GetNumberOfVariableDependencies", "dependencies are given in modelDescription.xml only");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies)
{
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
    (void)dependencyKinds; (void)nDependencies;
    UNSUPPORTED("fmi3GetVariableDependencies", "dependencies are given in modelDescription.xml only");
}

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    BEGIN(F_FMUState);
    return to_fmi3(instance_get_state(inst, (void **)FMUState));
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState)
{
    BEGIN(F_FMUState);
    return to_fmi3(instance_set_state(inst, FMUState, "fmi3SetFMUState"));
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    BEGIN(F_FMUState);
    if (FMUState) {
        instance_free_state(inst, *FMUState);
        *FMUState = NULL;
    }
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size)
{
    BEGIN(F_FMUState);
    (void)FMUState;
    if (!size) return fmi3Error;
    *size = instance_serialized_size();
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size)
{
    BEGIN(F_FMUState);
    return to_fmi3(instance_serialize(inst, FMUState, (unsigned char *)serializedState, size, "fmi3SerializeFMUState"));
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState)
{
    BEGIN(F_FMUState);
    return to_fmi3(instance_deserialize(inst, (const unsigned char *)serializedState, size, (void **)FMUState,
                                        "fmi3DeserializeFMUState"));
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                        size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
                                        const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[],
                                        size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    UNSUPPORTED("fmi3GetDirectionalDerivative", "not provided (providesDirectionalDerivatives=false)");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    UNSUPPORTED("fmi3GetAdjointDerivative", "not provided (providesAdjointDerivatives=false)");
}

#if MODEL_NUM_STRUCTURAL
fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance)
{
    BEGIN(F_EnterConfigurationMode);
    inst->s.state = STATE_CONFIGURATION;
    return fmi3OK;
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance)
{
    BEGIN(F_ExitConfigurationMode);
    inst->s.state = STATE_INSTANTIATED;
    inst->s.outputs_dirty = 1;
    return fmi3OK;
}
#else
fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance)
{
    UNSUPPORTED("fmi3EnterConfigurationMode", "this FMU has no structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance)
{
    UNSUPPORTED("fmi3ExitConfigurationMode", "this FMU has no structural parameters");
}
#endif

#if MODEL_HAS_EVENT_MODE
fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[])
{
    size_t i;
    BEGIN(F_Interval);
    if (nvr > 0 && (!vr || !intervals || !qualifiers)) {
        fmu_log_error(inst, "fmi3GetIntervalDecimal: NULL argument");
        return fmi3Error;
    }
    for (i = 0; i < nvr; i++) {
        int qualifier = 0;
        const VariableInfo *v = instance_clock(inst, vr[i], "fmi3GetIntervalDecimal");
        if (!v) return fmi3Error;
        if (instance_refresh(inst, "fmi3GetIntervalDecimal") >= STATUS_ERROR) return fmi3Error;
        if (model_clock_interval(inst, vr[i], &intervals[i], &qualifier) >= STATUS_ERROR) return fmi3Error;
        qualifiers[i] = qualifier == 2 ? fmi3IntervalChanged : qualifier == 1 ? fmi3IntervalUnchanged
                                                                             : fmi3IntervalNotYetKnown;
    }
    return fmi3OK;
}
#else
fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[])
{
    (void)vr; (void)nvr; (void)intervals; (void)qualifiers;
    UNSUPPORTED("fmi3GetIntervalDecimal", "this FMU has no clocks");
}
#endif

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                   fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[])
{
    (void)vr; (void)nvr; (void)counters; (void)resolutions; (void)qualifiers;
    UNSUPPORTED("fmi3GetIntervalFraction", "this FMU has no clocks");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               fmi3Float64 shifts[])
{
    (void)vr; (void)nvr; (void)shifts;
    UNSUPPORTED("fmi3GetShiftDecimal", "this FMU has no clocks");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                fmi3UInt64 counters[], fmi3UInt64 resolutions[])
{
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    UNSUPPORTED("fmi3GetShiftFraction", "this FMU has no clocks");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  const fmi3Float64 intervals[])
{
    (void)vr; (void)nvr; (void)intervals;
    UNSUPPORTED("fmi3SetIntervalDecimal", "this FMU has no clocks");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    UNSUPPORTED("fmi3SetIntervalFraction", "this FMU has no clocks");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               const fmi3Float64 shifts[])
{
    (void)vr; (void)nvr; (void)shifts;
    UNSUPPORTED("fmi3SetShiftDecimal", "this FMU has no clocks");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    UNSUPPORTED("fmi3SetShiftFraction", "this FMU has no clocks");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance)
{
    UNSUPPORTED("fmi3EvaluateDiscreteStates", "no Event Mode in this Co-Simulation FMU");
}

#if MODEL_HAS_EVENT_MODE
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined, fmi3Float64 *nextEventTime)
{
    BEGIN(F_UpdateDiscreteStates);
    if (!discreteStatesNeedUpdate || !terminateSimulation || !nominalsOfContinuousStatesChanged ||
        !valuesOfContinuousStatesChanged || !nextEventTimeDefined || !nextEventTime) {
        fmu_log_error(inst, "fmi3UpdateDiscreteStates: NULL output argument");
        return fmi3Error;
    }
    *discreteStatesNeedUpdate = fmi3False;
    *terminateSimulation = fmi3False;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = fmi3False;
    *nextEventTimeDefined = fmi3False;
    *nextEventTime = 0.0;
    return to_fmi3(instance_update_discrete_states(inst));
}
#else
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined, fmi3Float64 *nextEventTime)
{
    (void)discreteStatesNeedUpdate; (void)terminateSimulation; (void)nominalsOfContinuousStatesChanged;
    (void)valuesOfContinuousStatesChanged; (void)nextEventTimeDefined; (void)nextEventTime;
    UNSUPPORTED("fmi3UpdateDiscreteStates", "no Event Mode in this Co-Simulation FMU");
}
#endif

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance)
{
    UNSUPPORTED("fmi3EnterContinuousTimeMode", "Model Exchange is not supported");
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    UNSUPPORTED("fmi3CompletedIntegratorStep", "Model Exchange is not supported");
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{
    (void)time;
    UNSUPPORTED("fmi3SetTime", "Model Exchange is not supported");
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates)
{
    (void)continuousStates; (void)nContinuousStates;
    UNSUPPORTED("fmi3SetContinuousStates", "Model Exchange is not supported");
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates)
{
    (void)derivatives; (void)nContinuousStates;
    UNSUPPORTED("fmi3GetContinuousStateDerivatives", "Model Exchange is not supported");
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators)
{
    (void)eventIndicators; (void)nEventIndicators;
    UNSUPPORTED("fmi3GetEventIndicators", "Model Exchange is not supported");
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates)
{
    (void)continuousStates; (void)nContinuousStates;
    UNSUPPORTED("fmi3GetContinuousStates", "Model Exchange is not supported");
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates)
{
    (void)nominals; (void)nContinuousStates;
    UNSUPPORTED("fmi3GetNominalsOfContinuousStates", "Model Exchange is not supported");
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators)
{
    (void)nEventIndicators;
    UNSUPPORTED("fmi3GetNumberOfEventIndicators", "Model Exchange is not supported");
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates)
{
    (void)nContinuousStates;
    UNSUPPORTED("fmi3GetNumberOfContinuousStates", "Model Exchange is not supported");
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance)
{
    BEGIN(F_EnterStepMode);
    instance_enter_step_mode(inst);
    return fmi3OK;
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 order[], fmi3Float64 values[], size_t nValues)
{
    (void)vr; (void)nvr; (void)order; (void)values; (void)nValues;
    UNSUPPORTED("fmi3GetOutputDerivatives", "not provided (maxOutputDerivativeOrder=0)");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime)
{
    Status status;
    BEGIN(F_DoStep);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime) {
        fmu_log_error(inst, "fmi3DoStep: NULL output argument");
        return fmi3Error;
    }
    status = instance_do_step(inst, currentCommunicationPoint, communicationStepSize, "fmi3DoStep");
#if MODEL_HAS_EVENT_MODE
    *eventHandlingNeeded = status < STATUS_ERROR && inst->event_mode_used && model_event_needed(inst);
#else
    *eventHandlingNeeded = fmi3False;
#endif
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = inst->s.time;
    return to_fmi3(status);
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime)
{
    (void)clockReference; (void)activationTime;
    UNSUPPORTED("fmi3ActivateModelPartition", "Scheduled Execution is not supported");
}
