"""The assembled Vehicle4WD model: blocks wired as in MODEL_SPEC §1, states, right-hand side,
outputs and time stepping. Plain Python and `math` only: this module runs inside the FMU.

States y = (w_e [rad/s], w_w [rad/s], V_x [m/s], x [m], u_f [m], u_r [m]).

The normal loads depend on dV_x/dt and dV_x/dt on the loads through the tire forces (§4.5). The
loop is solved at every evaluation for a = dV_x/dt (`solve_load_loop`), started from the static
loads (a = 0) so that the result depends only on the state and the inputs, never on the
evaluation history.
"""
import math

from .body import VehicleBody
from .driveline import Driveline
from .engine import RPM, Engine
from .integrator import DormandPrince
from .parameters import DEFAULTS, PARAMETERS, tc_names
from .tire import Tire
from .torque_converter import TorqueConverter

LOOP_TOLERANCE = 1e-10   # m/s^2, MODEL_SPEC §4.5
LOOP_MAX_ITERATIONS = 200
SECANT_ITERATIONS = 12
DEG = math.pi / 180.0
STATE_NAMES = ("engine_speed", "wheel_speed", "vehicle_speed", "position", "deflection_front",
               "deflection_rear")
# magnitudes for the integrator's error scale (rad/s, rad/s, m/s, m, m, m)
STATE_NOMINAL = (100.0, 10.0, 1.0, 1.0, 1e-3, 1e-3)


class PhysicsError(RuntimeError):
    """The model left its domain (non-finite value, algebraic loop without convergence)."""


def solve_load_loop(loop, y):
    """Solve a = f(a) for the acceleration; `loop(a)` returns (f(a), solution at a).

    Secant steps on r(a) = f(a) - a from a = 0 (2-4 evaluations in normal driving). If they have
    not converged after SECANT_ITERATIONS (possible when a wheel lifts off and the loop gain
    h/(a+b) * dF_x/dF_z exceeds 1), the root is bracketed, using r -> -inf as a -> +inf (the tire
    forces are bounded), and found by Illinois false position. Returns (f(a), solution).
    """
    a0, (f0, sol) = 0.0, loop(0.0)
    r0 = f0 - a0
    if abs(r0) < LOOP_TOLERANCE:
        return f0, sol
    lo = hi = None                               # points with r > 0 and r < 0
    a1 = f0
    for _ in range(SECANT_ITERATIONS):
        f1, sol = loop(a1)
        r1 = f1 - a1
        if abs(r1) < LOOP_TOLERANCE:
            return f1, sol
        for a, r in ((a0, r0), (a1, r1)):
            if r > 0 and (lo is None or a > lo[0]):
                lo = (a, r)
            elif r < 0 and (hi is None or a < hi[0]):
                hi = (a, r)
        a0, r0, a1 = a1, r1, (a1 - r1 * (a1 - a0) / (r1 - r0) if r1 != r0 else f1)
    step = 1.0
    while lo is None or hi is None:              # expand towards the missing side
        a = (hi[0] - step) if lo is None else (lo[0] + step)
        f, sol = loop(a)
        if abs(f - a) < LOOP_TOLERANCE:
            return f, sol
        if f - a > 0:
            lo = (a, f - a)
        else:
            hi = (a, f - a)
        step *= 2.0
        if step > 1e6:
            raise PhysicsError(f"normal-load loop has no solution within 1e6 m/s2 at state {y}")
    (a_lo, r_lo), (a_hi, r_hi) = lo, hi
    side = 0
    for _ in range(LOOP_MAX_ITERATIONS):
        a = (a_lo * r_hi - a_hi * r_lo) / (r_hi - r_lo)
        f, sol = loop(a)
        r = f - a
        if abs(r) < LOOP_TOLERANCE or abs(a_hi - a_lo) < 1e-14 * (1.0 + abs(a)):
            return f, sol
        if r > 0:
            a_lo, r_lo = a, r
            if side == 1:
                r_hi *= 0.5
            side = 1
        else:
            a_hi, r_hi = a, r
            if side == -1:
                r_lo *= 0.5
            side = -1
    raise PhysicsError(f"normal-load loop did not converge (residual {r:.3g} m/s2) at state {y}")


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
                             p["engine_max_speed"], p["engine_stall_speed"], p["engine_inertia"])
        self.torque_converter = TorqueConverter([p[k] for k in tc_names("speed_ratio")],
                                                [p[k] for k in tc_names("torque_ratio")],
                                                [p[k] for k in tc_names("capacity_factor")])
        self.driveline = Driveline(p["gear_ratio"], p["differential_ratio"], p["driveshaft_inertia"],
                                   p["wheel_inertia"], n)
        self.tire = Tire(p["wheel_radius"], p["tire_stiffness"], p["tire_damping"],
                         p["rolling_resistance"], p["rolling_resistance_speed"], p["rated_load"],
                         p["peak_force"], p["peak_slip"], p["mf_shape_C"], p["mf_curvature_E"])
        self.body = VehicleBody(p["mass"], p["cg_to_front_axle"], p["cg_to_rear_axle"],
                                p["cg_height"], n, p["frontal_area"], p["drag_coefficient"],
                                p["air_density"], p["gravity"])
        self.set_inputs(DEFAULTS["slope"], DEFAULTS["wind_speed"], DEFAULTS["throttle"])

    # -- inputs and states ------------------------------------------------------------------
    def set_inputs(self, slope_deg, wind_speed, throttle):
        """Hold the inputs for the following evaluations (slope in degrees, as the FMU input)."""
        self.slope_deg, self.wind_speed, self.throttle = slope_deg, wind_speed, throttle
        self._weight_along, self._weight_normal = self.body.weight_components(slope_deg * DEG)

    def initial_state(self):
        v0 = self.params["initial_speed"]
        return [self.params["engine_initial_speed"] * RPM, v0 / self.params["wheel_radius"], v0,
                0.0, 0.0, 0.0]

    # -- right-hand side -------------------------------------------------------------------
    def evaluate(self, y):
        """Everything at state y under the held inputs: (derivatives, diagnostics tuple)."""
        w_e, w_w, v, _x, u_f, u_r = y
        body, tire = self.body, self.tire
        weight_along, weight_normal = self._weight_along, self._weight_normal
        drag = body.drag(v, self.wind_speed)

        def loop(a):
            fz_f, fz_r, lift_off = body.normal_loads(a, drag, weight_along, weight_normal)
            front = tire.contact(u_f, fz_f, v, w_w)
            rear = tire.contact(u_r, fz_r, v, w_w)
            return body.acceleration(front[2], rear[2], drag, weight_along), (fz_f, fz_r, lift_off, front, rear)

        accel, sol = solve_load_loop(loop, y)
        fz_f, fz_r, lift_off, front, rear = sol

        tau_e = self.engine.torque(w_e, self.throttle)
        tau_i, tau_t, phi = self.torque_converter.torques(w_e, self.driveline.turbine_speed(w_w))
        rr = tire.rolling_torque(fz_f, w_w) + tire.rolling_torque(fz_r, w_w)
        dw_e = self.engine.acceleration(w_e, tau_e - tau_i)
        dw_w = self.driveline.wheel_acceleration(tau_t, front[2] + rear[2], rr, tire.radius)
        derivatives = [dw_e, dw_w, accel, v, front[0], rear[0]]
        diagnostics = (accel, fz_f, fz_r, lift_off, tau_e, tau_i, tau_t, phi, front, rear, drag)
        return derivatives, diagnostics

    def derivatives(self, y):
        return self.evaluate(y)[0]

    def outputs(self, y, diagnostics=None):
        """Output name -> value at state y (diagnostics from evaluate(y), computed if not given)."""
        if diagnostics is None:
            diagnostics = self.evaluate(y)[1]
        accel, fz_f, fz_r, lift_off, tau_e, tau_i, tau_t, phi, front, rear, drag = diagnostics
        w_e, w_w, v, x = y[0], y[1], y[2], y[3]
        return {
            "vehicle_speed": v,
            "vehicle_speed_kmh": 3.6 * v,
            "engine_speed": w_e / RPM,
            "acceleration": accel,
            "NF": fz_f,
            "NR": fz_r,
            "position": x,
            "wheel_speed": w_w,
            "turbine_speed": self.driveline.turbine_speed(w_w) / RPM,
            "engine_torque": tau_e,
            "impeller_torque": tau_i,
            "turbine_torque": tau_t,
            "speed_ratio": phi,
            "slip_front": front[1],
            "slip_rear": rear[1],
            "tire_force_front": front[2],
            "tire_force_rear": rear[2],
            "drag_force": drag,
            "engine_stalled": w_e < self.engine.stall_speed,
            "wheel_lift_off": lift_off,
        }


