#include "fmi/instance.h"
#include "fmi/internal_rate.h"

#include <math.h>
#include <stddef.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define STATE_MAGIC 0x52534655u  /* "RSFU" */
#define SERIAL_VERSION 2u   /* 2: the servo tick counter */

typedef struct {
    unsigned magic;
    InstanceSnapshot s;
} SavedState;

typedef struct {
    unsigned magic;
    unsigned version;
    unsigned size;
    char guid[64];
} SerialHeader;

static const char *state_name(unsigned state)
{
    switch (state) {
    case STATE_INSTANTIATED: return "Instantiated";
    case STATE_INITIALIZATION: return "Initialization Mode";
    case STATE_STEP: return "Step Mode";
    case STATE_TERMINATED: return "Terminated";
    case STATE_ERROR: return "Error";
    case STATE_FATAL: return "Fatal";
    case STATE_CONFIGURATION: return "Configuration Mode";
    case STATE_EVENT: return "Event Mode";
    default: return "unknown";
    }
}

static void vlog(ModelInstance *inst, Status status, const char *fmt, va_list args)
{
    char message[1024];
    const char *category = status >= STATUS_ERROR ? "logStatusError"
                         : status == STATUS_WARNING ? "logStatusWarning" : "logEvents";
    if (!inst || !inst->log_sink) return;
    if (status == STATUS_OK && !inst->logging_on) return;
    vsnprintf(message, sizeof message, fmt, args);
    inst->log_sink(inst, status, category, message);
}

void instance_log(ModelInstance *inst, Status status, const char *fmt, ...)
{
    va_list args;
    va_start(args, fmt);
    vlog(inst, status, fmt, args);
    va_end(args);
}

void fmu_log_error(ModelInstance *inst, const char *fmt, ...)
{
    va_list args;
    va_start(args, fmt);
    vlog(inst, STATUS_ERROR, fmt, args);
    va_end(args);
}

void fmu_log_warning(ModelInstance *inst, const char *fmt, ...)
{
    va_list args;
    va_start(args, fmt);
    vlog(inst, STATUS_WARNING, fmt, args);
    va_end(args);
}

void fmu_log_info(ModelInstance *inst, const char *fmt, ...)
{
    va_list args;
    va_start(args, fmt);
    vlog(inst, STATUS_OK, fmt, args);
    va_end(args);
}

/* fmu_data (fmu_model.h) casts the instance to its model data: they must start at the same address */
typedef char data_first_in_instance[offsetof(ModelInstance, s.data) == 0 ? 1 : -1];

int fmu_event_mode_used(ModelInstance *inst)
{
    return inst->event_mode_used;
}

int fmu_in_event_mode(ModelInstance *inst)
{
    return inst->s.state == STATE_EVENT;
}

ModelInstance *instance_new(const char *name, LogSink sink, AllocFn alloc, FreeFn free_memory, void *adapter_data)
{
    ModelInstance *inst = (ModelInstance *)calloc(1, sizeof *inst);
    int i;
    if (!inst) return NULL;
    snprintf(inst->name, sizeof inst->name, "%s", name ? name : "");
    inst->log_sink = sink;
    inst->alloc = alloc;
    inst->free_memory = free_memory;
    inst->adapter_data = adapter_data;
    for (i = 0; i < MODEL_NUM_VARIABLES; i++) {
        const VariableInfo *v = &model_variables[i];
        if (v->type == TYPE_FLOAT64 && v->causality == CAUSALITY_OUTPUT) {
            size_t start = v->offset;
            unsigned count = v->dim ? v->dim : 1;
            int r = inst->n_output_runs;
            inst->float_outputs[inst->n_float_outputs++] = (short)i;
            if (r > 0 && inst->output_runs[r - 1].start + inst->output_runs[r - 1].count * sizeof(double) == start) {
                inst->output_runs[r - 1].count += count;
            } else {
                inst->output_runs[r].start = start;
                inst->output_runs[r].count = count;
                inst->n_output_runs++;
            }
        }
        if (v->type == TYPE_CLOCK) inst->clocks[inst->n_clocks++] = (short)i;
    }
    instance_reset(inst);
    return inst;
}

void instance_delete(ModelInstance *inst)
{
    free(inst);
}

void instance_reset(ModelInstance *inst)
{
    memset(&inst->s, 0, sizeof inst->s);
    model_set_start_values(&inst->s.data);
    inst->s.state = STATE_INSTANTIATED;
    inst->s.outputs_dirty = 1;
}

Status instance_check_state(ModelInstance *inst, unsigned allowed, const char *function)
{
    if (!inst) return STATUS_ERROR;
    if (inst->s.state & allowed) return STATUS_OK;
    fmu_log_error(inst, "%s: call not allowed in state %s (illegal call sequence)", function,
                  state_name(inst->s.state));
    return STATUS_ERROR;
}

/* First Float64 output that is not finite, or NULL. The common case (all finite) in one pass over the runs of
 * output doubles, on the bits (exponent all ones: inf or NaN; no floating-point operation, so no exception raised),
 * then the variable and element of a non-finite one. */
static const VariableInfo *non_finite_output(ModelInstance *inst, unsigned *element)
{
    const char *base = (const char *)&inst->s.data;
    uint64_t bad = 0;
    int i;
    unsigned k;
    for (i = 0; i < inst->n_output_runs; i++) {
        const char *x = base + inst->output_runs[i].start;
        for (k = 0; k < inst->output_runs[i].count; k++) {
            uint64_t bits;
            memcpy(&bits, x + k * sizeof(double), sizeof bits);
            /* exponent field + 1 carries into the sign bit only when the field is all ones */
            bad |= ((bits & UINT64_C(0x7ff0000000000000)) + UINT64_C(0x0010000000000000)) >> 63;
        }
    }
    if (!bad) return NULL;
    for (i = 0; i < inst->n_float_outputs; i++) {
        const VariableInfo *v = &model_variables[inst->float_outputs[i]];
        const double *x = (const double *)((const char *)&inst->s.data + v->offset);
        for (k = 0; k < (v->dim ? v->dim : 1); k++) {
            if (!isfinite(x[k])) { *element = k; return v; }
        }
    }
    return NULL;
}

