/* Vehicle4WD's FMU binary on Linux (binaries/linux64/<modelIdentifier>.so): a loader in front of
 * pythonfmu's wrapper, so that the FMU works in any FMI host, C hosts included, with no
 * LD_PRELOAD and no PYTHONHOME.
 *
 * pythonfmu's wrapper (moved to binaries/linux64/pythonfmu/<modelIdentifier>.so by the build)
 * needs libpython's symbols but does not link libpython, and it starts the interpreter with a
 * plain Py_Initialize(), which takes its standard library from the first python3 on PATH. On the
 * first fmi2Instantiate this loader therefore
 *   1. uses the interpreter already running in the process if there is one (fmpy, any Python
 *      host: Py_IsInitialized() through the global symbol scope), else
 *   2. finds a Python of the version that built the FMU (resources/python.cfg, written at build
 *      time), in this order: $VEHICLE4WD_PYTHON (a python executable, an installation prefix or a
 *      libpython file; if set, only it is tried), the Python that built the FMU, python3.X on PATH;
 *      dlopen()s its libpython RTLD_NOW | RTLD_GLOBAL (so extension modules such as _ctypes and
 *      math find its symbols) and initialises it itself: Py_SetProgramName(<that python>) so that
 *      the standard library (and a virtual environment's site-packages) match, or
 *      Py_SetPythonHome(<prefix>) when only a libpython was given; PYTHON* environment variables
 *      ignored (like python -E); Py_InitializeEx(0): the host keeps its signal handlers (Ctrl-C
 *      still stops a C host);
 *   3. dlopen()s pythonfmu's wrapper, which then finds Python initialised and uses it, and
 *      forwards every FMI 2.0 function to it.
 * If no usable Python is found, fmi2Instantiate logs what it looked for and how to point the FMU
 * elsewhere through the host's logger and returns NULL. In front of the wrapper the loader also
 * answers the calls the wrapper would mishandle (NULL arguments, GUID, interface type, the resource
 * location, statuses, logging and its memory, FMU state handles, serialized states): see "the FMI
 * 2.0 interface" below.
 *
 * Per-call cost: pythonfmu's wrapper wraps every FMI call in PyGILState_Ensure/Release. On a
 * thread without a Python thread state that creates and destroys one per call (~10 us, most of it
 * mmap/munmap of the frame stack). When this loader initialised Python, it gives every host
 * thread that calls the FMU one thread state that lives as long as the thread (the thread that
 * initialised Python keeps the main one), so the wrapper's Ensure/Release only take and drop the
 * GIL. A thread's state is deleted when the thread exits. In a Python host the interpreter is the
 * host's and nothing is changed. The interpreter is never finalised (extension modules cannot be
 * reliably re-initialised). When the host unloads the FMU, the loader unloads the wrapper and
 * drops its thread-exit hook (the thread states then live on, and a reloaded FMU finds Python
 * running and uses it as a Python host's).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <limits.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>
#include <wchar.h>

#include "fmi2Functions.h"
#include "v4_fmi_common.h"   /* fmu_src/native: log categories, CRC-32 (shared with the native FMU) */

#define OVERRIDE_VARIABLE "VEHICLE4WD_PYTHON"
#define REPORT_SIZE 8192

/* ---- the Python C API this loader uses, resolved with dlsym (no Python headers needed) ---- */
typedef void* PyThreadStatePtr;
static struct {
    int (*IsInitialized)(void);
    void (*InitializeEx)(int);
    const char* (*GetVersion)(void);
    void (*SetProgramName)(const wchar_t*);
    void (*SetPythonHome)(const wchar_t*);
    wchar_t* (*DecodeLocale)(const char*, size_t*);
    int (*GILStateEnsure)(void);
    PyThreadStatePtr (*GILStateThisThread)(void);
    PyThreadStatePtr (*SaveThread)(void);
    void (*RestoreThread)(PyThreadStatePtr);
    void (*ThreadStateClear)(PyThreadStatePtr);
    void (*ThreadStateDeleteCurrent)(void);
} py;

/* ---- pythonfmu's wrapper: every FMI 2.0 function it exports ---- */
#define FMI2_FUNCTIONS(X)                                                                         \
    X(fmi2SetDebugLogging) X(fmi2Instantiate) X(fmi2FreeInstance) X(fmi2SetupExperiment)           \
    X(fmi2EnterInitializationMode) X(fmi2ExitInitializationMode) X(fmi2Terminate) X(fmi2Reset)    \
    X(fmi2GetReal) X(fmi2GetInteger) X(fmi2GetBoolean) X(fmi2GetString) X(fmi2SetReal)            \
    X(fmi2SetInteger) X(fmi2SetBoolean) X(fmi2SetString) X(fmi2GetFMUstate) X(fmi2SetFMUstate)    \
    X(fmi2FreeFMUstate) X(fmi2SerializedFMUstateSize) X(fmi2SerializeFMUstate)                    \
    X(fmi2DeSerializeFMUstate) X(fmi2GetDirectionalDerivative) X(fmi2SetRealInputDerivatives)     \
    X(fmi2GetRealOutputDerivatives) X(fmi2DoStep) X(fmi2CancelStep) X(fmi2GetStatus)              \
    X(fmi2GetRealStatus) X(fmi2GetIntegerStatus) X(fmi2GetBooleanStatus) X(fmi2GetStringStatus)
#define FIELD(name) name##TYPE* name;
static struct { FMI2_FUNCTIONS(FIELD) } wrapper;

static pthread_mutex_t setup_lock = PTHREAD_MUTEX_INITIALIZER;
static int ready;                 /* wrapper loaded, Python usable */
static int adapter_channel;       /* python.cfg: the adapter answers the loader channel */
static int owns_python;           /* this loader initialised the interpreter */
static pthread_key_t thread_key;  /* destructor deletes a host thread's Python thread state */
static int key_created;
static void* wrapper_handle;
static __thread int thread_attached;

/* ---- small helpers ---- */

static void append(char* report, const char* format, ...)
{
    size_t used = strlen(report);
    if (used + 1 >= REPORT_SIZE) return;
    va_list args;
    va_start(args, format);
    vsnprintf(report + used, REPORT_SIZE - used, format, args);
    va_end(args);
}

static int is_file(const char* path)
{
    struct stat st;
    return stat(path, &st) == 0 && S_ISREG(st.st_mode);
}

static int is_dir(const char* path)
{
    struct stat st;
    return stat(path, &st) == 0 && S_ISDIR(st.st_mode);
}

/* dirname in place; returns path */
static char* parent(char* path)
{
    char* slash = strrchr(path, '/');
    if (slash == path) slash[1] = '\0';
    else if (slash) *slash = '\0';
    return path;
}

/* this library's own path */
static int self_path(char* out, size_t size)
{
    Dl_info info;
    if (!dladdr((void*)&fmi2GetVersion, &info) || !info.dli_fname) return 0;
    snprintf(out, size, "%s", info.dli_fname);
    return 1;
}

/* file URI (file:///a/b, file:/a/b, file://localhost/a/b, %-escapes) -> path */
static int uri_to_path(const char* uri, char* out, size_t size)
{
    if (!uri || strncmp(uri, "file:", 5) != 0) return 0;
    const char* p = uri + 5;
    if (strncmp(p, "//", 2) == 0) {
        p += 2;
        if (strncmp(p, "localhost/", 10) == 0) p += 9;
        else if (*p != '/') return 0;          /* another host */
    }
    size_t n = 0;
    for (; *p && n + 1 < size; p++) {
        unsigned int c;
        if (*p == '%' && sscanf(p + 1, "%2x", &c) == 1) { out[n++] = (char)c; p += 2; }
        else out[n++] = *p;
    }
    out[n] = '\0';
    while (n > 1 && out[n - 1] == '/') out[--n] = '\0';
    return *out == '/';
}

