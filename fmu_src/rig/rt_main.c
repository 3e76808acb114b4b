/* vehicle4wd-rt: the plant FMU on a rig. Loads the native FMU (FMI 2.0 or 3.0, unzipped) like any
 * importer, runs it in its fixed-step mode on an absolute schedule (clock_nanosleep TIMER_ABSTIME
 * on CLOCK_MONOTONIC: cycle k starts at t0 + k * period, a late cycle is caught up, the schedule
 * never drifts), and speaks the plant's CAN frames (v4_can_table.h, generated from the mapping)
 * over SocketCAN or the UDP loopback transport, with the AUTOSAR E2E profile 1 check and state
 * machine on the request frames (v4_e2e.h). Each cycle:
 *   1. every frame received since the last cycle is E2E checked; a request frame with status OK
 *      while its state machine is VALID gives the values its signals apply; at the end of each
 *      cycle time of a request frame without one, a check with no new data;
 *   2. the request inputs are set: the frame's last used values while its state machine is
 *      VALID, else each signal's timeout reaction (throttle 0, brake at least 0.5, the others kept);
 *   3. doStep over [k, k + 1] periods;
 *   4. the plant frames due (their cycle times) are sent with the outputs, limited to the ranges.
 * No I/O, allocation or lock in the loop: the cycle timestamps go into a ring buffer, the
 * recorded variables and the bus log into memory allocated and touched before the run, written
 * out after it, with the report (rt_timing.h).
 *
 * usage: vehicle4wd-rt --fmu UNZIPDIR [options]   (vehicle4wd-rt --help)
 * exit status: 0 run done, 2 bad arguments or set-up refused, 3 the FMU refused a call.
 */
#include <errno.h>
#include <math.h>
#include <sched.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/prctl.h>
#include <time.h>
#include <unistd.h>

#include "rt_fmu.h"
#include "rt_timing.h"
#include "rt_transport.h"
#include "v4_can.h"
#include "v4_e2e.h"

#define MAX_SIGNALS 64
#define MAX_FRAMES 32
#define MAX_RECORD 64
#define MAX_SETS 64
#define NS 1000000000LL
#define STACK_PREFAULT (256 * 1024)

static const char USAGE[] =
    "usage: vehicle4wd-rt --fmu UNZIPDIR [--can SPEC] [--duration S] [--period-us N] [--set NAME=VALUE]...\n"
    "         [--record NAME,...] [--csv FILE] [--log FILE] [--report FILE] [--timing FILE]\n"
    "         [--stop-after-done S] [--priority N] [--cpu N] [--lead-ms N] [--quiet]\n"
    "  --fmu DIR            the unzipped native FMU (FMI 2.0 or 3.0 co-simulation)\n"
    "  --can SPEC           vcan0, can0 (SocketCAN) or udp:LOCALPORT:PEERPORT[,PEER...] (loopback), default vcan0\n"
    "  --duration S         seconds to run (default 10)\n"
    "  --period-us N        the cycle and the fixed step (default 1000)\n"
    "  --set NAME=VALUE     a parameter or start value, set in initialization mode\n"
    "  --record NAMES       FMU variables written each cycle to --csv (with the applied requests)\n"
    "  --log FILE           the frames sent and received, candump -l format\n"
    "  --report FILE        the report as JSON (the text report goes to standard output)\n"
    "  --timing FILE        every cycle's timestamps (CSV, ns from the first deadline)\n"
    "  --stop-after-done S  end S seconds after the ECU's `done` request was used\n"
    "  --priority N         SCHED_FIFO priority 1..99 (needs CAP_SYS_NICE; without it runs as it is)\n"
    "  --cpu N              pin to CPU N\n"
    "  --lead-ms N          milliseconds between opening the bus and t = 0 (default 50)\n";

/* ---- the run's configuration and state (static: no allocation in the loop) ---- */
typedef struct {
    const char *fmu_dir, *can, *csv, *log, *report, *timing;
    double duration, stop_after_done;
    long period_ns, lead_ms;
    int priority, cpu, quiet;
    const char* sets[MAX_SETS];
    int nsets;
    char record[4096];
} Options;

