"""`python -m test_harness sweep SPEC`: many FMU runs on Dask, e.g. a hill-start feasibility map.

A sweep file (TOML) names a base scenario and either a full grid or a random sample over any
parameters and input levels (an input given a level is held constant over the run):

    base = "calibration1"          # scenario name or path
    stop_time = 10.0               # optional overrides of the scenario
    [grid]                         # every combination ...
    slope = {start = 0.0, stop = 30.0, num = 7}
    mass = [1200.0, 1700.0, 2200.0]
    [sample]                       # ... or n random points (uniform in [low, high])
    n = 200
    seed = 1
    slope = [0.0, 30.0]

Closed-loop sweeps (`kind = "sil"`) run a parking manoeuvre (test_harness/manoeuvres) of the SSP
system instead: the grid or sample names plant parameters or inputs (`slope`, `mass`) or, with a
`controller.` prefix, controller parameters (`"controller.cruise_speed"`); each point is one
closed-loop run of test_harness.sil's fmpy master and its row holds the manoeuvre's metrics:

    kind = "sil"
    manoeuvre = "parallel_park"
    [grid]
    slope = {start = -15.0, stop = 15.0, num = 13}

Each point is one FMU run through fmpy (one SSP system run for closed-loop sweeps). A worker keeps one extracted FMU and one instance for
all its points (reset between runs). The FMU file travels to the workers as data, so the same
command runs on a LocalCluster of processes (default) or on any `distributed` scheduler
(`--scheduler ADDRESS`) whose workers have this package installed. A point that fails is kept
as a row with its error; the sweep goes on.
"""
import csv
import hashlib
import itertools
import math
import random
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vehicle4wd_build.files import FileError, check_keys, nearest, number, text

from . import scenario as scenarios
from . import simulation

SWEEP_DIR = Path(__file__).resolve().parent / "sweeps"
CLIMB_SPEED_KMH = 5.0
ROLLBACK_FLOOR_M = 1e-3   # roll-back map: log colour scale from 1 mm
METRICS = ("status", "end_speed_kmh", "min_speed_kmh", "rollback_distance_m", "time_to_5kmh_s",
           "peak_slip", "engine_stalled", "wheel_lift_off", "error")


@dataclass
class Sweep:
    name: str
    base: scenarios.Scenario  # or, for kind "sil", a sil.Manoeuvre
    points: list          # list of {variable: value}
    kind: str = "fmu"     # "fmu": open-loop FMU runs; "sil": closed-loop SSP runs

    @property
    def variables(self):
        return list(self.points[0]) if self.points else []


def _levels(path, where, spec):
    """The levels of a grid variable: a non-empty list of numbers or {start, stop, num}."""
    if isinstance(spec, dict):
        check_keys(path, spec, ("start", "stop", "num"), where=f"{where}.", required=("start", "stop", "num"))
        start, stop = number(path, f"{where}.start", spec["start"]), number(path, f"{where}.stop", spec["stop"])
        if isinstance(spec["num"], bool) or not isinstance(spec["num"], int) or spec["num"] < 1:
            raise FileError(path, f"{where}.num", f"must be an integer >= 1, got {spec['num']!r}")
        return [float(x) for x in np.linspace(start, stop, spec["num"])]
    if not isinstance(spec, list) or not spec:
        raise FileError(path, where, f"must be a non-empty list of levels or {{start, stop, num}}, got {spec!r}")
    return [number(path, f"{where}[{k}]", x) for k, x in enumerate(spec)]


def _check_swept_names(path, section, names, slot=None):
    """Swept names: plant parameters or inputs, or (closed loop) controller.NAME, or (a slot
    manoeuvre) slot.KEY, a key of its [slot] section."""
    from vehicle4wd_build import slots

    for name in names:
        if name.startswith("controller."):
            continue
        if name.startswith("slot."):
            if slot is None:
                raise FileError(path, f"{section}.{name}", "the manoeuvre has no [slot] section")
            key = name[len("slot."):]
            if key not in ("length", "width", "slope", "street_heading", "center", "offset", "curb"):
                raise FileError(path, f"{section}.{name}", f"not a number of the slot{nearest(key, slots.KEYS)}")
            continue
        if name not in scenarios.DEFAULTS:
            raise FileError(path, f"{section}.{name}", f"no FMU parameter or input named {name!r}"
                            f"{nearest(name, scenarios.DEFAULTS)}")


