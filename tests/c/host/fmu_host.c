/* fmu_host: a plain C importer for the FMI 2.0 / 3.0 Co-Simulation FMUs of this repository.
 *
 * It dlopens one FMU binary, resolves the FMI functions with dlsym and drives them. It knows nothing about any
 * particular model: the value references, the GUID / instantiationToken and the step size come from the command
 * line (tests/fmu/test_sanitizers.py reads them from modelDescription.xml; this program never parses XML).
 *
 *   fmu_host [options] LIBRARY.so FMI_VERSION GUID MODE [ARG]
 *
 * Modes
 *   run          instantiate, (FMI 2: setupExperiment) enter/exit initialization (inputs set in initialization
 *                mode), N doSteps of h, get the -o outputs, print them, free.
 *   cycles K     K times: instantiate, initialize, N steps with getFMUstate half way, serialize / deserialize /
 *                setFMUstate and replay the second half (must reproduce the outputs bit for bit), terminate,
 *                free. For leak checks (valgrind, LeakSanitizer).
 *   abuse        a sequence of wrong calls, each on its own fresh instance, each checked for the expected status
 *                (Error, or NULL from instantiate); prints a summary, exits 1 if any expectation fails.
 *   loop N       run with N steps and print the wall time per step (the "plain C loop" benchmark floor).
 *
 * Options (before the positional arguments)
 *   -s STEP        communication step size h (default 1e-3)
 *   -n STEPS       number of steps (run: default 100, cycles: default 10)
 *   -t T0          start time (default 0)
 *   -i VR=v[,v..]  a Float64 input and its value(s) (FMI 3: one value per array element; FMI 2: one value)
 *   -o VR[:N]      a Float64 output with N values (FMI 3 array length; FMI 2: N = 1)
 *   -p VR[:N]=BAD  abuse: a bounded Float64 parameter and a value outside its range
 *   -f VR[:N]=OK   abuse: a fixed (non-tunable) Float64 parameter and a valid value for it
 *   -u VR          abuse: a value reference the FMU does not have (4294967295 is always tried as well)
 *   -k             keep the library loaded at exit (no dlclose): readable valgrind stacks
 *   -L             cycles: lose one FMU state per cycle on purpose (self-test: the leak checkers must see it)
 *   -v             print the FMU's log messages on stderr (also with FMU_HOST_VERBOSE=1)
 *
 * Output of run / loop: one line per output value, "out VR INDEX VALUE" with VALUE printed %.17g, so that a
 * reader gets the double back bit for bit. Exit status: 0 success, 1 a failed call or expectation, 2 usage. */
#define _POSIX_C_SOURCE 200809L

#include <dlfcn.h>
#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2FunctionTypes.h"
#include "fmi3FunctionTypes.h"

#define MAX_SPECS 256
#define MAX_VALUES 64
#define INSTANCE_NAME "fmu_host"

/* ------------------------------------------------------------------------------------------------ options */

typedef struct {
    unsigned vr;
    size_t n;
    double v[MAX_VALUES];
} Spec;

typedef struct {
    const char *library;
    int fmi;
    const char *guid;
    const char *mode;
    long arg;
    double h, t0;
    long steps;
    Spec in[MAX_SPECS];
    size_t n_in;
    Spec out[MAX_SPECS];
    size_t n_out;
    Spec bad_param;
    int has_bad_param;
    Spec fixed_param;
    int has_fixed_param;
    unsigned unknown_vr;
    int has_unknown_vr;
    int keep_loaded;
    int leak_state;
    int verbose;
} Options;

static void usage(void)
{
    fputs("usage: fmu_host [-s STEP] [-n STEPS] [-t T0] [-i VR=v[,v..]]... [-o VR[:N]]... [-p VR[:N]=BAD]\n"
          "                [-f VR[:N]=OK] [-u VR] [-k] [-L] [-v] LIBRARY.so 2|3 GUID run|cycles K|abuse|loop N\n",
          stderr);
    exit(2);
}

static double parse_double(const char *s)
{
    char *end;
    double x;
    errno = 0;
    x = strtod(s, &end);
    if (end == s || *end || errno == ERANGE) {
        fprintf(stderr, "fmu_host: not a number: \"%s\"\n", s);
        usage();
    }
    return x;
}

static long parse_long(const char *s, long lo, long hi)
{
    char *end;
    long x;
    errno = 0;
    x = strtol(s, &end, 10);
    if (end == s || *end || errno || x < lo || x > hi) {
        fprintf(stderr, "fmu_host: not an integer in [%ld, %ld]: \"%s\"\n", lo, hi, s);
        usage();
    }
    return x;
}

/* "VR", "VR:N", "VR=v,v", "VR:N=v" (one value given for N elements is repeated). */
static Spec parse_spec(const char *text, int need_values)
{
    Spec s;
    char buffer[4096];
    char *eq, *colon, *tok, *save = NULL;
    size_t n_given = 0, k;
    memset(&s, 0, sizeof s);
    if (strlen(text) >= sizeof buffer) usage();
    strcpy(buffer, text);
    eq = strchr(buffer, '=');
    if (eq) *eq = '\0';
    if (need_values && !eq) {
        fprintf(stderr, "fmu_host: \"%s\" needs =value\n", text);
        usage();
    }
    colon = strchr(buffer, ':');
    if (colon) *colon = '\0';
    s.vr = (unsigned)parse_long(buffer, 0, 4294967295L);
    s.n = colon ? (size_t)parse_long(colon + 1, 1, MAX_VALUES) : 0;
    if (eq) {
        for (tok = strtok_r(eq + 1, ",", &save); tok; tok = strtok_r(NULL, ",", &save)) {
            if (n_given >= MAX_VALUES) usage();
            s.v[n_given++] = parse_double(tok);
        }
        if (n_given == 0) usage();
        if (s.n == 0) s.n = n_given;
        else if (n_given == 1) for (k = 1; k < s.n; k++) s.v[k] = s.v[0];
        else if (n_given != s.n) usage();
    }
    if (s.n == 0) s.n = 1;
    return s;
}

