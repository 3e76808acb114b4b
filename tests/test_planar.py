"""Planar motion for parking (docs/model.md, "Planar motion: steering, pose, yaw, four wheel
sensors"): the steering actuator, the pose on the inclined road plane, the driveline's bind in
tight turns, the accelerometers and the four wheel sensors; against the independent oracle
(tests/oracle.py, PlanarOracle) and against the facts that follow from the kinematics."""
import copy
import math

import numpy as np
import pytest

from fmi_host import OK, Host, extract
from oracle import PLANAR_STATES, RPM, PlanarOracle
from test_ecu_signals import simulate_in_process
from test_fixed_step import FIXED
from vehicle4wd import Simulator, Vehicle4WDModel, kernel, state_check
from vehicle4wd.parameters import BY_NAME
from vehicle4wd.steering import QUEUE_CAPACITY

L, TRACK, R_WHEEL, Z = 3.0, 1.6, 0.4064, 96
R_LOCK = L / math.tan(math.radians(35.0))          # 4.284 m: the rear-axle centre's radius at full lock
PULSE = 2.0 * math.pi * R_WHEEL / Z
CREEP = {"engine_idle_speed": 800.0}               # the idle governor creeps the car
STRAIGHT = dict(slope=0.0, wind_speed=0.0, throttle=0.0, brake=0.0, gear=1)


def run_fmu(fmu, tmp_path, start, schedule, stop, names, step=0.01, control=None):
    """Drive the FMU: start values, then [(time, {input: value})] set at the step that starts
    then (and control(outputs) -> {input: value} before every step, if given); returns
    {name: array} of the outputs `names` after every step (and "time")."""
    host = Host(extract(fmu, tmp_path))
    out = {n: [] for n in ("time", *names)}
    getters = {"Real": host.fmu.getReal, "Integer": host.fmu.getInteger, "Boolean": host.fmu.getBoolean}
    last = {}
    try:
        host.initialize(**start, **schedule[0][1])
        for k in range(int(round(stop / step))):
            for when, values in schedule[1:]:
                if math.isclose(k * step, when, abs_tol=1e-9):
                    host.set(**values)
            if control is not None and last:
                host.set(**control(last))
            assert host.step(step) == OK, host.messages
            out["time"].append(host.time)
            for n in names:
                last[n] = getters[BY_NAME[n].type](host.vr([n]))[0]
                out[n].append(last[n])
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


# ---- the facts of the kinematics (docs/model.md, "Planar motion"), through the FMUs ---------------
POSE = ("x_position", "y_position", "yaw", "yaw_rate", "vehicle_speed", "wheel_pulse_count", "tire_force_front",
        "tire_force_rear", "steering_angle_measured", *(f"wheel_pulse_count_{w}" for w in ("fl", "fr", "rl", "rr")))


@pytest.fixture(scope="module")
def circle(fmu, tmp_path_factory):
    """Full lock on flat ground from rest, creeping on the idle governor (800 rpm), for 45 s."""
    return run_fmu(fmu, tmp_path_factory.mktemp("circle"), CREEP, [(0.0, {**STRAIGHT, "steering_angle": 35.0})],
                   45.0, POSE)


def test_full_lock_is_a_circle_of_the_wheelbase_over_tan_delta_max(circle):
    r = circle
    assert R_LOCK == pytest.approx(4.28, abs=0.005)
    assert np.all(r["steering_angle_measured"] == 35.0)                  # it starts where it was asked to be
    radius = np.hypot(r["x_position"], r["y_position"] - R_LOCK)
    assert np.max(np.abs(radius - R_LOCK)) < 1e-3
    # one full turn left: the pose returns to its start
    k = int(np.argmax(r["yaw"] >= 360.0))
    assert k > 0
    w = (360.0 - r["yaw"][k - 1]) / (r["yaw"][k] - r["yaw"][k - 1])
    gap = [(1 - w) * r[n][k - 1] + w * r[n][k] for n in ("x_position", "y_position")]
    assert math.hypot(*gap) < 0.01
    # the gyro reads V kappa; the outer (right) front wheel runs on sqrt((R + t/2)^2 + L^2)
    assert r["yaw_rate"] == pytest.approx(np.degrees(r["vehicle_speed"] * math.tan(math.radians(35.0)) / L), rel=1e-9)
    psi = np.radians(r["yaw"])
    front_right = np.hypot(r["x_position"] + L * np.cos(psi) + TRACK / 2 * np.sin(psi),
                           r["y_position"] + L * np.sin(psi) - TRACK / 2 * np.cos(psi) - R_LOCK)
    assert front_right == pytest.approx(math.hypot(R_LOCK + TRACK / 2, L), abs=1e-3)
    assert front_right[-1] == pytest.approx(5.90, abs=0.01) and 2 * front_right[-1] == pytest.approx(11.8, abs=0.02)