def load(name_or_path):
    """A sweep file by name (test_harness/sweeps/NAME.toml) or path, every key checked like a
    scenario file's (vehicle4wd_build.files; the values of a point are checked by the FMU)."""
    path, data = scenarios.find_toml(name_or_path, SWEEP_DIR, "sweep file")
    kind = data.get("kind", "fmu")
    if kind not in ("fmu", "sil"):
        raise FileError(path, "kind", f"must be 'fmu' (open loop) or 'sil' (closed loop), got {kind!r}")
    if kind == "sil":
        from . import sil
        check_keys(path, data, ("kind", "manoeuvre", "stop_time", "step_size", "grid", "sample"),
                   required=("manoeuvre",), sections=("grid", "sample"))
        base = sil.load_manoeuvre(text(path, "manoeuvre", data["manoeuvre"]))
        overrides = ("stop_time", "step_size")
    else:
        check_keys(path, data, ("kind", "base", "stop_time", "output_interval", "grid", "sample"),
                   required=("base",), sections=("grid", "sample"))
        base = scenarios.load(text(path, "base", data["base"]))
        overrides = ("stop_time", "output_interval")
    for key in overrides:
        if key in data:
            setattr(base, key, number(path, key, data[key], minimum=0.0, strict_minimum=True))
    if ("grid" in data) == ("sample" in data):
        raise FileError(path, None, "give exactly one of [grid] or [sample]")
    if "grid" in data:
        names = list(data["grid"])
        _check_swept_names(path, "grid", names, getattr(base, "slot", None))
        points = [dict(zip(names, combo))
                  for combo in itertools.product(*(_levels(path, f"grid.{n}", data["grid"][n]) for n in names))]
    else:
        sample = dict(data["sample"])
        n = sample.pop("n", None)
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise FileError(path, "sample.n", f"must be an integer >= 1 (the number of points), got {n!r}")
        seed = sample.pop("seed", 0)
        if isinstance(seed, bool) or not isinstance(seed, int):
            raise FileError(path, "sample.seed", f"must be an integer, got {seed!r}")
        _check_swept_names(path, "sample", sample, getattr(base, "slot", None))
        bounds = {}
        for k, b in sample.items():
            if not isinstance(b, list) or len(b) != 2:
                raise FileError(path, f"sample.{k}", f"must be [low, high], got {b!r}")
            low, high = (number(path, f"sample.{k}[{i}]", x) for i, x in enumerate(b))
            if low > high:
                raise FileError(path, f"sample.{k}", f"low must be <= high, got [{low:g}, {high:g}]")
            bounds[k] = (low, high)
        rng = random.Random(seed)
        points = [{k: rng.uniform(low, high) for k, (low, high) in bounds.items()} for _ in range(n)]
    return Sweep(path.stem, base, points, kind)


# -- one point, on a worker --------------------------------------------------------------------
_WORKER_FMUS = {}   # FMU digest -> ReusableFMU, one per worker process


def _worker_fmu(fmu_bytes):
    key = hashlib.sha256(fmu_bytes).hexdigest()
    if key not in _WORKER_FMUS:
        path = Path(tempfile.mkdtemp(prefix="vehicle4wd_sweep_")) / "Vehicle4WD.fmu"
        path.write_bytes(fmu_bytes)
        _WORKER_FMUS[key] = simulation.ReusableFMU(path)
    return key, _WORKER_FMUS[key]


