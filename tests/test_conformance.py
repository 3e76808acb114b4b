"""FMU state, reset, several instances, and bad input answered with FMI errors (issue 3)."""
import math

import pytest

from fmi_host import DISCARD, OK, Host, extract
from vehicle4wd.parameters import INPUTS, PARAMETERS, TC_POINTS


@pytest.fixture(scope="module")
def unzipdir(fmu, tmp_path_factory):
    return extract(fmu, tmp_path_factory.mktemp("unzipped"))


@pytest.fixture
def host(unzipdir):
    h = Host(unzipdir)
    yield h
    h.free()


def run(host, n, h=0.01):
    rows = []
    for _ in range(n):
        assert host.step(h) == OK, host.messages
        rows.append(host.outputs())
    return rows


def test_capability_flags(host):
    cs = host.md.coSimulation
    assert cs.canGetAndSetFMUstate and cs.canSerializeFMUstate
    assert not cs.canBeInstantiatedOnlyOncePerProcess


@pytest.mark.parametrize("start", [0, 37, 150])
def test_get_set_state_replays_bit_identically(host, start):
    host.initialize(mass=1800.0, engine_initial_speed=2500.0)
    run(host, start)
    saved, t_saved = host.fmu.getFMUstate(), host.time
    first = run(host, 60)
    host.fmu.setFMUstate(saved)
    host.time = t_saved
    assert run(host, 60) == first
    host.fmu.freeFMUstate(saved)


def test_state_includes_inputs_and_refused_values(host):
    host.initialize()
    run(host, 20)
    host.set(throttle=0.9)
    run(host, 5)
    saved, t_saved = host.fmu.getFMUstate(), host.time
    reference = run(host, 30)
    host.set(throttle=0.1, slope=-5.0)       # changed inputs are part of the state, so restore them
    run(host, 10)
    host.fmu.setFMUstate(saved)
    host.time = t_saved
    assert run(host, 30) == reference


def test_serialized_state_continues_in_a_new_instance(unzipdir, host):
    host.initialize(mass=1800.0, engine_initial_speed=2500.0)
    run(host, 80)
    data, t_saved = host.fmu.serializeFMUstate(host.fmu.getFMUstate()), host.time
    reference = run(host, 50)
    other = Host(unzipdir, name="other")
    try:
        other.initialize()
        other.fmu.setFMUstate(other.fmu.deSerializeFMUstate(data))
        other.time = t_saved
        assert run(other, 50) == reference
    finally:
        other.free()


def test_reset_gives_the_run_of_a_fresh_instance(unzipdir, host):
    host.initialize(mass=1800.0)
    run(host, 30)
    host.reset()
    host.initialize()
    after_reset = run(host, 100)
    fresh = Host(unzipdir, name="fresh")
    try:
        fresh.initialize()
        assert run(fresh, 100) == after_reset
    finally:
        fresh.free()


def test_two_instances_stepped_alternately_match_separate_runs(unzipdir):
    a, b = Host(unzipdir, "a"), Host(unzipdir, "b")
    try:
        a.initialize(mass=1500.0)
        b.initialize(mass=1800.0, engine_initial_speed=2500.0)
        rows_a, rows_b = [], []
        for _ in range(200):
            rows_a += run(a, 1)
            rows_b += run(b, 1)
    finally:
        a.free()
        b.free()
    for start, rows in (({"mass": 1500.0}, rows_a), ({"mass": 1800.0, "engine_initial_speed": 2500.0}, rows_b)):
        alone = Host(unzipdir, "alone")
        try:
            alone.initialize(**start)
            assert run(alone, 200) == rows
        finally:
            alone.free()
    assert rows_a[-1] != rows_b[-1]


# ---- bad input: every parameter and input, table-driven ------------------------------------
def bad_values(var):
    """Values outside the variable's range (a Boolean has none: every fmi2Boolean is valid)."""
    if var.type == "Boolean":
        return []
    if var.type == "Integer":
        return [var.min - 1, var.max + 1]
    span = max(1.0, abs(var.max - var.min))
    return [math.nan, math.inf, -math.inf, var.min - 0.01 * span, var.max + 0.01 * span]


BAD_CASES = [(v, x) for v in PARAMETERS + INPUTS for x in bad_values(v)]


def test_every_parameter_and_input_has_bad_cases():
    variables = [v for v in PARAMETERS + INPUTS if v.type != "Boolean"]
    assert {v.name for v, _ in BAD_CASES} == {v.name for v in variables}
    n_int = sum(v.type == "Integer" for v in variables)
    assert len(BAD_CASES) == 5 * (len(variables) - n_int) + 2 * n_int


