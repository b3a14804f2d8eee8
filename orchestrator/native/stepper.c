/* stepper: the orchestrator's fixed-step stepping loop in C (loaded by orchestrator/native.py with ctypes).
 *
 * Python compiles the schedule (orchestrator/algorithm.py), loads the FMUs with fmpy and hands this library the
 * FMI function pointers, the instances' component pointers and the value buffers of its own IoBlocks. The loop
 * does exactly what Execution.run does in Python, in the same order and with the same arithmetic:
 *   at communication point n (t = t0 + n*h):  every operation due at n (n % every == 0): copies, then its blocks
 *   are moved (get for outputs, set for inputs); then every instance due at n steps over min(k, total - n) * h.
 * Rows of the recorded values are written into a buffer Python owns, handed to its observers after each call.
 * CAN routes of the adapter (virtual bus, lockstep) run as channel operations in can_channel.c, FMI-LS-BUS
 * networks in lsbus_network.c (their event an operation, their FMUs one step at the place of the first).
 * The step phase can run on worker threads (pool.c, stepper_pool_start): the instances due at a point depend on
 * one another only through the transfers, which stay on the calling thread in the schedule's order, or (fused,
 * where every operation is a transfer) run on the threads too, chunk by chunk (fused_point), several points in
 * one pool run where the rows allow it (fused_segment).
 * The library allocates only the pool (once per run) and never prints (its FMI 2 logger proxy formats into a stack buffer); on a status
 * above Warning it stops at once and says where in
 * NativeFailure, so Python can raise the error the Python loop would raise. */
#define _POSIX_C_SOURCE 200112L   /* posix_memalign */
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"
#include "fmi3FunctionTypes.h"

#include "can_channel.h"
#include "can_node.h"
#include "lsbus_network.h"
#include "pool.h"

#define STEPPER_EXPORT __attribute__((visibility("default")))

/* Any FMI function, stored untyped (converted back to its own type before the call; ISO C allows that). */
typedef void (*AnyFunction)(void);

enum { KIND_REAL = 0, KIND_INT = 1, KIND_BOOL = 2 };
enum { FAILED_NOWHERE = 0, FAILED_TRANSFER = 1, FAILED_STEP = 2, FAILED_CHANNEL = 3, FAILED_CALLBACK = 4,
       FAILED_NETWORK = 5 };
enum { OPERATION_TRANSFER = 0, OPERATION_ROUTE = 1, OPERATION_FLAG = 2, OPERATION_CALLBACK = 3,
       OPERATION_NETWORK = 4 };

typedef struct StepPhase StepPhase;

/* A Python operation (a channel the C side cannot run, an after-transfer hook): 0 = done, else failed. */
typedef int (*NativeCallback)(int32_t index, int64_t n);
#define FLAG_MAX_ROUTES 16
enum { STATUS_WARNING = 1, STATUS_DISCARD = 2 };

/* One block: scalars of one kind of one instance, moved by one get or set call. */
typedef struct {
    int32_t fmi_version;     /* 2 or 3 */
    int32_t kind;            /* KIND_REAL, KIND_INT or KIND_BOOL */
    int32_t is_input;        /* 1: set (inputs), 0: get (outputs) */
    int32_t instance;
    void *component;         /* fmi2Component or fmi3Instance */
    AnyFunction function;    /* fmi2Get/SetReal/Integer/Boolean or fmi3Get/SetFloat64/Int32/Boolean */
    const uint32_t *vrs;
    size_t n_vrs;
    void *values;            /* the IoBlock's ctypes array: double, int32, int (FMI 2 bool) or bool (FMI 3) */
    size_t n_values;
} NativeBlock;

/* destination value = source value (both blocks of the same kind; booleans may differ in C type) */
typedef struct {
    int32_t source_block, source_offset, destination_block, destination_offset;
} NativeCopy;

typedef struct {
    int32_t instance;
    int32_t every;           /* runs only when n % every == 0 (the instance's step multiple) */
    int32_t first_block, n_blocks;   /* into NativeSystem.operation_blocks */
    int32_t first_copy, n_copies;    /* into NativeSystem.copies */
    int32_t kind;            /* OPERATION_TRANSFER, or a channel: OPERATION_ROUTE / OPERATION_FLAG */
    int32_t channel;         /* index into NativeSystem.routes / flags */
} NativeOperation;

/* A fault flag input (integration.FaultFlagChannel): 1 while any of its routes is faulty, else 0. */
typedef struct {
    int32_t n_routes;
    int32_t routes[FLAG_MAX_ROUTES];
    int32_t block, offset;
} NativeFlag;

typedef struct {
    int32_t fmi_version;
    int32_t step_multiple;
    void *component;
    AnyFunction do_step;     /* fmi2DoStep or fmi3DoStep */
    int32_t status;          /* of its last doStep (written by the thread that stepped it) */
    int32_t terminated;      /* FMI 3: terminate asked in its last doStep */
    int32_t network;         /* 1 + the LS-BUS network stepping it (lsbus_network.c), 0: none */
    int32_t network_first;   /* its first member: the network steps there, the others do not step */
} NativeInstance;

typedef struct {
    int64_t step;            /* communication point where the failing call was made */
    int32_t where;           /* FAILED_NOWHERE, FAILED_TRANSFER or FAILED_STEP */
    int32_t status;          /* the FMI status returned */
    int32_t instance;
    int32_t block;           /* FAILED_TRANSFER: the block moved */
    int32_t terminated;      /* FAILED_STEP: an FMI 3 FMU asked to terminate (status <= Discard) */
} NativeFailure;

/* one recorded value: where it sits (a block and an offset into its values) */
typedef struct {
    int32_t block, offset;
} NativeProbe;

typedef struct {
    double t0, h;
    int64_t total_steps;
    int64_t record_every;    /* a row of the probes at every n % record_every == 0 */
    NativeProbe *probes;
    int32_t n_probes;        /* row width */
    double *rows;            /* row buffer, filled from row 0 by each stepper_advance call */
    int64_t row_capacity;
    int64_t n_rows;          /* rows filled by the last call */
    NativeInstance *instances;
    int32_t n_instances;
    NativeBlock *blocks;
    int32_t n_blocks;
    NativeOperation *operations;
    int32_t n_operations;
    int32_t *operation_blocks;
    NativeCopy *copies;
    NativeFailure failure;
    NativeRoute *routes;     /* CAN routes stepped here (can_channel.c) */
    int32_t n_routes;
    int32_t n_flags;
    NativeFlag *flags;
    int32_t *fault_columns;  /* recorded after the probes: route index of each fault column, or -1 - k for
                              * fault_values[k] (set by Python callbacks) */
    int32_t n_fault_columns;
    NativeCallback callback; /* runs OPERATION_CALLBACK operations in Python */
    double *fault_values;
    NativeNode *node;        /* hil node (can_node.c): routes on the bus socket, wall-clock pacing; or NULL */
    StepPhase *parallel;     /* the step phase on threads (stepper_pool_start), or NULL: sequential */
    NativeNetwork *networks; /* LS-BUS networks (lsbus_network.c): their events, their members' steps */
    int32_t n_networks;
} NativeSystem;

/* ------------------------------------------------------------------------------------------- value moves */

static int block_call(const NativeBlock *b)
{
    if (b->fmi_version == 2) {
        fmi2Component c = b->component;
        switch (b->kind * 2 + b->is_input) {
        case KIND_REAL * 2: return ((fmi2GetRealTYPE *)b->function)(c, b->vrs, b->n_vrs, b->values);
        case KIND_REAL * 2 + 1: return ((fmi2SetRealTYPE *)b->function)(c, b->vrs, b->n_vrs, b->values);
        case KIND_INT * 2: return ((fmi2GetIntegerTYPE *)b->function)(c, b->vrs, b->n_vrs, b->values);
        case KIND_INT * 2 + 1: return ((fmi2SetIntegerTYPE *)b->function)(c, b->vrs, b->n_vrs, b->values);
        case KIND_BOOL * 2: return ((fmi2GetBooleanTYPE *)b->function)(c, b->vrs, b->n_vrs, b->values);
        default: return ((fmi2SetBooleanTYPE *)b->function)(c, b->vrs, b->n_vrs, b->values);
        }
    }
    fmi3Instance c = b->component;
    switch (b->kind * 2 + b->is_input) {
    case KIND_REAL * 2: return ((fmi3GetFloat64TYPE *)b->function)(c, b->vrs, b->n_vrs, b->values, b->n_values);
    case KIND_REAL * 2 + 1: return ((fmi3SetFloat64TYPE *)b->function)(c, b->vrs, b->n_vrs, b->values, b->n_values);
    case KIND_INT * 2: return ((fmi3GetInt32TYPE *)b->function)(c, b->vrs, b->n_vrs, b->values, b->n_values);
    case KIND_INT * 2 + 1: return ((fmi3SetInt32TYPE *)b->function)(c, b->vrs, b->n_vrs, b->values, b->n_values);
    case KIND_BOOL * 2: return ((fmi3GetBooleanTYPE *)b->function)(c, b->vrs, b->n_vrs, b->values, b->n_values);
    default: return ((fmi3SetBooleanTYPE *)b->function)(c, b->vrs, b->n_vrs, b->values, b->n_values);
    }
}