def metrics(result):
    """The hill-start figures of one run."""
    v = result["vehicle_speed_kmh"]
    reach = np.nonzero(v >= CLIMB_SPEED_KMH)[0]
    slip = max(np.max(np.abs(result["slip_front"])), np.max(np.abs(result["slip_rear"])))
    return {"status": "ok", "end_speed_kmh": float(v[-1]), "min_speed_kmh": float(v.min()),
            "rollback_distance_m": float(max(0.0, -result["position"].min())),
            "time_to_5kmh_s": float(result["time"][reach[0]]) if len(reach) else math.nan,
            "peak_slip": float(slip), "engine_stalled": bool(result["engine_stalled"].any()),
            "wheel_lift_off": bool(result["wheel_lift_off"].any()), "error": ""}


def _failed(row, error):
    row.update({m: math.nan for m in METRICS}, status="failed", engine_stalled=False,
               wheel_lift_off=False, error=f"{type(error).__name__}: {error}")
    return row


def run_point(index, point, base, fmu_bytes):
    """Row of one point: its index, its values and its metrics, or its error."""
    row = {"index": index, **point}
    key = None
    try:
        key, fmu = _worker_fmu(fmu_bytes)
        return {**row, **metrics(fmu.simulate(base.with_values(**point)))}
    except Exception as e:
        if key is not None:
            _WORKER_FMUS.pop(key).close()     # start the next point from a fresh instance
        return _failed(row, e)


# -- one closed-loop point, on a worker ---------------------------------------------------------
_WORKER_SYSTEMS = {}   # (SSP digest, manoeuvre, stop time, step) -> (ssd, FmpyMaster), per worker process
SIL_METRICS = ("status", "success", "outcome", "fault", "max_abs_error_m", "max_rollback_m", "max_against_m",
               "end_speed_m_s", "peak_speed_kmh", "time_to_complete_s", "error")


def _worker_system(ssp_bytes, manoeuvre):
    from . import sil

    key = (hashlib.sha256(ssp_bytes).hexdigest(), manoeuvre.name, manoeuvre.stop_time, manoeuvre.step_size)
    if key not in _WORKER_SYSTEMS:
        folder = Path(tempfile.mkdtemp(prefix="vehicle4wd_sil_sweep_"))
        (folder / "system.ssp").write_bytes(ssp_bytes)
        ssd = sil.prepare(folder / "system.ssp", folder / "system", manoeuvre)
        _WORKER_SYSTEMS[key] = (ssd, sil.FmpyMaster(ssd))
    return key, _WORKER_SYSTEMS[key]


def sil_values(point, slot=None):
    """{component: {name: value}} of a closed-loop point: `controller.NAME` for the controller,
    `slot.KEY` for the slot (its plant and controller values derived), any other name for the
    plant; and the point's Slot (None if the manoeuvre has none)."""
    from vehicle4wd_build import slots

    from . import sil

    values = {sil.PLANT: {}, sil.CONTROLLER: {}}
    changes = {}
    for name, value in point.items():
        comp, _, var = name.rpartition(".")
        if comp == "slot":
            changes[var] = value
        else:
            values[comp or sil.PLANT][var] = value
    if slot is not None:
        slot = slots.parse_slot("sweep point", {**slot.source, **changes}) if changes else slot
        values[sil.PLANT].update(slot.vehicle_values())
        values[sil.CONTROLLER].update(slot.controller_values())
    return (values, slot) if slot is not None else values


def _failed_sil(row, error):
    """`row` of a closed-loop point that failed: its metrics NaN, the error kept."""
    row.update({k: math.nan for k in SIL_METRICS}, status="failed", success=False, outcome="failed",
               error=f"{type(error).__name__}: {error}")
    return row


