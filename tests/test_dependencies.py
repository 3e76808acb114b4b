"""ModelStructure dependencies (issue 18), declared in each model's table (vehicle4wd/parameters.py,
parking_controller/variables.py: STEP_DEPENDENCIES, INITIAL_DEPENDENCIES, CONSTANT_FACTOR) and
written by the build (vehicle4wd_build/fmus.py) into every FMU we build, checked against the FMUs themselves:

- Outputs (at a communication point, in step mode): from random states reached by random inputs,
  setting only one input must leave every output not declared dependent on it unchanged, to the
  bit, before the next step (none of our outputs has a direct feedthrough: all are declared
  independent of every input);
- InitialUnknowns (in Initialization Mode): from random start values, setting one input or
  parameter must leave every output not declared dependent on it unchanged (beyond rounding), and
  every input an output is declared to depend on must change it for some start values; a known
  declared with a constant factor enters as c * known.
Both plants (the pythonfmu FMU and the native FMU) and the parking controller FMU; the FMI 3.0
edition declares the same structure (tests/test_fmi3.py).
"""
import math
import random

import numpy as np

import pytest
from fmpy.model_description import read_model_description

from vehicle4wd_build import fmus as build_fmu
from fmi_host import Host, extract
from parking_controller import variables as controller_table
from vehicle4wd import parameters as plant_table

TABLES = {"plant": plant_table, "controller": controller_table}


@pytest.fixture(scope="module")
def plant_dir(fmu, tmp_path_factory):
    return extract(fmu, tmp_path_factory.mktemp("plant"))


@pytest.fixture(scope="module")
def controller_dir(tmp_path_factory):
    return extract(build_fmu.build_controller(tmp_path_factory.mktemp("controller") / "ParkingController.fmu"),
                   tmp_path_factory.mktemp("controller_unzipped"))


# ---- the declaration ------------------------------------------------------------------------------
@pytest.mark.parametrize("name", TABLES)
def test_every_output_has_a_declaration_of_knowns(name):
    table = TABLES[name]
    outputs = {v.name for v in table.VARIABLES if v.causality == "output"}
    inputs = {v.name for v in table.VARIABLES if v.causality == "input"}
    knowns = {v.name for v in table.VARIABLES if v.causality in ("input", "parameter")}
    assert set(table.INITIAL_DEPENDENCIES) == outputs
    for output, names in table.INITIAL_DEPENDENCIES.items():
        assert set(names) <= knowns, (output, set(names) - knowns)
    assert set(table.STEP_DEPENDENCIES) <= outputs
    assert all(set(names) <= inputs for names in table.STEP_DEPENDENCIES.values())
    assert all(known in table.INITIAL_DEPENDENCIES[output] for output, known in table.CONSTANT_FACTOR)


def declared(md):
    """{output: (Outputs dependencies, InitialUnknowns dependencies, their kinds)} of a modelDescription."""
    initial = {u.variable.name: u for u in md.initialUnknowns}
    result = {}
    for u in md.outputs:
        i = initial[u.variable.name]
        result[u.variable.name] = ([d.name for d in u.dependencies], [d.name for d in i.dependencies],
                                   list(i.dependenciesKind))
    return result


def test_the_fmus_declare_the_tables(fmu, tmp_path):
    md = read_model_description(str(fmu))
    assert declared(md) == build_fmu.model_structure(plant_table.VARIABLES, plant_table)
    controller = build_fmu.build_controller(tmp_path / "ParkingController.fmu")
    md = read_model_description(str(controller))
    assert declared(md) == build_fmu.model_structure(controller_table.VARIABLES, controller_table)


# ---- probing the FMUs ---------------------------------------------------------------------------------
def value_of(host, name):
    v = host.vars[name]
    getter = {"Real": host.fmu.getReal, "Integer": host.fmu.getInteger, "Boolean": host.fmu.getBoolean}[v.type]
    return getter([v.valueReference])[0]


def read_outputs(host):
    return {name: value_of(host, name) for name, v in host.vars.items() if v.causality == "output"}


def other_value(var, value, rng, spread=None):
    """A valid value of `var` other than `value`: anywhere in its range, or within `spread`
    (relative) of `value` for a Real."""
    if var.type == "Boolean":
        return not value
    if var.type == "Integer":         # drawn, not listed: a pulse count's range is all of int32
        while True:
            x = rng.randint(int(var.min), int(var.max))
            if x != value:
                return x
    lo, hi = var.min, var.max
    if spread is not None and value:
        lo, hi = max(lo, value * (1 - spread)), min(hi, value * (1 + spread))
    while True:
        x = rng.uniform(lo, hi)
        if x != value:
            return x


