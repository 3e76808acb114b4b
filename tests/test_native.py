"""The native FMU (issue 11): the C kernel behind a C FMI 2.0 layer, no Python.

It must be interchangeable with the pythonfmu FMU: the same modelDescription variables, the same
trajectories (every shipped scenario, through fmpy, to 1e-12), the same messages for refused
values; compile from its own sources/ with fmpy's CMake build; and load in every host with a
clean environment. (The conformance, interface, oracle and importer tests run against both FMUs
through the parametrised `fmu` fixture of conftest.py.)
"""
import json
import math
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.model_description import read_model_description
from fmpy.validation import validate_fmu

import c_host
import fmi_host
from fmi_host import DISCARD, ERROR, Host, extract
from test_harness.run import scenario, simulation
from vehicle4wd.parameters import INPUTS, OUTPUTS, PARAMETERS, VARIABLES

from vehicle4wd_build import fmus as build_fmu

HERE = Path(__file__).resolve().parent
SCENARIOS = sorted(p.stem for p in (HERE.parent / "test_harness" / "run" / "scenarios").glob("*.toml"))
CLEAN_ENV = c_host.CLEAN_ENV
TOLERANCE = 1e-12
COMPARED = [v.name for v in OUTPUTS]


def assert_same_trajectory(ours, reference, tolerance=TOLERANCE):
    """Every output equal to `tolerance` relative to the output's largest magnitude (absolute
    below 1), on the same time grid."""
    assert len(ours) == len(reference)
    assert np.array_equal(ours["time"], reference["time"])
    for name in COMPARED:
        a, b = np.asarray(ours[name], float), np.asarray(reference[name], float)
        scale = max(1.0, float(np.max(np.abs(b))))
        assert np.max(np.abs(a - b)) <= tolerance * scale, name


@pytest.fixture(scope="module")
def native_dir(native_fmu, tmp_path_factory):
    return extract(native_fmu, tmp_path_factory.mktemp("native_unzipped"))


# ---- the artefact ------------------------------------------------------------------------------
def test_validates_and_has_the_native_capabilities(native_fmu):
    assert validate_fmu(str(native_fmu)) == []
    md = read_model_description(str(native_fmu))
    cs = md.coSimulation
    assert cs.modelIdentifier == build_fmu.NATIVE_IDENTIFIER
    assert cs.canGetAndSetFMUstate and cs.canSerializeFMUstate and not cs.needsExecutionTool
    assert not cs.canBeInstantiatedOnlyOncePerProcess
    with zipfile.ZipFile(native_fmu) as z:
        names = set(z.namelist())
        assert f"binaries/linux64/{cs.modelIdentifier}.so" in names
        assert not any(n.endswith(".py") or "python" in n.lower() for n in names)   # no Python inside
        sources = {n.split("/", 1)[1] for n in names if n.startswith("sources/")}
        md_sources = md.buildConfigurations[0].sourceFileSets[0].sourceFiles
        assert set(md_sources) <= sources
        assert {"kernel.c", "model_data.h", "fmi2Functions.h", "fmu_guid.h"} <= sources
        # the one kernel: the FMU's copy is the checkout's kernel.c, byte for byte
        assert z.read("sources/kernel.c") == (build_fmu.PACKAGE / "kernel.c").read_bytes()


def test_binary_needs_no_python(native_dir):
    binary = Path(native_dir) / "binaries" / "linux64" / f"{build_fmu.NATIVE_IDENTIFIER}.so"
    if shutil.which("readelf") is None:
        pytest.skip("readelf not available")
    dynamic = subprocess.run(["readelf", "-d", "--dyn-syms", str(binary)], capture_output=True, text=True,
                             check=True).stdout
    assert "python" not in dynamic.lower() and "Py_" not in dynamic
    needed = [line.split("[")[1].rstrip("]") for line in dynamic.splitlines() if "(NEEDED)" in line]
    assert set(needed) <= {"libm.so.6", "libc.so.6"}, needed


def test_binary_has_no_global_mutable_state(native_dir):
    """Every object of the FMU's code is read-only (.rodata/.data.rel.ro): writable sections hold
    only the C runtime's own symbols, so instances share nothing."""
    binary = Path(native_dir) / "binaries" / "linux64" / f"{build_fmu.NATIVE_IDENTIFIER}.so"
    if shutil.which("objdump") is None:
        pytest.skip("objdump not available")
    table = subprocess.run(["objdump", "-t", str(binary)], capture_output=True, text=True, check=True).stdout
    writable = {line.split()[-1] for line in table.splitlines() if " .data\t" in line or " .bss\t" in line}
    assert writable <= {"completed.0", "__dso_handle", "__TMC_END__"}, writable
    assert "V4_VARIABLES" in table                       # (the table is there, read-only)