def run_sil_point(index, point, manoeuvre, ssp_bytes):
    """Row of one closed-loop point: its values and the manoeuvre's metrics, or its error."""
    from . import sil

    row = {"index": index, **point}
    if manoeuvre.slot is not None:
        return run_slot_point(row, point, manoeuvre, ssp_bytes)
    key = None
    try:
        key, (ssd, master) = _worker_system(ssp_bytes, manoeuvre)
        values = sil_values(point)
        legs, cruise = sil.legs_of(ssd, values[sil.CONTROLLER])
        m = sil.metrics(master.run(values=values, record_timing=False), legs, cruise)
    except Exception as e:
        if key is not None:
            _WORKER_SYSTEMS.pop(key)[1].close()
        return _failed_sil(row, e)
    row.update(status="ok", success=m["success"], outcome=m["outcome"], fault=m["fault"],
               max_abs_error_m=max(abs(r["final_error_m"]) for r in m["legs"]),
               max_rollback_m=max(r["rollback_m"] for r in m["legs"]), max_against_m=m["max_against_m"],
               end_speed_m_s=m["end_speed_m_s"],
               peak_speed_kmh=m["peak_speed_kmh"], time_to_complete_s=m["time_to_complete_s"], error="")
    for r in m["legs"]:
        row[f"leg_{r['leg']}_error_m"] = r["final_error_m"]
        row[f"leg_{r['leg']}_rollback_m"] = r["rollback_m"]
    return row


SLOT_METRICS = ("status", "success", "outcome", "reason", "fault", "moves", "heading_error_deg", "lateral_error_m",
                "longitudinal_error_m", "clearance_m", "peak_speed_kmh", "time_s", "error")
NO_PATH = ("no path into the slot", "does not fit in the slot")


def slot_outcome(m, held, at_rest):
    """(outcome, reason) of a slot point: completed (done, fault 0, within the accuracy and
    clearance targets, moves within the published figure), a safe stop (the ECU's fault, at rest,
    held, no contact, speed within the limit), else unsafe (a done with a wrong pose counts too)."""
    from .sil import COMPLETED, SAFE_STOP, UNSAFE
    from .sil import slot_metrics as sm

    within = (abs(m["heading_error_deg"]) <= sm.TARGETS["heading_deg"]
              and abs(m["lateral_error_m"]) <= sm.TARGETS["lateral_m"] and m["clearance_m"] >= sm.TARGETS["clearance_m"]
              and m["moves"] <= sm.PUBLISHED["moves"][m["kind"]] and m["peak_speed_kmh"] <= sm.TARGETS["speed_kmh"])
    if m["done"] and not m["fault"] and within:
        return COMPLETED, ""
    if m["fault"] and at_rest and held and m["clearance_m"] >= 0.0 and m["peak_speed_kmh"] <= sm.TARGETS["speed_kmh"]:
        from vehicle4wd_build import controller
        return SAFE_STOP, f"fault {m['fault']}: {controller.module('variables').FAULTS.get(m['fault'], '?')}"
    what = ("contact" if m["clearance_m"] < 0.0 else "done off the target" if m["done"] else
            "over speed" if m["peak_speed_kmh"] > sm.TARGETS["speed_kmh"] else "not held at the end")
    return UNSAFE, what


def run_slot_point(row, point, manoeuvre, ssp_bytes):
    """Row of one point of a slot manoeuvre: its slot metrics and outcome; a slot the ECU finds
    no path into is a safe stop (refused at initialization: the car never moves)."""
    from . import sil
    from .sil import SAFE_STOP
    from .sil import slot_metrics as sm

    key = None
    try:
        key, (ssd, master) = _worker_system(ssp_bytes, manoeuvre)
        values, slot = sil_values(point, manoeuvre.slot)
        params = {**sil.controller_values(ssd), **values[sil.CONTROLLER]}
        result = master.run(values=values, record_timing=False)
        m = sm.slot_metrics(result, slot, params)
    except Exception as e:
        if key is not None:
            _WORKER_SYSTEMS.pop(key)[1].close()
        row.update({k: math.nan for k in SLOT_METRICS}, status="failed", success=False, outcome="failed",
                   error=f"{type(e).__name__}: {e}")
        if any(n in str(e) for n in NO_PATH):
            row.update(status="ok", outcome=SAFE_STOP, reason="no path (refused by the planner)", peak_speed_kmh=0.0)
        return row
    held = bool(result["parking_brake_engaged"][-1])
    outcome, reason = slot_outcome(m, held, abs(float(result["vehicle_speed"][-1])) < 0.02)
    row.update(status="ok", success=m["meets"], outcome=outcome, reason=reason,
               **{k: m[k] for k in SLOT_METRICS if k in m}, error="")
    return row