/* A step gave a non-finite output: logged, the instance in the error state. */
static Status check_outputs(ModelInstance *inst, const char *function)
{
    unsigned element = 0;
    const VariableInfo *bad = non_finite_output(inst, &element);
    if (!bad) return STATUS_OK;
    fmu_log_error(inst, "%s: the solution diverged: output %s[%u] is not finite at t = %g", function, bad->name,
                  element + 1, inst->s.time);
    inst->s.state = STATE_ERROR;
    return STATUS_ERROR;
}

/* A model may leave the outputs of a step to their next use (MODEL_DEFERRED_OUTPUTS 1 in its binding.h: an importer
 * sets new inputs before it reads them, so the outputs at the old inputs would be computed for nothing). Its doStep
 * checks its own state; the outputs are checked where they are computed in Step Mode, so a non-finite one is the
 * error of that call (a get, or the next doStep) and never reaches the importer as a value. */
#ifndef MODEL_DEFERRED_OUTPUTS
#define MODEL_DEFERRED_OUTPUTS 0
#endif

/* Recompute outputs if inputs or parameters changed. Before the run starts, the state follows the parameters. */
static void compute_outputs(ModelInstance *inst)
{
    if (!inst->s.outputs_dirty) return;
    if (inst->s.state & (STATE_INSTANTIATED | STATE_INITIALIZATION)) model_initialize(inst);
    inst->s.data.time = inst->s.time;
    model_update_outputs(inst);
    inst->s.outputs_dirty = 0;
}

/* compute_outputs, and for a model with deferred outputs in Step Mode the check of what it computed. */
static Status refresh(ModelInstance *inst, const char *function)
{
#if MODEL_DEFERRED_OUTPUTS
    if (inst->s.outputs_dirty && (inst->s.state & STATE_STEP)) {
        compute_outputs(inst);
        return check_outputs(inst, function);
    }
#endif
    (void)function;
    compute_outputs(inst);
    return STATUS_OK;
}

Status instance_enter_initialization(ModelInstance *inst, double start_time)
{
    inst->s.start_time = start_time;
    inst->s.time = start_time;
    inst->s.step_origin = start_time;
    inst->s.step_count = 0;
    inst->s.step_size = 0.0;
    inst->s.tick = 0;
    inst->s.state = STATE_INITIALIZATION;
    inst->s.outputs_dirty = 1;
    return STATUS_OK;
}

Status instance_exit_initialization(ModelInstance *inst, const char *function)
{
    Status status = model_check_parameters(inst);
    if (status >= STATUS_ERROR) {
        fmu_log_error(inst, "%s: parameters rejected (see the previous messages)", function);
        return status;
    }
    inst->s.outputs_dirty = 1;
    compute_outputs(inst);
    inst->s.state = inst->event_mode_used ? STATE_EVENT : STATE_STEP;
    inst->s.outputs_dirty = inst->event_mode_used;   /* Event Mode: its outputs follow the inputs set in it */
    return status;
}

/* The clock of the FMU's internal rate (servo_period, max_step), from its state. */
static RateClock clock_of(const InstanceSnapshot *s)
{
    RateClock c;
    c.kind = MODEL_INTERNAL_STEP_KIND;
    c.period = MODEL_INTERNAL_STEP(&s->data);
    c.start = s->start_time;
    c.tick = s->tick;
    return c;
}

int fmu_servo_holding(ModelInstance *inst)
{
    RateClock c = clock_of(&inst->s);
    return internal_rate_holding(&c, inst->s.time);
}

static Status warn_unstable_step(ModelInstance *inst, double h, const char *function)
{
    if (!(MODEL_STABLE_STEP_MAX > 0.0) || !(h > MODEL_STABLE_STEP_MAX * (1.0 + 1e-9))) return STATUS_OK;
    fmu_log_warning(inst, "%s: communicationStepSize = %g s is above %g s, the largest step at which the default "
                          "gains keep the sampled loop stable (see the FMU documentation, `orchestrator tune`): "
                          "the loop may diverge", function, h, (double)MODEL_STABLE_STEP_MAX);
    return STATUS_WARNING;
}

/* Runs the internal steps of a plan: servo samples, then model_do_step over each segment. */
static Status run_plan(ModelInstance *inst, const RateClock *clock, const RatePlan *plan, const char *function)
{
    Status status = STATUS_OK, s;
    uint64_t i;
    if (plan->error == RATE_TOO_MANY_STEPS) {
        fmu_log_error(inst, "%s: communicationStepSize = %g s would take %g > %g internal steps of %s = %g s",
                      function, inst->s.step_size, plan->steps, INTERNAL_RATE_MAX_STEPS, MODEL_INTERNAL_STEP_NAME,
                      clock->period);
        return STATUS_ERROR;
    }
    for (i = 0; i < plan->count; i++) {
#if MODEL_INTERNAL_STEP_KIND == INTERNAL_STEP_NONE   /* internal_rate_segment of the one equal step, inline */
        RateSegment seg;
        seg.t = plan->sub_t + (double)i * plan->sub_h;
        seg.h = plan->sub_h;
        (void)clock;
#else
        RateSegment seg = internal_rate_segment(clock, plan, i);
#endif
#if MODEL_INTERNAL_STEP_KIND == INTERNAL_STEP_SERVO
        if (seg.sample) {
            s = model_servo_sample(inst, seg.t, clock->period);
            if (s > status) status = s;
            if (status >= STATUS_ERROR) return status;
        }
#endif
        s = model_do_step(inst, seg.t, seg.h);
        if (s > status) status = s;
        if (status >= STATUS_ERROR) return status;
    }
    return status;
}

