/* The compiled kernel of Vehicle4WD: the right-hand side of model.py and the stepping of
 * model.Simulator / integrator.DormandPrince, in C. It is the physics of both the pythonfmu FMU
 * (loaded with ctypes by kernel.py, which falls back to Python where it is missing) and the
 * native FMU (its FMI layer in fmu_src/native/ calls the v4_* functions at the end of this file).
 *
 * The Python modules are the reference. This file mirrors them operation by operation (same
 * formulas, same order of floating-point operations, same libm functions), so that on the same
 * machine it reproduces the Python trajectories to the last bit or nearly; tests/test_kernel.py
 * compares the two. Build with -ffp-contract=off (no fused multiply-add) to keep that property.
 * Parameter, input and output indices come from model_data.h, generated from parameters.py.
 */
#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include "model_data.h"

/* states (model.py's docstring): w_e, w_w, V_x, x, u_f, u_r, [tau_a], [b_a], theta_w, e, delta, X, Y, psi,
 * phi_f, phi_r; the lag states exist only when their time constant is > 0, so a simulator has
 * p->ns <= NS of them, and the first p->nnorm and delta, X, Y, psi are in the integrator's error norm */
#define NS 16
#define STEER_QUEUE 1024   /* steering.QUEUE_CAPACITY: pending requests of the steering dead time */
#define NTC 10          /* torque-converter table points (parameters.TC_POINTS) */
#define NOUT V4_NOUTPUTS
#define ACCEL 2

/* Everything derived from the parameters once (SI units), as model.Vehicle4WDModel holds it. */
typedef struct {
    double mass, cg_a, cg_b, h, n, gravity, drag_gain, load_divisor;
    double radius, stiffness, damping, crr, vrr, B, C, D, E, per_load;
    double w0, torque_scale, fade_low, fade_high, fade_band, stall_speed, engine_inertia;
    double idle_speed, idle_band;
    double total_ratio, reverse_ratio, equivalent_inertia;
    double brake_max_torque, stick_speed, stick_time;
    /* sensors, actuators, parking brake (sensors.py, actuators.py, brake.ParkingBrake) */
    double engine_tc, brake_tc, shift_time, epb_max_torque, epb_apply_time;
    double pulses_per_revolution, sensor_min_speed, accelerometer_bias;
    /* planar motion (steering.py) */
    double wheelbase, half_track, yaw_inertia, two_r, steer_max, steer_rate, steer_tc, dead_time, steering_ratio;
    int ns, nnorm, i_tau, i_brake, i_angle, i_epb, i_steer;   /* state layout; i_tau, i_brake -1: no lag */
    int fixed;                   /* solver = 1: fixed-step RK4 with substeps of fixed_step */
    double fixed_step;
    double phi[NTC], tr[NTC], k[NTC];
    int npts;
    double c_last;
    double rtol;
    double nominal[NS];
    double y0[NS];               /* initial state (docs/model.md, States and initial conditions) */
} V4Params;

/* Diagnostics of one evaluation, as the tuple of Vehicle4WDModel.evaluate. */
typedef struct {
    double accel, fz_f, fz_r, lift_off, tau_e, tau_i, tau_t, phi;
    double front[3], rear[3];   /* du/dt, slip, F_x */
    double drag, tau_b, locked, throttle, applied, engagement;
    double steer_rate, kappa, tan_d, sec_d, cos_p, sin_p;      /* planar motion */
} V4Diag;

/* The whole mutable state of a Simulator: what the FMU state saves. */
typedef struct {
    double inputs[V4_NINPUTS];    /* held inputs, parameters.INPUTS order (gear as -1, 0, 1) */
    double weight_along, weight_normal, gravity_along, ratio;   /* derived from the inputs */
    double gear_engaged, epb_rate;        /* the gear in effect, de/dt (model.Vehicle4WDModel) */
    double has_shift, shift_end, has_kink, epb_kink;   /* pending known instants (model.Simulator) */
    double hold_count, hold_speed;        /* wheel-sensor values reported when a fault began */
    double evaluations;                   /* right-hand-side evaluations (for the benchmark) */
    double time, state[NS];
    int inputs_held;
    /* integrator */
    double h, steps, rejected;
    int has_step;                 /* t0, y0, stages valid */
    double t0, y0[NS], stages[7][NS], t1, y1[NS], k1[NS];
    V4Diag end_diag;              /* diagnostics at y1 (from its evaluation as the last stage) */
    double outputs[NOUT];
    double sin_slope;             /* derived from the inputs */
    double hold_wheel[4][2];      /* (count, speed) each wheel sensor FL, FR, RL, RR reported when a fault began */
    /* the steering (model.Simulator): the command in effect, the rate limit's rate and kink, the
     * dead-time queue (a ring: its head and count here, its entries at the end) */
    double steer_cmd, steer_rate, has_steer_kink, steer_kink, queue_head, queue_count;
    double queue_time[STEER_QUEUE], queue_value[STEER_QUEUE];   /* due time, request in deg */
} V4Sim;

/* The part of V4Sim that a step changes: saved before it and restored on failure. The queue's
 * entries past it are only appended to (behind the count) and read, so restoring the head and the
 * count restores the queue. */
#define V4_SIM_SAVED offsetof(V4Sim, queue_time)

static const double RPM = 3.141592653589793 / 30.0;
static const double DEG = 3.141592653589793 / 180.0;
static const double LOOP_TOLERANCE = 1e-10;
static const int LOOP_MAX_ITERATIONS = 200, SECANT_ITERATIONS = 12;
static const double MIN_SPEED_RATIO = -1.0, COAST_RATIO_CAP = 10.0, INPUT_RESOLUTION = 1e-12;
static const double MIN_STEP = 1e-12;
static const int MAX_STEPS_PER_ADVANCE = 100000;   /* integrator.MAX_STEPS_PER_ADVANCE */
static const double FADE_BAND_RPM = 100.0;
static const double HALF_PI = 0.5 * 3.141592653589793;
static const double TWO_PI = 2.0 * 3.141592653589793;      /* sensors.TWO_PI */

static double maxd(double a, double b) { return a > b ? a : b; }   /* Python max(a, b) for a != NaN */
static double mind(double a, double b) { return b < a ? b : a; }

/* ---- blocks (engine.py, torque_converter.py, tire.py, body.py, driveline.py) --------------- */
static double effective_throttle(const V4Params* p, double speed, double throttle)
{
    if (!(p->idle_speed > 0.0)) return throttle;
    double g = (p->idle_speed - speed) / p->idle_band;
    g = g <= 0.0 ? 0.0 : (g >= 1.0 ? 1.0 : g);
    return throttle >= g ? throttle : g;
}

static double engine_torque(const V4Params* p, double speed, double throttle)
{
    double f = mind(speed - p->fade_low, p->fade_high - speed) / p->fade_band;
    f = f <= 0.0 ? 0.0 : (f >= 1.0 ? 1.0 : f);
    if (!(f > 0.0)) return 0.0;
    double w = speed / p->w0;
    return throttle * (p->torque_scale * (1.0 + w - w * w)) * f;
}

static int tc_segment(const V4Params* p, double phi)
{   /* bisect_right over the inner points phi[1 .. npts-2] */
    int i = 0;
    for (int j = 1; j < p->npts - 1; j++)
        if (p->phi[j] <= phi) i = j; else break;
    return i;
}

static double tc_capacity(const V4Params* p, double phi)
{
    double phi_last = p->phi[p->npts - 1];
    if (phi > phi_last)
        return phi < 1.0 ? p->c_last * (1.0 - phi) / (1.0 - phi_last) : 0.0;
    int i = tc_segment(p, phi);
    double kk = p->k[i] + (p->k[i + 1] - p->k[i]) * (phi - p->phi[i]) / (p->phi[i + 1] - p->phi[i]);
    return 1.0 / (kk * kk);
}

static double tc_torque_ratio(const V4Params* p, double phi)
{
    if (phi >= p->phi[p->npts - 1]) return p->tr[p->npts - 1];
    int i = tc_segment(p, phi);
    return p->tr[i] + (p->tr[i + 1] - p->tr[i]) * (phi - p->phi[i]) / (p->phi[i + 1] - p->phi[i]);
}

static void tc_torques(const V4Params* p, double impeller, double turbine, double* tau_i, double* tau_t,
                       double* phi_out)
{
    double w_i = impeller > 0.0 ? impeller : 0.0, w_t = turbine;
    if (w_i > 0.0 && w_t <= w_i) {
        double phi = w_t / w_i;
        if (phi < MIN_SPEED_RATIO) phi = MIN_SPEED_RATIO;
        double ti = w_i * w_i * tc_capacity(p, phi);
        *tau_i = ti; *tau_t = tc_torque_ratio(p, phi) * ti; *phi_out = phi;
    } else if (w_t > w_i) {
        double tau = -w_t * w_t * tc_capacity(p, w_i / w_t);
        *tau_i = tau; *tau_t = tau;
        *phi_out = w_i * COAST_RATIO_CAP > w_t ? w_t / w_i : COAST_RATIO_CAP;
    } else {
        *tau_i = 0.0; *tau_t = 0.0; *phi_out = 0.0;
    }
}

static double magic_formula(const V4Params* p, double slip, double fz)
{
    if (fz <= 0.0) return 0.0;
    double bk = p->B * slip;
    return fz * p->D * sin(p->C * atan(bk - p->E * (bk - atan(bk))));
}

