"""SIL: the parking controller FMU in closed loop with the plant FMU, as the SSP system of
dist/ParkingManoeuvre.ssp, in libcosim and in the project's fmpy master.

- every shipped manoeuvre (with the plant's actuator lags, shift time and wheel pulses) meets its
  targets in both engines, ends held by the parking brake in N, and the engines agree to 1e-9;
- the system builder wires what a controller declares: a trivial v1 controller (true position and
  speed) drives the plant; an out-of-range output of it (gear 3) is refused by the plant, the run
  ends with an error naming it, nothing crashes;
- the controller FMU validates, refuses bad values and never raises; its law keeps its outputs
  in range and changes gear only at rest;
- the command, the real-time pacing and a tiny closed-loop sweep on Dask work.
"""
import math
import random
import shutil
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from vehicle4wd_build import fmus as build_fmu
from test_harness import cli, sil
from test_harness.run import results
from vehicle4wd_build import ssp
from test_harness.studies import maps, sweep as sweeps

MANOEUVRES = ("reverse_uphill", "forward_downhill", "parallel_park")
ENGINES = ("fmpy", "libcosim")
TRIVIAL = Path(__file__).resolve().parent / "sil_slaves" / "trivial_parking_controller.py"


@pytest.fixture(scope="session")
def controller_fmu(tmp_path_factory):
    return build_fmu.build_controller(tmp_path_factory.mktemp("controller") / "ParkingController.fmu")


@pytest.fixture(scope="session")
def parking_ssp(fmu, controller_fmu, tmp_path_factory):
    return sil.build_ssp(tmp_path_factory.mktemp("ssp") / "ParkingManoeuvre.ssp", fmu, controller_fmu)


@pytest.fixture(scope="session")
def closed_loop(parking_ssp, tmp_path_factory):
    """closed_loop(manoeuvre, engine) -> (result, metrics), cached."""
    cache = {}

    def run(name, engine):
        if (name, engine) not in cache:
            m = sil.load_manoeuvre(name)
            ssd = sil.prepare(parking_ssp, tmp_path_factory.mktemp(f"{name}_{engine}"), m)
            legs, cruise = sil.legs_of(ssd)
            result = sil.ENGINES[engine](ssd)
            cache[name, engine] = result, sil.metrics(result, legs, cruise)
        return cache[name, engine]
    return run


@pytest.fixture(scope="session")
def trivial_fmu(tmp_path_factory):
    from vehicle4wd_build.fmus import installed_pythonfmu

    sys.modules.pop(TRIVIAL.stem, None)       # the builder imports it by name: never a module of another test's build
    with installed_pythonfmu():       # not the copy of an FMU run earlier in this process
        from pythonfmu import FmuBuilder
        return Path(FmuBuilder.build_FMU(TRIVIAL, dest=tmp_path_factory.mktemp("trivial")))


@pytest.fixture(scope="session")
def trivial_ssp(fmu, trivial_fmu, tmp_path_factory):
    """The parking system built with the trivial v1 controller."""
    return sil.build_ssp(tmp_path_factory.mktemp("trivial_ssp") / "Trivial.ssp", fmu, trivial_fmu)


# -- the system file ----------------------------------------------------------------------------
def test_controller_fmu_validates(controller_fmu):
    from fmpy.validation import validate_fmu
    assert validate_fmu(str(controller_fmu)) == []


def test_ssp_archive_and_standard_prefixes(parking_ssp, tmp_path):
    with zipfile.ZipFile(parking_ssp) as z:
        assert sorted(z.namelist()) == sorted([ssp.SSD_NAME, ssp.SYSTEM_SSV, sil.PLANT_SOURCE, sil.CONTROLLER_SOURCE])
        text = z.read(ssp.SSD_NAME).decode()
    assert text.startswith('<?xml') and "<ssd:SystemStructureDescription" in text and "ns0:" not in text
    system = ssp.read_ssd(ssp.extract(parking_ssp, tmp_path))
    assert sorted(system.connections) == sorted(sil.CONNECTIONS)
    assert system.component("vehicle").parameters["slope"] == ("Real", 6.0)
    assert system.component("controller").parameters["leg_2_distance"] == ("Real", 1.2)
    assert (system.stop_time, system.step_size) == (40.0, 0.01)
    assert ssp.ssd_text(system) == text                        # read and written back: same file