/* A boolean read as 0/1 from either FMI version's C type. */
static int bool_at(const NativeBlock *b, int32_t offset)
{
    if (b->fmi_version == 2)
        return ((const fmi2Boolean *)b->values)[offset] != 0;
    return ((const fmi3Boolean *)b->values)[offset] ? 1 : 0;
}

/* The bytes of a block's values. */
static size_t block_bytes(const NativeBlock *b)
{
    size_t each = b->kind == KIND_REAL ? sizeof(double) : b->kind == KIND_INT ? sizeof(int32_t)
                : b->fmi_version == 2 ? sizeof(fmi2Boolean) : sizeof(fmi3Boolean);
    return each * b->n_values;
}

static void copy_value(const NativeSystem *s, const NativeCopy *c)
{
    const NativeBlock *from = &s->blocks[c->source_block];
    const NativeBlock *to = &s->blocks[c->destination_block];
    if (to->kind == KIND_REAL) {
        ((double *)to->values)[c->destination_offset] = ((const double *)from->values)[c->source_offset];
    } else if (to->kind == KIND_INT) {
        ((int32_t *)to->values)[c->destination_offset] = ((const int32_t *)from->values)[c->source_offset];
    } else if (to->fmi_version == 2) {
        ((fmi2Boolean *)to->values)[c->destination_offset] = bool_at(from, c->source_offset);
    } else {
        ((fmi3Boolean *)to->values)[c->destination_offset] = bool_at(from, c->source_offset) != 0;
    }
}

/* A value written into an input block from a double (as Python assigns into the IoBlock's ctypes array). */
static void set_value(const NativeBlock *b, int32_t offset, double value)
{
    if (b->kind == KIND_REAL)
        ((double *)b->values)[offset] = value;
    else if (b->kind == KIND_INT)
        ((int32_t *)b->values)[offset] = (int32_t)value;
    else if (b->fmi_version == 2)
        ((fmi2Boolean *)b->values)[offset] = value != 0.0;
    else
        ((fmi3Boolean *)b->values)[offset] = value != 0.0;
}

static double value_at(const NativeBlock *b, int32_t offset);

static int fail(NativeSystem *s, int32_t where, int64_t n, int32_t instance, int32_t block, int status)
{
    s->failure.step = n;
    s->failure.where = where;
    s->failure.status = status;
    s->failure.instance = instance;
    s->failure.block = block;
    return 1;
}

/* A route's send + receive at point n (integration.RouteChannel through the Execution's channel operation). */
static int route_operation(NativeSystem *s, int32_t index, int64_t n)
{
    NativeRoute *r = &s->routes[index];
    double values[CAN_MAX_SIGNALS], positions[CAN_MAX_SIGNALS];
    int delivered = 0;
    for (int32_t j = 0; j < r->n_signals; j++)
        values[j] = value_at(&s->blocks[r->source_block[j]], r->source_offset[j]);
    int status = s->node == NULL
        ? can_route_transfer(r, n, s->t0 + (double)n * s->h, values, positions, &delivered)
        : can_node_route(s->node, r, n, can_node_now(s->node, n, s->t0, s->h), values, positions, &delivered);
    if (status != CAN_OK)
        return fail(s, FAILED_CHANNEL, n, -1, index, status);
    if (delivered)
        for (int32_t j = 0; j < r->n_signals; j++)
            set_value(&s->blocks[r->destination_block[j]], r->destination_offset[j], positions[j]);
    return 0;
}

static void flag_operation(NativeSystem *s, int32_t index)
{
    const NativeFlag *f = &s->flags[index];
    int raised = 0;
    for (int32_t i = 0; i < f->n_routes; i++)
        raised |= s->routes[f->routes[i]].fault;
    set_value(&s->blocks[f->block], f->offset, raised ? 1.0 : 0.0);
}

/* All operations due at communication point n. 0 on success, 1 on failure (NativeSystem.failure set). */
STEPPER_EXPORT int stepper_transfer(NativeSystem *s, int64_t n)
{
    if (s->node != NULL && !s->node->started)
        can_node_start(s->node);                         /* hil: sleep until point 0 */
    for (int32_t i = 0; i < s->n_operations; i++) {
        const NativeOperation *op = &s->operations[i];
        if (n % op->every)
            continue;
        if (op->kind == OPERATION_ROUTE) {
            if (route_operation(s, op->channel, n))
                return 1;
            continue;
        }
        if (op->kind == OPERATION_FLAG) {
            flag_operation(s, op->channel);
            continue;
        }
        if (op->kind == OPERATION_NETWORK) {         /* the network's event at its place in the schedule */
            if (lsbus_network_point(&s->networks[op->channel], s->t0 + (double)n * s->h))
                return fail(s, FAILED_NETWORK, n, -1, op->channel, 0);
            continue;
        }
        if (op->kind == OPERATION_CALLBACK) {
            if (s->callback(op->channel, n))
                return fail(s, FAILED_CALLBACK, n, -1, op->channel, 0);
            continue;
        }
        for (int32_t c = 0; c < op->n_copies; c++)
            copy_value(s, &s->copies[op->first_copy + c]);
        for (int32_t j = 0; j < op->n_blocks; j++) {
            int32_t b = s->operation_blocks[op->first_block + j];
            int status = block_call(&s->blocks[b]);
            if (status > STATUS_WARNING)
                return fail(s, FAILED_TRANSFER, n, op->instance, b, status);
        }
    }
    if (s->node != NULL)
        can_node_end_point(s->node, n);                  /* hil: the work of point n, a missed deadline */
    return 0;
}

/* -------------------------------------------------------------------------------------------- stepping */

/* One doStep of instance i at point n; its status in the instance (only this instance is written, and only
 * where it changes: neighbouring instances stepped on other threads share its cache line). */
static void step_one(const NativeSystem *s, int32_t i, int64_t n)
{
    NativeInstance *inst = &s->instances[i];
    int64_t k = inst->step_multiple;
    double t = s->t0 + (double)n * s->h;
    double h = (double)(n + k <= s->total_steps ? k : s->total_steps - n) * s->h;
    int32_t status, terminated = 0;
    if (inst->network > 0) {                   /* NetworkPartition.step; -1: its failure in the network */
        status = inst->network_first && lsbus_network_step(&s->networks[inst->network - 1], t, h) ? -1 : 0;
    } else if (inst->fmi_version == 2) {
        status = ((fmi2DoStepTYPE *)inst->do_step)(inst->component, t, h, fmi2True);
    } else {
        fmi3Boolean event_needed = fmi3False, terminate = fmi3False, early_return = fmi3False;
        fmi3Float64 last_time = 0.0;
        status = ((fmi3DoStepTYPE *)inst->do_step)(inst->component, t, h, fmi3True, &event_needed, &terminate,
                                                   &early_return, &last_time);
        terminated = terminate ? 1 : 0;
    }
    if (inst->status != status)
        inst->status = status;
    if (inst->terminated != terminated)
        inst->terminated = terminated;
}

/* The outcome of instance i's last doStep at n: 0, or 1 with NativeSystem.failure set. */
static int step_outcome(NativeSystem *s, int32_t i, int64_t n)
{
    const NativeInstance *inst = &s->instances[i];
    int status = inst->status;
    if (inst->network > 0)
        return status < 0 ? fail(s, FAILED_NETWORK, n, i, inst->network - 1, 0) : 0;
    if (inst->fmi_version == 2)
        return status > STATUS_WARNING ? fail(s, FAILED_STEP, n, i, -1, status) : 0;
    if (status > STATUS_DISCARD || (status == STATUS_DISCARD && !inst->terminated))
        return fail(s, FAILED_STEP, n, i, -1, status);
    if (inst->terminated) {
        fail(s, FAILED_STEP, n, i, -1, status);
        s->failure.terminated = 1;
        return 1;
    }
    return 0;
}

