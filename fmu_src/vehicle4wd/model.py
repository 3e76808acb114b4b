"""The assembled Vehicle4WD model: blocks wired as in docs/model.md, states, right-hand side,
outputs and time stepping. Plain Python and `math` only: this module runs inside the FMU.

States y = (w_e [rad/s], w_w [rad/s], V_x [m/s], x [m], u_f [m], u_r [m], [tau_a [N.m]],
[b_a [1]], theta_w [rad], e [1], delta [rad], X [m], Y [m], psi [rad], phi_f [rad], phi_r [rad]):
the paper's six, then the lagged engine torque and the lagged brake (present only when their time
constant is > 0), then the wheel angle of the pulse sensor, the parking-brake engagement, the
steering angle, the planar pose and the half-differences of the wheel angles of each axle. The
first group (up to the lags) and delta, X, Y, psi are the integrator's error norm; theta_w, phi_f
and phi_r feed nothing back and e moves linearly between known kinks, so they are left out of it.
With steering 0 and initial yaw 0, delta = Y = psi = 0 with zero derivative (no error) and X
repeats x operation by operation (V cos 0 = V * 1.0): the norm, hence the step sequence of the
earlier models, is unchanged (docs/model.md, "Planar motion").
Inputs (held over a communication step): parameters.INPUTS.

The normal loads depend on dV_x/dt and dV_x/dt on the loads through the tire forces (docs/model.md, Vehicle body and normal loads). The
loop is solved at every evaluation for a = dV_x/dt (`solve_load_loop`) to |r| < 1e-10 m/s^2. The
integrator seeds it with the acceleration of the previous stage, which it keeps in its own state,
so a run replays bit-identically from a saved FMU state.
"""
import math

from .body import VehicleBody
from .actuators import FirstOrderLag
from .brake import Brake, ParkingBrake
from .driveline import GEARS, NEUTRAL, Driveline
from .engine import RPM, Engine
from .integrator import ACCEL, MAX_STEPS_PER_ADVANCE, DormandPrince, IntegrationError
from . import state_check
from .parameters import DEFAULTS, INPUT_NAMES, OUTPUTS, PARAMETERS, tc_names
from .sensors import SENSOR_FAULTS, SENSOR_WHEELS, Accelerometer, WheelSpeedSensor
from .steering import QUEUE_CAPACITY, STEERING_FAULTS, STUCK, SingleTrack, SteeringActuator
from .tire import Tire
from .torque_converter import TorqueConverter

INPUT_RESOLUTION = 1e-12  # relative input change below which the inputs count as held
LOOP_TOLERANCE = 1e-10   # m/s^2, docs/model.md, Vehicle body and normal loads
LOOP_MAX_ITERATIONS = 200
SECANT_ITERATIONS = 12
DEG = math.pi / 180.0
OUTPUT_NAMES = [v.name for v in OUTPUTS]
STATE_NAMES = ("engine_speed", "wheel_speed", "vehicle_speed", "position", "deflection_front",
               "deflection_rear")
# magnitudes for the integrator's error scale (rad/s, rad/s, m/s, m, m, m)
STATE_NOMINAL = (100.0, 10.0, 1.0, 1.0, 1e-3, 1e-3)
LAG_NOMINAL = {"engine_torque_lagged": 100.0, "brake_lagged": 1.0}    # N.m, 1
PLANAR_NAMES = ("steering_angle", "x_position", "y_position", "yaw", "wheel_angle_difference_front",
                "wheel_angle_difference_rear")
PLANAR_NOMINAL = (1.0, 1.0, 1.0, 1.0)     # rad, m, m, rad: delta, X, Y, psi in the error norm
# inputs by index (parameters.INPUTS order); the wheel-sensor fault and its wheel selector are the
# only ones that do not reach the physics, so a change of them alone does not restart the integrator
I_GEAR, I_PARKING_BRAKE, I_SENSOR_FAULT, I_STEERING, I_SENSOR_WHEEL = (INPUT_NAMES.index(n) for n in (
    "gear", "parking_brake", "fault_wheel_sensor", "steering_angle", "fault_wheel_sensor_wheel"))
PHYSICAL_INPUTS = tuple(i for i in range(len(INPUT_NAMES)) if i not in (I_SENSOR_FAULT, I_SENSOR_WHEEL))
O_PULSE_COUNT, O_SPEED_MEASURED, O_ACCELERATION = (OUTPUT_NAMES.index(n) for n in (
    "wheel_pulse_count", "wheel_speed_measured", "acceleration"))
