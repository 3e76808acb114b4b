"""The built FMU: a complete, valid modelDescription generated from the parameter table, outputs
valid right after initialization, and bad start values answered with an FMI error."""
import math

import fmpy
import numpy as np
import pytest
from fmpy.model_description import read_model_description
from fmpy.validation import validate_fmu

from test_harness.run import scenario, simulation
from vehicle4wd.parameters import INPUTS, PARAMETERS, VARIABLES


@pytest.fixture(scope="module")
def md(fmu):
    return read_model_description(str(fmu))


def test_fmpy_validate_reports_no_problems(fmu):
    assert validate_fmu(str(fmu)) == []


def test_variables_come_from_the_parameter_table(md):
    by_name = {v.name: v for v in md.modelVariables}
    assert [v.name for v in md.modelVariables] == [v.name for v in VARIABLES]
    for var in VARIABLES:
        sv = by_name[var.name]
        assert sv.causality == var.causality
        assert sv.description == var.description
        if sv.type == "Real":
            assert sv.unit == var.unit
        if var.causality in ("parameter", "input") and var.type == "Boolean":
            assert sv.start == str(var.start).lower() and sv.min is None
        elif var.causality in ("parameter", "input"):
            assert float(sv.start) == pytest.approx(var.start)
            assert float(sv.min) == var.min and float(sv.max) == var.max


def test_every_real_has_a_defined_unit(md):
    defined = {u.name: u for u in md.unitDefinitions}
    for sv in md.modelVariables:
        if sv.type == "Real":
            assert sv.unit in defined, sv.name
    rpm = defined["rpm"].baseUnit
    assert (rpm.rad, rpm.s) == (1, -1) and rpm.factor == pytest.approx(math.pi / 30)
    assert defined["deg"].baseUnit.factor == pytest.approx(math.pi / 180)


def test_structure_and_experiment(md):
    outputs = [v for v in md.modelVariables if v.causality == "output"]
    assert [u.variable for u in md.outputs] == outputs
    assert [u.variable for u in md.initialUnknowns] == outputs
    assert (md.defaultExperiment.startTime, md.defaultExperiment.stopTime,
            md.defaultExperiment.stepSize) == ("0.0", "10.0", "0.01")
    assert md.coSimulation.canHandleVariableCommunicationStepSize
    assert not md.coSimulation.canInterpolateInputs
    spec_outputs = {"vehicle_speed", "vehicle_speed_kmh", "engine_speed", "acceleration", "NF", "NR"}
    assert spec_outputs <= {v.name for v in outputs}


def test_outputs_valid_right_after_initialization(fmu):
    r = fmpy.simulate_fmu(str(fmu), stop_time=0.01, output_interval=0.01)
    first = r[0]
    assert first["time"] == 0.0
    assert first["engine_speed"] == pytest.approx(800.0)
    assert first["vehicle_speed"] == 0.0
    w = 1500 * 9.81
    assert 2 * (first["NF"] + first["NR"]) == pytest.approx(w * math.cos(math.radians(15)), rel=1e-12)
    assert first["acceleration"] == pytest.approx(-9.81 * math.sin(math.radians(15)))


@pytest.mark.parametrize("name, value", [("throttle", 2.0), ("mass", -1500.0), ("wheel_radius", 0.0),
                                         ("slope", 120.0), ("mass", float("nan"))])
def test_bad_start_value_is_an_fmi_error_naming_the_range(fmu, name, value):
    """The value is refused with an fmi2Error log naming the variable and its range; the first
    step then returns fmi2Discard, which the harness reports instead of returning a short run."""
    messages = []

    def logger(component, instance_name, status, category, message):
        messages.append((status, message.decode()))

    r = fmpy.simulate_fmu(str(fmu), stop_time=0.1, output_interval=0.01, start_values={name: value},
                          logger=logger, debug_logging=True)
    assert r["time"][-1] == 0.0                       # no step was taken
    var = next(v for v in PARAMETERS + INPUTS if v.name == name)
    errors = [m for status, m in messages if status == fmpy.fmi2.fmi2Error]
    assert any(name in m and f"[{var.min}, {var.max}]" in m for m in errors), messages
    sc = scenario.load("calibration1").with_values(**{name: value})
    with pytest.raises(simulation.SimulationError, match=name):
        simulation.simulate(sc, fmu)


def test_piecewise_linear_input_profile_reaches_the_fmu(fmu, tmp_path):
    """A Signal-Builder-like profile: throttle 0.1 for 2 s, then a ramp to 0.8 at 4 s."""
    path = tmp_path / "ramp.toml"
    path.write_text('stop_time = 6.0\noutput_interval = 0.01\n[start_values]\n'
                    '[inputs.slope]\ntime = [0.0]\nvalue = [0.0]\n'
                    '[inputs.throttle]\ntime = [0.0, 2.0, 4.0]\nvalue = [0.1, 0.1, 0.8]\n')
    sc = scenario.load(path)
    signals = sc.input_signals()
    assert list(signals["throttle"]) == [0.1, 0.1, 0.8, 0.8]
    assert list(signals["wind_speed"]) == [0.0] * 4          # no profile: the start value
    r = simulation.simulate(sc, fmu)
    t, torque, rpm = r["time"], r["engine_torque"], r["engine_speed"] * np.pi / 30
    # delivered torque / full-throttle torque at that speed = the throttle held over the step
    # that ended at t, i.e. the profile's value at t - 0.01
    w = rpm / (4500 * np.pi / 30)
    throttle = torque / (150e3 / (4500 * np.pi / 30) * (1 + w - w * w))
    expected = np.interp(t[1:] - 0.01, [0.0, 2.0, 4.0], [0.1, 0.1, 0.8])
    assert np.allclose(throttle[1:], expected, atol=1e-9)
