/* FMI 3.0 co-simulation layer of the native Vehicle4WD FMU (dist/Vehicle4WD_native_fmi3.fmu): the
 * same C kernel (kernel.c) and the same model side (fmi_common.c: values and refusals, modes,
 * stepping, FMU states) as the FMI 2.0 layer (fmi2_vehicle4wd.c), behind the FMI 3.0 C API.
 *
 * The interface is the FMI 2.0 FMU's, in FMI 3.0 types: the same variable names and value
 * references; Real variables are Float64, Integer ones Int32, Boolean ones Boolean; the
 * torque-converter tables stay indexed scalars (tc_speed_ratio_1 ... _10, as in FMI 2.0), so that
 * a master can address every table point by the value reference it has in the FMI 2.0 FMU. The
 * independent variable `time` has value reference V4_TIME_VR (fmu_guid.h, from vehicle4wd_build),
 * outside the table's range; fmi3GetFloat64 answers it with the FMU's current time.
 *
 * Behaviour as in the FMI 2.0 layer (see its header comment), with the FMI 3.0 names:
 * - a bad value is refused with a message naming the variable and the allowed range, reported
 *   again by the next fmi3DoStep (fmi3Discard); a call that cannot apply (unknown value
 *   reference, wrong type, a getter/setter of a type this FMU has no variable of, a value count
 *   that is not the number of value references, a call in the wrong mode, a malformed FMU state)
 *   returns fmi3Error, is logged and reported by the next fmi3DoStep; a write that can never be
 *   valid (to an output, a fixed parameter, after fmi3Terminate) is reported once;
 * - a serialized state carries the FMI 2.0 FMU's envelope (format version, size, CRC-32): another
 *   format, a truncated or extended and a corrupted state are refused with its messages;
 * - a NULL instanceName or instantiation token is refused (NULL instance, logged);
 * - fmi3EnterInitializationMode takes the start time (|t| <= 1e9 s) as fmi2SetupExperiment does;
 * - fmi3DoStep sets *terminateSimulation after a discarded step (as fmi2Terminated), never
 *   returns early, never needs event handling, and *lastSuccessfulTime is the FMU's time (the
 *   start time when it has no simulator);
 * - no event mode (hasEventMode="false": eventModeUsed must be false), no intermediate update, no
 *   configuration mode, no clocks, no directional derivatives: those functions return fmi3Error
 *   with a message.
 * No allocation after fmi3InstantiateCoSimulation except FMU states.
 *
 * Build: one translation unit (this file includes fmi_common.c, which includes kernel.c),
 *   cc -O2 -ffp-contract=off -fPIC -shared -I<fmi3 headers> -I<kernel dir> fmi3_vehicle4wd.c -lm
 */
#include "fmi3Functions.h"
#include "fmu_guid.h"          /* V4_GUID (the instantiation token) and V4_TIME_VR, from vehicle4wd_build */

#define V4_API "fmi3"
#define V4_FMI_VERSION "3.0"
#define V4_TYPE_REAL "Float64"
#define V4_TYPE_INTEGER "Int32"
typedef struct {
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback logMessage;     /* may be NULL: no messages */
    void* (*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void*);
} V4Callbacks;
struct Instance;
static void host_log(struct Instance* c, int status, const char* category, const char* text);

#include "fmi_common.c"

static void host_log(Instance* c, int status, const char* category, const char* text)
{
    if (c->cb.logMessage) c->cb.logMessage(c->cb.environment, (fmi3Status)status, category, text);
}

const char* fmi3GetVersion(void) { return fmi3Version; }

fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String resources, fmi3Boolean visible,
                                         fmi3Boolean logging_on, fmi3Boolean event_mode_used,
                                         fmi3Boolean early_return_allowed, const fmi3ValueReference required[],
                                         size_t n_required, fmi3InstanceEnvironment environment,
                                         fmi3LogMessageCallback log_message, fmi3IntermediateUpdateCallback update)
{
    (void)resources; (void)visible; (void)early_return_allowed; (void)required; (void)n_required; (void)update;
    const char* problem = !token || strcmp(token, V4_GUID) != 0 ? "the instantiation token does not match this FMU's " V4_GUID
                          : !name ? "fmi3InstantiateCoSimulation: instanceName is NULL"
                          : event_mode_used ? "this FMU has no event mode (hasEventMode=\"false\"): eventModeUsed must be false"
                                            : NULL;
    if (problem) {
        if (log_message) log_message(environment, fmi3Error, "logStatusError", problem);
        return NULL;
    }
    V4Callbacks callbacks = {environment, log_message, calloc, free};
    return new_instance(&callbacks, name, logging_on);
}