def test_the_driveline_binds_at_full_lock(circle):
    """No centre differential: the front axle travels 1/cos(delta) as far as the rear at one wheel
    speed, so the front tires are dragged and the rear ones push; the car creeps at about 0.9 m/s
    on the 800 rpm governor (docs/model.md: a car with a centre differential would not bind)."""
    r = circle
    front, rear = r["tire_force_front"][-1], r["tire_force_rear"][-1]
    assert front == pytest.approx(-3.1e3, abs=100.0) and rear == pytest.approx(3.8e3, abs=100.0)
    assert r["vehicle_speed"][-1] == pytest.approx(0.9, abs=0.05)
    # along the path the dragging front and the pushing rear balance (drag, grade and M' are ~0 here)
    assert abs(2 * rear + 2 * front / math.cos(math.radians(35.0))) < 20.0


def test_per_wheel_counts_on_the_circle(circle):
    """Right minus left of each axle: the difference of the wheels' path lengths within one pulse;
    the mean of an axle's two counts: the axle-average count within one pulse."""
    r = circle
    psi = np.radians(r["yaw"])
    front = math.hypot(R_LOCK + TRACK / 2, L) - math.hypot(R_LOCK - TRACK / 2, L)
    for (right, left), paths in ((("fr", "fl"), front * psi), (("rr", "rl"), TRACK * psi)):
        diff = (r[f"wheel_pulse_count_{right}"] - r[f"wheel_pulse_count_{left}"]) * PULSE
        assert np.max(np.abs(diff - paths)) <= PULSE * (1 + 1e-9)
        mean = (r[f"wheel_pulse_count_{right}"] + r[f"wheel_pulse_count_{left}"]) / 2
        assert np.max(np.abs(mean - r["wheel_pulse_count"])) <= 1.0
    # the outer wheel of each axle counts more; the front axle's mean is the rear's (one wheel speed,
    # no centre differential), so the counts' ratio is not the paths' ratio: the wheels slip
    assert r["wheel_pulse_count_fr"][-1] > r["wheel_pulse_count_fl"][-1]
    assert r["wheel_pulse_count_rr"][-1] > r["wheel_pulse_count_rl"][-1]


def test_tight_corner_braking_needs_engine_torque(fmu, tmp_path):
    """At a held 3 km/h on flat ground (one PI law on throttle and brake), full lock drags the front tires
    and pushes the rear ones, and the engine gives more torque than straight ahead."""
    target, torque = 3.0 / 3.6, {}
    for steer in (0.0, 35.0):
        state = {"i": 0.0}

        def control(o):
            e = target - o["vehicle_speed"]
            state["i"] += e * 0.01
            u = 0.5 * e + 0.5 * state["i"]
            return {"throttle": min(max(u, 0.0), 1.0), "brake": min(max(-u, 0.0), 1.0)}
        r = run_fmu(fmu, tmp_path / f"s{steer:g}", {"engine_idle_speed": 600.0},
                    [(0.0, {**STRAIGHT, "steering_angle": steer})], 40.0,
                    ("vehicle_speed", "engine_torque", "tire_force_front", "tire_force_rear"), control=control)
        assert r["vehicle_speed"][-1] == pytest.approx(target, abs=0.02)
        torque[steer] = r["engine_torque"][-1]
        if steer:
            assert r["tire_force_front"][-1] < -1e3 and r["tire_force_rear"][-1] > 1e3
    assert torque[35.0] > torque[0.0] * 1.2


