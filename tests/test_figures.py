"""Figures a person can read at a glance, checked from matplotlib's artists for every kind of
figure the harness writes (run, ECU, plot, compare, SIL motion/actuation/real time, the sweeps'
maps, the campaign, the HIL timing and motion):

- a size that fits a screen (at most MAX_PX; `plot --vars all` may be larger, its panels in columns);
- a title, and every text (titles, labels, ticks, legends, annotations) inside the canvas;
- every axes with data labelled on both axes (or sharing the axis with one that is), every label
  with its unit in brackets, its codes (R/N/D, false/true) or a count (runs, steps, frames), and
  one convention for dimensionless units: `[1]`, never `[-]`;
- legends outside the data: no legend overlaps an axes with data;
- no overplotting: no two markers of the same kind at the same place in one axes (a third swept
  dimension gets facets).
The figures are drawn by the harness's own functions; the check runs at each savefig."""
import math
import re
from types import SimpleNamespace

import matplotlib
import matplotlib.figure
import numpy as np
import pytest
from matplotlib.collections import PathCollection

from test_harness import cli, hil
from test_harness import sil
from test_harness.run import ecu_figures, figures, results, scenario, simulation
from test_harness.sil import figures as sil_figures
from test_harness.studies import campaign, maps

MAX_PX = (2600, 2000)
UNIT = re.compile(r"\[[^\]]+\]|\([^)]*/[^)]*\)")
COUNTS = ("runs", "steps", "frames", "request frames", "points")


@pytest.fixture
def saved(monkeypatch):
    """{file name: problems} of every figure saved while the fixture is active."""
    found = {}
    original = matplotlib.figure.Figure.savefig

    def savefig(fig, path, *args, **kwargs):
        original(fig, path, *args, **kwargs)
        found[str(path).rsplit("/", 1)[-1]] = problems(fig, kwargs.get("dpi", fig.dpi))

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", savefig)
    return found


def _data_axes(fig):
    cbars = {getattr(a, "_colorbar", None) and a for a in fig.axes}
    out = []
    for ax in fig.axes:
        if not ax.get_visible() or ax in cbars or hasattr(ax, "_colorbar") or ax.get_label() == "<colorbar>":
            continue
        has = any(len(line.get_xdata()) > 0 for line in ax.get_lines()) or ax.collections or ax.patches or ax.images
        if has:
            out.append(ax)
    return out


def _shares_label(ax, axis, axes):
    group = ax.get_shared_x_axes() if axis == "x" else ax.get_shared_y_axes()
    get = "get_xlabel" if axis == "x" else "get_ylabel"
    return any(getattr(other, get)() for other in group.get_siblings(ax) if other is not ax and other in axes)


def categorical(axis):
    """An axis of named categories (its tick labels are words, e.g. the faults): no unit."""
    texts = [t.get_text() for t in axis.get_ticklabels() if t.get_text()]
    return bool(texts) and not any(re.fullmatch(r"[−\-+0-9.e$\\{}^a-z]*", t) for t in texts)


def problems(fig, dpi):
    """What makes the figure hard to read (an empty list: nothing)."""
    found = []
    fig.set_dpi(dpi)
    fig.canvas.draw()                    # as saved: the layout and the ticks drawn at this dpi
    renderer = fig.canvas.get_renderer()
    canvas = fig.bbox
    width, height = fig.get_figwidth() * dpi, fig.get_figheight() * dpi
    if width > MAX_PX[0] or height > MAX_PX[1]:
        found.append(f"size {width:.0f} x {height:.0f} px")
    if not (fig._suptitle and fig._suptitle.get_text().strip()):
        found.append("no title")
    drawn = [(f"axes {ax.get_title()[:30]!r} / {ax.get_ylabel()[:30]!r}", ax.get_tightbbox(renderer))
             for ax in fig.axes if ax.get_visible()]
    drawn += [(f"text {t.get_text()[:30]!r}", t.get_window_extent(renderer))
              for t in fig.texts + ([fig._suptitle] if fig._suptitle else []) if t.get_text().strip()]
    drawn += [("figure legend", leg.get_window_extent(renderer)) for leg in fig.legends]
    for what, box in drawn:
        if box is not None and (box.x0 < canvas.x0 - 2 or box.y0 < canvas.y0 - 2 or box.x1 > canvas.x1 + 2
                                or box.y1 > canvas.y1 + 2):
            found.append(f"outside the canvas: {what}")
    axes = _data_axes(fig)
    labels = []
    for ax in fig.axes:
        if ax.get_visible():
            labels += [label for axis, label in ((ax.xaxis, ax.get_xlabel()), (ax.yaxis, ax.get_ylabel()))
                       if not categorical(axis)]
    for ax in axes:
        for axis in ("x", "y"):
            label = ax.get_xlabel() if axis == "x" else ax.get_ylabel()
            if not label and not _shares_label(ax, axis, axes):
                found.append(f"unlabelled {axis} axis in {ax.get_title()[:30]!r}")
    for label in filter(None, labels):
        if "[-]" in label:
            found.append(f"{label!r}: dimensionless is [1]")
        if not UNIT.search(label) and not label.startswith(COUNTS):
            found.append(f"{label!r}: no unit")
    boxes = [ax.get_window_extent(renderer) for ax in axes]
    for legend in fig.findobj(matplotlib.legend.Legend):
        if not legend.get_visible():
            continue
        box = legend.get_window_extent(renderer)
        if any(box.overlaps(b) for b in boxes):
            found.append(f"legend over data: {[t.get_text() for t in legend.get_texts()][:2]}")
    for ax in axes:
        kinds = {}
        for coll in ax.collections:
            if isinstance(coll, PathCollection) and len(coll.get_offsets()):
                marker = coll.get_paths()[0].vertices.round(3).tobytes() if coll.get_paths() else b""
                kinds.setdefault(marker, []).extend(map(tuple, np.round(np.asarray(coll.get_offsets()), 9)))
        for points in kinds.values():
            if len(points) != len(set(points)):
                found.append(f"overplotted markers in {ax.get_title()[:30]!r}: {len(points) - len(set(points))}")
    return found


