"""Planar motion for parking (docs/model.md, "Planar motion: steering, pose, yaw, four wheel
sensors"): the steering actuator, the pose on the inclined road plane, the driveline's bind in
tight turns, the accelerometers and the four wheel sensors; against the independent oracle
(tests/oracle.py, PlanarOracle) and against the facts that follow from the kinematics."""
import math

import numpy as np
import pytest

from fmi_host import OK, Host, extract
from oracle import PLANAR_STATES, RPM, PlanarOracle
from test_ecu_signals import simulate_in_process
from test_fixed_step import FIXED, peak_error

L, TRACK, R_WHEEL, Z = 3.0, 1.6, 0.4064, 96
R_LOCK = L / math.tan(math.radians(35.0))          # 4.284 m: the rear-axle centre's radius at full lock
PULSE = 2.0 * math.pi * R_WHEEL / Z
CREEP = {"engine_idle_speed": 800.0}               # the idle governor creeps the car
STRAIGHT = dict(slope=0.0, wind_speed=0.0, throttle=0.0, brake=0.0, gear=1)


def run_fmu(fmu, tmp_path, start, schedule, stop, step=0.01, names=()):
    """Drive the FMU: start values, then [(time, {input: value})] set at the step that starts
    then; returns {name: array} of the outputs `names` after every step (and "time")."""
    host = Host(extract(fmu, tmp_path))
    out = {n: [] for n in ("time", *names)}
    try:
        host.initialize(**start, **schedule[0][1])
        for k in range(int(round(stop / step))):
            for when, values in schedule[1:]:
                if math.isclose(k * step, when, abs_tol=1e-9):
                    host.set(**values)
            assert host.step(step) == OK, host.messages
            out["time"].append(host.time)
            for n in names:
                out[n].append(host.get(n))
    finally:
        host.free()
    return {n: np.array(v, float) for n, v in out.items()}


# ---- against the oracle -------------------------------------------------------------------------
ORACLE_CASES = {
    "steering step at creep": ({**CREEP}, [(0.0, {**STRAIGHT, "steering_angle": 0.0}),
                                           (1.0, {"steering_angle": 30.0}), (3.5, {"steering_angle": -12.0})], 6.0),
    "lag and dead time": ({**CREEP, "steering_time_constant": 0.2, "steering_dead_time": 0.2},
                          [(0.0, {**STRAIGHT, "steering_angle": 5.0}), (0.5, {"steering_angle": 35.0}),
                           (0.53, {"steering_angle": 20.0}), (3.0, {"steering_angle": -35.0})], 6.0),
    "full lock on flat ground": ({**CREEP}, [(0.0, {**STRAIGHT, "steering_angle": 35.0})], 8.0),
    # a parallel-parking-like profile on 15 deg, across the slope: reverse, full lock one way,
    # the other, straight; the idle governor creeps the car against a dragging brake
    "parallel parking on 15 deg": ({**CREEP, "initial_yaw": 80.0},
                                   [(0.0, {"slope": 15.0, "wind_speed": 0.0, "throttle": 0.0, "brake": 0.05, "gear": -1,
                                           "steering_angle": 0.0}),
                                    (0.5, {"steering_angle": 35.0}), (2.5, {"steering_angle": -35.0}),
                                    (5.0, {"steering_angle": 0.0})], 7.0),
}
ORACLE_KEYS = {"V": "vehicle_speed", "we": "engine_speed", "X": "x_position", "Y": "y_position", "psi": "yaw",
               "delta": "steering_angle"}


def oracle_params(start):
    names = {"engine_idle_speed": ("widle", RPM), "steering_time_constant": ("Ts", 1.0),
             "steering_dead_time": ("Td", 1.0), "initial_yaw": ("yaw0", math.pi / 180.0)}
    return {names[k][0]: v * names[k][1] for k, v in start.items()}


@pytest.mark.parametrize("case", ORACLE_CASES)
@pytest.mark.parametrize("mode", ["adaptive", "fixed step"])
def test_planar_motion_agrees_with_the_oracle(case, mode):
    """V, w_e within 1e-4 of their peak, X, Y, psi, delta within 1e-4 of theirs (at least 1 m / 1 rad)."""
    start, changes, stop = ORACLE_CASES[case]
    t_eval = np.round(np.arange(1, int(round(stop / 0.01)) + 1) * 0.01, 10)
    _, y_o = PlanarOracle(**oracle_params(start)).simulate_planar(t_eval, changes)
    extra = FIXED if mode == "fixed step" else {}
    _, _, states = simulate_in_process(changes, stop=stop, **start, **extra)
    for name, key in ORACLE_KEYS.items():
        ours, ref = np.array([s[key] for s in states]), y_o[:, PLANAR_STATES.index(name)]
        floor = 1e-12 if name in ("V", "we") else 1.0
        assert np.max(np.abs(ours - ref)) < 1e-4 * max(np.max(np.abs(ref)), floor), name