static void parse_options(int argc, char **argv, Options *o)
{
    int i;
    memset(o, 0, sizeof *o);
    o->h = 1e-3;
    o->steps = -1;
    o->verbose = getenv("FMU_HOST_VERBOSE") && *getenv("FMU_HOST_VERBOSE") && strcmp(getenv("FMU_HOST_VERBOSE"), "0");
    for (i = 1; i < argc && argv[i][0] == '-' && argv[i][1]; i++) {
        const char *opt = argv[i];
        if (opt[2]) usage();
        if (opt[1] == 'k') { o->keep_loaded = 1; continue; }
        if (opt[1] == 'v') { o->verbose = 1; continue; }
        if (opt[1] == 'L') { o->leak_state = 1; continue; }
        if (i + 1 >= argc) usage();
        switch (opt[1]) {
        case 's': o->h = parse_double(argv[++i]); break;
        case 'n': o->steps = parse_long(argv[++i], 0, 2000000000L); break;
        case 't': o->t0 = parse_double(argv[++i]); break;
        case 'i':
            if (o->n_in >= MAX_SPECS) usage();
            o->in[o->n_in++] = parse_spec(argv[++i], 1);
            break;
        case 'o':
            if (o->n_out >= MAX_SPECS) usage();
            o->out[o->n_out++] = parse_spec(argv[++i], 0);
            break;
        case 'p': o->bad_param = parse_spec(argv[++i], 1); o->has_bad_param = 1; break;
        case 'f': o->fixed_param = parse_spec(argv[++i], 1); o->has_fixed_param = 1; break;
        case 'u': o->unknown_vr = (unsigned)parse_long(argv[++i], 0, 4294967295L); o->has_unknown_vr = 1; break;
        default: usage();
        }
    }
    if (argc - i < 4) usage();
    o->library = argv[i];
    o->fmi = (int)parse_long(argv[i + 1], 2, 3);
    o->guid = argv[i + 2];
    o->mode = argv[i + 3];
    if (!strcmp(o->mode, "cycles") || !strcmp(o->mode, "loop")) {
        if (argc - i != 5) usage();
        o->arg = parse_long(argv[i + 4], 1, 2000000000L);
    } else if (!strcmp(o->mode, "run") || !strcmp(o->mode, "abuse")) {
        if (argc - i != 4) usage();
    } else {
        usage();
    }
    if (o->steps < 0) o->steps = !strcmp(o->mode, "cycles") ? 10 : 100;
    if (o->fmi == 2) {   /* FMI 2 has no arrays: every vr is one scalar */
        size_t k;
        for (k = 0; k < o->n_in; k++) if (o->in[k].n != 1) usage();
        for (k = 0; k < o->n_out; k++) if (o->out[k].n != 1) usage();
        if (o->has_bad_param && o->bad_param.n != 1) usage();
        if (o->has_fixed_param && o->fixed_param.n != 1) usage();
    }
}

/* -------------------------------------------------------------------------------- logging and memory */

static int g_verbose;
static long g_messages[5];     /* messages received, by status OK .. Fatal */
static long g_allocs, g_frees; /* FMI 2 allocateMemory / freeMemory calls (non-NULL) */

static const char *status_name(int s)
{
    static const char *names[] = {"OK", "Warning", "Discard", "Error", "Fatal"};
    return s >= 0 && s <= 4 ? names[s] : "invalid";
}

static void count_message(int status)
{
    g_messages[status >= 0 && status <= 4 ? status : 4]++;
}

static void logger2(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                    fmi2String message, ...)
{
    (void)env;
    count_message((int)status);
    if (g_verbose) {
        va_list args;
        fprintf(stderr, "[%s] %s %s: ", name ? name : "?", status_name((int)status), category ? category : "?");
        va_start(args, message);
        if (message) vfprintf(stderr, message, args);
        va_end(args);
        fputc('\n', stderr);
    }
}

static void logger3(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message)
{
    (void)env;
    count_message((int)status);
    if (g_verbose)
        fprintf(stderr, "[fmi3] %s %s: %s\n", status_name((int)status), category ? category : "?",
                message ? message : "(null)");
}

static void *alloc2(size_t n, size_t size)
{
    void *p = calloc(n, size);
    if (p) g_allocs++;
    return p;
}

static void free2(void *p)
{
    if (p) g_frees++;
    free(p);
}

/* ------------------------------------------------------------------------------------------- the FMU */

typedef struct {
    int fmi;
    void *lib;
    const char *guid;
    char resource_uri[4200];    /* FMI 2: file URI of resources/ */
    char resource_path[4200];   /* FMI 3: path of resources/ with a trailing slash */
    fmi2CallbackFunctions callbacks;
    /* FMI 2 */
    fmi2InstantiateTYPE *instantiate2;
    fmi2FreeInstanceTYPE *free2;
    fmi2SetDebugLoggingTYPE *set_debug_logging2;
    fmi2SetupExperimentTYPE *setup_experiment2;
    fmi2EnterInitializationModeTYPE *enter_init2;
    fmi2ExitInitializationModeTYPE *exit_init2;
    fmi2TerminateTYPE *terminate2;
    fmi2ResetTYPE *reset2;
    fmi2GetRealTYPE *get_real2;
    fmi2SetRealTYPE *set_real2;
    fmi2GetIntegerTYPE *get_integer2;
    fmi2DoStepTYPE *do_step2;
    fmi2GetFMUstateTYPE *get_state2;
    fmi2SetFMUstateTYPE *set_state2;
    fmi2FreeFMUstateTYPE *free_state2;
    fmi2SerializedFMUstateSizeTYPE *serialized_size2;
    fmi2SerializeFMUstateTYPE *serialize2;
    fmi2DeSerializeFMUstateTYPE *deserialize2;
    /* FMI 3 */
    fmi3InstantiateCoSimulationTYPE *instantiate3;
    fmi3InstantiateModelExchangeTYPE *instantiate_me3;
    fmi3FreeInstanceTYPE *free3;
    fmi3SetDebugLoggingTYPE *set_debug_logging3;
    fmi3EnterInitializationModeTYPE *enter_init3;
    fmi3ExitInitializationModeTYPE *exit_init3;
    fmi3TerminateTYPE *terminate3;
    fmi3ResetTYPE *reset3;
    fmi3GetFloat64TYPE *get_float64;
    fmi3SetFloat64TYPE *set_float64;
    fmi3GetInt32TYPE *get_int32;
    fmi3DoStepTYPE *do_step3;
    fmi3GetFMUStateTYPE *get_state3;
    fmi3SetFMUStateTYPE *set_state3;
    fmi3FreeFMUStateTYPE *free_state3;
    fmi3SerializedFMUStateSizeTYPE *serialized_size3;
    fmi3SerializeFMUStateTYPE *serialize3;
    fmi3DeserializeFMUStateTYPE *deserialize3;
} Fmu;