static void tire_contact(const V4Params* p, double u, double fz, double vs, double vref, double out[3])
{
    double k = p->stiffness, c = p->damping;
    double ck = fz > 0.0 ? p->per_load * fz : 0.0;
    double den = ck + c * vref;
    double du = den > 0.0 ? (ck * vs - vref * k * u) / den : 0.0;
    out[0] = du;
    if (ck <= 0.0) { out[1] = 0.0; out[2] = 0.0; return; }
    double slip = (k * u + c * du) / ck;
    out[1] = slip;
    out[2] = magic_formula(p, slip, fz);
}

static double rolling_torque(const V4Params* p, double fz, double w)
{
    if (fz <= 0.0) return 0.0;
    double r = p->radius;
    return r * p->crr * fz * tanh(r * w / p->vrr);
}

static void normal_loads(const V4Params* p, double a, double drag, double along, double normal,
                         double* front, double* rear, int* lift)
{
    double transfer = p->h * (drag + along + p->mass * a);
    double f = (p->cg_b * normal - transfer) / p->load_divisor;
    double r = (p->cg_a * normal + transfer) / p->load_divisor;
    *lift = f < 0.0 || r < 0.0;
    *front = f > 0.0 ? f : 0.0;
    *rear = r > 0.0 ? r : 0.0;
}

/* brake.Brake.torque: tau_B and whether the brake holds the wheels */
static double brake_torque(const V4Params* p, double capacity, double w, double rest, int* locked)
{
    *locked = 0;
    if (!(capacity > 0.0)) return 0.0;
    if (w >= p->stick_speed) return -capacity;
    if (w <= -p->stick_speed) return capacity;
    double hold = -rest - p->equivalent_inertia * w / p->stick_time;
    if (hold > capacity) return capacity;
    if (hold < -capacity) return -capacity;
    *locked = 1;
    return hold;
}

/* sensors.WheelSpeedSensor.pulse_count and measured_speed: the one routine of every pulse count.
 * The count of a wheel turned by `angle` (rad) is floor(angle z / 2 pi) wrapped modulo 2^32 into the
 * int32 range (two's complement), as a 32-bit counter of an ECU wraps: the same value on every
 * platform and in both plants (docs/model.md). fmod is exact, so is the count below 2^53. */
static double pulse_count(const V4Params* p, double angle)
{
    double count = fmod(floor(angle * p->pulses_per_revolution / TWO_PI), 4294967296.0);
    if (count >= 2147483648.0) count -= 4294967296.0;
    else if (count < -2147483648.0) count += 4294967296.0;
    return count;
}

static double measured_speed(const V4Params* p, double w) { return fabs(w) * p->radius >= p->sensor_min_speed ? w : 0.0; }

/* ---- steering and the single track (steering.py) -------------------------------------------- */
static double steer_command(const V4Params* p, double request_deg)      /* SteeringActuator.command */
{
    double d = request_deg * DEG + 0.0, m = p->steer_max;      /* + 0.0: never -0.0 (moving_states) */
    return d > m ? m : (d < -m ? -m : d);
}

/* SingleTrack.planar: tan delta, 1 / cos delta, kappa, cos psi, sin psi */
static void planar(const V4Params* p, double delta, double psi, V4Diag* g)
{
    if (delta == 0.0) { g->tan_d = 0.0; g->sec_d = 1.0; g->kappa = 0.0; }
    else { g->tan_d = tan(delta); g->sec_d = 1.0 / cos(delta); g->kappa = g->tan_d / p->wheelbase; }
    if (psi == 0.0) { g->cos_p = 1.0; g->sin_p = 0.0; }
    else { g->cos_p = cos(psi); g->sin_p = sin(psi); }
}

/* Vehicle4WDModel._wheel_angle_rates with SingleTrack.wheel_speeds */
static void wheel_angle_rates(const V4Params* p, double v, double yaw_rate, double tan_d, double kappa, double* f, double* r)
{
    if (kappa == 0.0) { *f = 0.0; *r = 0.0; return; }
    double turn = p->half_track * yaw_rate, rl = v - turn, rr = v + turn, lateral = v * tan_d;
    double sign = v > 0.0 ? 1.0 : (v < 0.0 ? -1.0 : 0.0);
    double fl = sign * sqrt(rl * rl + lateral * lateral), fr = sign * sqrt(rr * rr + lateral * lateral);
    *f = (fr - fl) / p->two_r;
    *r = (rr - rl) / p->two_r;
}

/* ---- the normal-load loop (model._load_loop and solve_load_loop) ---------------------------- */
typedef struct {
    const V4Params* p;
    double resistance, front_static, rear_static, vs, c_vref, ku_f, ku_r, vku_f, vku_r;
    double centripetal, path, mass, sec_d, vs_f, c_vref_f;      /* planar motion */
    int straight;     /* delta = psi = 0: the terms of the planar motion are 0 and 1 (skipped: same values) */
} Loop;

static double loop_f(const Loop* L, double a)
{
    const V4Params* p = L->p;
    double transfer = p->h * (L->resistance + p->mass * (L->straight ? a : a - L->centripetal));
    double fz_f = (L->front_static - transfer) / p->load_divisor;
    double fz_r = (L->rear_static + transfer) / p->load_divisor;
    double total = 0.0;
    if (fz_f > 0.0) {
        double ck = p->per_load * fz_f;
        double bk = p->B * (L->ku_f + p->damping * (ck * L->vs_f - L->vku_f) / (ck + L->c_vref_f)) / ck;
        double f = fz_f * sin(p->C * atan(bk - p->E * (bk - atan(bk))));
        total += L->straight ? f : f * L->sec_d;
    }
    if (fz_r > 0.0) {
        double ck = p->per_load * fz_r;
        double bk = p->B * (L->ku_r + p->damping * (ck * L->vs - L->vku_r) / (ck + L->c_vref)) / ck;
        total += fz_r * sin(p->C * atan(bk - p->E * (bk - atan(bk))));
    }
    return (p->n * p->D * total - L->path) / L->mass;
}

static int in_tol(double r) { return -LOOP_TOLERANCE < r && r < LOOP_TOLERANCE; }

static int bracketed_loop(const Loop* L, double a, double r, double* a_out, double* f_out)
{
    double step = 1.0, a_lo = 0, r_lo = 0, a_hi = 0, r_hi = 0;
    int have_lo = 0, have_hi = 0;
    if (r > 0) { a_lo = a; r_lo = r; have_lo = 1; } else { a_hi = a; r_hi = r; have_hi = 1; }
    while (!have_lo || !have_hi) {
        double x = !have_hi ? a_lo + step : a_hi - step;
        double rx = loop_f(L, x) - x;
        if (in_tol(rx)) { *a_out = x; *f_out = x + rx; return 0; }
        if (rx > 0) { a_lo = x; r_lo = rx; have_lo = 1; } else { a_hi = x; r_hi = rx; have_hi = 1; }
        step *= 2.0;
        if (step > 1e6) return 1;
    }
    int side = 0;
    for (int it = 0; it < LOOP_MAX_ITERATIONS; it++) {
        double x = (a_lo * r_hi - a_hi * r_lo) / (r_hi - r_lo);
        double f = loop_f(L, x), rx = f - x;
        if (in_tol(rx) || fabs(a_hi - a_lo) < 1e-14 * (1.0 + fabs(x))) { *a_out = x; *f_out = f; return 0; }
        if (rx > 0) { a_lo = x; r_lo = rx; if (side == 1) r_hi *= 0.5; side = 1; }
        else { a_hi = x; r_hi = rx; if (side == -1) r_lo *= 0.5; side = -1; }
    }
    return 2;
}

static int solve_load_loop(const Loop* L, double guess, double* a_out, double* f_out)
{
    double a0 = guess, f0 = loop_f(L, a0), r0 = f0 - a0;
    if (in_tol(r0)) { *a_out = a0; *f_out = f0; return 0; }
    double a1 = f0;
    for (int it = 0; it < SECANT_ITERATIONS; it++) {
        double f1 = loop_f(L, a1), r1 = f1 - a1;
        if (in_tol(r1)) { *a_out = a1; *f_out = f1; return 0; }
        double a2 = r1 != r0 ? a1 - r1 * (a1 - a0) / (r1 - r0) : f1;
        a0 = a1; r0 = r1; a1 = a2;
    }
    return bracketed_loop(L, a0, r0, a_out, f_out);
}

/* ---- the assembled right-hand side (Vehicle4WDModel.evaluate) ------------------------------- */
/* model.Vehicle4WDModel._engine_command: the engine's commanded torque, before its lag */
static double engine_command(const V4Params* p, const V4Sim* s, double w_e, double* throttle)
{
    *throttle = effective_throttle(p, w_e, s->inputs[V4_I_THROTTLE]);
    return engine_torque(p, w_e, *throttle) * s->inputs[V4_I_FAULT_ENGINE_TORQUE];
}

/* Vehicle4WDModel._steering_rate: the simulator's rate limit (0 when stuck), or the lag's */
static double steering_rate(const V4Params* p, const V4Sim* s, double delta)
{
    if (s->inputs[V4_I_FAULT_STEERING] == 1.0 || !(p->steer_tc > 0.0)) return s->steer_rate;
    double r = (s->steer_cmd - delta) / p->steer_tc;
    return r > p->steer_rate ? p->steer_rate : (r < -p->steer_rate ? -p->steer_rate : r);
}