Status instance_do_step(ModelInstance *inst, double t, double h, const char *function)
{
    Status status, s;
    double tolerance;
    RateClock clock;
    RateStep step;
    RatePlan plan;
    if (!isfinite(h) || !(h > 0.0)) {
        fmu_log_error(inst, "%s: communicationStepSize = %g must be positive and finite", function, h);
        return STATUS_ERROR;
    }
    tolerance = 1e-9 * (fabs(inst->s.time) > 1.0 ? fabs(inst->s.time) : 1.0);
    if (!isfinite(t) || fabs(t - inst->s.time) > tolerance) {
        fmu_log_error(inst, "%s: currentCommunicationPoint = %.17g differs from the FMU time %.17g", function, t,
                      inst->s.time);
        return STATUS_ERROR;
    }
    status = STATUS_OK;
    if (h != inst->s.step_size) {   /* a new step size starts a new drift-free grid at the current time */
        inst->s.step_origin = inst->s.time;
        inst->s.step_size = h;
        inst->s.step_count = 0;
        status = warn_unstable_step(inst, h, function);
    }
    s = refresh(inst, function);   /* the outputs at t: doStep reads them (deferred: checked here) */
    if (s >= STATUS_ERROR) return s;
    clock = clock_of(&inst->s);
    step.time = inst->s.time;
    step.h = h;
    step.end = inst->s.step_origin + (double)(inst->s.step_count + 1) * h;
    step.importer_end = t + h;
#if MODEL_INTERNAL_STEP_KIND == INTERNAL_STEP_NONE   /* internal_rate_plan without an internal rate, inline */
    memset(&plan, 0, sizeof plan);
    plan.end = step.end;
    plan.tick = clock.tick;
    plan.sub_t = step.time;
    plan.sub_h = step.h;
    plan.count = 1;
#else
    plan = internal_rate_plan(&clock, &step);
#endif
    s = run_plan(inst, &clock, &plan, function);
    if (s > status) status = s;
    if (status >= STATUS_ERROR) {
        inst->s.state = STATE_ERROR;
        return status;
    }
    if (plan.end_reset) {   /* ended on a tick through the importer's time: the grid restarts there */
        inst->s.step_origin = plan.end;
        inst->s.step_count = 0;
    } else {
        inst->s.step_count++;
    }
    inst->s.time = inst->s.step_origin + (double)inst->s.step_count * h;
    inst->s.tick = plan.tick;
    inst->s.outputs_dirty = 1;
#if !MODEL_DEFERRED_OUTPUTS
    compute_outputs(inst);
    if (check_outputs(inst, function) >= STATUS_ERROR) return STATUS_ERROR;
#endif
    return status;
}

Status instance_terminate(ModelInstance *inst)
{
    inst->s.state = STATE_TERMINATED;
    return STATUS_OK;
}

static const char *type_name(VariableType type)
{
    return type == TYPE_FLOAT64 ? "Float64/Real" : type == TYPE_INT32 ? "Int32/Integer" : "Boolean";
}

/* Resolve one value reference: the variable and its first element. */
static const VariableInfo *resolve(unsigned vr, int arrays, unsigned *element)
{
    int index;
    if (vr >= MODEL_NUM_VRS) return NULL;
    index = model_vr_variable[vr];
    if (index < 0) return NULL;
    *element = model_vr_element[vr];
    if (arrays && *element != 0) return NULL;   /* FMI 3 addresses arrays by their first value reference */
    return &model_variables[index];
}

unsigned fmu_dim(const ModelData *d, const VariableInfo *v)
{
    int32_t n;
    if (v->dim_vr < 0) return v->dim ? v->dim : 1;
    n = *(const int32_t *)((const char *)d + model_variables[model_vr_variable[v->dim_vr]].offset);
    return n < 0 ? 0u : (unsigned)n > v->dim ? v->dim : (unsigned)n;
}

static unsigned count_of(ModelInstance *inst, const VariableInfo *v, int arrays)
{
    return arrays ? fmu_dim(&inst->s.data, v) : 1;
}

static void *address(ModelInstance *inst, const VariableInfo *v, unsigned element)
{
    size_t size = v->type == TYPE_FLOAT64 ? sizeof(double) : v->type == TYPE_INT32 ? sizeof(int32_t) : sizeof(int);
    return (char *)&inst->s.data + v->offset + element * size;
}

/* Unknown vr or wrong type of one value reference (logged). */
static const VariableInfo *resolve_typed(ModelInstance *inst, VariableType type, unsigned vr, int arrays,
                                         unsigned *element, const char *function)
{
    const VariableInfo *v = resolve(vr, arrays, element);
    if (!v) {
        fmu_log_error(inst, "%s: unknown value reference %u", function, vr);
        return NULL;
    }
    if (v->type != type) {
        fmu_log_error(inst, "%s: variable %s (vr %u) is %s, not %s", function, v->name, vr, type_name(v->type),
                      type_name(type));
        return NULL;
    }
    return v;
}

/* Walks (vr, values) pairs; checks counts and types. Returns the number of values consumed or -1. */
static long check_layout(ModelInstance *inst, VariableType type, const unsigned *vr, size_t nvr, size_t nvalues,
                         int arrays, const char *function)
{
    size_t i, used = 0;
    unsigned element = 0;
    for (i = 0; i < nvr; i++) {
        const VariableInfo *v = resolve_typed(inst, type, vr[i], arrays, &element, function);
        if (!v) return -1;
        used += count_of(inst, v, arrays);
    }
    if (arrays && used != nvalues) {
        fmu_log_error(inst, "%s: %zu values given for %zu value references needing %zu", function, nvalues, nvr, used);
        return -1;
    }
    return (long)used;
}

/* One element of type `type` (a constant where inlined) from src to dst. */
static void copy_value(VariableType type, void *dst, size_t i, const void *src, size_t j)
{
    if (type == TYPE_FLOAT64) ((double *)dst)[i] = ((const double *)src)[j];
    else if (type == TYPE_INT32) ((int32_t *)dst)[i] = ((const int32_t *)src)[j];
    else ((int *)dst)[i] = ((const int *)src)[j];
}

