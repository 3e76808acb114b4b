/* The model side of Vehicle4WD's native FMI layers, shared by the FMI 2.0 layer
 * (fmi2_vehicle4wd.c) and the FMI 3.0 layer (fmi3_vehicle4wd.c): the instance and its FMU state,
 * value checks and refusal messages, the parameter checks, the FMI modes, stepping the kernel
 * (kernel.c, included here) and the validation of restored FMU states. Each layer includes this
 * file once, after defining
 *   V4_API                "fmi2" or "fmi3": the prefix of function names in messages,
 *   V4_TYPE_REAL, V4_TYPE_INTEGER   its names of the Real and Integer types ("Real" / "Float64" ...),
 *   V4Callbacks           a struct with allocateMemory(n, size) and freeMemory(p) members and
 *                         whatever its logger needs,
 * and declaring   static void host_log(struct Instance*, int status, const char* category,
 *                                      const char* text);
 * (the message to the host's logger). Statuses are the V4_* values below, which are those of
 * fmi2Status and fmi3Status alike. Not a translation unit of its own.
 */
#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#elif defined(__GNUC__)
#pragma GCC optimize("fp-contract=off")
#endif

#include <math.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "v4_fmi_common.h"     /* log categories, CRC-32 (shared with the pythonfmu FMUs' loader) */

#define V4_VARIABLE_TABLE
#include "kernel.c"

/* statuses: the values of fmi2Status and fmi3Status alike */
#define V4_OK 0
#define V4_WARNING 1
#define V4_DISCARD 2
#define V4_ERROR 3
#define V4_FATAL 4

#define NVALUES (V4_NPARAMS + V4_NINPUTS)     /* value references of parameters and inputs */
#define MSG 512
#define PENDING 4096                          /* messages of refused calls, "; "-joined */
#define LONG_MSG (PENDING + 4 * MSG)          /* a step's combined message: never cut below PENDING */
#define STATE_MAGIC 0x56345744u               /* "V4WD" */
#define STATE_VERSION 3u                      /* 2: a CRC-32 of the state in the header; 3: the identity */
/* what a serialized state carries besides its format: the FMU it belongs to (another FMU's state,
 * the other edition's included, is refused by name) */
#define STATE_IDENTITY V4_MODEL_IDENTIFIER " FMI " V4_FMI_VERSION " " V4_GUID
#define IDENTITY_SIZE 128

typedef enum { MODE_INSTANTIATED, MODE_INITIALIZATION, MODE_STEP, MODE_TERMINATED } Mode;
static const char* const MODE_NAMES[] = {"instantiated", "initialization mode", "step mode", "terminated"};
/* vehicle4wd/slave.py: MAX_COMMUNICATION_STEP, the largest communication step (s) */
static const double MAX_COMMUNICATION_STEP = 1000.0;
static const double MAX_START_TIME = 1e9;     /* slave.MAX_START_TIME */

/* why a value was refused (the message is rebuilt from this, so the state stays small) */
typedef enum { OK_VALUE, NOT_FINITE, OUT_OF_RANGE, IS_OUTPUT, FIXED, TERMINATED, NOT_BOOLEAN } Refusal;

typedef struct {
    uint32_t order;            /* 0: not refused; else the order of refusal (first one is reported) */
    int32_t kind;              /* Refusal */
    double value;
} Refused;

/* Everything an FMU state saves: a plain struct, copied with memcpy. */
typedef struct {
    int32_t mode;
    int32_t initialized;       /* sim runs (after ExitInitializationMode) */
    int32_t outputs_current;   /* sim.outputs belong to the current values */
    int32_t init_failed;       /* the parameters were inconsistent: init_error says why */
    int32_t failed;            /* a step failed in the physics: failure says why */
    int32_t discarded;         /* the last DoStep returned Discard (the FMU asks to terminate) */
    uint32_t next_order;
    double start_time;
    double values[NVALUES];    /* parameters and inputs, parameters.VARIABLES order, as doubles */
    Refused refused[V4_NVARIABLES];
    char init_error[MSG + 32];
    char failure[MSG + 160];
    char pending[PENDING];     /* messages of refused calls, "; "-joined, reported by the next step */
    V4Sim sim;
} State;

typedef struct {
    uint32_t magic, version, size, crc;   /* crc: CRC-32 (zlib's) of the identity and the state */
    char identity[IDENTITY_SIZE];         /* STATE_IDENTITY, NUL-padded */
    State state;
} SerializedState;
typedef char identity_fits[sizeof STATE_IDENTITY <= IDENTITY_SIZE ? 1 : -1];
#define CRC_START offsetof(SerializedState, identity)   /* the CRC-32 covers the identity and the state */