def assert_readable(saved, *names):
    assert set(names) <= set(saved), sorted(saved)
    bad = {n: saved[n] for n in names if saved[n]}
    assert not bad, bad


@pytest.fixture(scope="module")
def runs(native_fmu):
    """{name: (scenario, result)} of calibration 1, a 60 s parking hold and an ECU scenario."""
    intervals = {"park_hold_15deg": 0.05}          # 60 s: 1200 points are plenty for a figure
    return {name: (scenario.load(name), simulation.simulate(scenario.load(name), native_fmu,
                                                             output_interval=intervals.get(name)))
            for name in ("calibration1", "park_hold_15deg", "ecu_shift_d_to_r")}


@pytest.fixture(scope="module")
def csvs(runs, tmp_path_factory):
    """Result CSVs of calibration 1 and the 60 s parking hold."""
    out = tmp_path_factory.mktemp("runs")
    for name in ("calibration1", "park_hold_15deg"):
        results.write_csv(runs[name][1], out / f"{name}.csv")
    return out


def test_run_and_ecu_figures(saved, runs, tmp_path):
    for name in ("calibration1", "park_hold_15deg", "ecu_shift_d_to_r"):
        sc, result = runs[name]
        figures.write_figures(result, sc.input_signals(), name, tmp_path, parking=sc.parking, paper=sc.paper,
                              paper_figures=sc.paper_figures)
        if ecu_figures.applies(sc):
            ecu_figures.write(result, sc.input_signals(), sc, tmp_path)
    assert_readable(saved, "calibration1_inputs.png", "calibration1_outputs.png", "calibration1_normal_forces.png",
                    "park_hold_15deg_parking.png", "ecu_shift_d_to_r_ecu.png")


def test_plot_of_two_runs(saved, csvs, tmp_path):
    csv = str(csvs / "park_hold_15deg.csv")
    assert cli.main(["plot", csv, str(csvs / "calibration1.csv"), "--out", str(tmp_path)]) == 0
    assert_readable(saved, "park_hold_15deg_vs_calibration1_plot.png")
    columns, _ = results.read_csv(csv)
    assert results.choose(columns, [], csv) == ["vehicle_speed_kmh", "position", "engine_speed", "acceleration",
                                                "throttle", "brake"]