Status instance_get(ModelInstance *inst, VariableType type, const unsigned *vr, size_t nvr, void *values,
                    size_t nvalues, int arrays, const char *function)
{
    size_t i, out = 0;
    unsigned element = 0, k;
    Status status = STATUS_OK;
    if (nvr > 0 && (!vr || !values)) {
        fmu_log_error(inst, "%s: NULL argument", function);
        return STATUS_ERROR;
    }
    if (!arrays) {   /* one value per vr (FMI 2, scalar builds): the checks of check_layout, then the values */
        for (i = 0; i < nvr; i++)
            if (!resolve_typed(inst, type, vr[i], 0, &element, function)) return STATUS_ERROR;
        if (inst->s.state & (STATE_INITIALIZATION | STATE_STEP | STATE_INSTANTIATED | STATE_EVENT))
            status = refresh(inst, function);
        for (i = 0; i < nvr; i++) {   /* (each vr checked above) */
            const VariableInfo *v = &model_variables[model_vr_variable[vr[i]]];
            copy_value(type, values, i, address(inst, v, model_vr_element[vr[i]]), 0);
        }
        return status;
    }
    if (check_layout(inst, type, vr, nvr, nvalues, arrays, function) < 0) return STATUS_ERROR;
    if (inst->s.state & (STATE_INITIALIZATION | STATE_STEP | STATE_INSTANTIATED | STATE_EVENT))
        status = refresh(inst, function);
    for (i = 0; i < nvr; i++) {
        const VariableInfo *v = resolve(vr[i], arrays, &element);
        for (k = 0; k < count_of(inst, v, arrays); k++, out++) copy_value(type, values, out, address(inst, v, element + k), 0);
    }
    return status;
}

/* Whether variable v may be set in the current state; logs why not. */
#define INPUT_SETTABLE (STATE_INSTANTIATED | STATE_INITIALIZATION | STATE_STEP | STATE_EVENT)
static int settable(ModelInstance *inst, const VariableInfo *v, const char *function)
{
    unsigned allowed;
    if (v->causality == CAUSALITY_INPUT && (inst->s.state & INPUT_SETTABLE)) return 1;   /* the common case */
    switch (v->causality) {
    case CAUSALITY_INPUT:
        allowed = INPUT_SETTABLE;
        break;
    case CAUSALITY_PARAMETER:
        allowed = v->variability == VARIABILITY_TUNABLE
                      ? STATE_INSTANTIATED | STATE_INITIALIZATION | STATE_STEP | STATE_EVENT
                      : STATE_INSTANTIATED | STATE_INITIALIZATION;
        break;
    case CAUSALITY_STRUCTURAL_PARAMETER:   /* sizes arrays: only before initialization */
        allowed = STATE_INSTANTIATED | STATE_CONFIGURATION;
        break;
    default:
        fmu_log_error(inst, "%s: variable %s is an %s and cannot be set", function, v->name,
                      v->causality == CAUSALITY_OUTPUT ? "output" : "independent or local variable");
        return 0;
    }
    if (inst->s.state & allowed) return 1;
    fmu_log_error(inst, "%s: variable %s (%s parameter or input) cannot be set in state %s", function, v->name,
                  v->variability == VARIABILITY_TUNABLE ? "tunable" : "fixed", state_name(inst->s.state));
    return 0;
}

/* "name" or "name[k]" of one element, for messages */
static const char *element_label(const VariableInfo *v, unsigned element, char label[96])
{
    if (v->dim) snprintf(label, 96, "%s[%u]", v->name, element + 1);
    else snprintf(label, 96, "%s", v->name);
    return label;
}

/* the label is formatted only for a rejected value: a valid one (every input of every step) costs no snprintf */
static int value_valid(ModelInstance *inst, const VariableInfo *v, unsigned element, double x, const char *function)
{
    char label[96];
    double lo = v->element_min ? v->element_min[element] : v->min;
    double hi = v->element_max ? v->element_max[element] : v->max;
    if (isfinite(x) && (!v->has_min || (v->min_exclusive ? x > lo : x >= lo)) && (!v->has_max || x <= hi))
        return 1;   /* the common case first, no message built */
    if (!isfinite(x)) {
        fmu_log_error(inst, "%s: %s = %g rejected: the value must be finite", function,
                      element_label(v, element, label), x);
        return 0;
    }
    if (v->has_min && (v->min_exclusive ? !(x > lo) : !(x >= lo))) {
        fmu_log_error(inst, "%s: %s = %g rejected: it must be %s %g", function, element_label(v, element, label), x,
                      v->min_exclusive ? ">" : ">=", lo);
        return 0;
    }
    if (v->has_max && !(x <= hi)) {
        fmu_log_error(inst, "%s: %s = %g rejected: it must be <= %g", function, element_label(v, element, label), x,
                      hi);
        return 0;
    }
    return 1;
}

/* A model whose ModelInternal holds results of its parameters defines MODEL_PARAMETERS_SET(internal) in its
 * binding.h to drop them: called when a set call stored any parameter. */
#ifndef MODEL_PARAMETERS_SET
#define MODEL_PARAMETERS_SET(internal) ((void)(internal))
#endif

/* Value i of type `type` as a double, for the range checks (Boolean: 0). */
static double value_of(VariableType type, const void *values, size_t i)
{
    return type == TYPE_FLOAT64 ? ((const double *)values)[i]
         : type == TYPE_INT32 ? (double)((const int32_t *)values)[i] : 0.0;
}

/* Value i of type `type` into dst (a Boolean as 0 or 1). */
static void store_value(VariableType type, void *dst, const void *values, size_t i)
{
    if (type == TYPE_FLOAT64) *(double *)dst = ((const double *)values)[i];
    else if (type == TYPE_INT32) *(int32_t *)dst = ((const int32_t *)values)[i];
    else *(int *)dst = ((const int *)values)[i] ? 1 : 0;
}

