/* c_loop: the plain C floor of the benchmark. Loads FMI 2.0 Co-Simulation FMU binaries with dlopen, wires them
 * as a plan file says and steps them in a loop, Gauss-Seidel in the order the links are listed:
 *   at t_n = t0 + n*h: for each link, get the source output and set the destination input; record every
 *   K-th point (and the last); then every FMU does fmi2DoStep(t_n, h).
 * Initialization is the orchestrator's: instantiate, setupExperiment, parameters, enter initialization mode (all
 * FMUs), the links once, exit initialization mode (all FMUs).
 *
 *   c_loop PLAN OUTPUT
 *
 * PLAN is a text file, one directive per line (indices count the fmu lines from 0; nothing but FMI 2):
 *   step H | steps N | record_every K
 *   fmu LIBRARY.so GUID RESOURCE_URI INSTANCE_NAME
 *   real FMU VR VALUE      (a Real parameter)        bool FMU VR 0|1   (a Boolean parameter)
 *   link SRC_FMU SRC_VR DST_FMU DST_VR                (Real output -> Real input)
 *   record FMU VR                                     (a Real output to record)
 * OUTPUT receives the recorded rows as raw doubles (time, then the recorded values), native byte order.
 * stdout: "wall_s W steps N maxrss_kb R peak_rss_kb P" (W from instantiation to termination; R = getrusage's
 * ru_maxrss, which Linux carries over from the process that started this one; P = VmHWM of /proc/self/status,
 * this program's own peak). Exit 0, or 1 with a message. */
#define _POSIX_C_SOURCE 200809L

#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#ifndef _WIN32
#include <sys/resource.h>
#endif

#include "fmi2Functions.h"
#include "portable.h"   /* tests/c/host: shared libraries and clock on POSIX and Windows */

#define MAX_FMUS 16
#define MAX_ITEMS 256
#define TEXT_MAX 4096

typedef struct {
    char library[TEXT_MAX], guid[TEXT_MAX], resources[TEXT_MAX], name[TEXT_MAX];
    SharedLibrary dll;
    fmi2Component component;
    fmi2InstantiateTYPE *instantiate;
    fmi2SetupExperimentTYPE *setup_experiment;
    fmi2EnterInitializationModeTYPE *enter_initialization;
    fmi2ExitInitializationModeTYPE *exit_initialization;
    fmi2SetRealTYPE *set_real;
    fmi2GetRealTYPE *get_real;
    fmi2SetBooleanTYPE *set_boolean;
    fmi2DoStepTYPE *do_step;
    fmi2TerminateTYPE *terminate;
    fmi2FreeInstanceTYPE *free_instance;
} Fmu;

typedef struct { int fmu; fmi2ValueReference vr; double value; int is_bool; } Parameter;
typedef struct { int source, destination; fmi2ValueReference source_vr, destination_vr; } Link;
typedef struct { int fmu; fmi2ValueReference vr; } Probe;

typedef struct {
    double h;
    long steps, record_every;
    Fmu fmus[MAX_FMUS];
    int n_fmus;
    Parameter parameters[MAX_ITEMS];
    int n_parameters;
    Link links[MAX_ITEMS];
    int n_links;
    Probe probes[MAX_ITEMS];
    int n_probes;
} Plan;

static int failed(const char *format, ...)
{
    va_list args;
    va_start(args, format);
    fputs("c_loop: ", stderr);
    vfprintf(stderr, format, args);
    fputc('\n', stderr);
    va_end(args);
    return 1;
}

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...)
{
    (void)env;
    (void)category;
    if (status > fmi2Warning)
        fprintf(stderr, "c_loop: %s: %s\n", name, message);
}

/* ------------------------------------------------------------------------------------------------ plan */

static int check_fmu(const Plan *p, int fmu, int line)
{
    return fmu >= 0 && fmu < p->n_fmus ? 0 : failed("plan line %d: no fmu %d", line, fmu);
}