def _task(sweep):
    if sweep.kind == "campaign":
        from .campaign import run_point as run_campaign_point
        return run_campaign_point
    return run_sil_point if sweep.kind == "sil" else run_point


def run_serial(sweep, fmu):
    fmu_bytes = Path(fmu).read_bytes()
    return [_task(sweep)(i, p, sweep.base, fmu_bytes) for i, p in enumerate(sweep.points)]


# -- the whole sweep on Dask -------------------------------------------------------------------
def _progress(done, total, started, stream=sys.stderr):
    """A progress bar on a terminal; a line every 10 % otherwise (logs, CI)."""
    tty = stream.isatty()
    if not tty and done != total and done % max(1, total // 10):
        return
    width = 40
    filled = int(width * done / total) if total else width
    rate = done / max(time.perf_counter() - started, 1e-9)
    stream.write(f"{chr(13) if tty else ''}[{'#' * filled}{'.' * (width - filled)}] "
                 f"{done}/{total} points, {rate:.1f}/s" + ("\n" if done == total or not tty else ""))
    stream.flush()


def run_dask(sweep, fmu, workers=2, scheduler=None, progress=True):
    """Rows of all points, in point order, computed on a Dask cluster."""
    from dask.distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler:
        client = Client(scheduler)
    else:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
    try:
        fmu_data = client.scatter(Path(fmu).read_bytes(), broadcast=True)
        futures = {client.submit(_task(sweep), i, p, sweep.base, fmu_data, pure=False): i
                   for i, p in enumerate(sweep.points)}
        rows, started = {}, time.perf_counter()
        for future in as_completed(futures):
            i = futures[future]
            try:
                rows[i] = future.result()
            except Exception as e:           # the worker itself died: keep the point as failed
                failed = _failed if sweep.kind == "fmu" else _failed_sil
                rows[i] = failed({"index": i, **sweep.points[i]}, e)
            if progress:
                _progress(len(rows), len(futures), started)
        return [rows[i] for i in range(len(sweep.points))]
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def write_table(rows, path):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(dict.fromkeys(k for r in rows for k in r)), restval="")
        writer.writeheader()
        writer.writerows(rows)
    return path


def _throttle_panels(rows, max_levels=6, bins=4):
    """[(title, rows)]: one panel per throttle level of a grid; a sample's continuous throttle is
    binned into `bins` equal intervals; one panel when throttle is not swept."""
    if "throttle" not in rows[0]:
        return [("", rows)]
    levels = sorted({r["throttle"] for r in rows})
    if len(levels) <= max_levels:
        return [(f"throttle {x:g}", [r for r in rows if r["throttle"] == x]) for x in levels]
    edges = np.linspace(levels[0], levels[-1], bins + 1)
    panels = []
    for i, (lo, hi) in enumerate(zip(edges, edges[1:])):
        sel = [r for r in rows if lo <= r["throttle"] < hi or (i == bins - 1 and r["throttle"] == hi)]
        if sel:
            panels.append((f"throttle {lo:.2f}-{hi:.2f}", sel))
    return panels


