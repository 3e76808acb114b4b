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
import hashlib
import itertools
import math
import random
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vehicle4wd_build.files import FileError, check_keys, nearest, number, text

from ..run import scenario as scenarios
from ..run import simulation
from . import runner
from .maps import OUTCOME_COLOURS, write_maps, write_safety_map, write_sil_maps, write_slot_map
from .runner import _WORKER_SYSTEMS, _worker_system, write_table

SWEEP_DIR = Path(__file__).resolve().parent / "sweeps"
CLIMB_SPEED_KMH = 5.0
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
    """A sweep file by name (test_harness/studies/sweeps/NAME.toml) or path, every key checked like a
    scenario file's (vehicle4wd_build.files; the values of a point are checked by the FMU)."""
    path, data = scenarios.find_toml(name_or_path, SWEEP_DIR, "sweep file")
    kind = data.get("kind", "fmu")
    if kind not in ("fmu", "sil"):
        raise FileError(path, "kind", f"must be 'fmu' (open loop) or 'sil' (closed loop), got {kind!r}")
    if kind == "sil":
        from .. import sil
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
SIL_METRICS = ("status", "success", "outcome", "fault", "max_abs_error_m", "max_rollback_m", "max_against_m",
               "end_speed_m_s", "peak_speed_kmh", "time_to_complete_s", "error")


def sil_values(point, slot=None):
    """{component: {name: value}} of a closed-loop point: `controller.NAME` for the controller,
    `slot.KEY` for the slot (its plant and controller values derived), any other name for the
    plant; and the point's Slot (None if the manoeuvre has none)."""
    from vehicle4wd_build import slots

    from .. import sil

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
    from .. import sil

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
    from ..sil import COMPLETED, SAFE_STOP, UNSAFE
    from ..sil import slot_metrics as sm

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
    from .. import sil
    from ..sil import SAFE_STOP
    from ..sil import slot_metrics as sm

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
    return run_sil_point if sweep.kind == "sil" else run_point


def run_serial(sweep, fmu):
    fmu_bytes = Path(fmu).read_bytes()
    return [_task(sweep)(i, p, sweep.base, fmu_bytes) for i, p in enumerate(sweep.points)]


def run_dask(sweep, fmu, workers=2, scheduler=None, progress=True):
    """Rows of all points, in point order, computed on a Dask cluster (runner.run_dask)."""
    return runner.run_dask(sweep, fmu, _task(sweep), _failed if sweep.kind == "fmu" else _failed_sil,
                           workers=workers, scheduler=scheduler, progress=progress)


def run(spec, workers=2, scheduler=None, out="out", fmu=None, limit=None):
    """Run a sweep file; `fmu` is the FMU to run (open loop) or the SSP (kind "sil"); `limit`: only
    the first that many points (a quick check of the file and the default paths)."""
    sweep = load(spec)
    if limit is not None:
        sweep.points = sweep.points[:limit]
    if sweep.kind == "sil":
        from .. import sil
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
