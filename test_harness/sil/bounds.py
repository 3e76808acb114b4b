"""What physics allows when the service brake is lost going downhill: the stop is bounded by the
electric parking brake's apply time.

From the moment the loss can be known (the first brake request after it: before, the brake was
not asked for), the best any controller can do with the service brake gone is to request the
parking brake at once, put the gearbox in N (no creep along the leg) and wait. The car, at speed
v0 along the leg on a grade whose gravity pulls along the leg, then obeys (the plant's §10.4,
§11.3-11.4 with the converter decoupled, pitch off)

    M dv/dt = m g sin(beta) - m g f_rr cos(beta) - (e(t) T_P + b(t) T_S) / r,   while v > 0

with e(t) = min(1, t / T_apply) the parking brake's engagement, b(t) = b_0 exp(-t / T_b) the
service brake the actuator still delivers (b_0 as reported then; 0 for an efficiency of 0), T_P
and T_S the parking and service brakes' torques, M = m + 2 n J_w / r^2 the translating and rotating
mass, f_rr the rolling resistance coefficient. `stop_distance` integrates it (RK4, 1 ms) to rest:
the distance from that moment to the stop, the bound a run is measured against (within 20 %).
Where the parking brake cannot hold the grade (e T_P < r m g (sin beta - f_rr cos beta)) the
car never stops: the bound is infinite.
"""
import math
from pathlib import Path

from vehicle4wd_build import ssp

from .system import PLANT

PARAMETERS = ("slope", "mass", "gravity", "wheel_radius", "wheel_inertia", "wheels_per_axle", "rolling_resistance",
              "parking_brake_max_torque", "parking_brake_apply_time", "brake_max_torque", "brake_time_constant")


def plant_parameters(ssd_path, overrides=None):
    """{name: value} of PARAMETERS as the system's plant has them: `overrides`, else the bound
    values, else the FMU's defaults."""
    from fmpy.model_description import read_model_description

    ssd_path = Path(ssd_path)
    system = ssp.read_ssd(ssd_path)
    comp = system.component(PLANT)
    md = read_model_description(str(ssd_path.parent / comp.source))
    start = {v.name: v.start for v in md.modelVariables}
    overrides = overrides or {}
    return {n: float(overrides[n]) if n in overrides else float(comp.parameters[n][1]) if n in comp.parameters
            else float(start[n]) for n in PARAMETERS}


def stop_distance(v0, grade_deg, p, brake0=0.0, efficiency=0.0, dt=1e-3, horizon=60.0):
    """Distance [m] to rest from speed v0 >= 0 along a leg whose grade pulls the car along it by
    `grade_deg` (> 0 downhill), the parking brake requested at t = 0 (see the module)."""
    m, g, r = p["mass"], p["gravity"], p["wheel_radius"]
    big_m = m + 2.0 * p["wheels_per_axle"] * p["wheel_inertia"] / r ** 2
    beta = math.radians(grade_deg)
    pull = m * g * (math.sin(beta) - p["rolling_resistance"] * math.cos(beta))
    t_apply, t_b = p["parking_brake_apply_time"], p["brake_time_constant"]
    if p["parking_brake_max_torque"] / r <= pull:
        return math.inf

    def accel(t, v):
        e = min(1.0, t / t_apply)
        b = brake0 * efficiency * (math.exp(-t / t_b) if t_b > 0.0 else 0.0)
        return (pull - (e * p["parking_brake_max_torque"] + b * p["brake_max_torque"]) / r) / big_m

    t, v, x = 0.0, max(0.0, float(v0)), 0.0
    while t < horizon:
        if v <= 0.0 and accel(t, 0.0) <= 0.0:     # at rest and held
            return x
        k1 = accel(t, v)
        k2 = accel(t + dt / 2, v + k1 * dt / 2)
        k3 = accel(t + dt / 2, v + k2 * dt / 2)
        k4 = accel(t + dt, v + k3 * dt)
        dv = (k1 + 2 * k2 + 2 * k3 + k4) * dt / 6
        if v + dv < 0.0:                          # stops within the step: the brakes hold it there
            return x + v * v / (-2.0 * dv / dt) if dv < 0 else x
        x += (v + 0.5 * dv) * dt
        v += dv
        t += dt
    return math.inf
