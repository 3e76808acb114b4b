"""The FMI 3.0 edition of the native FMU (issue 18): dist/Vehicle4WD_native_fmi3.fmu.

The same kernel and model side (fmu_src/native/fmi_common.c) as the FMI 2.0 native FMU behind
fmu_src/native/fmi3_vehicle4wd.c. It must validate (fmpy), declare the FMI 2.0 FMU's variables in
FMI 3.0 types with the same names and value references, run every shipped scenario in fmpy and
calibration 1 in a second FMI 3.0 importer (ecospy: Ecos on fmi4c) to 1e-12 of the FMI 2.0 native
FMU, save and restore its state (also serialized, also into another instance), refuse bad values
and invalid calls with the FMI 2.0 layer's messages, and compile from its own sources/ with fmpy's
CMake build (buildDescription.xml).
"""
import ctypes
import math
import os
import shutil
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.model_description import read_model_description
from fmpy.validation import validate_fmu

from vehicle4wd_build import fmus as build_fmu
from fmi_host import DISCARD, ERROR, OK, Host, Host3, extract
from test_harness.run import scenario, simulation
from test_native import BAD, SCENARIOS, assert_same_trajectory, rebuilt_from_sources
from system_packages import import_ecospy

FMU_KINDS = ("native",)
TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}


@pytest.fixture(scope="module")
def fmi3_fmu(tmp_path_factory):
    return build_fmu.build_native_fmi3(tmp_path_factory.mktemp("fmi3") / "Vehicle4WD_native_fmi3.fmu")


@pytest.fixture(scope="module")
def fmi3_dir(fmi3_fmu, tmp_path_factory):
    return extract(fmi3_fmu, tmp_path_factory.mktemp("fmi3_unzipped"))


@pytest.fixture(scope="module")
def native_dir(native_fmu, tmp_path_factory):
    return extract(native_fmu, tmp_path_factory.mktemp("native_unzipped"))


# ---- the artefact --------------------------------------------------------------------------------
def test_validates_with_the_platforms_and_sources(fmi3_fmu):
    assert validate_fmu(str(fmi3_fmu)) == []
    import zipfile
    with zipfile.ZipFile(fmi3_fmu) as z:
        names = set(z.namelist())
    assert {"sources/buildDescription.xml", "sources/fmi3_vehicle4wd.c", "sources/fmi_common.c", "sources/kernel.c",
            "sources/fmi3Functions.h"} <= names
    platforms, _ = build_fmu.native_platforms()
    for platform in platforms:
        spec = build_fmu.PLATFORMS[platform]
        assert f"binaries/{spec['fmi3']}/{build_fmu.FMI3_IDENTIFIER}{spec['suffix']}" in names
    md = read_model_description(str(fmi3_fmu))
    cs = md.coSimulation
    assert (cs.canGetAndSetFMUstate, cs.canSerializeFMUstate, cs.canHandleVariableCommunicationStepSize) == (True,) * 3
    assert not cs.hasEventMode


def test_same_variables_and_structure_as_the_fmi2_fmu(fmi3_fmu, native_fmu):
    """Names, value references, causality, variability, start, range, unit and description of every
    variable as in the FMI 2.0 FMU, in FMI 3.0 types; `time` is the one independent variable; the
    ModelStructure lists the same outputs and initial unknowns with the same dependencies."""
    md2, md3 = read_model_description(str(native_fmu)), read_model_description(str(fmi3_fmu))
    v3 = {v.name: v for v in md3.modelVariables}
    time = v3.pop("time")
    assert (time.causality, time.valueReference) == ("independent", build_fmu.FMI3_TIME_VR)
    assert time.valueReference not in {v.valueReference for v in md2.modelVariables}
    assert list(v3) == [v.name for v in md2.modelVariables]
    for v in md2.modelVariables:
        w = v3[v.name]
        assert w.type == TYPES[v.type], v.name
        for attribute in ("valueReference", "causality", "variability", "unit", "min", "max", "description"):
            assert getattr(w, attribute) == getattr(v, attribute), (v.name, attribute)
        assert str(w.start).lower() == str(v.start).lower(), v.name

    def structure(unknowns):
        return [(u.variable.name, None if u.dependencies is None else [d.name for d in u.dependencies],
                 u.dependenciesKind) for u in unknowns]
    assert structure(md3.outputs) == structure(md2.outputs)
    assert structure(md3.initialUnknowns) == structure(md2.initialUnknowns)