typedef struct {
    const V4CanFrame* frame;
    V4E2EState e2e;
    int checked_this_cycle;       /* a frame was checked since the last cycle-time boundary */
    int every;                    /* cycle time in runner cycles */
    double values[MAX_SIGNALS];   /* last used values */
    int valid;                    /* the state machine is VALID */
    unsigned long received, used, range_errors, length_errors, timeouts, p01[8], invalid_cycles;
    int ever_valid;
} Request;

typedef struct {
    const V4CanFrame* frame;
    int every;
    unsigned counter;
    RtVar vars[MAX_SIGNALS];
    unsigned long sent, send_errors, saturated;
} Plant;

typedef struct { int64_t t; RtCanFrame frame; int rx; } LogEntry;

static Options opt;
static Request requests[MAX_FRAMES];
static Plant plants[MAX_FRAMES];
static int nrequests, nplants;
static LogEntry* bus_log;
static size_t log_capacity, log_count, log_dropped;
static unsigned long unknown_frames;
static volatile sig_atomic_t interrupted;

static void on_signal(int sig) { (void)sig; interrupted = 1; }

static int64_t now_ns(clockid_t clock)
{
    struct timespec ts;
    clock_gettime(clock, &ts);
    return (int64_t)ts.tv_sec * NS + ts.tv_nsec;
}

static void sleep_until(int64_t t)
{
    struct timespec ts;
    ts.tv_sec = (time_t)(t / NS);
    ts.tv_nsec = (long)(t % NS);
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) == EINTR && !interrupted) {
    }
}

static int fail(const char* fmt, const char* a, const char* b)
{
    fputs("vehicle4wd-rt: ", stderr);
    fprintf(stderr, fmt, a, b);
    fputc('\n', stderr);
    return 2;
}

static int parse_number(const char* flag, const char* text, double lo, double hi, double* out)
{
    char* end;
    double x = strtod(text, &end);
    char range[96];
    if (end == text || *end || !(x >= lo && x <= hi)) {
        snprintf(range, sizeof range, "%g..%g", lo, hi);
        return fail("%s: expected a number in %s", flag, range);
    }
    *out = x;
    return 0;
}

static int parse_args(int argc, char** argv)
{
    int i;
    double x;
    opt.can = "vcan0";
    opt.duration = 10.0;
    opt.period_ns = 1000000;
    opt.lead_ms = 50;
    opt.cpu = -1;
    opt.stop_after_done = -1.0;
    for (i = 1; i < argc; i++) {
        const char* a = argv[i];
        const char* v = i + 1 < argc ? argv[i + 1] : NULL;
        if (strcmp(a, "--help") == 0 || strcmp(a, "-h") == 0) { fputs(USAGE, stdout); exit(0); }
        if (strcmp(a, "--quiet") == 0) { opt.quiet = 1; continue; }
        if (!strstr(" --fmu --can --csv --log --report --timing --record --set --duration --stop-after-done "
                    "--period-us --lead-ms --priority --cpu ", a) || strncmp(a, "--", 2) != 0 || strchr(a, ' '))
            return fail("unknown option %s (see --help)%s", a, "");
        if (!v) return fail("%s needs a value (see --help)%s", a, "");
        i++;
        if (strcmp(a, "--fmu") == 0) opt.fmu_dir = v;
        else if (strcmp(a, "--can") == 0) opt.can = v;
        else if (strcmp(a, "--csv") == 0) opt.csv = v;
        else if (strcmp(a, "--log") == 0) opt.log = v;
        else if (strcmp(a, "--report") == 0) opt.report = v;
        else if (strcmp(a, "--timing") == 0) opt.timing = v;
        else if (strcmp(a, "--record") == 0) snprintf(opt.record, sizeof opt.record, "%s", v);
        else if (strcmp(a, "--set") == 0) {
            if (opt.nsets == MAX_SETS || !strchr(v, '=')) return fail("--set %s: expected NAME=VALUE%s", v, "");
            opt.sets[opt.nsets++] = v;
        } else if (strcmp(a, "--duration") == 0) {
            if (parse_number(a, v, 1e-3, 86400.0, &opt.duration)) return 2;
        } else if (strcmp(a, "--stop-after-done") == 0) {
            if (parse_number(a, v, 0.0, 86400.0, &opt.stop_after_done)) return 2;
        } else if (strcmp(a, "--period-us") == 0) {
            if (parse_number(a, v, 100.0, 1e6, &x)) return 2;
            opt.period_ns = (long)(x * 1000.0);
        } else if (strcmp(a, "--lead-ms") == 0) {
            if (parse_number(a, v, 0.0, 60000.0, &x)) return 2;
            opt.lead_ms = (long)x;
        } else if (strcmp(a, "--priority") == 0) {
            if (parse_number(a, v, 1.0, 99.0, &x)) return 2;
            opt.priority = (int)x;
        } else if (strcmp(a, "--cpu") == 0) {
            if (parse_number(a, v, 0.0, 1023.0, &x)) return 2;
            opt.cpu = (int)x;
        } else return fail("unknown option %s (see --help)%s", a, "");
    }
    if (!opt.fmu_dir) return fail("--fmu UNZIPDIR is required (see --help)%s%s", "", "");
    return 0;
}

