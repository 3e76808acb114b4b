"""The assembled Vehicle4WD model: blocks wired as in MODEL_SPEC §1, states, right-hand side,
outputs and time stepping. Plain Python and `math` only: this module runs inside the FMU.

States y = (w_e [rad/s], w_w [rad/s], V_x [m/s], x [m], u_f [m], u_r [m]).
Inputs (held over a communication step): slope [deg], wind speed [m/s], throttle, brake, gear.

The normal loads depend on dV_x/dt and dV_x/dt on the loads through the tire forces (§4.5). The
loop is solved at every evaluation for a = dV_x/dt (`solve_load_loop`) to |r| < 1e-10 m/s^2. The
integrator seeds it with the acceleration of the previous stage, which it keeps in its own state,
so a run replays bit-identically from a saved FMU state.
"""
import math

from .body import VehicleBody
from .brake import Brake
from .driveline import GEARS, NEUTRAL, Driveline
from .engine import RPM, Engine
from .integrator import DormandPrince, IntegrationError
from . import state_check
from .parameters import DEFAULTS, INPUT_NAMES, OUTPUTS, PARAMETERS, tc_names
from .tire import Tire
from .torque_converter import TorqueConverter

INPUT_RESOLUTION = 1e-12  # relative input change below which the inputs count as held
LOOP_TOLERANCE = 1e-10   # m/s^2, MODEL_SPEC §4.5
LOOP_MAX_ITERATIONS = 200
SECANT_ITERATIONS = 12
DEG = math.pi / 180.0
OUTPUT_NAMES = [v.name for v in OUTPUTS]
STATE_NAMES = ("engine_speed", "wheel_speed", "vehicle_speed", "position", "deflection_front",
               "deflection_rear")
# magnitudes for the integrator's error scale (rad/s, rad/s, m/s, m, m, m)
STATE_NOMINAL = (100.0, 10.0, 1.0, 1.0, 1e-3, 1e-3)


class PhysicsError(RuntimeError):
    """The model left its domain (non-finite value, algebraic loop without convergence)."""


def solve_load_loop(loop, guess, y):
    """Solve a = f(a) for the acceleration, `loop(a)` = f(a); returns (a, f(a)).

    Secant steps on r(a) = f(a) - a from `guess` (2-4 evaluations in normal driving). If they
    have not converged after SECANT_ITERATIONS (possible when a wheel lifts off and the loop gain
    h/(a+b) * dF_x/dF_z exceeds 1), the root is bracketed, using r -> -inf as a -> +inf (the tire
    forces are bounded), and found by Illinois false position.
    """
    a0 = guess
    f0 = loop(a0)
    r0 = f0 - a0
    if -LOOP_TOLERANCE < r0 < LOOP_TOLERANCE:
        return a0, f0
    a1 = f0
    for _ in range(SECANT_ITERATIONS):
        f1 = loop(a1)
        r1 = f1 - a1
        if -LOOP_TOLERANCE < r1 < LOOP_TOLERANCE:
            return a1, f1
        a0, r0, a1 = a1, r1, (a1 - r1 * (a1 - a0) / (r1 - r0) if r1 != r0 else f1)
    return _bracketed_load_loop(loop, a0, r0, y)


def _bracketed_load_loop(loop, a, r, y):
    """Fallback of solve_load_loop: bracket the root starting from (a, r = f(a) - a), then
    Illinois false position."""
    step = 1.0
    a_lo, r_lo, a_hi, r_hi = (a, r, None, None) if r > 0 else (None, None, a, r)
    while a_lo is None or a_hi is None:          # expand towards the missing side
        x = a_lo + step if a_hi is None else a_hi - step
        rx = loop(x) - x
        if -LOOP_TOLERANCE < rx < LOOP_TOLERANCE:
            return x, x + rx
        if rx > 0:
            a_lo, r_lo = x, rx
        else:
            a_hi, r_hi = x, rx
        step *= 2.0
        if step > 1e6:
            raise PhysicsError(f"normal-load loop has no solution within 1e6 m/s2 at state {y}")
    side = 0
    for _ in range(LOOP_MAX_ITERATIONS):
        x = (a_lo * r_hi - a_hi * r_lo) / (r_hi - r_lo)
        f = loop(x)
        rx = f - x
        if -LOOP_TOLERANCE < rx < LOOP_TOLERANCE or abs(a_hi - a_lo) < 1e-14 * (1.0 + abs(x)):
            return x, f
        if rx > 0:
            a_lo, r_lo = x, rx
            if side == 1:
                r_hi *= 0.5
            side = 1
        else:
            a_hi, r_hi = x, rx
            if side == -1:
                r_lo *= 0.5
            side = -1
    raise PhysicsError(f"normal-load loop did not converge (residual {rx:.3g} m/s2) at state {y}")