def exported_symbols(binary, platform):
    """The names a binary exports: from the ELF dynamic symbol table, or the PE export table."""
    import re
    import subprocess

    if platform == "win64":
        text = subprocess.run(["x86_64-w64-mingw32-objdump", "-p", str(binary)], capture_output=True, text=True,
                              check=True).stdout
        table = text.split("[Ordinal/Name Pointer] Table")[1]
        return set(re.findall(r"\]\s+(fmi\w+)", table))
    nm = "aarch64-linux-gnu-nm" if platform == "aarch64-linux" else "nm"
    text = subprocess.run([nm, "-D", "--defined-only", str(binary)], capture_output=True, text=True, check=True).stdout
    return {line.split()[-1] for line in text.splitlines() if line.split() and line.split()[-1].startswith("fmi")}


@pytest.mark.parametrize("platform", list(build_fmu.PLATFORMS))
def test_every_platform_binary_exports_the_fmi3_api(fmi3_dir, platform):
    """Every platform's binary exports every function of fmi3Functions.h, and nothing else (the
    cross-built ones run in tests/test_platforms.py)."""
    import re

    spec = build_fmu.PLATFORMS[platform]
    binary = Path(fmi3_dir) / "binaries" / spec["fmi3"] / f"{build_fmu.FMI3_IDENTIFIER}{spec['suffix']}"
    tool = {"win64": "x86_64-w64-mingw32-objdump", "aarch64-linux": "aarch64-linux-gnu-nm"}.get(platform, "nm")
    if not binary.exists() or shutil.which(tool) is None:
        if os.environ.get("CI"):
            pytest.fail(f"CI builds and inspects every platform: no {binary.name} for {platform} or no {tool}")
        pytest.skip(f"no {platform} binary or no {tool} here")
    header = (build_fmu.fmi_headers() / "fmi3Functions.h").read_text()
    api = set(re.findall(r"FMI3_Export\s+fmi3\w+TYPE\s+(fmi3\w+);", header))
    assert len(api) > 60
    assert exported_symbols(binary, platform) == api


# ---- the same trajectories as the FMI 2.0 FMU ----------------------------------------------------------
@pytest.mark.parametrize("name", SCENARIOS)
def test_every_scenario_equals_the_fmi2_fmu_in_fmpy(name, fmi3_fmu, native_fmu):
    sc = scenario.load(name)
    assert_same_trajectory(simulation.simulate(sc, fmi3_fmu), simulation.simulate(sc, native_fmu))


@pytest.mark.parametrize("name", ["calibration2", "park_gear_change"])
def test_fixed_step_mode_equals_the_fmi2_fmu(name, fmi3_fmu, native_fmu):
    """The fixed-step mode (solver = 1: RK4 substeps of fixed_step) through the FMI 3.0 layer: the FMI 2.0
    FMU's trajectory, and not the adaptive one (the mode is in effect)."""
    sc = scenario.load(name).with_values(solver=1, fixed_step=0.002)
    fixed = simulation.simulate(sc, fmi3_fmu)
    assert_same_trajectory(fixed, simulation.simulate(sc, native_fmu), tolerance=0.0)
    adaptive = simulation.simulate(scenario.load(name), fmi3_fmu)
    assert not np.array_equal(fixed["vehicle_speed"], adaptive["vehicle_speed"])
    assert np.allclose(fixed["vehicle_speed"], adaptive["vehicle_speed"], rtol=0, atol=1e-3)


def test_ecospy_runs_calibration1_like_the_fmi2_fmu(fmi3_fmu, native_fmu):
    """A second FMI 3.0 importer: Ecos (ecospy, FMI 3.0 through fmi4c), calibration 1 (the
    defaults) at 10 ms, against fmpy running the FMI 2.0 FMU."""
    ecospy = import_ecospy()          # its native library needs libtbb12 (tests/system_packages.py)
    EcosSimulation, EcosSimulationStructure = ecospy.EcosSimulation, ecospy.EcosSimulationStructure
    names = ("vehicle_speed", "engine_speed", "NF", "NR", "brake_torque", "acceleration")
    structure = EcosSimulationStructure()
    structure.add_model("car", str(fmi3_fmu))
    rows = []
    with EcosSimulation(structure=structure, step_size=0.01) as sim:
        sim.init()
        for _ in range(1000):
            sim.step()
            rows.append([sim.get_real(f"car::{n}") for n in names] + [sim.get_integer("car::gear"),
                                                                       sim.get_bool("car::engine_stalled")])
        sim.terminate()
    rows = np.asarray(rows, float)
    reference = fmpy.simulate_fmu(str(native_fmu), stop_time=10.0, output_interval=0.01)
    for j, name in enumerate(names):
        ref = reference[name][1:]
        assert np.max(np.abs(rows[:, j] - ref)) <= 1e-12 * max(1.0, np.max(np.abs(ref))), name
    assert (rows[:, -2] == 1).all() and (rows[:, -1] == 0).all()
    assert abs(rows[-1, 0] * 3.6 - 16.40) < 0.01         # the README's calibration 1 figure