def write_maps(rows, out_dir, name):
    """Feasibility map (end speed, climb boundary at 0 km/h) and roll-back distance map, slope x
    mass, one panel per throttle level."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in rows if r["status"] == "ok"]
    if not ok or not {"slope", "mass"} <= set(ok[0]):
        return []
    panels = _throttle_panels(ok)
    paths = []
    for key, label, cmap in (("end_speed_kmh", "speed at the end [km/h]", "RdYlGn"),
                             ("rollback_distance_m", "roll-back distance [m]", "viridis")):
        fig, axes = plt.subplots(1, len(panels), figsize=(3.6 * len(panels) + 1.2, 3.6),
                                 squeeze=False, sharey=True, constrained_layout=True)
        values = np.array([r[key] for r in ok])
        vmin, vmax = np.nanmin(values), np.nanmax(values)
        if key == "end_speed_kmh":           # diverging around 0: red rolls back, green climbs
            bound = max(abs(vmin), abs(vmax))
            vmin, vmax = -bound, bound
        norm = None
        if key == "rollback_distance_m":     # from mm (climbs away) to the whole run (rolls down)
            values = np.maximum(values, ROLLBACK_FLOOR_M)
            vmin, vmax = ROLLBACK_FLOOR_M, max(np.nanmax(values), 10 * ROLLBACK_FLOOR_M)
            levels = np.geomspace(vmin, vmax, 21)
            norm = matplotlib.colors.LogNorm(vmin, vmax)
        else:
            levels = np.linspace(vmin, vmax, 21) if vmax > vmin else 20
        mesh = None
        for ax, (title, sel) in zip(axes[0], panels):
            x = np.array([r["slope"] for r in sel])
            y = np.array([r["mass"] for r in sel])
            z = np.array([r[key] for r in sel])
            if norm is not None:
                z = np.maximum(z, ROLLBACK_FLOOR_M)
            try:                              # needs >= 3 points that are not on one line
                mesh = ax.tricontourf(x, y, z, levels=levels, cmap=cmap, norm=norm)
                climb = np.array([r["end_speed_kmh"] for r in sel])
                if climb.min() < 0 < climb.max():
                    cs = ax.tricontour(x, y, climb, levels=[0.0], colors="k", linewidths=2)
                    ax.clabel(cs, fmt={0.0: "climb / no climb"}, fontsize=7)
            except (ValueError, RuntimeError):
                pass                              # too few points for a surface: dots only
            ax.scatter(x, y, s=4, c="k", alpha=0.3)
            ax.set_title(title)
            ax.set_xlabel("slope [deg]")
        axes[0][0].set_ylabel("mass [kg]")
        if mesh is not None:
            ticks = (matplotlib.ticker.MaxNLocator(8) if norm is None
                     else [10.0 ** e for e in range(-3, 4) if vmin <= 10.0 ** e <= vmax])
            fig.colorbar(mesh, ax=axes[0].tolist(), label=label, ticks=ticks, format="%g")
        fig.suptitle(f"{name}: {label}")
        path = Path(out_dir) / f"{name}_{key}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        paths.append(path)
    return paths


def colour_range(z):
    """(vmin, vmax) of a map's colour scale: the data's own range (finite values), widened a
    little when they are all equal, so that the cells differ in colour."""
    finite = z[np.isfinite(z)]
    if not finite.size:
        return 0.0, 1.0
    lo, hi = float(finite.min()), float(finite.max())
    pad = 0.05 * (hi - lo) if hi > lo else max(abs(hi) * 0.05, 1e-6)
    return lo - pad if hi == lo else lo, hi + pad if hi == lo else hi


def write_sil_maps(rows, out_dir, name):
    """Closed-loop map over slope x mass: largest final error of a leg, largest roll-back, and
    where the manoeuvre meets all its targets."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from . import sil

    if not rows or not {"slope", "mass"} <= set(rows[0]):
        return []
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2), constrained_layout=True, sharey=True)
    x = np.array([r["slope"] for r in rows])
    y = np.array([r["mass"] for r in rows])
    for ax, key, label, limit in ((axes[0], "max_abs_error_m", "largest |final error| of a leg [cm]",
                                   sil.LEG_TOLERANCE_M),
                                  (axes[1], "max_rollback_m", "largest roll-back at a start [cm]",
                                   sil.ROLLBACK_LIMIT_M)):
        z = np.array([100 * r[key] if r["status"] == "ok" and np.isfinite(r[key]) else np.nan for r in rows])
        vmin, vmax = colour_range(z)
        dots = ax.scatter(x, y, c=z, cmap="viridis", vmin=vmin, vmax=vmax, s=160, marker="s")
        bad = ~np.isfinite(z)
        ax.scatter(x[bad], y[bad], marker="x", c="r", s=60, label="no result (leg not ended / failed)")
        bar = fig.colorbar(dots, ax=ax, label=f"{label} (target {100 * limit:g})")
        if vmin <= 100 * limit <= vmax:
            bar.ax.axhline(100 * limit, color="r", lw=1.5)        # the target on the scale
        ax.set_title(label)
        if bad.any():
            ax.legend(fontsize=7, loc="lower left")
    ok = np.array([bool(r["success"]) for r in rows])
    ax = axes[2]
    ax.scatter(x[ok], y[ok], c="tab:green", s=160, marker="s", label="all targets met")
    ax.scatter(x[~ok], y[~ok], c="tab:red", s=160, marker="s", label="a target missed")
    ax.set_title(f"success: {ok.sum()} of {len(rows)} points")
    ax.legend(fontsize=8, loc="lower left")
    for ax in axes:
        ax.set_xlabel("slope [deg] (car faces uphill when > 0)")
    axes[0].set_ylabel("mass [kg]")
    fig.suptitle(f"{name}: closed-loop manoeuvre over slope and mass")
    path = Path(out_dir) / f"{name}_success.png"
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return [path]


