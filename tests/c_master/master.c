/* A minimal FMI 2.0 co-simulation master in C: the non-Python host of the interoperability tests
 * and of the README's recipe for C hosts.
 *
 *   master UNZIPDIR MODEL_IDENTIFIER GUID STEP STOP OUT.csv VR[,VR...] [VR=VALUE ...]
 *
 * Loads UNZIPDIR/binaries/linux64/MODEL_IDENTIFIER.so, sets the Real start values VR=VALUE,
 * initializes, steps from 0 to STOP with communication step STEP and writes time and the listed
 * Real value references to OUT.csv. Exits non-zero on any FMI status other than fmi2OK.
 * pythonfmu FMUs need libpython in the process: run with LD_PRELOAD=/path/to/libpython3.X.so.
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    (void)env;
    va_list args;
    va_start(args, message);
    fprintf(stderr, "[%s] %s (status %d): ", instance, category, (int)status);
    vfprintf(stderr, message, args);
    fputc('\n', stderr);
    va_end(args);
}

#define LOAD(name)                                                            \
    name##TYPE* name = (name##TYPE*)dlsym(lib, #name);                        \
    if (!name) { fprintf(stderr, "missing symbol %s\n", #name); return 2; }

#define CHECK(call)                                                           \
    do {                                                                      \
        fmi2Status s_ = (call);                                               \
        if (s_ != fmi2OK) { fprintf(stderr, "%s returned %d\n", #call, (int)s_); return 3; } \
    } while (0)

int main(int argc, char** argv)
{
    if (argc < 8) {
        fprintf(stderr, "usage: %s UNZIPDIR MODEL_IDENTIFIER GUID STEP STOP OUT.csv VR[,VR...] [VR=VALUE ...]\n", argv[0]);
        return 1;
    }
    const char* dir = argv[1];
    const double step = atof(argv[4]), stop = atof(argv[5]);
    char path[4096], resources[4096];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, argv[2]);
    snprintf(resources, sizeof resources, "file://%s/resources", dir);

    void* lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 2; }
    LOAD(fmi2Instantiate) LOAD(fmi2SetupExperiment) LOAD(fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationMode) LOAD(fmi2DoStep) LOAD(fmi2GetReal) LOAD(fmi2SetReal)
    LOAD(fmi2Terminate) LOAD(fmi2FreeInstance)

    fmi2ValueReference outputs[64];
    size_t n_out = 0;
    for (char* tok = strtok(argv[7], ","); tok && n_out < 64; tok = strtok(NULL, ","))
        outputs[n_out++] = (fmi2ValueReference)strtoul(tok, NULL, 10);

    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("car", fmi2CoSimulation, argv[3], resources, &callbacks,
                                      fmi2False, fmi2True);
    if (!c) { fprintf(stderr, "fmi2Instantiate failed\n"); return 3; }
    CHECK(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2True, stop));
    for (int i = 8; i < argc; i++) {
        fmi2ValueReference vr = (fmi2ValueReference)strtoul(argv[i], NULL, 10);
        const char* eq = strchr(argv[i], '=');
        if (!eq) { fprintf(stderr, "bad start value %s\n", argv[i]); return 1; }
        fmi2Real value = atof(eq + 1);
        CHECK(fmi2SetReal(c, &vr, 1, &value));
    }
    CHECK(fmi2EnterInitializationMode(c));
    CHECK(fmi2ExitInitializationMode(c));

    FILE* out = fopen(argv[6], "w");
    if (!out) { perror("fopen"); return 4; }
    fmi2Real values[64];
    long n_steps = (long)(stop / step + 0.5);
    for (long k = 0; k <= n_steps; k++) {
        double t = k * step;
        CHECK(fmi2GetReal(c, outputs, n_out, values));
        fprintf(out, "%.17g", t);
        for (size_t i = 0; i < n_out; i++) fprintf(out, ",%.17g", values[i]);
        fputc('\n', out);
        if (k < n_steps) CHECK(fmi2DoStep(c, t, step, fmi2True));
    }
    fclose(out);
    CHECK(fmi2Terminate(c));
    fmi2FreeInstance(c);
    return 0;
}
