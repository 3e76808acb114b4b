"""The reference ECU v2 (fmu_src/parking_controller/ecu.py) in process, on scripted sensor signals:
its start outputs, the wait for the gear, and each check of the safety monitor: the fault it
raises, the safe state (throttle 0, full brake, parking brake, N) and that it stays latched.
Closed-loop behaviour (the plant's realism, the parking brake at the end, faults injected into
the plant) is tested in tests/test_sil.py."""
import math

import pytest

from parking_controller.ecu import ReferenceEcu
from parking_controller.law import DRIVE, HOLD, RELEASE
from parking_controller.variables import DEFAULTS, FAULTS, OUTPUTS

DT = 0.01
R, Z = DEFAULTS["wheel_radius"], DEFAULTS["wheel_pulses_per_revolution"]
PULSE = 2.0 * math.pi * R / Z
SLOPE_ACCEL = 9.81 * math.sin(math.radians(6.0))


def ecu(**values):
    return ReferenceEcu({**DEFAULTS, **values})


def sensors(count=0, wheel_speed=0.0, accel=SLOPE_ACCEL, gear=0, locked=False, epb=False):
    return {"wheel_pulse_count": count, "wheel_speed_measured": wheel_speed, "acceleration_measured": accel,
            "gear_engaged": gear, "brake_locked": locked, "parking_brake_engaged": epb}


def held_until_drive(e, gear, accel=SLOPE_ACCEL):
    """Hold at rest (brake locked, gear engaged) until the law releases; then let the brake off
    with the car still; returns the number of steps taken."""
    for k in range(1000):
        out = e.step(DT, sensors(gear=gear, locked=e.law.phase == HOLD, accel=accel))
        if e.law.phase != HOLD:
            return k
    raise AssertionError("never released")


def assert_safe_state(out, code, gear=0, holding=False):
    """The safe state of fault `code`; `holding`: the drive may hold the car against the slope
    (throttle up to hold_throttle_max) until the parking brake is engaged."""
    assert out["fault"] == code, FAULTS.get(out["fault"])
    assert (out["brake"], out["gear"], out["parking_brake"], out["done"]) == (1.0, gear, True, False)
    if holding:
        assert 0.0 <= out["throttle"] <= DEFAULTS["hold_throttle_max"]
    else:
        assert out["throttle"] == 0.0


def test_start_outputs_are_the_final_ones_of_initialization():
    e = ecu(leg_1_distance=2.0)
    out = e.outputs()
    assert {v.name for v in OUTPUTS} == set(out)
    assert (out["throttle"], out["brake"], out["gear"], out["parking_brake"], out["done"], out["fault"]) == \
        (0.0, DEFAULTS["hold_brake"], 1, False, False, 0)


def test_hold_waits_for_the_gear_to_engage():
    e = ecu(leg_1_distance=-2.0)
    for _ in range(300):                               # 3 s at rest, far beyond settle_time: gear not in
        out = e.step(DT, sensors(gear=0, locked=True))
    assert out["phase"] == HOLD and out["gear"] == -1 and out["brake"] == DEFAULTS["hold_brake"]
    steps = held_until_drive(e, gear=-1)
    assert steps * DT == pytest.approx(DEFAULTS["settle_time"], abs=2 * DT)
    assert e.law.phase == RELEASE and e.fault == 0


@pytest.mark.parametrize("leg", [2.0, -2.0])
def test_travel_against_the_leg_beyond_the_limit_is_a_latched_fault(leg):
    """The car rolls back (its pulses count against the leg) with the brake released: fault 1 once
    the odometry has gone monitor_reverse_distance back, then the safe state, whatever follows.
    The car faces uphill for the D leg, downhill for the R leg (gravity rolls it against the leg):
    the accelerometer reads s (g sin 6 deg - 1 m/s2), the tires pushing along the gear."""
    s = 1 if leg > 0 else -1
    e = ecu(leg_1_distance=leg)
    held_until_drive(e, gear=s, accel=s * SLOPE_ACCEL)
    count, v, x, out = 0, 0.0, 0.0, None
    for k in range(300):
        v = min(v + 1.0 * DT, 0.8)                  # backwards, accelerating
        x += v * DT
        count = -s * math.floor(x / PULSE)
        wheel = -s * v / R if v >= DEFAULTS["wheel_speed_sensor_min_speed"] else 0.0
        out = e.step(DT, sensors(count, wheel, accel=s * (SLOPE_ACCEL - 1.0), gear=s))
        if out["fault"]:
            break
    assert_safe_state(out, 1, gear=s, holding=True)  # the leg's gear stays in: the drive opposes the roll
    assert x < DEFAULTS["monitor_reverse_distance"] + 2 * PULSE
    for _ in range(100):                             # latched: at rest again, still the safe state
        out = e.step(DT, sensors(count, 0.0, gear=s, locked=True, epb=True))
    assert_safe_state(out, 1, gear=s)


