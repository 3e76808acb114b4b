/* A minimal FMI 2.0 co-simulation master in C: the non-Python host of the interoperability tests,
 * of the benchmark's C-host figure and of the README's recipe for C hosts. Compiled with -DFMI3
 * (and fmpy's FMI 3.0 headers) it is the same master for FMI 3.0 co-simulation FMUs: Float64,
 * Int32 and Boolean variables, the start time given to fmi3EnterInitializationMode, the binary
 * from binaries/<FMI 3.0 platform tuple>/ (tests/test_platforms.py runs both on every platform).
 *
 *   master [-t THREADS] UNZIPDIR STEP STOP OUT.csv NAME[,NAME...] [NAME=VALUE ...] [NAME@TIME=VALUE ...]
 *
 * Reads UNZIPDIR/modelDescription.xml for the model identifier, the GUID and the value reference
 * and type (Real, Integer or Boolean) of every named variable; loads the binary of the platform it
 * was compiled for, UNZIPDIR/binaries/linux64/<modelIdentifier>.so (also aarch64-linux/..so, or
 * win64/...dll, see PLATFORM below), the way FMI hosts do (dlopen RTLD_LOCAL or LoadLibrary, no
 * preloaded libraries), sets the start values NAME=VALUE, initializes, steps from 0 to STOP with
 * communication step STEP and writes time and the listed variables to OUT.csv (a header row of
 * their names, then one row per communication point). Exits 3 on any FMI
 * status other than fmi2OK (and on a NULL instance), 2 if the binary cannot be loaded, 1 on bad
 * arguments. Prints "timing: N steps, T s, U us/step" for the step loop (fmi2DoStep plus the
 * fmi2Get* of the listed variables at every communication point; the CSV is written afterwards).
 * With -t THREADS the run is done THREADS times at once, each by its own new thread with its own
 * instance (car0, car1, ...), writing OUT.csv.0, OUT.csv.1, ...; the main thread makes no FMI call
 * but loading the binary.
 */
#ifdef FMI3
#include "fmi3Functions.h"
#define API "fmi3"
#define FMI_VERSION 3
#define TOKEN "instantiationToken"
#define OK fmi3OK
typedef fmi3Instance Component;
typedef fmi3ValueReference ValueReference;
#else
#include "fmi2Functions.h"
#define API "fmi2"
#define FMI_VERSION 2
#define TOKEN "guid"
#define OK fmi2OK
typedef fmi2Component Component;
typedef fmi2ValueReference ValueReference;
#endif

#ifdef _WIN32
#include <windows.h>
#ifdef FMI3
#define PLATFORM "x86_64-windows"
#else
#define PLATFORM "win64"
#endif
#define SUFFIX ".dll"
#else
#include <dlfcn.h>
#if defined(__aarch64__)
#define PLATFORM "aarch64-linux"
#elif defined(FMI3)
#define PLATFORM "x86_64-linux"
#else
#define PLATFORM "linux64"
#endif
#define SUFFIX ".so"
#endif
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi_md.h"          /* fmu_src/rig/: modelDescription scanning */

#define MAX_VARS 256

#ifdef FMI3
static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message)
{
    fprintf(stderr, "[%s] %s (status %d): %s\n", env ? (const char*)env : "?", category ? category : "", (int)status,
            message ? message : "");
}
#else
static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    (void)env;
    va_list args;
    va_start(args, message);
    fprintf(stderr, "[%s] %s (status %d): ", instance ? instance : "?", category ? category : "", (int)status);
    vfprintf(stderr, message, args);
    fputc('\n', stderr);
    va_end(args);
}
#endif

/* NAME@TIME=VALUE: the value is set at the first communication point t >= TIME (before that
 * point's fmi2DoStep), so piecewise-constant input profiles (steps) can be replayed. */

/* ---- modelDescription.xml: just enough scanning for attributes of known elements (fmi_md.h, shared
 * with the rig runner, fmu_src/rig/) ---- */

typedef struct { ValueReference vr; char type; const char* name; } Var;     /* type: 'R', 'I' or 'B' */

/* find the variable called `name` (a ScalarVariable, or FMI 3.0's Float64, Int32 or Boolean): its
 * value reference and type */
static int lookup(const char* xml, const char* name, Var* var)
{
    unsigned vr;
    if (!fmi_md_variable(xml, FMI_VERSION, name, &vr, &var->type)) return 0;
    var->vr = (ValueReference)vr;
    return 1;
}

