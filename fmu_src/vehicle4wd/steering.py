"""Steering and the planar pose (docs/model.md, "Planar motion: steering, pose, yaw, four wheel
sensors"): the steering actuator, its dead time, and the kinematic single track on the inclined
road plane.

- SteeringActuator: the road-wheel angle delta (a state, rad) follows the command
  delta_cmd = clamp(request delayed by the dead time, +-delta_max). With no lag (T_s = 0) it moves
  at the rate limit rho towards the command and stops there: d delta/dt is piecewise constant and
  the instant it reaches the command (its kink) is known in advance, so the simulator integrates
  up to it and sets delta to the command exactly there (as the parking brake's kinks). With a lag,
  d delta/dt = clamp((delta_cmd - delta) / T_s, -rho, rho). Stuck (fault_steering = 1): d delta/dt = 0.
- DeadTime: the queue of pending requests (due time, angle in deg), part of the FMU state. A
  request that arrives at t_c acts from t_c + T_d; the due times are known instants too. The queue
  holds at most QUEUE_CAPACITY pending changes (kernel.c keeps it in a fixed array): a change that
  finds it full is refused.
- SingleTrack: with the rear-axle centre as the reference point, wheelbase L and curvature
  kappa = tan(delta) / L, dX/dt = V cos psi, dY/dt = V sin psi, dpsi/dt = V kappa; the kinetic
  energy 1/2 M(delta) V^2 with M = m + (m b^2 + I_z) kappa^2 gives the equation along the path
  (Vehicle4WDModel.evaluate). `planar` returns what one evaluation needs, with the trigonometric
  functions skipped at delta = 0 and psi = 0, so the defaults cost nothing and leave every
  earlier equation bit for bit as it was (x * 1.0 and x - 0.0 are exact).
"""
import math

QUEUE_CAPACITY = 1024
HEALTHY, STUCK = 0, 1
STEERING_FAULTS = (HEALTHY, STUCK)
DEG = math.pi / 180.0


class SteeringActuator:
    def __init__(self, max_angle_deg, rate_max_deg_per_s, time_constant_s, dead_time_s):
        self.max_angle = max_angle_deg * DEG
        self.rate = rate_max_deg_per_s * DEG
        self.time_constant = time_constant_s
        self.dead_time = dead_time_s

    def command(self, request_deg):
        """delta_cmd [rad]: the request clamped to +-delta_max."""
        d = request_deg * DEG + 0.0       # never -0.0 (kernel.c's moving_states relies on it)
        m = self.max_angle
        return m if d > m else (-m if d < -m else d)

    def motion(self, stuck, angle, command, now):
        """(d delta/dt, kink time or None) of the pure rate limit from `now`; (0, None) with a lag
        (evaluate computes the rate from the state), when stuck or at the command."""
        if stuck or self.time_constant > 0.0 or angle == command:
            return 0.0, None
        if command > angle:
            return self.rate, now + (command - angle) / self.rate
        return -self.rate, now + (angle - command) / self.rate

    def lag_rate(self, angle, command):
        """d delta/dt with the lag: clamp((delta_cmd - delta) / T_s, -rho, rho)."""
        r = (command - angle) / self.time_constant
        return self.rate if r > self.rate else (-self.rate if r < -self.rate else r)


class SingleTrack:
    def __init__(self, mass_kg, cg_to_front_axle_m, cg_to_rear_axle_m, radius_of_gyration_m, track_width_m):
        self.wheelbase = cg_to_front_axle_m + cg_to_rear_axle_m
        self.b = cg_to_rear_axle_m
        self.half_track = 0.5 * track_width_m
        # m b^2 + I_z: the inertia of M(delta) - m per unit curvature squared
        self.yaw_inertia = mass_kg * cg_to_rear_axle_m * cg_to_rear_axle_m + mass_kg * radius_of_gyration_m * radius_of_gyration_m

    def planar(self, delta, psi):
        """(tan delta, 1 / cos delta, kappa, cos psi, sin psi)."""
        if delta == 0.0:
            tan_d, sec_d, kappa = 0.0, 1.0, 0.0
        else:
            tan_d, sec_d = math.tan(delta), 1.0 / math.cos(delta)
            kappa = tan_d / self.wheelbase
        if psi == 0.0:
            cos_p, sin_p = 1.0, 0.0
        else:
            cos_p, sin_p = math.cos(psi), math.sin(psi)
        return tan_d, sec_d, kappa, cos_p, sin_p

    def wheel_speeds(self, v, yaw_rate, tan_d):
        """(V_FL, V_FR, V_RL, V_RR): ground speeds of the four wheel centres (left = +y)."""
        turn = self.half_track * yaw_rate
        rl, rr = v - turn, v + turn
        lateral = v * tan_d
        sign = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)
        return sign * math.sqrt(rl * rl + lateral * lateral), sign * math.sqrt(rr * rr + lateral * lateral), rl, rr