static int evaluate(const V4Params* p, const V4Sim* s, const double* y, double guess, double* d, V4Diag* g)
{
    double w_e = y[0], w_w = y[1], v = y[2], u_f = y[4], u_r = y[5];
    int is = p->i_steer;
    double delta = y[is];
    planar(p, delta, y[is + 3], g);
    double kappa = g->kappa, sec_d = g->sec_d, cos_p = g->cos_p, sin_p = g->sin_p;
    double steer_rate = steering_rate(p, s, delta);
    double yaw_rate = v * kappa;
    double vv = v + s->inputs[V4_I_WIND_SPEED];
    double drag = p->drag_gain * vv * fabs(vv);
    double surface = p->radius * w_w;
    double vs = surface - v, vref = maxd(fabs(v), fabs(surface));
    Loop L;
    double centripetal, along, mass, vs_f, vref_f, path;
    L.straight = delta == 0.0 && y[is + 3] == 0.0;
    if (L.straight) {     /* straight up the fall line: the earlier equations as they were */
        centripetal = 0.0; along = s->weight_along; mass = p->mass;
        vs_f = vs; vref_f = vref;
        path = drag + s->weight_along;
    } else {
        centripetal = p->cg_b * yaw_rate * yaw_rate;
        along = s->weight_along * cos_p;
        double v_f = v * sec_d;
        vs_f = surface - v_f; vref_f = maxd(fabs(v_f), fabs(surface));
        path = drag + s->weight_along * (cos_p - p->cg_b * kappa * sin_p)
               + p->yaw_inertia * kappa * steer_rate * v * sec_d * sec_d / p->wheelbase;
        mass = p->mass + p->yaw_inertia * kappa * kappa;
    }
    L.p = p;
    L.resistance = drag + along;
    L.front_static = p->cg_b * s->weight_normal;
    L.rear_static = p->cg_a * s->weight_normal;
    L.vs = vs;
    L.c_vref = p->damping * vref; L.c_vref_f = p->damping * vref_f;
    L.ku_f = p->stiffness * u_f; L.ku_r = p->stiffness * u_r;
    L.vku_f = vref_f * L.ku_f; L.vku_r = vref * L.ku_r;
    L.centripetal = centripetal; L.path = path;
    L.mass = mass;
    L.sec_d = sec_d; L.vs_f = vs_f;
    double a, accel;
    if (solve_load_loop(&L, guess, &a, &accel)) return 1;
    int lift;
    normal_loads(p, a - centripetal, drag, along, s->weight_normal, &g->fz_f, &g->fz_r, &lift);
    tire_contact(p, u_f, g->fz_f, vs_f, vref_f, g->front);
    tire_contact(p, u_r, g->fz_r, vs, vref, g->rear);
    double throttle, command = engine_command(p, s, w_e, &throttle);
    g->tau_e = p->i_tau < 0 ? command : y[p->i_tau];
    double ratio = s->ratio;
    if (ratio == 0.0) { g->tau_i = 0.0; g->tau_t = 0.0; g->phi = 1.0; }   /* N */
    else tc_torques(p, w_e, ratio * w_w, &g->tau_i, &g->tau_t, &g->phi);
    double rr = rolling_torque(p, g->fz_f, w_w) + rolling_torque(p, g->fz_r, w_w);
    double net = g->tau_e - g->tau_i;
    d[0] = (w_e <= 0.0 && net < 0.0) ? 0.0 : net / p->engine_inertia;
    double wheel = ratio * g->tau_t - p->radius * p->n * (g->front[2] + g->rear[2]) - p->n * rr;
    int locked;
    double pedal = s->inputs[V4_I_BRAKE];
    double applied = p->i_brake < 0 ? pedal : y[p->i_brake], engagement = y[p->i_epb];
    engagement = engagement < 0.0 ? 0.0 : (engagement > 1.0 ? 1.0 : engagement);   /* fixed-step overshoot */
    double capacity = applied * p->brake_max_torque * s->inputs[V4_I_FAULT_BRAKE_EFFICIENCY]
                      + engagement * p->epb_max_torque;
    double tau_b = brake_torque(p, capacity, w_w, wheel, &locked);
    if (tau_b != 0.0) wheel += tau_b;
    d[1] = wheel / p->equivalent_inertia;
    d[2] = accel; d[3] = v; d[4] = g->front[0]; d[5] = g->rear[0];
    if (p->i_tau >= 0) d[p->i_tau] = (command - g->tau_e) / p->engine_tc;
    if (p->i_brake >= 0) d[p->i_brake] = (pedal - applied) / p->brake_tc;
    d[p->i_angle] = w_w;
    d[p->i_epb] = s->epb_rate;
    d[is] = steer_rate; d[is + 1] = v * cos_p; d[is + 2] = v * sin_p; d[is + 3] = yaw_rate;
    wheel_angle_rates(p, v, yaw_rate, g->tan_d, kappa, &d[is + 4], &d[is + 5]);
    g->steer_rate = steer_rate;
    g->accel = accel; g->lift_off = lift; g->drag = drag;
    g->tau_b = tau_b; g->locked = locked; g->throttle = throttle;
    g->applied = applied; g->engagement = engagement;
    return 0;
}

static void fill_outputs(const V4Params* p, const V4Sim* s, const double* y, const V4Diag* g, double* o)
{
    o[V4_O_VEHICLE_SPEED] = y[2]; o[V4_O_VEHICLE_SPEED_KMH] = 3.6 * y[2]; o[V4_O_ENGINE_SPEED] = y[0] / RPM;
    o[V4_O_ACCELERATION] = g->accel; o[V4_O_NF] = g->fz_f; o[V4_O_NR] = g->fz_r;
    o[V4_O_POSITION] = y[3]; o[V4_O_WHEEL_SPEED] = y[1];
    o[V4_O_TURBINE_SPEED] = (s->ratio == 0.0 ? y[0] : s->ratio * y[1]) / RPM;
    o[V4_O_ENGINE_TORQUE] = g->tau_e; o[V4_O_IMPELLER_TORQUE] = g->tau_i; o[V4_O_TURBINE_TORQUE] = g->tau_t;
    o[V4_O_SPEED_RATIO] = g->phi; o[V4_O_SLIP_FRONT] = g->front[1]; o[V4_O_SLIP_REAR] = g->rear[1];
    o[V4_O_TIRE_FORCE_FRONT] = g->front[2]; o[V4_O_TIRE_FORCE_REAR] = g->rear[2]; o[V4_O_DRAG_FORCE] = g->drag;
    o[V4_O_ENGINE_STALLED] = y[0] < p->stall_speed; o[V4_O_WHEEL_LIFT_OFF] = g->lift_off;
    o[V4_O_BRAKE_TORQUE] = g->tau_b; o[V4_O_BRAKE_LOCKED] = g->locked; o[V4_O_THROTTLE_EFFECTIVE] = g->throttle;
    /* sensors.WheelSpeedSensor (with its faults) on the axle average and the four wheels, and
     * sensors.Accelerometer */
    int is = p->i_steer;
    double v = y[2], w_w = y[1], kappa = g->kappa, yaw_rate = v * kappa;
    double theta = y[p->i_angle], phi_f = y[is + 4], phi_r = y[is + 5];
    static const int COUNT[5] = {V4_O_WHEEL_PULSE_COUNT, V4_O_WHEEL_PULSE_COUNT_FL, V4_O_WHEEL_PULSE_COUNT_FR,
                                 V4_O_WHEEL_PULSE_COUNT_RL, V4_O_WHEEL_PULSE_COUNT_RR};
    static const int SPEED[5] = {V4_O_WHEEL_SPEED_MEASURED, V4_O_WHEEL_SPEED_MEASURED_FL, V4_O_WHEEL_SPEED_MEASURED_FR,
                                 V4_O_WHEEL_SPEED_MEASURED_RL, V4_O_WHEEL_SPEED_MEASURED_RR};
    double fault = s->inputs[V4_I_FAULT_WHEEL_SENSOR], wheel = s->inputs[V4_I_FAULT_WHEEL_SENSOR_WHEEL];
    double count0 = pulse_count(p, theta), speed0 = measured_speed(p, w_w);
    if (fault == 0.0 && kappa == 0.0 && phi_f == 0.0 && phi_r == 0.0) {
        /* healthy, driving straight with the wheel angles of each axle equal: every wheel reads the axle's values */
        for (int j = 0; j < 5; j++) { o[COUNT[j]] = count0; o[SPEED[j]] = speed0; }
    } else {
        double dphi_f, dphi_r;
        wheel_angle_rates(p, v, yaw_rate, g->tan_d, kappa, &dphi_f, &dphi_r);
        double angle[5] = {theta, theta - phi_f, theta + phi_f, theta - phi_r, theta + phi_r};
        double speed[5] = {w_w, w_w - dphi_f, w_w + dphi_f, w_w - dphi_r, w_w + dphi_r};
        for (int j = 0; j < 5; j++) {
            double hit = (wheel == (double)j || wheel == 0.0) ? fault : 0.0;
            if (hit == 0.0) {
                o[COUNT[j]] = j == 0 ? count0 : pulse_count(p, angle[j]);
                o[SPEED[j]] = j == 0 ? speed0 : measured_speed(p, speed[j]);
            } else {
                const double* hold = j == 0 ? NULL : s->hold_wheel[j - 1];
                o[COUNT[j]] = hold ? hold[0] : s->hold_count;
                o[SPEED[j]] = hit == 1.0 ? (hold ? hold[1] : s->hold_speed) : 0.0;
            }
        }
    }
    o[V4_O_ACCELERATION_MEASURED] = (g->accel - p->cg_b * yaw_rate * yaw_rate) + s->gravity_along * g->cos_p
                                    + p->accelerometer_bias;
    o[V4_O_GEAR_ENGAGED] = s->gear_engaged;
    o[V4_O_BRAKE_APPLIED] = g->applied;
    o[V4_O_PARKING_BRAKE_ENGAGED] = g->engagement == 1.0;
    /* planar motion (Vehicle4WDModel.output_values) */
    double psi_acceleration = g->accel * kappa + v * g->steer_rate * g->sec_d * g->sec_d / p->wheelbase;
    o[V4_O_X_POSITION] = y[is + 1]; o[V4_O_Y_POSITION] = y[is + 2];
    o[V4_O_YAW] = y[is + 3] / DEG; o[V4_O_YAW_RATE] = yaw_rate / DEG;
    o[V4_O_STEERING_ANGLE_MEASURED] = y[is] / DEG;
    o[V4_O_STEERING_WHEEL_ANGLE] = p->steering_ratio * (y[is] / DEG);
    o[V4_O_PATH_CURVATURE] = kappa;
    o[V4_O_PITCH] = y[is + 3] == 0.0 ? s->inputs[V4_I_SLOPE] : asin(s->sin_slope * g->cos_p) / DEG;
    o[V4_O_LATERAL_ACCELERATION_MEASURED] = p->cg_b * psi_acceleration + v * yaw_rate - s->gravity_along * g->sin_p;
    o[V4_O_KINEMATIC_LIMIT] = fabs(v * yaw_rate) > 0.4 * p->gravity;
}