typedef struct Instance {
    V4Callbacks cb;            /* the layer's callbacks (logger, allocateMemory, freeMemory) */
    char* name;
    int logging_on;
    V4Params params;           /* derived from state.values by v4_setup (never saved: re-derived) */
    State state;
    V4Sim scratch;             /* the simulator before a step, to restore on failure (its first V4_SIM_SAVED
                                  bytes: the steering queue's entries are only appended behind its count) */
    char msg[MSG], text[LONG_MSG + 64], step_msg[LONG_MSG];
} Instance;

/* ---- logging --------------------------------------------------------------------------------- */
static void logf_(Instance* c, int status, const char* fmt, ...)
{
    if (status < V4_WARNING && !c->logging_on) return;
    va_list args;
    va_start(args, fmt);
    vsnprintf(c->text, sizeof c->text, fmt, args);
    va_end(args);
    host_log(c, status, v4_log_category(status), c->text);
}

/* ---- numbers as Python prints them (repr), so messages equal the pythonfmu FMU's -------------- */
static void py_repr(double x, char* out, size_t n)
{
    if (isnan(x)) { snprintf(out, n, "nan"); return; }
    if (isinf(x)) { snprintf(out, n, x > 0 ? "inf" : "-inf"); return; }
    char buf[40], digits[24], text[48];
    int prec;
    for (prec = 1; prec < 17; prec++) {         /* the shortest digits that round-trip */
        snprintf(buf, sizeof buf, "%.*e", prec - 1, x);
        if (strtod(buf, NULL) == x) break;
    }
    snprintf(buf, sizeof buf, "%.*e", prec - 1, x);
    const char* p = buf;
    int neg = *p == '-', nd = 0, k = 0;
    if (neg) p++;
    for (; *p && *p != 'e'; p++)
        if (*p != '.') digits[nd++] = *p;
    int exponent = atoi(p + 1);
    while (nd > 1 && digits[nd - 1] == '0') nd--;
    int decpt = exponent + 1;                    /* x = 0.d1d2... * 10^decpt */
    if (neg) text[k++] = '-';
    if (decpt <= -4 || decpt > 16) {             /* Python's repr switches to an exponent here */
        text[k++] = digits[0];
        if (nd > 1) { text[k++] = '.'; for (int i = 1; i < nd; i++) text[k++] = digits[i]; }
        k += snprintf(text + k, sizeof text - k, "e%c%02d", exponent < 0 ? '-' : '+', abs(exponent));
    } else if (decpt <= 0) {                     /* 0.000ddd */
        text[k++] = '0'; text[k++] = '.';
        for (int i = 0; i < -decpt; i++) text[k++] = '0';
        for (int i = 0; i < nd; i++) text[k++] = digits[i];
    } else {                                     /* ddd.ddd, or ddd00.0 */
        for (int i = 0; i < decpt; i++) text[k++] = i < nd ? digits[i] : '0';
        text[k++] = '.';
        if (decpt >= nd) text[k++] = '0';
        for (int i = decpt; i < nd; i++) text[k++] = digits[i];
    }
    text[k] = '\0';
    snprintf(out, n, "%s", text);
}

static void number_text(const V4Variable* v, double x, char* out, size_t n)
{
    if (v->type == 'I' && isfinite(x) && x == floor(x)) snprintf(out, n, "%.0f", x);
    else py_repr(x, out, n);
}

/* ---- values: the checks of parameters.check_value -------------------------------------------- */
static Refusal check_value(const V4Variable* v, double x)
{
    if (v->type == 'R' && !isfinite(x)) return NOT_FINITE;
    if (v->type == 'B' && x != 0.0 && x != 1.0) return NOT_BOOLEAN;   /* an fmi2Boolean other than 0 or 1 */
    if (v->has_range && !(v->min <= x && x <= v->max)) return OUT_OF_RANGE;
    return OK_VALUE;
}

static void refusal_text(const V4Variable* v, Refusal kind, double x, char* out, size_t n)
{
    char value[40], lo[40], hi[40];
    number_text(v, x, value, sizeof value);
    number_text(v, v->min, lo, sizeof lo);
    number_text(v, v->max, hi, sizeof hi);
    int plain = v->unit[0] == '\0' || strcmp(v->unit, "1") == 0;
    switch (kind) {
    case NOT_FINITE:
        snprintf(out, n, "%s = %s is not a finite number; allowed range [%s, %s] %s", v->name, value, lo, hi,
                 v->unit[0] ? v->unit : "None");
        break;
    case OUT_OF_RANGE:
        snprintf(out, n, "%s = %s is outside the allowed range [%s, %s]%s%s", v->name, value, lo, hi,
                 plain ? "" : " ", plain ? "" : v->unit);
        break;
    case IS_OUTPUT: snprintf(out, n, "%s is an output and cannot be set", v->name); break;
    case FIXED: snprintf(out, n, "%s is a fixed parameter and cannot change after initialization", v->name); break;
    case TERMINATED: snprintf(out, n, "%s cannot be set after " V4_API "Terminate", v->name); break;
    case NOT_BOOLEAN: snprintf(out, n, "%s = %.0f is not a Boolean", v->name, x); break;   /* parameters.check_value */
    default: snprintf(out, n, "%s: no error", v->name);
    }
}

