"""The assembled right-hand side against the independent oracle, state by state."""
import math
import random

import pytest

from oracle import RPM, Oracle
from vehicle4wd import Vehicle4WDModel
from vehicle4wd.parameters import OUTPUTS


def random_states(n, seed=1):
    rng = random.Random(seed)
    for _ in range(n):
        yield ([rng.uniform(0, 6500) * RPM, rng.uniform(-20, 60), rng.uniform(-8, 20), 0.0,
                rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03), rng.uniform(-50, 50), 0.0] + [0.0] * 6,
               (rng.uniform(-30, 30), rng.uniform(-15, 15), rng.uniform(0, 1)))


@pytest.mark.parametrize("overrides", [{}, {"mass": 1800.0}, {"cg_height": 2.5}])
def test_derivatives_match_oracle(overrides):
    model = Vehicle4WDModel(**overrides)
    oracle = Oracle(**{"mass": overrides.get("mass", 1500.0), "h": overrides.get("cg_height", 0.5)})
    for y, (slope, wind, thr) in random_states(300):
        model.set_inputs(slope, wind, thr)
        ours = model.derivatives(y)
        ref = oracle.rhs(0.0, y[:8], lambda t: (math.radians(slope), wind, thr))
        for a, b, scale in zip(ours, ref, (100.0, 10.0, 1.0, 1.0, 1.0, 1.0)):
            assert a == pytest.approx(b, rel=1e-9, abs=1e-9 * scale)


def test_algebraic_loop_is_solved_to_tolerance():
    model = Vehicle4WDModel(cg_height=2.0)
    body, tire = model.body, model.tire
    for y, inputs in random_states(200, seed=2):
        model.set_inputs(*inputs)
        d, diag = model.evaluate(y)
        accel, fz_f, fz_r = diag[0], diag[1], diag[2]
        # the loads reported are those of the acceleration reported, and vice versa
        drag = body.drag(y[2], inputs[1])
        wa, wn = body.weight_components(math.radians(inputs[0]))
        f2, r2, _ = body.normal_loads(accel, drag, wa, wn)
        assert (f2, r2) == pytest.approx((fz_f, fz_r), abs=1e-6)
        fx_f = tire.contact(y[4], fz_f, *tire.kinematics(y[2], y[1]))[2]
        fx_r = tire.contact(y[5], fz_r, *tire.kinematics(y[2], y[1]))[2]
        assert abs(body.acceleration(fx_f, fx_r, drag, wa) - accel) < 1e-10


def test_loads_sum_to_weight_normal_whenever_no_wheel_lifts():
    model = Vehicle4WDModel()
    for y, inputs in random_states(200, seed=3):
        model.set_inputs(*inputs)
        out = model.outputs(y)
        if not out["wheel_lift_off"]:
            assert 2 * (out["NF"] + out["NR"]) == pytest.approx(
                1500 * 9.81 * math.cos(math.radians(inputs[0])), rel=1e-12)


def test_power_balance_of_the_driveline():
    """Energy conservation of the ideal gears: the turbine's power reaches the wheels."""
    model = Vehicle4WDModel()
    for y, inputs in random_states(100, seed=4):
        model.set_inputs(*inputs)
        d, diag = model.evaluate(y)
        out = model.outputs(y, diag)
        tau_t, w_w = out["turbine_torque"], y[1]
        turbine_power = tau_t * model.driveline.turbine_speed(w_w)
        # J_eq w' w = P_turbine - P_tires - P_rolling
        p_tires = 2 * 0.4064 * (out["tire_force_front"] + out["tire_force_rear"]) * w_w
        p_rr = 2 * (model.tire.rolling_torque(out["NF"], w_w) + model.tire.rolling_torque(out["NR"], w_w)) * w_w
        assert model.driveline.equivalent_inertia * d[1] * w_w == pytest.approx(
            turbine_power - p_tires - p_rr, rel=1e-9, abs=1e-6)


def test_parking_derivatives_match_oracle():
    """The parking extension (docs/model.md, "Parking") state by state: brake (both branches), every
    gear, the idle governor."""
    model = Vehicle4WDModel(engine_idle_speed=750.0, brake_max_torque=5000.0, reverse_gear_ratio=2.5)
    oracle = Oracle(widle=750 * RPM, TBmax=5000.0, gR=2.5)
    rng = random.Random(11)
    branches = {"held": 0, "sliding": 0, "breaking away": 0}
    for i in range(600):
        wheel = rng.uniform(-0.02, 0.02) if i % 2 else rng.uniform(-20, 20)
        y = [rng.uniform(0, 3000) * RPM, wheel, rng.uniform(-3, 8), 0.0,
             rng.uniform(-0.01, 0.01), rng.uniform(-0.01, 0.01), 0.0, 0.0] + [0.0] * 6
        slope, thr, pedal, gear = rng.uniform(-20, 20), rng.uniform(0, 0.5), rng.uniform(0, 1), rng.choice([-1, 0, 1])
        model.set_inputs(slope, 0.0, thr, pedal, gear)
        ours, diag = model.evaluate(y)
        ref, extra = oracle.evaluate(y[:8], (math.radians(slope), 0.0, thr, pedal, gear))
        for a, b, scale in zip(ours, ref, (100.0, 10.0, 1.0, 1.0, 1.0, 1.0)):
            assert a == pytest.approx(b, rel=1e-9, abs=1e-9 * scale)
        outputs = model.output_values(y, diag)
        named = dict(zip([v.name for v in OUTPUTS], outputs))
        assert named["brake_torque"] == pytest.approx(extra["brake_torque"], rel=1e-9, abs=1e-6)
        assert named["brake_locked"] == extra["brake_locked"]
        assert named["throttle_effective"] == pytest.approx(extra["throttle_effective"], rel=1e-12)
        if named["brake_locked"]:
            branches["held"] += 1
        elif abs(wheel) >= 0.01:
            branches["sliding"] += 1
        elif pedal > 0:
            branches["breaking away"] += 1
    assert min(branches.values()) > 20, branches       # every branch of the brake was exercised


@pytest.mark.parametrize("backend", ["python", "compiled"])
def test_one_advance_does_bounded_work(backend, monkeypatch):
    """An advance refuses after MAX_STEPS_PER_ADVANCE integrator steps and changes nothing."""
    from vehicle4wd import Simulator, integrator, kernel
    from vehicle4wd.model import PhysicsError
    if backend == "compiled" and not kernel.available():
        pytest.skip("no compiled kernel on this platform")
    if backend == "python":
        monkeypatch.setattr(integrator, "MAX_STEPS_PER_ADVANCE", 2000)   # the C kernel's is 100 000
    model = Vehicle4WDModel(engine_idle_speed=750.0)
    model.set_inputs(15.0, 0.0, 0.0, 0.5, 1)
    sim = Simulator(model) if backend == "python" else kernel.CompiledSimulator(model)
    sim.advance_to(1.0)
    before = (sim.time, list(sim.state), list(sim.output_vector))
    # the governor holds the steps near 18 ms: 5000 s need ~270 000 of them
    with pytest.raises((PhysicsError, integrator.IntegrationError), match="integrator steps did not reach"):
        sim.advance_to(5000.0)
    assert (sim.time, list(sim.state), list(sim.output_vector)) == before
    sim.advance_to(1.01)                                                 # and it carries on
    assert sim.time == 1.01