/* ---- resources/python.cfg: "key = value" lines written by the build ---- */
typedef struct {
    char version[32];          /* "3.11" */
    char soname[128];          /* "libpython3.11.so.1.0" */
    char library[PATH_MAX];    /* the libpython that built the FMU */
    char executable[PATH_MAX]; /* the python that built the FMU */
    int channel;               /* the adapter speaks the loader channel (fmu_src/vehicle4wd_fmi_access) */
} Config;

static int read_config(const char* path, Config* cfg, char* report)
{
    FILE* f = fopen(path, "r");
    if (!f) { append(report, "cannot read %s: this FMU's Python configuration is missing\n", path); return 0; }
    memset(cfg, 0, sizeof *cfg);
    char line[PATH_MAX + 64];
    while (fgets(line, sizeof line, f)) {
        char* eq = strchr(line, '=');
        if (line[0] == '#' || !eq) continue;
        char* key = line, *value = eq + 1, *end;
        *eq = '\0';
        for (end = eq - 1; end >= key && (*end == ' ' || *end == '\t'); end--) *end = '\0';
        value += strspn(value, " \t");
        value[strcspn(value, "\r\n")] = '\0';
        if (!strcmp(key, "version")) snprintf(cfg->version, sizeof cfg->version, "%s", value);
        else if (!strcmp(key, "soname")) snprintf(cfg->soname, sizeof cfg->soname, "%s", value);
        else if (!strcmp(key, "library")) snprintf(cfg->library, sizeof cfg->library, "%s", value);
        else if (!strcmp(key, "executable")) snprintf(cfg->executable, sizeof cfg->executable, "%s", value);
        else if (!strcmp(key, "channel")) cfg->channel = strcmp(value, "1") == 0;
    }
    fclose(f);
    if (!cfg->version[0] || !cfg->soname[0]) {
        append(report, "%s has no version or soname\n", path);
        return 0;
    }
    return 1;
}

/* ---- finding a Python installation ---- */

/* `prefix` has the standard library of Python `version` */
static int has_stdlib(const char* prefix, const char* version)
{
    char path[PATH_MAX];
    snprintf(path, sizeof path, "%s/lib/python%s/os.py", prefix, version);
    return is_file(path);
}

/* the installation prefix an executable's interpreter will use (a venv: its base's), or 0 */
static int executable_prefix(const char* exe, const char* version, char* prefix)
{
    char real[PATH_MAX], cfg[PATH_MAX], line[PATH_MAX + 16];
    if (realpath(exe, real) && has_stdlib(parent(parent(real)), version)) {
        snprintf(prefix, PATH_MAX, "%s", real);
        return 1;
    }
    /* a virtual environment with copied executables: pyvenv.cfg beside it or one level up */
    snprintf(real, sizeof real, "%s", exe);
    for (int up = 0; up < 2; up++) {
        parent(real);
        snprintf(cfg, sizeof cfg, "%s/pyvenv.cfg", real);
        FILE* f = fopen(cfg, "r");
        if (!f) continue;
        int found = 0;
        while (!found && fgets(line, sizeof line, f)) {
            char* value = strchr(line, '=');
            if (strncmp(line, "home", 4) != 0 || !value) continue;
            value += 1 + strspn(value + 1, " \t");
            value[strcspn(value, "\r\n")] = '\0';
            snprintf(prefix, PATH_MAX, "%s", value);
            found = has_stdlib(parent(prefix), version);
        }
        fclose(f);
        if (found) return 1;
    }
    return 0;
}

/* the nearest ancestor of libpython's directory that holds the standard library, or 0 */
static int library_prefix(const char* lib, const char* version, char* prefix)
{
    if (!realpath(lib, prefix)) return 0;
    for (parent(prefix); strcmp(prefix, "/") != 0; parent(prefix))
        if (has_stdlib(prefix, version)) return 1;
    return 0;
}

static void* resolve(void* lib, const char* name, char* report, int* missing)
{
    void* f = dlsym(lib, name);
    if (!f) { append(report, "    libpython lacks %s\n", name); *missing = 1; }
    return f;
}

static int bind_python(void* lib, char* report)
{
    int missing = 0;
#define BIND(field, name) *(void**)&py.field = resolve(lib, name, report, &missing);
    BIND(IsInitialized, "Py_IsInitialized") BIND(InitializeEx, "Py_InitializeEx")
    BIND(GetVersion, "Py_GetVersion") BIND(SetProgramName, "Py_SetProgramName")
    BIND(SetPythonHome, "Py_SetPythonHome") BIND(DecodeLocale, "Py_DecodeLocale")
    BIND(GILStateEnsure, "PyGILState_Ensure")
    BIND(GILStateThisThread, "PyGILState_GetThisThreadState")
    BIND(SaveThread, "PyEval_SaveThread") BIND(RestoreThread, "PyEval_RestoreThread")
    BIND(ThreadStateClear, "PyThreadState_Clear") BIND(ThreadStateDeleteCurrent, "PyThreadState_DeleteCurrent")
#undef BIND
    return !missing;
}

/* version string of a bound libpython starts with "3.11" followed by a non-digit */
static int version_matches(const char* version)
{
    const char* v = py.GetVersion();
    size_t n = strlen(version);
    return strncmp(v, version, n) == 0 && (v[n] < '0' || v[n] > '9');
}

/* Try one installation: `library` (a path or the bare soname: the dynamic linker's search) with
 * `executable` (may be empty: then `home` is the prefix). Loads and initialises it on success. */
static int try_python(const Config* cfg, const char* library, const char* executable, const char* home,
                      char* report)
{
    void* lib = dlopen(library, RTLD_NOW | RTLD_GLOBAL);
    if (!lib) { append(report, "    cannot load %s: %s\n", library, dlerror()); return 0; }
    if (!bind_python(lib, report)) { dlclose(lib); return 0; }
    if (!version_matches(cfg->version)) {
        append(report, "    %s is Python %.20s, not %s\n", library, py.GetVersion(), cfg->version);
        dlclose(lib);
        return 0;
    }
    if (py.IsInitialized()) return 1;   /* already running in this process (loaded by the host) */
    wchar_t* name = py.DecodeLocale(executable[0] ? executable : home, NULL);
    if (!name) { append(report, "    cannot decode %s\n", executable[0] ? executable : home); return 0; }
    if (executable[0]) py.SetProgramName(name);     /* kept: Python uses it while running */
    else py.SetPythonHome(name);
    /* like python -E: a PYTHONHOME or PYTHONPATH meant for another Python (a user's shell) would
     * make Py_InitializeEx abort the host; the FMU needs neither */
    int* ignore_environment = dlsym(lib, "Py_IgnoreEnvironmentFlag");
    if (ignore_environment) *ignore_environment = 1;
    py.InitializeEx(0);
    py.SaveThread();       /* this thread keeps the main thread state, without the GIL */
    owns_python = 1;
    thread_attached = 1;
    return 1;
}

/* a python executable with `library`, or if that is empty or missing <prefix>/lib/<soname>, or
 * else the dynamic linker's <soname> (e.g. Debian's /usr/lib/<triplet>/libpython3.X.so.1.0) */
static int try_executable(const Config* cfg, const char* exe, const char* library_hint, char* report)
{
    char prefix[PATH_MAX], library[PATH_MAX];
    if (!is_file(exe) || access(exe, X_OK) != 0) { append(report, "    %s: no such executable\n", exe); return 0; }
    if (!executable_prefix(exe, cfg->version, prefix)) {
        append(report, "    %s: no Python %s standard library (lib/python%s/os.py) found for it\n", exe,
               cfg->version, cfg->version);
        return 0;
    }
    if (library_hint[0] && is_file(library_hint)) snprintf(library, sizeof library, "%s", library_hint);
    else snprintf(library, sizeof library, "%s/lib/%s", prefix, cfg->soname);
    return try_python(cfg, is_file(library) ? library : cfg->soname, exe, prefix, report);
}