def test_compiles_from_its_sources_with_fmpy_and_runs_the_same(fmi3_fmu, tmp_path):
    """fmpy.build.build_platform_binary reads sources/buildDescription.xml and compiles a new
    binary; calibration 2 through it equals the shipped binary's run to the last bit."""
    unzipdir = rebuilt_from_sources(fmi3_fmu, tmp_path)
    assert (unzipdir / "binaries" / "x86_64-linux" / f"{build_fmu.FMI3_IDENTIFIER}.so").exists()
    sc = scenario.load("calibration2")
    assert_same_trajectory(simulation.simulate(sc, unzipdir), simulation.simulate(sc, fmi3_fmu), tolerance=0.0)


# ---- the FMI 3.0 calls -------------------------------------------------------------------------------
def test_state_save_restore_and_serialize(fmi3_dir):
    """fmi3GetFMUState / SetFMUState go back in time and repeat the steps exactly; a serialized
    state restores into another instance, which then continues exactly as the first."""
    host, other = Host3(fmi3_dir), Host3(fmi3_dir, "other")
    try:
        host.initialize(mass=1800.0, engine_initial_speed=2500.0)
        for _ in range(100):
            assert host.step() == OK
        state = host.fmu.getFMUState()
        blob = host.fmu.serializeFMUState(state)
        saved_time = host.time
        trace = []
        for _ in range(50):
            assert host.step() == OK
            trace.append(host.outputs())
        host.fmu.setFMUState(state)
        host.time = saved_time
        assert host.fmu.getFloat64([build_fmu.FMI3_TIME_VR]) == [pytest.approx(1.0, abs=1e-12)]
        again = []
        for _ in range(50):
            assert host.step() == OK
            again.append(host.outputs())
        assert again == trace
        host.fmu.freeFMUState(state)

        other.initialize()
        restored = other.fmu.deserializeFMUState(blob)
        other.fmu.setFMUState(restored)
        other.fmu.freeFMUState(restored)
        other.time = saved_time
        copied = []
        for _ in range(50):
            assert other.step() == OK
            copied.append(other.outputs())
        assert copied == trace
        assert other.fmu.getInt32(other.vr(["gear"])) == [1]
    finally:
        host.free()
        other.free()


def test_corrupt_serialized_state_is_refused(fmi3_dir):
    host = Host3(fmi3_dir)
    try:
        host.initialize()
        assert host.step() == OK
        state = host.fmu.getFMUState()
        blob = host.fmu.serializeFMUState(state)
        host.fmu.freeFMUState(state)
        middle = len(blob) // 2
        # the FMI 2.0 FMU's state envelope (format version, size, CRC-32) and its loader's messages
        for data, reason in ((blob[:-8], "a truncated or extended FMU state"),
                             (b"X" + blob[1:], "not a serialized state of this FMU"),
                             (blob[:middle] + bytes([blob[middle] ^ 0x01]) + blob[middle + 1:],
                              "a corrupted FMU state (checksum mismatch)")):
            host.messages.clear()
            with pytest.raises(FMICallException):
                host.fmu.deserializeFMUState(data)
            assert any(m.startswith(f"fmi3DeserializeFMUState refused: {reason}") for s, m in host.messages
                       if s == ERROR), (reason, host.messages)
        assert host.step() == DISCARD                # reported once ...
        assert host.step() == OK                     # ... and the instance continues
    finally:
        host.free()


def refusal_messages(host_class, unzipdir, var, value):
    """The error messages logged while setting a bad value and stepping once (which must be discarded)."""
    host = host_class(unzipdir)
    try:
        host.set(**{var.name: value})
        host.initialize()
        assert host.step() == DISCARD
        if isinstance(host, Host3):
            assert host.terminate              # the FMU asks to end, as fmi2Terminated does
        return [m for s, m in host.messages if s == ERROR]
    finally:
        host.free()


def test_bad_values_are_refused_with_the_fmi2_messages(fmi3_dir, native_dir):
    """Every kind of bad value of every parameter and input: the same words as the FMI 2.0 FMU."""
    for var, value in BAD[::3] + [BAD[-1]]:
        assert refusal_messages(Host3, fmi3_dir, var, value) == refusal_messages(Host, native_dir, var, value), \
            (var.name, value)