#ifdef FMI3
#define FMI(X) X(fmi3InstantiateCoSimulation) X(fmi3EnterInitializationMode) X(fmi3ExitInitializationMode) \
    X(fmi3DoStep) X(fmi3GetFloat64) X(fmi3SetFloat64) X(fmi3GetInt32) X(fmi3SetInt32) X(fmi3GetBoolean)     \
    X(fmi3SetBoolean) X(fmi3Terminate) X(fmi3FreeInstance)
#else
#define FMI(X) X(fmi2Instantiate) X(fmi2SetupExperiment) X(fmi2EnterInitializationMode) \
    X(fmi2ExitInitializationMode) X(fmi2DoStep) X(fmi2GetReal) X(fmi2SetReal) X(fmi2GetInteger)  \
    X(fmi2SetInteger) X(fmi2GetBoolean) X(fmi2SetBoolean) X(fmi2Terminate) X(fmi2FreeInstance)
#endif
#define FIELD(name) name##TYPE* name;
static struct { FMI(FIELD) } fmi;

/* ---- the FMI calls of a run, in either version (statuses: 0 OK, as fmi2Status and fmi3Status) ---- */
static Component instantiate(const char* name, const char* token, const char* resources)
{
#ifdef FMI3
    return fmi.fmi3InstantiateCoSimulation(name, token, resources, fmi3False, fmi3True, fmi3False, fmi3False, NULL, 0,
                                           (fmi3InstanceEnvironment)name, logger, NULL);
#else
    static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    return fmi.fmi2Instantiate(name, fmi2CoSimulation, token, resources, &callbacks, fmi2False, fmi2True);
#endif
}

/* before the start values (FMI 2.0: fmi2SetupExperiment) and after them (enter initialization) */
static int setup(Component c, double stop)
{
#ifdef FMI3
    (void)c; (void)stop;
    return 0;
#else
    return fmi.fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2True, stop);
#endif
}

static int initialize(Component c, double stop)
{
#ifdef FMI3
    int status = fmi.fmi3EnterInitializationMode(c, fmi3False, 0.0, 0.0, fmi3True, stop);
    return status ? status : (int)fmi.fmi3ExitInitializationMode(c);
#else
    (void)stop;
    int status = fmi.fmi2EnterInitializationMode(c);
    return status ? status : (int)fmi.fmi2ExitInitializationMode(c);
#endif
}

static int do_step(Component c, double t, double h)
{
#ifdef FMI3
    fmi3Boolean event, terminate, early;
    fmi3Float64 last;
    return fmi.fmi3DoStep(c, t, h, fmi3True, &event, &terminate, &early, &last);
#else
    return fmi.fmi2DoStep(c, t, h, fmi2True);
#endif
}

/* the values of n variables of one type ('R', 'I', 'B') as doubles */
static int get_values(Component c, char type, const ValueReference vrs[], size_t n, double out[])
{
    int status;
#ifdef FMI3
    fmi3Int32 ints[MAX_VARS];
    fmi3Boolean bools[MAX_VARS];
    if (type == 'R') return fmi.fmi3GetFloat64(c, vrs, n, out, n);
    status = type == 'I' ? fmi.fmi3GetInt32(c, vrs, n, ints, n) : fmi.fmi3GetBoolean(c, vrs, n, bools, n);
    for (size_t i = 0; i < n; i++) out[i] = type == 'I' ? ints[i] : bools[i];
#else
    fmi2Integer ints[MAX_VARS];
    if (type == 'R') return fmi.fmi2GetReal(c, vrs, n, out);
    status = type == 'I' ? fmi.fmi2GetInteger(c, vrs, n, ints) : fmi.fmi2GetBoolean(c, vrs, n, ints);
    for (size_t i = 0; i < n; i++) out[i] = ints[i];
#endif
    return status;
}

static int set_value(Component c, Var var, const char* text)
{
#ifdef FMI3
    fmi3Float64 real = atof(text);
    fmi3Int32 integer = atoi(text);
    fmi3Boolean boolean = atoi(text) != 0;
    return var.type == 'R' ? fmi.fmi3SetFloat64(c, &var.vr, 1, &real, 1)
           : var.type == 'I' ? fmi.fmi3SetInt32(c, &var.vr, 1, &integer, 1) : fmi.fmi3SetBoolean(c, &var.vr, 1, &boolean, 1);
#else
    fmi2Real real = atof(text);
    fmi2Integer integer = atoi(text);
    return var.type == 'R' ? fmi.fmi2SetReal(c, &var.vr, 1, &real)
           : var.type == 'I' ? fmi.fmi2SetInteger(c, &var.vr, 1, &integer) : fmi.fmi2SetBoolean(c, &var.vr, 1, &integer);
#endif
}