# the planar motion's knowns (docs/model.md, "Planar motion"): drawn and probed after the others, so
# that these are drawn as they were before it
PLANAR = {"track_width", "yaw_radius_of_gyration", "max_steering_angle", "steering_rate_max", "steering_time_constant",
          "steering_dead_time", "steering_ratio", "initial_yaw", "steering_angle", "fault_steering",
          "fault_wheel_sensor_wheel"}


def plant_start_values(rng):
    """Runnable random start values: the parameters spread by up to 15 %, the starting speeds,
    governor and inputs anywhere in the parking region (sometimes at rest, so that the brake holds)."""
    values = {v.name: min(max(v.start * (1 + rng.uniform(-0.15, 0.15)), v.min), v.max)
              for v in plant_table.PARAMETERS if v.type == "Real" and v.start and not v.name.startswith("tc_")
              and v.name not in PLANAR}
    values.update(initial_speed=rng.choice([0.0, rng.uniform(-0.003, 0.003), rng.uniform(-3.0, 10.0)]), engine_initial_speed=rng.uniform(0.0, 4000.0),
                  engine_idle_speed=rng.choice([0.0, 750.0, 3000.0]), brake=rng.choice([0.0, rng.uniform(0.0, 1.0)]),
                  gear=rng.choice([-1, 0, 1]), slope=rng.uniform(-20.0, 20.0), throttle=rng.uniform(0.0, 1.0),
                  wind_speed=rng.uniform(-10.0, 10.0), wheels_per_axle=rng.choice([1, 2, 3]))
    # the planar motion: sometimes steered from the start, sometimes across the slope, and a wheel-sensor
    # fault on one wheel or all (else the selector has nothing to act on); drawn from a generator of
    # their own, so that the draws above stay those the other variables were probed with
    sub = random.Random(values["throttle"])
    values.update({v.name: min(max(v.start * (1 + sub.uniform(-0.15, 0.15)), v.min), v.max)
                   for v in plant_table.PARAMETERS if v.name in PLANAR and v.start})
    values.update(steering_angle=sub.choice([0.0, sub.uniform(-60.0, 60.0)]),
                  initial_yaw=sub.choice([0.0, sub.uniform(-180.0, 180.0)]),
                  fault_wheel_sensor=sub.choice([0, 0, 1, 2]), fault_wheel_sensor_wheel=sub.choice([0, 1, 2, 3, 4]))
    return values


def controller_start_values(rng):
    values = {v.name: other_value(v, v.start, rng, 0.5) for v in controller_table.PARAMETERS
              if v.name not in controller_table.LEG_NAMES}
    values.update(creep_speed=0.5, cruise_speed=5.0, leg_1_distance=rng.choice([0.0, rng.uniform(-10.0, 10.0)]))
    values.update(wheel_speed_measured=0.0, wheel_pulse_count=rng.randint(-500, 500),   # at rest: the hold ends
                  acceleration_measured=rng.uniform(-2.0, 2.0), brake_locked=True, gear_engaged=0)
    return values


# the controller's inputs that the probe sees act within one step from a hold at rest: the sensors
# feed the estimator (position and speed estimates are outputs) and parking_brake_engaged gives
# `done` where the law has ended (draws with no legs); gear_engaged and brake_locked act only at a
# phase change
ACTS_IN_ONE_STEP = {"wheel_pulse_count", "wheel_speed_measured", "acceleration_measured", "parking_brake_engaged"}


def runnable(outputs):
    return any(outputs.values())


# table, start values, (fewest, most) steps before probing, probability of an input change per step
MODELS = {"plant": (plant_table, plant_start_values, (1, 40), 0.3),
          "controller": (controller_table, controller_start_values, (30, 300), 0.0)}


@pytest.mark.parametrize("model", MODELS)
def test_outputs_do_not_follow_an_input_before_the_next_step(model, plant_dir, controller_dir):
    """Step mode: an output declared independent of an input (all of ours) keeps its value, to
    the bit, when only that input is set; the step after it is where the input acts."""
    table, start_values, steps, changes = MODELS[model]
    host = Host(plant_dir if model == "plant" else controller_dir)
    rng = random.Random(18)
    inputs = [v for v in table.INPUTS]
    acted = set()
    try:
        for trial in range(8):
            host.reset()
            host.initialize(**start_values(rng))
            for _ in range(rng.randint(*steps)):
                host.set(**{v.name: other_value(v, None, rng) for v in inputs if rng.random() < changes})
                assert host.step() == 0
            before = read_outputs(host)
            for var in inputs:
                old = value_of(host, var.name)
                host.set(**{var.name: other_value(var, old, rng)})
                after = read_outputs(host)
                for output in before:
                    if var.name not in table.STEP_DEPENDENCIES.get(output, ()):
                        assert after[output] == before[output] or (math.isnan(after[output]) and math.isnan(before[output])), \
                            (model, output, var.name)
                host.set(**{var.name: old})
            saved = host.fmu.getFMUstate()      # the step after a change is where the input acts
            assert host.step() == 0
            host.time -= 0.01
            unchanged = read_outputs(host)
            for var in inputs:
                host.fmu.setFMUstate(saved)
                # the plant's inputs change (a Boolean flips: with 16 inputs the random phase has often
                # set it already); the controller's are drawn as its expected set was found with
                host.set(**{var.name: other_value(var, value_of(host, var.name) if model == "plant" else None, rng)})
                assert host.step() == 0
                host.time -= 0.01
                if read_outputs(host) != unchanged:
                    acted.add(var.name)
            host.fmu.freeFMUstate(saved)
        # the probe can see an input act: every one of the plant's, the controller's speed (its
        # position acts only where it ends a phase)
        assert acted == ({v.name for v in inputs} if model == "plant" else ACTS_IN_ONE_STEP), acted
    finally:
        host.free()


