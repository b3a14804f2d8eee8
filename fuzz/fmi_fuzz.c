/* libFuzzer harness driving the FMI 2 (FUZZ_FMI=2) or FMI 3 (FUZZ_FMI=3) API of every FMU from fuzz bytes.
 *
 * The FMUs are the sanitizer + coverage builds unpacked under $FUZZ_FMU_DIR/<Name>/ (make fuzz); each is loaded
 * once with dlopen; the GUID / instantiationToken is read from its modelDescription.xml. One input =
 *   byte 0: which FMU (index into the sorted list), then a sequence of operations until the bytes run out:
 *   enter/exit initialization, doStep at the FMU time or an arbitrary time with an arbitrary step, set/get of
 *   Float64/Int32/Boolean on arbitrary value references and counts, Get/Set/Free FMU state (two slots),
 *   serialize, deserialize of arbitrary bytes or of a genuine serialization with fuzzed bytes, reset,
 *   terminate, setDebugLogging; always freed at the end (LeakSanitizer sees a lost state or instance).
 * The number of doSteps per input is bounded (a legal n_substeps = 100000 makes one step slow, not wrong), and so
 * is a legal step's length (1 s; steps beyond 1e3 s stay, for the refusal of more than 1e6 internal steps).
 * Values come from a table of special values (0, +-1, NaN, +-inf, 1e+-300, DBL_MAX ...) or raw bytes. */
#include <dirent.h>
#include <dlfcn.h>
#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#if FUZZ_FMI == 2
#include "fmi2Functions.h"
#define PLATFORM "linux64"
#define TOKEN_ATTRIBUTE "guid=\""
#define AND_NVALUES                  /* FMI 2 get/set take no value count */
#else
#include "fmi3Functions.h"
#define PLATFORM "x86_64-linux"
#define TOKEN_ATTRIBUTE "instantiationToken=\""
#define AND_NVALUES , nvalues        /* FMI 3 get/set take the value count */
#endif

#define MAX_FMUS 64
#define MAX_OPS 48
#define MAX_STEPS 3
#define MAX_VALUES 64

typedef struct {
    char name[128];
    char token[128];
    char resources[1200];
    void *lib;
#if FUZZ_FMI == 2
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter_init;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2DoStepTYPE *do_step;
    fmi2TerminateTYPE *terminate;
    fmi2ResetTYPE *reset;
    fmi2SetDebugLoggingTYPE *set_logging;
    fmi2GetRealTYPE *get_real;
    fmi2SetRealTYPE *set_real;
    fmi2GetIntegerTYPE *get_int;
    fmi2SetIntegerTYPE *set_int;
    fmi2GetBooleanTYPE *get_bool;
    fmi2SetBooleanTYPE *set_bool;
    fmi2GetFMUstateTYPE *get_state;
    fmi2SetFMUstateTYPE *set_state;
    fmi2FreeFMUstateTYPE *free_state;
    fmi2SerializedFMUstateSizeTYPE *serial_size;
    fmi2SerializeFMUstateTYPE *serialize;
    fmi2DeSerializeFMUstateTYPE *deserialize;
#else
    fmi3InstantiateCoSimulationTYPE *instantiate;
    fmi3FreeInstanceTYPE *free_instance;
    fmi3EnterInitializationModeTYPE *enter_init;
    fmi3ExitInitializationModeTYPE *exit_init;
    fmi3DoStepTYPE *do_step;
    fmi3TerminateTYPE *terminate;
    fmi3ResetTYPE *reset;
    fmi3SetDebugLoggingTYPE *set_logging;
    fmi3GetFloat64TYPE *get_real;
    fmi3SetFloat64TYPE *set_real;
    fmi3GetInt32TYPE *get_int;
    fmi3SetInt32TYPE *set_int;
    fmi3GetBooleanTYPE *get_bool;
    fmi3SetBooleanTYPE *set_bool;
    fmi3GetFMUStateTYPE *get_state;
    fmi3SetFMUStateTYPE *set_state;
    fmi3FreeFMUStateTYPE *free_state;
    fmi3SerializedFMUStateSizeTYPE *serial_size;
    fmi3SerializeFMUStateTYPE *serialize;
    fmi3DeserializeFMUStateTYPE *deserialize;
#endif
} Fmu;

static Fmu g_fmus[MAX_FMUS];
static int g_count;
static int g_lose_state;   /* FUZZ_LOSE_STATE=1: lose one FMU state per input (self-test of the leak checker) */

/* ------------------------------------------------------------------------------------------ fuzz input */

typedef struct {
    const uint8_t *p;
    size_t n;
} Input;

static uint8_t u8(Input *in)
{
    if (!in->n) return 0;
    in->n--;
    return *in->p++;
}

