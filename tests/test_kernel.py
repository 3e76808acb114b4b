"""The compiled kernel against the Python reference it mirrors (model.py, integrator.py)."""
import math
import random

import pytest

from vehicle4wd import Simulator, Vehicle4WDModel, kernel
from vehicle4wd.engine import RPM

pytestmark = pytest.mark.skipif(not kernel.available(), reason="no compiled kernel on this platform")


def random_cases(n, seed, model):
    """(state, inputs, load-loop seed) for `model`'s state layout; every fourth state has the
    wheels near rest, where the brake's stick branch acts; the inputs cover every gear, the parking
    brake, each sensor fault on each wheel, partial brake and engine faults, steering requests and the
    stuck steering; the planar states are 0 (straight ahead, heading uphill) or anywhere; each case
    ends with the load-loop seed, a steering command and a rate-limit rate."""
    rng = random.Random(seed)
    for i in range(n):
        wheel = rng.uniform(-0.02, 0.02) if i % 4 == 0 else rng.uniform(-20, 60)
        extra = {"engine_torque_lagged": rng.uniform(-50, 400), "brake_lagged": rng.uniform(0, 1),
                 "wheel_angle": rng.uniform(-300, 300), "parking_brake_engagement": rng.choice([0.0, 1.0, rng.random()]),
                 "steering_angle": rng.choice([0.0, rng.uniform(-1.0, 1.0)]), "x_position": rng.uniform(-50, 50),
                 "y_position": rng.uniform(-50, 50), "yaw": rng.choice([0.0, rng.uniform(-7.0, 7.0)]),
                 "wheel_angle_difference_front": rng.uniform(-20, 20), "wheel_angle_difference_rear": rng.uniform(-20, 20)}
        yield ([rng.uniform(0, 6500) * RPM, wheel, rng.uniform(-8, 20), rng.uniform(-5, 50),
                rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03)] + [extra[n] for n in model.state_names[6:]],
               (rng.uniform(-30, 30), rng.uniform(-15, 15), rng.uniform(0, 1), rng.choice([0.0, rng.uniform(0, 1)]),
                rng.choice([-1, 0, 1]), rng.choice([False, True]), rng.choice([0, 1, 2]),
                rng.choice([1.0, rng.uniform(0, 1)]), rng.choice([1.0, rng.uniform(0, 1)]), rng.uniform(-60, 60),
                rng.choice([0, 1]), rng.choice([0, 1, 2, 3, 4])), rng.uniform(-5, 5), rng.uniform(-0.6, 0.6),
               rng.choice([0.0, rng.uniform(-0.5, 0.5)]))


@pytest.mark.parametrize("overrides", [{}, {"mass": 1800.0}, {"cg_height": 2.5}, {"wheels_per_axle": 3},
                                       {"engine_idle_speed": 750.0, "brake_max_torque": 6000.0,
                                        "reverse_gear_ratio": 3.1},
                                       {"engine_time_constant": 0.2, "brake_time_constant": 0.15,
                                        "accelerometer_bias": 0.3, "wheel_pulses_per_revolution": 48,
                                        "wheel_speed_sensor_min_speed": 1.5, "parking_brake_max_torque": 3000.0},
                                       {"brake_time_constant": 0.3}, {"engine_time_constant": 0.5},
                                       {"steering_time_constant": 0.3, "track_width": 2.1, "yaw_radius_of_gyration": 2.2,
                                        "max_steering_angle": 50.0, "steering_ratio": 13.0},
                                       {"steering_rate_max": 300.0, "wheels_per_axle": 1, "cg_height": 1.5}])
def test_evaluate_matches_python(overrides):
    model = Vehicle4WDModel(**overrides)
    for y, inputs, guess, command, rate in random_cases(400, len(overrides) + 7, model):
        model.set_inputs(*inputs)
        model.set_sensor_fault(inputs[6], inputs[11], [(17 + j, 2.5 - j) for j in range(5)])
        model.steering_command, model.steering_rate = command, rate
        compiled = kernel.CompiledSimulator(model)
        compiled._s.hold_count, compiled._s.hold_speed = 17, 2.5
        for j in range(4):
            compiled._s.hold_wheel[j][0], compiled._s.hold_wheel[j][1] = 18 + j, 1.5 - j
        compiled._s.steer_cmd, compiled._s.steer_rate = command, rate
        d_c, out_c = compiled.evaluate(y, guess)
        d_p, diag = model.evaluate(y, guess)
        out_p = model.output_values(y, diag)
        assert d_c == pytest.approx(d_p, rel=1e-12, abs=1e-12)
        assert out_c == pytest.approx([float(x) for x in out_p], rel=1e-12, abs=1e-9)


