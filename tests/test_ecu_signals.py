"""What an ECU sees and drives (docs/model.md, "Sensors, actuators, parking brake and faults"):
every case the model document lists, through both FMUs, plus in-process checks of the facts the
FMU does not expose (the wheel angle). Each test asserts a physical fact: travel against pulses,
accelerometer statics, the stopping-distance growth of a lagging brake, the parking brake's holding
limit from the statics, faults that never touch the physics."""
import math
from dataclasses import replace

import numpy as np
import pytest

from fmi_host import OK, Host, extract
from oracle import MODEL_STATES, RPM, STATES, Oracle
from test_harness.run import scenario, simulation
from test_parking import run
from vehicle4wd import Simulator, Vehicle4WDModel, kernel
from vehicle4wd.parameters import INPUT_NAMES

R = 0.4064                          # wheel radius [m]
PULSE = 2 * math.pi * R / 96        # travel per pulse edge [m] (2.66 cm)
G = 9.81
PHYSICS = ("vehicle_speed", "engine_speed", "acceleration", "NF", "NR", "position", "wheel_speed",
           "brake_torque", "turbine_torque", "engine_torque")


def at(r, t):
    return r[np.argmin(np.abs(r["time"] - t))]


def simulate_in_process(changes, step=0.01, stop=6.0, compiled=True, **start):
    """In-process run: [(time, {input: value})] applied at the step starting there; returns
    (times, output dicts, states)."""
    model = Vehicle4WDModel(**start)
    inputs = dict(zip(INPUT_NAMES, model.inputs))
    inputs.update(changes[0][1])
    model.set_inputs(*inputs.values())
    sim = (kernel.CompiledSimulator if compiled and kernel.available() else Simulator)(model)
    times, outs, states = [], [], []
    for i in range(int(round(stop / step))):
        t = i * step
        for when, new in changes[1:]:
            if math.isclose(t, when, abs_tol=1e-9):
                inputs.update(new)
                sim.set_inputs(*inputs.values())
        sim.advance_to(t + step)
        times.append(sim.time)
        outs.append(sim.outputs)
        states.append(sim.state)
    return np.array(times), outs, [dict(zip(model.state_names, y)) for y in states]


# ---- sensors --------------------------------------------------------------------------------
def test_pulse_count_follows_the_travel_at_walking_pace(fmu):
    r = run(fmu, "ecu_walking_pace")
    assert 4.0 < r["position"][-1] < 6.0 and r["vehicle_speed"].max() * 3.6 == pytest.approx(5.0, abs=1.5)
    travel = r["wheel_pulse_count"] * PULSE
    # one pulse of quantisation plus the tire's slip travel (the carcass deflection and slip)
    assert np.all(np.abs(travel - r["position"]) < PULSE + 0.005)
    assert np.all(np.diff(r["wheel_pulse_count"]) >= -1)            # forward: it never counts back more than a ripple
    # the dead band: 0 exactly while the wheel's surface speed is below 0.1 m/s, the true speed above
    surface = np.abs(r["wheel_speed"]) * R
    slow, fast = surface < 0.1, surface >= 0.1
    assert slow.any() and fast.any()
    assert np.all(r["wheel_speed_measured"][slow] == 0.0)
    assert np.array_equal(r["wheel_speed_measured"][fast], r["wheel_speed"][fast])


def test_pulse_count_is_the_floor_of_the_wheel_angle():
    """floor(theta_w z / 2 pi) at every point, also counting down in reverse; theta_w integrates w_w."""
    changes = [(0.0, dict(slope=0.0, throttle=0.25)), (2.0, dict(throttle=0.0, gear=-1)), (3.0, dict(throttle=0.2))]
    times, outs, states = simulate_in_process(changes, stop=6.0, engine_idle_speed=750.0)
    counts = np.array([o["wheel_pulse_count"] for o in outs])
    angles = np.array([s["wheel_angle"] for s in states])
    assert np.array_equal(counts, np.floor(angles * 96 / (2 * np.pi)).astype(int))
    assert counts.max() > 100 and counts[-1] < counts.max() - 50      # forward, then back in R
    # the angle is the integral of the wheel speed (trapezoid on the 10 ms grid)
    w = np.array([o["wheel_speed"] for o in outs])
    integral = np.concatenate([[angles[0]], angles[0] + np.cumsum((w[1:] + w[:-1]) / 2 * np.diff(times))])
    assert np.max(np.abs(integral - angles)) < 1e-3