@pytest.mark.parametrize("yaw", [90.0, 180.0])
def test_heading_across_and_down_the_slope(fmu, tmp_path, yaw):
    """Across the 15 deg fall line (90 deg) the pitch is 0 and gravity acts across the car: in N
    with no brake it stays; facing downhill (180 deg) it rolls forward."""
    r = run_fmu(fmu, tmp_path, {"initial_yaw": yaw}, [(0.0, {**STRAIGHT, "slope": 15.0, "gear": 0})], 3.0,
                ("pitch", "position", "vehicle_speed", "x_position", "yaw"))
    if yaw == 90.0:
        assert np.max(np.abs(r["pitch"])) < 1e-12
        assert np.max(np.abs(r["position"])) < 1e-6          # (rounding: cos(pi/2) = 6e-17)
    else:
        assert r["pitch"] == pytest.approx(-15.0, abs=1e-12)
        assert r["vehicle_speed"][-1] > 1.0 and r["position"][-1] > 1.0
        assert r["x_position"][-1] == pytest.approx(-r["position"][-1], rel=1e-12)     # downhill, along -X
    assert np.all(r["yaw"] == yaw)


@pytest.mark.parametrize("yaw", [30.0, 90.0, 135.0, -60.0])
def test_accelerometers_at_rest_read_the_plane(fmu, tmp_path, yaw):
    """Held by the brake on 15 deg: longitudinal g sin(beta) cos(psi), lateral -g sin(beta) sin(psi)."""
    r = run_fmu(fmu, tmp_path, {"initial_yaw": yaw}, [(0.0, {**STRAIGHT, "slope": 15.0, "brake": 1.0, "gear": 0})],
                20.0, ("acceleration_measured", "lateral_acceleration_measured", "vehicle_speed"))
    g_along = 9.81 * math.sin(math.radians(15.0))
    assert abs(r["vehicle_speed"][-1]) < 1e-4
    assert r["acceleration_measured"][-1] == pytest.approx(g_along * math.cos(math.radians(yaw)), abs=1e-3)
    assert r["lateral_acceleration_measured"][-1] == pytest.approx(-g_along * math.sin(math.radians(yaw)), abs=1e-3)


STEP_AT_REST = [(0.0, {**STRAIGHT, "brake": 1.0, "gear": 0}), (1.0, {"steering_angle": 30.0})]


@pytest.mark.parametrize("case", ["rate", "dead time", "stuck"])
def test_steering_step_at_rest(fmu, tmp_path, case):
    """0 -> 30 deg at t = 1 s: delta rises at 25 deg/s and reaches 30 deg 1.2 s later; with a
    0.2 s dead time it starts 0.2 s later; stuck during the ramp (1.5 to 2 s) it holds."""
    start = {"steering_dead_time": 0.2} if case == "dead time" else {}
    schedule = STEP_AT_REST + ([(1.5, {"fault_steering": 1}), (2.0, {"fault_steering": 0})] if case == "stuck" else [])
    r = run_fmu(fmu, tmp_path, start, schedule, 4.0, ("steering_angle_measured", "steering_wheel_angle",
                                                      "path_curvature"))
    t = r["time"]
    begin = 1.2 if case == "dead time" else 1.0
    moving = np.clip(t - begin, 0.0, None)
    if case == "stuck":
        moving = np.clip(moving, None, 0.5) + np.clip(t - 2.0, 0.0, None)
    expected = np.minimum(25.0 * moving, 30.0)
    assert r["steering_angle_measured"] == pytest.approx(expected, abs=1e-9)
    assert r["steering_angle_measured"][-1] == pytest.approx(30.0, abs=1e-12)      # it lands on the command
    assert r["steering_wheel_angle"] == pytest.approx(16.0 * expected, abs=1e-8)
    assert r["path_curvature"][-1] == pytest.approx(math.tan(math.radians(30.0)) / L, rel=1e-12)


# ---- the dead-time queue in the FMU state ----------------------------------------------------------
def queued_simulator(make):
    model = Vehicle4WDModel(steering_dead_time=0.3, engine_idle_speed=800.0)
    sim = make(model)
    for k, angle in enumerate((10.0, 20.0, -5.0, 35.0)):
        sim.set_inputs(0.0, 0.0, 0.0, 0.0, 1, False, 0, 1.0, 1.0, angle)
        sim.advance_to((k + 1) * 0.05)
    return model, sim