static fmi3Instance co_simulation_only(fmi3InstanceEnvironment environment, fmi3LogMessageCallback log_message)
{
    if (log_message) log_message(environment, fmi3Error, "logStatusError", "this FMU supports co-simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token, fmi3String resources, fmi3Boolean visible,
                                          fmi3Boolean logging_on, fmi3InstanceEnvironment environment,
                                          fmi3LogMessageCallback log_message)
{
    (void)name; (void)token; (void)resources; (void)visible; (void)logging_on;
    return co_simulation_only(environment, log_message);
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String name, fmi3String token, fmi3String resources,
                                               fmi3Boolean visible, fmi3Boolean logging_on,
                                               fmi3InstanceEnvironment environment, fmi3LogMessageCallback log_message,
                                               fmi3ClockUpdateCallback clock_update, fmi3LockPreemptionCallback lock,
                                               fmi3UnlockPreemptionCallback unlock)
{
    (void)name; (void)token; (void)resources; (void)visible; (void)logging_on; (void)clock_update; (void)lock; (void)unlock;
    return co_simulation_only(environment, log_message);
}

void fmi3FreeInstance(fmi3Instance instance)
{
    free_instance((Instance*)instance);
}

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean on, size_t n, const fmi3String categories[])
{
    Instance* c = (Instance*)instance;
    CHECK_MODE(c, ANY);
    return (fmi3Status)set_debug_logging(c, __func__, on, n, categories);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean tolerance_defined, fmi3Float64 tolerance,
                                       fmi3Float64 start_time, fmi3Boolean stop_defined, fmi3Float64 stop_time)
{
    Instance* c = (Instance*)instance;
    (void)tolerance_defined; (void)tolerance;
    CHECK_MODE(c, M(MODE_INSTANTIATED));
    int status = setup_experiment(c, __func__, start_time, stop_defined, stop_time);
    c->state.mode = MODE_INITIALIZATION;
    return (fmi3Status)status;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    Instance* c = (Instance*)instance;
    CHECK_MODE(c, M(MODE_INITIALIZATION));
    exit_initialization(c);
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    Instance* c = (Instance*)instance;
    if (!c) return fmi3Error;
    terminate(c);
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    Instance* c = (Instance*)instance;
    if (!c) return fmi3Error;
    reset_state(c);
    return fmi3OK;
}

/* ---- getters and setters: Float64, Int32, Boolean (scalars: one value per value reference) ------ */
static int counts_match(Instance* c, const char* function, const void* vr, size_t n, const void* values, size_t n_values)
{
    if (!arrays_given(c, function, vr, n, values)) return 0;
    if (n_values == n) return 1;
    refuse_call(c, "%s: %zu values for %zu value references (every variable of this FMU is a scalar); nothing done",
                function, n_values, n);
    return 0;
}

#define GETTER(Name, Type, TypeChar, Convert, Sentinel, SentinelText)                             \
    fmi3Status fmi3Get##Name(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, Type value[], \
                             size_t n_values)                                                     \
    {                                                                                             \
        Instance* c = (Instance*)instance;                                                        \
        if (!c) return fmi3Error;                                                                 \
        if (!counts_match(c, __func__, vr, n, value, n_values)) return fmi3Error;                 \
        fmi3Status status = fmi3OK;                                                               \
        for (size_t i = 0; i < n; i++) {                                                          \
            double x_ = 0.0;                                                                      \
            if (TypeChar == 'R' && vr[i] == V4_TIME_VR) {                                         \
                x_ = current_time(c);                                                             \
            } else if (!get_checked(c, __func__, vr[i], TypeChar, "returned " SentinelText, &x_)) { \
                value[i] = Sentinel; status = fmi3Error; continue;                                \
            }                                                                                     \
            value[i] = Convert;                                                                   \
        }                                                                                         \
        return status;                                                                            \
    }
GETTER(Float64, fmi3Float64, 'R', x_, NAN, "nan")
GETTER(Int32, fmi3Int32, 'I', (fmi3Int32)x_, 0, "0")
GETTER(Boolean, fmi3Boolean, 'B', x_ != 0.0, false, "False")

#define SETTER(Name, Type, TypeChar, Convert)                                                     \
    fmi3Status fmi3Set##Name(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, const Type value[], \
                             size_t n_values)                                                     \
    {                                                                                             \
        Instance* c = (Instance*)instance;                                                        \
        if (!c) return fmi3Error;                                                                 \
        if (!counts_match(c, __func__, vr, n, value, n_values)) return fmi3Error;                 \
        fmi3Status status = fmi3OK;                                                               \
        for (size_t i = 0; i < n; i++) {                                                          \
            if (TypeChar == 'R' && vr[i] == V4_TIME_VR) {                                         \
                refuse_call(c, "%s: time (value reference %u) is the independent variable and cannot be set; " \
                            "nothing set", __func__, (unsigned)vr[i]);                            \
                status = fmi3Error;                                                               \
            } else if (!set_checked(c, __func__, vr[i], TypeChar, Convert)) {                     \
                status = fmi3Error;                                                               \
            }                                                                                     \
        }                                                                                         \
        return status;                                                                            \
    }