static uint32_t u32(Input *in)
{
    uint32_t x = 0;
    int i;
    for (i = 0; i < 4; i++) x = (x << 8) | u8(in);
    return x;
}

static double real(Input *in)
{
    static const double special[] = {0.0, 1.0, -1.0, 0.5, 5e-4, 1e-3, 100.0, 1e9, 1e300, -1e300, 1e-300, DBL_MAX,
                                     -DBL_MAX, DBL_MIN};
    uint8_t k = u8(in);
    double x;
    uint64_t bits = 0;
    int i;
    if (k < 14) return special[k];
    if (k == 14) return NAN;
    if (k == 15) return INFINITY;
    if (k == 16) return -INFINITY;
    if (k < 128) return ((double)(int8_t)u8(in)) * 0.01;   /* small values near typical parameters */
    for (i = 0; i < 8; i++) bits = (bits << 8) | u8(in);
    memcpy(&x, &bits, sizeof x);
    return x;
}

static unsigned value_reference(Input *in)
{
    uint8_t k = u8(in);
    if (k == 255) return u32(in);      /* rarely: any 32-bit reference */
    return k % 200u;
}

/* ------------------------------------------------------------------------------------------ loading */

#if FUZZ_FMI == 2
static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...)
{
    char text[2048];
    va_list args;
    (void)env; (void)name; (void)status; (void)category;
    va_start(args, message);
    vsnprintf(text, sizeof text, message, args);   /* the message is a printf format: it must be escaped */
    va_end(args);
}
static const fmi2CallbackFunctions g_callbacks = {logger, calloc, free, NULL, NULL};
#else
static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message)
{
    volatile size_t n = strlen(message) + strlen(category);
    (void)env; (void)status; (void)n;
}
#endif

static int read_token(const char *xml_path, char *token, size_t size)
{
    char buffer[1 << 16];
    FILE *f = fopen(xml_path, "rb");
    size_t n;
    const char *start, *end;
    if (!f) return 0;
    n = fread(buffer, 1, sizeof buffer - 1, f);
    fclose(f);
    buffer[n] = '\0';
    start = strstr(buffer, TOKEN_ATTRIBUTE);
    if (!start) return 0;
    start += strlen(TOKEN_ATTRIBUTE);
    end = strchr(start, '"');
    if (!end || (size_t)(end - start) >= size) return 0;
    memcpy(token, start, (size_t)(end - start));
    token[end - start] = '\0';
    return 1;
}

#define RESOLVE(field, symbol)                                                            \
    do {                                                                                  \
        *(void **)(&f->field) = dlsym(f->lib, symbol);                                    \
        if (!f->field) { fprintf(stderr, "fmi_fuzz: %s: no %s\n", f->name, symbol); return 0; } \
    } while (0)

static int load(Fmu *f, const char *dir, const char *name)
{
    char path[1200];
    snprintf(f->name, sizeof f->name, "%s", name);
    snprintf(path, sizeof path, "%s/%s/modelDescription.xml", dir, name);
    if (!read_token(path, f->token, sizeof f->token)) {
        fprintf(stderr, "fmi_fuzz: %s: no token in %s\n", name, path);
        return 0;
    }
#if FUZZ_FMI == 2
    snprintf(f->resources, sizeof f->resources, "file://%s/%s/resources", dir, name);
#else
    snprintf(f->resources, sizeof f->resources, "%s/%s/resources/", dir, name);
#endif
    snprintf(path, sizeof path, "%s/%s/binaries/" PLATFORM "/%s.so", dir, name, name);
    f->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!f->lib) {
        fprintf(stderr, "fmi_fuzz: %s\n", dlerror());
        return 0;
    }
#if FUZZ_FMI == 2
    RESOLVE(instantiate, "fmi2Instantiate");           RESOLVE(free_instance, "fmi2FreeInstance");
    RESOLVE(setup, "fmi2SetupExperiment");             RESOLVE(enter_init, "fmi2EnterInitializationMode");
    RESOLVE(exit_init, "fmi2ExitInitializationMode");  RESOLVE(do_step, "fmi2DoStep");
    RESOLVE(terminate, "fmi2Terminate");               RESOLVE(reset, "fmi2Reset");
    RESOLVE(set_logging, "fmi2SetDebugLogging");       RESOLVE(get_real, "fmi2GetReal");
    RESOLVE(set_real, "fmi2SetReal");                  RESOLVE(get_int, "fmi2GetInteger");
    RESOLVE(set_int, "fmi2SetInteger");                RESOLVE(get_bool, "fmi2GetBoolean");
    RESOLVE(set_bool, "fmi2SetBoolean");               RESOLVE(get_state, "fmi2GetFMUstate");
    RESOLVE(set_state, "fmi2SetFMUstate");             RESOLVE(free_state, "fmi2FreeFMUstate");
    RESOLVE(serial_size, "fmi2SerializedFMUstateSize"); RESOLVE(serialize, "fmi2SerializeFMUstate");
    RESOLVE(deserialize, "fmi2DeSerializeFMUstate");