/* ---- Dormand-Prince 5(4) with dense output (integrator.py) ---------------------------------- */
#define A21 (1.0 / 5)
#define A31 (3.0 / 40)
#define A32 (9.0 / 40)
#define A41 (44.0 / 45)
#define A42 (-56.0 / 15)
#define A43 (32.0 / 9)
#define A51 (19372.0 / 6561)
#define A52 (-25360.0 / 2187)
#define A53 (64448.0 / 6561)
#define A54 (-212.0 / 729)
#define A61 (9017.0 / 3168)
#define A62 (-355.0 / 33)
#define A63 (46732.0 / 5247)
#define A64 (49.0 / 176)
#define A65 (-5103.0 / 18656)
#define B1 (35.0 / 384)
#define B3 (500.0 / 1113)
#define B4 (125.0 / 192)
#define B5 (-2187.0 / 6784)
#define B6 (11.0 / 84)
#define E1 (71.0 / 57600)
#define E3 (-71.0 / 16695)
#define E4 (71.0 / 1920)
#define E5 (-17253.0 / 339200)
#define E6 (22.0 / 525)
#define E7 (-1.0 / 40)
static const double P[7][4] = {
    {1.0, -8048581381.0 / 2820520608, 8663915743.0 / 2820520608, -12715105075.0 / 11282082432},
    {0.0, 0.0, 0.0, 0.0},
    {0.0, 131558114200.0 / 32700410799, -68118460800.0 / 10900136933, 87487479700.0 / 32700410799},
    {0.0, -1754552775.0 / 470086768, 14199869525.0 / 1410260304, -10690763975.0 / 1880347072},
    {0.0, 127303824393.0 / 49829197408, -318862633887.0 / 49829197408, 701980252875.0 / 199316789632},
    {0.0, -282668133.0 / 205662961, 2019193451.0 / 616988883, -1453857185.0 / 822651844},
    {0.0, 40617522.0 / 29380423, -110615467.0 / 29380423, 69997945.0 / 29380423},
};

typedef struct { char* msg; int len; } Err;

static int fail(Err* e, const char* text, double t)
{
    snprintf(e->msg, e->len, "%s at t = %.17g", text, t);
    return 1;
}

/* rhs with the diagnostics kept as the "last evaluation" */
static int rhs(const V4Params* p, V4Sim* s, const double* y, double guess, double* d, V4Diag* g, Err* e)
{
    s->evaluations += 1;
    if (evaluate(p, s, y, guess, d, g)) return fail(e, "normal-load loop did not converge", s->t1);
    return 0;
}

/* The planar states at rest: straight ahead (delta = 0) up the fall line (psi = 0) with the steering
 * still. Then delta, Y, psi, phi_f, phi_r have zero derivatives and X that of x, and the vector
 * operations of a step skip them but for X: the same values (y + 0 = y, none of them is ever
 * -0.0: steer_command and the initial yaw add +0.0). Returns how many leading states to update. */
static int moving_states(const V4Params* p, const double* y, const double* k)
{
    int is = p->i_steer;
    return y[is] == 0.0 && y[is + 3] == 0.0 && k[is] == 0.0 ? is : p->ns;
}

static int dp_step(const V4Params* p, V4Sim* s, double h, int keep_size, double* taken, Err* e)
{
    double *y = s->y1, *k1 = s->k1;
    /* zeros past p->ns, so that a saved simulator holds no indeterminate bytes */
    double k2[NS] = {0}, k3[NS] = {0}, k4[NS] = {0}, k5[NS] = {0}, k6[NS] = {0}, k7[NS] = {0};
    double yt[NS] = {0}, y_new[NS] = {0}, factor, err;
    V4Diag g;
    int nv = moving_states(p, y, k1), ix = p->i_steer + 1;
    for (int i = nv; i < p->ns; i++) yt[i] = y_new[i] = y[i];
    for (;;) {
        for (int i = 0; i < nv; i++) yt[i] = y[i] + h * A21 * k1[i];
        if (rhs(p, s, yt, k1[ACCEL], k2, &g, e)) return 1;
        for (int i = 0; i < nv; i++) yt[i] = y[i] + h * (A31 * k1[i] + A32 * k2[i]);
        if (rhs(p, s, yt, k2[ACCEL], k3, &g, e)) return 1;
        for (int i = 0; i < nv; i++) yt[i] = y[i] + h * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i]);
        if (rhs(p, s, yt, k3[ACCEL], k4, &g, e)) return 1;
        for (int i = 0; i < nv; i++) yt[i] = y[i] + h * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i]);
        if (rhs(p, s, yt, k4[ACCEL], k5, &g, e)) return 1;
        for (int i = 0; i < nv; i++)
            yt[i] = y[i] + h * (A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i]);
        if (rhs(p, s, yt, k5[ACCEL], k6, &g, e)) return 1;
        for (int i = 0; i < nv; i++)
            y_new[i] = y[i] + h * (B1 * k1[i] + B3 * k3[i] + B4 * k4[i] + B5 * k5[i] + B6 * k6[i]);
        if (nv < ix) y_new[ix] = y[ix] + h * (B1 * k1[ix] + B3 * k3[ix] + B4 * k4[ix] + B5 * k5[ix] + B6 * k6[ix]);
        if (rhs(p, s, y_new, k6[ACCEL], k7, &g, e)) return 1;
        err = 0.0;
        for (int i = 0; i < p->nnorm; i++) {
            double ei = h * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i]);
            ei = fabs(ei) / (p->rtol * (p->nominal[i] + maxd(fabs(y[i]), fabs(y_new[i]))));
            if (!(ei <= err)) err = ei;
        }
        for (int i = p->i_steer; i < p->i_steer + 4; i++) {      /* delta, X, Y, psi (model.extra_norm) */
            if (nv < ix && i != ix) continue;                   /* resting: no error */
            double ei = h * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i]);
            ei = fabs(ei) / (p->rtol * (p->nominal[i] + maxd(fabs(y[i]), fabs(y_new[i]))));
            if (!(ei <= err)) err = ei;
        }
        if (!isfinite(err)) {
            if (h <= MIN_STEP) return fail(e, "state became non-finite", s->t1);
            s->rejected += 1; h *= 0.1; keep_size = 0;
            continue;
        }
        factor = err == 0.0 ? 5.0 : mind(5.0, maxd(0.2, 0.9 * pow(err, -0.2)));
        if (err <= 1.0) break;
        s->rejected += 1; h *= factor; keep_size = 0;
        if (h < MIN_STEP) return fail(e, "step size fell below 1e-12 s", s->t1);
    }
    s->steps += 1;
    s->t0 = s->t1;
    memcpy(s->y0, y, sizeof s->y0);
    memcpy(s->stages[0], k1, sizeof s->k1);
    memcpy(s->stages[1], k2, sizeof k2); memcpy(s->stages[2], k3, sizeof k3);
    memcpy(s->stages[3], k4, sizeof k4); memcpy(s->stages[4], k5, sizeof k5);
    memcpy(s->stages[5], k6, sizeof k6); memcpy(s->stages[6], k7, sizeof k7);
    s->has_step = 1;
    s->t1 = s->t0 + h;
    memcpy(s->y1, y_new, sizeof s->y1);
    memcpy(s->k1, k7, sizeof s->k1);
    s->end_diag = g;
    s->h = keep_size ? maxd(s->h, h * factor) : h * factor;
    *taken = h;
    return 0;
}