/* 1 if a set of these (checked) value references changes a tunable parameter while the FMU runs. */
static int has_tunable(ModelInstance *inst, const unsigned *vr, size_t nvr)
{
    size_t i;
    if (!(inst->s.state & (STATE_STEP | STATE_EVENT))) return 0;
    for (i = 0; i < nvr; i++)
        if (model_variables[model_vr_variable[vr[i]]].causality == CAUSALITY_PARAMETER) return 1;
    return 0;
}

Status instance_set(ModelInstance *inst, VariableType type, const unsigned *vr, size_t nvr, const void *values,
                    size_t nvalues, int arrays, const char *function)
{
    size_t i, in = 0;
    unsigned element = 0, k;
    int tunable_changed = 0, parameters = 0;
    if (nvr > 0 && (!vr || !values)) {
        fmu_log_error(inst, "%s: NULL argument", function);
        return STATUS_ERROR;
    }
    if (!arrays && nvr == 1 && type == TYPE_FLOAT64 && vr[0] < MODEL_NUM_VRS && model_vr_variable[vr[0]] >= 0) {
        /* one Float64 input (an importer's scalar transfer): the checks below that apply to it, then the store;
         * anything else (a parameter, a range, a refused value or state) takes the general path and its message */
        const VariableInfo *v = &model_variables[model_vr_variable[vr[0]]];
        double x = *(const double *)values;
        if (v->type == TYPE_FLOAT64 && v->causality == CAUSALITY_INPUT && (inst->s.state & INPUT_SETTABLE) &&
            isfinite(x) && !v->has_min && !v->has_max) {
            *(double *)address(inst, v, model_vr_element[vr[0]]) = x;
            inst->s.outputs_dirty = 1;
            return STATUS_OK;
        }
    }
    if (!arrays) {   /* one value per vr (FMI 2, scalar builds): every check in one pass, then the values */
        for (i = 0; i < nvr; i++) {   /* check everything first: a rejected call changes nothing */
            const VariableInfo *v = resolve_typed(inst, type, vr[i], 0, &element, function);
            if (!v || !settable(inst, v, function)) return STATUS_ERROR;
            if (type != TYPE_BOOLEAN && !value_valid(inst, v, element, value_of(type, values, i), function))
                return STATUS_ERROR;
        }
        for (i = 0; i < nvr; i++) {   /* (each vr checked above) */
            const VariableInfo *v = &model_variables[model_vr_variable[vr[i]]];
            if (v->causality != CAUSALITY_INPUT) parameters = 1;
            store_value(type, address(inst, v, model_vr_element[vr[i]]), values, i);
        }
        tunable_changed = parameters && has_tunable(inst, vr, nvr);
    } else {
        if (check_layout(inst, type, vr, nvr, nvalues, arrays, function) < 0) return STATUS_ERROR;
        for (i = 0; i < nvr; i++) {   /* check everything first: a rejected call changes nothing */
            const VariableInfo *v = resolve(vr[i], arrays, &element);
            if (!settable(inst, v, function)) return STATUS_ERROR;
            for (k = 0; k < count_of(inst, v, arrays); k++, in++)
                if (type != TYPE_BOOLEAN && !value_valid(inst, v, element + k, value_of(type, values, in), function))
                    return STATUS_ERROR;
        }
        for (i = 0, in = 0; i < nvr; i++) {
            const VariableInfo *v = resolve(vr[i], arrays, &element);
            if (v->causality == CAUSALITY_PARAMETER && (inst->s.state & (STATE_STEP | STATE_EVENT))) tunable_changed = 1;
            if (v->causality != CAUSALITY_INPUT) parameters = 1;
            for (k = 0; k < count_of(inst, v, arrays); k++, in++) store_value(type, address(inst, v, element + k), values, in);
        }
    }
    inst->s.outputs_dirty = 1;
    if (parameters) MODEL_PARAMETERS_SET(&inst->s.data.internal);
    if (tunable_changed) return model_check_parameters(inst);
    return STATUS_OK;
}

/* A model whose ModelInternal holds caches (results of its own inputs, kept to skip recomputation) defines
 * MODEL_STATE_RESTORED(internal) in its binding.h to drop them: a restored state never supplies them; and
 * MODEL_STATE_SERIALIZED(internal) to clear, in the serialized copy, what must not leave the process. */
#ifndef MODEL_STATE_SERIALIZED
#define MODEL_STATE_SERIALIZED(internal) ((void)(internal))
#endif
#ifndef MODEL_STATE_RESTORED
#define MODEL_STATE_RESTORED(internal) ((void)(internal))
#endif

/* ---- Validation of a restored FMU state: the same rules as a set call, field by field (issue 14) ---- */

/* the states GetFMUState may be called in (Event Mode only in an FMU that has it) */
#define STATE_RESTORABLE (STATE_ANY & ~STATE_FATAL & ~(MODEL_HAS_EVENT_MODE ? 0u : (unsigned)STATE_EVENT))

static int finite_field(ModelInstance *inst, double x, const char *field, const char *function)
{
    if (isfinite(x)) return 1;
    fmu_log_error(inst, "%s: FMU state refused: %s = %g is not finite", function, field, x);
    return 0;
}