static int try_override(const Config* cfg, const char* value, char* report)
{
    char path[PATH_MAX], prefix[PATH_MAX];
    const char* base = strrchr(value, '/') ? strrchr(value, '/') + 1 : value;
    if (is_dir(value)) {                                   /* an installation prefix */
        snprintf(path, sizeof path, "%s/bin/python%s", value, cfg->version);
        if (!is_file(path)) snprintf(path, sizeof path, "%s/bin/python3", value);
        return try_executable(cfg, path, "", report);
    }
    if (strncmp(base, "libpython", 9) == 0) {              /* a libpython */
        if (!is_file(value)) { append(report, "    %s: no such file\n", value); return 0; }
        if (!library_prefix(value, cfg->version, prefix)) {
            append(report, "    %s: no Python %s standard library found above it\n", value, cfg->version);
            return 0;
        }
        return try_python(cfg, value, "", prefix, report);
    }
    return try_executable(cfg, value, "", report);        /* a python executable */
}

static int find_python(const Config* cfg, char* report)
{
    const char* override = getenv(OVERRIDE_VARIABLE);
    if (override && *override) {
        append(report, "  %s=%s:\n", OVERRIDE_VARIABLE, override);
        return try_override(cfg, override, report);
    }
    append(report, "  %s: not set\n", OVERRIDE_VARIABLE);
    if (cfg->executable[0]) {
        append(report, "  the Python that built this FMU, %s:\n", cfg->executable);
        if (try_executable(cfg, cfg->executable, cfg->library, report)) return 1;
    }
    const char* env_path = getenv("PATH");
    append(report, "  python%s on PATH (%s):\n", cfg->version, env_path ? env_path : "not set");
    if (env_path) {
        char* dirs = strdup(env_path), *save = NULL;
        for (char* dir = strtok_r(dirs, ":", &save); dir; dir = strtok_r(NULL, ":", &save)) {
            char exe[PATH_MAX];
            snprintf(exe, sizeof exe, "%s/python%s", *dir ? dir : ".", cfg->version);
            if (is_file(exe) && try_executable(cfg, exe, "", report)) { free(dirs); return 1; }
        }
        free(dirs);
    }
    append(report, "    none usable\n");
    return 0;
}

/* ---- one Python thread state per host thread ---- */

/* thread exit: delete the state of attach_thread. Not with PyGILState_Release: glibc has already
 * cleared Python's own thread-specific pointer to it when this destructor runs. */
static void detach_thread(void* state)
{
    py.RestoreThread(state);
    py.ThreadStateClear(state);
    py.ThreadStateDeleteCurrent();      /* and releases the GIL */
}

static inline void attach_thread(void)
{
    if (!owns_python || thread_attached) return;
    thread_attached = 1;
    if (py.GILStateThisThread()) return;
    py.GILStateEnsure();
    pthread_setspecific(thread_key, py.SaveThread());
}

/* ---- set-up on the first fmi2Instantiate ---- */

static int setup(const char* resource_uri, char* report)
{
    char self[PATH_MAX], resources[PATH_MAX], path[PATH_MAX + 64];
    Config cfg;
    if (!self_path(self, sizeof self)) { append(report, "cannot locate the FMU binary (dladdr)\n"); return 0; }
    if (uri_to_path(resource_uri, resources, sizeof resources)) {
        snprintf(path, sizeof path, "%s/python.cfg", resources);
    } else {                              /* beside this binary: <fmu>/binaries/linux64/x.so */
        snprintf(resources, sizeof resources, "%s", self);
        snprintf(path, sizeof path, "%s/resources/python.cfg", parent(parent(parent(resources))));
    }
    if (!read_config(path, &cfg, report)) return 0;
    adapter_channel = cfg.channel;

    void* running = dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    if (running && ((int (*)(void))running)()) {
        owns_python = 0;                  /* a Python host: use its interpreter as it is */
    } else {
        append(report, "This FMU needs Python %s (%s and its standard library) to run its model. Looked at:\n",
               cfg.version, cfg.soname);
        if (!find_python(&cfg, report)) {
            append(report, "Set %s to a Python %s executable, its installation prefix or its %s "
                   "(e.g. %s=/usr/bin/python%s); the FMU's own Python packages are inside it.",
                   OVERRIDE_VARIABLE, cfg.version, cfg.soname, OVERRIDE_VARIABLE, cfg.version);
            return 0;
        }
        if (owns_python) key_created = pthread_key_create(&thread_key, detach_thread) == 0;
    }
    report[0] = '\0';

    snprintf(resources, sizeof resources, "%s", self);
    snprintf(path, sizeof path, "%s/pythonfmu/%s", parent(resources), strrchr(self, '/') + 1);
    void* lib = wrapper_handle = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { append(report, "cannot load pythonfmu's wrapper: %s\n", dlerror()); return 0; }
    int missing = 0;
#define LOAD(name) if (!(*(void**)&wrapper.name = dlsym(lib, #name))) { append(report, "%s lacks %s\n", path, #name); missing = 1; }
    FMI2_FUNCTIONS(LOAD)
#undef LOAD
    return !missing;
}

/* the host unloads the FMU (or the process exits) */
__attribute__((destructor)) static void unload(void)
{
    if (key_created) pthread_key_delete(thread_key);   /* no thread-exit hook into unmapped code */
    if (wrapper_handle) dlclose(wrapper_handle);
}


/* ---- this FMU's GUID, from its modelDescription.xml (<fmu>/binaries/linux64/x.so -> <fmu>) ---- */
static char fmu_guid[256];
/* what a serialized state of this FMU carries after its envelope's header: "<modelIdentifier> FMI 2.0
 * <GUID>" (set with the GUID) */
static char state_identity[PATH_MAX + 300];

/* the value of the guid line of an open python.cfg into out (unchanged if it has none) */
static void read_cfg_guid(FILE* f, char* out, size_t size)
{
    char line[512];
    while (fgets(line, sizeof line, f)) {
        char* value = strchr(line, '=');
        if (strncmp(line, "guid", 4) != 0 || !value) continue;
        value += 1 + strspn(value + 1, " \t");
        value[strcspn(value, "\r\n")] = '\0';
        snprintf(out, size, "%s", value);
    }
}

/* the guid line of resources/python.cfg, copied from modelDescription.xml by the build (for hosts
 * that extract only binaries/ and resources/, as fmpy.simulate_fmu does) */
static int configured_guid(const char* resource_uri, char* report)
{
    char resources[PATH_MAX], path[PATH_MAX + 32];
    if (uri_to_path(resource_uri, resources, sizeof resources)) snprintf(path, sizeof path, "%s/python.cfg", resources);
    else {
        append(report, "this FMU's modelDescription.xml is not beside its binaries and its fmuResourceLocation (%s) "
               "is not a local file URI (to resources/python.cfg, which records the GUID too): the GUID is unknown",
               resource_uri ? resource_uri : "NULL");
        return 0;
    }
    FILE* f = fopen(path, "r");
    if (!f) { append(report, "cannot read %s or this FMU's modelDescription.xml: its GUID is unknown\n", path); return 0; }
    read_cfg_guid(f, fmu_guid, sizeof fmu_guid);
    fclose(f);
    if (!fmu_guid[0]) append(report, "%s has no guid and this FMU's modelDescription.xml is missing\n", path);
    return fmu_guid[0] != '\0';
}

static int find_guid(const char* resource_uri, char* report);

static int read_guid(const char* resource_uri, char* report)
{
    char self[PATH_MAX];
    if (fmu_guid[0]) return 1;
    if (!find_guid(resource_uri, report)) return 0;
    if (!self_path(self, sizeof self)) { append(report, "cannot locate the FMU binary (dladdr)\n"); return 0; }
    char* base = strrchr(self, '/') ? strrchr(self, '/') + 1 : self;
    base[strcspn(base, ".")] = '\0';
    snprintf(state_identity, sizeof state_identity, "%s FMI 2.0 %s", base, fmu_guid);
    return 1;
}