static int isclose13(double a, double b)
{
    return fabs(a - b) <= maxd(1e-13 * maxd(fabs(a), fabs(b)), 1e-13);
}

static int dp_advance(const V4Params* p, V4Sim* s, double t_end, int overshoot, Err* e)
{
    int steps = 0;
    while (s->t1 < t_end && !isclose13(s->t1, t_end)) {
        if (steps == MAX_STEPS_PER_ADVANCE) {
            snprintf(e->msg, e->len, "%d integrator steps did not reach t = %.17g from t = %.17g: use a "
                     "shorter communication step", MAX_STEPS_PER_ADVANCE, t_end, s->t1);
            return 1;
        }
        steps++;
        double remaining = t_end - s->t1, taken;
        int cut = !overshoot && s->h >= remaining * (1.0 - 1e-12);
        if (dp_step(p, s, cut ? remaining : s->h, cut, &taken, e)) return 1;
        if (taken == remaining) s->t1 = t_end;
    }
    return 0;
}

static void dp_value_at(const V4Params* p, const V4Sim* s, double t, double* out)
{
    if (t == s->t1 || !s->has_step) { memcpy(out, s->y1, sizeof s->y1); return; }
    double h = s->t1 - s->t0, x = (t - s->t0) / h, x2 = x * x, x3 = x2 * x, x4 = x3 * x, w[7];
    for (int j = 0; j < 7; j++) w[j] = h * (P[j][0] * x + P[j][1] * x2 + P[j][2] * x3 + P[j][3] * x4);
    int nv = moving_states(p, s->y0, s->stages[0]), ix = p->i_steer + 1;
    memcpy(out, s->y0, sizeof s->y0);    /* the entries past p->ns are 0, those of resting planar states constant */
    for (int i = 0; i < NS; i++)
        if (i < nv || i == ix)
            out[i] = s->y0[i] + w[0] * s->stages[0][i] + w[2] * s->stages[2][i] + w[3] * s->stages[3][i]
                     + w[4] * s->stages[4][i] + w[5] * s->stages[5][i] + w[6] * s->stages[6][i];
}

static double dp_accel_at(const V4Sim* s, double t)
{
    if (!s->has_step || t >= s->t1) return s->k1[ACCEL];
    double a0 = s->stages[0][ACCEL], a1 = s->k1[ACCEL];
    return a0 + (a1 - a0) * (t - s->t0) / (s->t1 - s->t0);
}

static int dp_start(const V4Params* p, V4Sim* s, double t, const double* y, Err* e)
{
    V4Diag g;
    double k[NS] = {0};
    memcpy(s->y1, y, sizeof s->y1);
    s->t1 = t;
    s->has_step = 0;
    s->evaluations += 1;
    if (evaluate(p, s, s->y1, 0.0, k, &g)) return fail(e, "normal-load loop did not converge", t);
    memcpy(s->k1, k, sizeof k);
    s->end_diag = g;
    return 0;
}

/* ---- parameters (Vehicle4WDModel.__init__ and the blocks' constructors) --------------------- */
static const double STATE_NOMINAL[6] = {100.0, 10.0, 1.0, 1.0, 1e-3, 1e-3};   /* model.STATE_NOMINAL */

/* tire.magic_formula_B: the stiffness factor that puts the Magic Formula's peak at peak_slip */
static double magic_formula_B(double C, double E, double peak_slip)
{
    double target = tan(HALF_PI / C), z = target;
    for (int i = 0; i < 100; i++) {
        double g = (1.0 - E) * z + E * atan(z) - target;
        double dz = g / ((1.0 - E) + E / (1.0 + z * z));
        z -= dz;
        if (fabs(dz) < 1e-15 * maxd(1.0, fabs(z))) break;
    }
    return z / peak_slip;
}

/* Derive everything from the parameter values (parameters.PARAMETERS order, in their FMU units;
 * Integers and Booleans as doubles). Returns nonzero with a message if they are inconsistent. */
int v4_setup(V4Params* p, const double* v, char* msg, int len)
{
    memset(p, 0, sizeof *p);
    double C = v[V4_P_MF_SHAPE_C], E = v[V4_P_MF_CURVATURE_E];
    if (!(1.0 < C && C < 2.0) || !(E < 1.0)) {
        snprintf(msg, len, "Magic Formula needs 1 < C < 2 and E < 1, got C = %.17g, E = %.17g", C, E);
        return 1;
    }
    p->npts = NTC;
    for (int i = 0; i < NTC; i++) {
        p->phi[i] = v[V4_P_TC_SPEED_RATIO_1 + i];
        p->tr[i] = v[V4_P_TC_TORQUE_RATIO_1 + i];
        p->k[i] = v[V4_P_TC_CAPACITY_FACTOR_1 + i];
        if ((i > 0 && !(p->phi[i] > p->phi[i - 1])) || !(p->phi[i] < 1.0)) {
            snprintf(msg, len, "torque-converter speed ratios must increase strictly and stay below 1");
            return 1;
        }
    }
    double n = v[V4_P_WHEELS_PER_AXLE], a = v[V4_P_CG_TO_FRONT_AXLE], b = v[V4_P_CG_TO_REAR_AXLE];
    /* body.VehicleBody */
    p->mass = v[V4_P_MASS]; p->cg_a = a; p->cg_b = b; p->h = v[V4_P_CG_HEIGHT]; p->n = n;
    p->gravity = v[V4_P_GRAVITY];
    p->drag_gain = 0.5 * v[V4_P_DRAG_COEFFICIENT] * v[V4_P_AIR_DENSITY] * v[V4_P_FRONTAL_AREA];
    p->load_divisor = n * (a + b);
    /* tire.Tire */
    p->radius = v[V4_P_WHEEL_RADIUS]; p->stiffness = v[V4_P_TIRE_STIFFNESS]; p->damping = v[V4_P_TIRE_DAMPING];
    p->crr = v[V4_P_ROLLING_RESISTANCE]; p->vrr = v[V4_P_ROLLING_RESISTANCE_SPEED];
    p->B = magic_formula_B(C, E, v[V4_P_PEAK_SLIP]); p->C = C;
    p->D = v[V4_P_PEAK_FORCE] / v[V4_P_RATED_LOAD]; p->E = E;
    p->per_load = p->B * p->C * p->D;
    /* engine.Engine */
    p->w0 = v[V4_P_ENGINE_SPEED_AT_MAX_POWER] * RPM;
    p->fade_band = FADE_BAND_RPM * RPM;
    p->fade_low = (v[V4_P_ENGINE_STALL_SPEED] - FADE_BAND_RPM) * RPM;
    p->fade_high = (v[V4_P_ENGINE_MAX_SPEED] + FADE_BAND_RPM) * RPM;
    p->stall_speed = v[V4_P_ENGINE_STALL_SPEED] * RPM;
    p->engine_inertia = v[V4_P_ENGINE_INERTIA];
    p->torque_scale = v[V4_P_ENGINE_MAX_POWER] / p->w0;
    p->idle_speed = v[V4_P_ENGINE_IDLE_SPEED] * RPM;
    p->idle_band = v[V4_P_ENGINE_IDLE_BAND] * RPM;
    /* driveline.Driveline, brake.Brake */
    double gd = v[V4_P_DIFFERENTIAL_RATIO];
    p->total_ratio = v[V4_P_GEAR_RATIO] * gd;
    p->reverse_ratio = -v[V4_P_REVERSE_GEAR_RATIO] * gd;
    p->equivalent_inertia = 2.0 * n * v[V4_P_WHEEL_INERTIA] + pow(gd, 2.0) * v[V4_P_DRIVESHAFT_INERTIA];
    p->brake_max_torque = v[V4_P_BRAKE_MAX_TORQUE];
    p->stick_speed = v[V4_P_BRAKE_STICK_SPEED];
    p->stick_time = v[V4_P_BRAKE_STICK_TIME];
    /* sensors, actuators, parking brake; the state layout (model.Vehicle4WDModel.__init__) */
    p->engine_tc = v[V4_P_ENGINE_TIME_CONSTANT];
    p->brake_tc = v[V4_P_BRAKE_TIME_CONSTANT];
    p->shift_time = v[V4_P_GEAR_SHIFT_TIME];
    p->epb_max_torque = v[V4_P_PARKING_BRAKE_MAX_TORQUE];
    p->epb_apply_time = v[V4_P_PARKING_BRAKE_APPLY_TIME];
    p->pulses_per_revolution = v[V4_P_WHEEL_PULSES_PER_REVOLUTION];
    p->sensor_min_speed = v[V4_P_WHEEL_SPEED_SENSOR_MIN_SPEED];
    p->accelerometer_bias = v[V4_P_ACCELEROMETER_BIAS];
    int ns = 6;
    memcpy(p->nominal, STATE_NOMINAL, sizeof STATE_NOMINAL);
    p->i_tau = p->engine_tc > 0.0 ? ns++ : -1;
    if (p->i_tau >= 0) p->nominal[p->i_tau] = 100.0;        /* model.LAG_NOMINAL */
    p->i_brake = p->brake_tc > 0.0 ? ns++ : -1;
    if (p->i_brake >= 0) p->nominal[p->i_brake] = 1.0;
    p->nnorm = ns;
    p->i_angle = ns++;
    p->i_epb = ns++;
    p->i_steer = ns;
    for (int i = 0; i < 4; i++) p->nominal[ns + i] = 1.0;       /* model.PLANAR_NOMINAL */
    ns += 6;
    p->ns = ns;
    /* steering.SteeringActuator, steering.SingleTrack */
    p->wheelbase = a + b;
    p->half_track = 0.5 * v[V4_P_TRACK_WIDTH];
    double m = v[V4_P_MASS], kz = v[V4_P_YAW_RADIUS_OF_GYRATION];
    p->yaw_inertia = m * b * b + m * kz * kz;
    p->two_r = 2.0 * p->radius;
    p->steer_max = v[V4_P_MAX_STEERING_ANGLE] * DEG;
    p->steer_rate = v[V4_P_STEERING_RATE_MAX] * DEG;
    p->steer_tc = v[V4_P_STEERING_TIME_CONSTANT];
    p->dead_time = v[V4_P_STEERING_DEAD_TIME];
    p->steering_ratio = v[V4_P_STEERING_RATIO];
    /* torque_converter.TorqueConverter */
    p->c_last = 1.0 / (p->k[NTC - 1] * p->k[NTC - 1]);
    p->rtol = v[V4_P_SOLVER_TOLERANCE];
    p->fixed = v[V4_P_SOLVER] == 1.0;
    p->fixed_step = v[V4_P_FIXED_STEP];
    /* Vehicle4WDModel.initial_state */
    p->y0[0] = v[V4_P_ENGINE_INITIAL_SPEED] * RPM;
    p->y0[1] = v[V4_P_INITIAL_SPEED] / p->radius;
    p->y0[2] = v[V4_P_INITIAL_SPEED];
    p->y0[p->i_steer + 3] = v[V4_P_INITIAL_YAW] * DEG + 0.0;
    return 0;
}