static void append_pending(Instance* c, const char* text)
{
    char* pending = c->state.pending;
    size_t used = strlen(pending);
    snprintf(pending + used, sizeof c->state.pending - used, "%s%s", used ? "; " : "", text);
}

static void refuse(Instance* c, uint32_t vr, Refusal kind, double x)
{
    Refused* r = &c->state.refused[vr];
    if (kind == IS_OUTPUT || kind == FIXED || kind == TERMINATED) {
        /* a write that can never be valid: reported once, by the next step (fmi_access.TableSlave) */
        refusal_text(&V4_VARIABLES[vr], kind, x, c->msg, sizeof c->msg);
        append_pending(c, c->msg);
        logf_(c, V4_ERROR, "%s (value refused)", c->msg);
        return;
    }
    if (!r->order) r->order = ++c->state.next_order;   /* like a dict: keeps its first position */
    r->kind = kind;
    r->value = x;
    refusal_text(&V4_VARIABLES[vr], kind, x, c->msg, sizeof c->msg);
    logf_(c, V4_ERROR, "%s (value refused)", c->msg);
}

/* the message of the first refusal still standing, or NULL */
static const char* first_refusal(Instance* c)
{
    const Refused* best = NULL;
    uint32_t vr = 0;
    if (!c->state.next_order) return NULL;    /* nothing was ever refused (every step asks: skip the table) */
    for (uint32_t i = 0; i < V4_NVARIABLES; i++) {
        const Refused* r = &c->state.refused[i];
        if (r->order && (!best || r->order < best->order)) { best = r; vr = i; }
    }
    if (!best) return NULL;
    refusal_text(&V4_VARIABLES[vr], (Refusal)best->kind, best->value, c->msg, sizeof c->msg);
    return c->msg;
}

static void set_value(Instance* c, uint32_t vr, double x)
{
    const V4Variable* v = &V4_VARIABLES[vr];
    if (v->causality == 'o') { refuse(c, vr, IS_OUTPUT, x); return; }
    if (c->state.mode == MODE_TERMINATED) { refuse(c, vr, TERMINATED, x); return; }
    if (v->causality == 'p' && c->state.mode == MODE_STEP) { refuse(c, vr, FIXED, x); return; }
    Refusal kind = check_value(v, x);
    if (kind != OK_VALUE) { refuse(c, vr, kind, x); return; }
    c->state.refused[vr].order = 0;
    c->state.values[vr] = x;
    /* before step mode the outputs are those of the start values (parameters and inputs): the
     * initial unknowns follow every start value set (ModelStructure/InitialUnknowns) */
    if (c->state.mode != MODE_STEP) c->state.outputs_current = 0;
}

/* a call that could not apply: logged now, reported once by the next DoStep */
static void refuse_call(Instance* c, const char* fmt, ...)
{
    char text[LONG_MSG];
    va_list args;
    va_start(args, fmt);
    vsnprintf(text, sizeof text, fmt, args);
    va_end(args);
    append_pending(c, text);
    logf_(c, V4_ERROR, "%s", text);
}

/* ---- life cycle -------------------------------------------------------------------------------- */
static void reset_state(Instance* c)
{
    memset(&c->state, 0, sizeof c->state);
    c->state.mode = MODE_INSTANTIATED;
    for (int i = 0; i < NVALUES; i++) c->state.values[i] = V4_VARIABLES[i].start;
}

/* ---- combinations of in-range parameters the model cannot run (vehicle4wd/limits.py) ------------ */
static const double MAX_FRICTION_RATIO = 2.0;   /* limits.MAX_FRICTION_RATIO */