/* The step phase on threads: the pool (pool.c) and the order the instances are handed out in, the costliest
 * first (longest processing time first: the last ones taken are short, the threads end close together). The
 * cost of each doStep is timed at every TIMED_EVERY-th point and the order sorted again after it. */
#define TIMED_EVERY 64
/* Adaptive: threads help only where the machine runs them at the same time. Every PROBE_EVERY points, PROBE_POINTS
 * points on the threads, then PROBE_POINTS sequential, each timed whole (steps, transfers, row); the faster mode
 * steps until the next probe. Either mode computes the same numbers. */
#define PROBE_EVERY 8192
#define PROBE_POINTS 256
typedef struct {
    int64_t region __attribute__((aligned(64)));     /* the last fused region the operation ran in */
} OperationMark;
typedef struct {
    int32_t operation __attribute__((aligned(64)));  /* the chunk's first failing operation in this region, -1 */
    int32_t block, status;
    int32_t slow;            /* a segment: the chunk waited long for another (fused_segment) */
} ChunkFailure;
struct StepPhase {
    StepPool *pool;
    const NativeSystem *s;
    int32_t *order;          /* task -> instance */
    double *cost;            /* ns per doStep of each instance, a moving average (written by its stepper) */
    int64_t n;               /* the point being stepped (written before pool_run) */
    int timed;
    int adaptive, on_threads, last_on_threads;
    int previous_mode;
    int64_t previous_n, previous_points, previous_start, probe_ns[2], probe_points[2];
    int64_t points_on_threads;
    /* fused (fused_point): chunks of clusters, marks of the operations */
    int fused;
    int32_t n_chunks, n_clusters;
    int32_t *chunk_of;       /* instance -> chunk (pool task) */
    int32_t *members, *member_first;   /* chunk k's instances: members[member_first[k] .. member_first[k + 1]) */
    int32_t *chunk_ops, *chunk_op_first;   /* its operations, in the schedule's order, the same way */
    int32_t *cluster_of;     /* instance -> cluster */
    int32_t *dep_first, *deps;       /* operation j waits for deps[dep_first[j] .. dep_first[j + 1]) */
    int32_t *has_sets;       /* operation j sets inputs */
    double *op_cost;         /* ns per run of each operation, a moving average (written by its chunk) */
    double *scratch;         /* n_clusters costs + n_chunks loads */
    int32_t *cluster_order, *cluster_chunk, *chunk_by_rank;
    OperationMark *marks;
    OperationMark *chunk_stepped;   /* per chunk: the last region its steps are done in */
    ChunkFailure *failures;
    int64_t region;          /* fused points so far (the marks' value) */
    int64_t stepped;         /* chunks done with their steps in this region */
    int32_t abort_sets;      /* a step failed or asked to terminate: no set runs in this region */
    /* segments (fused_segment): several points in one pool run */
    int segments;            /* allowed: every probe's block is written by one cluster's operations, no fault column */
    int64_t segment_pause;   /* points left to fuse one by one (a loaded machine: fused_segment) */
    int32_t slow_segments;   /* segments with a slow wait in a row (up to SLOW_MAX) */
    int32_t *probe_cluster;  /* probe -> the cluster writing its block (its chunk records it) */
    OperationMark *lanes;    /* per chunk: the region of its last steps */
    int64_t segment_begin, segment_end, segment_row;   /* the points [begin, end), the row index of the first due */
    char *shadow;            /* the blocks' values during a segment, each on lines of its own (no false sharing) */
    size_t *shadow_at;       /* block -> its place in shadow */
    void **own_values;       /* block -> its IoBlock's values (Python's), back after the segment */
    int64_t step_abort __attribute__((aligned(64)));      /* the region a step failed or asked to end in, 0 */
    int64_t cut __attribute__((aligned(64)));             /* the region the segment ends before (a slow wait), 0 */
    int64_t transfer_abort __attribute__((aligned(64)));  /* the region a transfer failed in, 0 */
};

static void step_task(void *context, int32_t task)
{
    StepPhase *phase = context;
    int32_t i = phase->order[task];
    if (phase->n % phase->s->instances[i].step_multiple)
        return;
    if (!phase->timed) {
        step_one(phase->s, i, phase->n);
        return;
    }
    int64_t started = pool_now_ns();
    step_one(phase->s, i, phase->n);
    double took = (double)(pool_now_ns() - started);
    phase->cost[i] = phase->cost[i] > 0.0 ? 0.75 * phase->cost[i] + 0.25 * took : took;
}

static void sort_by_cost(StepPhase *phase, int32_t count)
{
    for (int32_t a = 1; a < count; a++) {        /* insertion sort: the order changes little */
        int32_t i = phase->order[a], b = a;
        for (; b > 0 && phase->cost[phase->order[b - 1]] < phase->cost[i]; b--)
            phase->order[b] = phase->order[b - 1];
        phase->order[b] = i;
    }
}

/* Whether point n steps on the threads (PROBE_EVERY). */
static int on_threads(StepPhase *phase, int64_t n)
{
    int64_t cycle = n % PROBE_EVERY;
    if (!phase->adaptive || cycle > 2 * PROBE_POINTS)
        return phase->on_threads;
    int64_t now = pool_now_ns();
    if (cycle == 0)
        phase->probe_ns[0] = phase->probe_ns[1] = phase->probe_points[0] = phase->probe_points[1] = 0;
    else if (n == phase->previous_n + phase->previous_points) {   /* the whole previous points (no return to Python
                                                                   * between): one, or a segment (fused_segment) */
        phase->probe_ns[phase->previous_mode] += now - phase->previous_start;
        phase->probe_points[phase->previous_mode] += phase->previous_points;
    }
    phase->previous_n = n;
    phase->previous_points = 1;
    phase->previous_start = now;
    if (cycle == 2 * PROBE_POINTS) {                 /* mean ns per point: threads [1] against sequential [0] */
        if (phase->probe_points[0] > 0 && phase->probe_points[1] > 0)
            phase->on_threads = (double)phase->probe_ns[1] / (double)phase->probe_points[1] <=
                                (double)phase->probe_ns[0] / (double)phase->probe_points[0];
        return phase->on_threads;
    }
    phase->previous_mode = cycle < PROBE_POINTS;
    return phase->previous_mode;
}

/* The step phase at n: every due instance steps (on the pool's threads when there is one: they depend on one
 * another only through the transfers, which run before and after on this thread). The first failing instance
 * in instance order is reported; without a pool the ones after it do not step (as in the Python loop). */
static int step_all(NativeSystem *s, int64_t n, int threads)
{
    StepPhase *phase = s->parallel;
    if (threads) {
        phase->n = n;
        phase->timed = n % TIMED_EVERY == 0;
        pool_run(phase->pool, step_task, phase, s->n_instances);
        if (phase->timed)
            sort_by_cost(phase, s->n_instances);
        for (int32_t i = 0; i < s->n_instances; i++)
            if (n % s->instances[i].step_multiple == 0 && step_outcome(s, i, n))
                return 1;
        return 0;
    }
    for (int32_t i = 0; i < s->n_instances; i++) {
        if (n % s->instances[i].step_multiple == 0) {
            step_one(s, i, n);
            if (step_outcome(s, i, n))
                return 1;
        }
    }
    return 0;
}

/* ---------------------------------------------------------------------------- the fused step phase
 * Where every operation is a transfer (no channel, no Python callback, no hil node), the threads run the
 * transfers too: pool task k is chunk k of the instances; at point n it steps them, then runs their operations
 * of n + 1 (those on its instances) in the schedule's order. An operation that copies from a block another
 * chunk gets, or gets a block another chunk's operation copies from, waits for that operation's mark of this
 * region (the schedule's order is a topological one: no cycle). No set runs before every chunk has stepped,
 * none after a step that failed or asked to terminate, so a run ending at n leaves the FMUs as the sequential
 * loop does (their outputs read again by Termination.finish are the same). Same calls, same values, each on
 * one thread: the same bytes as the sequential loop. Chunks are clusters of connected instances (a source
 * feeding several instances joins none of them), dealt out by measured cost, longest first, dealt again when
 * that shortens the longest chunk by REDEAL. */
#define REDEAL 0.95