/* Framework fields: a single known call-sequence state, finite times on the drift-free grid. */
static int snapshot_frame_valid(ModelInstance *inst, const InstanceSnapshot *c, const char *function)
{
    double expected, tolerance;
    if ((c->state & STATE_RESTORABLE) == 0 || (c->state & (c->state - 1u)) != 0) {
        fmu_log_error(inst, "%s: FMU state refused: call-sequence state word 0x%x is not one state a saved FMU "
                      "state can be in", function, c->state);
        return 0;
    }
    if (!finite_field(inst, c->start_time, "start time", function) || !finite_field(inst, c->time, "time", function)
        || !finite_field(inst, c->step_origin, "step origin", function)
        || !finite_field(inst, c->step_size, "step size", function)
        || !finite_field(inst, c->data.time, "time variable", function)) return 0;
    if (c->step_size < 0.0 || (c->step_count > 0 && !(c->step_size > 0.0)) || c->step_count > (1ull << 53)) {
        fmu_log_error(inst, "%s: FMU state refused: step size %g with %llu steps is not a valid grid", function,
                      c->step_size, (unsigned long long)c->step_count);
        return 0;
    }
    expected = c->step_origin + (double)c->step_count * c->step_size;
    tolerance = 1e-9 * (fabs(expected) > 1.0 ? fabs(expected) : 1.0);
    if (fabs(c->time - expected) > tolerance || c->step_origin < c->start_time - tolerance) {
        fmu_log_error(inst, "%s: FMU state refused: time %.17g is not on its grid (origin %.17g, %llu steps of %g, "
                      "start %.17g)", function, c->time, c->step_origin, (unsigned long long)c->step_count,
                      c->step_size, c->start_time);
        return 0;
    }
    if (c->outputs_dirty != 0 && c->outputs_dirty != 1) {
        fmu_log_error(inst, "%s: FMU state refused: outputs flag %d is not 0 or 1", function, c->outputs_dirty);
        return 0;
    }
    return 1;
}

/* Every variable of the table: parameters and inputs as a set call would check them (finite, in range),
 * Booleans 0 or 1, every Float64 finite unless the state is Error (a diverged solution may be saved there). */
static int snapshot_values_valid(ModelInstance *inst, const InstanceSnapshot *c, const char *function)
{
    int i;
    unsigned k;
    for (i = 0; i < MODEL_NUM_VARIABLES; i++) {
        const VariableInfo *v = &model_variables[i];
        const char *base = (const char *)&c->data + v->offset;
        int checked = v->causality == CAUSALITY_PARAMETER || v->causality == CAUSALITY_INPUT ||
                      v->causality == CAUSALITY_STRUCTURAL_PARAMETER;
        if (v->type == TYPE_BINARY) {
            if (((const BinaryValueHeader *)base)->size > MODEL_BINARY_MAX_SIZE) {
                fmu_log_error(inst, "%s: FMU state refused: Binary %s holds %u bytes, more than maxSize %d", function,
                              v->name, (unsigned)((const BinaryValueHeader *)base)->size, MODEL_BINARY_MAX_SIZE);
                return 0;
            }
            continue;
        }
        for (k = 0; k < (v->dim ? v->dim : 1); k++) {
            if (v->type == TYPE_BOOLEAN || v->type == TYPE_CLOCK) {
                int b = ((const int *)base)[k];
                if (b != 0 && b != 1) {
                    fmu_log_error(inst, "%s: FMU state refused: Boolean %s[%u] = %d is not 0 or 1", function, v->name,
                                  k + 1, b);
                    return 0;
                }
            } else if (v->type == TYPE_INT32) {
                if (checked && !value_valid(inst, v, k, (double)((const int32_t *)base)[k], function)) return 0;
            } else {
                double x = ((const double *)base)[k];
                if (checked && !value_valid(inst, v, k, x, function)) return 0;
                if (!checked && !isfinite(x) && c->state != STATE_ERROR) {
                    fmu_log_error(inst, "%s: FMU state refused: %s[%u] = %g is not finite", function, v->name, k + 1, x);
                    return 0;
                }
            }
        }
    }
    return 1;
}

/* Binary / Clock access (only LS-BUS FMUs have such variables: elsewhere every vr is of another type). */

const VariableInfo *instance_clock(ModelInstance *inst, unsigned vr, const char *function)
{
    unsigned element = 0;
    const VariableInfo *v = resolve(vr, 1, &element);
    if (!v || v->type != TYPE_CLOCK) {
        fmu_log_error(inst, "%s: value reference %u is not a Clock", function, vr);
        return NULL;
    }
    return v;
}

/* The Binary variables of vr[0..nvr) (FMI 3 scalars: one value each), or -1 with a logged message. */
static int binary_layout(ModelInstance *inst, const unsigned *vr, size_t nvr, const void *sizes, const void *values,
                         size_t nvalues, const char *function)
{
    size_t i;
    unsigned element = 0;
    if (nvr > 0 && (!vr || !values || !sizes)) {
        fmu_log_error(inst, "%s: NULL argument", function);
        return -1;
    }
    if (nvr != nvalues) {
        fmu_log_error(inst, "%s: %zu values for %zu scalar Binary variables", function, nvalues, nvr);
        return -1;
    }
    for (i = 0; i < nvr; i++) {
        const VariableInfo *v = resolve(vr[i], 1, &element);
        if (!v || v->type != TYPE_BINARY) {
            fmu_log_error(inst, "%s: value reference %u is not a Binary variable", function, vr[i]);
            return -1;
        }
    }
    return 0;
}

Status instance_get_binary(ModelInstance *inst, const unsigned *vr, size_t nvr, size_t sizes[],
                           const unsigned char *values[], size_t nvalues, const char *function)
{
    size_t i;
    unsigned element = 0;
    if (binary_layout(inst, vr, nvr, sizes, values, nvalues, function)) return STATUS_ERROR;
    if (refresh(inst, function) >= STATUS_ERROR) return STATUS_ERROR;
    for (i = 0; i < nvr; i++) {
        const VariableInfo *v = resolve(vr[i], 1, &element);
        const BinaryValueHeader *b = (const BinaryValueHeader *)((const char *)&inst->s.data + v->offset);
        sizes[i] = b->size;
        values[i] = (const unsigned char *)b + sizeof(uint32_t);
    }
    return STATUS_OK;
}