/* 0 if the parameter values can run, else 1 with the message of limits.check_parameters */
static int check_parameters(const double* v, char* out, size_t n)
{
    char a[40], b[40], c0[40], c1[40], lo[40], hi[40];
    double ratio = v[V4_P_PEAK_FORCE] / v[V4_P_RATED_LOAD];
    if (ratio > MAX_FRICTION_RATIO) {
        py_repr(v[V4_P_PEAK_FORCE], a, sizeof a); py_repr(v[V4_P_RATED_LOAD], b, sizeof b);
        py_repr(MAX_FRICTION_RATIO, c0, sizeof c0);
        snprintf(out, n, "friction ratio peak_force / rated_load = %s / %s = %.6g exceeds %s", a, b, ratio, c0);
        return 1;
    }
    /* the tables are extrapolated from their first segment down to speed ratio MIN_SPEED_RATIO */
    double phi0 = v[V4_P_TC_SPEED_RATIO_1], phi1 = v[V4_P_TC_SPEED_RATIO_2];
    const int first[2] = {V4_P_TC_CAPACITY_FACTOR_1, V4_P_TC_TORQUE_RATIO_1};
    for (int k = 0; k < 2; k++) {
        const V4Variable* var = &V4_VARIABLES[first[k]];
        double v0 = v[first[k]], v1 = v[first[k] + 1];
        double x = phi1 > phi0 ? v0 + (v1 - v0) * (MIN_SPEED_RATIO - phi0) / (phi1 - phi0) : v0;
        if (!(var->min <= x && x <= var->max)) {
            py_repr(v0, a, sizeof a); py_repr(v1, b, sizeof b); py_repr(phi0, c0, sizeof c0); py_repr(phi1, c1, sizeof c1);
            py_repr(var->min, lo, sizeof lo); py_repr(var->max, hi, sizeof hi);
            char ms[40];
            py_repr(MIN_SPEED_RATIO, ms, sizeof ms);
            snprintf(out, n, "%s = %s, %s = %s with tc_speed_ratio_1 = %s, tc_speed_ratio_2 = %s extrapolate to %.6g "
                     "at speed ratio %s (allowed [%s, %s]): make the first table segment less steep",
                     var->name, a, V4_VARIABLES[first[k] + 1].name, b, c0, c1, x, ms, lo, hi);
            return 1;
        }
    }
    return 0;
}

/* the simulator built from the current values; on inconsistent values init_failed is set and the
 * outputs are zero (as the pythonfmu FMU's) */
static void build(Instance* c)
{
    State* s = &c->state;
    s->init_failed = 0;
    if (check_parameters(s->values, c->msg, MSG) || v4_setup(&c->params, s->values, c->msg, MSG)
        || v4_init(&c->params, &s->sim, s->values + V4_NPARAMS, s->start_time, c->msg, MSG)) {
        s->init_failed = 1;
        snprintf(s->init_error, sizeof s->init_error, "invalid parameters: %s", c->msg);
        memset(&s->sim, 0, sizeof s->sim);
    }
    s->outputs_current = 1;
}

static int allowed(Instance* c, const char* function, unsigned modes)
{
    if (!c) return 0;
    if (modes & (1u << c->state.mode)) return 1;
    char names[96] = "";
    for (int m = MODE_INSTANTIATED; m <= MODE_TERMINATED; m++)
        if (modes & (1u << m)) snprintf(names + strlen(names), sizeof names - strlen(names), "%s%s", names[0] ? ", " : "", MODE_NAMES[m]);
    refuse_call(c, "%s refused in %s (allowed in: %s)", function, MODE_NAMES[c->state.mode], names);
    return 0;
}

#define M(x) (1u << (x))
#define ANY (M(MODE_INSTANTIATED) | M(MODE_INITIALIZATION) | M(MODE_STEP) | M(MODE_TERMINATED))
#define CHECK_MODE(c, modes) do { if (!allowed((c), __func__, (modes))) return V4_ERROR; } while (0)

/* ---- getters and setters ------------------------------------------------------------------------ */
static const char* type_name(char type)
{
    return type == 'R' ? V4_TYPE_REAL : type == 'I' ? V4_TYPE_INTEGER : type == 'B' ? "Boolean" : "String";
}

/* 1 if vr is a variable of this type; else the call is refused (logged, reported by the next step) */
static int typed_ref(Instance* c, const char* function, uint32_t vr, char type, const char* what)
{
    if (vr < V4_NVARIABLES && V4_VARIABLES[vr].type == type) return 1;
    if (vr >= V4_NVARIABLES)
        refuse_call(c, "%s: unknown value reference %u (this FMU has 0 ... %d); %s", function, (unsigned)vr,
                    V4_NVARIABLES - 1, what);
    else
        refuse_call(c, "%s: value reference %u is %s, of type %s, not %s; %s", function, (unsigned)vr,
                    V4_VARIABLES[vr].name, type_name(V4_VARIABLES[vr].type), type_name(type), what);
    return 0;
}