@pytest.fixture(scope="module")
def scales(plant_dir):
    """Each plant output's largest magnitude over calibration 1 (at least 1): the scale below which
    a change in Initialization Mode is rounding (RESOLUTION)."""
    import fmpy

    result = fmpy.simulate_fmu(plant_dir, stop_time=10.0, output_interval=0.01)
    return {v.name: max(1.0, float(np.max(np.abs(np.asarray(result[v.name], float)))))
            for v in plant_table.OUTPUTS}


RESOLUTION = 1e-9
# Boolean outputs that are a threshold of a Real one with the same knowns: brake_locked is "the
# holding torque is within the brake's capacity" (Brake.torque); an input that moves brake_torque
# flips it only near the threshold, which random start values rarely reach; wheel_lift_off is "a
# normal load is clamped at 0" (VehicleBody.normal_loads), a threshold of NF and NR
THRESHOLD_OF = {"brake_locked": "brake_torque", "wheel_lift_off": "NF"}


@pytest.mark.parametrize("model", MODELS)
def test_initial_unknowns_follow_exactly_their_declared_knowns(model, plant_dir, controller_dir, scales):
    """Initialization Mode: setting one known (input or parameter) changes only the outputs declared
    dependent on it (beyond rounding: RESOLUTION of the output's scale; the controller to the bit),
    and every input an output is declared to depend on changes it for some start values; a
    constant-factor known enters linearly; the outputs after initialization are these."""
    table, start_values = MODELS[model][:2]
    host = Host(plant_dir if model == "plant" else controller_dir)
    rng = random.Random(1818)
    knowns = sorted((v for v in table.VARIABLES if v.causality in ("input", "parameter")), key=lambda v: v.name in PLANAR)
    resolution = {o: RESOLUTION * scales[o] if model == "plant" else 0.0 for o in table.INITIAL_DEPENDENCIES}
    seen = {output: set() for output in table.INITIAL_DEPENDENCIES}
    try:
        for trial in range(16 if model == "plant" else 20):
            host.reset()
            values = start_values(rng)
            host.fmu.setupExperiment(startTime=0.0)
            host.set(**values)
            host.fmu.enterInitializationMode()
            before = read_outputs(host)
            if not runnable(before):
                continue
            for var in knowns:
                old = values.get(var.name, var.start)
                host.set(**{var.name: other_value(var, old, rng, 0.2 if var.causality == "parameter" else None)})
                after = read_outputs(host)
                if runnable(after):
                    for output in before:
                        if abs(after[output] - before[output]) > resolution[output]:
                            seen[output].add(var.name)
                            assert var.name in table.INITIAL_DEPENDENCIES[output], (model, output, var.name)
                host.set(**{var.name: old})
                assert read_outputs(host) == before, var.name
            for output, known in table.CONSTANT_FACTOR:
                var = next(v for v in knowns if v.name == known)
                x1, x2 = values.get(known, var.start), other_value(var, values.get(known, var.start), rng)
                host.set(**{known: x2})
                y2 = read_outputs(host)[output]
                host.set(**{known: x1})
                y1 = read_outputs(host)[output]
                assert math.isclose(y1 * x2, y2 * x1, rel_tol=1e-12, abs_tol=1e-12), (output, known)
            host.fmu.exitInitializationMode()
            assert read_outputs(host) == before          # the initial unknowns are the start outputs
        # the inputs declared must act for some start values (a declared parameter may act only in
        # a branch random start values rarely reach: a converter table segment, a holding brake)
        inputs = {v.name for v in table.INPUTS}
        for flag, real in THRESHOLD_OF.items():      # a flag acts where its Real crosses the threshold
            if flag in seen:
                assert table.INITIAL_DEPENDENCIES[flag] == table.INITIAL_DEPENDENCIES[real]
                seen[flag] |= seen[real]
        never = {output: (set(names) & inputs) - seen[output] for output, names in table.INITIAL_DEPENDENCIES.items()
                 if (set(names) & inputs) - seen[output]}
        assert not never, f"{model}: declared but never seen to act: {never}"
    finally:
        host.free()
