"""The fixed-step mode for real-time targets (docs/model.md, "Fixed-step mode"): classical RK4 with
ceil(H / fixed_step) equal substeps per communication step, exactly 4 evaluations per substep plus
one for the outputs, known instants at the first substep boundary at or after them; both backends
equal; accurate to 1e-4 against the oracle with fixed_step <= 1 ms."""
import math

import numpy as np
import pytest

from oracle import RPM, STATES, Oracle
from test_harness.run import scenario, simulation
from vehicle4wd import Simulator, Vehicle4WDModel, kernel

from test_ecu_signals import ORACLE_CASE, simulate_in_process
from test_kernel import TRAJECTORIES, lockstep

FIXED = {"solver": 1, "fixed_step": 0.001}


def peak_error(ours, ref):
    return np.max(np.abs(ours - ref)) / max(np.max(np.abs(ref)), 1e-12)


@pytest.mark.parametrize("name", ["calibration1", "calibration2"])
def test_calibrations_agree_with_the_oracle(fmu, name):
    from conftest import CALIBRATIONS
    r = simulation.simulate(scenario.load(name).with_values(**FIXED), fmu, output_interval=0.01)
    t, y = Oracle(**CALIBRATIONS[name]["oracle"]).simulate(r["time"])
    assert peak_error(r["vehicle_speed"], y[:, 2]) < 1e-4
    assert np.max(np.abs(r["engine_speed"] * RPM / y[:, 0] - 1)) < 1e-4


@pytest.mark.parametrize("name", ["park_hold_15deg", "park_downhill_stop", "park_gear_change", "park_hill_start_12deg",
                                  "park_neutral_rollback", "park_reverse_flat"])
def test_parking_cases_agree_with_the_adaptive_mode(name):
    """The parking scenarios in process, 10 ms communication steps, 1 ms substeps: within 1e-4 of
    the adaptive solution (itself within 1e-4 of the oracle: tests/test_parking.py)."""
    sc = scenario.load(name)
    signals = sc.input_signals()
    runs = []
    for extra in ({}, FIXED):
        model = Vehicle4WDModel(**sc.start_values, **extra)
        sim = kernel.CompiledSimulator(model)
        rows = []
        for k in range(int(round(sc.stop_time / 0.01))):
            t = k * 0.01
            i = np.searchsorted(signals["time"], t + 1e-12, side="right") - 1
            sim.set_inputs(*(signals[n][i].item() for n in signals.dtype.names[1:]))
            sim.advance_to(t + 0.01)
            o = sim.outputs
            rows.append((o["vehicle_speed"], o["engine_speed"], o["position"]))
        runs.append(np.array(rows))
    adaptive, fixed = runs
    for j in range(3):
        assert peak_error(fixed[:, j], adaptive[:, j]) < 1e-4, (name, j)


def test_ecu_signals_agree_with_the_oracle():
    c = ORACLE_CASE
    t_eval = np.round(np.arange(1, 601) * 0.01, 10)
    _, y_o, gears = Oracle(**c["oracle"]).simulate_schedule(t_eval, c["changes"])
    for compiled in (True, False):
        _, outs, states = simulate_in_process(c["changes"], stop=6.0, compiled=compiled, **c["start"], **FIXED)
        for name, key in (("V", "vehicle_speed"), ("we", "engine_speed")):
            ours = np.array([s[key] for s in states])
            assert peak_error(ours, y_o[:, STATES.index(name)]) < 1e-4, name
        # the instants fall on communication points here, so they are substep boundaries too
        assert np.array_equal(np.array([o["gear_engaged"] for o in outs]), gears)


@pytest.mark.parametrize("case", TRAJECTORIES)
@pytest.mark.parametrize("step, fixed_step", [(0.01, 0.001), (0.001, 0.001), (0.01, 0.0003)])
def test_backends_agree_and_the_cost_is_exact(case, step, fixed_step):
    """Both backends take the same substeps (to 1e-12), and each communication step costs exactly
    4 ceil(H / fixed_step) + 1 evaluations, whatever the inputs do."""
    start, changes = TRAJECTORIES[case]
    n = math.ceil(step / fixed_step * (1 - 1e-9))
    before = [1, 1]                       # the outputs at the start: one evaluation each
    for t, sims in lockstep({**start, "solver": 1, "fixed_step": fixed_step}, changes, step, stop=4.0):
        counts = [sim.evaluations for sim in sims]
        assert [a - b for a, b in zip(counts, before)] == [4 * n + 1] * 2, t
        before = counts
        py, c = sims
        assert list(c.output_vector) == pytest.approx([float(x) for x in py.output_vector], rel=1e-12, abs=1e-12), t