static int arrays_given(Instance* c, const char* function, const void* vr, size_t n, const void* values)
{
    if (n == 0 || (vr && values)) return 1;
    refuse_call(c, "%s: NULL value reference or value array", function);
    return 0;
}

static double get_value(Instance* c, uint32_t vr)
{
    if (vr < NVALUES) return c->state.values[vr];
    if (!c->state.outputs_current) build(c);      /* start outputs, before initialization */
    return c->state.sim.outputs[vr - NVALUES];
}

/* ---- stepping ---------------------------------------------------------------------------------- */
static int close_times(double a, double b)     /* math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-12) */
{
    double d = fabs(a - b), m = fabs(a) > fabs(b) ? fabs(a) : fabs(b);
    return a == b || d <= (1e-12 * m > 1e-12 ? 1e-12 * m : 1e-12);
}

/* the simulator's time; the start time when there is none (terminated before, or after a refused,
 * initialization), as the pythonfmu FMU (LastSuccessfulTime) */
static double current_time(const Instance* c)
{
    return c->state.initialized ? c->state.sim.time : c->state.start_time;
}

/* why a step from t of size h cannot be taken (NULL if it can), in c->step_msg; takes the pending
 * messages of refused calls (the checks and texts of vehicle4wd/slave.py) */
static const char* step_problem(Instance* c, double t, double h)
{
    State* s = &c->state;
    char* out = c->step_msg;
    char a[40], b[40];
    if (s->mode != MODE_STEP) {
        if (s->mode == MODE_TERMINATED) snprintf(out, MSG, V4_API "DoStep called after " V4_API "Terminate");
        else snprintf(out, MSG, V4_API "DoStep called before initialization (%s; call " V4_API "ExitInitializationMode first)",
                      MODE_NAMES[s->mode]);
        return out;
    }
    const char* parts[4] = {s->pending[0] ? s->pending : NULL, s->init_failed ? s->init_error : NULL,
                            s->failed ? s->failure : NULL, NULL};
    char refusal[MSG];
    const char* first = first_refusal(c);      /* writes c->msg: copy it */
    if (first) { snprintf(refusal, sizeof refusal, "%s", first); parts[3] = refusal; }
    out[0] = '\0';
    for (int i = 0; i < 4; i++)
        if (parts[i]) snprintf(out + strlen(out), LONG_MSG - strlen(out), "%s%s", out[0] ? "; " : "", parts[i]);
    s->pending[0] = '\0';
    if (out[0]) return out;
    if (!(isfinite(h) && 0.0 < h && h <= MAX_COMMUNICATION_STEP)) {
        py_repr(h, a, sizeof a); py_repr(MAX_COMMUNICATION_STEP, b, sizeof b);
        snprintf(out, MSG, "communication step size %s s must be finite, > 0 and <= %s s (this FMU's limit)", a, b);
        return out;
    }
    if (!isfinite(t)) { py_repr(t, a, sizeof a); snprintf(out, MSG, "communication point %s is not finite", a); return out; }
    if (!close_times(t, s->sim.time)) {
        py_repr(s->sim.time, a, sizeof a);
        snprintf(out, MSG, "the FMU is at t = %s (restore an FMU state to go back in time)", a);
        return out;
    }
    if (t + h == t) {
        py_repr(h, a, sizeof a); py_repr(t, b, sizeof b);
        snprintf(out, MSG, "communication step size %s s is below the time resolution at t = %s", a, b);
        return out;
    }
    return NULL;
}

/* ---- FMU state ------------------------------------------------------------------------------------ */
/* A restored state is checked like set values: every value in its range, a valid mode and refusal
 * table, finite times; and its simulator must be one the kernel can step (finite, h > 0). */