/* Chunk k's steps at n (timed: their costs measured); 1 if one failed or asked to terminate. */
static int chunk_steps(StepPhase *phase, int32_t k, int64_t n, int timed)
{
    const NativeSystem *s = phase->s;
    int failed = 0;
    for (int32_t m = phase->member_first[k]; m < phase->member_first[k + 1]; m++) {
        int32_t i = phase->members[m];
        if (n % s->instances[i].step_multiple)
            continue;
        int64_t started = timed ? pool_now_ns() : 0;
        step_one(s, i, n);
        if (timed) {
            double took = (double)(pool_now_ns() - started);
            phase->cost[i] = phase->cost[i] > 0.0 ? 0.75 * phase->cost[i] + 0.25 * took : took;
        }
        failed |= s->instances[i].status > STATUS_WARNING || s->instances[i].terminated;
    }
    return failed;
}

static void fused_steps(StepPhase *phase, int32_t k)
{
    if (chunk_steps(phase, k, phase->n, phase->timed))
        __atomic_store_n(&phase->abort_sets, 1, __ATOMIC_RELAXED);
    __atomic_store_n(&phase->chunk_stepped[k].region, phase->region, __ATOMIC_RELEASE);
    __atomic_add_fetch(&phase->stepped, 1, __ATOMIC_ACQ_REL);
}

/* Chunk k's operations of point next in the schedule's order, marked with region; gated: the first set waits
 * for every chunk's steps (fused_point; a segment gates before it). 1 if one failed (failures[k]): the
 * chunk's later operations do not run, but are marked (no wait on them hangs). */
static int chunk_transfers(StepPhase *phase, int32_t k, int64_t next, int64_t region, int timed, int gated)
{
    const NativeSystem *s = phase->s;
    ChunkFailure *failure = &phase->failures[k];
    failure->operation = -1;
    int stop = 0;
    for (int32_t m = phase->chunk_op_first[k]; m < phase->chunk_op_first[k + 1]; m++) {
        int32_t j = phase->chunk_ops[m];
        const NativeOperation *op = &s->operations[j];
        if (next % op->every)
            continue;
        for (int32_t d = phase->dep_first[j]; d < phase->dep_first[j + 1]; d++)
            if (next % s->operations[phase->deps[d]].every == 0)
                failure->slow |= pool_wait_for(&phase->marks[phase->deps[d]].region, region);
        if (phase->has_sets[j] && !gated) {
            pool_wait_for(&phase->stepped, phase->n_chunks);
            gated = 1;
            stop |= __atomic_load_n(&phase->abort_sets, __ATOMIC_RELAXED);
        }
        int64_t started = timed ? pool_now_ns() : 0;
        for (int32_t c = 0; !stop && c < op->n_copies; c++)
            copy_value(s, &s->copies[op->first_copy + c]);
        for (int32_t b = 0; !stop && b < op->n_blocks; b++) {
            int32_t block = s->operation_blocks[op->first_block + b];
            int status = block_call(&s->blocks[block]);
            if (status > STATUS_WARNING) {
                *failure = (ChunkFailure){.operation = j, .block = block, .status = status};
                stop = 1;
            }
        }
        if (timed) {
            double took = (double)(pool_now_ns() - started);
            phase->op_cost[j] = phase->op_cost[j] > 0.0 ? 0.75 * phase->op_cost[j] + 0.25 * took : took;
        }
        __atomic_store_n(&phase->marks[j].region, region, __ATOMIC_RELEASE);
    }
    return failure->operation >= 0;
}

static void fused_transfers(StepPhase *phase, int32_t k)
{
    pool_wait_for(&phase->chunk_stepped[k].region, phase->region);   /* its gets read the states its steps wrote */
    chunk_transfers(phase, k, phase->n + 1, phase->region, phase->timed, 0);
}

/* Task t < n_chunks steps chunk t; task n_chunks + r runs the transfers of the chunk of rank r. Any thread
 * takes the next task (pool.c), so a task waits only for tasks taken before it (its chunk's steps, every
 * chunk's steps before a set, the transfers of lower rank: rank_chunks), which some running thread holds. */
static void fused_task(void *context, int32_t task)
{
    StepPhase *phase = context;
    if (task < phase->n_chunks)
        fused_steps(phase, task);
    else
        fused_transfers(phase, phase->chunk_by_rank[task - phase->n_chunks]);
}

/* Instances (operations NULL) or operations 0 .. count-1 grouped by chunk, each group in ascending order. */
static void group_by_chunk(StepPhase *phase, int32_t *out, int32_t *first, int32_t count,
                           const NativeOperation *operations)
{
    for (int32_t k = 0; k <= phase->n_chunks; k++)
        first[k] = 0;
    for (int32_t e = 0; e < count; e++)
        first[phase->chunk_of[operations != NULL ? operations[e].instance : e] + 1]++;
    for (int32_t k = 0; k < phase->n_chunks; k++)
        first[k + 1] += first[k];
    for (int32_t k = phase->n_chunks; k > 0; k--)     /* filled from the end of each group */
        first[k] = first[k - 1];
    for (int32_t e = 0; e < count; e++)
        out[first[phase->chunk_of[operations != NULL ? operations[e].instance : e] + 1]++] = e;
}

/* chunk_by_rank: the chunks in an order where every operation waits only for operations of its own chunk or of
 * chunks before it; 0 if there is none (a cycle between chunks). */
static int rank_chunks(StepPhase *phase)
{
    const NativeSystem *s = phase->s;
    group_by_chunk(phase, phase->members, phase->member_first, s->n_instances, NULL);
    group_by_chunk(phase, phase->chunk_ops, phase->chunk_op_first, s->n_operations, s->operations);
    int32_t placed = 0, *rank = phase->chunk_by_rank;
    while (placed < phase->n_chunks) {
        int32_t found = -1;
        for (int32_t k = 0; k < phase->n_chunks && found < 0; k++) {
            int ready = 1;
            for (int32_t r = 0; r < placed && ready; r++)
                ready = rank[r] != k;
            for (int32_t j = 0; j < s->n_operations && ready; j++) {
                if (phase->chunk_of[s->operations[j].instance] != k)
                    continue;
                for (int32_t d = phase->dep_first[j]; d < phase->dep_first[j + 1] && ready; d++) {
                    int32_t other = phase->chunk_of[s->operations[phase->deps[d]].instance];
                    int before = other == k;
                    for (int32_t r = 0; r < placed && !before; r++)
                        before = rank[r] == other;
                    ready = before;
                }
            }
            if (ready)
                found = k;
        }
        if (found < 0)
            return 0;
        rank[placed++] = found;
    }
    return 1;
}

/* The longest chunk's cost with the clusters in cluster_chunk. */
static double longest_chunk(const StepPhase *phase, const double *cluster_cost)
{
    double *load = phase->scratch + phase->n_clusters, longest = 0.0;
    for (int32_t k = 0; k < phase->n_chunks; k++)
        load[k] = 0.0;
    for (int32_t c = 0; c < phase->n_clusters; c++)
        load[phase->cluster_chunk[c]] += cluster_cost[c];
    for (int32_t k = 0; k < phase->n_chunks; k++)
        longest = load[k] > longest ? load[k] : longest;
    return longest;
}

/* Deals the clusters to the chunks again by their measured cost (longest processing time first). */
static void deal_chunks(StepPhase *phase)
{
    const NativeSystem *s = phase->s;
    double *cost = phase->scratch, *load = phase->scratch + phase->n_clusters;
    for (int32_t c = 0; c < phase->n_clusters; c++)
        cost[c] = 0.0;
    for (int32_t i = 0; i < s->n_instances; i++)
        cost[phase->cluster_of[i]] += phase->cost[i];
    for (int32_t j = 0; j < s->n_operations; j++)
        cost[phase->cluster_of[s->operations[j].instance]] += phase->op_cost[j];
    double before = longest_chunk(phase, cost);
    int32_t *order = phase->cluster_order;
    for (int32_t a = 1; a < phase->n_clusters; a++) {     /* insertion sort, costliest first */
        int32_t c = order[a], b = a;
        for (; b > 0 && cost[order[b - 1]] < cost[c]; b--)
            order[b] = order[b - 1];
        order[b] = c;
    }
    int32_t *previous = phase->cluster_chunk + phase->n_clusters;
    for (int32_t c = 0; c < phase->n_clusters; c++)
        previous[c] = phase->cluster_chunk[c];
    for (int32_t k = 0; k < phase->n_chunks; k++)
        load[k] = 0.0;
    for (int32_t a = 0; a < phase->n_clusters; a++) {
        int32_t best = 0;
        for (int32_t k = 1; k < phase->n_chunks; k++)
            best = load[k] < load[best] ? k : best;
        phase->cluster_chunk[order[a]] = best;
        load[best] += cost[order[a]];
    }
    if (longest_chunk(phase, cost) < REDEAL * before) {
        for (int32_t i = 0; i < s->n_instances; i++)
            phase->chunk_of[i] = phase->cluster_chunk[phase->cluster_of[i]];
        if (rank_chunks(phase))
            return;
    }
    for (int32_t c = 0; c < phase->n_clusters; c++)      /* kept (or back: the new deal has a cycle) */
        phase->cluster_chunk[c] = previous[c];
    for (int32_t i = 0; i < s->n_instances; i++)
        phase->chunk_of[i] = phase->cluster_chunk[phase->cluster_of[i]];
    rank_chunks(phase);
}