/* ---- privileges: what the run could get, said in the report ---- */
typedef struct { char mlock[160], fifo[160], affinity[160], slack[96], stack[64]; } Privileges;
static Privileges priv;

static void prefault_stack(void)
{
    volatile unsigned char stack[STACK_PREFAULT];
    size_t i;
    for (i = 0; i < sizeof stack; i += 4096) stack[i] = 0;
    snprintf(priv.stack, sizeof priv.stack, "%d KiB touched", STACK_PREFAULT / 1024);
}

static void get_privileges(void)
{
    if (mlockall(MCL_CURRENT | MCL_FUTURE) == 0) snprintf(priv.mlock, sizeof priv.mlock, "locked");
    else snprintf(priv.mlock, sizeof priv.mlock, "NOT locked: mlockall: %s (needs CAP_IPC_LOCK or ulimit -l)",
                  strerror(errno));
    prefault_stack();
    if (opt.priority > 0) {
        struct sched_param sp;
        memset(&sp, 0, sizeof sp);
        sp.sched_priority = opt.priority;
        if (sched_setscheduler(0, SCHED_FIFO, &sp) == 0)
            snprintf(priv.fifo, sizeof priv.fifo, "SCHED_FIFO priority %d", opt.priority);
        else snprintf(priv.fifo, sizeof priv.fifo, "NOT SCHED_FIFO %d: %s (needs CAP_SYS_NICE or rtprio limit); "
                      "ran SCHED_OTHER", opt.priority, strerror(errno));
    } else snprintf(priv.fifo, sizeof priv.fifo, "SCHED_OTHER (no --priority)");
    if (opt.cpu >= 0) {
        cpu_set_t set;
        CPU_ZERO(&set);
        CPU_SET(opt.cpu, &set);
        if (sched_setaffinity(0, sizeof set, &set) == 0)
            snprintf(priv.affinity, sizeof priv.affinity, "CPU %d", opt.cpu);
        else snprintf(priv.affinity, sizeof priv.affinity, "NOT pinned to CPU %d: %s", opt.cpu, strerror(errno));
    } else snprintf(priv.affinity, sizeof priv.affinity, "any CPU (no --cpu)");
    if (prctl(PR_SET_TIMERSLACK, 1UL, 0UL, 0UL, 0UL) == 0) snprintf(priv.slack, sizeof priv.slack, "1 ns");
    else snprintf(priv.slack, sizeof priv.slack, "default (%s)", strerror(errno));
}

/* ---- the bus log, in memory during the run ---- */
static void log_frame(int64_t t, const RtCanFrame* f, int rx)
{
    if (!opt.log) return;
    if (log_count == log_capacity) { log_dropped++; return; }
    bus_log[log_count].t = t;
    bus_log[log_count].frame = *f;
    bus_log[log_count].rx = rx;
    log_count++;
}

static int write_log(const char* path, const char* channel, int64_t realtime_offset)
{
    FILE* f = fopen(path, "w");
    size_t i;
    int j;
    if (!f) return -1;
    for (i = 0; i < log_count; i++) {
        const LogEntry* e = &bus_log[i];
        int64_t t = e->t + realtime_offset;
        fprintf(f, "(%lld.%06lld) %s %0*X#", (long long)(t / NS), (long long)(t % NS / 1000), channel,
                e->frame.flags & RT_CAN_EXTENDED ? 8 : 3, (unsigned)e->frame.id);
        if (e->frame.flags & RT_CAN_REMOTE) fputc('R', f);
        else for (j = 0; j < e->frame.dlc; j++) fprintf(f, "%02X", e->frame.data[j]);
        fprintf(f, "%s\n", e->rx ? " R" : " T");
    }
    return fclose(f);
}