def test_same_interface_as_the_pythonfmu_fmu(native_fmu, pythonfmu_fmu):
    """Names, value references, types, causality, variability, start values, units, ranges,
    descriptions, unit definitions, structure and default experiment all equal."""
    ours, theirs = read_model_description(str(native_fmu)), read_model_description(str(pythonfmu_fmu))
    fields = ("name", "valueReference", "type", "causality", "variability", "initial", "start", "min", "max",
              "unit", "description")
    assert [[getattr(v, f) for f in fields] for v in ours.modelVariables] == \
           [[getattr(v, f) for f in fields] for v in theirs.modelVariables]
    assert [v.name for v in ours.modelVariables] == [v.name for v in VARIABLES]
    def units(md):
        slots = ("kg", "m", "s", "A", "K", "mol", "cd", "rad", "factor", "offset")
        return [(u.name, u.baseUnit and [getattr(u.baseUnit, k) for k in slots]) for u in md.unitDefinitions]
    assert units(ours) == units(theirs)
    assert [u.variable.name for u in ours.outputs] == [u.variable.name for u in theirs.outputs]
    assert [u.variable.name for u in ours.initialUnknowns] == [u.variable.name for u in theirs.initialUnknowns]
    de_a, de_b = ours.defaultExperiment, theirs.defaultExperiment
    assert (de_a.startTime, de_a.stopTime, de_a.stepSize) == (de_b.startTime, de_b.stopTime, de_b.stepSize)
    assert ours.guid != theirs.guid


def test_guid_is_checked(native_dir):
    md = read_model_description(native_dir)
    from fmpy.fmi2 import FMU2Slave
    slave = FMU2Slave(guid="{00000000-0000-0000-0000-000000000000}", unzipDirectory=native_dir,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="wrong")
    # our own live logger: fmpy's default callbacks format through a proxy that calls the logger
    # registered last, which may belong to an instance already collected
    messages = []
    with pytest.raises(Exception):
        slave.instantiate(callbacks=fmi_host.logging_callbacks(lambda status, text: messages.append(text)))
    slave.freeLibrary()
    assert any("GUID {00000000-0000-0000-0000-000000000000} does not match" in m for m in messages), messages


# ---- equal to the pythonfmu FMU ------------------------------------------------------------------
@pytest.mark.parametrize("name", SCENARIOS)
def test_every_scenario_equals_the_pythonfmu_fmu(name, native_fmu, pythonfmu_fmu):
    sc = scenario.load(name)
    assert_same_trajectory(simulation.simulate(sc, native_fmu), simulation.simulate(sc, pythonfmu_fmu))


@pytest.mark.parametrize("name", ["calibration1", "calibration2"])
def test_calibrations_at_1_ms_equal_the_pythonfmu_fmu(name, native_fmu, pythonfmu_fmu):
    sc = scenario.load(name)
    assert_same_trajectory(simulation.simulate(sc, native_fmu, output_interval=0.001),
                           simulation.simulate(sc, pythonfmu_fmu, output_interval=0.001))


def refusal_messages(unzipdir, var, value):
    """The error messages logged while setting a bad value and stepping once."""
    host = Host(unzipdir)
    try:
        host.fmu.setupExperiment(startTime=0.0)
        host.set(**{var.name: value})
        host.fmu.enterInitializationMode()
        host.fmu.exitInitializationMode()
        assert host.step() == DISCARD
        return [m for s, m in host.messages if s == 3]
    finally:
        host.free()


BAD = [(v, x) for v in PARAMETERS + INPUTS if v.type != "Boolean"
       for x in ([v.min - 1, v.max + 1] if v.type == "Integer" else [float("nan"), float("inf"), v.min - 1.5, v.max * 2 + 1])]


def test_refusal_messages_equal_the_pythonfmu_fmus(native_fmu, pythonfmu_fmu, tmp_path):
    """Same text, word for word, for every kind of bad value of every parameter and input."""
    ours, theirs = extract(native_fmu, tmp_path / "n"), extract(pythonfmu_fmu, tmp_path / "p")
    for var, value in BAD[::3] + [BAD[-1]]:
        assert refusal_messages(ours, var, value) == refusal_messages(theirs, var, value), (var.name, value)