static int validate_state(const State* s, V4Params* params, char* why, size_t n)
{
    if (s->mode < MODE_INSTANTIATED || s->mode > MODE_TERMINATED) { snprintf(why, n, "unknown FMI mode %d", (int)s->mode); return 0; }
    if (!(fabs(s->start_time) <= MAX_START_TIME)) {            /* as set: vehicle4wd_fmi_access._validated_common */
        char t[40];
        py_repr(s->start_time, t, sizeof t);
        snprintf(why, n, "start time %s is not a number in [-1e+09, 1e+09] s", t);
        return 0;
    }
    for (int i = 0; i < NVALUES; i++) {
        const V4Variable* v = &V4_VARIABLES[i];
        double x = s->values[i];
        Refusal kind = check_value(v, x);
        if (kind != OK_VALUE) { refusal_text(v, kind, x, why, n); return 0; }
        if ((v->type == 'I' && x != floor(x)) || (v->type == 'B' && x != 0.0 && x != 1.0)) {
            snprintf(why, n, "%s is not of type %s", v->name, type_name(v->type)); return 0;
        }
    }
    for (int i = 0; i < V4_NVARIABLES; i++)
        if (s->refused[i].order > s->next_order || s->refused[i].kind < OK_VALUE || s->refused[i].kind > NOT_BOOLEAN) {
            snprintf(why, n, "malformed refused-value table"); return 0;
        }
    if (!memchr(s->init_error, '\0', sizeof s->init_error) || !memchr(s->failure, '\0', sizeof s->failure)
        || !memchr(s->pending, '\0', sizeof s->pending)) {
        snprintf(why, n, "malformed messages"); return 0;
    }
    /* a simulator in step mode (unless the parameters were refused), none before; a state
     * terminated before (or after a refused) initialization has none either */
    int needed = s->mode == MODE_STEP && !s->init_failed;
    int allowed_sim = (s->mode == MODE_STEP || s->mode == MODE_TERMINATED) && !s->init_failed;
    if ((s->initialized != 0 && s->initialized != 1) || (needed && !s->initialized) || (s->initialized && !allowed_sim)) {
        snprintf(why, n, "a state in %s %s simulator state", MODE_NAMES[s->mode], needed ? "needs" : "has no");
        return 0;
    }
    if (s->initialized) {
        if (check_parameters(s->values, why, n) || v4_setup(params, s->values, why, (int)n)) return 0;
        const V4Sim* sim = &s->sim;
        int finite = isfinite(sim->time) && isfinite(sim->t1) && isfinite(sim->h) && sim->h > 0.0;
        for (int i = 0; finite && i < NS; i++) finite = isfinite(sim->state[i]) && isfinite(sim->y1[i]) && isfinite(sim->k1[i]);
        for (int i = 0; finite && i < V4_NINPUTS; i++) finite = isfinite(sim->inputs[i]);
        for (int i = 0; finite && i < V4_NOUTPUTS; i++) finite = isfinite(sim->outputs[i]);
        if (!finite) { snprintf(why, n, "invalid simulator state: a non-finite value or a step size <= 0"); return 0; }
        /* as kernel.CompiledSimulator.restore: flags, the last step, times in order (with the slack
         * of state_check.integrator: the integrator lands on a communication point up to a relative
         * rounding, and a first step of h <= 1e-13 ends within it without an integrator step), held
         * inputs in their ranges and the quantities the kernel derives from them */
        double slack = 1e-9 * (1.0 + fabs(sim->time));
        int ok = (sim->has_step == 0 || sim->has_step == 1) && (sim->inputs_held == 0 || sim->inputs_held == 1)
                 && sim->steps >= 0.0 && sim->rejected >= 0.0;
        for (int i = 0; ok && sim->has_step && i < NS; i++) {
            ok = isfinite(sim->y0[i]);
            for (int k = 0; ok && k < 7; k++) ok = isfinite(sim->stages[k][i]);
        }
        if (ok && sim->has_step)
            ok = isfinite(sim->t0) && sim->t0 < sim->t1 && sim->t0 - slack <= sim->time && sim->time <= sim->t1 + slack;
        else if (ok)
            ok = fabs(sim->t1 - sim->time) <= slack;
        for (int i = 0; ok && i < V4_NINPUTS; i++)
            ok = check_value(&V4_VARIABLES[V4_NPARAMS + i], sim->inputs[i]) == OK_VALUE;
        if (!ok) { snprintf(why, n, "invalid simulator state: flags, integrator step or held inputs"); return 0; }
        if (v4_check_sim(params, sim, why, (int)n)) return 0;
    }
    return 1;
}

/* ---- the shared bodies of the FMI functions ----------------------------------------------------- */
/* a new instance with the start values (NULL without memory); the layer has checked its arguments */
static Instance* new_instance(const V4Callbacks* cb, const char* name, int logging_on)
{
    Instance* c = (Instance*)cb->allocateMemory(1, sizeof(Instance));
    if (!c) return NULL;
    c->name = (char*)cb->allocateMemory(strlen(name) + 1, 1);
    if (!c->name) { cb->freeMemory(c); return NULL; }
    strcpy(c->name, name);
    c->cb = *cb;
    c->logging_on = logging_on;
    reset_state(c);
    return c;
}

static void free_instance(Instance* c)
{
    if (!c) return;
    void (*release)(void*) = c->cb.freeMemory;
    release(c->name);
    release(c);
}