Status instance_set_binary(ModelInstance *inst, const unsigned *vr, size_t nvr, const size_t sizes[],
                           const unsigned char *const values[], size_t nvalues, const char *function)
{
    size_t i;
    unsigned element = 0;
    if (binary_layout(inst, vr, nvr, sizes, values, nvalues, function)) return STATUS_ERROR;
    for (i = 0; i < nvr; i++) {   /* all checked before any is stored */
        const VariableInfo *v = resolve(vr[i], 1, &element);
        if (!settable(inst, v, function)) return STATUS_ERROR;
        if (sizes[i] > MODEL_BINARY_MAX_SIZE) {
            fmu_log_error(inst, "%s: %s: %zu bytes exceed maxSize = %d", function, v->name, sizes[i],
                          MODEL_BINARY_MAX_SIZE);
            return STATUS_ERROR;
        }
        if (sizes[i] > 0 && !values[i]) {
            fmu_log_error(inst, "%s: %s: NULL value of %zu bytes", function, v->name, sizes[i]);
            return STATUS_ERROR;
        }
    }
    for (i = 0; i < nvr; i++) {
        const VariableInfo *v = resolve(vr[i], 1, &element);
        BinaryValueHeader *b = (BinaryValueHeader *)((char *)&inst->s.data + v->offset);
        b->size = (uint32_t)sizes[i];
        if (sizes[i]) memcpy((char *)b + sizeof(uint32_t), values[i], sizes[i]);
    }
    inst->s.outputs_dirty = 1;
    return STATUS_OK;
}

Status instance_get_clock(ModelInstance *inst, const unsigned *vr, size_t nvr, int values[], const char *function)
{
    size_t i;
    if (nvr > 0 && (!vr || !values)) {
        fmu_log_error(inst, "%s: NULL argument", function);
        return STATUS_ERROR;
    }
    for (i = 0; i < nvr; i++)
        if (!instance_clock(inst, vr[i], function)) return STATUS_ERROR;
    if (refresh(inst, function) >= STATUS_ERROR) return STATUS_ERROR;
    for (i = 0; i < nvr; i++) {   /* (each vr checked above) */
        const VariableInfo *v = &model_variables[model_vr_variable[vr[i]]];
        int *clock = (int *)((char *)&inst->s.data + v->offset);
        values[i] = *clock;
        if (v->causality == CAUSALITY_OUTPUT) *clock = 0;   /* an activation is reported once */
    }
    return STATUS_OK;
}

Status instance_set_clock(ModelInstance *inst, const unsigned *vr, size_t nvr, const int values[], const char *function)
{
    size_t i;
    if (nvr > 0 && (!vr || !values)) {
        fmu_log_error(inst, "%s: NULL argument", function);
        return STATUS_ERROR;
    }
    for (i = 0; i < nvr; i++) {
        const VariableInfo *v = instance_clock(inst, vr[i], function);
        if (!v) return STATUS_ERROR;
        if (v->causality != CAUSALITY_INPUT) {
            fmu_log_error(inst, "%s: clock %s is an output clock and cannot be set", function, v->name);
            return STATUS_ERROR;
        }
    }
    for (i = 0; i < nvr; i++) {   /* (each vr checked above) */
        const VariableInfo *v = &model_variables[model_vr_variable[vr[i]]];
        *(int *)((char *)&inst->s.data + v->offset) = values[i] ? 1 : 0;
    }
    inst->s.outputs_dirty = 1;
    return STATUS_OK;
}

static void clear_clocks(ModelInstance *inst)
{
    int i;
    for (i = 0; i < inst->n_clocks; i++) *(int *)((char *)&inst->s.data + model_variables[inst->clocks[i]].offset) = 0;
}

Status instance_refresh(ModelInstance *inst, const char *function)
{
    return refresh(inst, function);
}

#if MODEL_HAS_EVENT_MODE
Status instance_update_discrete_states(ModelInstance *inst)
{
    if (refresh(inst, "fmi3UpdateDiscreteStates") >= STATUS_ERROR) return STATUS_ERROR;
    inst->s.outputs_dirty = 1;
    return model_update_discrete_states(inst);
}

void instance_enter_step_mode(ModelInstance *inst)
{
    compute_outputs(inst);   /* Event Mode: no deferred check (that is for Step Mode) */
    model_enter_step_mode(inst);
    clear_clocks(inst);
    inst->s.outputs_dirty = 1;
    inst->s.state = STATE_STEP;
}
#else
Status instance_update_discrete_states(ModelInstance *inst) { (void)inst; return STATUS_ERROR; }
void instance_enter_step_mode(ModelInstance *inst) { clear_clocks(inst); inst->s.state = STATE_STEP; }
#endif

/* The servo tick counter against the time (after the values, since the period is one of them). */
static int snapshot_clock_valid(ModelInstance *inst, const InstanceSnapshot *c, const char *function)
{
    RateClock clock = clock_of(c);
    if (internal_rate_consistent(&clock, c->time)) return 1;
    fmu_log_error(inst, "%s: FMU state refused: servo tick %llu does not match the time %.17g", function,
                  (unsigned long long)c->tick, c->time);
    return 0;
}

/* The first output the scratch instance evaluates to non-finite, with its inputs as saved and with each Boolean
 * input toggled (an importer may set any legal input next, e.g. a sensor fault flag selecting another path). */
static const VariableInfo *trial_outputs(ModelInstance *scratch, unsigned *element)
{
    const VariableInfo *bad;
    int i;
    unsigned k;
    scratch->s.outputs_dirty = 1;
    compute_outputs(scratch);
    if ((bad = non_finite_output(scratch, element)) != NULL) return bad;
    for (i = 0; i < MODEL_NUM_VARIABLES; i++) {
        const VariableInfo *v = &model_variables[i];
        int *flags = (int *)((char *)&scratch->s.data + v->offset);
        if (v->type != TYPE_BOOLEAN || v->causality != CAUSALITY_INPUT) continue;
        for (k = 0; k < (v->dim ? v->dim : 1); k++) flags[k] = !flags[k];
        scratch->s.outputs_dirty = 1;
        compute_outputs(scratch);
        if ((bad = non_finite_output(scratch, element)) != NULL) return bad;
        for (k = 0; k < (v->dim ? v->dim : 1); k++) flags[k] = !flags[k];
    }
    return NULL;
}