static int find_guid(const char* resource_uri, char* report)
{
    char self[PATH_MAX], path[PATH_MAX + 32];
    if (!self_path(self, sizeof self)) { append(report, "cannot locate the FMU binary (dladdr)\n"); return 0; }
    snprintf(path, sizeof path, "%s/modelDescription.xml", parent(parent(parent(self))));
    FILE* f = fopen(path, "r");
    if (!f) return configured_guid(resource_uri, report);
    char text[8192];
    size_t n = fread(text, 1, sizeof text - 1, f);
    fclose(f);
    text[n] = '\0';
    /* the guid attribute of <fmiModelDescription ...> (the first element of the file) */
    char* start = strstr(text, "<fmiModelDescription");
    char* end = start ? strchr(start, '>') : NULL;
    char* attr = start;
    while (attr && (attr = strstr(attr, "guid")) && (!end || attr < end)) {
        char* p = attr + 4;
        attr = p;
        if (!(attr[-5] == ' ' || attr[-5] == '\t' || attr[-5] == '\n' || attr[-5] == '\r')) continue;
        p += strspn(p, " \t\r\n");
        if (*p != '=') continue;
        p += 1 + strspn(p + 1, " \t\r\n");
        char quote = *p;
        char* close = (quote == '"' || quote == '\'') ? strchr(p + 1, quote) : NULL;
        if (!close || (size_t)(close - p - 1) >= sizeof fmu_guid) break;
        memcpy(fmu_guid, p + 1, (size_t)(close - p - 1));
        fmu_guid[close - p - 1] = '\0';
        return 1;
    }
    append(report, "%s has no guid attribute\n", path);
    return 0;
}

/* ---- the resource location of fmi2Instantiate --------------------------------------------------
 * pythonfmu's wrapper takes the slave's code from fmuResourceLocation and crashes on one it cannot
 * use, so the loader checks it first: a local file URI (file:///path, file:/path,
 * file://localhost/path) of a folder that holds this FMU's resources: a python.cfg with this FMU's
 * GUID (so another FMU's resources are refused) and the slave script that slavemodule.txt names.
 * Anything else: fmi2Instantiate returns NULL with a message naming the location. */
static int usable_resources(const char* uri, char* report)
{
    char folder[PATH_MAX], path[PATH_MAX + 64], guid[256] = "", module[256] = "";
    if (!uri_to_path(uri, folder, sizeof folder)) {
        snprintf(report, REPORT_SIZE, "fmi2Instantiate: fmuResourceLocation \"%.300s\" is not a local file URI "
                 "(file:///path, file:/path or file://localhost/path): this FMU runs its model from its resources", uri);
        return 0;
    }
    if (!is_dir(folder)) {
        snprintf(report, REPORT_SIZE, "fmi2Instantiate: fmuResourceLocation \"%.300s\" is not a folder", uri);
        return 0;
    }
    snprintf(path, sizeof path, "%s/python.cfg", folder);
    FILE* f = fopen(path, "r");
    if (!f) {
        snprintf(report, REPORT_SIZE, "fmi2Instantiate: cannot read %.300s: this FMU's Python configuration is "
                 "missing (fmuResourceLocation \"%.300s\" is not the resources of this FMU)", path, uri);
        return 0;
    }
    read_cfg_guid(f, guid, sizeof guid);
    fclose(f);
    if (!guid[0]) {
        snprintf(report, REPORT_SIZE, "fmi2Instantiate: fmuResourceLocation \"%.300s\" holds no python.cfg with a "
                 "GUID: not the resources of this FMU", uri);
        return 0;
    }
    if (strcmp(guid, fmu_guid) != 0) {
        snprintf(report, REPORT_SIZE, "fmi2Instantiate: fmuResourceLocation \"%.300s\" holds the resources of another "
                 "FMU (GUID %.100s, this FMU's is %.100s)", uri, guid, fmu_guid);
        return 0;
    }
    snprintf(path, sizeof path, "%s/slavemodule.txt", folder);
    if ((f = fopen(path, "r")) != NULL) {
        if (fgets(module, sizeof module, f)) module[strcspn(module, "\r\n")] = '\0';
        fclose(f);
    }
    snprintf(path, sizeof path, "%s/%s.py", folder, module);
    if (!module[0] || strchr(module, '/') || !is_file(path)) {
        snprintf(report, REPORT_SIZE, "fmi2Instantiate: fmuResourceLocation \"%.300s\" has no slave script "
                 "(slavemodule.txt and the script it names): not the resources of this FMU", uri);
        return 0;
    }
    return 1;
}

/* ---- the FMI 2.0 interface ----------------------------------------------------------------------
 * Every instance of this loader wraps one instance of pythonfmu's wrapper. In front of it, it
 *  - refuses what would crash it: NULL arguments (fmi2Error and a message, like the native FMU;
 *    a NULL state to free is ignored, as FMI allows), a NULL instanceName, fmuResourceLocation or
 *    GUID, a GUID other than the one of this FMU's modelDescription.xml, an interface type other
 *    than co-simulation (NULL and a message, as the native FMU);
 *  - relays every message of the adapter to the host's logger as text (passed as the printf
 *    format only when it has no '%'), whole (no length limit), with the FMI category of its
 *    status. The wrapper always logs; this
 *    loader forwards messages of status fmi2Warning and worse whatever the logging flag, the
 *    others only with logging on (fmi2Instantiate's loggingOn, fmi2SetDebugLogging), as the
 *    native FMU does;
 *  - returns fmi2Error from a call the adapter refused (pythonfmu returns fmi2OK whatever the
 *    adapter does): the adapter logs such a refusal with the category REFUSED_CATEGORY, which this
 *    loader turns back into logStatusError;
 *  - answers the status functions (fmi2GetStatus ... fmi2GetStringStatus, fmi2CancelStep) and the
 *    derivative functions as the native FMU does, from the adapter's mode, time and last step
 *    result (the adapter tells them through the loader channel below);
 *  - wraps serialized FMU states in an envelope: magic, format version, payload size and CRC-32
 *    (zlib's) of the adapter's bytes; fmi2DeSerializeFMUstate refuses a state whose envelope does
 *    not check (corrupted, truncated, extended, another format) with a message.
 * The loader channel (only for an FMU whose resources/python.cfg says "channel = 1", written by
 * build_fmu.py for this project's adapters; for any other pythonfmu slave the status and derivative
 * functions go to pythonfmu's wrapper and a refusal of the loader is only logged): pythonfmu hands
 * the adapter nothing but value references and values, so the loader talks to the adapter through
 * fmi2SetString on the value reference CHANNEL_VR (no variable of the FMU has it): first, inside
 * fmi2Instantiate (and after fmi2Reset, which makes a
 * fresh adapter), a random key; then "<key> status" (the adapter answers with a message of
 * category STATUS_CATEGORY: "<mode> <time as float.hex> <last step discarded>", which the loader
 * keeps and does not forward) and "<key> refuse <message>" (the adapter refuses a call with that
 * message: logged and reported by the next fmi2DoStep, as every refused call). A host that does
 * not know the key gets the answer to an unknown value reference. */
#define CHANNEL_VR 0xFFFFFFFEu
#define REFUSED_CATEGORY "vehicle4wd:refused"
#define STATUS_CATEGORY "vehicle4wd:status"
#define OUTBOX_CATEGORY "vehicle4wd:outbox"
#define ENVELOPE_MAGIC 0x53503456u      /* "V4PS" */
#define ENVELOPE_VERSION 2u      /* 2: the FMU's identity after the header */
#define ENVELOPE_SIZE 24

typedef enum { MODE_INSTANTIATED, MODE_INITIALIZATION, MODE_STEP, MODE_TERMINATED } Mode;
static const char* const MODE_NAMES[] = {"instantiated", "initialization mode", "step mode", "terminated"};

typedef struct {
    fmi2Component inner;                /* pythonfmu's instance */
    fmi2CallbackFunctions host;         /* the host's callbacks */
    fmi2CallbackFunctions relay;        /* given to the wrapper: our logger, this instance */
    char* name;
    int logging_on;
    int refused;                        /* the adapter refused the current call */
    char key[40];                       /* of the loader channel */
    char status[160];                   /* the adapter's last status answer */
    int outbox;                         /* the adapter has messages in its outbox */
} Instance;

