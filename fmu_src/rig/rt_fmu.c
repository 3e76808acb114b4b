/* FMI 2.0 / FMI 3.0 co-simulation host of the rig runner (rt_fmu.h): reads just enough of
 * modelDescription.xml (the model identifier, the GUID or instantiation token, each variable's
 * value reference, type and causality), loads binaries/<platform>/<modelIdentifier>.so with
 * dlopen(RTLD_NOW | RTLD_LOCAL) and calls the FMI functions through the pointers it resolves. */
#include <dlfcn.h>
#include <errno.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmi3Functions.h"
#include "fmi_md.h"
#include "rt_fmu.h"

#if defined(__aarch64__)
#define PLATFORM2 "aarch64-linux"
#define PLATFORM3 "aarch64-linux"
#else
#define PLATFORM2 "linux64"
#define PLATFORM3 "x86_64-linux"
#endif

#define FMI2_FUNCTIONS(X) X(fmi2Instantiate) X(fmi2SetupExperiment) X(fmi2EnterInitializationMode)   \
    X(fmi2ExitInitializationMode) X(fmi2DoStep) X(fmi2GetReal) X(fmi2SetReal) X(fmi2GetInteger)       \
    X(fmi2SetInteger) X(fmi2GetBoolean) X(fmi2SetBoolean) X(fmi2Terminate) X(fmi2FreeInstance)
#define FMI3_FUNCTIONS(X) X(fmi3InstantiateCoSimulation) X(fmi3EnterInitializationMode)                \
    X(fmi3ExitInitializationMode) X(fmi3DoStep) X(fmi3GetFloat64) X(fmi3SetFloat64) X(fmi3GetInt32)    \
    X(fmi3SetInt32) X(fmi3GetBoolean) X(fmi3SetBoolean) X(fmi3Terminate) X(fmi3FreeInstance)
#define FIELD(name) name##TYPE* name;

struct RtFmu {
    int version;
    char* xml;
    char identifier[256], token[256], resources[4200];
    void* library;
    struct { FMI2_FUNCTIONS(FIELD) } f2;
    struct { FMI3_FUNCTIONS(FIELD) } f3;
    void* instance;
    char message[1024];          /* the FMU's last log message (written by the logger) */
};

static void fmi2_logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status, fmi2String category,
                        fmi2String message, ...)
{
    RtFmu* f = env;
    va_list args;
    (void)instance; (void)status; (void)category;
    if (!f || !message) return;
    va_start(args, message);
    vsnprintf(f->message, sizeof f->message, message, args);
    va_end(args);
}

static void fmi3_logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message)
{
    RtFmu* f = env;
    (void)status; (void)category;
    if (f && message) snprintf(f->message, sizeof f->message, "%s", message);
}

RtFmu* rt_fmu_open(const char* dir, char* err, size_t n)
{
    char path[4096], version[16];
    const char *root, *cs;
    RtFmu* f = calloc(1, sizeof *f);
    if (!f) { snprintf(err, n, "out of memory"); return NULL; }
    snprintf(path, sizeof path, "%s/modelDescription.xml", dir);
    f->xml = fmi_md_read(path);
    if (!f->xml) {
        snprintf(err, n, "cannot read %s: %s (--fmu names the folder of an unzipped FMU)", path, strerror(errno));
        rt_fmu_close(f);
        return NULL;
    }
    root = strstr(f->xml, "<fmiModelDescription");
    cs = strstr(f->xml, "<CoSimulation");
    if (!root || !fmi_md_attribute(root, "fmiVersion", version, sizeof version)) {
        snprintf(err, n, "%s: not an FMU's modelDescription.xml (unzip the .fmu into a folder first)", path);
        rt_fmu_close(f);
        return NULL;
    }
    f->version = version[0] == '3' ? 3 : 2;
    if (!cs || !fmi_md_attribute(cs, "modelIdentifier", f->identifier, sizeof f->identifier)
        || !fmi_md_attribute(root, f->version == 3 ? "instantiationToken" : "guid", f->token, sizeof f->token)) {
        snprintf(err, n, "%s: no co-simulation interface (modelIdentifier, %s)", path,
                 f->version == 3 ? "instantiationToken" : "guid");
        rt_fmu_close(f);
        return NULL;
    }
    snprintf(f->resources, sizeof f->resources, f->version == 3 ? "%s/resources/" : "file://%s/resources", dir);
    snprintf(path, sizeof path, "%s/binaries/%s/%s.so", dir, f->version == 3 ? PLATFORM3 : PLATFORM2, f->identifier);
    f->library = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!f->library) {
        snprintf(err, n, "cannot load %s: %s", path, dlerror());
        rt_fmu_close(f);
        return NULL;
    }
