"""The parking extension (docs/model.md, "Parking": brake, gear selector, idle governor) through
the FMU: every tested case there, the shipped parking scenarios and the independent oracle. Each
test asserts physical facts."""
import math
from dataclasses import replace

import numpy as np
import pytest

from oracle import RPM, Oracle
from test_harness.run import scenario, simulation

R = 0.4064              # wheel radius [m]
J_EQ = 200.258          # driveline inertia reduced to the wheels [kg m^2] (docs/model.md, "Gearbox...")
G = 9.81


def run(fmu, name, stop_time=None, **values):
    sc = scenario.load(name).with_values(**values)
    if stop_time is not None:
        sc = replace(sc, stop_time=stop_time)
    return simulation.simulate(sc, fmu, output_interval=0.01)


def after(r, t):
    return r[r["time"] >= t - 1e-9]


# ---- the tested cases of docs/model.md, "Parking" --------------------------------------------
def test_brake_holds_on_15_degrees_with_the_engine_idling(fmu):
    """15 deg uphill, D, throttle 0, governor 750 rpm, brake 0.5 from t = 0: the car stays put."""
    r = run(fmu, "park_hold_15deg")
    assert r["time"][-1] == pytest.approx(60.0)
    assert np.max(np.abs(r["position"])) < 0.01                    # drift under 1 cm in 60 s
    late = after(r, 10.0)
    assert np.all(late["brake_locked"])                              # held after the first moments
    assert np.ptp(late["position"]) < 1e-5                           # and no creep at all
    assert np.max(np.abs(late["vehicle_speed"])) < 1e-5
    # the engine idles a little below 750 rpm (a proportional governor under load) ...
    assert 700.0 < late["engine_speed"].min() <= late["engine_speed"].max() < 750.0
    assert np.all(late["throttle_effective"] > 0.0) and np.all(late["throttle_effective"] < 1.0)
    # ... against the stalled torque converter, whose turbine torque the brake takes
    assert np.max(np.abs(late["turbine_speed"])) < 0.01
    assert np.all(late["impeller_torque"] > 0.0)
    assert not late["engine_stalled"].any()
    # statics: with the wheels at rest the brake balances the slope and the converter's torque
    slope_torque = R * 1500.0 * G * math.sin(math.radians(15.0))
    expected = slope_torque - 8.0 * late["turbine_torque"][-1]
    assert late["brake_torque"][-1] == pytest.approx(expected, rel=2e-3)


def test_weak_brake_cannot_hold_and_the_car_rolls_back_slowed(fmu):
    """15 deg, D, no governor, brake 0.2: T_B = 800 N.m < r m g sin(beta) = 1548 N.m."""
    braked = run(fmu, "park_hold_15deg", stop_time=8.0, engine_idle_speed=0.0, brake=0.2)
    free = run(fmu, "park_hold_15deg", stop_time=8.0, engine_idle_speed=0.0, brake=0.0)
    assert braked["position"][-1] < -1.0 and braked["vehicle_speed"][-1] < -0.5      # rolls back
    assert free["vehicle_speed"][-1] < braked["vehicle_speed"][-1]                     # slowed by T_B
    sliding = after(braked, 2.0)
    assert not sliding["brake_locked"].any()
    assert np.all(sliding["brake_torque"] == pytest.approx(800.0))   # opposes the backward spin
    assert braked["engine_stalled"][-1]                              # no governor: the engine dies


def test_reverse_on_flat_ground_drives_backwards(fmu):
    r = run(fmu, "park_hold_15deg", stop_time=10.0, slope=0.0, brake=0.0, gear=-1, throttle=0.3)
    assert r["vehicle_speed"][-1] < -2.0 and r["position"][-1] < -5.0
    assert np.all(np.diff(r["position"]) <= 1e-9)                    # never forward
    assert np.all(r["wheel_speed"][1:] < 0.0)
    # in R the turbine turns forwards while the wheels turn backwards: w_T = -g_R g_d w_w
    assert np.allclose(r["turbine_speed"] * RPM, -2.0 * 4.0 * r["wheel_speed"], rtol=1e-12)