OUTCOME_COLOURS = {"completed": "tab:green", "safe stop with fault": "tab:orange", "unsafe": "tab:red",
                   "failed": "black"}


def write_safety_map(rows, out_dir, name):
    """Closed-loop safety map over slope x mass, one panel per idle-governor level (when swept):
    each point's outcome (completed / safe stop with fault / unsafe), labelled with its largest
    travel against a leg's direction [cm] and, for a safe stop, the ECU's fault code."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from . import sil

    if not rows or not {"slope", "mass", "outcome"} <= set(rows[0]):
        return []
    key = "engine_idle_speed"
    levels = sorted({r[key] for r in rows}) if key in rows[0] else [None]
    fig, axes = plt.subplots(1, len(levels), figsize=(6.2 * len(levels), 4.6), constrained_layout=True,
                             sharey=True, squeeze=False)
    for ax, level in zip(axes[0], levels):
        sel = [r for r in rows if level is None or r[key] == level]
        for outcome, colour in OUTCOME_COLOURS.items():
            pts = [r for r in sel if r["outcome"] == outcome]
            if pts:
                ax.scatter([r["slope"] for r in pts], [r["mass"] for r in pts], c=colour, s=420, marker="s",
                           label=f"{outcome} ({len(pts)})")
        for r in sel:
            against = r.get("max_against_m", math.nan)
            label = f"{100 * against:.1f}" if isinstance(against, float) and math.isfinite(against) else "?"
            if r["outcome"] == sil.SAFE_STOP:
                label += f"\nF{int(r['fault'])}"
            ax.annotate(label, (r["slope"], r["mass"]), ha="center", va="center", fontsize=6.5)
        title = "" if level is None else ("idle governor off (engine stalls)" if level == 0
                                          else f"idle governor {level:g} rpm")
        ax.set_title(title)
        ax.set_xlabel("slope [deg] (car faces uphill when > 0)")
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=3)
    axes[0][0].set_ylabel("mass [kg]")
    fig.suptitle(f"{name}: outcome per point; labels: largest travel against a leg [cm] "
                 f"(limit {100 * sil.AGAINST_LIMIT_M:g}), F = fault code")
    path = Path(out_dir) / f"{name}_safety.png"
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return [path]


def write_slot_map(rows, out_dir, name):
    """Map of a slot sweep: slope x mass in each panel, one panel per slot length (columns) and
    idle-governor level (rows); each point coloured by its outcome and labelled with its moves
    (completed) or its fault code / reason (safe stop, unsafe)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not rows or not {"slot.slope", "mass", "outcome"} <= set(rows[0]):
        return []
    lengths = sorted({r["slot.length"] for r in rows}) if "slot.length" in rows[0] else [None]
    governors = sorted({r["engine_idle_speed"] for r in rows}) if "engine_idle_speed" in rows[0] else [None]
    fig, axes = plt.subplots(len(governors), len(lengths), figsize=(3.6 * len(lengths) + 0.8, 3.2 * len(governors) + 1.0),
                             sharex=True, sharey=True, squeeze=False, constrained_layout=True)
    seen = set()
    for i, gov in enumerate(governors):
        for j, length in enumerate(lengths):
            ax = axes[i][j]
            sel = [r for r in rows if (gov is None or r["engine_idle_speed"] == gov)
                   and (length is None or r["slot.length"] == length)]
            for outcome, colour in OUTCOME_COLOURS.items():
                pts = [r for r in sel if r["outcome"] == outcome]
                if pts:
                    ax.scatter([r["slot.slope"] for r in pts], [r["mass"] for r in pts], c=colour, s=260, marker="s",
                               label=outcome if outcome not in seen else None)
                    seen.add(outcome)
            for r in sel:
                if r["outcome"] == "completed":
                    label = f"{int(r['moves'])}"
                elif r.get("reason", "").startswith("no path"):
                    label = "no\npath"
                else:
                    label = f"F{int(r['fault'])}" if isinstance(r.get("fault"), (int, float)) and r["fault"] == r["fault"] \
                        and r["fault"] else "?"
                ax.annotate(label, (r["slot.slope"], r["mass"]), ha="center", va="center", fontsize=6.5)
            head = "" if length is None else f"slot {length:.2f} m"
            gov_text = "" if gov is None else ("governor off" if gov == 0 else f"governor {gov:g} rpm")
            ax.set_title(", ".join(t for t in (head, gov_text) if t), fontsize=9)
            if i == len(governors) - 1:
                ax.set_xlabel("street slope [deg]")
            if j == 0:
                ax.set_ylabel("mass [kg]")
            ax.margins(0.15)
    fig.legend(loc="outside lower center", ncol=4, fontsize=8)
    fig.suptitle(f"{name}: outcome per point; labels: moves (completed), F = fault code", fontsize=10)
    path = Path(out_dir) / f"{name}_map.png"
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return [path]