@pytest.mark.parametrize("slope", [15.0, -8.0, 0.0])
def test_accelerometer_reads_g_sin_slope_when_held(fmu, slope):
    r = run(fmu, "park_hold_15deg", stop_time=10.0, slope=slope, accelerometer_bias=0.0)
    late = r[r["time"] >= 8.0]
    assert np.all(late["brake_locked"])
    assert late["acceleration_measured"] == pytest.approx(G * math.sin(math.radians(slope)), abs=1e-4)
    assert np.ptp(late["wheel_pulse_count"]) == 0                    # held: the count stops
    biased = run(fmu, "park_hold_15deg", stop_time=10.0, slope=slope, accelerometer_bias=0.3)
    assert biased["acceleration_measured"][-1] - r["acceleration_measured"][-1] == pytest.approx(0.3, abs=1e-9)


def test_accelerometer_is_acceleration_plus_gravity_while_driving(fmu):
    r = run(fmu, "calibration1")
    assert r["acceleration_measured"] == pytest.approx(r["acceleration"] + G * math.sin(math.radians(15.0)),
                                                       abs=1e-12)


# ---- actuators ------------------------------------------------------------------------------
def stopping(fmu, **values):
    """A full brake at 1 s from 20 km/h on flat ground: (result, distance from 1 s to rest)."""
    r = run(fmu, "ecu_brake_fade_stop", stop_time=6.0, fault_brake_efficiency=1.0, **values)
    return r, r["position"][-1] - at(r, 1.0)["position"]


def test_brake_lag_is_first_order_and_lengthens_the_stop_by_v_times_tau(fmu):
    lagged, d_lag = stopping(fmu, brake_time_constant=0.2)
    instant, d_instant = stopping(fmu, brake_time_constant=0.0)
    after = lagged[lagged["time"] > 1.0 + 1e-9]
    assert after["brake_applied"] == pytest.approx(1.0 - np.exp(-(after["time"] - 1.0) / 0.2), abs=1e-6)
    assert np.all(instant[instant["time"] > 1.0 + 1e-9]["brake_applied"] == 1.0)
    for r in (lagged, instant):
        assert abs(r["vehicle_speed"][-1]) < 0.01                     # both stop
    v = at(lagged, 1.0)["vehicle_speed"]
    assert d_lag - d_instant == pytest.approx(v * 0.2, rel=0.15)      # the delay travels at speed v


def test_engine_lag_delays_the_torque(fmu):
    r = run(fmu, "calibration1", stop_time=2.0, engine_time_constant=0.3)
    ref = run(fmu, "calibration1", stop_time=2.0)
    assert r["engine_torque"][0] == pytest.approx(ref["engine_torque"][0], rel=1e-12)   # tau_a(0) = tau_e(0)
    # lagging behind a rising command: less torque early, the same physics once it has settled
    assert r["vehicle_speed"][-1] < ref["vehicle_speed"][-1]
    assert np.all(np.isfinite(r["engine_torque"]))


def test_shift_time_leaves_the_gearbox_in_neutral(fmu):
    r = run(fmu, "ecu_shift_d_to_r")
    shifting = r[(r["time"] > 1.0 + 1e-9) & (r["time"] < 1.5 - 1e-9)]
    assert np.all(shifting["gear_engaged"] == 0)
    assert np.all(shifting["turbine_torque"] == 0.0) and np.all(shifting["turbine_speed"] == shifting["engine_speed"])
    assert np.all(r[r["time"] <= 1.0 + 1e-9]["gear_engaged"] == 1)
    engaged = r[r["time"] >= 1.5 - 1e-9]
    assert np.all(engaged["gear_engaged"] == -1)
    assert at(r, 1.5)["turbine_torque"] != 0.0
    assert r["vehicle_speed"][-1] < -0.2 and r["position"][-1] < -0.3          # creeps backwards
    assert np.max(np.abs(shifting["position"] - shifting["position"][0])) < 0.01   # nothing drives meanwhile


