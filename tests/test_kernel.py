"""The compiled kernel against the Python reference it mirrors (model.py, integrator.py)."""
import math
import random

import pytest

from vehicle4wd import Simulator, Vehicle4WDModel, kernel
from vehicle4wd.engine import RPM

pytestmark = pytest.mark.skipif(not kernel.available(), reason="no compiled kernel on this platform")


def random_cases(n, seed):
    """(state, inputs, load-loop seed); every fourth state has the wheels near rest, where the
    brake's stick branch acts."""
    rng = random.Random(seed)
    for i in range(n):
        wheel = rng.uniform(-0.02, 0.02) if i % 4 == 0 else rng.uniform(-20, 60)
        yield ([rng.uniform(0, 6500) * RPM, wheel, rng.uniform(-8, 20), rng.uniform(-5, 50),
                rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03)],
               (rng.uniform(-30, 30), rng.uniform(-15, 15), rng.uniform(0, 1), rng.choice([0.0, rng.uniform(0, 1)]),
                rng.choice([-1, 0, 1])), rng.uniform(-5, 5))


@pytest.mark.parametrize("overrides", [{}, {"mass": 1800.0}, {"cg_height": 2.5}, {"wheels_per_axle": 3},
                                       {"engine_idle_speed": 750.0, "brake_max_torque": 6000.0,
                                        "reverse_gear_ratio": 3.1}])
def test_evaluate_matches_python(overrides):
    model = Vehicle4WDModel(**overrides)
    for y, inputs, guess in random_cases(400, seed=len(overrides) + 7):
        model.set_inputs(*inputs)
        compiled = kernel.CompiledSimulator(model)
        d_c, out_c = compiled.evaluate(y, guess)
        d_p, diag = model.evaluate(y, guess)
        out_p = model.output_values(y, diag)
        assert d_c == pytest.approx(d_p, rel=1e-12, abs=1e-12)
        assert out_c == pytest.approx([float(x) for x in out_p], rel=1e-12, abs=1e-9)


PARKING = [(0.0, (15.0, 0.0, 0.0, 0.5, 1)), (2.0, (15.0, 0.0, 0.3, 0.0, 1)), (3.5, (0.0, 0.0, 0.0, 0.0, 0)),
           (4.5, (0.0, 0.0, 0.2, 0.0, -1)), (5.5, (0.0, 0.0, 0.0, 0.8, -1))]


@pytest.mark.parametrize("start, inputs", [({}, None), ({"mass": 1800.0, "engine_initial_speed": 2500.0}, None),
                                           ({"engine_initial_speed": 0.0}, None),
                                           ({}, [(2.0, (15.0, 0.0, 0.1)), (4.0, (-10.0, 5.0, 0.0))]),
                                           ({"engine_idle_speed": 750.0}, PARKING), ({}, PARKING)])
@pytest.mark.parametrize("step", [0.01, 0.001])
def test_trajectories_match_python(start, inputs, step):
    """Same steps, same interpolation: the trajectories agree to 1e-12 (bitwise on x86_64)."""
    sims = [Simulator(Vehicle4WDModel(**start)), kernel.CompiledSimulator(Vehicle4WDModel(**start))]
    changes = dict(inputs or [])
    for i in range(int(round(6.0 / step))):
        t = (i + 1) * step
        for when, values in changes.items():
            if math.isclose(t - step, when, abs_tol=1e-12):
                for sim in sims:
                    sim.set_inputs(*values)
        for sim in sims:
            sim.advance_to(t)
        py, c = sims[0].output_vector, list(sims[1].output_vector)
        assert c == pytest.approx([float(x) for x in py], rel=1e-12, abs=1e-12), t
    assert sims[1]._s.steps == sims[0].integrator.steps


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