def run(spec, workers=2, scheduler=None, out="out", fmu=None):
    """Run a sweep file; `fmu` is the FMU to run (open loop) or the SSP (kind "sil")."""
    sweep = load(spec)
    if sweep.kind == "sil":
        from . import sil
        fmu = sil.ensure_ssp(fmu or sil.DEFAULT_NATIVE_SSP)     # the native plant unless told
    else:
        fmu = simulation.ensure_fmu(fmu or simulation.DEFAULT_FMU)
    started = time.perf_counter()
    rows = run_dask(sweep, fmu, workers=workers, scheduler=scheduler)
    wall = time.perf_counter() - started
    table = write_table(rows, Path(out) / f"{sweep.name}.csv")
    if sweep.kind == "sil" and sweep.base.slot is not None:
        maps = write_slot_map(rows, out, sweep.name)
        counts = {o: sum(r["outcome"] == o for r in rows) for o in OUTCOME_COLOURS}
        print("outcomes: " + ", ".join(f"{n} {o}" for o, n in counts.items()))
        for r in rows:
            if r["outcome"] != "completed":
                print(f"  point {r['index']}: {r['outcome']}: {r.get('reason') or r.get('error')}")
    elif sweep.kind != "sil":
        maps = write_maps(rows, out, sweep.name)
    else:
        maps = write_sil_maps(rows, out, sweep.name)
        maps += write_safety_map(rows, out, sweep.name)
        counts = {o: sum(r["outcome"] == o for r in rows) for o in OUTCOME_COLOURS}
        against = max((r["max_against_m"] for r in rows if r["status"] == "ok"), default=math.nan)
        print("outcomes: " + ", ".join(f"{n} {o}" for o, n in counts.items()) +
              f"; largest travel against a leg {100 * against:.1f} cm")
    failed = sum(r["status"] != "ok" for r in rows)
    where = scheduler or f"a LocalCluster of {workers} worker processes"
    print(f"{len(rows)} points ({failed} failed) in {wall:.1f} s on {where}: "
          f"{len(rows) / wall:.1f} points/s")
    for path in [table, *maps]:
        print(f"wrote {path}")
    return rows