def test_a_refused_value_is_cleared_by_a_valid_one_and_reset_recovers(fmi3_dir):
    host = Host3(fmi3_dir)
    try:
        host.initialize()
        host.set(throttle=1.5)
        assert host.step() == DISCARD and host.terminate
        assert any("throttle = 1.5 is outside the allowed range [0.0, 1.0]" in m for s, m in host.messages)
        host.set(throttle=0.5)
        assert host.step() == OK and not host.terminate
        host.fmu.reset()
        host.initialize(start_time=5.0)
        assert host.fmu.getFloat64([build_fmu.FMI3_TIME_VR]) == [5.0]
        assert host.step() == OK
    finally:
        host.free()


def test_invalid_calls_return_fmi3error_and_are_reported_at_the_next_step(fmi3_dir):
    host = Host3(fmi3_dir)
    try:
        host.initialize()
        assert host.step() == OK
        speed = host.vr(["vehicle_speed"])[0]
        vr, value = (ctypes.c_uint * 2)(99999, speed), (ctypes.c_double * 2)(1.0, 1.0)
        assert host.fmu.dll.fmi3GetFloat64(host.fmu.component, vr, 2, value, 2) == ERROR
        assert math.isnan(value[0]) and value[1] == host.outputs(("vehicle_speed",))[0]    # sentinel; served
        assert host.fmu.dll.fmi3GetFloat64(host.fmu.component, vr, 2, value, 3) == ERROR     # 3 values, 2 refs
        floats = (ctypes.c_float * 1)()
        assert host.fmu.dll.fmi3GetFloat32(host.fmu.component, vr, 1, floats, 1) == ERROR
        for call in (lambda: host.fmu.getInt32(host.vr(["mass"])), lambda: host.fmu.setFloat64([build_fmu.FMI3_TIME_VR], [1.0]),
                     lambda: host.fmu.enterInitializationMode(), lambda: host.fmu.enterEventMode()):
            with pytest.raises(FMICallException) as e:
                call()
            assert e.value.status == ERROR
        errors = [m for s, m in host.messages if s == ERROR]
        for text in ("fmi3GetFloat64: unknown value reference 99999", "3 values for 2 value references",
                     "fmi3GetFloat32: this FMU has no Float32 variables", "value reference 0 is mass, of type Float64, not Int32",
                     "time (value reference 1000000) is the independent variable",
                     "fmi3EnterInitializationMode refused in step mode (allowed in: instantiated)",
                     "fmi3EnterEventMode: this FMU has no event mode"):
            assert any(text in m for m in errors), (text, errors)
        host.messages.clear()
        assert host.step() == DISCARD
        assert any("unknown value reference 99999" in m for s, m in host.messages if s == ERROR)
        assert host.step() == OK
        host.fmu.terminate()
        assert host.step() == ERROR                               # an illegal call (docs/reliability.md)
        assert any("fmi3DoStep called after fmi3Terminate" in m for s, m in host.messages)
    finally:
        host.free()


def test_instantiation_token_and_interface_type_are_checked(fmi3_dir):
    from fmpy.fmi3 import FMU3Model, FMU3Slave

    md = read_model_description(fmi3_dir)
    messages = []

    def log(_environment, status, _category, message):
        messages.append(message.decode())
    wrong = FMU3Slave(guid="{00000000-0000-0000-0000-000000000000}", unzipDirectory=fmi3_dir,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="wrong")
    with pytest.raises(Exception):
        wrong.instantiate(logMessage=log)
    with pytest.raises(Exception):
        FMU3Slave(guid=md.guid, unzipDirectory=fmi3_dir, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="events").instantiate(eventModeUsed=True, logMessage=log)
    with pytest.raises(Exception):
        FMU3Model(guid=md.guid, unzipDirectory=fmi3_dir, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="me").instantiate(logMessage=log)
    assert any("instantiation token does not match" in m for m in messages)
    assert any("eventModeUsed must be false" in m for m in messages)
    assert any("co-simulation only" in m for m in messages)


def test_null_instance_name_is_refused_with_a_message(fmi3_dir):
    """As the FMI 2.0 layer's fmi2Instantiate (issue 19): a NULL instanceName gives no instance and a
    message, never a crash."""
    from fmpy.fmi3 import FMU3Slave, fmi3IntermediateUpdateCallback, fmi3LogMessageCallback

    md = read_model_description(fmi3_dir)
    fmu = FMU3Slave(guid=md.guid, unzipDirectory=fmi3_dir, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="unused")
    messages = []
    log = fmi3LogMessageCallback(lambda _environment, status, _category, message: messages.append(message.decode()))
    instance = fmu.dll.fmi3InstantiateCoSimulation(None, md.guid.encode(), None, False, True, False, False,
                                                   None, 0, None, log, fmi3IntermediateUpdateCallback())
    assert not instance
    assert messages == ["fmi3InstantiateCoSimulation: instanceName is NULL"]