/* A state is restorable when its frame and values are valid, its parameters pass the model's cross checks (once
 * accepted by exitInitializationMode) and it evaluates to finite outputs - tried on a scratch copy, so a refused
 * state changes nothing. */
static Status snapshot_valid(ModelInstance *inst, const InstanceSnapshot *candidate, const char *function)
{
    ModelInstance scratch;
    const VariableInfo *bad;
    unsigned element = 0;
    if (!snapshot_frame_valid(inst, candidate, function) || !snapshot_values_valid(inst, candidate, function)
        || !snapshot_clock_valid(inst, candidate, function))
        return STATUS_ERROR;
    if (candidate->state == STATE_ERROR) return STATUS_OK;   /* only reset, free and get are allowed there */
    scratch = *inst;
    scratch.s = *candidate;
    MODEL_STATE_RESTORED(&scratch.s.data.internal);
    scratch.logging_on = 0;
    if ((candidate->state & (STATE_STEP | STATE_TERMINATED)) && model_check_parameters(&scratch) >= STATUS_ERROR) {
        fmu_log_error(inst, "%s: FMU state refused: its parameters fail the model's checks", function);
        return STATUS_ERROR;
    }
    bad = trial_outputs(&scratch, &element);
    if (bad) {
        fmu_log_error(inst, "%s: FMU state refused: it gives a non-finite output %s[%u]", function, bad->name,
                      element + 1);
        return STATUS_ERROR;
    }
    return STATUS_OK;
}

Status instance_get_state(ModelInstance *inst, void **state)
{
    SavedState *saved;
    if (!state) return STATUS_ERROR;
    saved = (SavedState *)*state;
    if (!saved) {
        saved = (SavedState *)inst->alloc(inst, sizeof *saved);
        if (!saved) {
            fmu_log_error(inst, "GetFMUState: out of memory");
            return STATUS_ERROR;
        }
    } else if (saved->magic != STATE_MAGIC) {
        fmu_log_error(inst, "GetFMUState: the given FMU state was not created by this FMU");
        return STATUS_ERROR;
    }
    saved->magic = STATE_MAGIC;
    saved->s = inst->s;
    *state = saved;
    return STATUS_OK;
}

Status instance_set_state(ModelInstance *inst, const void *state, const char *function)
{
    const SavedState *saved = (const SavedState *)state;
    if (!saved || saved->magic != STATE_MAGIC) {
        fmu_log_error(inst, "%s: the given FMU state is NULL or was not created by this FMU", function);
        return STATUS_ERROR;
    }
    if (snapshot_valid(inst, &saved->s, function) >= STATUS_ERROR) return STATUS_ERROR;
    inst->s = saved->s;
    MODEL_STATE_RESTORED(&inst->s.data.internal);
    return STATUS_OK;
}

void instance_free_state(ModelInstance *inst, void *state)
{
    SavedState *saved = (SavedState *)state;
    if (!saved) return;
    saved->magic = 0;
    inst->free_memory(inst, saved);
}

size_t instance_serialized_size(void)
{
    return sizeof(SerialHeader) + sizeof(InstanceSnapshot);
}

Status instance_serialize(ModelInstance *inst, const void *state, unsigned char *buffer, size_t size,
                          const char *function)
{
    const SavedState *saved = (const SavedState *)state;
    SerialHeader header;
    if (!saved || saved->magic != STATE_MAGIC || !buffer) {
        fmu_log_error(inst, "%s: invalid FMU state or buffer", function);
        return STATUS_ERROR;
    }
    if (size < instance_serialized_size()) {
        fmu_log_error(inst, "%s: buffer of %zu bytes is smaller than the %zu needed", function, size,
                      instance_serialized_size());
        return STATUS_ERROR;
    }
    memset(&header, 0, sizeof header);
    header.magic = STATE_MAGIC;
    header.version = SERIAL_VERSION;
    header.size = (unsigned)sizeof(InstanceSnapshot);
    snprintf(header.guid, sizeof header.guid, "%s", MODEL_GUID);
    memcpy(buffer, &header, sizeof header);
    {   /* MODEL_STATE_SERIALIZED: what must not leave the process (a code address) is cleared in the copy */
        InstanceSnapshot copy = saved->s;
        MODEL_STATE_SERIALIZED(&copy.data.internal);
        memcpy(buffer + sizeof header, &copy, sizeof copy);
    }
    return STATUS_OK;
}

Status instance_deserialize(ModelInstance *inst, const unsigned char *buffer, size_t size, void **state,
                            const char *function)
{
    SerialHeader header;
    SavedState *saved;
    InstanceSnapshot candidate;
    if (!buffer || !state || size != instance_serialized_size()) {
        fmu_log_error(inst, "%s: serialized state has %zu bytes, expected %zu", function, size,
                      instance_serialized_size());
        return STATUS_ERROR;
    }
    memcpy(&header, buffer, sizeof header);
    header.guid[sizeof header.guid - 1] = '\0';
    if (header.magic != STATE_MAGIC || header.version != SERIAL_VERSION || header.size != sizeof(InstanceSnapshot)
        || strcmp(header.guid, MODEL_GUID) != 0) {
        fmu_log_error(inst, "%s: serialized state belongs to another FMU or version", function);
        return STATUS_ERROR;
    }
    memcpy(&candidate, buffer + sizeof header, sizeof candidate);
    if (snapshot_valid(inst, &candidate, function) >= STATUS_ERROR) return STATUS_ERROR;   /* nothing allocated */
    saved = (SavedState *)*state;
    if (saved && saved->magic != STATE_MAGIC) {
        fmu_log_error(inst, "%s: the given FMU state was not created by this FMU", function);
        return STATUS_ERROR;
    }
    if (!saved) saved = (SavedState *)inst->alloc(inst, sizeof *saved);
    if (!saved) {
        fmu_log_error(inst, "%s: out of memory", function);
        return STATUS_ERROR;
    }
    saved->magic = STATE_MAGIC;
    saved->s = candidate;
    *state = saved;
    return STATUS_OK;
}
