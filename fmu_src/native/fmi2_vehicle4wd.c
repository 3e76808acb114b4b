/* FMI 2.0 co-simulation layer of the native Vehicle4WD FMU: the C kernel (kernel.c, the one
 * implementation of the physics, also behind the pythonfmu FMU) behind the FMI 2.0 C API, with no
 * Python. Modelled on the Reference FMUs' FMI layer: no global mutable state, one instance struct
 * per fmi2Instantiate, every message through the host's logger callback.
 *
 * Behaviour at the interface is that of the pythonfmu FMU (fmu_src/vehicle4wd_slave.py):
 * - a bad value (NaN, inf, out of range, a fixed parameter after initialization, a write to an
 *   output) is refused: the previous value is kept, an fmi2Error message names the variable, the
 *   value and the allowed range (the text of parameters.check_value), and the next fmi2DoStep
 *   returns fmi2Discard with that message. As in the pythonfmu FMU the setter itself returns
 *   fmi2OK: the master gets every message of a batch of values and one refusal at the step.
 *   Setting a valid value clears that variable's refusal.
 * - inconsistent parameters are logged at fmi2ExitInitializationMode and every step is discarded;
 * - a physics failure ends the step with fmi2Discard and a message, the last good state is kept;
 * - fmi2Reset restores the start values; the start time of fmi2SetupExperiment is honoured.
 * - a write that can never be valid (to an output, to a fixed parameter after initialization,
 *   after fmi2Terminate) is refused and reported once, by the next step;
 * - a call that cannot apply (unknown value reference, getter or setter of the wrong type, a call
 *   in the wrong FMI mode, a malformed FMU state, NULL arrays) is logged, returns fmi2Error (as the
 *   pythonfmu FMU through its loader) and is reported once more by the next fmi2DoStep
 *   (fmi2Discard); nothing changes, a getter answers NaN / 0 / false / "".
 * - after a discarded step fmi2GetBooleanStatus(fmi2Terminated) is true until a step succeeds.
 * - a serialized state carries a format version and a CRC-32; fmi2DeSerializeFMUstate refuses
 *   another format, a truncated or extended and a corrupted state with the messages of the
 *   pythonfmu FMU's loader (tests/test_differential.py compares the two plants call by call).
 * Messages with status fmi2Warning or worse are always logged; others only with logging on. The
 * parameter use_compiled_kernel (pythonfmu FMU: C kernel or Python) is accepted and has no effect.
 *
 * No allocation after fmi2Instantiate except FMU states (fmi2GetFMUstate, fmi2DeSerializeFMUstate):
 * fmi2DoStep works in the instance struct only.
 *
 * The model side (instance, values and refusals, modes, stepping, FMU states) is fmi_common.c,
 * shared with the FMI 3.0 layer; this file is the FMI 2.0 API over it.
 *
 * Build: one translation unit (this file includes fmi_common.c, which includes kernel.c),
 *   cc -O2 -ffp-contract=off -fPIC -shared -I<fmi2 headers> -I<kernel dir> fmi2_vehicle4wd.c -lm
 * -ffp-contract=off (no fused multiply-add) keeps the kernel bit-identical to the Python model;
 * the pragmas in fmi_common.c ask the same of compilers that get other flags (e.g. a CMake default build).
 */
#include "fmi2Functions.h"
#include "fmu_guid.h"          /* V4_GUID, written into sources/ by vehicle4wd_build (a hash of the interface) */

#define V4_API "fmi2"
#define V4_FMI_VERSION "2.0"
#define V4_TYPE_REAL "Real"
#define V4_TYPE_INTEGER "Integer"
typedef fmi2CallbackFunctions V4Callbacks;
struct Instance;
static void host_log(struct Instance* c, int status, const char* category, const char* text);

#include "fmi_common.c"

static void host_log(Instance* c, int status, const char* category, const char* text)
{
    /* the logger takes a printf format: the text is passed as the format only when it has no '%'
     * (then the two are the same, also for hosts that print the message argument as it is) */
    if (c->cb.logger)
        c->cb.logger(c->cb.componentEnvironment, c->name, (fmi2Status)status, category, strchr(text, '%') ? "%s" : text, text);
}

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char* fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions* cb, fmi2Boolean visible, fmi2Boolean logging_on)
{
    (void)resources; (void)visible;
    if (!cb || !cb->logger) return NULL;
    const char* who = name ? name : "";
    if (type != fmi2CoSimulation || !guid || strcmp(guid, V4_GUID) != 0) {
        cb->logger(cb->componentEnvironment, who, fmi2Error, "logStatusError",
                   type != fmi2CoSimulation ? "this FMU supports co-simulation only"
                                            : "GUID %s does not match this FMU's " V4_GUID, guid ? guid : "(null)");
        return NULL;
    }
    if (!name) {
        cb->logger(cb->componentEnvironment, who, fmi2Error, "logStatusError", "fmi2Instantiate: instanceName is NULL");
        return NULL;
    }
    V4Callbacks callbacks = *cb;
    if (!callbacks.allocateMemory) callbacks.allocateMemory = calloc;
    if (!callbacks.freeMemory) callbacks.freeMemory = free;
    return new_instance(&callbacks, who, logging_on != fmi2False);
}