/* dlsym returns an object pointer; ISO C has no conversion to a function pointer, POSIX guarantees the copy. */
static int resolve(void *lib, const char *name, void *fp, size_t fp_size)
{
    void *sym = dlsym(lib, name);
    if (!sym) {
        fprintf(stderr, "fmu_host: symbol %s not found: %s\n", name, dlerror());
        return 0;
    }
    if (fp_size != sizeof sym) return 0;
    memcpy(fp, &sym, fp_size);
    return 1;
}
#define RESOLVE(field, name) ok &= resolve(f->lib, name, &f->field, sizeof f->field)

static void resource_locations(Fmu *f, const char *library)
{
    /* LIBRARY = <unzipdir>/binaries/<platform>/<model>.so, so resources are <unzipdir>/resources */
    char dir[4096];
    char *slash;
    int up;
    snprintf(dir, sizeof dir, "%s", library);
    for (up = 0; up < 3; up++) {
        slash = strrchr(dir, '/');
        if (!slash) { snprintf(dir, sizeof dir, "."); break; }
        *slash = '\0';
    }
    snprintf(f->resource_uri, sizeof f->resource_uri, "file://%s/resources", dir);
    snprintf(f->resource_path, sizeof f->resource_path, "%s/resources/", dir);
}

static int fmu_load(Fmu *f, const Options *o)
{
    int ok = 1;
    memset(f, 0, sizeof *f);
    f->fmi = o->fmi;
    f->guid = o->guid;
    resource_locations(f, o->library);
    f->lib = dlopen(o->library, RTLD_NOW | RTLD_LOCAL);
    if (!f->lib) {
        fprintf(stderr, "fmu_host: dlopen failed: %s\n", dlerror());
        return 0;
    }
    f->callbacks.logger = logger2;
    f->callbacks.allocateMemory = alloc2;
    f->callbacks.freeMemory = free2;
    f->callbacks.stepFinished = NULL;
    f->callbacks.componentEnvironment = f;
    if (f->fmi == 2) {
        RESOLVE(instantiate2, "fmi2Instantiate");
        RESOLVE(free2, "fmi2FreeInstance");
        RESOLVE(set_debug_logging2, "fmi2SetDebugLogging");
        RESOLVE(setup_experiment2, "fmi2SetupExperiment");
        RESOLVE(enter_init2, "fmi2EnterInitializationMode");
        RESOLVE(exit_init2, "fmi2ExitInitializationMode");
        RESOLVE(terminate2, "fmi2Terminate");
        RESOLVE(reset2, "fmi2Reset");
        RESOLVE(get_real2, "fmi2GetReal");
        RESOLVE(set_real2, "fmi2SetReal");
        RESOLVE(get_integer2, "fmi2GetInteger");
        RESOLVE(do_step2, "fmi2DoStep");
        RESOLVE(get_state2, "fmi2GetFMUstate");
        RESOLVE(set_state2, "fmi2SetFMUstate");
        RESOLVE(free_state2, "fmi2FreeFMUstate");
        RESOLVE(serialized_size2, "fmi2SerializedFMUstateSize");
        RESOLVE(serialize2, "fmi2SerializeFMUstate");
        RESOLVE(deserialize2, "fmi2DeSerializeFMUstate");
    } else {
        RESOLVE(instantiate3, "fmi3InstantiateCoSimulation");
        RESOLVE(instantiate_me3, "fmi3InstantiateModelExchange");
        RESOLVE(free3, "fmi3FreeInstance");
        RESOLVE(set_debug_logging3, "fmi3SetDebugLogging");
        RESOLVE(enter_init3, "fmi3EnterInitializationMode");
        RESOLVE(exit_init3, "fmi3ExitInitializationMode");
        RESOLVE(terminate3, "fmi3Terminate");
        RESOLVE(reset3, "fmi3Reset");
        RESOLVE(get_float64, "fmi3GetFloat64");
        RESOLVE(set_float64, "fmi3SetFloat64");
        RESOLVE(get_int32, "fmi3GetInt32");
        RESOLVE(do_step3, "fmi3DoStep");
        RESOLVE(get_state3, "fmi3GetFMUState");
        RESOLVE(set_state3, "fmi3SetFMUState");
        RESOLVE(free_state3, "fmi3FreeFMUState");
        RESOLVE(serialized_size3, "fmi3SerializedFMUStateSize");
        RESOLVE(serialize3, "fmi3SerializeFMUState");
        RESOLVE(deserialize3, "fmi3DeserializeFMUState");
    }
    return ok;
}

/* Thin version-independent wrappers: every one returns the FMI status as an int (0 OK .. 4 Fatal). */

static void *fmu_instantiate_with(Fmu *f, const char *guid)
{
    if (f->fmi == 2)
        return f->instantiate2(INSTANCE_NAME, fmi2CoSimulation, guid, f->resource_uri, &f->callbacks, fmi2False,
                               fmi2False);
    return f->instantiate3(INSTANCE_NAME, guid, f->resource_path, fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0,
                           f, logger3, NULL);
}

static void *fmu_instantiate(Fmu *f)
{
    return fmu_instantiate_with(f, f->guid);
}

static void fmu_free(Fmu *f, void *c)
{
    if (f->fmi == 2) f->free2(c);
    else f->free3(c);
}

static int fmu_enter_init(Fmu *f, void *c, double t0)
{
    if (f->fmi == 2) {
        int s = f->setup_experiment2(c, fmi2False, 0.0, t0, fmi2False, 0.0);
        if (s > fmi2Warning) return s;
        return f->enter_init2(c);
    }
    return f->enter_init3(c, fmi3False, 0.0, t0, fmi3False, 0.0);
}

static int fmu_exit_init(Fmu *f, void *c)
{
    return f->fmi == 2 ? (int)f->exit_init2(c) : (int)f->exit_init3(c);
}

static int fmu_terminate(Fmu *f, void *c)
{
    return f->fmi == 2 ? (int)f->terminate2(c) : (int)f->terminate3(c);
}

static int fmu_reset(Fmu *f, void *c)
{
    return f->fmi == 2 ? (int)f->reset2(c) : (int)f->reset3(c);
}

static int fmu_step(Fmu *f, void *c, double t, double h)
{
    fmi3Boolean event = fmi3False, terminate = fmi3False, early = fmi3False;
    fmi3Float64 last = 0.0;
    if (f->fmi == 2) return f->do_step2(c, t, h, fmi2False);
    return f->do_step3(c, t, h, fmi3False, &event, &terminate, &early, &last);
}

static int fmu_set(Fmu *f, void *c, const Spec *s)
{
    if (f->fmi == 2) return f->set_real2(c, &s->vr, 1, s->v);
    return f->set_float64(c, &s->vr, 1, s->v, s->n);
}