class Vehicle4WDModel:
    def __init__(self, **params):
        unknown = set(params) - set(DEFAULTS)
        if unknown:
            raise KeyError(f"unknown parameters: {sorted(unknown)}")
        p = {v.name: v.start for v in PARAMETERS}
        p.update(params)
        self.params = p
        n = int(p["wheels_per_axle"])
        self.engine = Engine(p["engine_max_power"], p["engine_speed_at_max_power"],
                             p["engine_max_speed"], p["engine_stall_speed"], p["engine_inertia"],
                             p["engine_idle_speed"], p["engine_idle_band"])
        self.torque_converter = TorqueConverter([p[k] for k in tc_names("speed_ratio")],
                                                [p[k] for k in tc_names("torque_ratio")],
                                                [p[k] for k in tc_names("capacity_factor")])
        self.driveline = Driveline(p["gear_ratio"], p["differential_ratio"], p["driveshaft_inertia"],
                                   p["wheel_inertia"], n, p["reverse_gear_ratio"])
        self.brake = Brake(p["brake_max_torque"], p["brake_stick_speed"], p["brake_stick_time"],
                           self.driveline.equivalent_inertia)
        self.tire = Tire(p["wheel_radius"], p["tire_stiffness"], p["tire_damping"],
                         p["rolling_resistance"], p["rolling_resistance_speed"], p["rated_load"],
                         p["peak_force"], p["peak_slip"], p["mf_shape_C"], p["mf_curvature_E"])
        self.body = VehicleBody(p["mass"], p["cg_to_front_axle"], p["cg_to_rear_axle"],
                                p["cg_height"], n, p["frontal_area"], p["drag_coefficient"],
                                p["air_density"], p["gravity"])
        self.set_inputs(*(DEFAULTS[name] for name in INPUT_NAMES))

    # -- inputs and states ------------------------------------------------------------------
    def set_inputs(self, slope_deg, wind_speed, throttle, brake=0.0, gear=1):
        """Hold the inputs for the following evaluations (slope in degrees, as the FMU input;
        gear -1 = R, 0 = N, 1 = D)."""
        if gear not in GEARS:
            raise ValueError(f"gear = {gear!r}; gears are R = -1, N = 0, D = 1")
        self.slope_deg, self.wind_speed, self.throttle, self.brake_pedal, self.gear = (
            slope_deg, wind_speed, throttle, brake, gear)
        self._weight_along, self._weight_normal = self.body.weight_components(slope_deg * DEG)
        self._ratio = 0.0 if gear == NEUTRAL else self.driveline.ratio(gear)
        self._brake_capacity = self.brake.capacity(brake)

    @property
    def inputs(self):
        """The held inputs, in the order of parameters.INPUTS."""
        return (self.slope_deg, self.wind_speed, self.throttle, self.brake_pedal, self.gear)

    def initial_state(self):
        v0 = self.params["initial_speed"]
        return [self.params["engine_initial_speed"] * RPM, v0 / self.params["wheel_radius"], v0,
                0.0, 0.0, 0.0]

    # -- right-hand side -------------------------------------------------------------------
    def evaluate(self, y, accel_guess=0.0):
        """Everything at state y under the held inputs: (derivatives, diagnostics tuple).
        `accel_guess` seeds the normal-load loop (the result differs by < LOOP_TOLERANCE)."""
        w_e, w_w, v, _x, u_f, u_r = y
        body, tire = self.body, self.tire
        weight_along, weight_normal = self._weight_along, self._weight_normal
        drag = body.drag(v, self.wind_speed)
        slip_velocity, v_ref = tire.kinematics(v, w_w)
        loop = self._load_loop(drag + weight_along, weight_normal, slip_velocity, v_ref, u_f, u_r)
        a, accel = solve_load_loop(loop, accel_guess, y)
        fz_f, fz_r, lift_off = body.normal_loads(a, drag, weight_along, weight_normal)
        front = tire.contact(u_f, fz_f, slip_velocity, v_ref)
        rear = tire.contact(u_r, fz_r, slip_velocity, v_ref)

        throttle = self.engine.effective_throttle(w_e, self.throttle)
        tau_e = self.engine.torque(w_e, throttle)
        ratio = self._ratio
        if ratio == 0.0:           # N: the turbine turns freely with the impeller (§10.2)
            tau_i, tau_t, phi = 0.0, 0.0, 1.0
        else:
            tau_i, tau_t, phi = self.torque_converter.torques(w_e, ratio * w_w)
        rr = tire.rolling_torque(fz_f, w_w) + tire.rolling_torque(fz_r, w_w)
        dw_e = self.engine.acceleration(w_e, tau_e - tau_i)
        wheel_torque = self.driveline.driving_torque(tau_t, ratio, front[2] + rear[2], rr, tire.radius)
        tau_b, locked = self.brake.torque(self._brake_capacity, w_w, wheel_torque)
        if tau_b:
            wheel_torque += tau_b
        dw_w = self.driveline.wheel_acceleration(wheel_torque)
        derivatives = [dw_e, dw_w, accel, v, front[0], rear[0]]
        diagnostics = (accel, fz_f, fz_r, lift_off, tau_e, tau_i, tau_t, phi, front, rear, drag,
                       tau_b, locked, throttle)
        return derivatives, diagnostics

    def _load_loop(self, resistance, weight_normal, slip_velocity, v_ref, u_f, u_r):
        """f(a) of the normal-load loop at one state: VehicleBody.normal_loads, Tire.contact's
        force and VehicleBody.acceleration composed and unrolled (this runs 3-4 times per
        evaluation and is the model's hot path; tests check it against the block methods).
        `resistance` = F_d + m g sin beta."""
        body, tire = self.body, self.tire
        h, m, divisor = body.h, body.mass, body._load_divisor
        front_static, rear_static = body.b * weight_normal, body.a * weight_normal
        k, c, per_load = tire.stiffness, tire.damping, tire.slip_stiffness_per_load
        B, C, E = tire.B, tire.C, tire.E
        gain = body.n * tire.D
        c_vref = c * v_ref
        ku_f, ku_r = k * u_f, k * u_r
        vku_f, vku_r = v_ref * ku_f, v_ref * ku_r
        sin, atan = math.sin, math.atan

        def loop(a):
            transfer = h * (resistance + m * a)
            fz_f = (front_static - transfer) / divisor
            fz_r = (rear_static + transfer) / divisor
            total = 0.0
            if fz_f > 0.0:
                ck = per_load * fz_f
                bk = B * (ku_f + c * (ck * slip_velocity - vku_f) / (ck + c_vref)) / ck
                total += fz_f * sin(C * atan(bk - E * (bk - atan(bk))))
            if fz_r > 0.0:
                ck = per_load * fz_r
                bk = B * (ku_r + c * (ck * slip_velocity - vku_r) / (ck + c_vref)) / ck
                total += fz_r * sin(C * atan(bk - E * (bk - atan(bk))))
            return (gain * total - resistance) / m
        return loop

    def derivatives(self, y):
        return self.evaluate(y)[0]

    def output_values(self, y, diagnostics):
        """Output values at state y, in the order of parameters.OUTPUTS."""
        (accel, fz_f, fz_r, lift_off, tau_e, tau_i, tau_t, phi, front, rear, drag,
         tau_b, locked, throttle) = diagnostics
        w_e, w_w, v = y[0], y[1], y[2]
        turbine = w_e if self._ratio == 0.0 else self._ratio * w_w
        return [v, 3.6 * v, w_e / RPM, accel, fz_f, fz_r, y[3], w_w,
                turbine / RPM, tau_e, tau_i, tau_t, phi, front[1], rear[1],
                front[2], rear[2], drag, w_e < self.engine.stall_speed, lift_off, tau_b, locked, throttle]

    def outputs(self, y, diagnostics=None):
        """Output name -> value at state y (diagnostics from evaluate(y), computed if not given)."""
        if diagnostics is None:
            diagnostics = self.evaluate(y)[1]
        return dict(zip(OUTPUT_NAMES, self.output_values(y, diagnostics)))