/* ---- the Simulator (model.Simulator) ------------------------------------------------------- */
static void engage(const V4Params* p, V4Sim* s, double gear)       /* Vehicle4WDModel.engage */
{
    s->gear_engaged = gear;
    s->ratio = gear == 0.0 ? 0.0 : (gear == 1.0 ? p->total_ratio : p->reverse_ratio);
}

static int check_sensor_wheel(double wheel, Err* e)      /* model._check_sensor_wheel */
{
    if (wheel == 0.0 || wheel == 1.0 || wheel == 2.0 || wheel == 3.0 || wheel == 4.0) return 0;
    snprintf(e->msg, e->len, "fault_wheel_sensor_wheel = %.17g; wheels are 0 (all), 1 FL, 2 FR, 3 RL, 4 RR", wheel);
    return 1;
}

static int hold_inputs(const V4Params* p, V4Sim* s, const double* inputs, Err* e)
{   /* Vehicle4WDModel.set_inputs */
    double gear = inputs[V4_I_GEAR], fault = inputs[V4_I_FAULT_WHEEL_SENSOR];
    if (!(gear == -1.0 || gear == 0.0 || gear == 1.0)) {
        snprintf(e->msg, e->len, "gear = %.17g; gears are R = -1, N = 0, D = 1", gear);
        return 1;
    }
    if (!(fault == 0.0 || fault == 1.0 || fault == 2.0)) {
        snprintf(e->msg, e->len, "fault_wheel_sensor = %.17g; faults are 0, 1, 2", fault);
        return 1;
    }
    double stuck = inputs[V4_I_FAULT_STEERING];
    if (!(stuck == 0.0 || stuck == 1.0)) {
        snprintf(e->msg, e->len, "fault_steering = %.17g; faults are 0, 1", stuck);
        return 1;
    }
    if (check_sensor_wheel(inputs[V4_I_FAULT_WHEEL_SENSOR_WHEEL], e)) return 1;
    memcpy(s->inputs, inputs, sizeof s->inputs);
    double w = p->mass * p->gravity, slope = inputs[V4_I_SLOPE] * DEG;
    s->sin_slope = sin(slope);
    s->weight_along = w * sin(slope);
    s->weight_normal = w * cos(slope);
    s->gravity_along = p->gravity * sin(slope);
    engage(p, s, gear);
    return 0;
}

/* brake.ParkingBrake.motion: de/dt and the kink from the current engagement and request */
static void parking_brake_motion(const V4Params* p, V4Sim* s)
{
    double e = s->state[p->i_epb];
    int requested = s->inputs[V4_I_PARKING_BRAKE] != 0.0;
    double target = requested ? 1.0 : 0.0;
    if (e == target) { s->epb_rate = 0.0; s->has_kink = 0.0; s->epb_kink = 0.0; return; }
    s->has_kink = 1.0;
    if (requested) { s->epb_rate = 1.0 / p->epb_apply_time; s->epb_kink = s->time + (1.0 - e) * p->epb_apply_time; }
    else { s->epb_rate = -1.0 / p->epb_apply_time; s->epb_kink = s->time + e * p->epb_apply_time; }
}

/* model.Simulator._set_steering_motion (SteeringActuator.motion): the rate limit's rate and kink from y at t */
static void steering_motion(const V4Params* p, V4Sim* s, const double* y, double t)
{
    double angle = y[p->i_steer], command = s->steer_cmd;
    s->has_steer_kink = 1.0;
    if (s->inputs[V4_I_FAULT_STEERING] == 1.0 || p->steer_tc > 0.0 || angle == command) {
        s->steer_rate = 0.0; s->has_steer_kink = 0.0; s->steer_kink = 0.0;
    } else if (command > angle) {
        s->steer_rate = p->steer_rate; s->steer_kink = t + (command - angle) / p->steer_rate;
    } else {
        s->steer_rate = -p->steer_rate; s->steer_kink = t + (angle - command) / p->steer_rate;
    }
}

static int isclose13(double a, double b);

/* whether a known instant at x is due: by `due` (adaptive mode) or at substep boundary `due` (fixed) */
static int is_due(double x, double due, int fixed) { return x <= due || (fixed && isclose13(x, due)); }

/* model.Simulator._pass_steering: delta reaches its command, the dead-time queue hands over the
 * requests that are due; then the rate limit's motion from there */
static void pass_steering(const V4Params* p, V4Sim* s, double* y, double t, double due, int fixed)
{
    int changed = 0;
    if (s->has_steer_kink != 0.0 && is_due(s->steer_kink, due, fixed)) {
        y[p->i_steer] = s->steer_cmd;
        s->has_steer_kink = 0.0; s->steer_kink = 0.0;
        changed = 1;
    }
    while (s->queue_count > 0.0 && is_due(s->queue_time[(int)s->queue_head], due, fixed)) {
        s->steer_cmd = steer_command(p, s->queue_value[(int)s->queue_head]);
        s->queue_head = (double)(((int)s->queue_head + 1) % STEER_QUEUE);
        s->queue_count -= 1.0;
        changed = 1;
    }
    if (changed) steering_motion(p, s, y, t);
}

int v4_init(const V4Params* p, V4Sim* s, const double* inputs, double start_time, char* msg, int len)
{
    Err e = {msg, len};
    memset(s, 0, sizeof *s);
    if (!isfinite(start_time)) return fail(&e, "start time is not finite", start_time);
    if (hold_inputs(p, s, inputs, &e)) return 1;
    memcpy(s->state, p->y0, sizeof s->state);        /* Vehicle4WDModel.initial_state */
    double throttle;
    if (p->i_tau >= 0) s->state[p->i_tau] = engine_command(p, s, s->state[0], &throttle);
    if (p->i_brake >= 0) s->state[p->i_brake] = inputs[V4_I_BRAKE];
    s->state[p->i_angle] = 0.0;
    s->state[p->i_epb] = inputs[V4_I_PARKING_BRAKE] != 0.0 ? 1.0 : 0.0;
    s->state[p->i_steer] = steer_command(p, inputs[V4_I_STEERING_ANGLE]);
    s->steer_cmd = s->state[p->i_steer];
    s->time = start_time;
    s->h = 1e-4;
    s->inputs_held = 1;
    if (dp_start(p, s, start_time, s->state, &e)) return 1;
    fill_outputs(p, s, s->state, &s->end_diag, s->outputs);
    return 0;
}