static int fmu_get(Fmu *f, void *c, const Spec *s, double *values)
{
    if (f->fmi == 2) return f->get_real2(c, &s->vr, 1, values);
    return f->get_float64(c, &s->vr, 1, values, s->n);
}

static int fmu_get_state(Fmu *f, void *c, void **state)
{
    return f->fmi == 2 ? (int)f->get_state2(c, state) : (int)f->get_state3(c, state);
}

static int fmu_set_state(Fmu *f, void *c, void *state)
{
    return f->fmi == 2 ? (int)f->set_state2(c, state) : (int)f->set_state3(c, state);
}

static int fmu_free_state(Fmu *f, void *c, void **state)
{
    return f->fmi == 2 ? (int)f->free_state2(c, state) : (int)f->free_state3(c, state);
}

static int fmu_serialized_size(Fmu *f, void *c, void *state, size_t *size)
{
    return f->fmi == 2 ? (int)f->serialized_size2(c, state, size) : (int)f->serialized_size3(c, state, size);
}

static int fmu_serialize(Fmu *f, void *c, void *state, unsigned char *buffer, size_t size)
{
    if (f->fmi == 2) return f->serialize2(c, state, (fmi2Byte *)buffer, size);
    return f->serialize3(c, state, (fmi3Byte *)buffer, size);
}

static int fmu_deserialize(Fmu *f, void *c, const unsigned char *buffer, size_t size, void **state)
{
    if (f->fmi == 2) return f->deserialize2(c, (const fmi2Byte *)buffer, size, state);
    return f->deserialize3(c, (const fmi3Byte *)buffer, size, state);
}

/* -------------------------------------------------------------------------------------- run / cycles */

static size_t total_outputs(const Options *o)
{
    size_t k, n = 0;
    for (k = 0; k < o->n_out; k++) n += o->out[k].n;
    return n;
}

#define CALL(what, expr)                                                                          \
    do {                                                                                          \
        int st_ = (int)(expr);                                                                    \
        if (st_ > fmi2Warning) {                                                                  \
            fprintf(stderr, "fmu_host: %s returned %s\n", what, status_name(st_));                \
            return 0;                                                                             \
        }                                                                                         \
    } while (0)

/* Instantiated -> initialization (inputs set there) -> Step Mode. */
static int initialize(Fmu *f, void *c, const Options *o)
{
    size_t k;
    CALL("enter initialization mode", fmu_enter_init(f, c, o->t0));
    for (k = 0; k < o->n_in; k++) CALL("set input", fmu_set(f, c, &o->in[k]));
    CALL("exit initialization mode", fmu_exit_init(f, c));
    return 1;
}

/* Steps first..last-1 of the grid t0 + k*h (time is never accumulated). */
static int steps(Fmu *f, void *c, const Options *o, long first, long last)
{
    long k;
    for (k = first; k < last; k++) CALL("doStep", fmu_step(f, c, o->t0 + (double)k * o->h, o->h));
    return 1;
}

static int get_outputs(Fmu *f, void *c, const Options *o, double *values)
{
    size_t k, at = 0;
    for (k = 0; k < o->n_out; k++) {
        CALL("get output", fmu_get(f, c, &o->out[k], values + at));
        at += o->out[k].n;
    }
    return 1;
}

static void print_outputs(const Options *o, const double *values)
{
    size_t k, j, at = 0;
    for (k = 0; k < o->n_out; k++)
        for (j = 0; j < o->out[k].n; j++) printf("out %u %zu %.17g\n", o->out[k].vr, j, values[at++]);
}

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int mode_run(Fmu *f, const Options *o, long n_steps, int timed)
{
    double *values = (double *)calloc(total_outputs(o) + 1, sizeof(double));
    double start = 0.0, elapsed = 0.0;
    int ok = 0;
    void *c = fmu_instantiate(f);
    if (!c) {
        fprintf(stderr, "fmu_host: instantiate returned NULL\n");
        free(values);
        return 0;
    }
    if (initialize(f, c, o)) {
        if (timed) start = now();
        ok = steps(f, c, o, 0, n_steps);
        if (timed) elapsed = now() - start;
        ok = ok && get_outputs(f, c, o, values);
    }
    if (ok) {
        print_outputs(o, values);
        if (timed)
            printf("loop %ld steps %.6f s %.1f ns/step\n", n_steps, elapsed, 1e9 * elapsed / (double)n_steps);
    }
    if (ok && fmu_terminate(f, c) > fmi2Warning) ok = 0;
    fmu_free(f, c);
    free(values);
    return ok;
}

/* One cycle: run, save the state half way, finish; restore the serialized copy, replay: outputs must match. */
static int one_cycle(Fmu *f, void *c, const Options *o, double *first, double *replay)
{
    void *state = NULL, *restored = NULL;
    unsigned char *buffer = NULL;
    size_t size = 0, n = total_outputs(o);
    long half = o->steps / 2;
    int ok = 0;
    if (!initialize(f, c, o) || !steps(f, c, o, 0, half)) return 0;
    if (fmu_get_state(f, c, &state) > fmi2Warning || !state) {
        fprintf(stderr, "fmu_host: getFMUstate failed\n");
        return 0;
    }
    if (!steps(f, c, o, half, o->steps) || !get_outputs(f, c, o, first)) goto done;
    if (fmu_serialized_size(f, c, state, &size) > fmi2Warning || size == 0) {
        fprintf(stderr, "fmu_host: serializedFMUstateSize failed\n");
        goto done;
    }
    buffer = (unsigned char *)malloc(size);
    if (!buffer || fmu_serialize(f, c, state, buffer, size) > fmi2Warning
        || fmu_deserialize(f, c, buffer, size, &restored) > fmi2Warning || !restored) {
        fprintf(stderr, "fmu_host: serialize / deserialize failed\n");
        goto done;
    }
    if (fmu_get_state(f, c, &state) > fmi2Warning) {   /* overwrite an existing state (the end point) */
        fprintf(stderr, "fmu_host: getFMUstate into an existing state failed\n");
        goto done;
    }
    if (fmu_set_state(f, c, restored) > fmi2Warning) {
        fprintf(stderr, "fmu_host: setFMUstate failed\n");
        goto done;
    }
    if (!steps(f, c, o, half, o->steps) || !get_outputs(f, c, o, replay)) goto done;
    if (n && memcmp(first, replay, n * sizeof *first) != 0) {
        fprintf(stderr, "fmu_host: replay from the deserialized state differs from the first run\n");
        goto done;
    }
    if (fmu_terminate(f, c) > fmi2Warning) {
        fprintf(stderr, "fmu_host: terminate failed\n");
        goto done;
    }
    ok = 1;
done:
    if (o->leak_state) state = NULL;   /* -L: the state is lost, never freed */
    if (state && fmu_free_state(f, c, &state) > fmi2Warning) ok = 0;
    if (restored && fmu_free_state(f, c, &restored) > fmi2Warning) ok = 0;
    if (state || restored) {
        fprintf(stderr, "fmu_host: freeFMUstate did not set the state pointer to NULL\n");
        ok = 0;
    }
    free(buffer);
    return ok;
}