/* The failure of fused point n: with steps, the first failing step in instance order, else (or if none) the
 * first failing transfer of n + 1 in the schedule's order; 0 if none. */
static int fused_failure(NativeSystem *s, int64_t n, int steps)
{
    const StepPhase *phase = s->parallel;
    for (int32_t i = 0; steps && i < s->n_instances; i++)
        if (n % s->instances[i].step_multiple == 0 && step_outcome(s, i, n))
            return 1;
    const ChunkFailure *first = NULL;
    for (int32_t k = 0; k < phase->n_chunks; k++) {
        const ChunkFailure *f = &phase->failures[k];
        if (f->operation >= 0 && (first == NULL || f->operation < first->operation))
            first = f;
    }
    if (first != NULL)
        return fail(s, FAILED_TRANSFER, n + 1, s->operations[first->operation].instance, first->block,
                    first->status);
    return 0;
}

/* Point n fused: the steps at n and the transfers of n + 1 on the threads. 0, or 1 with the failure set: the
 * first failing step in instance order, else the first failing transfer in the schedule's order. */
static int fused_point(NativeSystem *s, int64_t n)
{
    StepPhase *phase = s->parallel;
    phase->region++;
    phase->n = n;
    phase->timed = n % TIMED_EVERY == 0;
    phase->stepped = 0;
    phase->abort_sets = 0;
    pool_run(phase->pool, fused_task, phase, 2 * phase->n_chunks);
    if (phase->timed)
        deal_chunks(phase);
    return fused_failure(s, n, 1);
}

/* ---------------------------------------------------------------------------- fused segments
 * Consecutive fused points [begin, end) in one pool run, no barrier between them: task k runs chunk k through
 * every point (its columns of the row, its steps at n, its transfers of n + 1) and publishes the region of its
 * last steps (its lane, a line of its own). Before the transfers of n + 1 it waits for every other chunk's lane
 * (no set before every step at n, as in the sequential loop, none after a step that failed or asked to
 * terminate; and every copy of n, done before its chunk's steps at n, has read the blocks the gets of n + 1
 * write), then for its cross-chunk dependencies' marks of this region, as fused_point. Each chunk records the
 * probes of the blocks only its own clusters write, after its transfers and before its next ones. Tasks never
 * wait for tasks not yet running: each of the n_chunks <= threads tasks holds a thread for the whole run. A
 * transfer that fails ends the run at its point; a chunk already past its transfers may step its FMUs once
 * more (unseen: the error ends the run, its rows are those before). */
#define SEGMENT TIMED_EVERY /* points per segment at most: they end at its multiples (deal_chunks, PROBE_POINTS) */
#define PAUSE 64            /* after a segment with a slow wait, PAUSE << (slow ones in a row, <= SLOW_MAX) points */
#define SLOW_MAX 8          /* fused one by one (fused_point) */

static void record_columns(StepPhase *phase, int32_t k, int64_t row)
{
    const NativeSystem *s = phase->s;
    double *out = s->rows + row * (s->n_probes + s->n_fault_columns);
    for (int32_t i = 0; i < s->n_probes; i++)
        if (phase->cluster_chunk[phase->probe_cluster[i]] == k)
            out[i] = value_at(&s->blocks[s->probes[i].block], s->probes[i].offset);
}

/* A slow wait in region: the segment ends two regions on (no chunk can have stepped there yet: a chunk steps
 * region + 2 only after the waiter's steps of region + 1), at the earliest such end any chunk asked for. */
static void cut_segment(StepPhase *phase, int64_t region)
{
    int64_t cut = __atomic_load_n(&phase->cut, __ATOMIC_ACQUIRE);
    while ((cut == 0 || region + 2 < cut) &&
           !__atomic_compare_exchange_n(&phase->cut, &cut, region + 2, 0, __ATOMIC_ACQ_REL, __ATOMIC_ACQUIRE))
        ;
}

static void segment_task(void *context, int32_t k)
{
    StepPhase *phase = context;
    const NativeSystem *s = phase->s;
    int64_t row = phase->segment_row;
    for (int64_t n = phase->segment_begin; n < phase->segment_end; n++) {
        int64_t region = phase->region + 1 + (n - phase->segment_begin);
        int64_t cut = __atomic_load_n(&phase->cut, __ATOMIC_ACQUIRE);
        if (__atomic_load_n(&phase->transfer_abort, __ATOMIC_ACQUIRE) || (cut != 0 && region >= cut))
            return;
        int timed = n % TIMED_EVERY == 0;
        if (n % s->record_every == 0 && row++ < s->row_capacity)
            record_columns(phase, k, row - 1);
        if (chunk_steps(phase, k, n, timed))
            __atomic_store_n(&phase->step_abort, region, __ATOMIC_RELAXED);
        __atomic_store_n(&phase->lanes[k].region, region, __ATOMIC_RELEASE);
        for (int32_t j = 0; j < phase->n_chunks; j++) {
            int waited = j == k ? 1 : pool_wait_until(&phase->lanes[j].region, region, &phase->transfer_abort);
            if (waited == 0)
                return;
            phase->failures[k].slow |= waited == 2;
        }
        if (__atomic_load_n(&phase->step_abort, __ATOMIC_RELAXED))
            return;
        if (chunk_transfers(phase, k, n + 1, region, timed, 1)) {
            __atomic_store_n(&phase->transfer_abort, region, __ATOMIC_RELEASE);
            return;
        }
        if (n == phase->segment_begin)
            phase->failures[k].slow = 0;     /* the first point: a thread may be waking up */
        else if (phase->failures[k].slow)
            cut_segment(phase, region);
    }
}

/* Points [n, *end) fused in one segment, *end moved back where a slow wait cut it; 0, or 1 with the failure set
 * as fused_point sets it (the rows up to the failing point recorded). */
static int fused_segment(NativeSystem *s, int64_t n, int64_t *until)
{
    StepPhase *phase = s->parallel;
    int64_t end = *until;
    phase->segment_begin = n;
    phase->segment_end = end;
    phase->segment_row = s->n_rows;
    phase->step_abort = phase->transfer_abort = phase->cut = 0;
    for (int32_t k = 0; k < phase->n_chunks; k++)
        phase->failures[k] = (ChunkFailure){.operation = -1};
    for (int32_t b = 0; b < s->n_blocks; b++) {          /* the values to the shadow during the segment */
        NativeBlock *block = &s->blocks[b];
        phase->own_values[b] = block->values;
        block->values = phase->shadow + phase->shadow_at[b];
        memcpy(block->values, phase->own_values[b], block_bytes(block));
    }
    pool_run(phase->pool, segment_task, phase, phase->n_chunks);
    for (int32_t b = 0; b < s->n_blocks; b++) {          /* and back */
        NativeBlock *block = &s->blocks[b];
        memcpy(phase->own_values[b], block->values, block_bytes(block));
        block->values = phase->own_values[b];
    }
    int64_t region = phase->region, step_abort = phase->step_abort, transfer_abort = phase->transfer_abort;
    phase->region += end - n;
    int64_t stop = end, failed = 0;          /* the rows of [n, stop) and of a failing point */
    if (phase->cut != 0 && n + (phase->cut - region - 1) < end)
        stop = *until = n + (phase->cut - region - 1);
    if (transfer_abort && (!step_abort || transfer_abort < step_abort))
        failed = transfer_abort;
    else if (step_abort)
        failed = step_abort;
    if (failed)
        stop = n + (failed - region - 1) + 1;
    int64_t every = s->record_every, due = (stop - 1) / every - (n + every - 1) / every + 1;   /* rows in [n, stop) */
    s->n_rows = s->n_rows + due < s->row_capacity ? s->n_rows + due : s->row_capacity;
    phase->points_on_threads += stop - n;
    int slow = 0;
    for (int32_t k = 0; k < phase->n_chunks; k++)
        slow |= phase->failures[k].slow;
    if (slow) {                              /* a thread was not running: points one by one for a while, */
        phase->segment_pause = (int64_t)PAUSE << phase->slow_segments;   /* longer each time in a row */
        phase->slow_segments += phase->slow_segments < SLOW_MAX;
    } else {
        phase->slow_segments = 0;
    }
    if (n % TIMED_EVERY == 0)
        deal_chunks(phase);
    /* (after a failing transfer, the statuses may be those of a step after it: not looked at) */
    return failed ? fused_failure(s, stop - 1, failed == step_abort) : 0;
}