def test_bad_values_are_fmi_errors_and_reset_recovers(unzipdir):
    """For every case: the value is refused with an error log naming the variable, the value and
    the range; the first step returns fmi2Discard; after fmi2Reset the same instance runs
    calibration 1 exactly like a fresh one."""
    host = Host(unzipdir)
    reference = None
    try:
        host.initialize()
        reference = run(host, 5)
        for var, value in BAD_CASES:
            host.reset()
            host.fmu.setupExperiment(startTime=0.0)
            host.set(**{var.name: value})
            errors = [m for s, m in host.messages if s == 3]
            assert any(var.name in m and repr(value if var.type != "Integer" else int(value)) in m
                       and f"[{var.min}, {var.max}]" in m for m in errors), (var.name, value, host.messages)
            host.fmu.enterInitializationMode()
            host.fmu.exitInitializationMode()
            host.time = 0.0
            assert host.step() == DISCARD, (var.name, value)
            assert any(var.name in m for s, m in host.messages if s == 3)
            host.reset()
            host.initialize()
            assert run(host, 5) == reference, (var.name, value)
    finally:
        host.free()


def test_bad_input_during_simulation_then_valid_value_continues(host):
    host.initialize()
    run(host, 10)
    host.set(throttle=1.5)
    assert host.step() == DISCARD
    assert any("throttle = 1.5" in m and "[0.0, 1.0]" in m for s, m in host.messages if s == 3)
    host.set(throttle=0.5)
    assert host.step() == OK


def test_parameter_change_after_initialization_is_refused(host):
    host.initialize()
    run(host, 3)
    host.set(mass=2000.0)
    assert any("mass is a fixed parameter" in m for s, m in host.messages if s == 3)
    assert host.step() == DISCARD


def test_inconsistent_parameters_are_refused_at_initialization(host):
    names = [f"tc_speed_ratio_{i + 1}" for i in range(TC_POINTS)]
    host.initialize(**{names[3]: 0.55})       # no longer increasing: 0.5, 0.6, 0.55, 0.8 ...
    assert any("speed ratios must increase" in m for s, m in host.messages if s == 3)
    assert host.step() == DISCARD


def test_writing_an_output_is_refused(host):
    host.initialize()
    host.fmu.setReal(host.vr(["vehicle_speed"]), [3.0])
    assert any("vehicle_speed is an output" in m for s, m in host.messages if s == 3)
    assert host.step() == DISCARD


def test_time_mismatch_is_refused(host):
    host.initialize()
    run(host, 2)
    host.time = 5.0
    assert host.step() == DISCARD
    assert any("restore an FMU state" in m for s, m in host.messages if s == 3)


def test_non_finite_physics_ends_the_step_with_a_message():
    """A state going non-finite (forced here by corrupting the model's right-hand side) ends
    the step with do_step() False, i.e. fmi2Discard, and an error message; the last good state
    and outputs are kept."""
    from pythonfmu.enums import Fmi2Status
    from vehicle4wd_slave import Vehicle4WD

    slave = Vehicle4WD(instance_name="direct")
    slave.set_boolean([next(vr for vr, v in slave.vars.items() if v.name == "use_compiled_kernel")], [False])
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    assert all(slave.do_step(i * 0.01, 0.01) for i in range(10))
    good_state, good_outputs = list(slave._sim.state), list(slave._outputs)
    model = slave._sim.model
    original = model.evaluate

    def corrupted(y, accel_guess=0.0):
        d, diag = original(y, accel_guess)
        return [math.nan] + d[1:], diag

    model.evaluate = corrupted
    slave._values["throttle"] = 0.5           # new input: the integrator restarts and evaluates
    assert slave.do_step(0.1, 0.01) is False
    errors = [m for m in slave.log_queue if m.status == Fmi2Status.error]
    assert errors and "failed in the physics" in errors[-1].msg
    assert slave._sim.state == good_state and list(slave._outputs) == good_outputs


def test_a_step_that_fails_in_the_physics_can_be_retried(host):
    """A step past the work bound (100 000 integrator steps) is refused and changes nothing; the
    master may retry with a shorter step (both FMUs)."""
    # a governor band of 10 rpm makes the engine loop stiff: the steps stay near 2 ms
    host.initialize(engine_idle_speed=750.0, engine_idle_band=10.0, slope=15.0, throttle=0.0, brake=0.5)
    assert host.step(0.01) == OK
    before = host.outputs()
    assert host.step(1000.0) == DISCARD
    assert any("integrator steps did not reach" in m for _, m in host.messages), host.messages
    assert host.outputs() == before
    assert host.step(0.01) == OK                      # the retry with a shorter step goes on
    assert host.time == pytest.approx(0.02)


def test_start_time_is_bounded(host):
    try:
        host.fmu.setupExperiment(startTime=1e12)
    except Exception:                                 # the native FMU also returns fmi2Error
        pass
    assert any("start time 1000000000000.0 is not a number in [-1e+09, 1e+09] s" in m for _, m in host.messages)


def test_state_of_a_refused_parameter_set_before_initialization_restores(host):
    """Reading an output before initialization builds the start outputs; with an unrunnable
    parameter set that fails. The FMU state taken then is still a valid state of the FMU."""
    host.set(peak_force=15000.0)                      # friction ratio 5: refused at initialization
    host.fmu.getReal(host.vr(["vehicle_speed"]))
    state = host.fmu.getFMUstate()
    host.messages.clear()
    host.fmu.setFMUstate(state)
    assert not any("FMU state" in m or "state" in m.split(":")[0] for _, m in host.messages), host.messages
    host.fmu.freeFMUstate(state)