def test_overspeed_is_a_fault():
    e = ecu(leg_1_distance=20.0, cruise_speed=5.0)
    held_until_drive(e, gear=1)
    x, out = 0.0, None
    limit = (5.0 + DEFAULTS["monitor_overspeed"]) / 3.6
    for k in range(2000):
        v = min(0.2 + 0.02 * k, 3.0)                 # the car speeds up whatever the ECU does
        x += v * DT
        out = e.step(DT, sensors(math.floor(x / PULSE), v / R, accel=SLOPE_ACCEL + 2.0, gear=1))
        if out["fault"]:
            break
    assert_safe_state(out, 2)
    assert limit < v < limit + 0.05


def test_pulses_that_stop_while_the_sensor_reports_a_speed_are_a_sensor_fault():
    """A frozen sensor: the count stops while the speed reads 1 m/s: fault within two pulse
    periods + 0.1 s."""
    e = ecu(leg_1_distance=20.0)
    held_until_drive(e, gear=1)
    x, out, frozen_at = 0.0, None, None
    for k in range(1000):
        x += 1.0 * DT
        count = math.floor(min(x, 1.0) / PULSE)         # the count freezes at 1 m
        if x >= 1.0 and frozen_at is None:
            frozen_at = k
        out = e.step(DT, sensors(count, 1.0 / R, gear=1))
        if out["fault"]:
            break
    assert_safe_state(out, 4)
    assert (k - frozen_at) * DT <= 2 * PULSE / 1.0 + 0.1 + 2 * DT


def test_a_count_jump_is_a_sensor_fault():
    """A glitch mid-leg: the count from 80 to 0 and the speed to 0 in one step."""
    e = ecu(leg_1_distance=20.0)
    held_until_drive(e, gear=1)
    x = 0.0
    for k in range(220):
        x += 1.0 * DT
        assert e.step(DT, sensors(math.floor(x / PULSE), 1.0 / R, gear=1))["fault"] == 0
    assert_safe_state(e.step(DT, sensors(0, 0.0, gear=1)), 4)


def test_motion_without_pulses_is_a_fault():
    """A dead sensor (speed 0, the count kept) before the start: the accelerometer says the car goes
    (1 m/s2 more than at rest), the sensor says nothing: fault 5 once the integrated speed passes
    monitor_motion_speed."""
    e = ecu(leg_1_distance=2.0)
    held_until_drive(e, gear=1)
    for k in range(200):
        out = e.step(DT, sensors(0, 0.0, accel=SLOPE_ACCEL + 1.0, gear=1))
        if out["fault"]:
            break
    assert_safe_state(out, 5)
    assert (k + 1) * DT == pytest.approx(DEFAULTS["monitor_motion_speed"] / 1.0, abs=2 * DT)


def test_a_start_that_never_goes_times_out():
    e = ecu(leg_1_distance=2.0)
    held_until_drive(e, gear=1)
    for k in range(2000):
        out = e.step(DT, sensors(0, 0.0, gear=1, locked=True))    # the car never moves
        if out["fault"]:
            break
    assert_safe_state(out, 6)
    assert k * DT == pytest.approx(DEFAULTS["monitor_start_timeout"], abs=2 * DT)


def test_the_drive_phase_is_reached_on_healthy_signals():
    """Sanity of the scripted signals above: a car that moves as asked reaches DRIVE, no fault."""
    e = ecu(leg_1_distance=2.0)
    held_until_drive(e, gear=1)
    x = 0.0
    for k in range(100):
        v = 0.3 * min(1.0, k / 50)
        x += v * DT
        wheel = v / R if v >= 0.1 else 0.0
        out = e.step(DT, sensors(math.floor(x / PULSE), wheel, gear=1))
    assert out["phase"] == DRIVE and out["fault"] == 0 and out["throttle"] + out["brake"] > 0.0


def test_state_round_trip_replays():
    e = ecu(leg_1_distance=2.0)
    held_until_drive(e, gear=1)
    snap = e.snapshot()
    import copy
    import json
    snap = json.loads(json.dumps(snap))              # what the FMU state carries
    a = [e.step(DT, sensors(k // 5, 0.3 / R, gear=1)) for k in range(50)]
    other = ecu(leg_1_distance=2.0)
    other.restore(copy.deepcopy(snap))
    b = [other.step(DT, sensors(k // 5, 0.3 / R, gear=1)) for k in range(50)]
    assert a == b
    with pytest.raises(ValueError):
        other.restore({**snap, "extra": 1})