#define LOAD(name, group)                                                                                 \
    if (!(*(void**)&f->group.name = dlsym(f->library, #name))) {                                          \
        snprintf(err, n, "%s: missing symbol %s", path, #name);                                           \
        rt_fmu_close(f);                                                                                  \
        return NULL;                                                                                      \
    }
#define LOAD2(name) LOAD(name, f2)
#define LOAD3(name) LOAD(name, f3)
    if (f->version == 2) { FMI2_FUNCTIONS(LOAD2) } else { FMI3_FUNCTIONS(LOAD3) }
    return f;
}

int rt_fmu_version(const RtFmu* f) { return f->version; }
const char* rt_fmu_identifier(const RtFmu* f) { return f->identifier; }
const char* rt_fmu_message(const RtFmu* f) { return f->message; }

static char causality_of(const char* tag)
{
    char value[32];
    if (!fmi_md_attribute(tag, "causality", value, sizeof value)) return 'l';
    if (strcmp(value, "parameter") == 0) return 'p';
    if (strcmp(value, "input") == 0) return 'i';
    if (strcmp(value, "output") == 0) return 'o';
    return strcmp(value, "local") == 0 ? 'l' : '?';
}

int rt_fmu_lookup(const RtFmu* f, const char* name, RtVar* var)
{
    const char* tag = fmi_md_variable(f->xml, f->version, name, &var->vr, &var->type);
    if (!tag) return 0;
    var->causality = causality_of(tag);
    return 1;
}

int rt_fmu_instantiate(RtFmu* f, const char* instance)
{
    if (f->version == 3) {
        f->instance = f->f3.fmi3InstantiateCoSimulation(instance, f->token, f->resources, fmi3False, fmi3True,
                                                         fmi3False, fmi3False, NULL, 0, f, fmi3_logger, NULL);
    } else {
        static fmi2CallbackFunctions callbacks;
        callbacks.logger = fmi2_logger;
        callbacks.allocateMemory = calloc;
        callbacks.freeMemory = free;
        callbacks.componentEnvironment = f;
        f->instance = f->f2.fmi2Instantiate(instance, fmi2CoSimulation, f->token, f->resources, &callbacks, fmi2False,
                                            fmi2True);
    }
    return f->instance ? 0 : 3;
}

int rt_fmu_enter_initialization(RtFmu* f)
{
    int status;
    if (f->version == 3)
        return (int)f->f3.fmi3EnterInitializationMode(f->instance, fmi3False, 0.0, 0.0, fmi3False, 0.0);
    status = (int)f->f2.fmi2SetupExperiment(f->instance, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    return status ? status : (int)f->f2.fmi2EnterInitializationMode(f->instance);
}

int rt_fmu_exit_initialization(RtFmu* f)
{
    return f->version == 3 ? (int)f->f3.fmi3ExitInitializationMode(f->instance)
                           : (int)f->f2.fmi2ExitInitializationMode(f->instance);
}

int rt_fmu_set(RtFmu* f, const RtVar* v, double value)
{
    if (f->version == 3) {
        fmi3ValueReference vr = v->vr;
        fmi3Float64 real = value;
        fmi3Int32 integer = (fmi3Int32)value;
        fmi3Boolean boolean = value != 0.0;
        return v->type == 'R' ? (int)f->f3.fmi3SetFloat64(f->instance, &vr, 1, &real, 1)
               : v->type == 'I' ? (int)f->f3.fmi3SetInt32(f->instance, &vr, 1, &integer, 1)
                                : (int)f->f3.fmi3SetBoolean(f->instance, &vr, 1, &boolean, 1);
    } else {
        fmi2ValueReference vr = v->vr;
        fmi2Real real = value;
        fmi2Integer integer = (fmi2Integer)value;
        fmi2Boolean boolean = value != 0.0 ? fmi2True : fmi2False;
        return v->type == 'R' ? (int)f->f2.fmi2SetReal(f->instance, &vr, 1, &real)
               : v->type == 'I' ? (int)f->f2.fmi2SetInteger(f->instance, &vr, 1, &integer)
                                : (int)f->f2.fmi2SetBoolean(f->instance, &vr, 1, &boolean);
    }
}

int rt_fmu_get(RtFmu* f, const RtVar* v, double* value)
{
    int status;
    if (f->version == 3) {
        fmi3ValueReference vr = v->vr;
        fmi3Int32 integer = 0;
        fmi3Boolean boolean = fmi3False;
        if (v->type == 'R') return (int)f->f3.fmi3GetFloat64(f->instance, &vr, 1, value, 1);
        status = v->type == 'I' ? (int)f->f3.fmi3GetInt32(f->instance, &vr, 1, &integer, 1)
                                : (int)f->f3.fmi3GetBoolean(f->instance, &vr, 1, &boolean, 1);
        *value = v->type == 'I' ? (double)integer : (double)(boolean != 0);
    } else {
        fmi2ValueReference vr = v->vr;
        fmi2Integer integer = 0;
        if (v->type == 'R') return (int)f->f2.fmi2GetReal(f->instance, &vr, 1, value);
        status = v->type == 'I' ? (int)f->f2.fmi2GetInteger(f->instance, &vr, 1, &integer)
                                : (int)f->f2.fmi2GetBoolean(f->instance, &vr, 1, &integer);
        *value = v->type == 'I' ? (double)integer : (double)(integer != 0);
    }
    return status;
}

int rt_fmu_do_step(RtFmu* f, double t, double h)
{
    if (f->version == 3) {
        fmi3Boolean event, terminate, early;
        fmi3Float64 last;
        return (int)f->f3.fmi3DoStep(f->instance, t, h, fmi3True, &event, &terminate, &early, &last);
    }
    return (int)f->f2.fmi2DoStep(f->instance, t, h, fmi2True);
}

void rt_fmu_close(RtFmu* f)
{
    if (!f) return;
    if (f->instance) {
        if (f->version == 3) {
            f->f3.fmi3Terminate(f->instance);
            f->f3.fmi3FreeInstance(f->instance);
        } else {
            f->f2.fmi2Terminate(f->instance);
            f->f2.fmi2FreeInstance(f->instance);
        }
    }
    if (f->library) dlclose(f->library);
    free(f->xml);
    free(f);
}