static int mode_cycles(Fmu *f, const Options *o)
{
    size_t n = total_outputs(o) + 1;
    double *first = (double *)calloc(n, sizeof(double)), *replay = (double *)calloc(n, sizeof(double));
    long k;
    int ok = first && replay;
    for (k = 0; ok && k < o->arg; k++) {
        void *c = fmu_instantiate(f);
        if (!c) {
            fprintf(stderr, "fmu_host: cycle %ld: instantiate returned NULL\n", k);
            ok = 0;
            break;
        }
        if (!one_cycle(f, c, o, first, replay)) {
            fprintf(stderr, "fmu_host: cycle %ld failed\n", k);
            ok = 0;
        }
        fmu_free(f, c);
        if (g_allocs != g_frees && !o->leak_state) {
            fprintf(stderr, "fmu_host: cycle %ld: %ld allocateMemory calls but %ld freeMemory calls\n", k, g_allocs,
                    g_frees);
            ok = 0;
        }
    }
    if (ok) {
        print_outputs(o, first);
        printf("cycles %ld ok (%ld allocateMemory / %ld freeMemory)\n", o->arg, g_allocs, g_frees);
    }
    free(first);
    free(replay);
    return ok;
}

/* -------------------------------------------------------------------------------------------- abuse */

static int g_checks, g_failures;

/* got: an FMI status; want: the status expected; logged: Error messages received during the call. */
static void check(const char *what, int got, int want, int must_log, long logged)
{
    int pass = got == want && (!must_log || logged > 0);
    g_checks++;
    if (!pass) g_failures++;
    printf("%s %-66s %s (expected %s), %ld error message(s)%s\n", pass ? "ok  " : "FAIL", what, status_name(got),
           status_name(want), logged, must_log && logged == 0 ? " but one is required" : "");
}

static void check_true(const char *what, int condition)
{
    g_checks++;
    if (!condition) g_failures++;
    printf("%s %s\n", condition ? "ok  " : "FAIL", what);
}

#define EXPECT(what, want, must_log, call)                                 \
    do {                                                                   \
        long e0_ = g_messages[fmi2Error] + g_messages[fmi2Fatal];          \
        int st_ = (int)(call);                                             \
        check(what, st_, want, must_log, g_messages[fmi2Error] + g_messages[fmi2Fatal] - e0_); \
    } while (0)

enum { STAGE_INSTANTIATED, STAGE_INITIALIZATION, STAGE_STEP, STAGE_TERMINATED };

/* A fresh instance brought to a stage with valid calls (Step: after one doStep), or NULL (counted as failure). */
static void *fresh(Fmu *f, const Options *o, int stage)
{
    size_t k;
    void *c = fmu_instantiate(f);
    int ok = c != NULL;
    if (ok && stage >= STAGE_INITIALIZATION) {
        ok = fmu_enter_init(f, c, o->t0) <= fmi2Warning;
        for (k = 0; ok && k < o->n_in; k++) ok = fmu_set(f, c, &o->in[k]) <= fmi2Warning;
    }
    if (ok && stage >= STAGE_STEP) ok = fmu_exit_init(f, c) <= fmi2Warning && fmu_step(f, c, o->t0, o->h) <= fmi2Warning;
    if (ok && stage >= STAGE_TERMINATED) ok = fmu_terminate(f, c) <= fmi2Warning;
    if (!ok) {
        check_true("setting up a fresh instance with valid calls", 0);
        if (c) fmu_free(f, c);
        return NULL;
    }
    return c;
}

#define WITH_FRESH(stage) for (void *c = fresh(f, o, stage), *once_ = c; once_; fmu_free(f, c), once_ = NULL)

static Spec with_values(const Spec *s, double x)
{
    Spec r = *s;
    size_t k;
    for (k = 0; k < r.n; k++) r.v[k] = x;
    return r;
}