static int finish(Component c)
{
#ifdef FMI3
    int status = fmi.fmi3Terminate(c);
    fmi.fmi3FreeInstance(c);
#else
    int status = fmi.fmi2Terminate(c);
    fmi.fmi2FreeInstance(c);
#endif
    return status;
}

/* a call's status: on a bad argument (-1) exit 1, on any FMI status but OK exit 3, naming the FMI
 * function (API "DoStep" ...) */
#define CHECK_FMI(call, function)                                             \
    do {                                                                      \
        int s_ = (int)(call);                                                 \
        if (s_ < 0) return 1;                     /* a bad argument */        \
        if (s_ != OK) { fprintf(stderr, "%s returned %d\n", function, s_); return 3; } \
    } while (0)

/* NAME=VALUE or NAME@TIME=VALUE: set the named variable (the fmi2Set* status; -1 on a malformed
 * argument or an unknown name) */
static int set_named(Component c, const char* xml, const char* arg)
{
    char name[512];
    const char* eq = strchr(arg, '=');
    const char* at = strchr(arg, '@');
    const char* end = at && at < eq ? at : eq;
    Var var;
    if (!eq || (size_t)(end - arg) >= sizeof name) { fprintf(stderr, "bad start value %s\n", arg); return -1; }
    memcpy(name, arg, (size_t)(end - arg));
    name[end - arg] = '\0';
    if (!lookup(xml, name, &var)) { fprintf(stderr, "unknown variable %s\n", name); return -1; }
    return set_value(c, var, eq + 1);
}

static double now(void)
{
#ifdef _WIN32
    LARGE_INTEGER count, frequency;
    QueryPerformanceCounter(&count);
    QueryPerformanceFrequency(&frequency);
    return (double)count.QuadPart / (double)frequency.QuadPart;
#else
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
#endif
}

/* one run, as described at the top */
typedef struct {
    const char *xml, *guid, *resources, *out_path;
    char instance[32];
    double step, stop;
    Var outputs[MAX_VARS];
    size_t n_out;
    char** start;              /* NAME=VALUE arguments */
    int n_start, status;
} Run;

static int simulate(Run* r)
{
    Component c = instantiate(r->instance, r->guid, r->resources);
    if (!c) { fprintf(stderr, API "Instantiate failed\n"); return 3; }
    CHECK_FMI(setup(c, r->stop), API "SetupExperiment");
    for (int i = 0; i < r->n_start; i++)
        if (!strchr(r->start[i], '@')) CHECK_FMI(set_named(c, r->xml, r->start[i]), API "Set*");
    CHECK_FMI(initialize(c, r->stop), API "EnterInitializationMode / " API "ExitInitializationMode");

    /* one Get call per type and communication point, as importers do */
    size_t n_out = r->n_out, counts[3] = {0, 0, 0}, slot[MAX_VARS];
    ValueReference vrs[3][MAX_VARS];
    const char types[3] = {'R', 'I', 'B'};
    for (size_t i = 0; i < n_out; i++) {
        int t = (int)(strchr(types, r->outputs[i].type) - types);
        slot[i] = (size_t)t * MAX_VARS + counts[t];
        vrs[t][counts[t]++] = r->outputs[i].vr;
    }
    long n_steps = (long)(r->stop / r->step + 0.5);
    double* rows = malloc(sizeof(double) * (size_t)(n_steps + 1) * (n_out + 1));
    if (!rows) { perror("malloc"); return 4; }
    double values[3][MAX_VARS];
    double t0 = now();
    for (long k = 0; k <= n_steps; k++) {
        double t = k * r->step, *row = rows + (size_t)k * (n_out + 1);
        for (int type = 0; type < 3; type++)
            if (counts[type]) CHECK_FMI(get_values(c, types[type], vrs[type], counts[type], values[type]), API "Get*");
        row[0] = t;
        for (size_t i = 0; i < n_out; i++) row[i + 1] = values[slot[i] / MAX_VARS][slot[i] % MAX_VARS];
        for (int i = 0; i < r->n_start && k < n_steps; i++) {      /* the timed values due now */
            const char* at = strchr(r->start[i], '@');
            if (at && atof(at + 1) <= t + 0.5 * r->step && atof(at + 1) > t - 0.5 * r->step)
                CHECK_FMI(set_named(c, r->xml, r->start[i]), API "Set*");
        }
        if (k < n_steps) CHECK_FMI(do_step(c, t, r->step), API "DoStep");
    }
    double wall = now() - t0;
    printf("timing: %ld steps, %.6f s, %.3f us/step\n", n_steps, wall, wall / (n_steps ? n_steps : 1) * 1e6);

    FILE* out = fopen(r->out_path, "w");
    if (!out) { perror("fopen"); return 4; }
    fputs("time", out);                                   /* header row: the variables' names */
    for (size_t i = 0; i < n_out; i++) fprintf(out, ",%s", r->outputs[i].name);
    fputc('\n', out);
    for (long k = 0; k <= n_steps; k++) {
        const double* row = rows + (size_t)k * (n_out + 1);
        fprintf(out, "%.17g", row[0]);
        for (size_t i = 0; i < n_out; i++) fprintf(out, ",%.17g", row[i + 1]);
        fputc('\n', out);
    }
    fclose(out);
    free(rows);
    CHECK_FMI(finish(c), API "Terminate");
    return 0;
}