def test_neutral_full_throttle_revs_the_engine_and_the_car_stays(fmu):
    r = run(fmu, "park_hold_15deg", stop_time=5.0, slope=0.0, brake=0.0, gear=0, throttle=1.0,
            engine_idle_speed=0.0)
    assert r["engine_speed"][-1] > 6000.0                            # up to the fade above 6000 rpm
    assert np.all(np.abs(r["position"]) < 1e-9) and np.all(np.abs(r["vehicle_speed"]) < 1e-9)
    assert np.all(r["impeller_torque"] == 0.0) and np.all(r["turbine_torque"] == 0.0)
    assert np.all(r["turbine_speed"] == r["engine_speed"]) and np.all(r["speed_ratio"] == 1.0)


def test_brake_stops_from_20_kmh_and_holds(fmu):
    r = run(fmu, "park_hold_15deg", stop_time=10.0, slope=0.0, throttle=0.0, brake=0.5,
            engine_idle_speed=0.0, initial_speed=20 / 3.6)
    stopped = r["time"][np.argmax(r["brake_locked"])]
    assert 0.0 < stopped < 5.0
    assert np.all(after(r, stopped + 0.1)["brake_locked"])
    # held wheels: the body rings on the tire carcass springs (about 3.7 Hz) and settles
    assert np.max(np.abs(after(r, stopped + 5.0)["vehicle_speed"])) < 1e-4
    assert np.ptp(after(r, 9.0)["position"]) < 1e-4
    # the brake decelerates the car and its driveline inertia J_eq / r^2; drag, rolling
    # resistance and the converter only shorten the distance
    v0, force = 20 / 3.6, 0.5 * 4000.0 / R
    analytic = 0.5 * (1500.0 + J_EQ / R ** 2) * v0 ** 2 / force
    distance = r["position"][-1]
    assert 0.9 * analytic < distance < analytic


# ---- the further cases ----------------------------------------------------------------
def test_downhill_stop_from_30_kmh(fmu):
    r = run(fmu, "park_downhill_stop")
    held = after(r, 12.0)                  # stopped at about 6.4 s, then rings on the tires
    assert r["vehicle_speed"][0] == pytest.approx(30 / 3.6)
    assert np.all(held["brake_locked"]) and np.max(np.abs(held["vehicle_speed"])) < 1e-4
    assert np.ptp(held["position"]) < 1e-4
    braking = r[(r["time"] > 1.1) & ~r["brake_locked"]]
    assert np.all(braking["brake_torque"] == pytest.approx(-2800.0))   # sliding: -T_B
    stop = r["time"][np.argmax(r["brake_locked"] & (r["time"] > 1.1))]
    # once stopped it only rocks on the tire carcass springs, it does not roll back
    assert np.all(np.abs(after(r, stop)["position"] - r["position"][-1]) < 0.01)


def test_hill_start_on_12_degrees_rolls_back_only_a_little(fmu):
    r = run(fmu, "park_hill_start_12deg")
    start = after(r, 2.0)
    rollback = start["position"][0] - start["position"].min()
    assert 0.0 < rollback < 0.05                                       # measured: about 3 mm
    assert r["vehicle_speed_kmh"][-1] > 5.0 and r["position"][-1] > 5.0
    assert np.all(r[r["time"] < 1.99]["brake_locked"][50:])


def test_gear_changes_while_moving(fmu):
    r = run(fmu, "park_gear_change")
    neutral = r[(r["time"] > 3.0 + 1e-9) & (r["time"] < 5.0 - 1e-9)]
    assert np.all(neutral["impeller_torque"] == 0.0) and np.all(neutral["turbine_torque"] == 0.0)
    assert np.all(neutral["turbine_speed"] == neutral["engine_speed"])
    coasting = neutral[neutral["time"] > 3.5]     # after the tire carcass has stopped ringing
    assert np.all(np.diff(coasting["vehicle_speed"]) < 0.0)            # only resistances act
    assert np.all(coasting["acceleration"] > -0.3)
    # in N without throttle nothing loads the engine (no engine friction, docs/model.md; the governor acts only
    # below 750 rpm): it keeps its speed
    assert np.ptp(neutral["engine_speed"]) < 1e-6 * neutral["engine_speed"][0]
    assert neutral["engine_speed"][0] > 750.0
    forward_in_r = r[(r["time"] > 5.0 + 1e-9) & (r["vehicle_speed"] > 0.0)]
    assert len(forward_in_r) > 10
    assert np.all(forward_in_r["speed_ratio"] < 0.0)                   # turbine turned backwards
    assert np.all(forward_in_r["acceleration"] < coasting["acceleration"].min())  # brakes harder
    assert r["vehicle_speed"][-1] < -1.0                               # then drives backwards


