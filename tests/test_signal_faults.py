"""The signal faults of the fmpy master (test_harness/sil/faults.py), on a scripted signal: each
kind delivers what its definition says, from its time on and for its duration; values stay in
the receiver's range (a counter wraps modulo 2^32, a gear is clamped); refused faults name the
problem. The closed-loop effect of each fault is tested through the campaign
(tests/test_campaign.py)."""
from dataclasses import dataclass
import math

import pytest

from test_harness.sil.faults import INT32_MAX, INT32_MIN, Injector, SignalFault, wrap_int32

CONNECTIONS = [("vehicle", "wheel_pulse_count", "controller", "wheel_pulse_count"),
               ("controller", "brake", "vehicle", "brake"),
               ("controller", "gear", "vehicle", "gear"),
               ("vehicle", "brake_locked", "controller", "brake_locked")]


@dataclass
class Var:
    type: str
    min: object = None
    max: object = None


VARIABLES = {"controller": {"wheel_pulse_count": Var("Integer", "-2147483648", "2147483647"),
                            "brake_locked": Var("Boolean")},
             "vehicle": {"brake": Var("Real", "0", "1"), "gear": Var("Integer", "-1", "1")}}
H = 0.01


def delivered(fault, signal, values, component="vehicle", name="brake"):
    """What the input gets at t = k h of values[k] sent."""
    inj = Injector([fault], CONNECTIONS, VARIABLES)
    return [inj.deliver(component, name, k * H, v) for k, v in enumerate(values)]


RAMP = [0.1 * k for k in range(10)]


def test_stuck_holds_the_last_value_before_its_time_for_its_duration():
    got = delivered(SignalFault("vehicle.brake", "stuck", 0.03, duration=0.04), "brake", RAMP)
    assert got[:3] == pytest.approx(RAMP[:3])
    assert got[3:7] == pytest.approx([RAMP[2]] * 4)          # the value it had at t = 0.02
    assert got[7:] == pytest.approx(RAMP[7:])                # healthy again after 0.04 s


def test_zero_offset_scale_and_the_receivers_range():
    assert delivered(SignalFault("vehicle.brake", "zero", 0.05), "brake", RAMP)[5:] == [0] * 5
    off = delivered(SignalFault("vehicle.brake", "offset", 0.0, value=0.25), "brake", RAMP)
    assert off == pytest.approx([min(1.0, b + 0.25) for b in RAMP])        # clamped at the brake's 1
    sc = delivered(SignalFault("vehicle.brake", "scale", 0.0, value=0.5), "brake", RAMP)
    assert sc == pytest.approx([0.5 * b for b in RAMP])
    gear = delivered(SignalFault("vehicle.gear", "offset", 0.0, value=1.0), "gear", [1, 0, -1], name="gear")
    assert gear == [1, 1, 0]                                                # clamped to [-1, 1]
    inverted = delivered(SignalFault("vehicle.gear", "scale", 0.0, value=-1.0), "gear", [1, 0, -1], name="gear")
    assert inverted == [-1, 0, 1]


def test_a_counter_wraps_modulo_2_to_the_32():
    counts = [INT32_MAX - 2 + k for k in range(5)]
    got = delivered(SignalFault("controller.wheel_pulse_count", "offset", 0.0, value=1.0), "count", counts,
                    "controller", "wheel_pulse_count")
    assert got == [INT32_MAX - 1, INT32_MAX, INT32_MIN, INT32_MIN + 1, INT32_MIN + 2]
    assert wrap_int32(INT32_MAX + 1) == INT32_MIN and wrap_int32(INT32_MIN - 1) == INT32_MAX
    doubled = delivered(SignalFault("controller.wheel_pulse_count", "scale", 0.0, value=2.0), "count",
                        [0, 3, -5], "controller", "wheel_pulse_count")
    assert doubled == [0, 6, -10]


def test_delay_delivers_the_value_sent_that_long_before():
    got = delivered(SignalFault("vehicle.brake", "delay", 0.0, value=0.03), "brake", RAMP)
    assert got == pytest.approx([RAMP[max(0, k - 3)] for k in range(10)])
    # setting in later: the last value is held until the late stream passes it (no going back)
    late = delivered(SignalFault("vehicle.brake", "delay", 0.05, value=0.03), "brake", RAMP)
    assert late == pytest.approx(RAMP[:5] + [RAMP[4]] * 3 + [RAMP[5], RAMP[6]])


def test_drop_and_glitch_are_seeded_and_keep_their_probability():
    values = [float(k % 7) / 7.0 for k in range(4000)]
    a = delivered(SignalFault("vehicle.brake", "drop", 0.0, value=0.3, seed=4), "brake", values)
    assert a == delivered(SignalFault("vehicle.brake", "drop", 0.0, value=0.3, seed=4), "brake", values)
    lost = sum(1 for k in range(1, 4000) if a[k] != values[k])
    assert all(a[k] in (values[k], a[k - 1]) for k in range(1, 4000))      # the new value or the last one
    assert 0.3 * 4000 * 0.75 < lost < 0.3 * 4000 * 1.1                     # 6/7 of the drops show
    flags = [k % 2 == 0 for k in range(4000)]
    g = delivered(SignalFault("controller.brake_locked", "glitch", 0.0, value=0.1, seed=1), "flag", flags,
                  "controller", "brake_locked")
    toggled = sum(x != y for x, y in zip(g, flags))
    assert 300 < toggled < 500 and all(isinstance(x, bool) for x in g)


def test_bad_faults_are_refused_with_the_problem_named():
    with pytest.raises(ValueError, match="unknown kind 'frozen'"):
        SignalFault("vehicle.brake", "frozen", 1.0)
    with pytest.raises(ValueError, match="COMPONENT.INPUT"):
        SignalFault("brake", "zero", 1.0)
    with pytest.raises(ValueError, match="probability"):
        SignalFault("vehicle.brake", "drop", 1.0, value=1.5)
    with pytest.raises(ValueError, match="delay must be > 0"):
        SignalFault("vehicle.brake", "delay", 1.0, value=0.0)
    with pytest.raises(ValueError, match="finite"):
        SignalFault("vehicle.brake", "offset", math.nan)
    with pytest.raises(ValueError, match="not a connected input.*vehicle.brake"):
        Injector([SignalFault("vehicle.throttle", "zero", 1.0)], CONNECTIONS, VARIABLES)
    with pytest.raises(ValueError, match="does not apply to a Boolean"):
        Injector([SignalFault("controller.brake_locked", "scale", 1.0, value=2.0)], CONNECTIONS, VARIABLES)