void fmi2FreeInstance(fmi2Component comp)
{
    free_instance((Instance*)comp);
}

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean on, size_t n, const fmi2String categories[])
{
    Instance* c = (Instance*)comp;
    CHECK_MODE(c, ANY);
    return (fmi2Status)set_debug_logging(c, __func__, on != fmi2False, n, categories);
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean tolerance_defined, fmi2Real tolerance,
                               fmi2Real start_time, fmi2Boolean stop_defined, fmi2Real stop_time)
{
    Instance* c = (Instance*)comp;
    (void)tolerance_defined; (void)tolerance;
    CHECK_MODE(c, M(MODE_INSTANTIATED));
    return (fmi2Status)setup_experiment(c, __func__, start_time, stop_defined != fmi2False, stop_time);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp)
{
    Instance* c = (Instance*)comp;
    CHECK_MODE(c, M(MODE_INSTANTIATED));
    c->state.mode = MODE_INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp)
{
    Instance* c = (Instance*)comp;
    CHECK_MODE(c, M(MODE_INITIALIZATION));
    exit_initialization(c);
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp)
{
    Instance* c = (Instance*)comp;
    if (!c) return fmi2Error;
    terminate(c);
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp)
{
    Instance* c = (Instance*)comp;
    if (!c) return fmi2Error;
    reset_state(c);
    return fmi2OK;
}

/* ---- getters and setters ------------------------------------------------------------------------ */
/* A getter answers a refused value reference with a sentinel (NaN, 0, false), never a value, and
 * returns fmi2Error; a setter sets nothing for it. The other references of the call are served. */
#define GETTER(Name, Type, TypeChar, Convert, Sentinel, SentinelText)                             \
    fmi2Status fmi2Get##Name(fmi2Component comp, const fmi2ValueReference vr[], size_t n, Type value[]) \
    {                                                                                             \
        Instance* c = (Instance*)comp;                                                            \
        if (!c) return fmi2Error;                                                                 \
        if (!arrays_given(c, __func__, vr, n, value)) return fmi2Error;                           \
        fmi2Status status = fmi2OK;                                                               \
        for (size_t i = 0; i < n; i++) {                                                          \
            double x_ = 0.0;                                                                      \
            if (!get_checked(c, __func__, vr[i], TypeChar, "returned " SentinelText, &x_)) {      \
                value[i] = Sentinel; status = fmi2Error; continue;                                \
            }                                                                                     \
            value[i] = Convert; (void)x_;                                                         \
        }                                                                                         \
        return status;                                                                            \
    }
GETTER(Real, fmi2Real, 'R', x_, NAN, "nan")
GETTER(Integer, fmi2Integer, 'I', (fmi2Integer)x_, 0, "0")
GETTER(Boolean, fmi2Boolean, 'B', x_ != 0.0 ? fmi2True : fmi2False, fmi2False, "False")
GETTER(String, fmi2String, 'S', "", "", "''")

#define SETTER(Name, Type, TypeChar, Convert)                                                     \
    fmi2Status fmi2Set##Name(fmi2Component comp, const fmi2ValueReference vr[], size_t n, const Type value[]) \
    {                                                                                             \
        Instance* c = (Instance*)comp;                                                            \
        if (!c) return fmi2Error;                                                                 \
        if (!arrays_given(c, __func__, vr, n, value)) return fmi2Error;                           \
        fmi2Status status = fmi2OK;                                                               \
        for (size_t i = 0; i < n; i++)                                                            \
            if (!set_checked(c, __func__, vr[i], TypeChar, Convert)) status = fmi2Error;          \
        return status;                                                                            \
    }
SETTER(Real, fmi2Real, 'R', value[i])
SETTER(Integer, fmi2Integer, 'I', (double)value[i])
SETTER(Boolean, fmi2Boolean, 'B', (double)value[i])     /* check_value refuses other than 0 and 1 */
SETTER(String, fmi2String, 'S', 0.0)

/* ---- stepping ---------------------------------------------------------------------------------- */
fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real t, fmi2Real h, fmi2Boolean no_prior_state)
{
    Instance* c = (Instance*)comp;
    (void)no_prior_state;
    if (!c) return fmi2Error;
    return (fmi2Status)do_step(c, t, h);
}