def test_a_change_during_a_shift_restarts_the_wait():
    changes = [(0.0, dict(slope=0.0, throttle=0.0)), (1.0, dict(gear=-1)), (1.3, dict(gear=0)), (1.5, dict(gear=1))]
    times, outs, _ = simulate_in_process(changes, stop=3.0, engine_idle_speed=750.0, gear_shift_time=0.5)
    engaged = np.array([o["gear_engaged"] for o in outs])
    assert np.all(engaged[(times > 1.0 + 1e-9) & (times < 2.0 - 1e-9)] == 0)
    assert np.all(engaged[times >= 2.0 - 1e-9] == 1)


# ---- the electric parking brake ---------------------------------------------------------------
def test_parking_brake_holds_on_10_degrees_and_lets_go(fmu):
    r = run(fmu, "ecu_parking_brake_10deg")
    engaged = r[(r["time"] >= 2.0 - 1e-9) & (r["time"] <= 6.0 + 1e-9)]
    assert np.all(engaged["parking_brake_engaged"])
    assert not r["parking_brake_engaged"][r["time"] < 2.0 - 1e-9].any()      # 1 s apply time
    held = r[(r["time"] >= 4.0) & (r["time"] <= 6.0)]                        # EPB alone (service brake off at 3 s)
    assert np.all(held["brake_locked"]) and np.ptp(held["position"]) < 1e-4      # the carcass settles, no creep
    assert np.max(np.abs(held["vehicle_speed"])) < 1e-3
    # the statics: the EPB carries r m g sin(10 deg) = 1035 N.m of its 2500
    assert held["brake_torque"][-1] == pytest.approx(R * 1500 * G * math.sin(math.radians(10.0)), rel=1e-3)
    assert r["vehicle_speed"][-1] < -1.0 and r["position"][-1] < -1.0         # released: it rolls back
    ramp = r[(r["time"] > 1.0 + 1e-9) & (r["time"] < 2.0 - 1e-9)]
    assert not ramp["parking_brake_engaged"].any()


def test_parking_brake_cannot_hold_on_25_degrees(fmu):
    """r m g sin(25 deg) = 2527 N.m > 2500 N.m: it slows the roll-back but cannot stop it."""
    r = run(fmu, "ecu_parking_brake_10deg", stop_time=6.0, slope=25.0)
    late = r[(r["time"] >= 4.0) & (r["time"] <= 6.0)]
    assert np.all(late["parking_brake_engaged"]) and not late["brake_locked"].any()
    assert np.all(np.diff(late["position"]) < 0)
    free = run(fmu, "ecu_parking_brake_10deg", stop_time=6.0, slope=25.0, parking_brake_max_torque=0.0)
    assert free["position"][-1] < r["position"][-1]                           # the EPB still slows it


@pytest.mark.parametrize("slope", [24.0, 26.0])
def test_parking_brake_limit_follows_the_statics(slope):
    """Holds iff r m g sin(beta) (less rolling resistance, which does not act at rest) < T_EPB."""
    changes = [(0.0, dict(slope=slope, throttle=0.0, gear=0, parking_brake=True))]
    _, outs, _ = simulate_in_process(changes, stop=4.0)
    holds = R * 1500 * G * math.sin(math.radians(slope)) < 2500.0
    assert outs[-1]["brake_locked"] == holds
    assert (abs(outs[-1]["vehicle_speed"]) < 1e-2) == holds


def test_parking_brake_engagement_ramps_linearly_with_exact_kinks():
    changes = [(0.0, dict(slope=0.0, throttle=0.0, gear=0)), (0.5, dict(parking_brake=True)),
               (1.0, dict(parking_brake=False))]
    times, outs, states = simulate_in_process(changes, stop=2.0, parking_brake_apply_time=0.8)
    e = np.array([s["parking_brake_engagement"] for s in states])
    expected = np.clip(np.where(times <= 1.0, (times - 0.5) / 0.8, 0.625 - (times - 1.0) / 0.8), 0.0, 1.0)
    assert e == pytest.approx(expected, abs=1e-12)
    assert e[-1] == 0.0 and not any(o["parking_brake_engaged"] for o in outs)