/* model.Simulator.set_inputs; with `save`, a refusal leaves the simulator as it was (else the caller restores it) */
static int set_inputs(const V4Params* p, V4Sim* s, const double* inputs, Err* ep, int save)
{
    Err e = *ep;
    int held = 1;
    for (int i = 0; i < V4_NINPUTS; i++)
        if (i != V4_I_FAULT_WHEEL_SENSOR && i != V4_I_FAULT_WHEEL_SENSOR_WHEEL
            && !(fabs(inputs[i] - s->inputs[i]) <= INPUT_RESOLUTION * maxd(1.0, fabs(s->inputs[i])))) held = 0;
    double fault = inputs[V4_I_FAULT_WHEEL_SENSOR], wheel = inputs[V4_I_FAULT_WHEEL_SENSOR_WHEEL];
    if (fault != s->inputs[V4_I_FAULT_WHEEL_SENSOR] || wheel != s->inputs[V4_I_FAULT_WHEEL_SENSOR_WHEEL]) {
        if (!(fault == 0.0 || fault == 1.0 || fault == 2.0)) {
            snprintf(e.msg, e.len, "fault_wheel_sensor = %.17g; faults are 0, 1, 2", fault);
            return 1;
        }
        if (check_sensor_wheel(wheel, &e)) return 1;
        s->hold_count = s->outputs[V4_O_WHEEL_PULSE_COUNT];
        s->hold_speed = s->outputs[V4_O_WHEEL_SPEED_MEASURED];
        static const int COUNT[4] = {V4_O_WHEEL_PULSE_COUNT_FL, V4_O_WHEEL_PULSE_COUNT_FR, V4_O_WHEEL_PULSE_COUNT_RL,
                                     V4_O_WHEEL_PULSE_COUNT_RR};
        static const int SPEED[4] = {V4_O_WHEEL_SPEED_MEASURED_FL, V4_O_WHEEL_SPEED_MEASURED_FR,
                                     V4_O_WHEEL_SPEED_MEASURED_RL, V4_O_WHEEL_SPEED_MEASURED_RR};
        for (int j = 0; j < 4; j++) { s->hold_wheel[j][0] = s->outputs[COUNT[j]]; s->hold_wheel[j][1] = s->outputs[SPEED[j]]; }
        s->inputs[V4_I_FAULT_WHEEL_SENSOR] = fault;
        s->inputs[V4_I_FAULT_WHEEL_SENSOR_WHEEL] = wheel;
    }
    if (!held) {
        V4Sim saved;
        int steer = inputs[V4_I_STEERING_ANGLE] != s->inputs[V4_I_STEERING_ANGLE];
        int delayed = steer && p->dead_time > 0.0;
        if (delayed && s->queue_count == STEER_QUEUE) {
            snprintf(e.msg, e.len, "steering_angle: the dead-time queue holds at most %d pending changes "
                     "(steering_dead_time = %.17g s): use a longer communication step", STEER_QUEUE, p->dead_time);
            return 1;
        }
        if (save) memcpy(&saved, s, V4_SIM_SAVED);
        if (inputs[V4_I_GEAR] != s->inputs[V4_I_GEAR] && p->shift_time > 0.0) {
            s->has_shift = 1.0; s->shift_end = s->time + p->shift_time;
        }
        if (hold_inputs(p, s, inputs, &e)) { if (save) memcpy(s, &saved, V4_SIM_SAVED); return 1; }
        if (s->has_shift != 0.0) engage(p, s, 0.0);
        if (delayed) {
            int k = ((int)s->queue_head + (int)s->queue_count) % STEER_QUEUE;
            s->queue_time[k] = s->time + p->dead_time;
            s->queue_value[k] = inputs[V4_I_STEERING_ANGLE];
            s->queue_count += 1.0;
        } else if (steer) {
            s->steer_cmd = steer_command(p, inputs[V4_I_STEERING_ANGLE]);
        }
        parking_brake_motion(p, s);
        steering_motion(p, s, s->state, s->time);
        s->t0 = 0; s->has_step = 0;
        if (!p->fixed && dp_start(p, s, s->time, s->state, &e)) { if (save) memcpy(s, &saved, V4_SIM_SAVED); return 1; }
    }
    s->inputs_held = held;
    return 0;
}

int v4_set_inputs(const V4Params* p, V4Sim* s, const double* inputs, char* msg, int len)
{
    Err e = {msg, len};
    return set_inputs(p, s, inputs, &e, 1);
}

/* model.Simulator._next_instant: 1 and its time if a known instant is pending */
static int next_instant(const V4Sim* s, double* t)
{
    if (s->has_shift == 0.0 && s->has_kink == 0.0 && s->has_steer_kink == 0.0 && s->queue_count == 0.0) return 0;
    double times[4];
    int n = 0;
    if (s->has_shift != 0.0) times[n++] = s->shift_end;
    if (s->has_kink != 0.0) times[n++] = s->epb_kink;
    if (s->has_steer_kink != 0.0) times[n++] = s->steer_kink;
    if (s->queue_count > 0.0) times[n++] = s->queue_time[(int)s->queue_head];
    if (!n) return 0;
    *t = times[0];
    for (int i = 1; i < n; i++) *t = mind(*t, times[i]);
    return 1;
}

/* model.Simulator._pass_instant */
static int pass_instant(const V4Params* p, V4Sim* s, double t, double due, Err* e)
{
    double y[NS];
    dp_value_at(p, s, t, y);
    y[0] = y[0] < 0.0 ? 0.0 : y[0];
    if (s->has_shift != 0.0 && s->shift_end <= due) {
        s->has_shift = 0.0; s->shift_end = 0.0;
        engage(p, s, s->inputs[V4_I_GEAR]);
    }
    if (s->has_kink != 0.0 && s->epb_kink <= due) {
        y[p->i_epb] = s->inputs[V4_I_PARKING_BRAKE] != 0.0 ? 1.0 : 0.0;
        s->epb_rate = 0.0; s->has_kink = 0.0; s->epb_kink = 0.0;
    }
    pass_steering(p, s, y, t, due, 0);
    memcpy(s->state, y, sizeof s->state);
    s->time = t;
    return dp_start(p, s, t, s->state, e);
}

/* model.Simulator._pass_due: the fixed-step mode's known instants due at substep boundary t */
static void pass_due(const V4Params* p, V4Sim* s, double* y, double t)
{
    if (s->has_shift != 0.0 && (s->shift_end <= t || isclose13(s->shift_end, t))) {
        s->has_shift = 0.0; s->shift_end = 0.0;
        engage(p, s, s->inputs[V4_I_GEAR]);
    }
    if (s->has_kink != 0.0 && (s->epb_kink <= t || isclose13(s->epb_kink, t))) {
        y[p->i_epb] = s->inputs[V4_I_PARKING_BRAKE] != 0.0 ? 1.0 : 0.0;
        s->epb_rate = 0.0; s->has_kink = 0.0; s->epb_kink = 0.0;
    }
    pass_steering(p, s, y, t, t, 1);
}

/* model.Simulator._advance_fixed: ceil(H / fixed_step) classical RK4 substeps, 4 evaluations each,
 * one more for the outputs */
static int advance_fixed(const V4Params* p, V4Sim* s, double t_end, Err* e)
{
    double t0 = s->time, H = t_end - t0;
    double nn = ceil(H / p->fixed_step * (1.0 - 1e-9));
    if (nn < 1.0) nn = 1.0;
    if (nn > MAX_STEPS_PER_ADVANCE) {
        snprintf(e->msg, e->len, "a communication step of %.17g s needs %.0f substeps of %.17g s (at most %d): use a "
                 "shorter communication step", H, nn, p->fixed_step, MAX_STEPS_PER_ADVANCE);
        return 1;
    }
    int n = (int)nn;
    double h = H / n, half = 0.5 * h, sixth = h / 6.0;
    /* y is copied whole; the stages and their derivatives are written up to p->ns before they are
     * read, and nothing past it is read or saved */
    double y[NS], yt[NS], k1[NS], k2[NS], k3[NS], k4[NS];
    double guess = s->outputs[V4_O_ACCELERATION];
    V4Diag g;
    memcpy(y, s->state, sizeof y);
    for (int k = 0; k < n; k++) {
        pass_due(p, s, y, k == 0 ? t0 : t0 + k * h);
        if (rhs(p, s, y, guess, k1, &g, e)) return 1;
        int nv = moving_states(p, y, k1), ix = p->i_steer + 1;
        for (int i = nv; i < p->ns; i++) yt[i] = y[i];
        for (int i = 0; i < nv; i++) yt[i] = y[i] + half * k1[i];
        if (rhs(p, s, yt, k1[ACCEL], k2, &g, e)) return 1;
        for (int i = 0; i < nv; i++) yt[i] = y[i] + half * k2[i];
        if (rhs(p, s, yt, k2[ACCEL], k3, &g, e)) return 1;
        for (int i = 0; i < nv; i++) yt[i] = y[i] + h * k3[i];
        if (rhs(p, s, yt, k3[ACCEL], k4, &g, e)) return 1;
        guess = k4[ACCEL];
        for (int i = 0; i < nv; i++) y[i] = y[i] + sixth * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        if (nv < ix) y[ix] = y[ix] + sixth * (k1[ix] + 2.0 * k2[ix] + 2.0 * k3[ix] + k4[ix]);
        y[0] = y[0] < 0.0 ? 0.0 : y[0];
        for (int i = 0; i < p->ns; i++)
            if (!isfinite(y[i])) return fail(e, "state became non-finite", t0 + (k + 1) * h);
    }
    pass_due(p, s, y, t_end);
    double d[NS] = {0};
    s->evaluations += 1;
    if (evaluate(p, s, y, guess, d, &g)) return fail(e, "normal-load loop did not converge", t_end);
    memcpy(s->state, y, sizeof s->state);
    s->time = t_end;
    /* the adaptive integrator's record follows the time (a restart that keeps the last derivative),
     * so that a saved state passes the same checks in both modes */
    s->has_step = 0; s->t1 = t_end;
    memcpy(s->y1, y, sizeof s->y1);
    fill_outputs(p, s, y, &g, s->outputs);
    return 0;
}