static int32_t find_root(int32_t *parent, int32_t i)
{
    while (parent[i] != i)
        i = parent[i] = parent[parent[i]];
    return i;
}

/* The segments' tables (fused_segment), if the system allows them: 1 if so. */
static int segments_start(StepPhase *phase)
{
    const NativeSystem *s = phase->s;
    if (s->n_fault_columns > 0 || posix_memalign((void **)&phase->lanes, 64,
                                                  (size_t)phase->n_chunks * sizeof *phase->lanes) != 0) {
        phase->lanes = NULL;
        return 0;
    }
    for (int32_t k = 0; k < phase->n_chunks; k++)
        phase->lanes[k].region = 0;
    size_t size = 0;
    phase->shadow_at = malloc((size_t)(s->n_blocks > 0 ? s->n_blocks : 1) * sizeof *phase->shadow_at);
    phase->own_values = malloc((size_t)(s->n_blocks > 0 ? s->n_blocks : 1) * sizeof *phase->own_values);
    if (phase->shadow_at == NULL || phase->own_values == NULL)
        return 0;
    for (int32_t b = 0; b < s->n_blocks; b++) {
        phase->shadow_at[b] = size;
        size += (block_bytes(&s->blocks[b]) + 63) / 64 * 64;
    }
    if (posix_memalign((void **)&phase->shadow, 64, size > 0 ? size : 64) != 0) {
        phase->shadow = NULL;
        return 0;
    }
    int32_t *writer = malloc((size_t)(s->n_blocks > 0 ? s->n_blocks : 1) * sizeof *writer);
    phase->probe_cluster = malloc((size_t)(s->n_probes > 0 ? s->n_probes : 1) * sizeof *phase->probe_cluster);
    if (writer == NULL || phase->probe_cluster == NULL) {
        free(writer);
        return 0;
    }
    for (int32_t b = 0; b < s->n_blocks; b++)
        writer[b] = -1;                                  /* the cluster writing block b, -2: several */
    for (int32_t j = 0; j < s->n_operations; j++) {
        const NativeOperation *op = &s->operations[j];
        int32_t cluster = phase->cluster_of[op->instance];
        for (int32_t e = 0; e < op->n_blocks + op->n_copies; e++) {
            int32_t b = e < op->n_blocks ? s->operation_blocks[op->first_block + e]
                                         : s->copies[op->first_copy + e - op->n_blocks].destination_block;
            if (e < op->n_blocks && s->blocks[b].is_input)
                continue;                                /* a set reads its block */
            writer[b] = writer[b] == -1 || writer[b] == cluster ? cluster : -2;
        }
    }
    int ok = 1;
    for (int32_t i = 0; i < s->n_probes; i++) {
        const NativeBlock *b = &s->blocks[s->probes[i].block];
        int32_t w = writer[s->probes[i].block];
        ok &= w != -2;
        phase->probe_cluster[i] = w >= 0 ? w : b->instance >= 0 && b->instance < s->n_instances
                                                 ? phase->cluster_of[b->instance] : 0;   /* never written */
    }
    free(writer);
    return ok;
}

/* The fused phase's tables (clusters, chunks, dependencies), if the system allows it: 1 if fused. */
static int fused_start(StepPhase *phase, int32_t n_threads)
{
    const NativeSystem *s = phase->s;
    int32_t ni = s->n_instances, no = s->n_operations, nb = s->n_blocks;
    if (s->node != NULL)
        return 0;
    for (int32_t j = 0; j < no; j++)
        if (s->operations[j].kind != OPERATION_TRANSFER)
            return 0;
    int32_t *getter = malloc((size_t)(nb > 0 ? nb : 1) * sizeof *getter);
    int32_t *parent = malloc((size_t)ni * sizeof *parent);
    phase->chunk_of = malloc((size_t)ni * sizeof *phase->chunk_of);
    phase->cluster_of = malloc((size_t)ni * sizeof *phase->cluster_of);
    phase->dep_first = calloc((size_t)no + 1, sizeof *phase->dep_first);
    phase->has_sets = calloc((size_t)(no > 0 ? no : 1), sizeof *phase->has_sets);
    phase->op_cost = calloc((size_t)(no > 0 ? no : 1), sizeof *phase->op_cost);
    int ok = getter != NULL && parent != NULL && phase->chunk_of != NULL &&
             phase->cluster_of != NULL && phase->dep_first != NULL && phase->has_sets != NULL && phase->op_cost != NULL;
    for (int32_t b = 0; ok && b < nb; b++)
        getter[b] = -1;
    for (int32_t j = 0; ok && j < no; j++) {                 /* who gets each output block (one operation) */
        const NativeOperation *op = &s->operations[j];
        for (int32_t b = 0; b < op->n_blocks; b++) {
            int32_t block = s->operation_blocks[op->first_block + b];
            if (s->blocks[block].is_input)
                phase->has_sets[j] = 1;
            else if (getter[block] >= 0)
                ok = 0;
            else
                getter[block] = j;
        }
    }
    /* dependencies: j copies from a block got before it, or gets a block copied from before it (counted in
     * dep_first, then written at fill) */
    int32_t *fill = ok ? malloc((size_t)(no > 0 ? no : 1) * sizeof *fill) : NULL;
    ok = ok && fill != NULL;
    for (int pass = 0; ok && pass < 2; pass++) {
        for (int32_t j = 0; j < no; j++) {
            const NativeOperation *op = &s->operations[j];
            for (int32_t c = 0; c < op->n_copies; c++) {
                int32_t g = getter[s->copies[op->first_copy + c].source_block];
                if (g < 0 || g == j)
                    continue;
                int32_t waiter = g < j ? j : g, waited = g < j ? g : j;
                if (pass)
                    phase->deps[fill[waiter]++] = waited;
                else
                    phase->dep_first[waiter + 1]++;
            }
        }
        if (pass)
            break;
        for (int32_t j = 0; j < no; j++) {
            phase->dep_first[j + 1] += phase->dep_first[j];
            fill[j] = phase->dep_first[j];
        }
        phase->deps = malloc((size_t)(phase->dep_first[no] > 0 ? phase->dep_first[no] : 1) * sizeof *phase->deps);
        ok = phase->deps != NULL;
    }
    free(fill);
    /* clusters: instances joined by their copies, except from a source feeding several instances */
    for (int32_t i = 0; ok && i < ni; i++)
        parent[i] = i;
    int32_t *first_fed = ok ? malloc((size_t)ni * sizeof *first_fed) : NULL;
    ok = ok && first_fed != NULL;
    for (int32_t i = 0; ok && i < ni; i++)
        first_fed[i] = -1;                              /* -2: feeds several */
    for (int32_t pass = 0; ok && pass < 2; pass++)
        for (int32_t j = 0; j < no; j++) {
            const NativeOperation *op = &s->operations[j];
            for (int32_t c = 0; c < op->n_copies; c++) {
                int32_t source = s->blocks[s->copies[op->first_copy + c].source_block].instance;
                if (source == op->instance)
                    continue;
                if (pass == 0)
                    first_fed[source] = first_fed[source] == -1 || first_fed[source] == op->instance
                                      ? op->instance : -2;
                else if (first_fed[source] >= 0)
                    parent[find_root(parent, source)] = find_root(parent, op->instance);
            }
        }
    free(first_fed);
    phase->n_clusters = 0;
    for (int32_t i = 0; ok && i < ni; i++)
        if (find_root(parent, i) == i)
            phase->cluster_of[i] = phase->n_clusters++;
    for (int32_t i = 0; ok && i < ni; i++)
        phase->cluster_of[i] = phase->cluster_of[find_root(parent, i)];
    if (ok && phase->n_clusters < n_threads) {          /* too few: every instance its own */
        for (int32_t i = 0; i < ni; i++)
            phase->cluster_of[i] = i;
        phase->n_clusters = ni;
    }
    free(getter);
    free(parent);
    if (!ok)
        return 0;
    phase->n_chunks = n_threads < phase->n_clusters ? n_threads : phase->n_clusters;
    phase->scratch = malloc((size_t)(phase->n_clusters + phase->n_chunks) * sizeof *phase->scratch);
    phase->cluster_order = malloc((size_t)phase->n_clusters * sizeof *phase->cluster_order);
    phase->cluster_chunk = malloc(2 * (size_t)phase->n_clusters * sizeof *phase->cluster_chunk);
    phase->chunk_by_rank = malloc((size_t)phase->n_chunks * sizeof *phase->chunk_by_rank);
    phase->members = malloc((size_t)ni * sizeof *phase->members);
    phase->member_first = malloc((size_t)(phase->n_chunks + 1) * sizeof *phase->member_first);
    phase->chunk_ops = malloc((size_t)(no > 0 ? no : 1) * sizeof *phase->chunk_ops);
    phase->chunk_op_first = malloc((size_t)(phase->n_chunks + 1) * sizeof *phase->chunk_op_first);
    if (posix_memalign((void **)&phase->marks, 64, (size_t)(no > 0 ? no : 1) * sizeof *phase->marks) != 0)
        phase->marks = NULL;
    if (posix_memalign((void **)&phase->failures, 64, (size_t)phase->n_chunks * sizeof *phase->failures) != 0)
        phase->failures = NULL;
    if (posix_memalign((void **)&phase->chunk_stepped, 64, (size_t)phase->n_chunks * sizeof *phase->chunk_stepped))
        phase->chunk_stepped = NULL;
    if (phase->scratch == NULL || phase->cluster_order == NULL || phase->cluster_chunk == NULL ||
        phase->marks == NULL || phase->failures == NULL || phase->chunk_by_rank == NULL ||
        phase->chunk_stepped == NULL || phase->members == NULL || phase->member_first == NULL ||
        phase->chunk_ops == NULL || phase->chunk_op_first == NULL)
        return 0;
    for (int32_t j = 0; j < no; j++)
        phase->marks[j].region = 0;
    for (int32_t k = 0; k < phase->n_chunks; k++)
        phase->chunk_stepped[k].region = 0;
    for (int32_t c = 0; c < phase->n_clusters; c++) {    /* before any timing: contiguous, even counts */
        phase->cluster_order[c] = c;
        phase->cluster_chunk[c] = (int32_t)((int64_t)c * phase->n_chunks / phase->n_clusters);
    }
    for (int32_t i = 0; i < ni; i++)
        phase->chunk_of[i] = phase->cluster_chunk[phase->cluster_of[i]];
    if (!rank_chunks(phase))
        return 0;
    phase->segments = segments_start(phase);
    return 1;
}