def test_engine_stalls_with_the_brake_on_and_no_governor(fmu):
    r = run(fmu, "park_hold_15deg", stop_time=20.0, engine_idle_speed=0.0)
    # below the stall speed the torque fades out and the stalled converter (tau_I ~ w_e^2) spins
    # the engine down towards 0
    assert np.all(after(r, 5.0)["engine_stalled"]) and r["engine_speed"][-1] < 20.0
    assert np.all(np.diff(r["engine_speed"]) <= 0.0) and np.all(r["engine_speed"] >= 0.0)
    assert np.all(after(r, 10.0)["brake_locked"])
    assert np.max(np.abs(r["position"])) < 0.01                        # the brake alone holds it
    assert np.all(after(r, 10.0)["throttle_effective"] == 0.0)


def test_neutral_roll_back_is_free_of_the_drivetrain(fmu):
    r = run(fmu, "park_neutral_rollback")
    rolling = after(r, 3.0)                # released at 2 s; the carcass springs settle first
    assert np.all(rolling["vehicle_speed"] < 0.0)
    assert np.all(rolling["brake_torque"] == 0.0) and np.all(rolling["impeller_torque"] == 0.0)
    # nothing but gravity, rolling resistance and drag: m_eff a = -m g sin(beta) + resistances
    m_eff = 1500.0 + J_EQ / R ** 2
    limit = -1500.0 * G * math.sin(math.radians(10.0)) / m_eff
    assert np.all(rolling["acceleration"] > limit)                     # resistances slow it
    assert np.all(rolling["acceleration"] < 0.8 * limit)
    assert np.all(r["engine_speed"] == 800.0)        # decoupled, unloaded, above the idle target


def test_reverse_scenario_stops_and_holds(fmu):
    r = run(fmu, "park_reverse_flat")
    held = after(r, 13.0)                  # stopped at about 7.7 s, then rings on the tires
    assert r["position"][-1] < -0.5
    assert np.all(held["brake_locked"]) and np.ptp(held["position"]) < 1e-4


# ---- the independent oracle -------------------------------------------------------------------
ORACLE_CASES = {
    "brake_from_20": (dict(initial_speed=20 / 3.6), dict(V0=20 / 3.6), dict(slope=0.0, brake=0.5)),
    "reverse": ({}, {}, dict(slope=0.0, throttle=0.3, gear=-1)),
    "hold_governed": (dict(engine_idle_speed=750.0), dict(widle=750 * RPM), dict(brake=0.5)),
    "weak_brake": ({}, {}, dict(brake=0.2)),
    "neutral": ({}, {}, dict(slope=0.0, throttle=1.0, gear=0)),
}


@pytest.mark.parametrize("case", ORACLE_CASES)
def test_parking_physics_agrees_with_the_oracle(fmu, case):
    fmu_values, oracle_values, inputs = ORACLE_CASES[case]
    inputs = dict(dict(slope=15.0, throttle=0.0, brake=0.0, gear=1), **inputs)
    r = run(fmu, "park_hold_15deg", stop_time=5.0, **{"engine_idle_speed": 0.0, **fmu_values, **inputs})
    t, y = Oracle(**oracle_values).simulate(r["time"], slope_deg=inputs["slope"],
                                            throttle=inputs["throttle"], brake=inputs["brake"],
                                            gear=inputs["gear"])
    speed_scale = max(np.max(np.abs(y[:, 2])), 1.0)
    assert np.max(np.abs(r["vehicle_speed"] - y[:, 2])) < 1e-4 * speed_scale
    assert np.max(np.abs(r["position"] - y[:, 3])) < 1e-4
    # engine speed pointwise; in N at full throttle the integrator steps over the kink of the
    # torque fade at 6000 rpm without locating it, which costs 1.1e-4 there at rtol 1e-6
    tol = 2e-4 if case == "neutral" else 1e-4
    assert np.max(np.abs(r["engine_speed"] * RPM - y[:, 0]) / np.maximum(y[:, 0], 1.0)) < tol