/* ---- request frames: E2E check, values, timeout reaction ---- */
static void check(Request* r, const uint8_t* data, int dlc)
{
    const V4E2EConfig* cfg = v4_e2e_config();
    double values[MAX_SIGNALS];
    unsigned counter;
    V4P01Status p01 = V4_P01_OK;
    V4CheckStatus status;
    int problem = -1;
    if (data && dlc != v4_can_dlc()) {
        r->length_errors++;                /* not a frame of this profile's length: an error */
        status = V4_P_ERROR;
    } else {
        p01 = v4_p01_check(cfg, &r->e2e, (uint16_t)r->frame->id, data, dlc);
        status = v4_p01_map(p01);
        if (status == V4_P_OK) {
            problem = v4_can_unpack(r->frame, v4_can_signals(), data, values, &counter);
            if (problem != -1) { r->range_errors++; status = V4_P_ERROR; }
        }
        r->p01[p01]++;
    }
    r->valid = v4_sm_check(cfg, &r->e2e, status) == V4_SM_VALID;
    if (r->valid && status == V4_P_OK) {
        memcpy(r->values, values, (size_t)r->frame->nsignals * sizeof values[0]);
        r->used++;
        r->ever_valid = 1;
    }
}

static double applied(const Request* r, int j)
{
    const V4CanSignal* s = v4_can_signals() + r->frame->first_signal + j;
    if (r->valid) return r->values[j];
    if (s->on_timeout == V4_VALUE) return s->timeout_value;
    if (s->on_timeout == V4_AT_LEAST) return fmax(r->values[j], s->timeout_value);
    return r->values[j];
}

/* ---- the run ---- */
typedef struct { RtVar var; int request, signal; } Input;

static void json_string(FILE* f, const char* s)
{
    fputc('"', f);
    for (; *s; s++) {
        if (*s == '"' || *s == '\\') fputc('\\', f);
        if ((unsigned char)*s >= 0x20) fputc(*s, f);
    }
    fputc('"', f);
}

