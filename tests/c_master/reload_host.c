/* A C host that loads, unloads and reloads the FMU, then loads a second copy of it (another unzip
 * directory) on a new thread, in one process with no Python of its own:
 *
 *   reload_host DIR_A DIR_B MODEL_IDENTIFIER GUID VR
 *
 * Each of the three runs ("A", "A again", "B on a thread") instantiates, steps 10 s at 10 ms from
 * the start values, prints the Real VR at the end, frees the instance and dlclose()s the binary.
 * Exits non-zero on any failure.
 */
#include <dlfcn.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

#include "fmi2Functions.h"

static const char *identifier, *guid;
static fmi2ValueReference vr;

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    (void)env; (void)instance; (void)status; (void)category;
    va_list args;
    va_start(args, message);
    vfprintf(stderr, message, args);
    fputc('\n', stderr);
    va_end(args);
}

#define SYMBOL(name) name##TYPE* name = (name##TYPE*)dlsym(lib, #name); if (!name) exit(2);

static double run(const char* dir)
{
    char path[4096], resources[4096];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, identifier);
    snprintf(resources, sizeof resources, "file://%s/resources", dir);
    void* lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "dlopen: %s\n", dlerror()); exit(2); }
    SYMBOL(fmi2Instantiate) SYMBOL(fmi2SetupExperiment) SYMBOL(fmi2EnterInitializationMode)
    SYMBOL(fmi2ExitInitializationMode) SYMBOL(fmi2DoStep) SYMBOL(fmi2GetReal) SYMBOL(fmi2FreeInstance)
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("car", fmi2CoSimulation, guid, resources, &callbacks, fmi2False, fmi2False);
    if (!c) { fprintf(stderr, "fmi2Instantiate failed\n"); exit(3); }
    if (fmi2SetupExperiment(c, fmi2False, 0, 0, fmi2False, 0) != fmi2OK || fmi2EnterInitializationMode(c) != fmi2OK
        || fmi2ExitInitializationMode(c) != fmi2OK) exit(3);
    for (int k = 0; k < 1000; k++)
        if (fmi2DoStep(c, k * 0.01, 0.01, fmi2True) != fmi2OK) exit(3);
    double value;
    if (fmi2GetReal(c, &vr, 1, &value) != fmi2OK) exit(3);
    fmi2FreeInstance(c);
    dlclose(lib);
    return value;
}

static double second;
static void* run_second(void* dir) { second = run(dir); return NULL; }

int main(int argc, char** argv)
{
    if (argc != 6) {
        fprintf(stderr, "usage: %s DIR_A DIR_B MODEL_IDENTIFIER GUID VR\n", argv[0]);
        return 1;
    }
    identifier = argv[3];
    guid = argv[4];
    vr = (fmi2ValueReference)strtoul(argv[5], NULL, 10);
    printf("A %.17g\n", run(argv[1]));
    printf("A again %.17g\n", run(argv[1]));
    pthread_t thread;
    if (pthread_create(&thread, NULL, run_second, argv[2]) != 0) return 4;
    pthread_join(thread, NULL);
    printf("B on a thread %.17g\n", second);
    return 0;
}