static int mode_abuse(Fmu *f, const Options *o)
{
    const double t1 = o->t0 + o->h;   /* the FMU time after the one step of STAGE_STEP */
    const unsigned huge_vr = 4294967295u;
    double values[MAX_VALUES + 1];
    char what[160];
    size_t k;

    /* Instantiation */
    {
        void *c = fmu_instantiate_with(f, "{00000000-not-the-guid-0000}");
        check_true("instantiate with a wrong GUID / instantiationToken returns NULL", c == NULL);
        if (c) fmu_free(f, c);
        c = fmu_instantiate_with(f, NULL);
        check_true("instantiate with a NULL GUID / instantiationToken returns NULL", c == NULL);
        if (c) fmu_free(f, c);
        if (f->fmi == 2) {
            c = f->instantiate2(INSTANCE_NAME, fmi2CoSimulation, f->guid, f->resource_uri, NULL, fmi2False, fmi2False);
            check_true("fmi2Instantiate with NULL callback functions returns NULL", c == NULL);
            if (c) fmu_free(f, c);
            c = f->instantiate2(INSTANCE_NAME, fmi2ModelExchange, f->guid, f->resource_uri, &f->callbacks, fmi2False,
                                fmi2False);
            check_true("fmi2Instantiate as Model Exchange returns NULL", c == NULL);
            if (c) fmu_free(f, c);
        } else {
            c = f->instantiate3(INSTANCE_NAME, f->guid, f->resource_path, fmi3False, fmi3False, fmi3True, fmi3False,
                                NULL, 0, f, logger3, NULL);
            check_true("fmi3InstantiateCoSimulation with eventModeUsed returns NULL", c == NULL);
            if (c) fmu_free(f, c);
            c = f->instantiate_me3(INSTANCE_NAME, f->guid, f->resource_path, fmi3False, fmi3False, f, logger3);
            check_true("fmi3InstantiateModelExchange returns NULL", c == NULL);
            if (c) fmu_free(f, c);
        }
        if (f->fmi == 2)
            c = f->instantiate2(NULL, fmi2CoSimulation, f->guid, f->resource_uri, &f->callbacks, fmi2False, fmi2False);
        else
            c = f->instantiate3(NULL, f->guid, f->resource_path, fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0, f,
                                logger3, NULL);
        check_true("instantiate with a NULL instance name does not crash", 1);
        if (c) fmu_free(f, c);
        fmu_free(f, NULL);
        check_true("freeInstance(NULL) does not crash", 1);
    }

    /* Call sequence */
    WITH_FRESH(STAGE_INSTANTIATED) EXPECT("doStep before initialization", 3, 1, fmu_step(f, c, o->t0, o->h));
    WITH_FRESH(STAGE_INSTANTIATED) EXPECT("exitInitializationMode before enterInitializationMode", 3, 1,
                                          fmu_exit_init(f, c));
    WITH_FRESH(STAGE_INSTANTIATED) EXPECT("terminate before initialization", 3, 1, fmu_terminate(f, c));
    WITH_FRESH(STAGE_INITIALIZATION) {
        if (f->fmi == 2) EXPECT("enterInitializationMode twice", 3, 1, f->enter_init2(c));
        else EXPECT("enterInitializationMode twice", 3, 1, f->enter_init3(c, fmi3False, 0.0, o->t0, fmi3False, 0.0));
    }
    if (f->fmi == 2)
        WITH_FRESH(STAGE_INITIALIZATION) EXPECT("fmi2SetupExperiment in initialization mode", 3, 1,
                                                f->setup_experiment2(c, fmi2False, 0.0, o->t0, fmi2False, 0.0));
    WITH_FRESH(STAGE_INITIALIZATION) EXPECT("doStep in initialization mode", 3, 1, fmu_step(f, c, o->t0, o->h));
    WITH_FRESH(STAGE_STEP) EXPECT("exitInitializationMode in Step Mode", 3, 1, fmu_exit_init(f, c));
    WITH_FRESH(STAGE_TERMINATED) EXPECT("doStep after terminate", 3, 1, fmu_step(f, c, t1, o->h));
    WITH_FRESH(STAGE_TERMINATED) EXPECT("terminate twice", 3, 1, fmu_terminate(f, c));
    if (o->n_in > 0) {
        WITH_FRESH(STAGE_TERMINATED) EXPECT("set an input after terminate", 3, 1, fmu_set(f, c, &o->in[0]));
    } else {
        printf("skip set an input after terminate: no -i input given\n");
    }

    /* Bad values */
    if (o->n_in > 0) {
        const double bad[] = {NAN, INFINITY, -INFINITY};
        const char *names[] = {"NaN", "+Inf", "-Inf"};
        for (k = 0; k < 3; k++) {
            Spec s = with_values(&o->in[0], bad[k]);
            snprintf(what, sizeof what, "set input vr %u = %s in Step Mode", s.vr, names[k]);
            WITH_FRESH(STAGE_STEP) EXPECT(what, 3, 1, fmu_set(f, c, &s));
            snprintf(what, sizeof what, "set input vr %u = %s in Instantiated", s.vr, names[k]);
            WITH_FRESH(STAGE_INSTANTIATED) EXPECT(what, 3, 1, fmu_set(f, c, &s));
        }
        WITH_FRESH(STAGE_STEP) EXPECT("set a finite input in Step Mode (baseline)", 0, 0, fmu_set(f, c, &o->in[0]));
    } else {
        printf("skip non-finite inputs: no -i input given\n");
    }
    if (o->has_bad_param) {
        Spec nan_param = with_values(&o->bad_param, NAN);
        snprintf(what, sizeof what, "set parameter vr %u = %g (out of range) before initialization",
                 o->bad_param.vr, o->bad_param.v[0]);
        WITH_FRESH(STAGE_INSTANTIATED) EXPECT(what, 3, 1, fmu_set(f, c, &o->bad_param));
        snprintf(what, sizeof what, "set parameter vr %u = %g (out of range) in initialization mode",
                 o->bad_param.vr, o->bad_param.v[0]);
        WITH_FRESH(STAGE_INITIALIZATION) EXPECT(what, 3, 1, fmu_set(f, c, &o->bad_param));
        snprintf(what, sizeof what, "set parameter vr %u = NaN before initialization", o->bad_param.vr);
        WITH_FRESH(STAGE_INSTANTIATED) EXPECT(what, 3, 1, fmu_set(f, c, &nan_param));
    } else {
        printf("skip out-of-range parameter: no -p parameter given\n");
    }
    if (o->has_fixed_param) {
        snprintf(what, sizeof what, "set fixed parameter vr %u in Step Mode", o->fixed_param.vr);
        WITH_FRESH(STAGE_STEP) EXPECT(what, 3, 1, fmu_set(f, c, &o->fixed_param));
        snprintf(what, sizeof what, "set fixed parameter vr %u before initialization (baseline)", o->fixed_param.vr);
        WITH_FRESH(STAGE_INSTANTIATED) EXPECT(what, 0, 0, fmu_set(f, c, &o->fixed_param));
    } else {
        printf("skip fixed parameter in Step Mode: no -f parameter given\n");
    }

    /* Bad step sizes and communication points */
    WITH_FRESH(STAGE_STEP) EXPECT("doStep with h = 0", 3, 1, fmu_step(f, c, t1, 0.0));
    WITH_FRESH(STAGE_STEP) EXPECT("doStep with h < 0", 3, 1, fmu_step(f, c, t1, -o->h));
    WITH_FRESH(STAGE_STEP) EXPECT("doStep with h = NaN", 3, 1, fmu_step(f, c, t1, NAN));
    WITH_FRESH(STAGE_STEP) EXPECT("doStep with h = +Inf", 3, 1, fmu_step(f, c, t1, INFINITY));
    WITH_FRESH(STAGE_STEP) EXPECT("doStep at a communication point the FMU is not at", 3, 1,
                                  fmu_step(f, c, t1 + 1000.0 * o->h, o->h));
    WITH_FRESH(STAGE_STEP) EXPECT("doStep at currentCommunicationPoint = NaN", 3, 1, fmu_step(f, c, NAN, o->h));
    WITH_FRESH(STAGE_STEP) {   /* reset is allowed after an error and gives a usable instance */
        EXPECT("doStep with h = 0 (before reset)", 3, 1, fmu_step(f, c, t1, 0.0));
        EXPECT("reset after an Error", 0, 0, fmu_reset(f, c));
        EXPECT("enter initialization after reset", 0, 0, fmu_enter_init(f, c, o->t0));
        EXPECT("exit initialization after reset", 0, 0, fmu_exit_init(f, c));
        EXPECT("doStep after reset", 0, 0, fmu_step(f, c, o->t0, o->h));
    }

    /* Huge but legal step sizes: the solution may diverge (Error), but a NaN position must never reach a
     * float-to-int conversion (UBSan watches) and the instance stays usable after reset. */
    {
        const double huge[] = {1e3, 1e30, 1e300};
        for (k = 0; k < 3; k++) {
            WITH_FRESH(STAGE_STEP) {
                int st = fmu_step(f, c, t1, huge[k]);
                snprintf(what, sizeof what, "doStep with h = %g returns OK, Warning or Error (got %d)", huge[k], st);
                check_true(what, st == 0 || st == 1 || st == 3);
                EXPECT("reset after the huge step", 0, 0, fmu_reset(f, c));
            }
        }
    }

    /* Unknown value references and wrong types */
    {
        unsigned unknown[2];
        size_t n_unknown = 0, u;
        double zero[MAX_VALUES] = {0.0};
        if (o->has_unknown_vr) unknown[n_unknown++] = o->unknown_vr;
        unknown[n_unknown++] = huge_vr;
        for (u = 0; u < n_unknown; u++) {
            unsigned vr = unknown[u];
            snprintf(what, sizeof what, "get Float64 of unknown vr %u", vr);
            if (f->fmi == 2) {
                WITH_FRESH(STAGE_STEP) EXPECT(what, 3, 1, f->get_real2(c, &vr, 1, values));
            } else {
                WITH_FRESH(STAGE_STEP) EXPECT(what, 3, 1, f->get_float64(c, &vr, 1, values, 1));
            }
            snprintf(what, sizeof what, "set Float64 of unknown vr %u", vr);
            if (f->fmi == 2) {
                WITH_FRESH(STAGE_STEP) EXPECT(what, 3, 1, f->set_real2(c, &vr, 1, zero));
            } else {
                WITH_FRESH(STAGE_STEP) EXPECT(what, 3, 1, f->set_float64(c, &vr, 1, zero, 1));
            }
        }
        if (o->n_out > 0) {
            const Spec *s = &o->out[0];
            fmi2Integer ints[MAX_VALUES];
            fmi3Int32 ints3[MAX_VALUES];
            snprintf(what, sizeof what, "get Integer/Int32 of Float64 output vr %u", s->vr);
            if (f->fmi == 2) {
                WITH_FRESH(STAGE_STEP) EXPECT(what, 3, 1, f->get_integer2(c, &s->vr, 1, ints));
            } else {
                WITH_FRESH(STAGE_STEP) EXPECT(what, 3, 1, f->get_int32(c, &s->vr, 1, ints3, s->n));
                snprintf(what, sizeof what, "fmi3GetFloat64 of vr %u with nValues = %zu (needs %zu)", s->vr,
                         s->n + 1, s->n);
                WITH_FRESH(STAGE_STEP) EXPECT(what, 3, 1, f->get_float64(c, &s->vr, 1, values, s->n + 1));
            }
            snprintf(what, sizeof what, "set output vr %u", s->vr);
            WITH_FRESH(STAGE_STEP) {
                Spec w = with_values(s, 0.0);
                EXPECT(what, 3, 1, fmu_set(f, c, &w));
            }
            WITH_FRESH(STAGE_STEP) EXPECT("get output (baseline)", 0, 0, fmu_get(f, c, s, values));
        }
    }

    /* NULL arguments the FMU can check */
    {
        unsigned vr = o->n_out > 0 ? o->out[0].vr : (o->n_in > 0 ? o->in[0].vr : 0u);
        size_t n = o->n_out > 0 ? o->out[0].n : (o->n_in > 0 ? o->in[0].n : 1u);
        EXPECT("doStep(NULL instance)", 3, 0, fmu_step(f, NULL, o->t0, o->h));
        EXPECT("enterInitializationMode(NULL instance)", 3, 0, fmu_enter_init(f, NULL, o->t0));
        EXPECT("terminate(NULL instance)", 3, 0, fmu_terminate(f, NULL));
        EXPECT("reset(NULL instance)", 3, 0, fmu_reset(f, NULL));
        if (f->fmi == 2) {
            EXPECT("fmi2GetReal(NULL instance)", 3, 0, f->get_real2(NULL, &vr, 1, values));
            EXPECT("fmi2SetReal(NULL instance)", 3, 0, f->set_real2(NULL, &vr, 1, values));
            WITH_FRESH(STAGE_STEP) EXPECT("fmi2GetReal with vr[] = NULL", 3, 1, f->get_real2(c, NULL, 1, values));
            WITH_FRESH(STAGE_STEP) EXPECT("fmi2GetReal with value[] = NULL", 3, 1, f->get_real2(c, &vr, 1, NULL));
            WITH_FRESH(STAGE_STEP) EXPECT("fmi2SetReal with vr[] = NULL", 3, 1, f->set_real2(c, NULL, 1, values));
            WITH_FRESH(STAGE_STEP) EXPECT("fmi2SetReal with value[] = NULL", 3, 1, f->set_real2(c, &vr, 1, NULL));
            WITH_FRESH(STAGE_STEP) EXPECT("fmi2GetReal of nvr = 0 with NULL arrays (baseline)", 0, 0,
                                          f->get_real2(c, NULL, 0, NULL));
        } else {
            fmi3Boolean b = fmi3False;
            EXPECT("fmi3GetFloat64(NULL instance)", 3, 0, f->get_float64(NULL, &vr, 1, values, n));
            EXPECT("fmi3SetFloat64(NULL instance)", 3, 0, f->set_float64(NULL, &vr, 1, values, n));
            WITH_FRESH(STAGE_STEP) EXPECT("fmi3GetFloat64 with valueReferences = NULL", 3, 1,
                                          f->get_float64(c, NULL, 1, values, n));
            WITH_FRESH(STAGE_STEP) EXPECT("fmi3GetFloat64 with values = NULL", 3, 1, f->get_float64(c, &vr, 1, NULL, n));
            WITH_FRESH(STAGE_STEP) EXPECT("fmi3SetFloat64 with valueReferences = NULL", 3, 1,
                                          f->set_float64(c, NULL, 1, values, n));
            WITH_FRESH(STAGE_STEP) EXPECT("fmi3SetFloat64 with values = NULL", 3, 1, f->set_float64(c, &vr, 1, NULL, n));
            WITH_FRESH(STAGE_STEP) EXPECT("fmi3GetFloat64 of nvr = 0 with NULL arrays (baseline)", 0, 0,
                                          f->get_float64(c, NULL, 0, NULL, 0));
            WITH_FRESH(STAGE_STEP) EXPECT("fmi3DoStep with NULL output arguments", 3, 1,
                                          f->do_step3(c, t1, o->h, fmi3False, NULL, NULL, NULL, NULL));
            WITH_FRESH(STAGE_STEP) EXPECT("fmi3DoStep with lastSuccessfulTime = NULL", 3, 1,
                                          f->do_step3(c, t1, o->h, fmi3False, &b, &b, &b, NULL));
        }
        WITH_FRESH(STAGE_STEP) {
            const char *unknown_category[] = {"noSuchLogCategory"};
            const char *null_category[] = {NULL};
            if (f->fmi == 2) {
                EXPECT("setDebugLogging with an unknown category", 3, 1,
                       f->set_debug_logging2(c, fmi2True, 1, unknown_category));
                EXPECT("setDebugLogging with a NULL category", 3, 1, f->set_debug_logging2(c, fmi2True, 1, null_category));
            } else {
                EXPECT("setDebugLogging with an unknown category", 3, 1,
                       f->set_debug_logging3(c, fmi3True, 1, unknown_category));
                EXPECT("setDebugLogging with a NULL category", 3, 1, f->set_debug_logging3(c, fmi3True, 1, null_category));
            }
        }
    }

    /* FMU state */
    WITH_FRESH(STAGE_STEP) EXPECT("getFMUstate(FMUstate = NULL)", 3, 0, fmu_get_state(f, c, NULL));
    WITH_FRESH(STAGE_STEP) EXPECT("setFMUstate(NULL state)", 3, 1, fmu_set_state(f, c, NULL));
    WITH_FRESH(STAGE_STEP) {
        void *none = NULL;
        EXPECT("freeFMUstate of a NULL state (ignored)", 0, 0, fmu_free_state(f, c, &none));
    }
    WITH_FRESH(STAGE_STEP) {
        void *state = NULL, *out = NULL;
        size_t size = 0, i;
        unsigned char *buffer = NULL;
        unsigned rng = 12345u;
        if (fmu_get_state(f, c, &state) > fmi2Warning || !state
            || fmu_serialized_size(f, c, state, &size) > fmi2Warning || size == 0
            || !(buffer = (unsigned char *)malloc(size + 1))) {
            check_true("getFMUstate / serializedFMUstateSize (setup)", 0);
        } else {
            EXPECT("serializedFMUstateSize(size = NULL)", 3, 0, fmu_serialized_size(f, c, state, NULL));
            EXPECT("serializeFMUstate into a buffer one byte too small", 3, 1,
                   fmu_serialize(f, c, state, buffer, size - 1));
            EXPECT("serializeFMUstate of a NULL state", 3, 1, fmu_serialize(f, c, NULL, buffer, size));
            EXPECT("serializeFMUstate into a NULL buffer", 3, 1, fmu_serialize(f, c, state, NULL, size));
            for (i = 0; i < size + 1; i++) {   /* deterministic garbage */
                rng = rng * 1103515245u + 12345u;
                buffer[i] = (unsigned char)(rng >> 16);
            }
            EXPECT("deserializeFMUstate of a garbage buffer", 3, 1, fmu_deserialize(f, c, buffer, size, &out));
            memset(buffer, 0, size + 1);
            EXPECT("deserializeFMUstate of a zeroed buffer", 3, 1, fmu_deserialize(f, c, buffer, size, &out));
            EXPECT("deserializeFMUstate with size = 0", 3, 1, fmu_deserialize(f, c, buffer, 0, &out));
            EXPECT("deserializeFMUstate with a NULL buffer", 3, 1, fmu_deserialize(f, c, NULL, size, &out));
            if (fmu_serialize(f, c, state, buffer, size) > fmi2Warning) {
                check_true("serializeFMUstate of a valid state (setup)", 0);
            } else {
                EXPECT("deserializeFMUstate of a valid buffer with size - 1", 3, 1,
                       fmu_deserialize(f, c, buffer, size - 1, &out));
                EXPECT("deserializeFMUstate of a valid buffer with size + 1", 3, 1,
                       fmu_deserialize(f, c, buffer, size + 1, &out));
                EXPECT("deserializeFMUstate with FMUstate = NULL", 3, 0, fmu_deserialize(f, c, buffer, size, NULL));
                buffer[0] ^= 0xFFu;
                EXPECT("deserializeFMUstate of a valid buffer with a corrupted first byte", 3, 1,
                       fmu_deserialize(f, c, buffer, size, &out));
                buffer[0] ^= 0xFFu;
                check_true("rejected deserializeFMUstate calls allocate no state", out == NULL);
                EXPECT("deserializeFMUstate of the valid buffer (baseline)", 0, 0,
                       fmu_deserialize(f, c, buffer, size, &out));
                EXPECT("setFMUstate of the deserialized state (baseline)", 0, 0, fmu_set_state(f, c, out));
            }
        }
        if (state) fmu_free_state(f, c, &state);
        if (out) fmu_free_state(f, c, &out);
        free(buffer);
    }
    if (f->fmi == 2)
        check_true("every allocateMemory has its freeMemory", g_allocs == g_frees);

    printf("abuse: %d checks, %d failed; messages received: %ld OK, %ld Warning, %ld Discard, %ld Error, %ld Fatal\n",
           g_checks, g_failures, g_messages[0], g_messages[1], g_messages[2], g_messages[3], g_messages[4]);
    return g_failures == 0;
}

/* --------------------------------------------------------------------------------------------- main */

int main(int argc, char **argv)
{
    Options o;
    Fmu f;
    int ok;
    parse_options(argc, argv, &o);
    g_verbose = o.verbose;
    if (!fmu_load(&f, &o)) {
        if (f.lib) dlclose(f.lib);
        return 1;
    }
    if (!strcmp(o.mode, "run")) ok = mode_run(&f, &o, o.steps, 0);
    else if (!strcmp(o.mode, "loop")) ok = mode_run(&f, &o, o.arg, 1);
    else if (!strcmp(o.mode, "cycles")) ok = mode_cycles(&f, &o);
    else ok = mode_abuse(&f, &o);
    fflush(stdout);
    fprintf(stderr, "fmu_host: %s %s; messages: %ld OK, %ld Warning, %ld Discard, %ld Error, %ld Fatal\n", o.mode,
            ok ? "passed" : "FAILED", g_messages[0], g_messages[1], g_messages[2], g_messages[3], g_messages[4]);
    if (!o.keep_loaded) dlclose(f.lib);
    return ok ? 0 : 1;
}