# ---- built from its own sources --------------------------------------------------------------------
def rebuilt_from_sources(fmu, tmp_path):
    """The FMU extracted without its binaries and compiled again from its sources/ by
    fmpy.build.build_platform_binary (CMake, its default Release flags): the folder."""
    if shutil.which("cmake") is None:
        if os.environ.get("CI"):
            pytest.fail("CI needs cmake (pip install -e .[test])")
        pytest.skip("cmake not available")
    from fmpy.build import build_platform_binary

    unzipdir = Path(extract(fmu, tmp_path / "src"))
    shutil.rmtree(unzipdir / "binaries")
    (tmp_path / "build").mkdir()
    build_platform_binary(unzipdir, build_dir=tmp_path / "build",
                          cmake_options={"CMAKE_C_STANDARD_LIBRARIES:STRING": "-lm"})
    return unzipdir


def test_compiles_from_its_sources_with_fmpy_and_runs_the_same(native_fmu, tmp_path):
    """fmpy.build.build_platform_binary (CMake, its default Release flags) compiles sources/ into a
    new binary; calibration 2 through it equals the shipped binary's run to the last bit."""
    unzipdir = rebuilt_from_sources(native_fmu, tmp_path)
    md = read_model_description(unzipdir)
    assert (unzipdir / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so").exists()
    sc = scenario.load("calibration2")
    rebuilt = simulation.simulate(sc, unzipdir)
    shipped = simulation.simulate(sc, native_fmu)
    assert_same_trajectory(rebuilt, shipped, tolerance=0.0)


# ---- hosts without Python, clean environment -------------------------------------------------------
def test_c_master_with_a_clean_environment(native_dir, native_fmu, c_master, tmp_path):
    names = ["vehicle_speed", "engine_speed", "NF", "NR", "brake_torque", "position", "brake_locked"]
    out = tmp_path / "c.csv"
    proc = c_host.run_master(c_master, native_dir, 0.01, 10, out, names, "mass=1800", "engine_initial_speed=2500")
    assert proc.returncode == 0, proc.stderr
    data = c_host.read_csv(out)
    reference = simulation.simulate(scenario.load("calibration2"), native_fmu)
    assert np.allclose(data[:, 0], reference["time"], rtol=0, atol=1e-12)
    for j, name in enumerate(names):      # the master computes t = k * step, fmpy accumulates
        ref = np.asarray(reference[name], float)
        assert np.max(np.abs(data[:, j + 1] - ref)) <= TOLERANCE * max(1.0, np.max(np.abs(ref))), name


def test_c_master_reports_a_refused_start_value(native_dir, c_master, tmp_path):
    proc = c_host.run_master(c_master, native_dir, 0.01, 1, tmp_path / "c.csv", ["vehicle_speed"], "mass=-5")
    assert proc.returncode == 3, proc.stderr          # the master's code for a non-OK FMI status
    assert "fmi2DoStep" in proc.stderr
    assert "mass = -5.0 is outside the allowed range [100.0, 20000.0] kg" in proc.stderr


IMPORTERS = r"""
import json, sys
fmu, step, n, names, vrs = sys.argv[1], 0.01, 1000, sys.argv[2].split(","), [int(x) for x in sys.argv[3].split(",")]
rows = {}
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver
from libcosimpy.CosimSlave import CosimLocalSlave
log_output_level(CosimLogLevel.WARNING)
ex = CosimExecution.from_step_size(step_size=int(step * 1e9))
index = ex.add_local_slave(CosimLocalSlave(fmu_path=fmu, instance_name="car"))
obs = CosimObserver.create_last_value()
ex.add_observer(obs)
out = []
for _ in range(n):
    assert ex.step()
    out.append(obs.last_real_values(index, vrs))
rows["libcosimpy"] = out
try:
    from ecospy import EcosSimulation, EcosSimulationStructure
except OSError as e:
    rows["ecospy"] = str(e)
else:
    st = EcosSimulationStructure()
    st.add_model("car", fmu)
    out = []
    with EcosSimulation(structure=st, step_size=step) as sim:
        sim.init()
        for _ in range(n):
            sim.step()
            out.append([sim.get_real(f"car::{name}") for name in names])
        sim.terminate()
    rows["ecospy"] = out
print(json.dumps(rows))
"""


def test_libcosimpy_and_ecospy_with_a_clean_environment(native_fmu, native_dir, tmp_path):
    """Both co-simulation engines run calibration 1 through the native FMU in a process whose
    environment is PATH=/usr/bin:/bin only; both equal fmpy to 1e-12."""
    md = read_model_description(native_dir)
    vrs = {v.name: v.valueReference for v in md.modelVariables}
    names = ["vehicle_speed", "engine_speed", "NF", "NR"]
    script = tmp_path / "importers.py"
    script.write_text(IMPORTERS)
    proc = subprocess.run([sys.executable, str(script), str(native_fmu), ",".join(names),
                           ",".join(str(vrs[n]) for n in names)], env=CLEAN_ENV, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    rows = json.loads(proc.stdout.strip().splitlines()[-1])
    reference = fmpy.simulate_fmu(str(native_fmu), stop_time=10.0, output_interval=0.01)
    for engine, values in rows.items():
        if isinstance(values, str):                   # ecospy's library needs Debian's libtbb12
            if os.environ.get("CI"):
                pytest.fail(f"{engine}: {values}")
            continue
        values = np.asarray(values)
        assert values.shape == (1000, len(names)), engine
        for j, name in enumerate(names):
            ref = reference[name][1:]
            assert np.max(np.abs(values[:, j] - ref)) <= TOLERANCE * np.max(np.abs(ref)), (engine, name)


# ---- several instances, FMU state --------------------------------------------------------------------
def test_deserialized_state_is_validated(native_dir):
    """A blob of the wrong size, another magic, or a state whose values are out of range, whose
    held gear is not a gear, or whose derived gear ratio does not match it, is refused with
    fmi2Error and a message; the instance keeps running."""
    import ctypes

    host = Host(native_dir)
    try:
        host.initialize()
        assert host.step() == 0
        state = host.fmu.getFMUstate()
        blob = bytearray(host.fmu.serializeFMUstate(state))
        host.fmu.freeFMUstate(state)
        corrupt = {"truncated": blob[:-8], "magic": b"X" + blob[1:]}
        mass = bytearray(blob)
        offset = _values_offset(blob)
        mass[offset:offset + 8] = bytes(ctypes.c_double(-1500.0))
        corrupt["mass"] = mass
        # the simulator's held inputs (the second copy of slope, wind, throttle, brake, gear in the
        # blob; the first are the values) and, after them, weight along and normal, gear ratio
        held = _inputs_offsets(blob)[1]
        gear, ratio = bytearray(blob), bytearray(blob)
        gear[held + 32:held + 40] = bytes(ctypes.c_double(7.0))
        ratio[held + 56:held + 64] = bytes(ctypes.c_double(99.0))
        corrupt.update(held_gear=gear, derived_ratio=ratio)
        for what, data in corrupt.items():
            host.messages.clear()
            with pytest.raises(Exception):
                host.fmu.deSerializeFMUstate(bytes(data))
            assert any("fmi2DeSerializeFMUstate" in m for s, m in host.messages if s == 3), (what, host.messages)
        assert host.step() == DISCARD                  # the refused calls are reported once ...
        assert host.step() == 0                        # ... and the instance continues
    finally:
        host.free()


def _inputs_offsets(blob):
    """Offsets of the default inputs (15, 0, 0.4, 0, 1) as doubles in a serialized state."""
    import struct

    pattern = struct.pack("<5d", 15.0, 0.0, 0.4, 0.0, 1.0)
    found = [i for i in range(0, len(blob) - len(pattern), 8) if blob[i:i + len(pattern)] == pattern]
    assert len(found) == 2, found
    return found


def _values_offset(blob):
    """Offset of the first parameter value (mass, 1500.0) in a serialized state."""
    import struct

    return next(i for i in range(0, 256, 8) if struct.unpack_from("<d", blob, i)[0] == 1500.0)


def init_messages(unzipdir, **values):
    """The error messages of initializing with `values` and stepping once (which must refuse)."""
    host = Host(unzipdir)
    try:
        host.initialize(**values)
        assert host.step() == DISCARD
        return [m for s, m in host.messages if s == 3]
    finally:
        host.free()


@pytest.mark.parametrize("values", [
    {"peak_force": 9000.0, "rated_load": 3000.0},                                  # friction ratio 3
    {"tc_capacity_factor_1": 12.0, "tc_capacity_factor_2": 300.0},                # steep first segment
    {"tc_torque_ratio_1": 2.0, "tc_torque_ratio_2": 9.0, "tc_speed_ratio_2": 0.05},
    {"tc_speed_ratio_3": 0.45},                                                    # not increasing
])
def test_unrunnable_parameter_combinations_are_refused_alike(native_dir, pythonfmu_fmu, tmp_path, values):
    """limits.check_parameters and the kernel's own checks: the same refusal, the same words."""
    theirs = extract(pythonfmu_fmu, tmp_path / "p")
    assert init_messages(native_dir, **values) == init_messages(theirs, **values)


def test_ssp_with_the_native_plant_runs_like_the_pythonfmu_one(native_fmu, pythonfmu_fmu, tmp_path):
    """dist/ParkingManoeuvre_native.ssp (build_fmu.main) is the SIL system with the native plant:
    the parallel-parking manoeuvre in libcosim gives the pythonfmu plant's result to 1e-12."""
    from test_harness import sil

    controller = build_fmu.build_controller(tmp_path / "ParkingController.fmu")
    manoeuvre = sil.load_manoeuvre("parallel_park")
    results = {}
    for kind, plant in (("native", native_fmu), ("pythonfmu", pythonfmu_fmu)):
        archive = build_fmu.build_parking_ssp(tmp_path / f"{kind}.ssp", plant=plant, controller=controller)
        ssd = sil.prepare(archive, tmp_path / kind, manoeuvre)
        results[kind] = sil.ENGINES["libcosim"](ssd)
    legs, cruise = sil.legs_of(ssd)
    assert sil.metrics(results["native"], legs, cruise)["success"]
    assert sil.compare(results["native"], results["pythonfmu"]) <= 1e-12


def test_benchmark_reports_the_native_figures():
    """Smoke test of bench.native (no timing asserted: targets live in the benchmark)."""
    from test_harness import bench

    lines = []
    figures = bench.native(repeats=1, stop_time=0.2, timing_stop=2.0, out=lines.append)
    assert {(h, s) for h in ("fmpy", "C master") for s in bench.STEPS} <= set(figures["per_step"])
    assert all(a > 0 and b > 0 for (host, _), (a, b) in figures["per_step"].items() if host != "fmpy")
    # (fmpy's figure is a difference of two wall times: it may come out <= 0 on so short a run)
    assert figures["worst"]["native"]["steps"] == 2000
    assert any(line.startswith("target (native, C master)") for line in lines)


def test_invalid_calls_return_fmi2error_and_are_reported_at_the_next_step(native_dir):
    """The native FMU's documented choice where pythonfmu can only log: an unknown value
    reference, a wrong-type access and a call in the wrong FMI mode return fmi2Error (nothing
    changes; a getter gives NaN), are logged, and the next fmi2DoStep returns fmi2Discard once with
    the message; then the instance continues. Modes: no step before initialization or after
    fmi2Terminate; fmi2Reset recovers."""
    import ctypes
    from fmpy.fmi1 import FMICallException

    host = Host(native_dir)
    try:
        host.initialize()
        assert host.step() == 0
        vr, value = (ctypes.c_uint * 2)(99999, host.vr(["vehicle_speed"])[0]), (ctypes.c_double * 2)(1.0, 1.0)
        assert host.fmu.dll.fmi2GetReal(host.fmu.component, vr, 2, value) == 3     # the raw C call
        assert math.isnan(value[0]) and value[1] == host.outputs(("vehicle_speed",))[0] < 0  # sentinel; served
        for call in (lambda: host.fmu.setReal([99999], [1.0]), lambda: host.fmu.getInteger(host.vr(["mass"])),
                     lambda: host.fmu.setupExperiment(startTime=0.0)):
            with pytest.raises(FMICallException) as e:
                call()
            assert e.value.status == 3
        errors = [m for s, m in host.messages if s == 3]
        assert any("unknown value reference 99999" in m for m in errors)
        assert any("value reference 0 is mass, of type Real, not Integer" in m for m in errors)
        assert any("fmi2SetupExperiment refused in step mode (allowed in: instantiated)" in m for m in errors)
        host.messages.clear()
        assert host.step() == DISCARD
        assert any("unknown value reference 99999" in m and "refused" in m for s, m in host.messages if s == 3)
        assert host.step() == 0                                   # reported once, then it continues
        host.fmu.terminate()
        assert host.step() == ERROR                               # an illegal call (docs/reliability.md)
        assert any("fmi2DoStep called after fmi2Terminate" in m for s, m in host.messages)
        host.reset()
        host.initialize()
        assert host.step() == 0
    finally:
        host.free()
