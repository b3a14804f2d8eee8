/* The contract between the shared FMI framework (instance.c, fmi2Functions.c, fmi3Functions.c) and one model.
 *
 * Each FMU provides:
 *   - model_variables.h / model_variables.c, generated from fmus/<Name>/variables.toml by fmus/fmubuild.py:
 *     the ModelData struct (one field per variable), the value-reference enum, the variable table;
 *   - binding.h: `typedef struct {...} ModelInternal;` (private state, plain data, no pointers);
 *   - binding.c: the four model_* functions below, calling the pure numerics of src_c/.
 * The framework does everything FMI: call sequence, value access and range checks, time, logging, FMU state. */
#ifndef FMI_FMU_MODEL_H
#define FMI_FMU_MODEL_H

#include <stddef.h>
#include <stdint.h>

typedef enum { STATUS_OK = 0, STATUS_WARNING = 1, STATUS_DISCARD = 2, STATUS_ERROR = 3, STATUS_FATAL = 4 } Status;

/* Binary and Clock: the members of FMI-LS-BUS network terminals (FMI 3 only, ModelData.terminal[]). */
typedef enum { TYPE_FLOAT64, TYPE_INT32, TYPE_BOOLEAN, TYPE_BINARY, TYPE_CLOCK } VariableType;
typedef enum { CAUSALITY_PARAMETER, CAUSALITY_INPUT, CAUSALITY_OUTPUT, CAUSALITY_LOCAL, CAUSALITY_INDEPENDENT,
               CAUSALITY_STRUCTURAL_PARAMETER } Causality;
typedef enum { VARIABILITY_CONSTANT, VARIABILITY_FIXED, VARIABILITY_TUNABLE, VARIABILITY_DISCRETE,
               VARIABILITY_CONTINUOUS } Variability;

/* One row of the generated variable table. Vectors occupy `dim` consecutive FMI 2 value references starting
 * at `vr`; FMI 3 addresses the whole array by `vr`. */
typedef struct {
    const char *name;
    unsigned vr;
    unsigned dim;           /* 0: scalar; n: array of n */
    VariableType type;
    Causality causality;
    Variability variability;
    size_t offset;          /* offsetof(ModelData, field) */
    double min, max;        /* valid range (inclusive) for Float64 and Int32 */
    int has_min, has_max;
    int min_exclusive;      /* strictly greater than min (masses, stiffness, inertias) */
    const double *element_min, *element_max;   /* per-element bounds of a vector, or NULL: min, max for all */
    int dim_vr;             /* FMI 3 array sized by a structural parameter: its vr (dim = the maximum); else -1 */
} VariableInfo;

typedef struct ModelInstance ModelInstance;

/* The leading size field of a generated BinaryValue (uint32_t size; uint8_t data[MODEL_BINARY_MAX_SIZE]). */
typedef struct { uint32_t size; } BinaryValueHeader;

#include "model_variables.h"   /* generated: ModelData, ValueReference, MODEL_* macros, model_variables[] */

/* Log through the importer's logger (errors and warnings always, info when debug logging is on). */
void fmu_log_error(ModelInstance *inst, const char *fmt, ...);
void fmu_log_warning(ModelInstance *inst, const char *fmt, ...);
void fmu_log_info(ModelInstance *inst, const char *fmt, ...);

/* The model data of an instance (parameters, inputs, outputs, internal state): the first member of the instance
 * (instance.h, checked in instance.c), so a cast the compiler folds into every access. */
#define fmu_data(inst) ((ModelData *)(void *)(inst))

/* ---- implemented by each model's binding.c ---- */

/* Cross-parameter checks beyond each variable's range (called on exit from initialization mode and when a
 * tunable parameter changes). Return STATUS_ERROR to refuse, STATUS_WARNING to accept with a logged warning. */
Status model_check_parameters(ModelInstance *inst);

/* Set the internal state from parameters (start of the run; may be called repeatedly in initialization mode). */
void model_initialize(ModelInstance *inst);

/* Compute outputs from the internal state and current inputs. */
void model_update_outputs(ModelInstance *inst);

/* Advance the internal state from t to t + h with the inputs held. */
Status model_do_step(ModelInstance *inst, double t, double h);

/* Only an FMU with servo_period (src_c/fmi/internal_rate.h): sample the control law at the tick t of the servo
 * clock; model_do_step then integrates with the command held until the next tick, possibly over several calls. */
Status model_servo_sample(ModelInstance *inst, double t, double period);

/* 1 while the servo holds the command of its last sample (the FMU time lies between two ticks), 0 on a tick:
 * there the next sample is due. */
int fmu_servo_holding(ModelInstance *inst);

/* 1 if the importer instantiated the FMU with eventModeUsed (FMI 3). */
int fmu_event_mode_used(ModelInstance *inst);

/* 1 while the FMU is in FMI 3 Event Mode. */
int fmu_in_event_mode(ModelInstance *inst);

/* Elements an array has now (its structural parameter's value), or its fixed dim (1 for a scalar). */
unsigned fmu_dim(const ModelData *d, const VariableInfo *v);

#if MODEL_HAS_EVENT_MODE
/* ---- FMUs with Event Mode and clocks (FMI-LS-BUS terminals), implemented by binding.c ----
 * In Event Mode the importer sets Rx_Data and input clocks, then reads outputs: the framework calls
 * model_update_outputs before a read whenever inputs changed (it must consume each clock activation once). */

/* fmi3UpdateDiscreteStates: the importer has read this event's outputs (clear delivered Tx buffers). */
Status model_update_discrete_states(ModelInstance *inst);

/* After fmi3DoStep: 1 if the FMU needs an event (a triggered output clock will tick). */
int model_event_needed(ModelInstance *inst);

/* fmi3GetIntervalDecimal of countdown clock `vr`: *qualifier 0 not yet known, 1 unchanged, 2 changed. */
Status model_clock_interval(ModelInstance *inst, unsigned vr, double *interval, int *qualifier);

/* Leaving Event Mode (fmi3EnterStepMode): the framework then deactivates every clock. */
void model_enter_step_mode(ModelInstance *inst);
#endif
#endif
