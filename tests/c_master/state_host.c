/* A C host for the robustness reproducers of issue 28 (tests/test_host_rules.py): FMU state handles,
 * resource locations, the memory of logged messages and of instantiate cycles, through the FMI C
 * API the way a C master calls it (dlopen RTLD_LOCAL, no Python in the process). Compiled with
 * -DFMI3 (and fmpy's FMI 3.0 headers) it drives an FMI 3.0 co-simulation FMU.
 *
 *   state_host BINARY TOKEN RESOURCES MODE [N] [VR]
 *
 * BINARY is the FMU's shared library, TOKEN its GUID (instantiation token), RESOURCES the
 * fmuResourceLocation (FMI 3.0: resourcePath) given to the instantiation; VR the value reference
 * of a Real (Float64) output. MODE:
 *   states     FMI's state-handle rules: fmi2GetFMUstate into NULL makes a state, into an existing
 *              one updates that one (same pointer, the new content), fmi2FreeFMUstate sets the
 *              pointer to NULL and freeing that NULL again is harmless, fmi2DeSerializeFMUstate into
 *              an existing state reuses it; one line "ok NAME" or "FAIL NAME: why" per rule
 *   stale      (the pythonfmu FMUs' loader) a freed state used through a copy of its pointer: get
 *              into it, set it, serialize it, free it again; each answered, none crashes
 *   instantiate  one instantiation with RESOURCES: "instance NULL" or "instance made" (then it
 *              is initialized, stepped and freed), every message logged
 *   logmem     N refused calls (a getter of an unknown value reference) with logging on; prints
 *              "growth_kb G messages M step_message L": the resident memory's growth over the N
 *              calls after 2000 warm-up ones, the messages logged, the length of the message of the
 *              next step (which reports the refusals once)
 *   cycles     N instantiate / initialize / step / get state / free state / free instance cycles;
 *              prints "per_cycle_kb K" over the last 4/5 of the cycles
 * Exit status: 0 if every rule held (logmem, cycles, instantiate: if the host got to the end),
 * 1 on a failed rule, 2 if the binary cannot be loaded, 3 on bad arguments.
 */
#ifdef FMI3
#include "fmi3Functions.h"
typedef fmi3Instance Component;
typedef fmi3FMUState State;
typedef fmi3Status Status;
typedef fmi3ValueReference VR;
typedef fmi3Byte Byte;
#else
#include "fmi2Functions.h"
typedef fmi2Component Component;
typedef fmi2FMUstate State;
typedef fmi2Status Status;
typedef fmi2ValueReference VR;
typedef fmi2Byte Byte;
#endif
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static void* lib;
static long messages;
static char last_message[16384];
static int quiet;                       /* logmem: count the messages, do not print them */
static int failures;

static void* sym(const char* name)
{
    void* f = dlsym(lib, name);
    if (!f) { fprintf(stderr, "the binary lacks %s\n", name); exit(2); }
    return f;
}
#define F(name) ((name##TYPE*)sym(#name))

static void record(int status, const char* text)
{
    messages++;
    snprintf(last_message, sizeof last_message, "%s", text);
    if (!quiet) printf("message %d: %s\n", status, text);
}

#ifdef FMI3
static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message)
{
    (void)env; (void)category;
    record((int)status, message ? message : "");
}
#else
static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status, fmi2String category,
                   fmi2String message, ...)
{
    char text[16384];
    va_list args;
    (void)env; (void)instance; (void)category;
    va_start(args, message);
    vsnprintf(text, sizeof text, message ? message : "", args);
    va_end(args);
    record((int)status, text);
}
static fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
#endif

static const char *token, *resources;

static Component instantiate(const char* name, int logging_on)
{
#ifdef FMI3
    return F(fmi3InstantiateCoSimulation)(name, token, resources, fmi3False, logging_on ? fmi3True : fmi3False,
                                           fmi3False, fmi3False, NULL, 0, NULL, logger, NULL);
#else
    return F(fmi2Instantiate)(name, fmi2CoSimulation, token, resources, &callbacks, fmi2False,
                              logging_on ? fmi2True : fmi2False);
#endif
}