#else
    RESOLVE(instantiate, "fmi3InstantiateCoSimulation"); RESOLVE(free_instance, "fmi3FreeInstance");
    RESOLVE(enter_init, "fmi3EnterInitializationMode");  RESOLVE(exit_init, "fmi3ExitInitializationMode");
    RESOLVE(do_step, "fmi3DoStep");                      RESOLVE(terminate, "fmi3Terminate");
    RESOLVE(reset, "fmi3Reset");                         RESOLVE(set_logging, "fmi3SetDebugLogging");
    RESOLVE(get_real, "fmi3GetFloat64");                 RESOLVE(set_real, "fmi3SetFloat64");
    RESOLVE(get_int, "fmi3GetInt32");                    RESOLVE(set_int, "fmi3SetInt32");
    RESOLVE(get_bool, "fmi3GetBoolean");                 RESOLVE(set_bool, "fmi3SetBoolean");
    RESOLVE(get_state, "fmi3GetFMUState");               RESOLVE(set_state, "fmi3SetFMUState");
    RESOLVE(free_state, "fmi3FreeFMUState");             RESOLVE(serial_size, "fmi3SerializedFMUStateSize");
    RESOLVE(serialize, "fmi3SerializeFMUState");         RESOLVE(deserialize, "fmi3DeserializeFMUState");
#endif
    return 1;
}

static int by_name(const void *a, const void *b)
{
    return strcmp(((const Fmu *)a)->name, ((const Fmu *)b)->name);
}

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
    const char *dir = getenv("FUZZ_FMU_DIR");
    DIR *d;
    struct dirent *e;
    char names[MAX_FMUS][128];
    int n = 0, i;
    (void)argc; (void)argv;
    if (!dir) {
        fprintf(stderr, "fmi_fuzz: set FUZZ_FMU_DIR to the folder of unpacked FMUs (make fuzz)\n");
        exit(2);
    }
    d = opendir(dir);
    if (!d) {
        fprintf(stderr, "fmi_fuzz: cannot open %s\n", dir);
        exit(2);
    }
    while ((e = readdir(d)) != NULL && n < MAX_FMUS) {
        if (e->d_name[0] == '.') continue;
        snprintf(names[n++], sizeof names[0], "%s", e->d_name);
    }
    closedir(d);
    qsort(names, (size_t)n, sizeof names[0], (int (*)(const void *, const void *))strcmp);
    for (i = 0; i < n; i++) {
        if (!load(&g_fmus[g_count], dir, names[i])) exit(2);
        g_count++;
    }
    qsort(g_fmus, (size_t)g_count, sizeof g_fmus[0], by_name);
    if (g_count == 0) {
        fprintf(stderr, "fmi_fuzz: no FMU in %s\n", dir);
        exit(2);
    }
    g_lose_state = getenv("FUZZ_LOSE_STATE") != NULL;
    fprintf(stderr, "fmi_fuzz: FMI %d, %d FMUs from %s\n", FUZZ_FMI, g_count, dir);
    return 0;
}

/* ------------------------------------------------------------------------------------------ one input */

#if FUZZ_FMI == 2
typedef fmi2FMUstate State;
#else
typedef fmi3FMUState State;
#endif

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    Input in = {data, size};
    Fmu *f = &g_fmus[u8(&in) % (uint8_t)g_count];
    State states[2] = {NULL, NULL};
    unsigned char genuine[1 << 16];
    size_t genuine_size = 0;
    double now = 0.0, values[MAX_VALUES];
    int ints[MAX_VALUES];
    unsigned vrs[MAX_VALUES];
    int ops = 0, steps = 0;
#if FUZZ_FMI == 2
    fmi2Component c = f->instantiate("fuzz", fmi2CoSimulation, f->token, f->resources, &g_callbacks, fmi2False,
                                     (fmi2Boolean)(u8(&in) & 1));
    fmi2Integer int_values[MAX_VALUES];
    fmi2Boolean bool_values[MAX_VALUES];
#else
    fmi3Instance c = f->instantiate("fuzz", f->token, f->resources, fmi3False, (fmi3Boolean)(u8(&in) & 1), fmi3False,
                                    fmi3False, NULL, 0, NULL, logger, NULL);
    fmi3Int32 int_values[MAX_VALUES];
    fmi3Boolean bool_values[MAX_VALUES];
    fmi3Boolean event = 0, terminate = 0, early = 0;
    fmi3Float64 last = 0.0;
