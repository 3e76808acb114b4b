"""The shipped kind of SSP archive runs the same manoeuvre in every engine that installs here, with
no edit of the archive: libcosim and the project's fmpy master (bit-identical), ecospy (initialized
with the archive's parameter set) and fmpy.ssp.simulate_ssp (given the archive's system .ssv).
The oracle is the project's fmpy master, whose application of the bound values the SIL tests
check; a manoeuvre run with the FMUs' defaults instead (slope 15 deg, leg 1 = -5 m) would end
metres away from it."""
import numpy as np
import pytest

from test_harness import sil
from vehicle4wd_build import fmus as build_fmu, ssp
from system_packages import import_ecospy

MANOEUVRE = "forward_downhill"          # D 3 m down 8 deg: the FMUs' defaults would reverse 5 m up 15 deg


@pytest.fixture(scope="module")
def archive(native_fmu, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("engines")
    controller = build_fmu.build_controller(tmp / "ParkingController.fmu")
    return sil.build_ssp(tmp / "Parking.ssp", native_fmu, controller, MANOEUVRE)


@pytest.fixture(scope="module")
def reference(archive, tmp_path_factory):
    ssd = ssp.extract(archive, tmp_path_factory.mktemp("ours"))
    return sil.run_fmpy(ssd), ssp.read_ssd(ssd)


def test_the_archive_carries_the_values_for_each_engine(archive, reference, tmp_path):
    _, system = reference
    ssd = ssp.extract(archive, tmp_path).read_text()
    assert f'<ssd:ParameterBinding source="{ssp.SYSTEM_SSV}"/>' in ssd
    assert ssd.count(f'<ssv:ParameterSet version="1.0" name="{ssp.PARAMETER_SET}">') == 2
    from fmpy.ssp.ssd import read_ssv
    values = {p.name: p.value for p in read_ssv(str(archive), resource=ssp.SYSTEM_SSV).parameters}
    bound = {f"{c.name}.{n}": v for c in system.components for n, (_, v) in c.parameters.items()}
    assert set(values) == set(bound) and values["vehicle.slope"] == "-8.0"
    assert values["vehicle.gear_shift_time"] == "0.5" and values["controller.leg_1_distance"] == "3.0"


def _parks(x, done):
    """Done, and within the leg tolerance of the target (the plant starts at position 0)."""
    assert done and abs(x - 3.0) <= sil.LEG_TOLERANCE_M


def test_libcosim_is_bit_identical_to_the_project_master(archive, reference, tmp_path):
    ours, _ = reference
    theirs = sil.run_libcosim(ssp.extract(archive, tmp_path))
    assert sil.compare(ours, theirs) == 0.0
    _parks(ours["position"][-1], ours["done"][-1])


def test_ecospy_applies_the_parameter_set(archive, reference):
    ecospy = import_ecospy("ecospy.EcosSimulation")     # libtbb12: tests/system_packages.py
    ours, system = reference
    sim = ecospy.EcosSimulation(ssp_path=str(archive), step_size=system.step_size)
    sim.init(parameter_set=ssp.PARAMETER_SET)
    assert sim.get_real("vehicle::slope") == -8.0 and sim.get_integer("vehicle::wheel_pulses_per_revolution") == 96
    x = []
    for _ in range(len(ours["time"])):
        sim.step(1)
        x.append(sim.get_real("vehicle::position"))
    done = sim.get_bool("controller::done")
    sim.terminate()
    # the same scheme (fixed-step Jacobi) and calls: the same trajectory to rounding
    assert np.max(np.abs(np.array(x) - ours["position"])) < 1e-9
    _parks(x[-1], done)


def test_fmpy_ssp_applies_the_system_ssv(archive, reference):
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import read_ssv
    ours, system = reference
    rows = simulate_ssp(str(archive), stop_time=system.stop_time, step_size=system.step_size,
                        parameter_set=read_ssv(str(archive), resource=ssp.SYSTEM_SSV))
    # fmpy.ssp starts the connectors at 0 (no initialization exchange): the first step differs, so
    # the holds end at other steps; where the car parks is the same to a few mm
    x = rows["vehicle.position"]
    assert abs(x[-1] - ours["position"][-1]) < 0.01 and not rows["controller.fault"].any()
    assert np.min(x) > -0.05                            # forwards, downhill: the bound values
    _parks(x[-1], rows["controller.done"][-1])