static void* simulate_thread(void* run)
{
    ((Run*)run)->status = simulate(run);
    return NULL;
}

int main(int argc, char** argv)
{
    int threads = 0;
    if (argc > 2 && strcmp(argv[1], "-t") == 0) {
        threads = atoi(argv[2]);
        argc -= 2;
        argv += 2;
    }
    if (argc < 6 || threads < 0 || threads > 64) {
        fprintf(stderr, "usage: %s [-t THREADS] UNZIPDIR STEP STOP OUT.csv NAME[,NAME...] [NAME=VALUE ...]\n", argv[0]);
        return 1;
    }
    const char* dir = argv[1];
    char path[4096], resources[4096], identifier[256], guid[256];
    snprintf(path, sizeof path, "%s/modelDescription.xml", dir);
    char* xml = fmi_md_read(path);
    const char* cs = xml ? strstr(xml, "<CoSimulation") : NULL;
    if (!xml || !cs || !fmi_md_attribute(cs, "modelIdentifier", identifier, sizeof identifier)
        || !fmi_md_attribute(strstr(xml, "<fmiModelDescription"), TOKEN, guid, sizeof guid)) {
        fprintf(stderr, "%s: no co-simulation modelIdentifier or " TOKEN "\n", path);
        return 1;
    }
    static Run base;
    base = (Run){.xml = xml, .guid = guid, .resources = resources, .out_path = argv[4], .instance = "car",
                 .step = atof(argv[2]), .stop = atof(argv[3]), .start = argv + 6, .n_start = argc - 6};
    for (char* tok = strtok(argv[5], ","); tok; tok = strtok(NULL, ",")) {
        if (base.n_out == MAX_VARS || !lookup(xml, tok, &base.outputs[base.n_out])) {
            fprintf(stderr, "unknown variable %s\n", tok);
            return 1;
        }
        base.outputs[base.n_out++].name = tok;
    }

    snprintf(path, sizeof path, "%s/binaries/" PLATFORM "/%s" SUFFIX, dir, identifier);
#ifdef _WIN32
    snprintf(resources, sizeof resources, "file://%s/resources", dir);
#else
    char* absolute = realpath(dir, NULL);   /* a file URI names an absolute path (a relative one would be a host) */
    snprintf(resources, sizeof resources, "file://%.4000s/resources", absolute ? absolute : dir);
    free(absolute);
#endif
#ifdef _WIN32
    HMODULE lib = LoadLibraryA(path);
    if (!lib) { fprintf(stderr, "LoadLibrary %s: error %lu\n", path, (unsigned long)GetLastError()); return 2; }
#define SYMBOL(name) (void*)GetProcAddress(lib, name)
#else
    void* lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 2; }
#define SYMBOL(name) dlsym(lib, name)
#endif
#define LOAD(name)                                                                    \
    if (!(*(void**)&fmi.name = SYMBOL(#name))) { fprintf(stderr, "missing symbol %s\n", #name); return 2; }
    FMI(LOAD)

    if (!threads) return simulate(&base);
    static Run runs[64];
    static char paths[64][4096];
    pthread_t ids[64];
    for (int i = 0; i < threads; i++) {
        runs[i] = base;
        snprintf(runs[i].instance, sizeof runs[i].instance, "car%d", i);
        snprintf(paths[i], sizeof paths[i], "%s.%d", base.out_path, i);
        runs[i].out_path = paths[i];
        if (pthread_create(&ids[i], NULL, simulate_thread, &runs[i]) != 0) { perror("pthread_create"); return 4; }
    }
    int status = 0;
    for (int i = 0; i < threads; i++) {
        pthread_join(ids[i], NULL);
        if (runs[i].status > status) status = runs[i].status;
    }
    return status;
}