PARKING = [(0.0, (15.0, 0.0, 0.0, 0.5, 1)), (2.0, (15.0, 0.0, 0.3, 0.0, 1)), (3.5, (0.0, 0.0, 0.0, 0.0, 0)),
           (4.5, (0.0, 0.0, 0.2, 0.0, -1)), (5.5, (0.0, 0.0, 0.0, 0.8, -1))]


# the ECU signals' branches: (start values, [(time, inputs)]), inputs in parameters.INPUTS order
def _inputs(slope=0.0, throttle=0.0, brake=0.0, gear=1, epb=False, sensor=0, efficiency=1.0, engine=1.0, steer=0.0,
            stuck=0, wheel=0):
    return (slope, 0.0, throttle, brake, gear, epb, sensor, efficiency, engine, steer, stuck, wheel)


def _steer(steer, stuck=0, sensor=0, wheel=0, slope=0.0, gear=1, throttle=0.1):
    return _inputs(slope=slope, throttle=throttle, gear=gear, steer=steer, stuck=stuck, sensor=sensor, wheel=wheel)


IDLE = {"engine_idle_speed": 750.0}
# the planar motion's branches: the rate limit's kinks (one reversed mid-ramp, one clamped at full
# lock), the lag, the dead time with several requests pending, the stuck actuator, the wheel-sensor
# fault on single wheels, reversing at full lock, turns on a slope heading into each quadrant
PLANAR_CASES = {
    "steering rate limit": (IDLE, [(0.0, _steer(0.0)), (0.5, _steer(30.0)), (1.3, _steer(-20.0)),
                                   (2.97, _steer(60.0, sensor=1, wheel=2)), (4.0, _steer(10.0, sensor=2, wheel=3))]),
    "steering lag": ({**IDLE, "steering_time_constant": 0.2},
                     [(0.0, _steer(5.0)), (0.4, _steer(-30.0)), (2.0, _steer(12.0, sensor=1, wheel=4))]),
    "steering dead time": ({**IDLE, "steering_dead_time": 0.2},
                           [(0.0, _steer(-10.0)), (0.5, _steer(30.0)), (0.55, _steer(25.0)), (0.62, _steer(-5.0)),
                            (2.0, _steer(35.0, sensor=1, wheel=1)), (2.1, _steer(35.0, stuck=1)), (3.0, _steer(0.0))]),
    "steering stuck": (IDLE, [(0.0, _steer(0.0)), (0.5, _steer(30.0)), (1.0, _steer(30.0, stuck=1)),
                              (1.5, _steer(-30.0, stuck=1)), (2.5, _steer(-30.0))]),
    "reversing at full lock": (IDLE, [(0.0, _steer(60.0, gear=-1, throttle=0.2, slope=8.0))]),
    **{f"turn on a slope heading {yaw:g} deg": ({**IDLE, "initial_yaw": yaw},
                                                 [(0.0, _steer(0.0, slope=15.0, throttle=0.25)),
                                                  (0.3, _steer(25.0, slope=15.0, throttle=0.25))])
       for yaw in (45.0, 135.0, -135.0, -45.0)},
}


ECU_CASES = {
    "lags": ({"engine_time_constant": 0.2, "brake_time_constant": 0.15, "engine_idle_speed": 750.0},
             [(0.0, _inputs(throttle=0.3)), (2.0, _inputs(brake=1.0)), (3.3, _inputs(throttle=0.2, brake=0.3))]),
    "shifting": ({"gear_shift_time": 0.5, "engine_idle_speed": 750.0},
                 [(0.0, _inputs(throttle=0.2)), (1.0, _inputs(gear=-1)), (1.2, _inputs(gear=1)),
                  (2.5, _inputs(gear=0)), (3.23, _inputs(gear=-1, throttle=0.1))]),
    "parking brake": ({"parking_brake_apply_time": 0.7},
                      [(0.0, _inputs(slope=10.0, gear=0)), (0.5, _inputs(slope=10.0, gear=0, epb=True)),
                       (2.0, _inputs(slope=10.0, gear=0)), (2.3, _inputs(slope=10.0, gear=0, epb=True))]),
    "faults": ({"engine_time_constant": 0.1},
               [(0.0, _inputs(throttle=0.4)), (1.0, _inputs(throttle=0.4, sensor=1, engine=0.3)),
                (2.0, _inputs(throttle=0.4, sensor=2, engine=0.3)), (3.0, _inputs(throttle=0.0, brake=0.6,
                                                                                  efficiency=0.2)),
                (4.5, _inputs(brake=0.6, sensor=1, efficiency=0.0, epb=True))]),
}