# the five wheel sensors' (count, speed) outputs: the axle average, FL, FR, RL, RR
O_SENSORS = tuple((OUTPUT_NAMES.index(c), OUTPUT_NAMES.index(v)) for c, v in (
    ("wheel_pulse_count", "wheel_speed_measured"),
    *((f"wheel_pulse_count_{w}", f"wheel_speed_measured_{w}") for w in ("fl", "fr", "rl", "rr"))))
FIXED_STEP = 1          # parameter solver: 0 adaptive, 1 fixed-step RK4


class PhysicsError(RuntimeError):
    """The model left its domain (non-finite value, algebraic loop without convergence)."""


def _check_sensor_wheel(wheel):
    if wheel not in SENSOR_WHEELS:
        raise ValueError(f"fault_wheel_sensor_wheel = {wheel!r}; wheels are 0 (all), 1 FL, 2 FR, 3 RL, 4 RR")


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
        self.engine_lag = FirstOrderLag(p["engine_time_constant"])
        self.brake_lag = FirstOrderLag(p["brake_time_constant"])
        self.parking_brake = ParkingBrake(p["parking_brake_max_torque"], p["parking_brake_apply_time"])
        self.gear_shift_time = p["gear_shift_time"]
        self.wheel_sensor = WheelSpeedSensor(int(p["wheel_pulses_per_revolution"]),
                                             p["wheel_speed_sensor_min_speed"], p["wheel_radius"])
        self.accelerometer = Accelerometer(p["accelerometer_bias"])
        self.steering = SteeringActuator(p["max_steering_angle"], p["steering_rate_max"],
                                         p["steering_time_constant"], p["steering_dead_time"])
        self.track = SingleTrack(p["mass"], p["cg_to_front_axle"], p["cg_to_rear_axle"],
                                 p["yaw_radius_of_gyration"], p["track_width"])
        self._two_r = 2.0 * p["wheel_radius"]
        # state layout (module docstring): indices of the optional lag states (None: no lag)
        names = list(STATE_NAMES)
        for key, lag in (("engine_torque_lagged", self.engine_lag), ("brake_lagged", self.brake_lag)):
            setattr(self, "i_" + key, len(names) if lag.active else None)
            if lag.active:
                names.append(key)
        self.nominal = STATE_NOMINAL + tuple(LAG_NOMINAL[k] for k in names[len(STATE_NAMES):])
        self.i_wheel_angle, self.i_parking_brake, self.i_steering = len(names), len(names) + 1, len(names) + 2
        self.state_names = tuple(names) + ("wheel_angle", "parking_brake_engagement") + PLANAR_NAMES
        # the error norm: (index, nominal) of the states past the first group
        self.extra_norm = tuple(zip(range(self.i_steering, self.i_steering + 4), PLANAR_NOMINAL))
        self.parking_brake_rate = 0.0       # de/dt, set by the simulator (ParkingBrake.motion)
        self.steering_command = 0.0         # delta_cmd [rad] in effect (after the dead time), set by the simulator
        self.steering_rate = 0.0            # d delta/dt of the pure rate limit, set by the simulator
        # (count, speed) that each wheel sensor (the axle average, FL, FR, RL, RR) reported when a fault began
        self.sensor_hold = ((0, 0.0),) * 5
        self.set_inputs(*(DEFAULTS[name] for name in INPUT_NAMES))

    # -- inputs and states ------------------------------------------------------------------
    def set_inputs(self, slope_deg, wind_speed, throttle, brake=0.0, gear=1, parking_brake=False,
                   fault_wheel_sensor=0, fault_brake_efficiency=1.0, fault_engine_torque=1.0, steering_angle=0.0,
                   fault_steering=0, fault_wheel_sensor_wheel=0):
        """Hold the inputs for the following evaluations (slope in degrees, as the FMU input;
        gear -1 = R, 0 = N, 1 = D), and engage the gear (the simulator delays that by the shift
        time: `engage`)."""
        if gear not in GEARS:
            raise ValueError(f"gear = {gear!r}; gears are R = -1, N = 0, D = 1")
        if fault_wheel_sensor not in SENSOR_FAULTS:
            raise ValueError(f"fault_wheel_sensor = {fault_wheel_sensor!r}; faults are 0, 1, 2")
        if fault_steering not in STEERING_FAULTS:
            raise ValueError(f"fault_steering = {fault_steering!r}; faults are 0, 1")
        _check_sensor_wheel(fault_wheel_sensor_wheel)
        (self.slope_deg, self.wind_speed, self.throttle, self.brake_pedal, self.gear, self.parking_brake_request,
         self.fault_wheel_sensor, self.brake_efficiency, self.engine_torque_factor, self.steering_request,
         self.fault_steering, self.fault_wheel_sensor_wheel) = (
            slope_deg, wind_speed, throttle, brake, gear, parking_brake, fault_wheel_sensor,
            fault_brake_efficiency, fault_engine_torque, steering_angle, fault_steering, fault_wheel_sensor_wheel)
        slope = slope_deg * DEG
        self._sin_slope = math.sin(slope)
        self._weight_along, self._weight_normal = self.body.weight_components(slope)
        self._gravity_along = self.body.gravity * math.sin(slope)
        self.engage(gear)

    def engage(self, gear):
        """The gear the gearbox transmits (NEUTRAL while shifting)."""
        self.gear_engaged = gear
        self._ratio = 0.0 if gear == NEUTRAL else self.driveline.ratio(gear)

    def set_sensor_fault(self, fault, wheel, reported):
        """Apply a new wheel-sensor fault on `wheel` (0 all); `reported` = the (count, speed) that
        each sensor (the axle average, FL, FR, RL, RR) reports now."""
        _check_sensor_wheel(wheel)
        self.fault_wheel_sensor, self.fault_wheel_sensor_wheel = fault, wheel
        self.sensor_hold = tuple(reported)

    @property
    def inputs(self):
        """The held inputs, in the order of parameters.INPUTS."""
        return (self.slope_deg, self.wind_speed, self.throttle, self.brake_pedal, self.gear,
                self.parking_brake_request, self.fault_wheel_sensor, self.brake_efficiency,
                self.engine_torque_factor, self.steering_request, self.fault_steering, self.fault_wheel_sensor_wheel)

    def initial_state(self):
        """The state at t = 0 under the held inputs: the paper's (docs/model.md, States and initial conditions), the lags at their
        commands, theta_w = 0, the parking brake applied if it is requested (the car was parked), the
        steering where it is asked to be, the pose at the origin with the initial yaw."""
        v0 = self.params["initial_speed"]
        y = [self.params["engine_initial_speed"] * RPM, v0 / self.params["wheel_radius"], v0, 0.0, 0.0, 0.0]
        if self.engine_lag.active:
            y.append(self._engine_command(y[0])[1])
        if self.brake_lag.active:
            y.append(self.brake_pedal)
        return y + [0.0, 1.0 if self.parking_brake_request else 0.0, self.steering.command(self.steering_request),
                    0.0, 0.0, self.params["initial_yaw"] * DEG + 0.0, 0.0, 0.0]

    def _engine_command(self, w_e):
        """(theta_eff, tau_e): the governor's throttle and the torque the engine is commanded to
        deliver (with the limp-mode factor), before the lag."""
        throttle = self.engine.effective_throttle(w_e, self.throttle)
        return throttle, self.engine.torque(w_e, throttle) * self.engine_torque_factor

    # -- right-hand side -------------------------------------------------------------------
    def evaluate(self, y, accel_guess=0.0):
        """Everything at state y under the held inputs: (derivatives, diagnostics tuple).
        `accel_guess` seeds the normal-load loop (the result differs by < LOOP_TOLERANCE)."""
        w_e, w_w, v, u_f, u_r = y[0], y[1], y[2], y[4], y[5]
        body, tire, track = self.body, self.tire, self.track
        i_steer = self.i_steering
        delta = y[i_steer]
        tan_d, sec_d, kappa, cos_p, sin_p = track.planar(delta, y[i_steer + 3])
        steer_rate = self._steering_rate(delta)
        yaw_rate = v * kappa
        weight_along, weight_normal = self._weight_along, self._weight_normal
        drag = body.drag(v, self.wind_speed)
        slip_velocity, v_ref = tire.kinematics(v, w_w)
        if delta == 0.0 and y[i_steer + 3] == 0.0:
            # straight up the fall line: the earlier equations as they were (and what follows gives them too)
            centripetal, along, mass = 0.0, weight_along, body.mass
            slip_front, v_ref_front = slip_velocity, v_ref
            path = drag + weight_along
        else:
            centripetal = track.b * yaw_rate * yaw_rate              # b (dpsi/dt)^2 of the CG's a_x
            along = weight_along * cos_p                             # m g sin(beta) cos(psi): the grade along the car
            slip_front, v_ref_front = tire.kinematics(v * sec_d, w_w)     # the front axle moves at V / cos(delta)
            # along the path: grade with the CG's sideways motion, and 1/2 dM/d delta d delta/dt V
            path = (drag + weight_along * (cos_p - track.b * kappa * sin_p)
                    + track.yaw_inertia * kappa * steer_rate * v * sec_d * sec_d / track.wheelbase)
            mass = body.mass + track.yaw_inertia * kappa * kappa
        loop = self._load_loop(drag + along, weight_normal, slip_velocity, v_ref, u_f, u_r,
                               centripetal, path, mass, sec_d, slip_front, v_ref_front)
        a, accel = solve_load_loop(loop, accel_guess, y)
        fz_f, fz_r, lift_off = body.normal_loads(a - centripetal, drag, along, weight_normal)
        front = tire.contact(u_f, fz_f, slip_front, v_ref_front)
        rear = tire.contact(u_r, fz_r, slip_velocity, v_ref)

        throttle, tau_command = self._engine_command(w_e)
        i_tau = self.i_engine_torque_lagged
        tau_e = tau_command if i_tau is None else y[i_tau]
        ratio = self._ratio
        if ratio == 0.0:           # N: the turbine turns freely with the impeller (docs/model.md, Parking)
            tau_i, tau_t, phi = 0.0, 0.0, 1.0
        else:
            tau_i, tau_t, phi = self.torque_converter.torques(w_e, ratio * w_w)
        rr = tire.rolling_torque(fz_f, w_w) + tire.rolling_torque(fz_r, w_w)
        dw_e = self.engine.acceleration(w_e, tau_e - tau_i)
        wheel_torque = self.driveline.driving_torque(tau_t, ratio, front[2] + rear[2], rr, tire.radius)
        i_brake = self.i_brake_lagged
        applied = self.brake_pedal if i_brake is None else y[i_brake]
        engagement = y[self.i_parking_brake]
        engagement = 0.0 if engagement < 0.0 else (1.0 if engagement > 1.0 else engagement)   # fixed-step overshoot
        capacity = (self.brake.capacity(applied) * self.brake_efficiency
                    + self.parking_brake.capacity(engagement))
        tau_b, locked = self.brake.torque(capacity, w_w, wheel_torque)
        if tau_b:
            wheel_torque += tau_b
        dw_w = self.driveline.wheel_acceleration(wheel_torque)
        derivatives = [dw_e, dw_w, accel, v, front[0], rear[0]]
        if i_tau is not None:
            derivatives.append(self.engine_lag.rate(tau_command, tau_e))
        if i_brake is not None:
            derivatives.append(self.brake_lag.rate(self.brake_pedal, applied))
        dphi_f, dphi_r = self._wheel_angle_rates(v, yaw_rate, tan_d, kappa)
        derivatives += [w_w, self.parking_brake_rate, steer_rate, v * cos_p, v * sin_p, yaw_rate, dphi_f, dphi_r]
        diagnostics = (accel, fz_f, fz_r, lift_off, tau_e, tau_i, tau_t, phi, front, rear, drag,
                       tau_b, locked, throttle, applied, engagement, steer_rate, kappa, tan_d, sec_d, cos_p, sin_p)
        return derivatives, diagnostics

    def _steering_rate(self, delta):
        """d delta/dt: the simulator's rate limit (0 when stuck), or the lag's."""
        if self.fault_steering == STUCK or not self.steering.time_constant > 0.0:
            return self.steering_rate
        return self.steering.lag_rate(delta, self.steering_command)

    def _wheel_angle_rates(self, v, yaw_rate, tan_d, kappa):
        """(dphi_f/dt, dphi_r/dt): half the right-minus-left ground speed of each axle over r (0
        driving straight)."""
        if kappa == 0.0:
            return 0.0, 0.0
        fl, fr, rl, rr = self.track.wheel_speeds(v, yaw_rate, tan_d)
        return (fr - fl) / self._two_r, (rr - rl) / self._two_r

    def _load_loop(self, resistance, weight_normal, slip_velocity, v_ref, u_f, u_r, centripetal, path, mass, sec_d,
                   slip_front, v_ref_front):
        """f(a) of the normal-load loop at one state: VehicleBody.normal_loads, Tire.contact's
        force and VehicleBody.acceleration composed and unrolled (this runs 3-4 times per
        evaluation and is the model's hot path; tests check it against the block methods).
        `resistance` = F_d + m g sin(beta) cos(psi) of the load transfer, whose acceleration is the CG's
        a - `centripetal`; `path` the resistance along the path, `mass` M(delta), the front force
        counts 1 / cos(delta) = `sec_d` and the front tires see (`slip_front`, `v_ref_front`)."""
        body, tire = self.body, self.tire
        h, m, divisor = body.h, body.mass, body._load_divisor
        front_static, rear_static = body.b * weight_normal, body.a * weight_normal
        k, c, per_load = tire.stiffness, tire.damping, tire.slip_stiffness_per_load
        B, C, E = tire.B, tire.C, tire.E
        gain = body.n * tire.D
        c_vref, c_vref_f = c * v_ref, c * v_ref_front
        ku_f, ku_r = k * u_f, k * u_r
        vku_f, vku_r = v_ref_front * ku_f, v_ref * ku_r
        sin, atan = math.sin, math.atan

        def loop(a):
            transfer = h * (resistance + m * (a - centripetal))
            fz_f = (front_static - transfer) / divisor
            fz_r = (rear_static + transfer) / divisor
            total = 0.0
            if fz_f > 0.0:
                ck = per_load * fz_f
                bk = B * (ku_f + c * (ck * slip_front - vku_f) / (ck + c_vref_f)) / ck
                total += fz_f * sin(C * atan(bk - E * (bk - atan(bk)))) * sec_d
            if fz_r > 0.0:
                ck = per_load * fz_r
                bk = B * (ku_r + c * (ck * slip_velocity - vku_r) / (ck + c_vref)) / ck
                total += fz_r * sin(C * atan(bk - E * (bk - atan(bk))))
            return (gain * total - path) / mass
        return loop

    def derivatives(self, y):
        return self.evaluate(y)[0]

    def output_values(self, y, diagnostics):
        """Output values at state y, in the order of parameters.OUTPUTS."""
        (accel, fz_f, fz_r, lift_off, tau_e, tau_i, tau_t, phi, front, rear, drag,
         tau_b, locked, throttle, applied, engagement, steer_rate, kappa, tan_d, sec_d, cos_p, sin_p) = diagnostics
        w_e, w_w, v = y[0], y[1], y[2]
        turbine = w_e if self._ratio == 0.0 else self._ratio * w_w
        i_steer, track = self.i_steering, self.track
        yaw_rate = v * kappa
        # the wheel sensors: the axle average, FL, FR, RL, RR (wheel angles theta_w -+ phi, speeds w_w -+ dphi/dt)
        theta, phi_f, phi_r = y[self.i_wheel_angle], y[i_steer + 4], y[i_steer + 5]
        dphi_f, dphi_r = self._wheel_angle_rates(v, yaw_rate, tan_d, kappa)
        sensor, fault, wheel, hold = self.wheel_sensor, self.fault_wheel_sensor, self.fault_wheel_sensor_wheel, self.sensor_hold
        reported = []
        for j, (angle, speed) in enumerate(((theta, w_w), (theta - phi_f, w_w - dphi_f), (theta + phi_f, w_w + dphi_f),
                                            (theta - phi_r, w_w - dphi_r), (theta + phi_r, w_w + dphi_r))):
            hit = fault if wheel == j or (wheel == 0 and j > 0) else 0
            reported.append(sensor.faulty(hit, hold[j], sensor.pulse_count(angle), sensor.measured_speed(speed)))
        (count, speed), wheels = reported[0], reported[1:]
        psi_acceleration = accel * kappa + v * steer_rate * sec_d * sec_d / track.wheelbase
        lateral = track.b * psi_acceleration + v * yaw_rate - self._gravity_along * sin_p
        return [v, 3.6 * v, w_e / RPM, accel, fz_f, fz_r, y[3], w_w,
                turbine / RPM, tau_e, tau_i, tau_t, phi, front[1], rear[1],
                front[2], rear[2], drag, w_e < self.engine.stall_speed, lift_off, tau_b, locked, throttle,
                count, speed,
                self.accelerometer.reading(accel - track.b * yaw_rate * yaw_rate, self._gravity_along * cos_p),
                self.gear_engaged, applied, engagement == 1.0,
                y[i_steer + 1], y[i_steer + 2], y[i_steer + 3] / DEG, yaw_rate / DEG, y[i_steer] / DEG,
                self.params["steering_ratio"] * (y[i_steer] / DEG), kappa,
                self.slope_deg if y[i_steer + 3] == 0.0 else math.asin(self._sin_slope * cos_p) / DEG,
                lateral, *(w[0] for w in wheels), *(w[1] for w in wheels),
                abs(v * yaw_rate) > 0.4 * self.body.gravity]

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
    algebraic ones computed with the inputs held during the step (docs/model.md, "Numerics").
    While the inputs stay the same from one communication point to the next, the integrator's
    steps may run past the communication point and the state there is read off its continuous
    extension; when they change, integration restarts at the communication point, so no step
    straddles an input change. Instants known in advance (a gear engaging after its shift time,
    the parking brake reaching applied or released) are integration boundaries too: the
    integrator lands on them, the simulator switches there and restarts, and no step runs past a
    pending one. So are the steering's: the instant its rate limit reaches the command and the due
    times of the dead-time queue of requests (steering.py).
    """

    backend = "python"

    def __init__(self, model, start_time=0.0):
        self.model = model
        self.time = start_time
        self.state = model.initial_state()
        self.shift_end = None      # time at which the requested gear engages (None: engaged)
        self.parking_brake_kink = None   # time at which e reaches its bound (None: at rest)
        self.steering_kink = None        # time at which delta reaches its command (None: at rest)
        self.steering_queue = []         # pending requests [due time, angle in deg] (the dead time)
        model.steering_command, model.steering_rate = self.state[model.i_steering], 0.0
        self.integrator = DormandPrince(self._rhs, model.nominal, model.params["solver_tolerance"], model.extra_norm)
        self.fixed_step = model.params["fixed_step"] if model.params["solver"] == FIXED_STEP else None
        self.evaluations = 0       # right-hand-side evaluations (for the benchmark)
        self._last = None          # (state, diagnostics) of the last evaluation
        self._inputs_held = True   # inputs unchanged since the last communication point
        self._restart()
        self.output_vector = model.output_values(self.state, self._last[1])

    @property
    def outputs(self):
        return dict(zip(OUTPUT_NAMES, self.output_vector))

    def _rhs(self, y, accel_guess=0.0):
        d, diag = self.model.evaluate(y, accel_guess)
        self.evaluations += 1
        self._last = (y, diag)
        return d

    def _restart(self):
        """Restart integration at the current state (start, inputs changed, a known instant);
        the fixed-step mode keeps no integrator state past a communication point."""
        if self.fixed_step is None or self.integrator.k1 is None:
            self.integrator.start(self.time, self.state, self._rhs(self.state))

    def set_inputs(self, *inputs):
        """Inputs for the next step, in the order of parameters.INPUTS (trailing ones may be left
        out: they keep their values). A change smaller than INPUT_RESOLUTION (relative) counts as
        none and is ignored: masters that interpolate a constant profile (fmpy does) jitter it by
        an ulp, and restarting the integrator for that would only cost time. A change of the
        wheel-sensor fault alone does not touch the physics (no restart)."""
        m = self.model
        old = m.inputs
        new = tuple(inputs) + old[len(inputs):]
        if new[I_SENSOR_FAULT] != old[I_SENSOR_FAULT] or new[I_SENSOR_WHEEL] != old[I_SENSOR_WHEEL]:
            out = self.output_vector
            m.set_sensor_fault(new[I_SENSOR_FAULT], new[I_SENSOR_WHEEL], [(out[c], out[v]) for c, v in O_SENSORS])
        held = all(abs(new[i] - old[i]) <= INPUT_RESOLUTION * max(1.0, abs(old[i])) for i in PHYSICAL_INPUTS)
        if not held:
            steer = new[I_STEERING] != old[I_STEERING]
            delayed = steer and m.steering.dead_time > 0.0
            if delayed and len(self.steering_queue) == QUEUE_CAPACITY:
                raise ValueError(f"steering_angle: the dead-time queue holds at most {QUEUE_CAPACITY} pending changes "
                                 f"(steering_dead_time = {m.steering.dead_time!r} s): use a longer communication step")
            m.set_inputs(*new)       # refuses a bad gear before anything has changed
            if new[I_GEAR] != old[I_GEAR] and m.gear_shift_time > 0.0:
                self.shift_end = self.time + m.gear_shift_time
            if self.shift_end is not None:
                m.engage(NEUTRAL)
            if delayed:
                self.steering_queue.append([self.time + m.steering.dead_time, new[I_STEERING]])
            elif steer:
                m.steering_command = m.steering.command(new[I_STEERING])
            self._set_parking_brake_motion()
            self._set_steering_motion(self.state, self.time)
            self._restart()
        self._inputs_held = held

    def _set_parking_brake_motion(self):
        m = self.model
        m.parking_brake_rate, self.parking_brake_kink = m.parking_brake.motion(
            m.parking_brake_request, self.state[m.i_parking_brake], self.time)

    def _set_steering_motion(self, y, t):
        m = self.model
        m.steering_rate, self.steering_kink = m.steering.motion(m.fault_steering == STUCK, y[m.i_steering],
                                                                m.steering_command, t)

    def _pass_steering(self, y, t, due):
        """The steering's known instants due by `due` take effect at time t (y in place): delta
        reaches its command, the dead-time queue hands over the requests that are due."""
        m = self.model
        changed = False
        if self.steering_kink is not None and due(self.steering_kink):
            y[m.i_steering] = m.steering_command
            self.steering_kink, changed = None, True
        queue = self.steering_queue
        while queue and due(queue[0][0]):
            m.steering_command = m.steering.command(queue.pop(0)[1])
            changed = True
        if changed:
            self._set_steering_motion(y, t)

    def _next_instant(self):
        """The earliest pending known instant (None if there is none)."""
        times = [t for t in (self.shift_end, self.parking_brake_kink, self.steering_kink,
                             self.steering_queue[0][0] if self.steering_queue else None) if t is not None]
        return min(times) if times else None

    def _pass_instant(self, t, due):
        """At time t (the integrator has landed there): engage a gear whose shift ends at or
        before `due`, stop the parking brake at its bound if it gets there by then, and restart
        integration (due may lie a rounding error past t, the end of the communication step)."""
        m = self.model
        y = self.integrator.value_at(t)
        y[0] = 0.0 if y[0] < 0.0 else y[0]      # as at the end of an advance (_advance_to)
        if self.shift_end is not None and self.shift_end <= due:
            self.shift_end = None
            m.engage(m.gear)
        if self.parking_brake_kink is not None and self.parking_brake_kink <= due:
            y[m.i_parking_brake] = 1.0 if m.parking_brake_request else 0.0
            m.parking_brake_rate, self.parking_brake_kink = 0.0, None
        self._pass_steering(y, t, lambda x: x <= due)
        self.state, self.time = y, t
        self._restart()

    def _advance_fixed(self, t_end):
        """The fixed-step mode (docs/model.md, "Fixed-step mode"): n = ceil(H / fixed_step) equal
        classical Runge-Kutta 4 substeps (a relative slack of 1e-9 before rounding up, so H = k
        fixed_step gives k); a known instant takes effect at the first substep boundary at or after
        it. Exactly 4 n evaluations, plus one for the outputs at t_end; each stage seeds the
        normal-load loop with the acceleration of the one before (the first with the last output's)."""
        t0 = self.time
        n = max(1, math.ceil((t_end - t0) / self.fixed_step * (1.0 - 1e-9)))
        if n > MAX_STEPS_PER_ADVANCE:
            raise IntegrationError(f"a communication step of {t_end - t0!r} s needs {n} substeps of {self.fixed_step!r} s "
                                   f"(at most {MAX_STEPS_PER_ADVANCE}): use a shorter communication step")
        h = (t_end - t0) / n
        half = 0.5 * h
        sixth = h / 6.0
        y = list(self.state)
        rng = range(len(y))
        guess = self.output_vector[O_ACCELERATION]
        for k in range(n):
            self._pass_due(y, t0 if k == 0 else t0 + k * h)
            k1 = self._rhs(y, guess)
            k2 = self._rhs([y[i] + half * k1[i] for i in rng], k1[ACCEL])
            k3 = self._rhs([y[i] + half * k2[i] for i in rng], k2[ACCEL])
            k4 = self._rhs([y[i] + h * k3[i] for i in rng], k3[ACCEL])
            guess = k4[ACCEL]
            y = [y[i] + sixth * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]) for i in rng]
            y[0] = 0.0 if y[0] < 0.0 else y[0]      # the engine cannot turn backwards (docs/model.md, Engine)
            if not all(math.isfinite(x) for x in y):
                raise PhysicsError(f"state became non-finite at t = {t0 + (k + 1) * h}: {y}")
        self._pass_due(y, t_end)
        self.state, self.time = y, t_end
        integ = self.integrator       # its record follows the time, as kernel.c's (state checks)
        integ.t0 = integ.y0 = integ.stages = None
        integ.t1, integ.y1 = t_end, y
        self.output_vector = self.model.output_values(y, self.model.evaluate(y, guess)[1])
        self.evaluations += 1

    def _pass_due(self, y, t):
        """Fixed-step mode: the known instants due at substep boundary t take effect (y in place)."""
        m = self.model
        due = lambda x: x is not None and (x <= t or math.isclose(x, t, rel_tol=1e-13, abs_tol=1e-13))  # noqa: E731
        if due(self.shift_end):
            self.shift_end = None
            m.engage(m.gear)
        if due(self.parking_brake_kink):
            y[m.i_parking_brake] = 1.0 if m.parking_brake_request else 0.0
            m.parking_brake_rate, self.parking_brake_kink = 0.0, None
        self._pass_steering(y, t, due)

    # -- FMU state ------------------------------------------------------------------------
    _SNAPSHOT_KEYS = {"backend", "time", "state", "outputs", "inputs", "inputs_held", "h", "steps", "rejected",
                      "t0", "y0", "stages", "t1", "y1", "k1", "end_diagnostics", "shift_end",
                      "parking_brake_kink", "sensor_hold", "evaluations", "steering_command", "steering_rate",
                      "steering_kink", "steering_queue"}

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
            "shift_end": self.shift_end, "parking_brake_kink": self.parking_brake_kink,
            "sensor_hold": [list(h) for h in m.sensor_hold], "evaluations": self.evaluations,
            "steering_command": m.steering_command, "steering_rate": m.steering_rate,
            "steering_kink": self.steering_kink, "steering_queue": [list(q) for q in self.steering_queue],
            # the diagnostics of the last evaluation are reused when it was at the step's end
            "end_diagnostics": last[1] if last is not None and last[0] is integ.y1 else None,
        }

    @classmethod
    def restore(cls, model, snap):
        """A simulator of `model` in the state `snap` (from snapshot()); every part is checked
        (state_check) and a malformed one raises state_check.InvalidState naming it."""
        if not (isinstance(snap, dict) and set(snap) == cls._SNAPSHOT_KEYS):
            raise state_check.InvalidState("not a snapshot of the Python simulator")
        n = len(model.state_names)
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
        hold = state_check.discrete(model, sim.time, sim.state, snap["shift_end"], snap["parking_brake_kink"],
                                    snap["sensor_hold"])
        model.set_sensor_fault(inputs[I_SENSOR_FAULT], inputs[I_SENSOR_WHEEL], hold)
        sim.shift_end, sim.parking_brake_kink = snap["shift_end"], snap["parking_brake_kink"]
        (model.steering_command, model.steering_rate, sim.steering_kink, sim.steering_queue) = state_check.steering(
            model, sim.time, sim.state, snap["steering_command"], snap["steering_rate"], snap["steering_kink"],
            snap["steering_queue"])
        if not (state_check.number("evaluations", snap["evaluations"]) >= 0 and snap["evaluations"] == int(snap["evaluations"])):
            raise state_check.InvalidState("the evaluation counter is not a count")
        sim.evaluations = int(snap["evaluations"])
        if sim.shift_end is not None:
            model.engage(NEUTRAL)
        model.parking_brake_rate = (0.0 if sim.parking_brake_kink is None else
                                    (1.0 if model.parking_brake_request else -1.0) / model.parking_brake.apply_time)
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
        m = self.model
        saved = (dict(self.integrator.__dict__), self._last, self.time, self.state, self.shift_end,
                 self.parking_brake_kink, m.gear_engaged, m.parking_brake_rate, self.steering_kink,
                 list(self.steering_queue), m.steering_command, m.steering_rate)
        try:
            self._advance_to(t_end)
        except (PhysicsError, IntegrationError, ArithmeticError, ValueError):
            self.integrator.__dict__.update(saved[0])
            (self._last, self.time, self.state, self.shift_end, self.parking_brake_kink) = saved[1:6]
            m.engage(saved[6])
            m.parking_brake_rate = saved[7]
            self.steering_kink, self.steering_queue, m.steering_command, m.steering_rate = saved[8:]
            raise

    def _advance_to(self, t_end):
        if self.fixed_step is not None:
            return self._advance_fixed(t_end)
        integ = self.integrator
        while True:
            t = self._next_instant()
            if t is None or (t > t_end and not math.isclose(t, t_end, rel_tol=1e-13, abs_tol=1e-13)):
                break
            integ.advance(min(t, t_end), overshoot=False)
            self._pass_instant(min(t, t_end), t)
        integ.advance(t_end, overshoot=self._inputs_held and self._next_instant() is None)
        if integ.y1[0] < 0.0:
            # the exact solution never turns the engine backwards (docs/model.md, Engine); a step that crossed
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
            self.evaluations += 1
        self.state, self.time = y, t_end
        self.output_vector = self.model.output_values(y, diag)