static int parse_line(Plan *p, const char *text, int line)
{
    char word[32];
    if (sscanf(text, "%31s", word) != 1 || word[0] == '#')
        return 0;
    if (!strcmp(word, "step"))
        return sscanf(text, "%*s %lf", &p->h) == 1 ? 0 : failed("plan line %d: step H", line);
    if (!strcmp(word, "steps"))
        return sscanf(text, "%*s %ld", &p->steps) == 1 ? 0 : failed("plan line %d: steps N", line);
    if (!strcmp(word, "record_every"))
        return sscanf(text, "%*s %ld", &p->record_every) == 1 ? 0 : failed("plan line %d: record_every K", line);
    if (!strcmp(word, "fmu")) {
        if (p->n_fmus == MAX_FMUS)
            return failed("plan line %d: more than %d fmus", line, MAX_FMUS);
        Fmu *f = &p->fmus[p->n_fmus];
        if (sscanf(text, "%*s %4095s %4095s %4095s %4095s", f->library, f->guid, f->resources, f->name) != 4)
            return failed("plan line %d: fmu LIBRARY GUID RESOURCE_URI NAME", line);
        p->n_fmus++;
        return 0;
    }
    if (!strcmp(word, "real") || !strcmp(word, "bool")) {
        if (p->n_parameters == MAX_ITEMS)
            return failed("plan line %d: too many parameters", line);
        Parameter *q = &p->parameters[p->n_parameters++];
        q->is_bool = word[0] == 'b';
        if (sscanf(text, "%*s %d %u %lf", &q->fmu, &q->vr, &q->value) != 3)
            return failed("plan line %d: %s FMU VR VALUE", line, word);
        return check_fmu(p, q->fmu, line);
    }
    if (!strcmp(word, "link")) {
        if (p->n_links == MAX_ITEMS)
            return failed("plan line %d: too many links", line);
        Link *l = &p->links[p->n_links++];
        if (sscanf(text, "%*s %d %u %d %u", &l->source, &l->source_vr, &l->destination, &l->destination_vr) != 4)
            return failed("plan line %d: link SRC VR DST VR", line);
        return check_fmu(p, l->source, line) || check_fmu(p, l->destination, line);
    }
    if (!strcmp(word, "record")) {
        if (p->n_probes == MAX_ITEMS)
            return failed("plan line %d: too many recorded values", line);
        Probe *r = &p->probes[p->n_probes++];
        if (sscanf(text, "%*s %d %u", &r->fmu, &r->vr) != 2)
            return failed("plan line %d: record FMU VR", line);
        return check_fmu(p, r->fmu, line);
    }
    return failed("plan line %d: unknown directive '%s'", line, word);
}

static int read_plan(Plan *p, const char *path)
{
    FILE *file = fopen(path, "r");
    if (!file)
        return failed("cannot open plan %s", path);
    char text[4 * TEXT_MAX + 64];
    int line = 0, bad = 0;
    while (!bad && fgets(text, sizeof text, file))
        bad = parse_line(p, text, ++line);
    fclose(file);
    if (bad)
        return 1;
    if (p->h <= 0 || p->steps < 1 || p->record_every < 1 || p->n_fmus < 1)
        return failed("plan %s: needs step > 0, steps >= 1, record_every >= 1 and at least one fmu", path);
    return 0;
}

/* ------------------------------------------------------------------------------------------------ FMUs */

static void *symbol(Fmu *f, const char *name, int *missing)
{
    void *address = library_symbol(f->dll, name);
    if (!address) {
        failed("%s: no symbol %s", f->library, name);
        *missing = 1;
    }
    return address;
}

/* dlsym returns an object pointer; POSIX guarantees it converts to the function's type (copied, as ISO C
 * has no cast between the two). */
#define RESOLVE(f, field, name, missing) do { void *a_ = symbol(f, name, missing); \
        memcpy(&(f)->field, &a_, sizeof a_); } while (0)

static int load(Fmu *f)
{
    f->dll = library_open(f->library);
    if (!f->dll)
        return failed("loading %s: %s", f->library, library_error());
    int missing = 0;
    RESOLVE(f, instantiate, "fmi2Instantiate", &missing);
    RESOLVE(f, setup_experiment, "fmi2SetupExperiment", &missing);
    RESOLVE(f, enter_initialization, "fmi2EnterInitializationMode", &missing);
    RESOLVE(f, exit_initialization, "fmi2ExitInitializationMode", &missing);
    RESOLVE(f, set_real, "fmi2SetReal", &missing);
    RESOLVE(f, get_real, "fmi2GetReal", &missing);
    RESOLVE(f, set_boolean, "fmi2SetBoolean", &missing);
    RESOLVE(f, do_step, "fmi2DoStep", &missing);
    RESOLVE(f, terminate, "fmi2Terminate", &missing);
    RESOLVE(f, free_instance, "fmi2FreeInstance", &missing);
    return missing;
}

static int check(fmi2Status status, const Fmu *f, const char *function, long n)
{
    return status > fmi2Warning ? failed("%s: %s returned %d at step %ld", f->name, function, status, n) : 0;
}

static int transfer(Plan *p, long n)
{
    for (int i = 0; i < p->n_links; i++) {
        const Link *l = &p->links[i];
        Fmu *from = &p->fmus[l->source], *to = &p->fmus[l->destination];
        fmi2Real value;
        if (check(from->get_real(from->component, &l->source_vr, 1, &value), from, "fmi2GetReal", n) ||
            check(to->set_real(to->component, &l->destination_vr, 1, &value), to, "fmi2SetReal", n))
            return 1;
    }
    return 0;
}

static int record(Plan *p, long n, double *row)
{
    row[0] = (double)n * p->h;
    for (int i = 0; i < p->n_probes; i++) {
        Fmu *f = &p->fmus[p->probes[i].fmu];
        if (check(f->get_real(f->component, &p->probes[i].vr, 1, &row[1 + i]), f, "fmi2GetReal", n))
            return 1;
    }
    return 0;
}