static void fused_free(StepPhase *phase)
{
    free(phase->chunk_of);
    free(phase->cluster_of);
    free(phase->dep_first);
    free(phase->deps);
    free(phase->has_sets);
    free(phase->op_cost);
    free(phase->scratch);
    free(phase->cluster_order);
    free(phase->cluster_chunk);
    free(phase->chunk_by_rank);
    free(phase->members);
    free(phase->member_first);
    free(phase->chunk_ops);
    free(phase->chunk_op_first);
    free(phase->marks);
    free(phase->chunk_stepped);
    free(phase->failures);
    free(phase->lanes);
    free(phase->probe_cluster);
    free(phase->shadow);
    free(phase->shadow_at);
    free(phase->own_values);
}

/* A recorded value as a double, whatever the block's type (as numpy converts it in the Python recorder). */
static double value_at(const NativeBlock *b, int32_t offset)
{
    if (b->kind == KIND_REAL)
        return ((const double *)b->values)[offset];
    if (b->kind == KIND_INT)
        return (double)((const int32_t *)b->values)[offset];
    return (double)bool_at(b, offset);
}

static void record_row(NativeSystem *s)
{
    double *row = s->rows + s->n_rows * (s->n_probes + s->n_fault_columns);
    for (int32_t i = 0; i < s->n_probes; i++)
        row[i] = value_at(&s->blocks[s->probes[i].block], s->probes[i].offset);
    for (int32_t i = 0; i < s->n_fault_columns; i++) {     /* columns can.<route>.fault */
        int32_t c = s->fault_columns[i];
        row[s->n_probes + i] = c >= 0 ? (s->routes[c].fault ? 1.0 : 0.0) : s->fault_values[-1 - c];
    }
    s->n_rows++;
}

/* Communication points n_begin .. n_end-1: at each n, a row if n % record_every == 0, every due instance steps,
 * then the operations due at n+1 run. The operations at n_begin must have run already (stepper_transfer, or the
 * previous call). The caller keeps the rows due in [n_begin, n_end) within row_capacity. */
STEPPER_EXPORT int stepper_advance(NativeSystem *s, int64_t n_begin, int64_t n_end)
{
    s->failure.where = FAILED_NOWHERE;
    s->failure.terminated = 0;
    s->n_rows = 0;
    for (int64_t n = n_begin; n < n_end; n++) {
        if (s->node != NULL)
            can_node_sleep(s->node, n);                  /* hil: until the deadline of point n + 1 */
        StepPhase *phase = s->parallel;
        int threads = phase != NULL && (phase->last_on_threads = on_threads(phase, n)) != 0;
        phase = threads ? phase : NULL;
        if (phase != NULL && phase->fused && phase->segments && phase->segment_pause > 0)
            phase->segment_pause--;
        else if (phase != NULL && phase->fused && phase->segments) {
            int64_t end = n - n % SEGMENT + SEGMENT < n_end ? n - n % SEGMENT + SEGMENT : n_end;
            int failed = fused_segment(s, n, &end);
            phase->previous_points = end - n;
            if (failed)
                return 1;
            n = end - 1;
            continue;
        }
        if (n % s->record_every == 0 && s->n_rows < s->row_capacity)
            record_row(s);
        if (phase != NULL)
            phase->points_on_threads++;
        if (phase != NULL && phase->fused) {
            if (fused_point(s, n))
                return 1;
            continue;
        }
        if (step_all(s, n, threads))
            return 1;
        if (stepper_transfer(s, n + 1))
            return 1;
    }
    return 0;
}

/* Whether the last step phase ran on the threads (every instance due there stepped, also after a failing one). */
STEPPER_EXPORT int32_t stepper_stepped_all(const NativeSystem *s)
{
    return s->parallel != NULL && s->parallel->last_on_threads;
}

/* Ends the threads of the step phase; returns the number of points stepped on them. */
STEPPER_EXPORT int64_t stepper_pool_stop(NativeSystem *s)
{
    StepPhase *phase = s->parallel;
    if (phase == NULL)
        return 0;
    int64_t points = phase->points_on_threads;
    pool_stop(phase->pool);
    fused_free(phase);
    free(phase->order);
    free(phase->cost);
    free(phase);
    s->parallel = NULL;
    return points;
}

/* The step phase on n_threads threads (the caller and n_threads - 1 workers) until stepper_pool_stop, always
 * or (adaptive) where they are faster; returns the number of threads (1: no pool, sequential). */
STEPPER_EXPORT int32_t stepper_pool_start(NativeSystem *s, int32_t n_threads, int64_t spin_ns, int32_t adaptive,
                                          int32_t fused)
{
    if (s->parallel != NULL || n_threads < 2 || s->n_instances < 2 || s->n_instances > POOL_MAX_TASKS)
        return s->parallel != NULL ? pool_threads(s->parallel->pool) : 1;
    StepPhase *phase = NULL;
    if (posix_memalign((void **)&phase, 64, sizeof *phase) != 0)    /* (its abort words: lines of their own) */
        return 1;
    *phase = (StepPhase){0};
    s->parallel = phase;
    phase->s = s;
    phase->adaptive = adaptive != 0;
    phase->on_threads = 1;
    phase->previous_n = -2;
    phase->order = malloc((size_t)s->n_instances * sizeof *phase->order);
    phase->cost = calloc((size_t)s->n_instances, sizeof *phase->cost);
    phase->pool = phase->order != NULL && phase->cost != NULL ? pool_start(n_threads, spin_ns) : NULL;
    if (phase->pool == NULL) {
        stepper_pool_stop(s);
        return 1;
    }
    for (int32_t i = 0; i < s->n_instances; i++)
        phase->order[i] = i;
    if (fused)
        phase->fused = fused_start(phase, pool_threads(phase->pool));
    return pool_threads(phase->pool);
}