SETTER(Float64, fmi3Float64, 'R', value[i])
SETTER(Int32, fmi3Int32, 'I', (double)value[i])
SETTER(Boolean, fmi3Boolean, 'B', value[i] ? 1.0 : 0.0)

/* the types this FMU has no variable of: any value reference is refused (as an unknown type) */
static fmi3Status no_variables(fmi3Instance instance, const char* function, const char* type,
                               const fmi3ValueReference vr[], size_t n)
{
    Instance* c = (Instance*)instance;
    if (!c) return fmi3Error;
    if (n == 0) return fmi3OK;
    refuse_call(c, "%s: this FMU has no %s variables (value reference %u%s); nothing done", function, type,
                vr ? (unsigned)vr[0] : 0u, n > 1 ? ", ..." : "");
    return fmi3Error;
}

#define NO_VARIABLES(Name, Type)                                                                  \
    fmi3Status fmi3Get##Name(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, Type value[], \
                             size_t n_values)                                                     \
    {                                                                                             \
        (void)value; (void)n_values;                                                              \
        return no_variables(instance, __func__, #Name, vr, n);                                    \
    }                                                                                             \
    fmi3Status fmi3Set##Name(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, const Type value[], \
                             size_t n_values)                                                     \
    {                                                                                             \
        (void)value; (void)n_values;                                                              \
        return no_variables(instance, __func__, #Name, vr, n);                                    \
    }
NO_VARIABLES(Float32, fmi3Float32)
NO_VARIABLES(Int8, fmi3Int8)
NO_VARIABLES(UInt8, fmi3UInt8)
NO_VARIABLES(Int16, fmi3Int16)
NO_VARIABLES(UInt16, fmi3UInt16)
NO_VARIABLES(UInt32, fmi3UInt32)
NO_VARIABLES(Int64, fmi3Int64)
NO_VARIABLES(UInt64, fmi3UInt64)
NO_VARIABLES(String, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, size_t sizes[],
                         fmi3Binary values[], size_t n_values)
{
    (void)sizes; (void)values; (void)n_values;
    return no_variables(instance, __func__, "Binary", vr, n);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, const size_t sizes[],
                         const fmi3Binary values[], size_t n_values)
{
    (void)sizes; (void)values; (void)n_values;
    return no_variables(instance, __func__, "Binary", vr, n);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, fmi3Clock values[])
{
    (void)values;
    return no_variables(instance, __func__, "Clock", vr, n);
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, const fmi3Clock values[])
{
    (void)values;
    return no_variables(instance, __func__, "Clock", vr, n);
}

/* ---- stepping ---------------------------------------------------------------------------------- */
fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 t, fmi3Float64 h, fmi3Boolean no_prior_state,
                      fmi3Boolean* event_handling_needed, fmi3Boolean* terminate_simulation, fmi3Boolean* early_return,
                      fmi3Float64* last_successful_time)
{
    Instance* c = (Instance*)instance;
    (void)no_prior_state;
    if (!c) return fmi3Error;
    int status = do_step(c, t, h);
    if (event_handling_needed) *event_handling_needed = false;
    if (early_return) *early_return = false;
    /* after a discarded step the FMU asks to end the simulation (as fmi2Terminated in FMI 2.0); a
     * master that removes the cause (a valid value, an FMU state, fmi3Reset) may go on */
    if (terminate_simulation) *terminate_simulation = c->state.discarded != 0;
    if (last_successful_time) *last_successful_time = current_time(c);
    return (fmi3Status)status;
}