int main(int argc, char** argv)
{
    static char err[1024];
    static Input inputs[MAX_SIGNALS];
    static RtVar record_vars[MAX_RECORD];
    static const char* record_names[MAX_RECORD];
    static double outputs[MAX_FRAMES][MAX_SIGNALS];
    int ninputs = 0, nrecord = 0, i, j, status = 0, solver_fixed = 0, done_request = -1, done_signal = -1;
    int ncolumns;
    size_t rows_size;
    long k, n, k_end, done_at = -1;
    RtFmu* fmu;
    RtTransport* bus;
    RtVar var;
    RtRing ring;
    double* rows;
    int64_t t0, realtime_offset, period;
    char stopped[1200] = "duration";
    RtTimingReport timing;

    if (parse_args(argc, argv)) return 2;
    period = opt.period_ns;
    fmu = rt_fmu_open(opt.fmu_dir, err, sizeof err);
    if (!fmu) return fail("%s%s", err, "");

    /* the frames of the mapping against the FMU's variables */
    for (i = 0; i < v4_can_nframes(); i++) {
        const V4CanFrame* f = v4_can_frame_at(i);
        const V4CanSignal* sig = v4_can_signals() + f->first_signal;
        int every = (int)((long)f->cycle_ms * 1000000L / period);
        if (every < 1 || (long)every * period != (long)f->cycle_ms * 1000000L || f->nsignals > MAX_SIGNALS) {
            rt_fmu_close(fmu);
            return fail("frame %s: its cycle time is not a multiple of --period-us%s", f->name, "");
        }
        if (f->plant_sends) {
            Plant* p = &plants[nplants++];
            p->frame = f;
            p->every = every;
            for (j = 0; j < f->nsignals; j++)
                if (!rt_fmu_lookup(fmu, sig[j].name, &p->vars[j])) {
                    rt_fmu_close(fmu);
                    return fail("the FMU has no %s (a signal of %s)", sig[j].name, f->name);
                }
        } else {
            Request* r = &requests[nrequests];
            r->frame = f;
            r->every = every;
            v4_e2e_init(&r->e2e);
            for (j = 0; j < f->nsignals; j++) {
                if (strcmp(sig[j].name, "done") == 0) { done_request = nrequests; done_signal = j; }
                if (rt_fmu_lookup(fmu, sig[j].name, &var) && var.causality == 'i') {
                    inputs[ninputs].var = var;
                    inputs[ninputs].request = nrequests;
                    inputs[ninputs].signal = j;
                    ninputs++;
                }
            }
            nrequests++;
        }
    }
    if (opt.record[0]) {
        char* tok;
        for (tok = strtok(opt.record, ","); tok; tok = strtok(NULL, ",")) {
            if (nrecord == MAX_RECORD) return fail("--record: at most %s variables%s", "64", "");
            if (!rt_fmu_lookup(fmu, tok, &record_vars[nrecord])) {
                rt_fmu_close(fmu);
                return fail("--record: the FMU has no variable %s%s", tok, "");
            }
            record_names[nrecord++] = tok;
        }
    }

    /* instantiate, the fixed-step mode, the start values, the start-up reaction */
    if (rt_fmu_instantiate(fmu, "plant") != 0) {
        fprintf(stderr, "vehicle4wd-rt: instantiating the FMU failed: %s\n", rt_fmu_message(fmu));
        rt_fmu_close(fmu);
        return 3;
    }
#define FMI_CALL(call, what)                                                                              \
    do {                                                                                                  \
        int s_ = (call);                                                                                  \
        if (s_ != 0) {                                                                                    \
            fprintf(stderr, "vehicle4wd-rt: %s: FMI status %d: %s\n", what, s_, rt_fmu_message(fmu));     \
            rt_fmu_close(fmu);                                                                            \
            return 3;                                                                                     \
        }                                                                                                 \
    } while (0)
    FMI_CALL(rt_fmu_enter_initialization(fmu), "entering initialization mode");
    {
        RtVar solver, fixed_step;
        if (rt_fmu_lookup(fmu, "solver", &solver) && rt_fmu_lookup(fmu, "fixed_step", &fixed_step)) {
            FMI_CALL(rt_fmu_set(fmu, &solver, 1.0), "setting solver = 1");
            FMI_CALL(rt_fmu_set(fmu, &fixed_step, (double)period / NS), "setting fixed_step");
            solver_fixed = 1;
        }
    }
    for (i = 0; i < ninputs; i++) {       /* last used value before any frame: the input's start value */
        Request* r = &requests[inputs[i].request];
        FMI_CALL(rt_fmu_get(fmu, &inputs[i].var, &r->values[inputs[i].signal]), "reading a start value");
    }
    for (i = 0; i < ninputs; i++)
        FMI_CALL(rt_fmu_set(fmu, &inputs[i].var, applied(&requests[inputs[i].request], inputs[i].signal)),
                 "setting the start-up reaction");
    for (i = 0; i < opt.nsets; i++) {
        char name[256];
        const char* eq = strchr(opt.sets[i], '=');
        char* end;
        double value = strtod(eq + 1, &end);
        size_t len = (size_t)(eq - opt.sets[i]);
        if (len >= sizeof name || end == eq + 1 || *end) {
            rt_fmu_close(fmu);
            return fail("--set %s: expected NAME=NUMBER%s", opt.sets[i], "");
        }
        memcpy(name, opt.sets[i], len);
        name[len] = '\0';
        if (!rt_fmu_lookup(fmu, name, &var)) {
            rt_fmu_close(fmu);
            return fail("--set: the FMU has no variable %s%s", name, "");
        }
        if (rt_fmu_set(fmu, &var, value) != 0) {
            fprintf(stderr, "vehicle4wd-rt: --set %s refused: %s\n", opt.sets[i], rt_fmu_message(fmu));
            rt_fmu_close(fmu);
            return 2;
        }
        if (strcmp(name, "solver") == 0) solver_fixed = value == 1.0;
    }
    FMI_CALL(rt_fmu_exit_initialization(fmu), "exiting initialization mode");

    bus = rt_transport_open(opt.can, err, sizeof err);
    if (!bus) {
        rt_fmu_close(fmu);
        return fail("%s%s", err, "");
    }

    /* memory for the whole run, allocated and touched before it: the timestamps (40 bytes a
     * cycle), with --csv the recorded rows, with --log the frames (room for 2 a cycle) */
    n = (long)llround(opt.duration * NS / (double)period);
    ncolumns = 1 + nrecord + ninputs + (done_signal >= 0) + nrequests;
    rows_size = opt.csv ? (size_t)n * (size_t)ncolumns : 0;
    rows = malloc((rows_size + 1) * sizeof *rows);
    log_capacity = opt.log ? (size_t)n * 2 + 4096 : 0;
    bus_log = malloc((log_capacity + 1) * sizeof *bus_log);
    if (!rows || !bus_log || rt_ring_init(&ring, (size_t)n + 1) != 0) {
        char seconds[32];
        snprintf(seconds, sizeof seconds, "%g", opt.duration);
        rt_transport_close(bus);
        rt_fmu_close(fmu);
        return fail("out of memory for a run of %s s (%s)", seconds, "shorter --duration, or no --csv / --log");
    }
    memset(rows, 0, (rows_size + 1) * sizeof *rows);
    memset(bus_log, 0, (log_capacity + 1) * sizeof *bus_log);
    get_privileges();
    signal(SIGINT, on_signal);
    signal(SIGTERM, on_signal);

    /* read the outputs once, send every plant frame at t = 0 */
    t0 = now_ns(CLOCK_MONOTONIC) + opt.lead_ms * 1000000LL;
    realtime_offset = now_ns(CLOCK_REALTIME) - now_ns(CLOCK_MONOTONIC);
    sleep_until(t0);
    k_end = n;
    for (k = -1; k < n && !interrupted; k++) {
        RtCycle c;
        RtCanFrame frame;
        double* row;
        int got;
        c.deadline = t0 + (k < 0 ? 0 : k) * period;
        if (k >= 0) sleep_until(c.deadline);
        c.wake = now_ns(CLOCK_MONOTONIC);
        /* 1. frames received */
        while ((got = rt_transport_recv(bus, &frame)) == 1) {
            const V4CanFrame* f = (frame.flags & (RT_CAN_EXTENDED | RT_CAN_REMOTE | RT_CAN_ERROR)) ? NULL
                                  : v4_can_frame(frame.id);
            log_frame(c.wake, &frame, 1);
            for (i = 0; i < nrequests && f; i++)
                if (requests[i].frame == f) break;
            if (!f || i == nrequests) { unknown_frames++; continue; }
            {
                Request* r = &requests[i];
                int was_valid = r->valid;
                r->received++;
                r->checked_this_cycle = 1;
                check(r, frame.data, frame.dlc);
                if (was_valid && !r->valid) r->timeouts++;
            }
        }
        if (k >= 0) {
            /* the end of a request frame's cycle time without a frame: a check with no new data */
            for (i = 0; i < nrequests; i++) {
                Request* r = &requests[i];
                if ((k + 1) % r->every == 0) {
                    if (!r->checked_this_cycle) {
                        int was_valid = r->valid;
                        check(r, NULL, 0);
                        if (was_valid && !r->valid) r->timeouts++;
                    }
                    r->checked_this_cycle = 0;
                }
                r->invalid_cycles += !r->valid && r->ever_valid;
            }
            /* 2. the request inputs; 3. the step */
            for (i = 0; i < ninputs; i++)
                if (rt_fmu_set(fmu, &inputs[i].var, applied(&requests[inputs[i].request], inputs[i].signal)) != 0) {
                    snprintf(stopped, sizeof stopped, "error: setting a request input at t = %g s: %s",
                             (double)k * period / NS, rt_fmu_message(fmu));
                    status = 3;
                    break;
                }
            c.step_begin = now_ns(CLOCK_MONOTONIC);
            if (!status && rt_fmu_do_step(fmu, (double)k * period / NS, (double)period / NS) != 0) {
                snprintf(stopped, sizeof stopped, "error: doStep from t = %g s: %s", (double)k * period / NS,
                         rt_fmu_message(fmu));
                status = 3;
            }
            c.step_end = now_ns(CLOCK_MONOTONIC);
            if (status) { k_end = k; break; }
        } else c.step_begin = c.step_end = c.wake;
        /* 4. the plant frames due */
        for (i = 0; i < nplants; i++) {
            Plant* p = &plants[i];
            const V4CanSignal* sig = v4_can_signals() + p->frame->first_signal;
            if (k >= 0 && (k + 1) % p->every != 0) continue;
            for (j = 0; j < p->frame->nsignals; j++) {
                double value = 0.0, limited;
                if (rt_fmu_get(fmu, &p->vars[j], &value) != 0) value = 0.0;
                limited = v4_can_limit(&sig[j], value);
                p->saturated += limited != value;
                outputs[i][j] = limited;
            }
            frame.id = p->frame->id;
            frame.dlc = (uint8_t)v4_can_dlc();
            frame.flags = 0;
            if (v4_can_pack(p->frame, v4_can_signals(), outputs[i], p->counter, frame.data) != -1) {
                p->send_errors++;
                continue;
            }
            p->counter = (p->counter + 1) % v4_can_counter_modulo();
            if (rt_transport_send(bus, &frame) != 0) { p->send_errors++; continue; }
            p->sent++;
            log_frame(now_ns(CLOCK_MONOTONIC), &frame, 0);
        }
        if (k < 0) continue;
        /* the record of the cycle */
        if (rows_size) {
            row = rows + (size_t)k * (size_t)ncolumns;
            row[0] = (double)(k + 1) * period / NS;
            for (j = 0; j < nrecord; j++) rt_fmu_get(fmu, &record_vars[j], &row[1 + j]);
            for (j = 0; j < ninputs; j++)
                row[1 + nrecord + j] = applied(&requests[inputs[j].request], inputs[j].signal);
            if (done_signal >= 0) row[1 + nrecord + ninputs] = requests[done_request].values[done_signal];
            for (j = 0; j < nrequests; j++) row[1 + nrecord + ninputs + (done_signal >= 0) + j] = !requests[j].valid;
        }
        c.end = now_ns(CLOCK_MONOTONIC);
        rt_ring_push(&ring, &c);
        if (done_signal >= 0 && opt.stop_after_done >= 0.0 && requests[done_request].values[done_signal] != 0.0) {
            if (done_at < 0) done_at = k;
            if ((double)(k - done_at) * period / NS >= opt.stop_after_done) {
                k_end = k + 1;
                snprintf(stopped, sizeof stopped, "done (%g s after the ECU reported done)", opt.stop_after_done);
                break;
            }
        }
    }
    if (interrupted) { k_end = (long)rt_ring_count(&ring); snprintf(stopped, sizeof stopped, "interrupted"); }
    if (k_end > (long)rt_ring_count(&ring)) k_end = (long)rt_ring_count(&ring);

    /* ---- after the run: files and the report ---- */
    munlockall();
    rt_timing_report(&ring, period, &timing);
    if (opt.csv) {
        FILE* f = fopen(opt.csv, "w");
        if (!f) { perror(opt.csv); status = status ? status : 2; }
        else {
            fputs("time", f);
            for (j = 0; j < nrecord; j++) fprintf(f, ",%s", record_names[j]);
            for (j = 0; j < ninputs; j++)
                fprintf(f, ",%s",
                        v4_can_signals()[requests[inputs[j].request].frame->first_signal + inputs[j].signal].name);
            if (done_signal >= 0) fputs(",done", f);
            for (j = 0; j < nrequests; j++) fprintf(f, ",%s_timed_out", requests[j].frame->name);
            fputc('\n', f);
            for (k = 0; k < k_end; k++) {
                const double* row = rows + (size_t)k * (size_t)ncolumns;
                for (j = 0; j < ncolumns; j++) fprintf(f, j ? ",%.17g" : "%.17g", row[j]);
                fputc('\n', f);
            }
            fclose(f);
        }
    }
    if (opt.log && write_log(opt.log, rt_transport_channel(bus), realtime_offset) != 0) perror(opt.log);
    if (opt.timing && rt_timing_csv(&ring, opt.timing) != 0) perror(opt.timing);
    if (!opt.quiet) {
        printf("vehicle4wd-rt: %s (FMI %d.0), %s, on %s, %s\n", rt_fmu_identifier(fmu), rt_fmu_version(fmu),
               solver_fixed ? "fixed step" : "adaptive step (the FMU has no fixed-step mode)", opt.can,
               v4_e2e_profile());
        printf("memory %s; scheduling %s; affinity %s; timer slack %s; stack %s\n", priv.mlock, priv.fifo,
               priv.affinity, priv.slack, priv.stack);
        rt_timing_text(stdout, &timing);
        for (i = 0; i < nrequests; i++) {
            const Request* r = &requests[i];
            printf("  %-18s received %lu, used %lu, OK %lu, OK some lost %lu, initial %lu, repeated %lu, wrong "
                   "sequence %lu, wrong CRC %lu, no new data %lu, range errors %lu, length errors %lu, timeouts %lu "
                   "(%.3f s timed out)\n", r->frame->name, r->received, r->used, r->p01[V4_P01_OK],
                   r->p01[V4_P01_OKSOMELOST], r->p01[V4_P01_INITIAL], r->p01[V4_P01_REPEATED],
                   r->p01[V4_P01_WRONGSEQUENCE], r->p01[V4_P01_WRONGCRC], r->p01[V4_P01_NONEWDATA], r->range_errors,
                   r->length_errors, r->timeouts, (double)r->invalid_cycles * period / NS);
        }
        for (i = 0; i < nplants; i++)
            printf("  %-18s sent %lu (%lu values limited, %lu send errors)\n", plants[i].frame->name, plants[i].sent,
                   plants[i].saturated, plants[i].send_errors);
        printf("unknown frames %lu, bus log %lu frames (%lu dropped); stopped: %s\n", unknown_frames,
               (unsigned long)log_count, (unsigned long)log_dropped, stopped);
    }
    if (opt.report) {
        FILE* f = fopen(opt.report, "w");
        if (!f) perror(opt.report);
        else {
            fprintf(f, "{\"runner\": \"vehicle4wd-rt\", \"fmu\": ");
            json_string(f, rt_fmu_identifier(fmu));
            fprintf(f, ", \"fmi_version\": %d, \"solver\": \"%s\", \"can\": ", rt_fmu_version(fmu),
                    solver_fixed ? "fixed" : "adaptive");
            json_string(f, opt.can);
            fprintf(f, ", \"e2e_profile\": \"%s\", \"stopped\": ", v4_e2e_profile());
            json_string(f, stopped);
            fprintf(f, ", \"privileges\": {\"memory\": ");
            json_string(f, priv.mlock);
            fputs(", \"scheduling\": ", f);
            json_string(f, priv.fifo);
            fputs(", \"affinity\": ", f);
            json_string(f, priv.affinity);
            fputs(", \"timer_slack\": ", f);
            json_string(f, priv.slack);
            fputs("},\n \"timing\": {", f);
            rt_timing_json(f, &timing);
            fputs("},\n \"requests\": {", f);
            for (i = 0; i < nrequests; i++) {
                const Request* r = &requests[i];
                int s;
                fprintf(f, "%s\"%s\": {\"received\": %lu, \"used\": %lu, \"range_errors\": %lu, "
                        "\"length_errors\": %lu, "
                        "\"timeouts\": %lu, \"time_timed_out_s\": %.6f, \"state\": \"%s\", \"p01\": {", i ? ", " : "",
                        r->frame->name, r->received, r->used, r->range_errors, r->length_errors, r->timeouts,
                        (double)r->invalid_cycles * period / NS, v4_sm_state_name(r->e2e.sm_state));
                for (s = 0; s < 8; s++)
                    fprintf(f, "%s\"%s\": %lu", s ? ", " : "", v4_p01_status_name((V4P01Status)s), r->p01[s]);
                fputs("}}", f);
            }
            fputs("},\n \"sent\": {", f);
            for (i = 0; i < nplants; i++)
                fprintf(f, "%s\"%s\": {\"sent\": %lu, \"send_errors\": %lu, \"saturated\": %lu}", i ? ", " : "",
                        plants[i].frame->name, plants[i].sent, plants[i].send_errors, plants[i].saturated);
            fprintf(f, "},\n \"unknown_frames\": %lu, \"log_frames\": %lu, \"log_dropped\": %lu}\n", unknown_frames,
                    (unsigned long)log_count, (unsigned long)log_dropped);
            fclose(f);
        }
    }
    if (status) fprintf(stderr, "vehicle4wd-rt: stopped: %s\n", stopped);
    rt_transport_close(bus);
    rt_fmu_close(fmu);
    rt_ring_free(&ring);
    free(rows);
    free(bus_log);
    return status;
}