# ---- faults ------------------------------------------------------------------------------
def test_frozen_sensor_stops_the_count_while_the_car_moves(fmu):
    r = run(fmu, "calibration1", stop_time=6.0, fault_wheel_sensor=0)
    host_run = run_with_fault(fmu, fault_at=3.0, kind=1)
    frozen = host_run[host_run["time"] >= 3.0]
    assert np.ptp(frozen["wheel_pulse_count"]) == 0 and np.ptp(frozen["wheel_speed_measured"]) == 0
    assert np.ptp(frozen["position"]) > 1.0
    for name in PHYSICS:                                              # the physics never notices
        assert np.array_equal(host_run[name], r[name]), name


def test_dead_sensor_reads_zero_and_recovers(fmu):
    r = run_with_fault(fmu, fault_at=3.0, kind=2, clear_at=4.5)
    # a fault set at a communication point acts on the step that starts there
    dead = r[(r["time"] > 3.0 + 1e-9) & (r["time"] <= 4.5 + 1e-9)]
    assert np.all(dead["wheel_speed_measured"] == 0.0) and np.ptp(dead["wheel_pulse_count"]) == 0
    back = r[r["time"] > 4.5 + 1e-9]
    assert np.array_equal(back["wheel_speed_measured"], back["wheel_speed"])
    assert back["wheel_pulse_count"][0] > dead["wheel_pulse_count"][0] + 20   # the count jumps to the truth


def run_with_fault(fmu, fault_at, kind, clear_at=None):
    sc = scenario.load("calibration1")
    times, values = [0.0, fault_at], [0, kind]
    if clear_at is not None:
        times, values = times + [clear_at], values + [0]
    sc = replace(sc, stop_time=6.0, inputs={**sc.inputs, "fault_wheel_sensor": (times, values)})
    return simulation.simulate(sc, fmu, output_interval=0.01)


def test_brake_efficiency_zero_disables_the_service_brake_only():
    base = [(0.0, dict(slope=5.0, throttle=0.0, gear=0, brake=1.0, fault_brake_efficiency=0.0))]
    _, no_service, _ = simulate_in_process(base, stop=3.0)
    _, free, _ = simulate_in_process([(0.0, dict(slope=5.0, throttle=0.0, gear=0))], stop=3.0)
    assert [o["position"] for o in no_service] == [o["position"] for o in free]
    assert all(o["brake_torque"] == 0.0 for o in no_service)
    _, epb, _ = simulate_in_process([(0.0, dict(base[0][1], parking_brake=True))], stop=3.0)
    assert epb[-1]["brake_locked"] and abs(epb[-1]["position"]) < 0.01


def test_engine_derate_scales_the_torque(fmu):
    full = run(fmu, "calibration1", stop_time=0.5)
    derated = run(fmu, "calibration1", stop_time=0.5, fault_engine_torque=0.5)
    assert derated["engine_torque"][0] == pytest.approx(0.5 * full["engine_torque"][0], rel=1e-12)
    assert derated["vehicle_speed"][-1] < full["vehicle_speed"][-1]


# ---- against the oracle -------------------------------------------------------------------
ORACLE_CASE = dict(
    start=dict(engine_time_constant=0.2, brake_time_constant=0.15, gear_shift_time=0.4, engine_idle_speed=750.0,
               parking_brake_apply_time=0.6),
    oracle=dict(Te=0.2, Tb=0.15, Tshift=0.4, widle=750 * RPM, tEPB=0.6),
    changes=[(0.0, dict(slope=3.0, wind_speed=0.0, throttle=0.3, brake=0.0, gear=1, parking_brake=False,
                        fault_wheel_sensor=0, fault_brake_efficiency=1.0, fault_engine_torque=1.0)),
             (1.5, dict(throttle=0.0, brake=0.7)), (2.5, dict(gear=0, fault_engine_torque=0.6)),
             (3.0, dict(parking_brake=True, brake=0.0)), (4.0, dict(parking_brake=False, gear=-1, throttle=0.2)),
             (4.2, dict(fault_brake_efficiency=0.5))])