static int advance_to(const V4Params* p, V4Sim* s, double t_end, Err* e)
{
    double y[NS], t;
    if (p->fixed) return advance_fixed(p, s, t_end, e);
    while (next_instant(s, &t) && (t <= t_end || isclose13(t, t_end))) {
        double at = mind(t, t_end);
        if (dp_advance(p, s, at, 0, e) || pass_instant(p, s, at, t, e)) return 1;
    }
    if (dp_advance(p, s, t_end, s->inputs_held && !next_instant(s, &t), e)) return 1;
    if (s->y1[0] < 0.0) {
        dp_value_at(p, s, t_end, y);
        y[0] = y[0] < 0.0 ? 0.0 : y[0];
        if (dp_start(p, s, t_end, y, e)) return 1;
    }
    dp_value_at(p, s, t_end, y);
    for (int i = 0; i < p->ns; i++)
        if (!isfinite(y[i])) return fail(e, "state became non-finite", t_end);
    V4Diag g;
    if (s->t1 != t_end) {
        double d[NS] = {0};
        s->evaluations += 1;
        if (evaluate(p, s, y, dp_accel_at(s, t_end), d, &g)) return fail(e, "normal-load loop did not converge", t_end);
    } else {
        g = s->end_diag;
    }
    memcpy(s->state, y, sizeof s->state);
    s->time = t_end;
    fill_outputs(p, s, y, &g, s->outputs);
    return 0;
}

/* One communication step of an FMU (the native FMI layer's DoStep): the inputs, then advance to
 * t_end. `before` receives the simulator as it was (its first V4_SIM_SAVED bytes), and on failure
 * the simulator is restored from it: one copy per step instead of set_inputs' and advance's own. */
int v4_step(const V4Params* p, V4Sim* s, const double* inputs, double t_end, V4Sim* before, char* msg, int len)
{
    Err e = {msg, len};
    memcpy(before, s, V4_SIM_SAVED);
    if (set_inputs(p, s, inputs, &e, 0)
        || (!isfinite(t_end) ? fail(&e, "target time is not finite", s->time) : advance_to(p, s, t_end, &e))) {
        memcpy(s, before, V4_SIM_SAVED);
        return 1;
    }
    return 0;
}

/* Advance to t_end; on failure the simulator is left as it was (the last good state). */
int v4_advance_to(const V4Params* p, V4Sim* s, double t_end, char* msg, int len)
{
    Err e = {msg, len};
    if (!isfinite(t_end)) return fail(&e, "target time is not finite", s->time);
    /* Without a pending instant, and in the adaptive mode without an integrator step to take (the
     * step runs past t_end: dense output) or a projected engine speed, advance_to changes nothing
     * but the evaluation counter before its last failure point: then only that is saved (most
     * communication steps; the copy of the simulator would be a good part of their cost). */
    double t;
    int light = !next_instant(s, &t)
                && (p->fixed || (!(s->t1 < t_end && !isclose13(s->t1, t_end)) && !(s->y1[0] < 0.0)));
    if (light) {
        double evaluations = s->evaluations;
        if (advance_to(p, s, t_end, &e)) { s->evaluations = evaluations; return 1; }
        return 0;
    }
    V4Sim saved;
    memcpy(&saved, s, V4_SIM_SAVED);
    if (advance_to(p, s, t_end, &e)) { memcpy(s, &saved, V4_SIM_SAVED); return 1; }
    return 0;
}

/* state_check.steering: the command within +-delta_max, the rate limit's rate and kink, the angle at
 * the command when it rests, the dead-time queue's requests in range, in order and due within one
 * dead time */
static int check_steering(const V4Params* p, const V4Sim* s, char* msg, int len)
{
    double slack = 1e-9 * (1.0 + fabs(s->time)), cmd = s->steer_cmd, rate = s->steer_rate;
    if (!(isfinite(cmd) && fabs(cmd) <= p->steer_max)) {
        snprintf(msg, len, "steering command %.17g rad is outside +-max_steering_angle", cmd);
        return 1;
    }
    int free = p->steer_tc == 0.0 && s->inputs[V4_I_FAULT_STEERING] != 1.0;
    if (!(s->has_steer_kink == 0.0 || s->has_steer_kink == 1.0)
        || (s->has_steer_kink == 0.0 && (rate != 0.0 || s->steer_kink != 0.0 || (free && s->state[p->i_steer] != cmd)))
        || (s->has_steer_kink != 0.0 && !(free && (rate == p->steer_rate || rate == -p->steer_rate)
                                           && s->time - slack <= s->steer_kink
                                           && s->steer_kink <= s->time + 2.0 * p->steer_max / p->steer_rate + slack))) {
        snprintf(msg, len, "the steering rate limit, its kink and its command do not match the actuator");
        return 1;
    }
    double head = s->queue_head, count = s->queue_count;
    if (!(head >= 0.0 && head < STEER_QUEUE && head == floor(head) && count >= 0.0 && count == floor(count)
          && count <= (p->dead_time > 0.0 ? STEER_QUEUE : 0))) {
        snprintf(msg, len, "the steering dead-time queue is not a ring of at most %d requests (none without a dead time)",
                 STEER_QUEUE);
        return 1;
    }
    double last = s->time - slack;
    for (int i = 0; i < (int)count; i++) {
        int k = ((int)head + i) % STEER_QUEUE;
        double due = s->queue_time[k], angle = s->queue_value[k];
        if (!(isfinite(due) && last <= due && due <= s->time + p->dead_time + slack && isfinite(angle)
              && V4_I_STEERING_ANGLE_MIN <= angle && angle <= V4_I_STEERING_ANGLE_MAX)) {
            snprintf(msg, len, "steering dead-time request (%.17g, %.17g) is out of order, not within one dead time of "
                     "t = %.17g or outside the steering_angle range", due, angle, s->time);
            return 1;
        }
        last = due;
    }
    return 0;
}

/* A simulator restored from a saved state (kernel.CompiledSimulator.restore, the native FMU's
 * fmi2SetFMUstate): the quantities derived from the held inputs are those hold_inputs derives, the
 * engaged gear and the parking-brake rate follow from the pending instants, which lie within one
 * shift / apply time, the engagement e is in [0, 1] (at its bound without a kink), the held
 * sensor count is a whole number and the entries past p->ns are 0 (state_check.discrete checks
 * the same of the Python simulator). Returns nonzero with a message otherwise. */
int v4_check_sim(const V4Params* p, const V4Sim* s, char* msg, int len)
{
    Err e = {msg, len};
    V4Sim d = *s;
    if (hold_inputs(p, &d, s->inputs, &e)) return 1;
    if (d.weight_along != s->weight_along || d.weight_normal != s->weight_normal
        || d.gravity_along != s->gravity_along || d.sin_slope != s->sin_slope) {
        snprintf(msg, len, "the quantities derived from the held inputs do not match them (a state of other parameters?)");
        return 1;
    }
    if (!(s->has_shift == 0.0 || s->has_shift == 1.0) || !(s->has_kink == 0.0 || s->has_kink == 1.0)) {
        snprintf(msg, len, "the kernel's instant flags are not 0 or 1");
        return 1;
    }
    double slack = 1e-9 * (1.0 + fabs(s->time)), eng = s->state[p->i_epb];
    int requested = s->inputs[V4_I_PARKING_BRAKE] != 0.0;
    if (s->has_shift != 0.0) engage(p, &d, 0.0);
    double rate = s->has_kink == 0.0 ? 0.0 : (requested ? 1.0 : -1.0) / p->epb_apply_time;
    int ok = d.gear_engaged == s->gear_engaged && d.ratio == s->ratio && rate == s->epb_rate
             && (s->has_shift == 0.0 || (p->shift_time > 0.0 && s->time - slack <= s->shift_end
                                          && s->shift_end <= s->time + p->shift_time + slack))
             && -1e-9 <= eng && eng <= 1.0 + 1e-9
             && (s->has_kink != 0.0 ? (s->time - slack <= s->epb_kink && s->epb_kink <= s->time + p->epb_apply_time + slack)
                                    : eng == (requested ? 1.0 : 0.0))
             && s->hold_count == floor(s->hold_count)
             && s->hold_count >= -2147483648.0 && s->hold_count <= 2147483647.0 && isfinite(s->hold_speed);
    for (int j = 0; ok && j < 4; j++)
        ok = s->hold_wheel[j][0] == floor(s->hold_wheel[j][0]) && s->hold_wheel[j][0] >= -2147483648.0
             && s->hold_wheel[j][0] <= 2147483647.0 && isfinite(s->hold_wheel[j][1]);
    for (int i = p->ns; ok && i < NS; i++)
        ok = s->state[i] == 0.0 && s->y1[i] == 0.0 && s->k1[i] == 0.0;
    if (!ok) {
        snprintf(msg, len, "the engaged gear, the parking brake, the pending instants or the held sensor values "
                 "do not match the held inputs");
        return 1;
    }
    return check_steering(p, s, msg, len);
}

/* the model alone, for tests: derivatives and outputs at state y under the held inputs */
int v4_evaluate(const V4Params* p, const V4Sim* s, const double* y, double guess, double* d, double* outputs)
{
    V4Diag g;
    if (evaluate(p, s, y, guess, d, &g)) return 1;
    fill_outputs(p, s, y, &g, outputs);
    return 0;
}

int v4_sizes(int* params, int* sim) { *params = (int)sizeof(V4Params); *sim = (int)sizeof(V4Sim); return 0; }

/* the state layout of a parameter set (model.Vehicle4WDModel: state_names, nominal) */
int v4_layout(const V4Params* p, int* ns, int* nnorm) { *ns = p->ns; *nnorm = p->nnorm; return 0; }
