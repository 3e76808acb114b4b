"""Independent importers run calibration 1 through the built FMU and agree with fmpy (same
communication step) to 1e-9 relative: libcosimpy (OSP libcosim), ecospy (Ecos), and a C master
in a separate process with a clean environment (no LD_PRELOAD, no PYTHONHOME, PATH=/usr/bin:/bin),
and libcosim's C API from a C program (no Python in the process, FMU calls from libcosim's worker
threads): the FMU's loader (fmu_src/vehicle4wd_loader) finds its Python itself."""
import os
import subprocess

import fmpy
import numpy as np
import pytest
from fmpy.model_description import read_model_description

import c_host
from system_packages import import_ecospy

STEP, STOP, N = 0.01, 10.0, 1000
COMPARED = ("vehicle_speed", "engine_speed", "NF", "NR")
TOLERANCE = 1e-9


@pytest.fixture(scope="module")
def fmpy_run(fmu):
    return fmpy.simulate_fmu(str(fmu), stop_time=STOP, output_interval=STEP)


@pytest.fixture(scope="module")
def vrs(fmu):
    md = read_model_description(str(fmu))
    return {v.name: v.valueReference for v in md.modelVariables}


def assert_agrees(rows, reference):
    """rows[i] = values of COMPARED after step i + 1."""
    rows = np.asarray(rows)
    assert rows.shape == (N, len(COMPARED))
    for j, name in enumerate(COMPARED):
        ref = reference[name][1:]
        assert np.max(np.abs(rows[:, j] - ref)) <= TOLERANCE * np.max(np.abs(ref)), name


def test_libcosimpy(fmu, fmpy_run, vrs):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.WARNING)
    execution = CosimExecution.from_step_size(step_size=int(STEP * 1e9))   # nanoseconds
    index = execution.add_local_slave(CosimLocalSlave(fmu_path=str(fmu), instance_name="car"))
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    rows = []
    for _ in range(N):
        assert execution.step()
        rows.append(observer.last_real_values(index, [vrs[n] for n in COMPARED]))
    assert_agrees(rows, fmpy_run)


def test_ecospy(fmu, fmpy_run):
    ecospy = import_ecospy()          # its native library needs libtbb12 (tests/system_packages.py)
    EcosSimulation, EcosSimulationStructure = ecospy.EcosSimulation, ecospy.EcosSimulationStructure

    structure = EcosSimulationStructure()
    structure.add_model("car", str(fmu))
    rows = []
    with EcosSimulation(structure=structure, step_size=STEP) as sim:
        sim.init()
        for _ in range(N):
            sim.step()
            rows.append([sim.get_real(f"car::{n}") for n in COMPARED])
        sim.terminate()
    assert_agrees(rows, fmpy_run)


@pytest.fixture(scope="module")
def unzipped(fmu, tmp_path_factory):
    return fmpy.extract(str(fmu), unzipdir=str(tmp_path_factory.mktemp("unzipped")))


def test_c_master_in_clean_environment(unzipped, c_master, fmpy_run, tmp_path):
    """A non-Python host: the C master of tests/c_master, in its own process with only
    PATH=/usr/bin:/bin in its environment, must exit 0 after writing the same results."""
    out = tmp_path / "c.csv"
    proc = c_host.run_master(c_master, unzipped, STEP, STOP, out, COMPARED)
    assert proc.returncode == 0, proc.stderr
    data = c_host.read_csv(out)
    assert data.shape == (N + 1, 1 + len(COMPARED))
    assert np.allclose(data[:, 0], fmpy_run["time"], atol=1e-9)
    assert_agrees(data[1:, 1:], fmpy_run)


def test_c_master_survives_bad_start_value(unzipped, c_master, tmp_path):
    """A refused start value ends the run with fmi2Discard: the C host reports it and exits
    normally (no crash, no abort at exit)."""
    proc = c_host.run_master(c_master, unzipped, 0.01, 1, tmp_path / "c.csv", ["vehicle_speed"], "mass=-5")
    assert proc.returncode == 3                      # the master's code for a non-OK FMI status
    assert "fmi2DoStep" in proc.stderr and "mass = -5.0 is outside the allowed range" in proc.stderr


def test_libcosim_c_host_in_clean_environment(fmu, fmpy_run, vrs, tmp_path):
    """A second C host of another kind: tests/c_master/cosim_host.c on libcosimc (OSP libcosim,
    FMI Library) unpacks and loads the FMU itself and calls it from its worker threads."""
    exe = c_host.compile_cosim_host(tmp_path)
    if exe is None:
        if os.environ.get("CI"):
            raise RuntimeError("CI needs gcc and libcosimpy for the libcosim C host")
        pytest.skip("gcc or libcosimpy not available")
    out = tmp_path / "cosim.csv"
    proc = subprocess.run([str(exe), str(fmu), str(STEP), str(STOP), str(out),
                           ",".join(str(vrs[n]) for n in COMPARED)],
                          env=c_host.CLEAN_ENV, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    data = c_host.read_csv(out)
    assert np.allclose(data[:, 0], fmpy_run["time"][1:], atol=1e-9)
    assert_agrees(data[:, 1:], fmpy_run)