@pytest.mark.parametrize("backend", ["python", "compiled"])
def test_a_saved_dead_time_queue_replays_and_a_corrupted_one_is_refused(backend):
    make = Simulator if backend == "python" else kernel.CompiledSimulator
    if backend == "compiled" and not kernel.available():
        pytest.skip("no compiled kernel on this platform")
    model, sim = queued_simulator(make)
    snap = sim.snapshot()
    other = make.restore(Vehicle4WDModel(**model.params), copy.deepcopy(snap))
    for k in range(40):
        for s in (sim, other):
            s.advance_to(0.2 + (k + 1) * 0.05)
        assert list(other.output_vector) == list(sim.output_vector)
    assert sim.outputs["steering_angle_measured"] == pytest.approx(35.0, abs=1e-9)

    def corrupted(how):
        bad = copy.deepcopy(snap)
        if backend == "python":
            queue = bad["steering_queue"]
            assert len(queue) == 4
            {"order": lambda: queue.reverse(), "range": lambda: queue[0].__setitem__(1, 61.0),
             "late": lambda: queue[-1].__setitem__(0, bad["time"] + 1.0),
             "nan": lambda: queue[1].__setitem__(1, math.nan)}[how]()
        else:
            s = kernel.V4Sim.from_buffer_copy(bytes.fromhex(bad["sim"]))
            assert s.queue_count == 4
            h = int(s.queue_head)
            {"order": lambda: s.queue_time.__setitem__(h, s.queue_time[h + 3] + 0.01),
             "range": lambda: s.queue_value.__setitem__(h, 61.0),
             "late": lambda: s.queue_time.__setitem__(h + 3, s.time + 1.0),
             "nan": lambda: s.queue_value.__setitem__(h + 1, math.nan)}[how]()
            bad["sim"] = bytes(s).hex()
        return bad
    for how in ("order", "range", "late", "nan"):
        with pytest.raises(state_check.InvalidState, match="steering dead-time|finite"):
            make.restore(Vehicle4WDModel(**model.params), corrupted(how))


@pytest.mark.parametrize("backend", ["python", "compiled"])
def test_a_full_dead_time_queue_refuses_the_change(backend):
    make = Simulator if backend == "python" else kernel.CompiledSimulator
    sim = make(Vehicle4WDModel(steering_dead_time=0.5))
    for k in range(QUEUE_CAPACITY):
        sim.set_inputs(0.0, 0.0, 0.0, 0.0, 1, False, 0, 1.0, 1.0, 10.0 + (k % 2))
        sim.advance_to((k + 1) * 1e-4)
    with pytest.raises(ValueError, match="steering_angle: the dead-time queue holds at most 1024"):
        sim.set_inputs(0.0, 0.0, 0.0, 0.0, 1, False, 0, 1.0, 1.0, 30.0)


# ---- bad input (the table-driven cases of tests/test_conformance.py cover every value; these are the
# planar motion's, set during the simulation, in both FMUs) ----------------------------------------
@pytest.mark.parametrize("name, value, text", [
    ("steering_angle", math.nan, "steering_angle = nan is not a finite number; allowed range [-60.0, 60.0] deg"),
    ("steering_angle", math.inf, "steering_angle = inf is not a finite number; allowed range [-60.0, 60.0] deg"),
    ("steering_angle", 61.0, "steering_angle = 61.0 is outside the allowed range [-60.0, 60.0] deg"),
    ("fault_steering", 2, "fault_steering = 2 is outside the allowed range [0, 1]"),
    ("fault_wheel_sensor_wheel", 5, "fault_wheel_sensor_wheel = 5 is outside the allowed range [0, 4]")])
def test_bad_planar_inputs_are_refused_with_the_range(fmu, tmp_path, name, value, text):
    host = Host(extract(fmu, tmp_path))
    try:
        host.initialize()
        assert host.step() == OK
        host.set(**{name: value})
        assert any(text in m for s, m in host.messages if s == 3), host.messages
        assert host.step() != OK                       # the step after a refused value is discarded
    finally:
        host.free()