static void host_log(Instance* c, fmi2Status status, const char* text)
{
    if (!c->host.logger || (status < fmi2Warning && !c->logging_on)) return;
    /* the text is the message; as a printf format only when it has a '%' (for hosts that print
     * the message argument as it is, as many do) */
    c->host.logger(c->host.componentEnvironment, c->name, status, v4_log_category(status),
                   strchr(text, '%') ? "%s" : text, text);
}

/* a message of the adapter: kept (status answers), turned into a refusal, or passed on */
static void deliver(Instance* c, fmi2Status status, const char* category, const char* text)
{
    if (category && strcmp(category, STATUS_CATEGORY) == 0) {
        snprintf(c->status, sizeof c->status, "%s", text);
    } else {
        if (category && strcmp(category, REFUSED_CATEGORY) == 0) c->refused = 1;
        host_log(c, status, text);
    }
}

/* the wrapper's logger: pythonfmu passes the adapter's message as the format */
static void relay_log(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                      fmi2String message, ...)
{
    Instance* c = (Instance*)env;
    (void)name;
    if (!c || !message) return;
    char small[1024], *text = small;
    va_list args, again;
    va_start(args, message);
    va_copy(again, args);
    int n = vsnprintf(small, sizeof small, message, args);
    va_end(args);
    if (n >= (int)sizeof small && (text = malloc((size_t)n + 1)) != NULL) vsnprintf(text, (size_t)n + 1, message, again);
    va_end(again);
    if (!text) text = small;            /* out of memory: the message cut to 1023 bytes */
    if (n < 0) snprintf(small, sizeof small, "%s", message);
    if (category && strcmp(category, OUTBOX_CATEGORY) == 0) c->outbox = 1;
    else deliver(c, status, category, text);
    if (text != small) free(text);
}

static void log_failure(const fmi2CallbackFunctions* functions, fmi2String name, const char* report)
{
    if (functions && functions->logger)
        functions->logger(functions->componentEnvironment, name ? name : "", fmi2Error, "logStatusError",
                          strchr(report, '%') ? "%s" : report, report);
    else
        fprintf(stderr, "[%s] %s\n", name ? name : "Vehicle4WD", report);
}

/* ---- the loader channel ---- */
static void drain(Instance* c);
static void channel(Instance* c, const char* command, const char* text)
{
    char small[1024], *message = small;
    size_t n = strlen(c->key) + (command ? strlen(command) : 0) + (text ? strlen(text) : 0) + 3;
    if (n > sizeof small && !(message = malloc(n))) return;
    if (!command) snprintf(message, n, "%s", c->key);           /* the handshake: the key alone */
    else snprintf(message, n, "%s %s%s%s", c->key, command, text ? " " : "", text ? text : "");
    fmi2ValueReference vr = CHANNEL_VR;
    fmi2String value = message;
    attach_thread();
    wrapper.fmi2SetString(c->inner, &vr, 1, &value);
    if (message != small) free(message);
    if (!command || strcmp(command, "drain") != 0) drain(c);
}

/* The adapter's messages (fmu_src/vehicle4wd_fmi_access, OUTBOX_CATEGORY): pythonfmu 0.7.0's
 * wrapper keeps a reference to the text of every message it forwards from its log queue (about
 * 150 bytes a message, never freed: +14 MB over 100,000 refused calls), so this project's
 * adapters put their messages in an outbox and only a marker (always the same objects) in the
 * log queue; on the marker, after the call, the loader reads the outbox one message at a time
 * ("STATUS CATEGORY TEXT") through fmi2GetString on CHANNEL_VR, which pythonfmu frees. */
static void drain(Instance* c)
{
    if (!c->outbox) return;
    c->outbox = 0;
    channel(c, "drain", NULL);
    fmi2ValueReference vr = CHANNEL_VR;
    for (;;) {
        fmi2String value = NULL;
        wrapper.fmi2GetString(c->inner, &vr, 1, &value);
        if (!value || !*value) break;
        char* end;
        long status = strtol(value, &end, 10);
        if (*end != ' ' || status < fmi2OK || status > fmi2Pending) continue;
        const char* category = end + 1;
        const char* text = strchr(category, ' ');
        if (!text) continue;
        char name[64];
        snprintf(name, sizeof name, "%.*s", (int)(text - category < 63 ? text - category : 63), category);
        deliver(c, (fmi2Status)status, name, text + 1);
    }
}

static void new_key(Instance* c)
{
    unsigned char raw[16];
    FILE* f = fopen("/dev/urandom", "rb");
    size_t got = f ? fread(raw, 1, sizeof raw, f) : 0;
    if (f) fclose(f);
    for (size_t i = got; i < sizeof raw; i++) raw[i] = (unsigned char)(rand() ^ (uintptr_t)c >> (i % 8));
    for (size_t i = 0; i < sizeof raw; i++) snprintf(c->key + 2 * i, 3, "%02x", raw[i]);
}

static void handshake(Instance* c) { channel(c, NULL, NULL); }

/* a refused call, through the adapter (it logs it and reports it at the next step): fmi2Error */
static fmi2Status refuse_call(Instance* c, const char* fmt, ...)
{
    char text[1024];
    va_list args;
    va_start(args, fmt);
    vsnprintf(text, sizeof text, fmt, args);
    va_end(args);
    if (adapter_channel) channel(c, "refuse", text);
    else host_log(c, fmi2Error, text);  /* another slave: logged here only */
    return fmi2Error;
}

/* the adapter's mode, time and last step result; 0 if it does not answer */
static int adapter_status(Instance* c, int* mode, double* time, int* discarded)
{
    c->status[0] = '\0';
    channel(c, "status", NULL);
    char* end;
    long m = strtol(c->status, &end, 10);
    *time = strtod(end, &end);
    long d = strtol(end, &end, 10);
    if (end == c->status || m < MODE_INSTANTIATED || m > MODE_TERMINATED) return 0;
    *mode = (int)m;
    *discarded = d != 0;
    return 1;
}

/* the call is allowed in the adapter's mode, else refused (as the native FMU's CHECK_MODE) */
static int in_mode(Instance* c, const char* function, unsigned modes, int* mode, double* time, int* discarded)
{
    int m = MODE_INSTANTIATED, d = 0;
    double t = 0.0;
    if (!adapter_status(c, &m, &t, &d)) { host_log(c, fmi2Error, "the FMU's adapter gives no status"); return 0; }
    if (mode) *mode = m;
    if (time) *time = t;
    if (discarded) *discarded = d;
    if (modes & (1u << m)) return 1;
    char names[96] = "";
    for (int k = MODE_INSTANTIATED; k <= MODE_TERMINATED; k++)
        if (modes & (1u << k))
            snprintf(names + strlen(names), sizeof names - strlen(names), "%s%s", names[0] ? ", " : "", MODE_NAMES[k]);
    refuse_call(c, "%s refused in %s (allowed in: %s)", function, MODE_NAMES[m], names);
    return 0;
}
#define M(x) (1u << (x))
#define ANY_MODE (M(MODE_INSTANTIATED) | M(MODE_INITIALIZATION) | M(MODE_STEP) | M(MODE_TERMINATED))

static void put32(unsigned char* p, uint32_t x) { for (int i = 0; i < 4; i++) p[i] = (unsigned char)(x >> (8 * i)); }
static void put64(unsigned char* p, uint64_t x) { for (int i = 0; i < 8; i++) p[i] = (unsigned char)(x >> (8 * i)); }
static uint32_t get32(const unsigned char* p) { uint32_t x = 0; for (int i = 3; i >= 0; i--) x = x << 8 | p[i]; return x; }
static uint64_t get64(const unsigned char* p) { uint64_t x = 0; for (int i = 7; i >= 0; i--) x = x << 8 | p[i]; return x; }

/* the status of a forwarded call: fmi2Error when the adapter refused it */
static fmi2Status answered(Instance* c, fmi2Status status)
{
    drain(c);
    return c->refused && status < fmi2Error ? fmi2Error : status;
}
#define CALL(c, expr) (attach_thread(), (c)->refused = 0, answered((c), (expr)))