def test_manoeuvre_refuses_unknown_or_connected_names(parking_ssp, tmp_path):
    bad = sil.Manoeuvre("bad", "", 1.0, 0.01, {"vehicle": {"slop": 3.0}})
    with pytest.raises(ValueError, match="no parameter or input 'slop'"):
        sil.prepare(parking_ssp, tmp_path / "a", bad)
    connected = sil.Manoeuvre("bad", "", 1.0, 0.01, {"vehicle": {"throttle": 0.3}})
    with pytest.raises(ValueError, match="connected"):
        sil.prepare(parking_ssp, tmp_path / "b", connected)


# -- closed loop ----------------------------------------------------------------------------------
@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("name", MANOEUVRES)
def test_manoeuvre_meets_its_targets(closed_loop, name, engine):
    result, m = closed_loop(name, engine)
    assert m["success"], sil.summary_text(name, engine, m, result)
    for leg in m["legs"]:
        assert abs(leg["final_error_m"]) <= sil.LEG_TOLERANCE_M
        assert leg["rollback_m"] <= sil.ROLLBACK_LIMIT_M
    assert m["peak_speed_kmh"] <= m["cruise_speed_kmh"] + sil.SPEED_MARGIN_KMH
    # physical facts of the trace: motion in the selected gear's direction, gear changes at rest,
    # held by the brake at the end
    v, gear = result["vehicle_speed"], result["gear"]
    moving = np.abs(v) > 0.1
    assert np.all(np.sign(v[moving]) == gear[moving])
    changes = np.nonzero(np.diff(gear))[0]
    assert np.all(np.abs(v[changes]) < 0.02)
    assert result["brake_locked"][-1] and result["done"][-1] and abs(v[-1]) < 1e-3
    # the ECU saw no fault; it ended in N held by the parking brake (done only once it engaged)
    assert not np.any(result["fault"])
    assert result["gear"][-1] == 0 and result["parking_brake_engaged"][-1] and result["parking_brake"][-1]
    first_done = np.nonzero(result["done"])[0][0]
    assert result["parking_brake_engaged"][first_done]
    # the plant's realism was on: the gear engaged a shift time after it was selected, no motion
    # before the hold ended (the ECU waited for gear_engaged)
    assert np.any(result["gear_engaged"] != result["gear"])
    assert np.all(result["phase"][result["gear_engaged"] != result["gear"]] != 2)


@pytest.mark.parametrize("name", MANOEUVRES)
def test_engines_agree(closed_loop, name):
    a, _ = closed_loop(name, "fmpy")
    b, _ = closed_loop(name, "libcosim")
    assert list(a.columns) == list(b.columns)
    assert sil.compare(a, b) <= 1e-9


def test_same_system_file_runs_twice_identically(parking_ssp, tmp_path):
    """A reused fmpy master (reset between runs, as in sweeps) repeats its run bit for bit."""
    m = sil.load_manoeuvre("forward_downhill")
    m.stop_time = 5.0
    master = sil.FmpyMaster(sil.prepare(parking_ssp, tmp_path, m))
    try:
        first, second = master.run(), master.run()
    finally:
        master.close()
    assert all(np.array_equal(first[n], second[n]) for n in first.columns)


# -- the interface contract: a swapped-in controller ---------------------------------------------
@pytest.mark.parametrize("engine", ENGINES)
def test_trivial_v1_controller_is_wired_to_what_it_declares_and_drives_the_plant(trivial_ssp, tmp_path, engine):
    swapped = trivial_ssp
    assert sorted(ssp.read_ssd(ssp.extract(swapped, tmp_path / "x")).connections) == sorted(sil.V1_CONNECTIONS)
    m = sil.Manoeuvre("creep", "", 15.0, 0.01, {"vehicle": {"slope": 0.0},
                                               "controller": {"leg_1_distance": 2.0, "leg_2_distance": 0.0,
                                                              "leg_3_distance": 0.0}})
    ssd = sil.prepare(swapped, tmp_path / "system", m)
    result = sil.ENGINES[engine](ssd)
    x, v = result["position"], result["vehicle_speed"]
    assert x[-1] > 1.5 and x.min() > -0.01            # crept forward in D on flat ground
    assert np.max(v) > 0.3                            # the idle creep really drove it
    assert result["done"][-1] and abs(v[-1]) < 1e-3 and result["brake_locked"][-1]
    metrics = sil.metrics(result, [2.0], 5.0)
    assert math.isfinite(metrics["legs"][0]["final_error_m"])