#endif
    (void)ints;
    if (!c) return 0;
    while (in.n > 0 && ops++ < MAX_OPS) {
        uint8_t op = u8(&in) % 17;
        size_t k, nvr = 1 + u8(&in) % 8, nvalues;
        int slot = u8(&in) & 1;
        for (k = 0; k < nvr; k++) vrs[k] = value_reference(&in);
        nvalues = nvr;
#if FUZZ_FMI == 3
        if (u8(&in) & 1) nvalues = 1 + u8(&in) % MAX_VALUES;   /* FMI 3: arrays need the element count */
#endif
        switch (op) {
        case 0: {
            double t0 = (u8(&in) & 1) ? real(&in) : 0.0;
#if FUZZ_FMI == 2
            int stop_defined = u8(&in) & 1;
            f->setup(c, fmi2False, 0.0, t0, stop_defined, stop_defined ? real(&in) : 0.0);
            if (f->enter_init(c) == fmi2OK) now = t0;
#else
            int stop_defined = u8(&in) & 1;
            if (f->enter_init(c, fmi3False, 0.0, t0, stop_defined, stop_defined ? real(&in) : 0.0) == fmi3OK) now = t0;
#endif
            break;
        }
        case 1:
            f->exit_init(c);
            break;
        case 2: case 3: {
            double t = (u8(&in) % 4 == 0) ? real(&in) : now;
            double h = (u8(&in) % 4 == 0) ? real(&in) : 5e-4 * (1 + u8(&in) % 8);
            if (steps++ >= MAX_STEPS) break;
            /* A step of 1 s to 1e3 s is legal and only slow: up to 2e6 internal steps at the default rates (the
             * Flex2 master at h = 100 s: 37 s in this sanitizer + coverage build, over libFuzzer's 25 s). Such
             * steps are capped at 1 s; longer ones still reach the refusal beyond 1e6 internal steps. */
            if (h > 1.0 && h <= 1e3) h = 1.0;
#if FUZZ_FMI == 2
            if (f->do_step(c, t, h, fmi2True) <= fmi2Warning) now = t + h;
#else
            if (f->do_step(c, t, h, fmi3True, &event, &terminate, &early, &last) <= fmi3Warning) now = t + h;
#endif
            break;
        }
        case 4:
            for (k = 0; k < nvalues; k++) values[k] = real(&in);
            f->set_real(c, vrs, nvr, values AND_NVALUES);
            break;
        case 5:
            f->get_real(c, vrs, nvr, values AND_NVALUES);
            break;
        case 6:
            for (k = 0; k < nvalues; k++) int_values[k] = (int32_t)u32(&in);
            f->set_int(c, vrs, nvr, int_values AND_NVALUES);
            break;
        case 7:
            f->get_int(c, vrs, nvr, int_values AND_NVALUES);
            break;
        case 8:
            for (k = 0; k < nvalues; k++) bool_values[k] = u8(&in);
            f->set_bool(c, vrs, nvr, bool_values AND_NVALUES);
            break;
        case 9:
            f->get_bool(c, vrs, nvr, bool_values AND_NVALUES);
            break;
        case 10:
            f->get_state(c, &states[slot]);
            break;
        case 11:
            f->set_state(c, states[slot]);
            break;
        case 12:
            f->free_state(c, &states[slot]);
            break;
        case 13: {   /* serialize (the genuine buffer later mutated by case 14) */
            size_t need = 0;
            if (states[slot] && f->serial_size(c, states[slot], &need) == 0 && need <= sizeof genuine
                && f->serialize(c, states[slot], (void *)genuine, need) == 0)
                genuine_size = need;
            break;
        }
        case 14: {   /* deserialize: a genuine buffer with fuzzed bytes, or raw fuzz bytes */
            unsigned char forged[1 << 16];
            size_t n, edits = u8(&in) % 8, e;
            if (genuine_size > 0 && (u8(&in) & 1)) {
                memcpy(forged, genuine, genuine_size);
                n = genuine_size;
                for (e = 0; e < edits; e++) {
                    size_t at = ((size_t)u8(&in) << 8 | u8(&in)) % n;
                    forged[at] = u8(&in);
                }
            } else {
                n = in.n < 512 ? in.n : 512;
                memcpy(forged, in.p, n);
                in.p += n;
                in.n -= n;
            }
            f->deserialize(c, (void *)forged, n, &states[slot]);
            break;
        }
        case 15:
            if (u8(&in) & 1) f->reset(c);
            else f->terminate(c);
            break;
        default: {
            const char *categories[] = {"logStatusError", "logEvents", "noSuchCategory"};
            const char *one = categories[u8(&in) % 3];
            f->set_logging(c, (u8(&in) & 1), (u8(&in) & 1), &one);
            break;
        }
        }
    }
    if (g_lose_state && !states[0] && f->get_state(c, &states[0]) == 0) states[0] = NULL;   /* lost on purpose */
    f->free_state(c, &states[0]);
    f->free_state(c, &states[1]);
    f->free_instance(c);
    return 0;
}
