/* Real-time evidence for a HIL target: the time of every communication step of an FMI 2.0
 * co-simulation FMU, measured with clock_gettime around fmi2SetReal/fmi2SetInteger of the inputs,
 * fmi2DoStep and fmi2GetReal of the outputs (what a real-time loop does per step).
 *
 *   step_timing BINARY GUID RESOURCES_URI STEP STOP BUDGET_US VR_SLOPE,VR_WIND,VR_THROTTLE,VR_BRAKE,VR_GEAR OUT_VR[,...]
 *               [retime|-] [r:VR=VALUE | i:VR=VALUE ...]
 * (the last ones: Real or Integer start values set before initialization, e.g. the solver mode)
 *
 * The inputs change every simulated second (a fixed cycle of slopes, throttles, brake and gear
 * positions), so the kernel restarts its integrator once a second: the worst case of a parking
 * controller's commands. Prints one line of figures (microseconds):
 *   steps N median M p99 P p9999 Q max X over_budget K budget B max_change C max_held H rt_priority 0|1 total T s mean A
 * (max_change: the slowest step that changed the inputs; max_held: the slowest other step; mean: the mean step;
 * the figures are only ever appended to, so that older readers of the line keep working).
 * With "retime", the FMU state is saved before every step (outside the timed region) and every
 * step is run three times from it; "retimed" is the largest over all steps of each step's fastest
 * run: the step's own work, without the rare interruptions of a shared machine (retimed_over:
 * steps whose fastest run is over the budget). The other figures are of the first runs.
 * With root rights it runs under SCHED_FIFO with locked memory, as a real-time target would.
 * Exits 3 on a non-OK FMI status. Part of `python -m test_harness bench` (bench.native()).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <sched.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <time.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status, fmi2String category,
                   fmi2String message, ...)
{
    (void)env; (void)category;
    va_list args;
    va_start(args, message);
    fprintf(stderr, "[%s] status %d: ", instance ? instance : "?", (int)status);
    vfprintf(stderr, message, args);
    fputc('\n', stderr);
    va_end(args);
}

static size_t parse_refs(char* text, fmi2ValueReference* out, size_t max)
{
    size_t n = 0;
    for (char* tok = strtok(text, ","); tok && n < max; tok = strtok(NULL, ",")) out[n++] = (fmi2ValueReference)strtoul(tok, NULL, 10);
    return n;
}

static int compare(const void* a, const void* b)
{
    double x = *(const double*)a, y = *(const double*)b;
    return (x > y) - (x < y);
}

static double now_us(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e6 + ts.tv_nsec * 1e-3;
}

#define LOAD(name) name##TYPE* name = (name##TYPE*)dlsym(lib, #name); if (!name) { fprintf(stderr, "missing %s\n", #name); return 2; }
#define CHECK(call) do { fmi2Status s_ = (call); if (s_ != fmi2OK) { fprintf(stderr, "%s returned %d\n", #call, (int)s_); return 3; } } while (0)

int main(int argc, char** argv)
{
    if (argc < 9) {
        fprintf(stderr, "usage: %s BINARY GUID RESOURCES_URI STEP STOP BUDGET_US VR_INPUTS(5) OUT_VRS [retime|-] "
                "[r:VR=VALUE|i:VR=VALUE ...]\n", argv[0]);
        return 1;
    }
    const double step = atof(argv[4]), stop = atof(argv[5]), budget = atof(argv[6]);
    fmi2ValueReference in[5], out[256];
    if (parse_refs(argv[7], in, 5) != 5) { fprintf(stderr, "need 5 input value references\n"); return 1; }
    size_t n_out = parse_refs(argv[8], out, 256);

    int rt = 0;
    struct sched_param sp = {.sched_priority = 80};
    if (sched_setscheduler(0, SCHED_FIFO, &sp) == 0 && mlockall(MCL_CURRENT | MCL_FUTURE) == 0) rt = 1;

    void* lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 2; }
    LOAD(fmi2Instantiate) LOAD(fmi2SetupExperiment) LOAD(fmi2EnterInitializationMode) LOAD(fmi2ExitInitializationMode)
    LOAD(fmi2DoStep) LOAD(fmi2GetReal) LOAD(fmi2SetReal) LOAD(fmi2SetInteger) LOAD(fmi2Terminate) LOAD(fmi2FreeInstance)
    LOAD(fmi2GetFMUstate) LOAD(fmi2SetFMUstate) LOAD(fmi2FreeFMUstate)
    const int retime = argc >= 10 && strcmp(argv[9], "retime") == 0;

    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("timing", fmi2CoSimulation, argv[2], argv[3], &cb, fmi2False, fmi2False);
    if (!c) { fprintf(stderr, "fmi2Instantiate failed\n"); return 3; }
    CHECK(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    for (int i = 10; i < argc; i++) {          /* start values */
        fmi2ValueReference vr;
        char kind;
        double x;
        if (sscanf(argv[i], "%c:%u=%lf", &kind, &vr, &x) != 3 || (kind != 'r' && kind != 'i')) {
            fprintf(stderr, "bad start value %s (r:VR=VALUE or i:VR=VALUE)\n", argv[i]);
            return 1;
        }
        fmi2Integer xi = (fmi2Integer)x;
        CHECK(kind == 'r' ? fmi2SetReal(c, &vr, 1, &x) : fmi2SetInteger(c, &vr, 1, &xi));
    }
    CHECK(fmi2EnterInitializationMode(c));
    CHECK(fmi2ExitInitializationMode(c));

    /* the input cycle, one entry per simulated second: slope [deg], wind [m/s], throttle, brake, gear */
    static const double slope[] = {0, 5, 10, 15, 8, -5, -10, 3, 12, 0, -8};
    static const double wind[] = {0, 5, -5, 10, 0, -10, 3};
    static const double throttle[] = {0.3, 0.5, 0.2, 0.0, 0.6, 0.4, 0.1, 0.8, 0.0};
    static const double brake[] = {0, 0, 0.2, 0, 0.6, 0, 0, 1.0, 0, 0.3};
    static const int gear[] = {1, 1, 1, 0, 1, -1, -1, 1, 0, 1, 1, -1, 1};