/* SetDebugLogging: every category must be one of the modelDescription's */
static int set_debug_logging(Instance* c, const char* function, int on, size_t n, const char* const categories[])
{
    static const char* const known[] = {"logStatusWarning", "logStatusDiscard", "logStatusError",
                                        "logStatusFatal", "logAll"};
    for (size_t i = 0; i < n; i++) {
        int found = 0;
        for (size_t k = 0; k < sizeof known / sizeof *known; k++) found |= categories && categories[i]
                                                                           && strcmp(categories[i], known[k]) == 0;
        if (!found) {
            logf_(c, V4_ERROR, "%s: unknown log category %s", function, categories && categories[i] ? categories[i] : "(null)");
            return V4_ERROR;
        }
    }
    c->logging_on = on;
    return V4_OK;
}

/* the start (and stop) time of the experiment (fmi2SetupExperiment, fmi3EnterInitializationMode) */
static int setup_experiment(Instance* c, const char* function, double start_time, int stop_defined, double stop_time)
{
    char t0[40], t1[40];
    py_repr(start_time, t0, sizeof t0);
    if (!(fabs(start_time) <= MAX_START_TIME)) {             /* NaN fails the comparison */
        refuse_call(c, "%s: start time %s is not a number in [-1e+09, 1e+09] s; the FMU starts "
                    "at t = 0", function, t0);
        return V4_ERROR;
    }
    if (stop_defined && !(stop_time >= start_time)) {
        py_repr(stop_time, t1, sizeof t1);
        logf_(c, V4_ERROR, "%s: stop time %s before the start time %s ignored (this FMU does not "
              "use the stop time)", function, t1, t0);
    }
    c->state.start_time = start_time;
    c->state.outputs_current = 0;
    return V4_OK;
}

static void exit_initialization(Instance* c)
{
    c->state.mode = MODE_STEP;
    build(c);
    c->state.initialized = !c->state.init_failed;
    if (c->state.init_failed) logf_(c, V4_ERROR, "%s", c->state.init_error);
}

static void terminate(Instance* c)
{
    if (c->state.mode == MODE_TERMINATED) logf_(c, V4_ERROR, V4_API "Terminate called twice");
    c->state.mode = MODE_TERMINATED;
}

/* the value of vr for a getter of `type` in *x; 0 (the call refused: logged, reported by the next
 * step) if vr is not a variable of that type */
static int get_checked(Instance* c, const char* function, uint32_t vr, char type, const char* sentinel_text, double* x)
{
    if (!typed_ref(c, function, vr, type, sentinel_text)) return 0;
    *x = get_value(c, vr);
    return 1;
}

/* a setter's value x for vr (already converted to double); 0 if vr is not a variable of that type */
static int set_checked(Instance* c, const char* function, uint32_t vr, char type, double x)
{
    if (!typed_ref(c, function, vr, type, "nothing set")) return 0;
    set_value(c, vr, x);
    return 1;
}

/* DoStep from t over h: V4_OK, or V4_DISCARD with the reason logged (the state unchanged) */
static int do_step(Instance* c, double t, double h)
{
    State* s = &c->state;
    char tt[40];                               /* t as Python prints it: formatted for messages only */
    const char* problem = step_problem(c, t, h);
    s->discarded = 1;
    if (problem) {
        py_repr(t, tt, sizeof tt);
        logf_(c, V4_ERROR, "step at t = %s refused: %s", tt, problem);
        /* outside step mode the call itself is illegal: fmi2Error (docs/reliability.md) */
        return s->mode == MODE_STEP ? V4_DISCARD : V4_ERROR;
    }
    if (v4_step(&c->params, &s->sim, s->values + V4_NPARAMS, t + h, &c->scratch, c->msg, MSG)) {
        /* the kernel leaves the simulator as it was: the master may retry (e.g. a shorter step) */
        py_repr(t, tt, sizeof tt);
        logf_(c, V4_ERROR, "step from t = %s failed in the physics: %s", tt, c->msg);
        return V4_DISCARD;
    }
    for (int i = 0; i < V4_NOUTPUTS; i++)
        if (!isfinite(s->sim.outputs[i])) {    /* the simulator has moved on: no later step can be trusted */
            memcpy(&s->sim, &c->scratch, V4_SIM_SAVED);   /* the outputs keep their last good values */
            s->failed = 1;
            py_repr(t, tt, sizeof tt);
            snprintf(s->failure, sizeof s->failure, "the step from t = %s gave non-finite outputs ['%s'] (restore "
                     "an FMU state or reset the instance to continue)", tt, V4_VARIABLES[NVALUES + i].name);
            logf_(c, V4_ERROR, "%s", s->failure);
            return V4_DISCARD;
        }
    s->discarded = 0;
    return V4_OK;
}