/* ---- FMU state (fmi_common.c: a restored state is validated like set values) ------------------- */
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState* out)
{
    Instance* c = (Instance*)instance;
    CHECK_MODE(c, ANY);
    return (fmi3Status)get_state(c, __func__, out);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState state)
{
    Instance* c = (Instance*)instance;
    CHECK_MODE(c, ANY);
    return (fmi3Status)set_state(c, __func__, state);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState* state)
{
    Instance* c = (Instance*)instance;
    CHECK_MODE(c, ANY);
    free_state(c, state);
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState state, size_t* size)
{
    Instance* c = (Instance*)instance;
    CHECK_MODE(c, ANY);
    return (fmi3Status)serialized_state_size(c, __func__, state, size);
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState state, fmi3Byte data[], size_t size)
{
    Instance* c = (Instance*)instance;
    CHECK_MODE(c, ANY);
    return (fmi3Status)serialize_state(c, __func__, state, data, size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte data[], size_t size, fmi3FMUState* out)
{
    Instance* c = (Instance*)instance;
    CHECK_MODE(c, ANY);
    return (fmi3Status)deserialize_state(c, __func__, data, size, out);
}

/* ---- what this FMU does not provide ------------------------------------------------------------ */
static fmi3Status not_provided(fmi3Instance instance, const char* function, const char* why)
{
    Instance* c = (Instance*)instance;
    CHECK_MODE(c, ANY);
    logf_(c, V4_ERROR, "%s: %s", function, why);
    return fmi3Error;
}

#define NO_EVENTS "this FMU has no event mode (hasEventMode=\"false\")"
#define CS_ONLY "a Model Exchange function; this FMU supports co-simulation only"
#define NO_CLOCKS "this FMU has no clocks"

#if defined(__GNUC__)
#pragma GCC diagnostic ignored "-Wunused-parameter"
#endif
fmi3Status fmi3EnterEventMode(fmi3Instance instance) { return not_provided(instance, __func__, NO_EVENTS); }
fmi3Status fmi3EnterStepMode(fmi3Instance instance) { return not_provided(instance, __func__, NO_EVENTS); }
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean* update, fmi3Boolean* terminate_simulation,
                                    fmi3Boolean* nominals, fmi3Boolean* values, fmi3Boolean* next_defined,
                                    fmi3Float64* next_time)
{ return not_provided(instance, __func__, NO_EVENTS); }
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) { return not_provided(instance, __func__, NO_EVENTS); }
fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance)
{ return not_provided(instance, __func__, "this FMU has no structural parameters"); }
fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance)
{ return not_provided(instance, __func__, "this FMU has no structural parameters"); }
fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference vr, size_t* n)
{ return not_provided(instance, __func__, "the dependencies are those of modelDescription.xml (ModelStructure)"); }
fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent, size_t element_dependent[],
                                       fmi3ValueReference independents[], size_t element_independents[],
                                       fmi3DependencyKind kinds[], size_t n)
{ return not_provided(instance, __func__, "the dependencies are those of modelDescription.xml (ModelStructure)"); }
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nu,
                                        const fmi3ValueReference knowns[], size_t nk, const fmi3Float64 seed[],
                                        size_t ns, fmi3Float64 sensitivity[], size_t nsens)
{ return not_provided(instance, __func__, "not provided (providesDirectionalDerivatives is false)"); }
fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nu,
                                    const fmi3ValueReference knowns[], size_t nk, const fmi3Float64 seed[], size_t ns,
                                    fmi3Float64 sensitivity[], size_t nsens)
{ return not_provided(instance, __func__, "not provided (providesAdjointDerivatives is false)"); }
fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                    const fmi3Int32 orders[], fmi3Float64 values[], size_t n_values)
{ return not_provided(instance, __func__, "this FMU provides no output derivatives (maxOutputDerivativeOrder 0)"); }
fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[])
{ return not_provided(instance, __func__, NO_CLOCKS); }
fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, fmi3UInt64 counters[],
                                   fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[])
{ return not_provided(instance, __func__, NO_CLOCKS); }
fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, fmi3Float64 shifts[])
{ return not_provided(instance, __func__, NO_CLOCKS); }
fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, fmi3UInt64 counters[],
                                fmi3UInt64 resolutions[])
{ return not_provided(instance, __func__, NO_CLOCKS); }
fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                  const fmi3Float64 intervals[])
{ return not_provided(instance, __func__, NO_CLOCKS); }
fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{ return not_provided(instance, __func__, NO_CLOCKS); }
fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t n, const fmi3Float64 shifts[])
{ return not_provided(instance, __func__, NO_CLOCKS); }
fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{ return not_provided(instance, __func__, NO_CLOCKS); }
fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clock, fmi3Float64 time)
{ return not_provided(instance, __func__, NO_CLOCKS); }
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) { return not_provided(instance, __func__, CS_ONLY); }
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean no_prior_state, fmi3Boolean* enter_event_mode,
                                       fmi3Boolean* terminate_simulation)
{ return not_provided(instance, __func__, CS_ONLY); }
fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) { return not_provided(instance, __func__, CS_ONLY); }
fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 x[], size_t n)
{ return not_provided(instance, __func__, CS_ONLY); }
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[], size_t n)
{ return not_provided(instance, __func__, CS_ONLY); }
fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 indicators[], size_t n)
{ return not_provided(instance, __func__, CS_ONLY); }
fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 x[], size_t n)
{ return not_provided(instance, __func__, CS_ONLY); }
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t n)
{ return not_provided(instance, __func__, CS_ONLY); }
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t* n) { return not_provided(instance, __func__, CS_ONLY); }
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t* n) { return not_provided(instance, __func__, CS_ONLY); }
