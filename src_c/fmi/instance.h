/* Version-independent core of the FMI framework: one instance, its call-sequence state, value access through the
 * generated variable table, drift-free time, logging and FMU state. fmi2Functions.c and fmi3Functions.c are thin
 * adapters over it. */
#ifndef FMI_INSTANCE_H
#define FMI_INSTANCE_H

#include "fmi/fmu_model.h"

/* Call-sequence states, as bits so that each FMI function declares its allowed states as one mask. */
enum {
    STATE_INSTANTIATED   = 1u << 0,
    STATE_INITIALIZATION = 1u << 1,
    STATE_STEP           = 1u << 2,  /* FMI 2 stepComplete, FMI 3 Step Mode */
    STATE_TERMINATED     = 1u << 3,
    STATE_ERROR          = 1u << 4,
    STATE_FATAL          = 1u << 5,
    STATE_CONFIGURATION  = 1u << 6,  /* FMI 3 Configuration Mode (structural parameters) */
    STATE_EVENT          = 1u << 7   /* FMI 3 Event Mode (eventModeUsed, MODEL_HAS_EVENT_MODE) */
};
#define STATE_ANY 0xFFu

typedef void (*LogSink)(ModelInstance *inst, Status status, const char *category, const char *message);
typedef void *(*AllocFn)(ModelInstance *inst, size_t size);
typedef void (*FreeFn)(ModelInstance *inst, void *ptr);

/* Everything a saved FMU state must restore: plain data only, so a state copy is a memcpy. */
typedef struct {
    ModelData data;
    unsigned state;
    double start_time;
    double time;          /* current communication point */
    double step_origin;   /* time = step_origin + step_count * step_size: never accumulated */
    double step_size;
    uint64_t step_count;
    uint64_t tick;        /* servo_period: the next tick of the servo clock start + tick * servo_period */
    int outputs_dirty;
} InstanceSnapshot;

struct ModelInstance {
    InstanceSnapshot s;
    char name[128];
    int logging_on;
    LogSink log_sink;     /* set by the FMI adapter */
    AllocFn alloc;
    FreeFn free_memory;
    void *adapter_data;   /* the adapter's callbacks / environment */
    int event_mode_used;  /* FMI 3 instantiated with eventModeUsed: initialization ends in Event Mode */
    /* indices into model_variables[] (filled once by instance_new): the Float64 outputs checked after every
       step, the clocks cleared on leaving Event Mode */
    int n_float_outputs, n_clocks;
    short float_outputs[MODEL_NUM_VARIABLES], clocks[MODEL_NUM_VARIABLES];
    /* the same outputs as runs of adjacent doubles in ModelData (byte offset, count): the finiteness scan */
    int n_output_runs;
    struct { size_t start; unsigned count; } output_runs[MODEL_NUM_VARIABLES];
};

ModelInstance *instance_new(const char *name, LogSink sink, AllocFn alloc, FreeFn free_memory, void *adapter_data);
void instance_delete(ModelInstance *inst);
void instance_reset(ModelInstance *inst);

/* Checks the call sequence: STATUS_OK, or STATUS_ERROR with a logged message naming the function and state. */
Status instance_check_state(ModelInstance *inst, unsigned allowed, const char *function);

Status instance_enter_initialization(ModelInstance *inst, double start_time);
Status instance_exit_initialization(ModelInstance *inst, const char *function);
Status instance_do_step(ModelInstance *inst, double t, double h, const char *function);
Status instance_terminate(ModelInstance *inst);

/* Value access. `arrays` = 0: each vr is one scalar element (FMI 2); 1: each vr addresses a whole variable
 * and consumes `dim` values (FMI 3). Booleans are exchanged as int (0/1). A set call is all-or-nothing:
 * every value is checked (type, causality, state, finiteness, range) before any is stored. */
Status instance_get(ModelInstance *inst, VariableType type, const unsigned *vr, size_t nvr, void *values,
                    size_t nvalues, int arrays, const char *function);
Status instance_set(ModelInstance *inst, VariableType type, const unsigned *vr, size_t nvr, const void *values,
                    size_t nvalues, int arrays, const char *function);

/* FMU state (get/set/free/serialize). */
Status instance_get_state(ModelInstance *inst, void **state);
Status instance_set_state(ModelInstance *inst, const void *state, const char *function);
void instance_free_state(ModelInstance *inst, void *state);
size_t instance_serialized_size(void);
Status instance_serialize(ModelInstance *inst, const void *state, unsigned char *buffer, size_t size,
                          const char *function);
Status instance_deserialize(ModelInstance *inst, const unsigned char *buffer, size_t size, void **state,
                            const char *function);

/* Binary and Clock variables (LS-BUS terminals, FMI 3). A Binary read points into the instance (valid until the
 * next call); reading an output clock returns its activation once. */
Status instance_get_binary(ModelInstance *inst, const unsigned *vr, size_t nvr, size_t sizes[],
                           const unsigned char *values[], size_t nvalues, const char *function);
Status instance_set_binary(ModelInstance *inst, const unsigned *vr, size_t nvr, const size_t sizes[],
                           const unsigned char *const values[], size_t nvalues, const char *function);
Status instance_get_clock(ModelInstance *inst, const unsigned *vr, size_t nvr, int values[], const char *function);
Status instance_set_clock(ModelInstance *inst, const unsigned *vr, size_t nvr, const int values[], const char *function);
/* Event Mode: process pending inputs (refresh), then the model's update; leaving it clears every clock. */
Status instance_update_discrete_states(ModelInstance *inst);
void instance_enter_step_mode(ModelInstance *inst);
/* Recompute the outputs if inputs changed (the model's update_outputs); STATUS_ERROR for a non-finite one of a model
 * with deferred outputs (instance.c, MODEL_DEFERRED_OUTPUTS). */
Status instance_refresh(ModelInstance *inst, const char *function);
/* The clock variable of vr (Clock type), or NULL with a logged message. */
const VariableInfo *instance_clock(ModelInstance *inst, unsigned vr, const char *function);

/* Log with an explicit status and category. */
void instance_log(ModelInstance *inst, Status status, const char *fmt, ...);
#endif