def test_plot_default_is_a_handful_of_panels(csvs, tmp_path, monkeypatch):
    """The default figure: at most MAX_KEY panels, a screen's size; `all`: every column, in columns."""
    drawn = {}
    original = matplotlib.figure.Figure.savefig

    def savefig(fig, path, *args, **kwargs):
        drawn[str(path).split("/")[-2]] = (len([a for a in fig.axes if a.get_visible()]), problems(fig, kwargs["dpi"]))
        original(fig, path, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", savefig)
    csv = str(csvs / "calibration1.csv")
    cli.main(["plot", csv, "--out", str(tmp_path / "key")])
    cli.main(["plot", csv, "--vars", "all", "--out", str(tmp_path / "all")])
    panels, bad = drawn["key"]
    assert panels == results.MAX_KEY and not bad, bad
    panels, bad = drawn["all"]
    columns, _ = results.read_csv(csv)
    assert panels == len(columns) - 1
    assert not [b for b in bad if not b.startswith("size")], bad


def test_compare_figure_stays_in_the_common_span(saved, csvs, tmp_path, capsys):
    a, b = str(csvs / "park_hold_15deg.csv"), str(csvs / "calibration1.csv")     # 60 s against 10 s
    assert cli.main(["compare", a, b, "--out", str(tmp_path)]) == 0
    assert_readable(saved, "park_hold_15deg_vs_calibration1_compare.png")
    assert "engine_stalled" in capsys.readouterr().out          # the table: every variable both files have


def test_sil_figures(saved, native_parking_ssp, tmp_path):
    ssd = sil.prepare(native_parking_ssp, tmp_path / "system", sil.load_manoeuvre("forward_downhill"))
    result = sil.run_fmpy(ssd)
    legs, cruise = sil.legs_of(ssd)
    sil_figures.write(result, sil.metrics(result, legs, cruise), "forward_downhill", tmp_path)
    rng = np.random.default_rng(1)
    timing = {part: rng.lognormal(-9, 0.5, 500) for part in ("plant", "controller", "step")}
    reports = [{"engine": "fmpy", "step": h, "result": SimpleNamespace(timing=timing)} for h in (0.01, 0.001)]
    sil_figures.write_timing(reports, "forward_downhill", tmp_path)
    assert_readable(saved, "forward_downhill_fmpy_motion.png", "forward_downhill_fmpy_actuation.png",
                    "forward_downhill_fmpy_realtime.png")


def sweep_rows(governor_levels=(0.0, 750.0)):
    """Rows as a closed-loop sweep writes them: slope x mass x idle governor (a third dimension)."""
    rows, i = [], 0
    for gov in governor_levels:
        for slope in (-10.0, 0.0, 10.0):
            for mass in (1200.0, 1700.0):
                ok = not (gov == 0.0 and slope > 0)
                rows.append({"index": i, "slope": slope, "mass": mass, "engine_idle_speed": gov, "status": "ok",
                             "success": ok, "outcome": "completed" if ok else "safe stop with fault",
                             "fault": 0 if ok else 2, "max_abs_error_m": 0.01 * (1 + i % 3), "max_rollback_m": 0.002 * i,
                             "max_against_m": 0.001 * i, "end_speed_m_s": 0.0, "peak_speed_kmh": 4.0,
                             "time_to_complete_s": 12.0, "error": ""})
                i += 1
    return rows


def test_sweep_maps_facet_a_third_dimension(saved, tmp_path):
    rows = sweep_rows()
    assert maps.swept(rows) == ["engine_idle_speed"] and len(maps.facets(rows)) == 2
    maps.write_sil_maps(rows, tmp_path, "no_runaway")
    maps.write_safety_map(rows, tmp_path, "no_runaway")
    open_loop = [{"index": i, "slope": s, "mass": m, "throttle": th, "status": "ok",
                  "end_speed_kmh": 10.0 - s * (m / 1200.0) * (1.0 - th), "rollback_distance_m": max(0.0, s / 100.0),
                  "min_speed_kmh": 0.0, "time_to_5kmh_s": 3.0, "peak_slip": 0.1, "engine_stalled": False,
                  "wheel_lift_off": False, "error": ""}
                 for i, (s, m, th) in enumerate((s, m, th) for s in (0.0, 10.0, 20.0, 30.0)
                                                for m in (1200.0, 1700.0, 2200.0) for th in (0.4, 0.8))]
    maps.write_maps(open_loop, tmp_path, "hill_start")
    assert_readable(saved, "no_runaway_success.png", "no_runaway_safety.png", "hill_start_end_speed_kmh.png",
                    "hill_start_rollback_distance_m.png")


def test_sweep_maps_without_facets_overplot(saved, tmp_path):
    """The check itself: the success map of a three-dimensional sweep drawn flat (one facet)
    overplots, which the check reports."""
    rows = sweep_rows()
    flat = [{k: v for k, v in r.items() if k != "engine_idle_speed"} for r in rows]
    maps.write_sil_maps(flat, tmp_path, "flat")
    assert any("overplotted" in p for p in saved["flat_success.png"]), saved["flat_success.png"]


def test_campaign_figure(saved, tmp_path):
    rng = np.random.default_rng(3)
    rows = []
    for i, fault in enumerate(campaign.FAULTS):
        for k in range(12):
            outcome = ("completed", "safe stop with fault", "unsafe")[k % 3 if fault != "brake fade" else 0]
            t = float(rng.lognormal(-1, 1.2)) if outcome != "completed" else math.nan
            rows.append({"index": 12 * i + k, "fault": fault, "outcome": outcome,
                         "time_to_detect_s": 0.0 if k == 1 else t})
    campaign.write_figure(rows, tmp_path, "plant_faults")
    assert_readable(saved, "plant_faults_campaign.png")


def test_hil_figures(saved, native_fmu, tmp_path):
    hil.run("reverse_uphill", interface="virtual", channel="test_figures_hil", ecu="reference", duration=1.5,
            out=tmp_path, fmu=native_fmu, after_done=None, quiet=True)
    assert_readable(saved, "reverse_uphill_hil_timing.png", "reverse_uphill_hil_motion.png",
                    "reverse_uphill_hil_actuation.png")