/* CRC-8 SAE J1850 for the Python codec (orchestrator/can/crc.py), one call per frame. */
STEPPER_EXPORT int stepper_crc8(const uint8_t *data, int32_t length)
{
    return can_crc8(data, length);
}

/* python-can's udp_multicast wire format, for the tests (can_node.c). */
STEPPER_EXPORT int32_t stepper_wire_pack(const CanWireMessage *m, double timestamp, uint8_t *out, int32_t capacity)
{
    return can_wire_pack(m, timestamp, out, capacity);
}

STEPPER_EXPORT int stepper_wire_unpack(const uint8_t *in, int32_t length, CanWireMessage *m)
{
    return can_wire_unpack(in, length, m);
}

/* One route's point on a hil node, driven from Python (tests): as the stepping loop calls it. */
STEPPER_EXPORT int stepper_node_route(NativeNode *node, NativeRoute *r, int64_t step, double now,
                                      const double *values, double *positions, int *delivered)
{
    return can_node_route(node, r, step, now, values, positions, delivered);
}

/* Fresh run state of every CAN route (before the first transfer). */
STEPPER_EXPORT void stepper_reset_routes(NativeSystem *s)
{
    for (int32_t i = 0; i < s->n_routes; i++)
        can_route_reset(&s->routes[i]);
}

/* Layout check: Python compares these sizes with its ctypes.Structure definitions before the first call. */
STEPPER_EXPORT size_t stepper_struct_size(int32_t which)
{
    switch (which) {
    case 0: return sizeof(NativeSystem);
    case 1: return sizeof(NativeInstance);
    case 2: return sizeof(NativeBlock);
    case 3: return sizeof(NativeOperation);
    case 4: return sizeof(NativeCopy);
    case 5: return sizeof(NativeProbe);
    case 7: return sizeof(NativeRoute);
    case 8: return sizeof(NativeFlag);
    case 9: return sizeof(CanQueued);
    case 10: return sizeof(NativeNode);
    case 11: return sizeof(CanLogEntry);
    case 12: return sizeof(CanWireMessage);
    case 13: return sizeof(NativeNetwork);
    default: return sizeof(NativeFailure);
    }
}

/* -------------------------------------------------------------------------------------------- FMI 2 logger */

/* FMI 2 hands its logger a printf format and arguments, which ctypes cannot pass on to Python: this proxy
 * formats the message and calls one Python sink, which tells the instances apart by componentEnvironment. */
#include <stdarg.h>
#include <stdio.h>

typedef void (*FormattedLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String);
static FormattedLogger log_sink = NULL;

static void log_proxy(fmi2ComponentEnvironment environment, fmi2String instance, fmi2Status status,
                      fmi2String category, fmi2String format, ...)
{
    char message[4096];
    va_list args;
    if (!log_sink)
        return;
    va_start(args, format);
    vsnprintf(message, sizeof message, format ? format : "", args);
    va_end(args);
    log_sink(environment, instance, status, category, message);
}

/* Sets the sink (once per process) and returns the proxy to put in fmi2CallbackFunctions.logger. */
STEPPER_EXPORT fmi2CallbackLogger stepper_fmi2_log_proxy(FormattedLogger sink)
{
    log_sink = sink;
    return log_proxy;
}

/* -------------------------------------------------------------------------------------------- CSV rows */

/* Rows of doubles as CSV text, each value exactly as printf("%.17g") writes it (what numpy.savetxt with
 * fmt="%.17g" writes, nan as "nan"), fast: the 17 significant digits come from one long double scaling
 * (64-bit mantissa: about 0.02 units of error in the 17th digit); a value whose rounding that close to a
 * half could go either way is formatted by snprintf itself. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

static size_t format_digits(char *out, int negative, uint64_t digits, int exponent)
{
    char d[17];
    int n = 17;
    size_t k = 0;
    for (int i = 16; i >= 0; i--) { d[i] = (char)('0' + digits % 10); digits /= 10; }
    while (n > 1 && d[n - 1] == '0') n--;                    /* %g drops trailing zeros */
    if (negative) out[k++] = '-';
    if (exponent < -4 || exponent >= 17) {                   /* d.ddde+XX */
        int e = exponent < 0 ? -exponent : exponent;
        out[k++] = d[0];
        if (n > 1) { out[k++] = '.'; memcpy(out + k, d + 1, (size_t)(n - 1)); k += (size_t)(n - 1); }
        out[k++] = 'e';
        out[k++] = exponent < 0 ? '-' : '+';
        if (e >= 100) out[k++] = (char)('0' + e / 100);
        out[k++] = (char)('0' + e / 10 % 10);
        out[k++] = (char)('0' + e % 10);
    } else if (exponent >= 0) {                              /* ddd.ddd */
        int whole = exponent + 1;
        for (int i = 0; i < whole; i++) out[k++] = i < n ? d[i] : '0';
        if (n > whole) { out[k++] = '.'; memcpy(out + k, d + whole, (size_t)(n - whole)); k += (size_t)(n - whole); }
    } else {                                                 /* 0.000ddd */
        out[k++] = '0'; out[k++] = '.';
        for (int i = 0; i < -exponent - 1; i++) out[k++] = '0';
        memcpy(out + k, d, (size_t)n); k += (size_t)n;
    }
    return k;
}

static long double power_of_ten(int n)     /* exact for 0 <= n <= 27 (5^27 < 2^64) */
{
    static const long double table[28] = {     /* constant: no state shared by threads */
        1e0L, 1e1L, 1e2L, 1e3L, 1e4L, 1e5L, 1e6L, 1e7L, 1e8L, 1e9L, 1e10L, 1e11L, 1e12L, 1e13L, 1e14L,
        1e15L, 1e16L, 1e17L, 1e18L, 1e19L, 1e20L, 1e21L, 1e22L, 1e23L, 1e24L, 1e25L, 1e26L, 1e27L};
    return n < 28 ? table[n] : powl(10.0L, (long double)n);
}

static size_t format_double(char *out, double v)
{
    if (isnan(v)) { memcpy(out, "nan", 3); return 3; }
    if (isinf(v)) { if (v < 0) { memcpy(out, "-inf", 4); return 4; } memcpy(out, "inf", 3); return 3; }
    if (v == 0.0) { if (signbit(v)) { memcpy(out, "-0", 2); return 2; } out[0] = '0'; return 1; }
    {
        long double x = fabsl((long double)v), scaled, fraction;
        int e2;
        frexp(v, &e2);                                       /* 2^(e2-1) <= |v| < 2^e2 */
        int exponent = (int)floor((e2 - 1) * 0.30102999566398120);   /* floor(log10|v|) or one less */
        for (int attempt = 0; attempt < 3; attempt++) {
            int shift = 16 - exponent;
            scaled = shift >= 0 ? x * power_of_ten(shift) : x / power_of_ten(-shift);
            if (scaled < 1e16L) { exponent--; continue; }
            if (scaled >= 1e17L) { exponent++; continue; }
            break;
        }
        uint64_t whole = scaled >= 1e16L && scaled < 1e17L ? (uint64_t)scaled : 0;   /* = floorl(scaled) */
        fraction = scaled - (long double)whole;
        /* error of scaled: one rounding (2^-64 relative: < 0.006 units) with an exact power of ten, about
         * three times that with powl's */
        if (scaled < 1e16L || scaled >= 1e17L ||
            fabsl(fraction - 0.5L) < (abs(16 - exponent) < 28 ? 0.01L : 0.03L)) {
            int n = snprintf(out, 32, "%.17g", v);             /* the close cases: printf decides */
            return n > 0 ? (size_t)n : 0;
        }
        {
            uint64_t digits = whole + (fraction > 0.5L);      /* = floorl(scaled + 0.5L) away from the half */
            if (digits >= 100000000000000000ULL) { digits /= 10; exponent++; }
            return format_digits(out, signbit(v) != 0, digits, exponent);
        }
    }
}

/* Rows [n_rows][n_columns] as CSV lines into out (capacity bytes, 32 per value is always enough); returns
 * the number of bytes written, 0 if out is too small. */
STEPPER_EXPORT size_t stepper_format_csv(const double *rows, int64_t n_rows, int32_t n_columns, char *out,
                                         size_t capacity)
{
    size_t k = 0;
    for (int64_t r = 0; r < n_rows; r++) {
        for (int32_t c = 0; c < n_columns; c++) {
            if (capacity - k < 34)
                return 0;
            k += format_double(out + k, rows[r * n_columns + c]);
            out[k++] = c + 1 < n_columns ? ',' : '\n';
        }
    }
    return k;
}