def test_substeps_are_counted_with_slack():
    """H = k fixed_step gives k substeps although H / fixed_step rounds above k."""
    for H, h, k in ((0.01, 0.001, 10), (0.003, 0.001, 3), (0.0105, 0.001, 11), (0.1, 0.1, 1)):
        sim = Simulator(Vehicle4WDModel(solver=1, fixed_step=h))
        sim.advance_to(H)
        assert sim.evaluations - 1 == 4 * k + 1, (H, h)


def test_a_known_instant_takes_effect_at_the_next_substep_boundary():
    """A 0.2505 s shift started at 1 s engages at the boundary 1.251 s (1 ms substeps), seen at the
    communication point 1.26 s; with the adaptive mode it engages exactly at 1.2505 s."""
    changes = [(0.0, dict(slope=0.0, throttle=0.0)), (1.0, dict(gear=-1))]
    times, outs, states = simulate_in_process(changes, stop=1.3, engine_idle_speed=750.0, gear_shift_time=0.2505,
                                              **FIXED)
    engaged = np.array([o["gear_engaged"] for o in outs])
    assert np.all(engaged[times < 1.25 + 1e-9] != -1) and np.all(engaged[times > 1.26 - 1e-9] == -1)
    # the turbine torque at 1.26 s is that of 9 ms in R (from 1.251 s), not 10 ms
    sim = Simulator(Vehicle4WDModel(engine_idle_speed=750.0, gear_shift_time=0.2505, **FIXED))
    sim.set_inputs(0.0, 0.0, 0.0)
    for k in range(100):
        sim.advance_to((k + 1) * 0.01)
    sim.set_inputs(0.0, 0.0, 0.0, 0.0, -1)
    for k in range(100, 125):
        sim.advance_to((k + 1) * 0.01)
    assert sim.shift_end == pytest.approx(1.2505)
    sim.advance_to(1.2505)        # a communication point inside: the instant is passed there
    assert sim.model.gear_engaged == -1 and sim.shift_end is None


def test_a_huge_step_is_refused_and_changes_nothing():
    sim = kernel.CompiledSimulator(Vehicle4WDModel(solver=1, fixed_step=1e-5))
    before = list(sim.output_vector)
    with pytest.raises(kernel.PhysicsError, match="substeps"):
        sim.advance_to(2.0)            # 200 000 substeps
    assert list(sim.output_vector) == before and sim.time == 0.0
    sim.advance_to(0.5)
    assert sim.time == 0.5


def test_fixed_mode_state_restores_and_replays(fmu, tmp_path):
    """A state saved in the fixed-step mode, with a shift pending, restores (also serialized) and
    replays bit for bit; through both FMUs."""
    from fmi_host import OK, Host, extract
    host = Host(extract(fmu, tmp_path))
    try:
        host.initialize(slope=5.0, throttle=0.2, gear_shift_time=0.3, engine_idle_speed=750.0, solver=1,
                        fixed_step=0.001)

        def steps(n, **inputs):
            rows = []
            for _ in range(n):
                host.set(**inputs)
                assert host.step(0.01) == OK, host.messages
                rows.append(host.outputs() + host.fmu.getInteger(host.vr(["gear_engaged"])))
            return rows
        steps(50)
        steps(5, gear=-1)
        saved, t_saved = host.fmu.getFMUstate(), host.time
        data = host.fmu.serializeFMUstate(saved)
        first = steps(60, gear=-1)
        assert first[0][-1] == 0 and first[-1][-1] == -1
        for state in (saved, host.fmu.deSerializeFMUstate(data)):
            host.fmu.setFMUstate(state)
            host.time = t_saved
            assert steps(60, gear=-1) == first
        host.fmu.freeFMUstate(saved)
    finally:
        host.free()