fmi2Status fmi2CancelStep(fmi2Component comp)
{
    Instance* c = (Instance*)comp;
    CHECK_MODE(c, M(MODE_STEP));
    logf_(c, V4_ERROR, "fmi2CancelStep: fmi2DoStep never runs asynchronously in this FMU");
    return fmi2Error;
}

/* a status function's value pointer: a NULL one refused as a NULL array */
static int value_given(Instance* c, const char* function, const void* value)
{
    if (value) return 1;
    refuse_call(c, "%s: NULL value pointer", function);
    return 0;
}

fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind kind, fmi2Status* value)
{
    Instance* c = (Instance*)comp;
    CHECK_MODE(c, M(MODE_STEP) | M(MODE_TERMINATED));
    (void)kind;
    if (!value_given(c, __func__, value)) return fmi2Error;
    logf_(c, V4_ERROR, "fmi2GetStatus: no status of this kind (steps never run asynchronously)");
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind kind, fmi2Real* value)
{
    Instance* c = (Instance*)comp;
    CHECK_MODE(c, M(MODE_STEP) | M(MODE_TERMINATED));
    if (!value_given(c, __func__, value)) return fmi2Error;
    if (kind != fmi2LastSuccessfulTime) return fmi2Discard;
    *value = current_time(c);     /* the start time when there is no simulator, as the pythonfmu FMU */
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind kind, fmi2Integer* value)
{
    Instance* c = (Instance*)comp;
    (void)kind;
    if (!c) return fmi2Error;
    if (!value_given(c, __func__, value)) return fmi2Error;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind kind, fmi2Boolean* value)
{
    Instance* c = (Instance*)comp;
    CHECK_MODE(c, M(MODE_STEP) | M(MODE_TERMINATED));
    if (!value_given(c, __func__, value)) return fmi2Error;
    if (kind != fmi2Terminated) return fmi2Discard;
    /* after a discarded step the FMU asks to end the simulation (fmpy then stops, as with the pythonfmu
     * FMU); a master that removes the cause (a valid value, an FMU state, fmi2Reset) may go on */
    *value = c->state.discarded ? fmi2True : fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind kind, fmi2String* value)
{
    Instance* c = (Instance*)comp;
    (void)kind;
    if (!c) return fmi2Error;
    if (!value_given(c, __func__, value)) return fmi2Error;
    return fmi2Discard;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    Instance* c = (Instance*)comp;
    (void)vr; (void)n; (void)order; (void)value;
    CHECK_MODE(c, ANY);
    logf_(c, V4_ERROR, "fmi2SetRealInputDerivatives: this FMU does not interpolate inputs");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real value[])
{
    Instance* c = (Instance*)comp;
    (void)vr; (void)n; (void)order; (void)value;
    CHECK_MODE(c, ANY);
    logf_(c, V4_ERROR, "fmi2GetRealOutputDerivatives: this FMU provides no output derivatives");
    return fmi2Error;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference unknown[], size_t nu,
                                        const fmi2ValueReference known[], size_t nk, const fmi2Real dv_known[],
                                        fmi2Real dv_unknown[])
{
    Instance* c = (Instance*)comp;
    (void)unknown; (void)nu; (void)known; (void)nk; (void)dv_known; (void)dv_unknown;
    CHECK_MODE(c, ANY);
    logf_(c, V4_ERROR, "fmi2GetDirectionalDerivative: not provided (providesDirectionalDerivative is false)");
    return fmi2Error;
}

/* ---- FMU state ------------------------------------------------------------------------------------ */
/* A restored state is checked like set values (fmi_common.c: validate_state). */
fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate* out)
{
    Instance* c = (Instance*)comp;
    CHECK_MODE(c, ANY);
    return (fmi2Status)get_state(c, __func__, out);
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate state)
{
    Instance* c = (Instance*)comp;
    CHECK_MODE(c, ANY);
    return (fmi2Status)set_state(c, __func__, state);
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate* state)
{
    Instance* c = (Instance*)comp;
    CHECK_MODE(c, ANY);
    free_state(c, state);
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate state, size_t* size)
{
    Instance* c = (Instance*)comp;
    CHECK_MODE(c, ANY);
    return (fmi2Status)serialized_state_size(c, __func__, state, size);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate state, fmi2Byte data[], size_t size)
{
    Instance* c = (Instance*)comp;
    CHECK_MODE(c, ANY);
    return (fmi2Status)serialize_state(c, __func__, state, (uint8_t*)data, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte data[], size_t size, fmi2FMUstate* out)
{
    Instance* c = (Instance*)comp;
    CHECK_MODE(c, ANY);
    return (fmi2Status)deserialize_state(c, __func__, (const uint8_t*)data, size, out);
}