static int set_parameter(Plan *p, const Parameter *q)
{
    Fmu *f = &p->fmus[q->fmu];
    if (q->is_bool) {
        fmi2Boolean value = q->value != 0.0;
        return check(f->set_boolean(f->component, &q->vr, 1, &value), f, "fmi2SetBoolean", 0);
    }
    return check(f->set_real(f->component, &q->vr, 1, &q->value), f, "fmi2SetReal", 0);
}

static int initialize(Plan *p, const fmi2CallbackFunctions *callbacks)
{
    double stop = (double)p->steps * p->h;
    for (int i = 0; i < p->n_fmus; i++) {
        Fmu *f = &p->fmus[i];
        f->component = f->instantiate(f->name, fmi2CoSimulation, f->guid, f->resources, callbacks, fmi2False,
                                      fmi2False);
        if (!f->component)
            return failed("%s: fmi2Instantiate returned NULL", f->name);
        if (check(f->setup_experiment(f->component, fmi2False, 0.0, 0.0, fmi2True, stop), f,
                  "fmi2SetupExperiment", 0))
            return 1;
        for (int j = 0; j < p->n_parameters; j++)
            if (p->parameters[j].fmu == i && set_parameter(p, &p->parameters[j]))
                return 1;
        if (check(f->enter_initialization(f->component), f, "fmi2EnterInitializationMode", 0))
            return 1;
    }
    if (transfer(p, 0))
        return 1;
    for (int i = 0; i < p->n_fmus; i++)
        if (check(p->fmus[i].exit_initialization(p->fmus[i].component), &p->fmus[i], "fmi2ExitInitializationMode", 0))
            return 1;
    return 0;
}

/* The benchmarked loop: no allocation, no I/O. */
static int run(Plan *p, double *rows, long *n_rows)
{
    size_t width = (size_t)p->n_probes + 1;
    long r = 0;
    for (long n = 0; n < p->steps; n++) {
        if (transfer(p, n))
            return 1;
        if (n % p->record_every == 0 && record(p, n, &rows[width * (size_t)r++]))
            return 1;
        double t = (double)n * p->h;
        for (int i = 0; i < p->n_fmus; i++)
            if (check(p->fmus[i].do_step(p->fmus[i].component, t, p->h, fmi2True), &p->fmus[i], "fmi2DoStep", n))
                return 1;
    }
    if (transfer(p, p->steps) || record(p, p->steps, &rows[width * (size_t)r++]))
        return 1;
    *n_rows = r;
    return 0;
}

static double seconds(void)
{
    return monotonic_seconds();
}

static int write_rows(const char *path, const double *rows, size_t count)
{
    FILE *file = fopen(path, "wb");
    if (!file)
        return failed("cannot write %s", path);
    size_t written = fwrite(rows, sizeof *rows, count, file);
    if (fclose(file) != 0 || written != count)
        return failed("cannot write %s", path);
    return 0;
}

/* VmHWM (peak resident set of this program's own address space) in kB, or -1 if unknown. */
static long peak_rss_kb(void)
{
    FILE *status = fopen("/proc/self/status", "r");
    char line[256];
    long kb = -1;
    while (status && fgets(line, sizeof line, status))
        if (sscanf(line, "VmHWM: %ld", &kb) == 1)
            break;
    if (status)
        fclose(status);
    return kb;
}

int main(int argc, char **argv)
{
    static Plan plan;
    if (argc != 3)
        return failed("usage: c_loop PLAN OUTPUT"), 2;
    if (read_plan(&plan, argv[1]))
        return 1;
    for (int i = 0; i < plan.n_fmus; i++)
        if (load(&plan.fmus[i]))
            return 1;
    long capacity = plan.steps / plan.record_every + 2;
    size_t width = (size_t)plan.n_probes + 1;
    double *rows = calloc((size_t)capacity * width, sizeof *rows);
    if (!rows)
        return failed("out of memory for %ld rows", capacity);
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    long n_rows = 0;
    double started = seconds();
    int bad = initialize(&plan, &callbacks) || run(&plan, rows, &n_rows);
    for (int i = 0; i < plan.n_fmus; i++) {
        if (plan.fmus[i].component) {
            if (!bad)
                bad = check(plan.fmus[i].terminate(plan.fmus[i].component), &plan.fmus[i], "fmi2Terminate", plan.steps);
            plan.fmus[i].free_instance(plan.fmus[i].component);
        }
    }
    double wall = seconds() - started;
    if (!bad)
        bad = write_rows(argv[2], rows, (size_t)n_rows * width);
    free(rows);
    long maxrss_kb = -1;
#ifndef _WIN32
    struct rusage usage;
    getrusage(RUSAGE_SELF, &usage);
    maxrss_kb = usage.ru_maxrss;
#endif
    if (!bad)
        printf("wall_s %.9f steps %ld maxrss_kb %ld peak_rss_kb %ld\n", wall, plan.steps, maxrss_kb, peak_rss_kb());
    return bad;
}