#define PICK(a, k) a[(k) % (sizeof a / sizeof a[0])]

    long n = (long)(stop / step + 0.5), per_second = (long)(1.0 / step + 0.5);
    double* dt = malloc(sizeof(double) * (size_t)n);
    double values[256];
    if (!dt) return 4;
    fmi2FMUstate saved = NULL;
    double t0 = now_us(), excluded = 0.0, retimed = 0.0;
    long retimed_over = 0;
    double since_pause = now_us();
    for (long k = 0; k < n; k++) {
        /* a real-time loop sleeps until its next period; this one runs flat out, so it pauses
         * 20 ms every 200 ms (outside the timed region) to stay clear of the kernel's real-time
         * throttling (sched_rt_runtime_us: a SCHED_FIFO task is stopped ~50 ms per second) */
        if (rt && now_us() - since_pause > 2e5) {
            double e = now_us();
            struct timespec pause = {0, 20000000};
            nanosleep(&pause, NULL);
            since_pause = now_us();
            excluded += since_pause - e;
        }
        if (retime) { double e = now_us(); CHECK(fmi2GetFMUstate(c, &saved)); excluded += now_us() - e; }
        double fastest = 0.0;
        for (int run = 0; run < (retime ? 3 : 1); run++) {
            if (run > 0) CHECK(fmi2SetFMUstate(c, saved));
            double a = now_us();
            if (k % per_second == 0) {
                long s = k / per_second;
                double real_in[4] = {PICK(slope, s), PICK(wind, s), PICK(throttle, s), PICK(brake, s)};
                fmi2Integer g = PICK(gear, s);
                CHECK(fmi2SetReal(c, in, 4, real_in));
                CHECK(fmi2SetInteger(c, in + 4, 1, &g));
            }
            CHECK(fmi2DoStep(c, k * step, step, fmi2True));
            CHECK(fmi2GetReal(c, out, n_out, values));
            double d = now_us() - a;
            if (run == 0) dt[k] = d;
            fastest = run == 0 || d < fastest ? d : fastest;
            if (run > 0) excluded += d;
        }
        if (fastest > retimed) retimed = fastest;
        retimed_over += fastest > budget;
    }
    if (saved) CHECK(fmi2FreeFMUstate(c, &saved));
    double total = (now_us() - t0 - excluded) * 1e-6, max_change = 0.0, max_held = 0.0, sum = 0.0;
    long over = 0;
    for (long k = 0; k < n; k++) {
        sum += dt[k];
        over += dt[k] > budget;
        if (k % per_second == 0) { if (dt[k] > max_change) max_change = dt[k]; }
        else if (dt[k] > max_held) max_held = dt[k];
    }
    qsort(dt, (size_t)n, sizeof *dt, compare);
    printf("steps %ld median %.3f p99 %.3f p9999 %.3f max %.3f over_budget %ld budget %.3f max_change %.3f max_held %.3f "
           "retimed %.3f retimed_over %ld rt_priority %d total %.3f s mean %.4f\n", n, dt[n / 2], dt[(long)(0.99 * (n - 1))],
           dt[(long)(0.9999 * (n - 1))], dt[n - 1], over, budget, max_change, max_held, retime ? retimed : -1.0,
           retime ? retimed_over : -1L, rt, total, sum / n);
    CHECK(fmi2Terminate(c));
    fmi2FreeInstance(c);
    free(dt);
    return 0;
}
