"""From the wheel: `pip wheel .` installed (not editable) into a fresh venv, the FMUs built there
(from the wheel's own sources, in an empty folder, the user cache in a temporary folder) run in
the C master (tests/c_master) with a clean environment, exactly like the FMUs built from the
clone. The wheel must carry what the loader needs (v4_fmi_common.h): without it the build writes
FMUs with pythonfmu's bare wrapper, which a C host cannot load (undefined symbol _Py_NoneStruct).
.ci/wheel_test runs the README's main commands from the wheel."""
import os
import subprocess
import sys
import venv
from pathlib import Path

import fmpy
import numpy as np
import pytest

import c_host
from vehicle4wd_build import fmus as build_fmu

ROOT = Path(__file__).resolve().parent.parent
STEP, STOP = 0.01, 1.0
PLANT_NAMES = ["vehicle_speed", "engine_speed", "position"]
CONTROLLER_NAMES = ["throttle", "brake", "gear", "phase", "speed_reference"]
CONTROLLER_INPUTS = ("wheel_pulse_count=3", "wheel_speed_measured=0.4", "gear_engaged=-1")


@pytest.fixture(scope="module")
def wheel_python(tmp_path_factory):
    """The Python of a fresh venv with the wheel installed (the dependencies seen from this one)."""
    tmp = tmp_path_factory.mktemp("wheel")
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation",
                    "-w", str(tmp / "dist"), str(ROOT)], check=True, capture_output=True, timeout=600)
    venv.create(tmp / "venv", system_site_packages=True, with_pip=False)
    python = tmp / "venv" / "bin" / "python"
    wheel = next((tmp / "dist").glob("vehicle4wd-*.whl"))
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "-q", "--no-deps", str(wheel)],
                   check=True, capture_output=True, timeout=600)
    return python


@pytest.fixture(scope="module")
def wheel_fmus(wheel_python, tmp_path_factory):
    """(plant, controller) built by the wheel's build in an empty folder, and its stderr."""
    work = tmp_path_factory.mktemp("empty")
    env = {k: v for k, v in os.environ.items() if k not in ("VEHICLE4WD_BUILD_DIR", "PYTHONPATH")}
    env["XDG_CACHE_HOME"] = str(work / "cache")
    code = ("import sys, vehicle4wd_build, vehicle4wd_loader\n"
            "from vehicle4wd_build import fmus, paths\n"
            "assert paths.CLONE is None, paths.CLONE\n"
            "print(fmus.build(paths.DIST / 'Vehicle4WD.fmu'))\n"
            "print(fmus.build_controller())\n")
    proc = subprocess.run([str(wheel_python), "-c", code], cwd=work, env=env, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "no loader" not in proc.stderr, proc.stderr
    plant, controller = (Path(p) for p in proc.stdout.split()[-2:])
    assert str(plant).startswith(str(work / "cache")) and str(controller).startswith(str(work / "cache"))
    return plant, controller


def run_in_c_master(c_master, fmu, folder, names, *start):
    unzipped = fmpy.extract(str(fmu), unzipdir=str(folder / "unzipped"))
    proc = c_host.run_master(c_master, unzipped, STEP, STOP, folder / "c.csv", names, *start)
    assert proc.returncode == 0, proc.stderr
    return c_host.read_csv(folder / "c.csv")


def test_wheel_built_plant_runs_in_a_clean_c_host_like_the_clone_built_one(wheel_fmus, c_master, pythonfmu_fmu,
                                                                           tmp_path):
    (tmp_path / "wheel").mkdir()
    (tmp_path / "clone").mkdir()
    wheel = run_in_c_master(c_master, wheel_fmus[0], tmp_path / "wheel", PLANT_NAMES, *c_host.CALIBRATION1_INPUTS)
    clone = run_in_c_master(c_master, pythonfmu_fmu, tmp_path / "clone", PLANT_NAMES, *c_host.CALIBRATION1_INPUTS)
    assert wheel.shape == (round(STOP / STEP) + 1, len(PLANT_NAMES) + 1)
    assert wheel[-1, 1] > 0.5                      # calibration 1 accelerates uphill from rest
    np.testing.assert_array_equal(wheel, clone)


def test_wheel_built_controller_runs_in_a_clean_c_host_like_the_clone_built_one(wheel_fmus, c_master, tmp_path):
    (tmp_path / "wheel").mkdir()
    (tmp_path / "clone").mkdir()
    clone_fmu = build_fmu.build_controller(tmp_path / "ParkingController.fmu")
    wheel = run_in_c_master(c_master, wheel_fmus[1], tmp_path / "wheel", CONTROLLER_NAMES, *CONTROLLER_INPUTS)
    clone = run_in_c_master(c_master, clone_fmu, tmp_path / "clone", CONTROLLER_NAMES, *CONTROLLER_INPUTS)
    assert wheel.shape == (round(STOP / STEP) + 1, len(CONTROLLER_NAMES) + 1)
    assert np.any(wheel[:, 1:] != 0.0)             # the law requests something
    np.testing.assert_array_equal(wheel, clone)