/* ---- the functions ---- */
FMI2_Export const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
FMI2_Export const char* fmi2GetVersion(void) { return fmi2Version; }

FMI2_Export fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                                          fmi2String resource_uri, const fmi2CallbackFunctions* functions,
                                          fmi2Boolean visible, fmi2Boolean logging_on)
{
    static char report[REPORT_SIZE];
    Instance* c = NULL;
    if (!functions || !functions->logger) {
        fprintf(stderr, "[%s] fmi2Instantiate: no callback functions or no logger\n", name ? name : "Vehicle4WD");
        return NULL;
    }
    fmi2CallbackAllocateMemory alloc = functions->allocateMemory ? functions->allocateMemory : calloc;
    fmi2CallbackFreeMemory release = functions->freeMemory ? functions->freeMemory : free;
    /* one instantiation at a time: pythonfmu's wrapper executes the slave script in a namespace
     * shared by all instances and then searches it for the slave class; two threads doing that
     * at once can pick up each other's half-defined names ("'str' object is not callable") */
    pthread_mutex_lock(&setup_lock);
    report[0] = '\0';
    if (type != fmi2CoSimulation) {
        log_failure(functions, name, "this FMU supports co-simulation only");
    } else if (!read_guid(resource_uri, report)) {
        log_failure(functions, name, report);
    } else if (!guid || strcmp(guid, fmu_guid) != 0) {
        snprintf(report, REPORT_SIZE, "GUID %s does not match this FMU's %s", guid ? guid : "(null)", fmu_guid);
        log_failure(functions, name, report);
    } else if (!name) {
        log_failure(functions, name, "fmi2Instantiate: instanceName is NULL");
    } else if (!resource_uri) {
        log_failure(functions, name, "fmi2Instantiate: fmuResourceLocation is NULL (this FMU runs its model from its resources)");
    } else if (!usable_resources(resource_uri, report)) {
        log_failure(functions, name, report);
    } else {
        if (!ready) {
            ready = setup(resource_uri, report);
            if (!ready) log_failure(functions, name, report);
        }
        if (ready && (c = (Instance*)alloc(1, sizeof *c)) != NULL && (c->name = (char*)alloc(strlen(name) + 1, 1)) != NULL) {
            strcpy(c->name, name);
            c->host = *functions;
            c->host.allocateMemory = alloc;
            c->host.freeMemory = release;
            c->relay = c->host;
            c->relay.logger = relay_log;
            c->relay.componentEnvironment = c;
            c->logging_on = logging_on != fmi2False;
            attach_thread();
            /* pythonfmu takes the path after "file://" as it is: give it file://<path> (no host, no %-escapes) */
            char folder[PATH_MAX + 8] = "file://";
            uri_to_path(resource_uri, folder + 7, sizeof folder - 7);
            c->inner = wrapper.fmi2Instantiate(name, type, guid, folder, &c->relay, visible, fmi2True);
            if (c->inner && adapter_channel) {
                new_key(c);
                handshake(c);
            }
        }
        if (c && !c->inner) {
            if (c->name) release(c->name);
            release(c);
            c = NULL;
        }
    }
    pthread_mutex_unlock(&setup_lock);
    return c;
}

static void free_handles_of(Instance* c);

FMI2_Export void fmi2FreeInstance(fmi2Component comp)
{
    Instance* c = (Instance*)comp;
    if (!ready || !c) return;
    attach_thread();
    free_handles_of(c);
    wrapper.fmi2FreeInstance(c->inner);
    fmi2CallbackFreeMemory release = c->host.freeMemory;
    release(c->name);
    release(c);
}

/* forwarded: fmi2Error for a NULL instance, and when the adapter refused the call */
#define FORWARD(name, params, args)                                                     \
    FMI2_Export fmi2Status name params                                                  \
    {                                                                                   \
        Instance* c = (Instance*)comp;                                                  \
        if (!ready || !c) return fmi2Error;                                             \
        return CALL(c, wrapper.name args);                                                          \
    }
typedef fmi2Component C;
typedef const fmi2ValueReference* VRs;
FORWARD(fmi2SetupExperiment, (C comp, fmi2Boolean tol_on, fmi2Real tol, fmi2Real t0, fmi2Boolean stop_on, fmi2Real stop),
        (c->inner, tol_on, tol, t0, stop_on, stop))
FORWARD(fmi2EnterInitializationMode, (C comp), (c->inner))
FORWARD(fmi2ExitInitializationMode, (C comp), (c->inner))
FORWARD(fmi2Terminate, (C comp), (c->inner))
FORWARD(fmi2DoStep, (C comp, fmi2Real t, fmi2Real h, fmi2Boolean no_prior), (c->inner, t, h, no_prior))


FMI2_Export fmi2Status fmi2Reset(fmi2Component comp)
{
    Instance* c = (Instance*)comp;
    if (!ready || !c) return fmi2Error;
    attach_thread();
    fmi2Status status = wrapper.fmi2Reset(c->inner);
    c->outbox = 0;                      /* the old adapter's messages went with it */
    if (adapter_channel) handshake(c);  /* pythonfmu made a fresh adapter */
    return status;
}

FMI2_Export fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean on, size_t n, const fmi2String categories[])
{
    Instance* c = (Instance*)comp;
    if (!ready || !c) return fmi2Error;
    static const char* const known[] = {"logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal", "logAll"};
    for (size_t i = 0; i < n; i++) {
        int found = 0;
        for (size_t k = 0; k < sizeof known / sizeof *known; k++)
            found |= categories && categories[i] && strcmp(categories[i], known[k]) == 0;
        if (!found) {
            char text[600];
            snprintf(text, sizeof text, "fmi2SetDebugLogging: unknown log category %.500s",
                     categories && categories[i] ? categories[i] : "(null)");
            host_log(c, fmi2Error, text);
            return fmi2Error;
        }
    }
    c->logging_on = on != fmi2False;    /* the wrapper keeps logging: this loader filters */
    return fmi2OK;
}

/* getters and setters: NULL arrays refused before the wrapper dereferences them */
#define ACCESS(name, Type, CONST)                                                                 \
    FMI2_Export fmi2Status name(fmi2Component comp, const fmi2ValueReference vr[], size_t n, CONST Type value[]) \
    {                                                                                             \
        Instance* c = (Instance*)comp;                                                            \
        if (!ready || !c) return fmi2Error;                                                       \
        attach_thread();                                                                          \
        if (n > 0 && (!vr || !value)) return refuse_call(c, "%s: NULL value reference or value array", #name); \
        return CALL(c, wrapper.name(c->inner, vr, n, value));                                       \
    }
ACCESS(fmi2GetReal, fmi2Real, )
ACCESS(fmi2GetInteger, fmi2Integer, )
ACCESS(fmi2GetBoolean, fmi2Boolean, )
ACCESS(fmi2GetString, fmi2String, )
ACCESS(fmi2SetReal, fmi2Real, const)
ACCESS(fmi2SetInteger, fmi2Integer, const)

/* fmi2SetBoolean: pythonfmu's wrapper turns any fmi2Boolean into a Python bool, so a value other
 * than fmi2False (0) and fmi2True (1) reaches this project's adapters through the loader channel
 * instead ("boolean VR VALUE"), which refuse it as the native FMU does; the valid ones are set */
FMI2_Export fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t n, const fmi2Boolean value[])
{
    Instance* c = (Instance*)comp;
    if (!ready || !c) return fmi2Error;
    attach_thread();
    if (n > 0 && (!vr || !value)) return refuse_call(c, "fmi2SetBoolean: NULL value reference or value array");
    size_t bad = 0;
    for (size_t i = 0; adapter_channel && i < n; i++) bad += value[i] != fmi2False && value[i] != fmi2True;
    if (!bad) return CALL(c, wrapper.fmi2SetBoolean(c->inner, vr, n, value));
    fmi2Status status = fmi2OK;         /* a bad value: refused with a message, fmi2OK (as the native FMU) */
    for (size_t i = 0; i < n; i++) {
        if (value[i] == fmi2False || value[i] == fmi2True) {
            fmi2Status s = CALL(c, wrapper.fmi2SetBoolean(c->inner, &vr[i], 1, &value[i]));
            if (s > status) status = s;
        } else {
            char text[48];
            snprintf(text, sizeof text, "%u %d", (unsigned)vr[i], (int)value[i]);
            channel(c, "boolean", text);
        }
    }
    return status;
}