def test_ecu_signals_match_the_oracle():
    """Lags, a shift, the parking brake's ramp, brake and engine faults: speeds within 1e-4 of the
    oracle's tight-tolerance solution (relative to the peak), the engagement and gear exact."""
    c = ORACLE_CASE
    t_eval = np.round(np.arange(1, 601) * 0.01, 10)
    t_o, y_o, gears = Oracle(**c["oracle"]).simulate_schedule(t_eval, c["changes"])
    for compiled in (True, False):
        times, outs, states = simulate_in_process(c["changes"], stop=6.0, compiled=compiled, **c["start"])
        assert times == pytest.approx(t_o, abs=1e-12)
        ours = {MODEL_STATES[n]: np.array([s[n] for s in states]) for n in states[0] if n in MODEL_STATES}
        for name, scale in (("V", 1.0), ("we", 1.0), ("b_a", 1.0), ("tau_a", 1.0), ("theta", 1.0)):
            ref = y_o[:, STATES.index(name)]
            assert np.max(np.abs(ours[name] - ref)) < 1e-4 * max(np.max(np.abs(ref)), 1.0), name
        assert np.max(np.abs(ours["e"] - y_o[:, STATES.index("e")])) < 1e-9
        assert np.array_equal(np.array([o["gear_engaged"] for o in outs]), gears)


# ---- state save / restore and reset keep the known instants -----------------------------------
def test_pending_instants_survive_state_restore_and_reset(fmu, tmp_path):
    host = Host(extract(fmu, tmp_path))
    try:
        def start():
            host.initialize(slope=0.0, throttle=0.0, gear_shift_time=0.5, engine_idle_speed=750.0)

        def steps(n, **inputs):
            rows = []
            for _ in range(n):
                host.set(**inputs)
                assert host.step(0.01) == OK, host.messages
                rows.append(host.fmu.getReal(host.vr(["vehicle_speed", "engine_speed", "turbine_torque"]))
                            + host.fmu.getInteger(host.vr(["gear_engaged", "wheel_pulse_count"]))
                            + host.fmu.getBoolean(host.vr(["parking_brake_engaged"])))
            return rows
        start()
        steps(100)
        steps(10, gear=-1, parking_brake=True)                # shift and EPB ramp pending
        saved, t_saved = host.fmu.getFMUstate(), host.time
        data = host.fmu.serializeFMUstate(saved)
        first = steps(150, gear=-1, parking_brake=True)
        assert first[0][3] == 0 and first[-1][3] == -1 and first[-1][5]   # engaged, applied
        host.fmu.setFMUstate(saved)
        host.time = t_saved
        assert steps(150, gear=-1, parking_brake=True) == first
        host.fmu.setFMUstate(host.fmu.deSerializeFMUstate(data))
        host.time = t_saved
        assert steps(150, gear=-1, parking_brake=True) == first
        host.fmu.freeFMUstate(saved)
        host.reset()
        start()
        fresh = steps(100)
        host.reset()
        start()
        assert steps(100) == fresh
    finally:
        host.free()


# ---- bad input ------------------------------------------------------------------------------
@pytest.mark.parametrize("name, value, message", [
    ("parking_brake", 2, "parking_brake = 2 is not a Boolean"),
    ("fault_wheel_sensor", 3, "fault_wheel_sensor = 3 is outside the allowed range [0, 2]"),
    ("fault_brake_efficiency", 1.5, "fault_brake_efficiency = 1.5 is outside the allowed range [0.0, 1.0]"),
    ("gear_shift_time", -0.1, "gear_shift_time = -0.1 is outside the allowed range [0.0, 3.0] s"),
])
def test_bad_ecu_values_are_refused_and_the_instance_goes_on(fmu, tmp_path, name, value, message):
    """A value outside its variable's set is refused with an error message naming it and its range
    (the plants' contract, docs/reliability.md: the setter's status stays fmi2OK, the next step is
    refused); a refused parameter keeps its valid value; the run goes on; through both FMUs."""
    from fmi_host import DISCARD
    host = Host(extract(fmu, tmp_path))
    try:
        var = host.vars[name]
        setter = {"Boolean": "setBoolean", "Integer": "setInteger", "Real": "setReal"}[var.type]
        host.fmu.setupExperiment(startTime=0.0)
        host.fmu.enterInitializationMode()
        if var.causality == "input":
            host.fmu.exitInitializationMode()
        host.call(setter, [var.valueReference], [value])
        assert any(message in m for m in host.errors()), host.messages
        if var.causality == "input":
            assert host.step() == DISCARD
            start = False if var.type == "Boolean" else (int if var.type == "Integer" else float)(var.start)
            host.set(**{name: start})
        else:
            host.set(**{name: float(var.start)})
            host.fmu.exitInitializationMode()
        assert host.step() == OK and host.step() == OK
    finally:
        host.free()