def lockstep(start, changes, step, stop=6.0):
    """The Python and the compiled simulator of the same model side by side: `changes` =
    [(time, inputs)] applied at the step that starts then (the first one before the start, so
    that the initial state sees it); yields (t, [python, compiled]) after every step."""
    sims = []
    for make in (Simulator, kernel.CompiledSimulator):
        model = Vehicle4WDModel(**start)
        if changes:
            model.set_inputs(*changes[0][1])
        sims.append(make(model))
    for i in range(int(round(stop / step))):
        t = (i + 1) * step
        for when, values in changes or ():
            if math.isclose(t - step, when, abs_tol=1e-9):
                for sim in sims:
                    sim.set_inputs(*values)
        for sim in sims:
            sim.advance_to(t)
        yield t, sims


TRAJECTORIES = {"calibration 1": ({}, None), "calibration 2": ({"mass": 1800.0, "engine_initial_speed": 2500.0}, None),
                "stalled start": ({"engine_initial_speed": 0.0}, None),
                "input changes": ({}, [(0.0, (15.0, 0.0, 0.4)), (2.0, (15.0, 0.0, 0.1)), (4.0, (-10.0, 5.0, 0.0))]),
                "parking, governor": ({"engine_idle_speed": 750.0}, PARKING), "parking": ({}, PARKING), **ECU_CASES,
                **PLANAR_CASES,
                **{f"{name}, fixed step": ({**PLANAR_CASES[name][0], "solver": 1}, PLANAR_CASES[name][1])
                   for name in ("steering rate limit", "steering dead time", "turn on a slope heading 135 deg")}}


@pytest.mark.parametrize("case", TRAJECTORIES)
@pytest.mark.parametrize("step", [0.01, 0.001])
def test_trajectories_match_python(case, step):
    """Same steps, same interpolation: the trajectories agree to 1e-12 (bitwise on x86_64), also on
    the ECU signals' branches: lags on and off, shifts (one restarted mid-shift), the parking
    brake's ramp and kinks (one reversed mid-ramp), every fault."""
    for t, (py, c) in lockstep(*TRAJECTORIES[case], step):
        assert list(c.output_vector) == pytest.approx([float(x) for x in py.output_vector], rel=1e-12, abs=1e-12), t
        assert c.state == pytest.approx(py.state, rel=1e-12, abs=1e-12)
    assert c._s.steps == py.integrator.steps


def test_non_finite_state_is_refused_and_state_kept():
    sim = kernel.CompiledSimulator(Vehicle4WDModel())
    for i in range(10):
        sim.advance_to((i + 1) * 0.01)
    good, outputs = sim.state, list(sim.output_vector)
    sim.set_inputs(15.0, 0.0, 0.5)                 # restart: the next step evaluates afresh
    sim._s.y1[1] = math.nan                        # corrupt the integrator's state
    sim._s.k1[1] = math.nan
    with pytest.raises(kernel.PhysicsError, match="non-finite|did not converge"):
        sim.advance_to(0.11)
    assert sim.state == good and list(sim.output_vector) == outputs


def test_snapshot_round_trip_is_bitwise():
    model = Vehicle4WDModel(mass=1800.0, engine_initial_speed=2500.0)
    sim = kernel.CompiledSimulator(model)
    for i in range(37):
        sim.advance_to((i + 1) * 0.01)
    other = kernel.CompiledSimulator.restore(Vehicle4WDModel(mass=1800.0, engine_initial_speed=2500.0),
                                             sim.snapshot())
    for i in range(37, 100):
        sim.advance_to((i + 1) * 0.01)
        other.advance_to((i + 1) * 0.01)
        assert list(other.output_vector) == list(sim.output_vector)