@pytest.mark.parametrize("engine", ENGINES)
def test_out_of_range_gear_from_the_controller_is_refused_by_the_plant(parking_ssp, trivial_ssp, tmp_path, engine):
    swapped = trivial_ssp
    m = sil.Manoeuvre("gear3", "", 1.0, 0.01, {"controller": {"gear_command": 3}})
    ssd = sil.prepare(swapped, tmp_path / "system", m)
    with pytest.raises(sil.SilError) as error:
        sil.ENGINES[engine](ssd)
    if engine == "fmpy":                               # fmpy's master forwards the plant's log
        assert "gear = 3 is outside the allowed range" in str(error.value)
    # the process is fine: the original system still runs
    ok = sil.prepare(parking_ssp, tmp_path / "ok", sil.Manoeuvre("short", "", 0.5, 0.01))
    assert len(sil.ENGINES[engine](ok)["time"]) == 50


# -- the controller FMU alone ---------------------------------------------------------------------
class ControllerInstance:
    def __init__(self, fmu):
        import fmpy
        from fmpy.fmi2 import FMU2Slave
        from fmpy.model_description import read_model_description
        self.dir = fmpy.extract(str(fmu))
        md = read_model_description(self.dir)
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.messages = []
        from fmpy import calloc, free
        from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                               fmi2CallbackLoggerTYPE)
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(lambda e, i, s, c, msg: self.messages.append(msg.decode()))
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._cb = cb
        self.s = FMU2Slave(guid=md.guid, unzipDirectory=self.dir, modelIdentifier=md.coSimulation.modelIdentifier,
                           instanceName="controller")
        self.s.instantiate(callbacks=cb, loggingOn=True)

    def close(self):
        self.s.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


@pytest.fixture
def controller(controller_fmu):
    c = ControllerInstance(controller_fmu)
    yield c
    c.close()


def test_controller_refuses_bad_values_without_raising(controller):
    s, vr = controller.s, controller.vr
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.setReal([vr["cruise_speed"]], [float("nan")])
    s.setReal([vr["leg_1_distance"]], [500.0])
    with pytest.raises(Exception, match="status 3"):          # wrong type: fmi2Error, as the plant
        s.setInteger([vr["cruise_speed"]], [3])
    import ctypes
    value = (ctypes.c_double * 1)()                          # unknown value reference: NaN, as the plant
    assert s.dll.fmi2GetReal(s.component, (ctypes.c_uint * 1)(10_000), 1, value) == 3 and value[0] != value[0]
    text = " | ".join(controller.messages)
    assert "cruise_speed = nan is not a finite number" in text
    assert "leg_1_distance = 500.0 is outside the allowed range [-100.0, 100.0] m" in text
    assert f"value reference {vr['cruise_speed']} is cruise_speed, of type Real, not Integer" in text
    assert "unknown value reference 10000 (this FMU has 0 ... " in text
    s.exitInitializationMode()
    with pytest.raises(Exception):                           # fmi2Discard
        s.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.01)
    s.reset()                                                # reset recovers
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    s.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.01)
    assert s.getInteger([vr["gear"]]) == [-1] and s.getReal([vr["brake"]]) == [1.0]


def test_controller_refuses_inconsistent_legs(controller):
    s, vr = controller.s, controller.vr
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.setReal([vr["leg_1_distance"], vr["leg_2_distance"]], [0.0, 2.0])
    s.exitInitializationMode()
    assert any("leg_2_distance must be 0: leg_1_distance = 0 ends the list" in m for m in controller.messages)
    with pytest.raises(Exception):
        s.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.01)