class Simulator:
    """Time stepping of one Vehicle4WDModel: the object the FMU slave drives.

    `step(duration)` integrates with the inputs held; afterwards `outputs` are the values at the
    new time, the algebraic ones computed with the inputs held during the step (MODEL_SPEC §7).
    """

    def __init__(self, model, rtol=None):
        self.model = model
        self.time = 0.0
        self.state = model.initial_state()
        self.integrator = DormandPrince(self._rhs, STATE_NOMINAL,
                                        rtol if rtol is not None else model.params["solver_tolerance"])
        self._last = None          # (state, derivatives, diagnostics) of the last evaluation
        self._k = None             # derivatives at self.state under the held inputs
        self.outputs = {}
        self.refresh()

    def _rhs(self, y):
        d, diag = self.model.evaluate(y)
        self._last = (y, d, diag)
        return d

    def set_inputs(self, slope_deg, wind_speed, throttle):
        m = self.model
        if (slope_deg, wind_speed, throttle) != (m.slope_deg, m.wind_speed, m.throttle):
            m.set_inputs(slope_deg, wind_speed, throttle)
            self._k = None

    def refresh(self):
        """Recompute the derivatives and outputs at the current state (after inputs changed)."""
        self._k = self._rhs(self.state)
        self.outputs = self.model.outputs(self.state, self._last[2])

    def step(self, duration):
        if self._k is None:
            self._k = self._rhs(self.state)
        y, k = self.integrator.advance(self.state, self._k, duration)
        if y[0] < 0.0:
            # the exact solution never turns the engine backwards (§4.1); an RK stage that crossed
            # zero is projected back onto w_e = 0
            y[0] = 0.0
            k = self._rhs(y)
        if not all(math.isfinite(s) for s in y):
            raise PhysicsError(f"state became non-finite at t = {self.time + duration}: {y}")
        self.state, self._k = y, k
        self.time += duration
        last = self._last
        diag = last[2] if last[0] is y else self.model.evaluate(y)[1]
        self.outputs = self.model.outputs(y, diag)
