"""Scenario and manoeuvre files are read strictly: every key and value is checked, an unknown key
names the file, the key and the nearest valid name; the command line exits 2 with that message
and no traceback. Result CSVs carry units and are read back by plot and compare."""
from dataclasses import replace

import numpy as np
import pytest

from test_harness import cli
from test_harness.run import results, scenario
from vehicle4wd.parameters import BOOLEAN, BY_NAME, INTEGER, Variable
from vehicle4wd_build import system
from vehicle4wd_build.files import FileError

GOOD = """description = "ok"
stop_time = 2.0
output_interval = 0.01
[start_values]
mass = 1500.0
[inputs.slope]
time = [0.0, 1.0, 1.0]
value = [5.0, 5.0, 10.0]
[inputs.gear]
time = [0.0, 1.0]
value = [1, 0]
"""


def write(tmp_path, text, name="s.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def refused(tmp_path, text, *fragments, loader=scenario.load):
    path = write(tmp_path, text)
    with pytest.raises(FileError) as e:
        loader(path)
    message = str(e.value)
    assert message.startswith(f"{path}: "), message           # one format: FILE: WHERE: PROBLEM
    for fragment in fragments:
        assert fragment in message, message
    return message


def test_shipped_scenarios_and_manoeuvres_load():
    for path in sorted(scenario.SCENARIO_DIR.glob("*.toml")):
        assert scenario.load(path).stop_time > 0
    for path in sorted(system.MANOEUVRE_DIR.glob("*.toml")):
        assert system.load_manoeuvre(path).step_size > 0


def test_good_file_gives_typed_profiles(tmp_path):
    sc = scenario.load(write(tmp_path, GOOD))
    assert sc.start_values == {"mass": 1500.0} and sc.inputs["gear"] == ([0.0, 1.0], [1.0, 0.0])
    signals = sc.input_signals()
    assert signals["gear"].dtype == np.int32 and signals["slope"].dtype == float
    assert list(signals["gear"][signals["time"] > 1.0]) == [0]


@pytest.mark.parametrize("text, fragments", [
    (GOOD.replace("[inputs.slope]", "[input.slope]"), ["[input]", "unknown section", "did you mean 'inputs'"]),
    (GOOD.replace("[start_values]", "[start_value]"), ["[start_value]", "did you mean 'start_values'"]),
    (GOOD.replace("[inputs.slope]", "[inputs.slop]"), ["[inputs.slop]", "did you mean 'slope'"]),
    (GOOD.replace("mass = 1500.0", "mas = 1500.0"), ["start_values.mas", "did you mean 'mass'"]),
    (GOOD.replace("output_interval", "output_intervall"), ["output_intervall", "did you mean 'output_interval'"]),
    (GOOD.replace("stop_time = 2.0", "stop_time = -5"), ["stop_time: must be > 0, got -5"]),
    (GOOD.replace("stop_time = 2.0", "stop_time = 0"), ["stop_time: must be > 0"]),
    (GOOD.replace("stop_time = 2.0\n", ""), ["stop_time: missing"]),
    (GOOD.replace('stop_time = 2.0', 'stop_time = "2"'), ["stop_time: must be a number, got '2'"]),
    (GOOD.replace("output_interval = 0.01", "output_interval = 3.0"), ["output_interval: must be <= 2"]),
    (GOOD.replace("time = [0.0, 1.0, 1.0]", "tim = [0.0, 1.0, 1.0]"), ["inputs.slope.tim", "did you mean 'time'"]),
    (GOOD.replace("value = [1, 0]", "value = [1, 0.5]"), ["inputs.gear.value[1]", "must be an integer", "0.5"]),
    (GOOD.replace("value = [1, 0]", "value = [1, 1.0]"), ["inputs.gear.value[1]", "must be an integer"]),
    (GOOD.replace("value = [1, 0]", "value = [1, 2]"), ["inputs.gear.value[1]", "must be in [-1, 1]"]),
    (GOOD.replace("value = [1, 0]", "value = [true, 0]"), ["inputs.gear.value[0]", "must be an integer"]),
    (GOOD.replace("mass = 1500.0", 'mass = "heavy"'), ["start_values.mass", "must be a number, got 'heavy'"]),
    (GOOD.replace("mass = 1500.0", "mass = -3.0"), ["start_values.mass", "must be in [100, 20000]"]),
    (GOOD.replace("mass = 1500.0", "use_compiled_kernel = 1"), ["start_values.use_compiled_kernel",
                                                                 "must be true or false"]),
    (GOOD.replace("mass = 1500.0", "slope = 3.0"), ["start_values.slope", "is an input", "[inputs.slope]"]),
    (GOOD.replace("value = [5.0, 5.0, 10.0]", "value = [5.0, 5.0, 90.0]"), ["inputs.slope.value[2]",
                                                                            "must be in [-45, 45]"]),
    (GOOD.replace("time = [0.0, 1.0, 1.0]", "time = [0.0, 2.0, 1.0]"), ["inputs.slope.time[2]", "increasing"]),
    (GOOD.replace("time = [0.0, 1.0, 1.0]", "time = [1.0, 1.0, 1.0]"), ["inputs.slope.time[2]"]),
    (GOOD.replace("time = [0.0, 1.0]\nvalue = [1, 0]", "time = [0.0, 0.0]\nvalue = [1, 0]"),
     ["inputs.gear.time[1]", "strictly increasing"]),
    (GOOD.replace("time = [0.0, 1.0, 1.0]", "time = [-1.0, 1.0, 1.0]"), ["inputs.slope.time[0]", "must be >= 0"]),
    (GOOD.replace("value = [5.0, 5.0, 10.0]", "value = [5.0, 5.0]"), ["inputs.slope", "equally long"]),
    (GOOD.replace("value = [5.0, 5.0, 10.0]", "value = []"), ["inputs.slope.value", "non-empty list"]),
    (GOOD + "[paper]\nvehicle_speed_kmph = 3.0\n", ["paper.vehicle_speed_kmph", "did you mean 'vehicle_speed_kmh'"]),
    ("stop = 3\n" + GOOD, [": stop: unknown key"]),
    (GOOD.replace("[inputs.gear]", "[inputs.gear]\nunit = 'x'"), ["inputs.gear.unit", "unknown key"]),
])
def test_bad_scenario_is_refused_with_file_key_and_hint(tmp_path, text, fragments):
    refused(tmp_path, text, *fragments)


def test_toml_syntax_error_names_the_file(tmp_path):
    refused(tmp_path, GOOD.replace("mass = 1500.0", "mass == 1500.0"), "TOML syntax error", "line 5")


def test_typed_inputs_from_the_table_need_no_change(tmp_path, monkeypatch):
    """A Boolean and an Integer input added to the table (as the parking brake and the sensor fault
    were) get step profiles and checks from their table entries alone."""
    extra = [Variable("test_switch", "input", BOOLEAN, False, None, None, None, "A switch"),
             Variable("fault_code", "input", INTEGER, 0, None, 0, 2, "Fault: 0 = none, 1 = stuck, 2 = noisy")]
    by_name = {**BY_NAME, **{v.name: v for v in extra}}
    monkeypatch.setattr(scenario, "BY_NAME", by_name)
    monkeypatch.setattr(scenario, "INPUT_NAMES", scenario.INPUT_NAMES + tuple(v.name for v in extra))
    monkeypatch.setattr(scenario, "DEFAULTS", {**scenario.DEFAULTS, "test_switch": False, "fault_code": 0})
    text = GOOD + "[inputs.test_switch]\ntime = [0.0, 1.5]\nvalue = [true, false]\n" \
                  "[inputs.fault_code]\ntime = [0.0, 0.5]\nvalue = [0, 2]\n"
    signals = scenario.load(write(tmp_path, text)).input_signals()
    assert signals["test_switch"].dtype == np.bool_ and signals["fault_code"].dtype == np.int32
    assert list(signals["test_switch"][signals["time"] < 1.5]) == [True] * int(np.sum(signals["time"] < 1.5))
    assert not signals["test_switch"][-1] and signals["fault_code"][-1] == 2
    refused(tmp_path, text.replace("value = [true, false]", "value = [1, 0]"),
            "inputs.test_switch.value[0]", "must be true or false")
    refused(tmp_path, text.replace("value = [0, 2]", "value = [0, 3]"), "inputs.fault_code.value[1]",
            "must be in [0, 2]")
    from test_harness.run import figures
    monkeypatch.setattr(figures, "BY_NAME", by_name)
    assert figures.codes("fault_code") == {0: "none", 1: "stuck", 2: "noisy"}
    assert figures.codes("gear") == {-1: "R", 0: "N", 1: "D"}


MANOEUVRE = """description = "m"
stop_time = 5.0
step_size = 0.01
[vehicle]
slope = 3.0
[controller]
leg_1_distance = -2.0
"""


@pytest.mark.parametrize("text, fragments", [
    (MANOEUVRE.replace("stop_time = 5.0", "stop_time = -5.0"), ["stop_time: must be > 0"]),
    (MANOEUVRE.replace("step_size = 0.01\n", ""), ["step_size: missing"]),
    (MANOEUVRE.replace("step_size = 0.01", "step_size = 1e-10"), ["step_size: must be a whole number"]),
    (MANOEUVRE.replace("[vehicle]", "[vehicles]"), ["[vehicles]", "did you mean 'vehicle'"]),
    (MANOEUVRE.replace("slope = 3.0", "slope = 'steep'"), ["vehicle.slope", "must be a number"]),
    ("stoptime = 3\n" + MANOEUVRE, ["stoptime: unknown key", "did you mean 'stop_time'"]),
])
def test_bad_manoeuvre_is_refused(tmp_path, text, fragments):
    refused(tmp_path, text, *fragments, loader=system.load_manoeuvre)


def test_cli_exits_2_with_the_message_and_no_traceback(tmp_path, capsys):
    path = write(tmp_path, GOOD.replace("[inputs.slope]", "[input.slope]"))
    assert cli.main(["run", str(path), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {path}: [input]") and "Traceback" not in err
    assert cli.main(["sil", str(write(tmp_path, MANOEUVRE.replace("5.0", "-5.0"), "m.toml"))]) == 2
    assert "m.toml: stop_time: must be > 0" in capsys.readouterr().err
    assert cli.main(["run", "no_such_scenario"]) == 2
    assert "known: calibration1" in capsys.readouterr().err


def test_result_csv_has_units_and_reads_back_exactly(tmp_path):
    t = np.linspace(0, 1, 11)
    cols = {"time": t, "vehicle_speed": np.sin(t) / 3, "gear": np.where(t < 0.5, 1, -1),
            "brake_locked": t > 0.3}
    path = results.write_csv(cols, tmp_path / "r.csv")
    assert path.read_text().splitlines()[0] == "time [s],vehicle_speed [m/s],gear,brake_locked"
    back, units = results.read_csv(path)
    assert units == {"time": "s", "vehicle_speed": "m/s", "gear": None, "brake_locked": None}
    for n in cols:
        assert np.array_equal(back[n], np.asarray(cols[n], float)), n


def test_compare_and_plot_commands(tmp_path, capsys):
    t = np.linspace(0, 2, 201)
    a = results.write_csv({"time": t, "vehicle_speed": t, "engine_speed": 800 + 0 * t}, tmp_path / "a.csv")
    b = results.write_csv({"time": t[::2], "vehicle_speed": t[::2] + 0.01, "engine_speed": 800 + 0 * t[::2]},
                          tmp_path / "b.csv")
    rows = dict((n, (d, r)) for n, d, r in results.differences(results.read_csv(a)[0], results.read_csv(b)[0],
                                                                ["vehicle_speed", "engine_speed"]))
    assert rows["vehicle_speed"][0] == pytest.approx(0.01) and rows["engine_speed"][0] == 0.0
    assert cli.main(["compare", str(a), str(b), "--out", str(tmp_path), "--tolerance", "0.1"]) == 0
    assert cli.main(["compare", str(a), str(b), "--out", str(tmp_path), "--tolerance", "1e-4"]) == 1
    assert "vehicle_speed" in capsys.readouterr().out
    assert (tmp_path / "a_vs_b_compare.png").stat().st_size > 10000
    assert cli.main(["plot", str(a), str(b), "--vars", "vehicle_speed", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "a_vs_b_plot.png").stat().st_size > 10000
    assert cli.main(["plot", str(a), "--vars", "vehicle_sped", "--out", str(tmp_path)]) == 2
    assert "did you mean 'vehicle_speed'" in capsys.readouterr().err


def test_run_writes_inputs_and_units(fmu, tmp_path):
    assert cli.main(["run", "park_gear_change", "--fmu", str(fmu), "--out", str(tmp_path)]) == 0
    columns, units = results.read_csv(tmp_path / "park_gear_change.csv")
    assert units["slope"] == "deg" and units["vehicle_speed"] == "m/s" and units["gear"] is None
    assert list(np.unique(columns["gear"])) == [-1.0, 0.0, 1.0]          # the FMU's gear as it received it
    assert columns["throttle"][columns["time"] == 4.0][0] == 0.0


def test_paper_titles_only_for_the_paper_runs(tmp_path):
    sc = scenario.load("calibration1")
    assert sc.paper_figures == {"inputs": "Fig. 3", "outputs": "Fig. 5", "normal_forces": "Fig. 6"}
    assert scenario.load("park_hold_15deg").paper_figures == {}
    assert replace(sc, paper_figures={}).paper_figures == {}


def test_real_time_histogram_keeps_the_overruns(tmp_path):
    """The slowest steps (here 3 of 10 000 over a 1 ms budget, above the 99.9th percentile) fall
    inside the histogram's bins, right of the budget line."""
    from test_harness.sil import figures as sil_figures

    seconds = np.full(10000, 200e-6)
    seconds[:3] = [1.5e-3, 4e-3, 9e-3]
    bins = sil_figures.timing_bins({"whole step": seconds}, 1000.0)
    assert bins[0] <= 200.0 and bins[-1] > 9000.0
    counts, _ = np.histogram(seconds * 1e6, bins)
    assert counts.sum() == 10000 and counts[bins[1:] > 1000.0].sum() == 3


def test_rebuild_check_covers_every_source_the_fmus_are_built_from():
    from vehicle4wd_build import paths

    files = {f.relative_to(paths.CLONE).as_posix() for f in paths.source_files()}
    for needed in ("fmu_src/vehicle4wd/kernel.c", "fmu_src/vehicle4wd/model_data.h",
                   "fmu_src/vehicle4wd/parameters.py", "fmu_src/native/fmi2_vehicle4wd.c",
                   "fmu_src/vehicle4wd_slave.py", "fmu_src/parking_controller_slave.py",
                   "fmu_src/parking_controller/variables.py", "fmu_src/vehicle4wd_loader/loader.c",
                   "vehicle4wd_build/fmus.py", "vehicle4wd_build/ssp.py", "test_harness/sil/manoeuvres/parallel_park.toml"):
        assert needed in files, needed
    assert not any(f.endswith((".so", ".pyc")) for f in files)


def test_default_fmu_is_rebuilt_when_a_c_source_is_newer(tmp_path, monkeypatch):
    """A C source edited after the build (here a stand-in kernel.c, newer than the FMU, the Python
    sources older) makes the default FMU stale: ensure_fmu rebuilds it."""
    import os

    from test_harness.run import simulation
    from vehicle4wd_build import fmus, paths

    fmu, python, kernel = tmp_path / "Vehicle4WD.fmu", tmp_path / "model.py", tmp_path / "kernel.c"
    for f, t in ((python, 1000.0), (fmu, 2000.0), (kernel, 1500.0)):
        f.write_text("x")
        os.utime(f, (t, t))
    built = []
    monkeypatch.setattr(simulation, "DEFAULT_FMU", fmu)
    monkeypatch.setattr(fmus, "build", lambda path: built.append(path))
    monkeypatch.setattr(paths, "source_files", lambda: [python, kernel])
    assert simulation.ensure_fmu(fmu) == fmu and built == []               # up to date
    os.utime(kernel, (3000.0, 3000.0))                                      # kernel.c edited
    simulation.ensure_fmu(fmu)
    assert built == [fmu]


def test_build_dir_is_overridden_by_the_environment(tmp_path, monkeypatch):
    from vehicle4wd_build import paths

    assert paths.build_dir() == paths.CLONE / "dist"                       # in a clone
    monkeypatch.setenv(paths.ENV_BUILD_DIR, str(tmp_path / "artefacts"))
    assert paths.build_dir() == tmp_path / "artefacts"


def test_missing_c_compiler_is_a_clear_build_error(tmp_path):
    from vehicle4wd_build import fmus

    with pytest.raises(fmus.BuildError, match="needs a C compiler: no-such-cc not found.*install gcc"):
        fmus.compile_native(tmp_path, tmp_path / "x.so", compiler="no-such-cc")


SWEEP = 'base = "calibration1"\nstop_time = 2.0\n[grid]\nslope = {start = 0.0, stop = 10.0, num = 3}\nmass = [1200.0, 1500.0]\n'


@pytest.mark.parametrize("text, fragments", [
    (SWEEP.replace("[grid]", "[grd]"), ["[grd]", "did you mean 'grid'"]),
    (SWEEP.replace("mass =", "mas ="), ["grid.mas", "no FMU parameter or input named 'mas'", "did you mean 'mass'"]),
    (SWEEP.replace("num = 3", "num = 2.5"), ["grid.slope.num", "must be an integer >= 1"]),
    (SWEEP.replace("num = 3", "nmu = 3"), ["grid.slope.nmu", "did you mean 'num'"]),
    (SWEEP.replace("[1200.0, 1500.0]", "[1200.0, 'x']"), ["grid.mass[1]", "must be a number"]),
    (SWEEP.replace("stop_time = 2.0", "stop_time = -2.0"), ["stop_time: must be > 0"]),
    (SWEEP.replace('base = "calibration1"', 'bse = "calibration1"'), ["bse", "did you mean 'base'"]),
    ('base = "calibration1"\n[sample]\nn = 0\nslope = [0.0, 10.0]\n', ["sample.n", "must be an integer >= 1"]),
    ('base = "calibration1"\n[sample]\nn = 3\nslope = [10.0, 0.0]\n', ["sample.slope", "low must be <= high"]),
    ('base = "calibration1"\n', ["give exactly one of [grid] or [sample]"]),
    ('kind = "hil"\n' + SWEEP, ["kind: must be 'fmu' (open loop) or 'sil'"]),
])
def test_bad_sweep_file_is_refused(tmp_path, text, fragments):
    from test_harness.studies import sweep

    refused(tmp_path, text, *fragments, loader=sweep.load)


def test_good_sweep_file_gives_its_grid(tmp_path):
    from test_harness.studies import sweep

    sw = sweep.load(write(tmp_path, SWEEP))
    assert len(sw.points) == 6 and sw.base.stop_time == 2.0 and sw.points[-1] == {"slope": 10.0, "mass": 1500.0}