def _diagnostics_from_data(d):
    """The diagnostics tuple of Vehicle4WDModel.evaluate from its JSON form (lists)."""
    d = list(d)
    d[8], d[9] = tuple(d[8]), tuple(d[9])      # front, rear
    return tuple(d)


class Simulator:
    """Time stepping of one Vehicle4WDModel: the object the FMU slave drives.

    `advance_to(t)` integrates with the inputs held; afterwards `outputs` are the values at t, the
    algebraic ones computed with the inputs held during the step (MODEL_SPEC §7). While the
    inputs stay the same from one communication point to the next, the integrator's steps may run
    past the communication point and the state there is read off its continuous extension; when
    they change, integration restarts at the communication point, so no step straddles an input
    change.
    """

    backend = "python"

    def __init__(self, model, start_time=0.0):
        self.model = model
        self.time = start_time
        self.state = model.initial_state()
        self.integrator = DormandPrince(self._rhs, STATE_NOMINAL, model.params["solver_tolerance"])
        self._last = None          # (state, diagnostics) of the last evaluation
        self._inputs_held = True   # inputs unchanged since the last communication point
        self._restart()
        self.output_vector = model.output_values(self.state, self._last[1])

    @property
    def outputs(self):
        return dict(zip(OUTPUT_NAMES, self.output_vector))

    def _rhs(self, y, accel_guess=0.0):
        d, diag = self.model.evaluate(y, accel_guess)
        self._last = (y, diag)
        return d

    def _restart(self):
        """Restart integration at the current state (start, or inputs changed)."""
        self.integrator.start(self.time, self.state, self._rhs(self.state))

    def set_inputs(self, *inputs):
        """Inputs for the next step, in the order of parameters.INPUTS (trailing ones may be left
        out: brake 0, gear D). A change smaller than INPUT_RESOLUTION (relative) counts as none
        and is ignored: masters that interpolate a constant profile (fmpy does) jitter it by an
        ulp, and restarting the integrator for that would only cost time."""
        m = self.model
        new_inputs = inputs + m.inputs[len(inputs):]
        held = all(abs(new - old) <= INPUT_RESOLUTION * max(1.0, abs(old))
                   for new, old in zip(new_inputs, m.inputs))
        if not held:
            m.set_inputs(*new_inputs)
            self._restart()
        self._inputs_held = held

    # -- FMU state ------------------------------------------------------------------------
    _SNAPSHOT_KEYS = {"backend", "time", "state", "outputs", "inputs", "inputs_held", "h", "steps", "rejected",
                      "t0", "y0", "stages", "t1", "y1", "k1", "end_diagnostics"}

    def snapshot(self):
        """Everything the next step depends on, as plain JSON-able data (lists, floats, bools)."""
        integ, last = self.integrator, self._last
        m = self.model
        return {
            "backend": self.backend,
            "time": self.time, "state": list(self.state), "outputs": list(self.output_vector),
            "inputs": list(m.inputs), "inputs_held": self._inputs_held,
            "h": integ.h, "steps": integ.steps, "rejected": integ.rejected,
            "t0": integ.t0, "y0": integ.y0, "stages": integ.stages,
            "t1": integ.t1, "y1": integ.y1, "k1": integ.k1,
            # the diagnostics of the last evaluation are reused when it was at the step's end
            "end_diagnostics": last[1] if last is not None and last[0] is integ.y1 else None,
        }

    @classmethod
    def restore(cls, model, snap):
        """A simulator of `model` in the state `snap` (from snapshot()); every part is checked
        (state_check) and a malformed one raises state_check.InvalidState naming it."""
        if not (isinstance(snap, dict) and set(snap) == cls._SNAPSHOT_KEYS):
            raise state_check.InvalidState("not a snapshot of the Python simulator")
        n = len(STATE_NOMINAL)
        stepped = snap["stages"] is not None
        if stepped != (snap["y0"] is not None) or stepped != (snap["t0"] is not None):
            raise state_check.InvalidState("the last integrator step is partly missing")
        state_check.integrator(snap["time"], snap["h"], snap["steps"], snap["rejected"], snap["t1"], snap["t0"])
        if not isinstance(snap["inputs_held"], bool):
            raise state_check.InvalidState("inputs_held is not a Boolean")
        inputs = state_check.inputs(snap["inputs"])
        sim = cls(model)
        model.set_inputs(*inputs)
        sim.time = float(snap["time"])
        sim.state = state_check.vector("state", snap["state"], n)
        sim.output_vector = state_check.outputs(snap["outputs"])
        sim._inputs_held = snap["inputs_held"]
        integ = sim.integrator
        integ.h, integ.steps, integ.rejected = float(snap["h"]), int(snap["steps"]), int(snap["rejected"])
        integ.t0 = None if not stepped else float(snap["t0"])
        integ.t1 = float(snap["t1"])
        integ.y0 = None if not stepped else state_check.vector("y0", snap["y0"], n)
        if stepped:
            if not (isinstance(snap["stages"], (list, tuple)) and len(snap["stages"]) == 7):
                raise state_check.InvalidState("the integrator stages are not 7 vectors")
            integ.stages = tuple(state_check.vector(f"stage {i + 1}", k, n) for i, k in enumerate(snap["stages"]))
        else:
            integ.stages = None
        integ.y1, integ.k1 = state_check.vector("y1", snap["y1"], n), state_check.vector("k1", snap["k1"], n)
        diag = snap["end_diagnostics"]
        try:
            sim._last = None if diag is None else (integ.y1, _diagnostics_from_data(diag))
            if diag is not None:       # a malformed tuple fails here
                state_check.outputs(model.output_values(integ.y1, sim._last[1]))
        except (TypeError, ValueError, IndexError) as e:
            raise state_check.InvalidState(f"malformed end diagnostics ({e})") from None
        return sim

    def advance_to(self, t_end):
        """Integrate to t_end; on failure (PhysicsError, IntegrationError) nothing has changed."""
        if not math.isfinite(t_end):
            raise PhysicsError(f"target time {t_end!r} is not finite")
        saved = dict(self.integrator.__dict__), self._last
        try:
            self._advance_to(t_end)
        except (PhysicsError, IntegrationError, ArithmeticError, ValueError):
            self.integrator.__dict__.update(saved[0])
            self._last = saved[1]
            raise

    def _advance_to(self, t_end):
        integ = self.integrator
        integ.advance(t_end, overshoot=self._inputs_held)
        if integ.y1[0] < 0.0:
            # the exact solution never turns the engine backwards (§4.1); a step that crossed
            # zero is projected back onto w_e = 0 and integration restarts there
            y = integ.value_at(t_end)
            y[0] = 0.0 if y[0] < 0.0 else y[0]
            integ.start(t_end, y, self._rhs(y))
        y = integ.value_at(t_end)
        if not all(math.isfinite(s) for s in y):
            raise PhysicsError(f"state became non-finite at t = {t_end}: {y}")
        last = self._last
        if integ.t1 == t_end and last[0] is integ.y1:
            diag = last[1]
        else:
            diag = self.model.evaluate(y, integ.accel_at(t_end))[1]
        self.state, self.time = y, t_end
        self.output_vector = self.model.output_values(y, diag)
