import os
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "fmu_src"))      # the tests import the controller's modules (parking_controller)

from vehicle4wd_build import fmus as build_fmu  # noqa: E402
from vehicle4wd import kernel  # noqa: E402
from oracle import RPM, Oracle  # noqa: E402
from test_harness.run import scenario, simulation  # noqa: E402

# the in-process tests use the compiled kernel as the FMU does (the build compiles it too)
_, KERNEL_PROBLEM = kernel.compile_kernel()
if KERNEL_PROBLEM and os.environ.get("CI"):
    raise RuntimeError(f"CI needs the compiled kernel: {KERNEL_PROBLEM}")

CALIBRATIONS = {
    "calibration1": dict(fmu={}, oracle={}),
    "calibration2": dict(fmu={"mass": 1800.0, "engine_initial_speed": 2500.0},
                         oracle={"mass": 1800.0, "we0": 2500 * RPM}),
}


# The FMUs of the product: the pythonfmu FMU and the native FMU (issue 11) of the same kernel.
# Every test that takes the `fmu` fixture runs against both, except in the modules listed here
# (tests of pythonfmu-specific machinery); a module may also set FMU_KINDS = ("pythonfmu",).
FMU_KINDS = ("pythonfmu", "native")
PYTHONFMU_ONLY_MODULES = set()


@pytest.fixture(scope="session")
def pythonfmu_fmu(tmp_path_factory):
    """The pythonfmu FMU built from this checkout, once per test session."""
    return build_fmu.build(tmp_path_factory.mktemp("fmu") / "Vehicle4WD.fmu")


@pytest.fixture(scope="session")
def native_fmu(tmp_path_factory):
    """The native FMU (C kernel + C FMI layer, no Python) built from this checkout."""
    return build_fmu.build_native(tmp_path_factory.mktemp("native") / "Vehicle4WD_native.fmu")


@pytest.fixture(scope="session")
def native_parking_ssp(native_fmu, tmp_path_factory):
    """The parking SSP (the shipped manoeuvre) with the native plant and the reference ECU built
    from this checkout: what closed-loop sweeps and campaigns run by default."""
    from vehicle4wd_build import system

    tmp = tmp_path_factory.mktemp("native_ssp")
    return system.build_ssp(tmp / "ParkingManoeuvre_native.ssp", native_fmu,
                            build_fmu.build_controller(tmp / "ParkingController.fmu"))


@pytest.fixture(scope="session", params=FMU_KINDS)
def fmu(request):
    """The FMU under test: each of FMU_KINDS in turn (see pytest_collection_modifyitems)."""
    return request.getfixturevalue(f"{request.param}_fmu")


def pytest_collection_modifyitems(config, items):
    """Deselect the `fmu` variants a module does not apply to."""
    keep, drop = [], []
    for item in items:
        kind = getattr(getattr(item, "callspec", None), "params", {}).get("fmu")
        module = getattr(item, "module", None)
        kinds = getattr(module, "FMU_KINDS", FMU_KINDS)
        if module is not None and module.__name__ in PYTHONFMU_ONLY_MODULES:
            kinds = ("pythonfmu",)
        (drop if kind is not None and kind not in kinds else keep).append(item)
    if drop:
        config.hook.pytest_deselected(items=drop)
        items[:] = keep


@pytest.fixture(scope="session")
def run_fmu(fmu):
    """run_fmu(scenario_name, output_interval, **values) -> fmpy result (cached); a value for an
    input makes it constant."""
    cache = {}

    def run(name, output_interval=None, **start_values):
        key = (name, output_interval, tuple(sorted(start_values.items())))
        if key not in cache:
            sc = scenario.load(name).with_values(**start_values)
            cache[key] = simulation.simulate(sc, fmu, output_interval=output_interval)
        return cache[key]
    return run


@pytest.fixture(scope="session")
def oracle_run():
    """oracle_run(calibration) -> (t, y) on a 1 ms grid over 10 s, from scipy Radau 1e-9 (cached)."""
    cache = {}

    def run(name):
        if name not in cache:
            cache[name] = Oracle(**CALIBRATIONS[name]["oracle"]).simulate(np.linspace(0.0, 10.0, 10001))
        return cache[name]
    return run


@pytest.fixture(scope="session")
def c_master(tmp_path_factory):
    """The C master of tests/c_master, compiled once per session (CI must have gcc)."""
    import c_host
    exe = c_host.compile_master(tmp_path_factory.mktemp("c_master"))
    if exe is None:
        if os.environ.get("CI"):
            raise RuntimeError("CI needs gcc for the C master")
        pytest.skip("gcc not available")
    return exe