def test_controller_state_round_trip(controller):
    s, vr = controller.s, controller.vr
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    for k in range(80):
        s.setInteger([vr["gear_engaged"]], [-1 if k > 50 else 0])
        s.setBoolean([vr["brake_locked"]], [True])
        s.doStep(currentCommunicationPoint=k * 0.01, communicationStepSize=0.01)
    state = s.getFMUstate()
    outs = [vr[n] for n in ("throttle", "brake", "speed_reference", "position_estimate", "speed_estimate")]

    def run_on():
        rows = []
        for k in range(80, 120):
            s.setBoolean([vr["brake_locked"]], [False])
            s.setInteger([vr["wheel_pulse_count"]], [-((k - 80) // 10)])
            s.setReal([vr["wheel_speed_measured"], vr["acceleration_measured"]], [-0.3 * (k - 80) / 40, -0.2])
            s.doStep(currentCommunicationPoint=k * 0.01, communicationStepSize=0.01)
            rows.append(s.getReal(outs) + s.getInteger([vr["phase"], vr["fault"]]))
        return rows
    first = run_on()
    s.setFMUstate(state)
    assert run_on() == first
    s.freeFMUstate(state)


# -- the control law ------------------------------------------------------------------------------
def law(**values):
    from parking_controller.law import ParkingController
    from parking_controller.variables import DEFAULTS
    return ParkingController({**DEFAULTS, **values})


def test_law_holds_until_at_rest_and_selects_the_gear_of_the_leg():
    c = law(leg_1_distance=-2.0, leg_2_distance=1.0)
    out = c.step(0.01, 0.0, 0.0)
    assert (out["gear"], out["brake"], out["throttle"], out["phase"]) == (-1, 1.0, 0.0, 0)
    for _ in range(200):                           # still rolling: no release
        out = c.step(0.01, 0.05, 0.0)
    assert out["phase"] == 0 and out["brake"] == 1.0
    for _ in range(60):
        out = c.step(0.01, 0.0, 0.0)
    assert out["phase"] == 1                       # at rest for settle_time: release begins


def test_law_outputs_stay_in_range_and_gear_changes_only_at_rest():
    rng = random.Random(4)
    c = law(leg_1_distance=-1.0, leg_2_distance=0.5, leg_3_distance=-0.3)
    gear, position = None, 0.0
    for _ in range(20000):
        speed = rng.choice([0.0, 0.0, rng.uniform(-2, 2), rng.uniform(-1e3, 1e3), 1e-9])
        position = rng.choice([position, rng.uniform(-3, 3), position + rng.uniform(-0.1, 0.1)])
        out = c.step(rng.choice([0.01, 0.001, 1.0]), speed, position)
        assert 0.0 <= out["throttle"] <= c.p["throttle_max"] and 0.0 <= out["brake"] <= 1.0
        assert out["gear"] in (-1, 0, 1) and out["phase"] in range(5)
        if gear is not None and out["gear"] != gear:
            assert abs(speed) < c.p["standstill_speed"]
        gear = out["gear"]


# -- command, real time, sweep ----------------------------------------------------------------------
def test_sil_command_writes_csv_figures_and_summary(parking_ssp, tmp_path, capsys):
    code = cli.main(["sil", "forward_downhill", "--ssp", str(parking_ssp), "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert code == 0 and "targets" in out and "MET" in out
    for name in ("forward_downhill_fmpy.csv", "forward_downhill_fmpy_motion.png", "forward_downhill_fmpy_actuation.png",
                 "forward_downhill_fmpy_summary.txt", "forward_downhill_fmpy_summary.json", "forward_downhill.ssd"):
        assert (tmp_path / name).stat().st_size > 0, name
    header = (tmp_path / "forward_downhill_fmpy.csv").read_text().splitlines()[0].split(",")
    assert {"time [s]", "position [m]", "vehicle_speed [m/s]", "throttle [1]", "brake [1]", "gear",
            "engine_speed [rpm]", "speed_reference [m/s]", "done"} <= set(header)
    columns, units = results.read_csv(tmp_path / "forward_downhill_fmpy.csv")
    assert units["vehicle_speed"] == "m/s" and units["gear"] is None and set(columns["gear"]) <= {-1.0, 0.0, 1.0}


def test_sil_runs_with_both_engines_keep_their_own_files(parking_ssp, tmp_path):
    for engine in ("fmpy", "libcosim"):
        assert cli.main(["sil", "forward_downhill", "--engine", engine, "--ssp", str(parking_ssp),
                         "--out", str(tmp_path)]) == 0
    for engine in ("fmpy", "libcosim"):
        for kind in ("motion.png", "actuation.png", "summary.json"):
            assert (tmp_path / f"forward_downhill_{engine}_{kind}").stat().st_size > 0


def test_runs_of_the_native_and_the_pythonfmu_system_keep_their_own_files(native_parking_ssp, parking_ssp,
                                                                           tmp_path, capsys):
    """dist/ParkingManoeuvre.ssp and dist/ParkingManoeuvre_native.ssp run into one folder: each
    run's files carry its system's variant (they overwrote each other's)."""
    assert sil.run_label("fmpy", "dist/ParkingManoeuvre_native.ssp") == "fmpy_native"
    assert sil.run_label("libcosim", "dist/ParkingManoeuvre.ssp") == "libcosim"
    assert sil.run_label("fmpy", "my_system.ssp") == "fmpy_my_system"
    for ssp_file in (parking_ssp, native_parking_ssp):
        assert cli.main(["sil", "forward_downhill", "--ssp", str(ssp_file), "--out", str(tmp_path)]) == 0
    for label in ("fmpy", "fmpy_native"):
        for kind in (".csv", "_motion.png", "_actuation.png", "_summary.json"):
            assert (tmp_path / f"forward_downhill_{label}{kind}").stat().st_size > 0


def test_real_time_run_is_paced_and_reports_each_fmu(parking_ssp, tmp_path):
    m = sil.Manoeuvre("short", "", 0.6, 0.01)
    reports = sil.run_real_time(parking_ssp, m, "fmpy", [0.01, 0.001], tmp_path)
    for r in reports:
        assert r["wall_over_sim"] >= 0.99                      # never ahead of the wall clock
        assert set(r["stats"]) == {"vehicle", "controller", "whole step"}
        st = r["stats"]["vehicle"]
        assert st["steps"] == round(0.6 / r["step"]) and 0 < st["median_us"] <= st["p99_us"] <= st["max_us"]
    assert sil_figure_written(reports, tmp_path)


def sil_figure_written(reports, out):
    from test_harness.sil import figures as sil_figures
    return sil_figures.write_timing(reports, "short", out).stat().st_size > 10000


def test_closed_loop_sweep_on_dask(parking_ssp, tmp_path):
    spec = tmp_path / "tiny.toml"
    spec.write_text('kind = "sil"\nmanoeuvre = "forward_downhill"\nstop_time = 16.0\n'
                    '[grid]\nslope = [-8.0, 0.0]\nmass = [1500.0]\n"controller.cruise_speed" = [4.0]\n')
    sw = sweeps.load(spec)
    assert sw.kind == "sil" and len(sw.points) == 2
    serial = sweeps.run_serial(sw, parking_ssp)
    parallel = sweeps.run_dask(sw, parking_ssp, workers=2, progress=False)
    assert [r["status"] for r in serial] == ["ok", "ok"] and all(r["success"] for r in serial)
    assert all(r["peak_speed_kmh"] <= 5.0 for r in serial)      # the controller got cruise 4 km/h
    for a, b in zip(serial, parallel):
        assert a == b
    assert maps.write_sil_maps(serial, tmp_path, "tiny")[0].stat().st_size > 10000


def test_readme_controller_table_matches_the_controller_table():
    from parking_controller.variables import VARIABLES
    from vehicle4wd.parameters import markdown_table
    text = (Path(__file__).resolve().parent.parent / "docs" / "variables.md").read_text()
    table = text.split("<!-- controller-variables:begin -->\n")[1].split("\n<!-- controller-variables:end -->")[0]
    assert table == markdown_table(VARIABLES)


def test_controller_fmu_runs_in_a_c_host_without_python(controller_fmu, tmp_path):
    """The controller FMU has the plant's loader (issue 10): libcosim's C API, in a process without
    Python and a clean environment, runs it like fmpy does (its inputs held at their start values:
    a car at rest at the start of its first leg)."""
    import subprocess
    import sys

    import fmpy
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import c_host

    exe = c_host.compile_cosim_host(tmp_path)
    if exe is None:
        pytest.skip("gcc or libcosimpy not available")
    md = fmpy.read_model_description(str(controller_fmu))
    names = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    vrs = [v.valueReference for v in md.modelVariables if v.name in names]
    out = tmp_path / "controller.csv"
    proc = subprocess.run([str(exe), str(controller_fmu), "0.01", "3", str(out), ",".join(map(str, vrs))],
                          env=c_host.CLEAN_ENV, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    ours = c_host.read_csv(out)
    ref = fmpy.simulate_fmu(str(controller_fmu), stop_time=3.0, output_interval=0.01, output=names)
    assert len(ours) == len(ref) - 1
    for i, name in enumerate(names):
        assert np.allclose(ours[:, 1 + i], ref[name][1:], rtol=1e-12, atol=1e-12), name
    assert np.max(ref["brake"]) > 0.0            # it holds the car at the start of the leg


def test_controller_reports_a_refused_call_once(controller):
    """An unknown value reference makes the next step Discard with its message, not every step."""
    s, vr = controller.s, controller.vr
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    with pytest.raises(Exception, match="status 3"):            # fmi2Error (through the loader)
        s.getReal([10_000])
    with pytest.raises(Exception):
        s.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.01)
    assert any("unknown value reference 10000" in m for m in controller.messages)
    s.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.01)     # reported once
    assert s.getReal([vr["brake"]]) == [1.0]


def test_controller_refuses_malformed_states(controller):
    """A state whose values or law are not this FMU's is refused with a message, never raised
    (pythonfmu would turn an exception into fmi2Fatal); the instance keeps its own state."""
    import json

    s, vr = controller.s, controller.vr
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    for k in range(5):
        s.doStep(currentCommunicationPoint=k * 0.01, communicationStepSize=0.01)
    from state_envelope import identity_of, unwrap, wrap

    serialized = s.serializeFMUstate(s.getFMUstate())
    good = json.loads(unwrap(serialized).decode())
    bad_law = json.loads(json.dumps(good))
    bad_law["law"]["law"]["leg"] = 9                           # there is no leg 10
    bad_values = dict(good, values={})
    bad_range = json.loads(json.dumps(good))
    bad_range["values"]["cruise_speed"] = 1e9
    for bad in (bad_law, bad_values, bad_range):
        controller.messages.clear()
        with pytest.raises(Exception, match="status 3"):
            s.setFMUstate(s.deSerializeFMUstate(wrap(json.dumps(bad).encode(), identity_of(serialized))))
        assert any("not a state of this FMU" in m for m in controller.messages), bad
    assert any("cruise_speed = 1000000000.0 is outside the allowed range" in m for m in controller.messages)
    with pytest.raises(Exception):          # the refusal is reported by the next step ...
        s.doStep(currentCommunicationPoint=0.05, communicationStepSize=0.01)
    s.doStep(currentCommunicationPoint=0.05, communicationStepSize=0.01)    # ... and it goes on
    assert s.getInteger([vr["gear"]]) == [-1]


def test_legs_of_a_point_follow_its_controller_values(parking_ssp, tmp_path):
    """The legs a sweep point is measured against are its own: a leg set to 0 ends the list, a
    leg added past the manoeuvre's counts."""
    ssd = sil.prepare(parking_ssp, tmp_path / "system", sil.load_manoeuvre("parallel_park"))
    assert sil.legs_of(ssd) == ([-4.0, 1.2, -0.8], 5.0)
    assert sil.legs_of(ssd, {"leg_2_distance": 0.0}) == ([-4.0], 5.0)
    assert sil.legs_of(ssd, {"leg_4_distance": 0.5, "cruise_speed": 4.0}) == ([-4.0, 1.2, -0.8, 0.5], 4.0)


def test_an_output_set_only_in_exit_initialization_is_warned_of(trivial_ssp, tmp_path):
    """The trivial controller sets its gear in fmi2ExitInitializationMode (R for a reverse leg):
    the fmpy master passes on the initialization exchange's value (D), libcosim the later one, so
    the engines would differ from the first step: the master says so."""
    m = sil.Manoeuvre("late_gear", "", 0.2, 0.01, {"controller": {"leg_1_distance": -2.0}})
    ssd = sil.prepare(trivial_ssp, tmp_path / "system", m)
    with pytest.warns(sil.SilWarning, match=r"controller.gear changed in fmi2ExitInitializationMode \(1 -> -1\)"):
        result = sil.run_fmpy(ssd)
    assert len(result.warnings) == 1
    ok = sil.prepare(trivial_ssp, tmp_path / "ok", sil.Manoeuvre("early_gear", "", 0.2, 0.01,
                                                                  {"controller": {"leg_1_distance": 2.0}}))
    assert sil.run_fmpy(ok).warnings == []


def test_build_ssp_takes_a_manoeuvre_object(fmu, controller_fmu, tmp_path):
    m = sil.load_manoeuvre("forward_downhill")
    m.values["vehicle"]["slope"] = -3.0
    built = sil.build_ssp(tmp_path / "m.ssp", fmu, controller_fmu, m)
    system = ssp.read_ssd(ssp.extract(built, tmp_path / "x"))
    assert system.component(sil.PLANT).parameters["slope"][1] == -3.0
    assert system.stop_time == m.stop_time