FMI2_Export fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t n, const fmi2String value[])
{
    Instance* c = (Instance*)comp;
    if (!ready || !c) return fmi2Error;
    attach_thread();
    if (n > 0 && (!vr || !value)) return refuse_call(c, "fmi2SetString: NULL value reference or value array");
    /* no variable of this FMU is a String: the values are never used, but the wrapper converts
     * each one (a NULL string would crash it) */
    fmi2String small[16], *values = n <= 16 ? small : malloc(n * sizeof *values);
    if (!values) return refuse_call(c, "fmi2SetString: out of memory");
    for (size_t i = 0; i < n; i++) values[i] = value[i] ? value[i] : "";
    fmi2Status status = CALL(c, wrapper.fmi2SetString(c->inner, vr, n, values));
    if (values != small) free(values);
    return status;
}

/* ---- FMU states ---------------------------------------------------------------------------------
 * The host's FMU state handles are the loader's own (pythonfmu's wrapper leaves a freed state's
 * pointer dangling and makes a new state for every fmi2GetFMUstate): a Handle holds the wrapper's
 * state, and every live handle of this FMU is in one list, looked up by address (never read
 * through a pointer the list does not hold). So, as FMI 2.0 requires, fmi2FreeFMUstate sets the
 * caller's pointer to NULL, fmi2GetFMUstate and fmi2DeSerializeFMUstate into an existing state
 * update that state (same handle), and freeing through the NULLed pointer again is harmless. A
 * pointer that is not a live state of this FMU (freed, of another FMU, garbage) is refused with a
 * message (fmi2FreeFMUstate: nothing freed). fmi2FreeInstance frees the instance's states. */
typedef struct Handle {
    fmi2FMUstate inner;                 /* pythonfmu's state */
    Instance* owner;
    struct Handle* next;
} Handle;
static pthread_mutex_t handle_lock = PTHREAD_MUTEX_INITIALIZER;
static Handle* handles;                 /* every live state of this FMU */

/* the live handle at `state`, or NULL; with unlink: taken out of the list */
static Handle* live_handle(fmi2FMUstate state, int unlink)
{
    pthread_mutex_lock(&handle_lock);
    Handle** link = &handles;
    while (*link && (void*)*link != state) link = &(*link)->next;
    Handle* h = *link;
    if (h && unlink) *link = h->next;
    pthread_mutex_unlock(&handle_lock);
    return h;
}

static Handle* new_handle(Instance* c, fmi2FMUstate inner)
{
    Handle* h = (Handle*)calloc(1, sizeof *h);
    if (!h) return NULL;
    h->inner = inner;
    h->owner = c;
    pthread_mutex_lock(&handle_lock);
    h->next = handles;
    handles = h;
    pthread_mutex_unlock(&handle_lock);
    return h;
}

/* every state of instance c (at fmi2FreeInstance) */
static void free_handles_of(Instance* c)
{
    for (;;) {
        pthread_mutex_lock(&handle_lock);
        Handle** link = &handles;
        while (*link && (*link)->owner != c) link = &(*link)->next;
        Handle* h = *link;
        if (h) *link = h->next;
        pthread_mutex_unlock(&handle_lock);
        if (!h) return;
        wrapper.fmi2FreeFMUstate(c->inner, &h->inner);
        free(h);
    }
}

#define NOT_LIVE "is not a live FMU state of this FMU (freed, another FMU's, or never made by it)"

/* the state in *state is updated with `inner` (a new handle if *state is NULL) */
static fmi2Status give_state(Instance* c, fmi2FMUstate* state, fmi2FMUstate inner, fmi2Status status, const char* function)
{
    Handle* h = *state ? live_handle(*state, 0) : NULL;
    if (h) {
        fmi2FMUstate old = h->inner;
        h->inner = inner;
        wrapper.fmi2FreeFMUstate(c->inner, &old);
        return status;
    }
    if ((h = new_handle(c, inner)) == NULL) {
        wrapper.fmi2FreeFMUstate(c->inner, &inner);
        host_log(c, fmi2Error, function);
        return fmi2Error;
    }
    *state = h;
    return status;
}

FMI2_Export fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate* state)
{
    Instance* c = (Instance*)comp;
    if (!ready || !c) return fmi2Error;
    if (!state) { host_log(c, fmi2Error, "fmi2GetFMUstate: NULL state pointer"); return fmi2Error; }
    attach_thread();
    if (*state && !live_handle(*state, 0))
        return refuse_call(c, "fmi2GetFMUstate refused: the state to update " NOT_LIVE);
    fmi2FMUstate inner = NULL;
    fmi2Status status = CALL(c, wrapper.fmi2GetFMUstate(c->inner, &inner));
    if (!inner) return status > fmi2Error ? status : fmi2Error;
    return give_state(c, state, inner, status, "fmi2GetFMUstate: out of memory");
}

FMI2_Export fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate state)
{
    Instance* c = (Instance*)comp;
    if (!ready || !c) return fmi2Error;
    if (!state) { host_log(c, fmi2Error, "fmi2SetFMUstate: NULL state"); return fmi2Error; }
    attach_thread();
    Handle* h = live_handle(state, 0);
    if (!h) return refuse_call(c, "fmi2SetFMUstate refused: the state " NOT_LIVE "; the instance keeps its state");
    return CALL(c, wrapper.fmi2SetFMUstate(c->inner, h->inner));
}

FMI2_Export fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate* state)
{
    Instance* c = (Instance*)comp;
    if (!ready || !c) return fmi2Error;
    if (!state || !*state) return fmi2OK;           /* nothing to free (FMI allows a NULL state) */
    attach_thread();
    Handle* h = live_handle(*state, 1);
    if (!h) return refuse_call(c, "fmi2FreeFMUstate refused: the state " NOT_LIVE "; nothing freed");
    fmi2Status status = wrapper.fmi2FreeFMUstate(c->inner, &h->inner);
    free(h);
    *state = NULL;
    return status;
}

/* the wrapper's state behind a live handle; else NULL and the refusal logged */
static fmi2FMUstate inner_state(Instance* c, fmi2FMUstate state, const char* function)
{
    Handle* h = state ? live_handle(state, 0) : NULL;
    if (state && !h) refuse_call(c, "%s refused: the state " NOT_LIVE, function);
    return h ? h->inner : NULL;
}

FMI2_Export fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate state, size_t* size)
{
    Instance* c = (Instance*)comp;
    if (!ready || !c) return fmi2Error;
    if (!state || !size) { host_log(c, fmi2Error, "fmi2SerializedFMUstateSize: NULL argument"); return fmi2Error; }
    attach_thread();
    if (!(state = inner_state(c, state, "fmi2SerializedFMUstateSize"))) return fmi2Error;
    size_t inner = 0;
    fmi2Status status = wrapper.fmi2SerializedFMUstateSize(c->inner, state, &inner);
    if (status <= fmi2Warning) *size = inner + ENVELOPE_SIZE + strlen(state_identity);
    return status;
}