/* ---- FMU state: Get/Set/Free, (De)Serialize ------------------------------------------------------- */
static int get_state(Instance* c, const char* function, void** out)
{
    if (!out) { logf_(c, V4_ERROR, "%s: NULL state pointer", function); return V4_ERROR; }
    State* s = (State*)(*out ? *out : c->cb.allocateMemory(1, sizeof(State)));   /* reuse a given state */
    if (!s) { logf_(c, V4_ERROR, "%s: out of memory", function); return V4_ERROR; }
    memcpy(s, &c->state, sizeof *s);
    *out = s;
    return V4_OK;
}

static int set_state(Instance* c, const char* function, const void* state)
{
    if (!state) { logf_(c, V4_ERROR, "%s: NULL state", function); return V4_ERROR; }
    V4Params params;
    if (!validate_state((const State*)state, &params, c->msg, MSG)) {
        refuse_call(c, "%s refused: %s; the instance keeps its state", function, c->msg);
        return V4_ERROR;
    }
    memcpy(&c->state, state, sizeof c->state);
    if (c->state.initialized && !c->state.init_failed) c->params = params;
    else c->state.outputs_current = 0;          /* re-derived from the values when asked */
    return V4_OK;
}

static void free_state(Instance* c, void** state)
{
    if (state && *state) { c->cb.freeMemory(*state); *state = NULL; }
}

static int serialized_state_size(Instance* c, const char* function, const void* state, size_t* size)
{
    if (!state || !size) { logf_(c, V4_ERROR, "%s: NULL argument", function); return V4_ERROR; }
    *size = sizeof(SerializedState);
    return V4_OK;
}

static int serialize_state(Instance* c, const char* function, const void* state, uint8_t data[], size_t size)
{
    if (!state || !data || size < sizeof(SerializedState)) {
        logf_(c, V4_ERROR, "%s: needs a state and %zu bytes, got %zu", function, sizeof(SerializedState), size);
        return V4_ERROR;
    }
    char identity[IDENTITY_SIZE] = STATE_IDENTITY;
    memcpy(data + offsetof(SerializedState, identity), identity, sizeof identity);
    memcpy(data + offsetof(SerializedState, state), state, sizeof(State));
    uint32_t header[4] = {STATE_MAGIC, STATE_VERSION, (uint32_t)sizeof(SerializedState),
                          v4_crc32(data + CRC_START, sizeof(SerializedState) - CRC_START)};
    memcpy(data, header, sizeof header);
    return V4_OK;
}

static int deserialize_state(Instance* c, const char* function, const uint8_t data[], size_t size, void** out)
{
    if (!data || !out) { logf_(c, V4_ERROR, "%s: NULL argument", function); return V4_ERROR; }
    /* the checks and messages of the pythonfmu FMU's loader (its state envelope) */
    uint32_t header[4] = {0, 0, 0, 0};
    if (size >= sizeof header) memcpy(header, data, sizeof header);
    if (size < sizeof header || header[0] != STATE_MAGIC || header[1] != STATE_VERSION) {
        refuse_call(c, "%s refused: not a serialized state of this FMU (another format or version)", function);
        return V4_ERROR;
    }
    if (size != header[2] || size != sizeof(SerializedState)) {
        refuse_call(c, "%s refused: a truncated or extended FMU state (its size is not the one it records)", function);
        return V4_ERROR;
    }
    if (header[3] != v4_crc32(data + CRC_START, sizeof(SerializedState) - CRC_START)) {
        refuse_call(c, "%s refused: a corrupted FMU state (checksum mismatch)", function);
        return V4_ERROR;
    }
    char identity[IDENTITY_SIZE] = STATE_IDENTITY, given[IDENTITY_SIZE];
    memcpy(given, data + offsetof(SerializedState, identity), sizeof given);
    if (memcmp(given, identity, sizeof identity) != 0) {
        given[IDENTITY_SIZE - 1] = '\0';
        refuse_call(c, "%s refused: a state of another FMU (%s), not of this one (%s)", function, given, identity);
        return V4_ERROR;
    }
    State* s = (State*)c->cb.allocateMemory(1, sizeof(State));
    if (!s) { logf_(c, V4_ERROR, "%s: out of memory", function); return V4_ERROR; }
    memcpy(s, data + offsetof(SerializedState, state), sizeof(State));
    V4Params params;
    if (!validate_state(s, &params, c->msg, MSG)) {
        refuse_call(c, "%s: state refused: %s", function, c->msg);
        c->cb.freeMemory(s);
        return V4_ERROR;
    }
    if (*out) {                                /* a state given to update (FMI): reused */
        memcpy(*out, s, sizeof *s);
        c->cb.freeMemory(s);
    } else {
        *out = s;
    }
    return V4_OK;
}