static Status initialize(Component c)
{
#ifdef FMI3
    Status s = F(fmi3EnterInitializationMode)(c, fmi3False, 0.0, 0.0, fmi3False, 0.0);
    return s ? s : F(fmi3ExitInitializationMode)(c);
#else
    Status s = F(fmi2SetupExperiment)(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    if (!s) s = F(fmi2EnterInitializationMode)(c);
    return s ? s : F(fmi2ExitInitializationMode)(c);
#endif
}

static Status step(Component c, double t, double h)
{
#ifdef FMI3
    fmi3Boolean event, terminate, early;
    fmi3Float64 last;
    return F(fmi3DoStep)(c, t, h, fmi3True, &event, &terminate, &early, &last);
#else
    return F(fmi2DoStep)(c, t, h, fmi2True);
#endif
}

static double get_real(Component c, VR vr)
{
    double x = -1.0;
#ifdef FMI3
    F(fmi3GetFloat64)(c, &vr, 1, &x, 1);
#else
    F(fmi2GetReal)(c, &vr, 1, &x);
#endif
    return x;
}

#ifdef FMI3
#define GET_STATE(c, s) F(fmi3GetFMUState)(c, s)
#define SET_STATE(c, s) F(fmi3SetFMUState)(c, s)
#define FREE_STATE(c, s) F(fmi3FreeFMUState)(c, s)
#define STATE_SIZE(c, s, n) F(fmi3SerializedFMUStateSize)(c, s, n)
#define SERIALIZE(c, s, b, n) F(fmi3SerializeFMUState)(c, s, b, n)
#define DESERIALIZE(c, b, n, s) F(fmi3DeserializeFMUState)(c, b, n, s)
#define FREE_INSTANCE(c) F(fmi3FreeInstance)(c)
#define TERMINATE(c) F(fmi3Terminate)(c)
#else
#define GET_STATE(c, s) F(fmi2GetFMUstate)(c, s)
#define SET_STATE(c, s) F(fmi2SetFMUstate)(c, s)
#define FREE_STATE(c, s) F(fmi2FreeFMUstate)(c, s)
#define STATE_SIZE(c, s, n) F(fmi2SerializedFMUstateSize)(c, s, n)
#define SERIALIZE(c, s, b, n) F(fmi2SerializeFMUstate)(c, s, b, n)
#define DESERIALIZE(c, b, n, s) F(fmi2DeSerializeFMUstate)(c, b, n, s)
#define FREE_INSTANCE(c) F(fmi2FreeInstance)(c)
#define TERMINATE(c) F(fmi2Terminate)(c)
#endif

static void rule(const char* name, int held, const char* why)
{
    if (held) printf("ok %s\n", name);
    else { printf("FAIL %s: %s\n", name, why); failures++; }
    fflush(stdout);
}

static long rss_kb(void)
{
    long pages = 0, resident = 0;
    FILE* f = fopen("/proc/self/statm", "r");
    if (f) { if (fscanf(f, "%ld %ld", &pages, &resident) != 2) resident = 0; fclose(f); }
    return resident * (sysconf(_SC_PAGESIZE) / 1024);
}

static Component ready_instance(const char* name, int logging_on)
{
    Component c = instantiate(name, logging_on);
    if (!c) { printf("FAIL instantiate: NULL\n"); exit(1); }
    if (initialize(c) != 0) { printf("FAIL initialize\n"); exit(1); }
    return c;
}

static void states(VR vr)
{
    Component c = ready_instance("states", 0);
    State s = NULL, kept;
    rule("step", step(c, 0.0, 0.01) == 0, "fmi2DoStep failed");
    rule("get into NULL makes a state", GET_STATE(c, &s) == 0 && s != NULL, "no state");
    rule("step", step(c, 0.01, 0.01) == 0, "fmi2DoStep failed");
    kept = s;
    double at_get = get_real(c, vr);
    rule("get into an existing state reuses it", GET_STATE(c, &s) == 0 && s == kept, "another pointer came back");
    rule("step", step(c, 0.02, 0.01) == 0, "fmi2DoStep failed");
    rule("the reused state holds the new content", SET_STATE(c, s) == 0 && get_real(c, vr) == at_get,
         "restoring it did not bring back the output at the second get");
    rule("free sets the pointer to NULL", FREE_STATE(c, &s) == 0 && s == NULL, "the pointer was left as it was");
    rule("free of the NULLed pointer again is harmless", FREE_STATE(c, &s) == 0 && s == NULL, "not fmi2OK");
    rule("the instance steps on", step(c, 0.02, 0.01) == 0, "fmi2DoStep failed");

    size_t n = 0;
    rule("get after free makes a new state", GET_STATE(c, &s) == 0 && s != NULL, "no state");
    rule("serialized size", STATE_SIZE(c, s, &n) == 0 && n > 0, "no size");
    Byte* bytes = (Byte*)malloc(n);
    rule("serialize", bytes && SERIALIZE(c, s, bytes, n) == 0, "failed");
    kept = s;
    rule("deserialize into an existing state reuses it", DESERIALIZE(c, bytes, n, &s) == 0 && s == kept,
         "another pointer came back");
    State other = NULL;
    rule("deserialize into NULL makes a state", DESERIALIZE(c, bytes, n, &other) == 0 && other && other != s, "no state");
    rule("set a deserialized state", SET_STATE(c, other) == 0, "refused");
    rule("free both", FREE_STATE(c, &s) == 0 && FREE_STATE(c, &other) == 0 && !s && !other, "pointers not NULL");
    free(bytes);
    rule("the instance steps on", step(c, 0.03, 0.01) == 0, "fmi2DoStep failed");
    rule("a state taken and left for free instance", GET_STATE(c, &s) == 0 && s, "no state");
    TERMINATE(c);
    FREE_INSTANCE(c);
}

static void stale(void)
{
    Component c = ready_instance("stale", 1);
    State s = NULL, copy;
    size_t n = 0;
    Byte bytes[64];
    GET_STATE(c, &s);
    copy = s;
    FREE_STATE(c, &s);
    long before = messages;
    rule("free through a stale copy refused with a message", FREE_STATE(c, &copy) == 3 && messages > before, "");
    before = messages;
    rule("set a freed state refused with a message", SET_STATE(c, copy) == 3 && messages > before, "");
    before = messages;
    rule("serialized size of a freed state refused", STATE_SIZE(c, copy, &n) == 3 && messages > before, "");
    rule("serialize a freed state refused", SERIALIZE(c, copy, bytes, sizeof bytes) == 3, "");
    State garbage = (State)&bytes;
    rule("get into a pointer that is no state refused", GET_STATE(c, &garbage) == 3 && garbage == (State)&bytes, "");
    step(c, 0.0, 0.01);             /* reports the refusals */
    rule("the instance steps on", step(c, 0.0, 0.01) == 0, "fmi2DoStep failed");
    TERMINATE(c);
    FREE_INSTANCE(c);
}

static void instantiate_once(void)
{
    Component c = instantiate("uri", 1);
    printf("instance %s\n", c ? "made" : "NULL");
    fflush(stdout);
    if (!c) return;
    Status s = initialize(c);
    if (!s) s = step(c, 0.0, 0.01);
    printf("steps %d\n", (int)s);
    TERMINATE(c);
    FREE_INSTANCE(c);
}

static void logmem(long n)
{
    Component c = ready_instance("logmem", 1);
    VR unknown = 999999;
    double x;
    quiet = 1;
    for (int round = 0; round < 2; round++) {
        long start = rss_kb(), count = round ? n : 2000;
        for (long i = 0; i < count; i++) {
#ifdef FMI3
            F(fmi3GetFloat64)(c, &unknown, 1, &x, 1);
#else
            F(fmi2GetReal)(c, &unknown, 1, &x);
#endif
        }
        if (round) printf("growth_kb %ld messages %ld", rss_kb() - start, messages);
    }
    step(c, 0.0, 0.01);
    printf(" step_message %zu\n", strlen(last_message));
    TERMINATE(c);
    FREE_INSTANCE(c);
}

static void cycles(long n)
{
    long start = 0;
    quiet = 1;
    for (long i = 0; i < n; i++) {
        if (i == n / 5) start = rss_kb();
        Component c = ready_instance("cycle", 0);
        State s = NULL;
        step(c, 0.0, 0.01);
        GET_STATE(c, &s);
        step(c, 0.01, 0.01);
        SET_STATE(c, s);
        FREE_STATE(c, &s);
        TERMINATE(c);
        FREE_INSTANCE(c);
    }
    printf("per_cycle_kb %.3f\n", (double)(rss_kb() - start) / (double)(n - n / 5));
}

int main(int argc, char** argv)
{
    if (argc < 5) { fprintf(stderr, "usage: state_host BINARY TOKEN RESOURCES MODE [N] [VR]\n"); return 3; }
    token = argv[2];
    resources = argv[3];
    const char* mode = argv[4];
    long n = argc > 5 ? atol(argv[5]) : 0;
    VR vr = argc > 6 ? (VR)strtoul(argv[6], NULL, 10) : 0;
    if (!(lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL))) { fprintf(stderr, "%s\n", dlerror()); return 2; }
    setvbuf(stdout, NULL, _IOLBF, 0);
    if (!strcmp(mode, "states")) states(vr);
    else if (!strcmp(mode, "stale")) stale();
    else if (!strcmp(mode, "instantiate")) instantiate_once();
    else if (!strcmp(mode, "logmem")) logmem(n);
    else if (!strcmp(mode, "cycles")) cycles(n);
    else { fprintf(stderr, "unknown mode %s\n", mode); return 3; }
    printf("end\n");
    fflush(stdout);
    _exit(failures ? 1 : 0);    /* pythonfmu 0.7.0's exit-handler defect (docs/reliability.md) */
}