FMI2_Export fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate state, fmi2Byte bytes[], size_t size)
{
    Instance* c = (Instance*)comp;
    if (!ready || !c) return fmi2Error;
    size_t inner = 0, id = strlen(state_identity);
    attach_thread();
    if (state && !(state = inner_state(c, state, "fmi2SerializeFMUstate"))) return fmi2Error;
    if (state) wrapper.fmi2SerializedFMUstateSize(c->inner, state, &inner);
    if (!state || !bytes || size < inner + ENVELOPE_SIZE + id) {
        char text[160];
        snprintf(text, sizeof text, "fmi2SerializeFMUstate: needs a state and %zu bytes, got %zu", inner + ENVELOPE_SIZE + id, size);
        host_log(c, fmi2Error, text);
        return fmi2Error;
    }
    unsigned char* out = (unsigned char*)bytes;
    fmi2Status status = wrapper.fmi2SerializeFMUstate(c->inner, state, bytes + ENVELOPE_SIZE + id, inner);
    if (status > fmi2Warning) return status;
    memcpy(out + ENVELOPE_SIZE, state_identity, id);
    put32(out, ENVELOPE_MAGIC);
    put32(out + 4, ENVELOPE_VERSION);
    put64(out + 8, inner);
    put32(out + 16, v4_crc32(out + ENVELOPE_SIZE, id + inner));
    put32(out + 20, (uint32_t)id);
    return status;
}

FMI2_Export fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte bytes[], size_t size, fmi2FMUstate* state)
{
    Instance* c = (Instance*)comp;
    if (!ready || !c) return fmi2Error;
    if (!bytes || !state) { host_log(c, fmi2Error, "fmi2DeSerializeFMUstate: NULL argument"); return fmi2Error; }
    attach_thread();
    const unsigned char* in = (const unsigned char*)bytes;
    size_t id = strlen(state_identity);
    if (size < ENVELOPE_SIZE || get32(in) != ENVELOPE_MAGIC || get32(in + 4) != ENVELOPE_VERSION)
        return refuse_call(c, "fmi2DeSerializeFMUstate refused: not a serialized state of this FMU (another format or version)");
    uint64_t id_size = get32(in + 20);
    if (id_size > size - ENVELOPE_SIZE || get64(in + 8) != size - ENVELOPE_SIZE - id_size)
        return refuse_call(c, "fmi2DeSerializeFMUstate refused: a truncated or extended FMU state (its size is not the one it records)");
    if (get32(in + 16) != v4_crc32(in + ENVELOPE_SIZE, size - ENVELOPE_SIZE))
        return refuse_call(c, "fmi2DeSerializeFMUstate refused: a corrupted FMU state (checksum mismatch)");
    if (id_size != id || memcmp(in + ENVELOPE_SIZE, state_identity, id) != 0)
        return refuse_call(c, "fmi2DeSerializeFMUstate refused: a state of another FMU (%.*s), not of this one (%s)",
                           (int)(id_size < 300 ? id_size : 300), (const char*)in + ENVELOPE_SIZE, state_identity);
    if (*state && !live_handle(*state, 0))
        return refuse_call(c, "fmi2DeSerializeFMUstate refused: the state to update " NOT_LIVE);
    fmi2FMUstate inner = NULL;
    fmi2Status status = CALL(c, wrapper.fmi2DeSerializeFMUstate(c->inner, bytes + ENVELOPE_SIZE + id,
                                                                size - ENVELOPE_SIZE - id, &inner));
    if (!inner) return status > fmi2Error ? status : fmi2Error;
    return give_state(c, state, inner, status, "fmi2DeSerializeFMUstate: out of memory");
}

/* ---- status and derivative functions: answered here, as the native FMU does ---- */
#define STEP_OR_TERMINATED (M(MODE_STEP) | M(MODE_TERMINATED))

FMI2_Export fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind kind, fmi2Status* value)
{
    Instance* c = (Instance*)comp;
    if (ready && c && !adapter_channel) return wrapper.fmi2GetStatus(c->inner, kind, value);
    if (!ready || !c || !in_mode(c, "fmi2GetStatus", STEP_OR_TERMINATED, NULL, NULL, NULL)) return fmi2Error;
    if (!value) return refuse_call(c, "fmi2GetStatus: NULL value pointer");
    host_log(c, fmi2Error, "fmi2GetStatus: no status of this kind (steps never run asynchronously)");
    return fmi2Discard;
}

FMI2_Export fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind kind, fmi2Real* value)
{
    Instance* c = (Instance*)comp;
    double time = 0.0;
    if (ready && c && !adapter_channel) return wrapper.fmi2GetRealStatus(c->inner, kind, value);
    if (!ready || !c || !in_mode(c, "fmi2GetRealStatus", STEP_OR_TERMINATED, NULL, &time, NULL)) return fmi2Error;
    if (!value) return refuse_call(c, "fmi2GetRealStatus: NULL value pointer");
    if (kind != fmi2LastSuccessfulTime) return fmi2Discard;
    *value = time;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind kind, fmi2Boolean* value)
{
    Instance* c = (Instance*)comp;
    int discarded = 0;
    if (ready && c && !adapter_channel) return wrapper.fmi2GetBooleanStatus(c->inner, kind, value);
    if (!ready || !c || !in_mode(c, "fmi2GetBooleanStatus", STEP_OR_TERMINATED, NULL, NULL, &discarded)) return fmi2Error;
    if (!value) return refuse_call(c, "fmi2GetBooleanStatus: NULL value pointer");
    if (kind != fmi2Terminated) return fmi2Discard;
    *value = discarded ? fmi2True : fmi2False;      /* after a discarded step: end the simulation */
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind kind, fmi2Integer* value)
{
    Instance* c = (Instance*)comp;
    if (ready && c && !adapter_channel) return wrapper.fmi2GetIntegerStatus(c->inner, kind, value);
    if (!ready || !c) return fmi2Error;
    if (!value) return refuse_call(c, "fmi2GetIntegerStatus: NULL value pointer");
    return fmi2Discard;
}

FMI2_Export fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind kind, fmi2String* value)
{
    Instance* c = (Instance*)comp;
    if (ready && c && !adapter_channel) return wrapper.fmi2GetStringStatus(c->inner, kind, value);
    if (!ready || !c) return fmi2Error;
    if (!value) return refuse_call(c, "fmi2GetStringStatus: NULL value pointer");
    return fmi2Discard;
}

FMI2_Export fmi2Status fmi2CancelStep(fmi2Component comp)
{
    Instance* c = (Instance*)comp;
    if (ready && c && !adapter_channel) return wrapper.fmi2CancelStep(c->inner);
    if (!ready || !c || !in_mode(c, "fmi2CancelStep", M(MODE_STEP), NULL, NULL, NULL)) return fmi2Error;
    host_log(c, fmi2Error, "fmi2CancelStep: fmi2DoStep never runs asynchronously in this FMU");
    return fmi2Error;
}

static fmi2Status not_provided(fmi2Component comp, const char* function, const char* text)
{
    Instance* c = (Instance*)comp;
    if (!ready || !c || !in_mode(c, function, ANY_MODE, NULL, NULL, NULL)) return fmi2Error;
    host_log(c, fmi2Error, text);
    return fmi2Error;
}

FMI2_Export fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                                                   const fmi2Integer order[], const fmi2Real value[])
{
    Instance* c = (Instance*)comp;
    if (ready && c && !adapter_channel) return wrapper.fmi2SetRealInputDerivatives(c->inner, vr, n, order, value);
    return not_provided(comp, "fmi2SetRealInputDerivatives", "fmi2SetRealInputDerivatives: this FMU does not interpolate inputs");
}

FMI2_Export fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                                                    const fmi2Integer order[], fmi2Real value[])
{
    Instance* c = (Instance*)comp;
    if (ready && c && !adapter_channel) return wrapper.fmi2GetRealOutputDerivatives(c->inner, vr, n, order, value);
    return not_provided(comp, "fmi2GetRealOutputDerivatives", "fmi2GetRealOutputDerivatives: this FMU provides no output derivatives");
}

FMI2_Export fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference unknown[], size_t nu,
                                                    const fmi2ValueReference known[], size_t nk, const fmi2Real dv_known[],
                                                    fmi2Real dv_unknown[])
{
    Instance* c = (Instance*)comp;
    if (ready && c && !adapter_channel)
        return wrapper.fmi2GetDirectionalDerivative(c->inner, unknown, nu, known, nk, dv_known, dv_unknown);
    return not_provided(comp, "fmi2GetDirectionalDerivative",
                        "fmi2GetDirectionalDerivative: not provided (providesDirectionalDerivative is false)");
}
