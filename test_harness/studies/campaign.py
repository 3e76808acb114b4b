"""`python -m test_harness campaign NAME`: a fault-injection campaign on Dask. Every fault of the
plant (docs/ecu.md, "Signals": wheel sensor frozen or dead, brake fade, engine derate) is injected
at random (seeded) times into each manoeuvre, in closed loop with the reference ECU; each run ends
completed, safely stopped with the ECU's fault set, or unsafe (test_harness/sil/metrics.py).

A campaign file (test_harness/studies/campaigns/NAME.toml):

    manoeuvres = ["reverse_uphill", "forward_downhill", "parallel_park"]
    runs = 25          # per manoeuvre and fault
    seed = 16

Injection: through the plant's fault inputs, set by the project's fmpy master at the first
communication point at or after the drawn time (FmpyMaster.run `events`), and held to the end.
The time is uniform over [0, T], T the manoeuvre's healthy time to complete (a run without fault
first measures it), so faults strike in every phase; brake fade and engine derate draw their
factor uniformly from FACTOR_RANGE. Runs use the native plant (dist/ParkingManoeuvre_native.ssp)
unless given another SSP.
"""
import math
import random
import time
from pathlib import Path

from vehicle4wd_build.files import FileError, check_keys, find_toml

CAMPAIGN_DIR = Path(__file__).resolve().parent / "campaigns"
# name -> (plant input, value or (low, high) of a uniform draw)
FAULTS = {"wheel sensor frozen": ("fault_wheel_sensor", 1), "wheel sensor dead": ("fault_wheel_sensor", 2),
          "brake fade": ("fault_brake_efficiency", (0.0, 0.5)), "engine derate": ("fault_engine_torque", (0.0, 0.5))}
OUTCOMES = ("completed", "safe stop with fault", "unsafe", "failed")


def load(name_or_path):
    """(name, manoeuvres, runs, seed) of a campaign file, every key checked."""
    from .. import sil

    path, data = find_toml(name_or_path, CAMPAIGN_DIR, "campaign file")
    check_keys(path, data, ("description", "manoeuvres", "runs", "seed"), required=("manoeuvres", "runs"))
    names = data["manoeuvres"]
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise FileError(path, "manoeuvres", f"must be a non-empty list of manoeuvre names, got {names!r}")
    manoeuvres = [sil.load_manoeuvre(n) for n in names]
    runs = data["runs"]
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise FileError(path, "runs", f"must be an integer >= 1 (runs per manoeuvre and fault), got {runs!r}")
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise FileError(path, "seed", f"must be an integer, got {seed!r}")
    return Path(path).stem, manoeuvres, runs, seed


def draw(manoeuvres, runs, seed, horizons):
    """The campaign's runs: [{manoeuvre, fault, input, value, time}], `horizons` the healthy time
    to complete of each manoeuvre (by name)."""
    rng = random.Random(seed)
    points = []
    for m in manoeuvres:
        for fault, (name, value) in FAULTS.items():
            for _ in range(runs):
                v = rng.uniform(*value) if isinstance(value, tuple) else value
                points.append({"manoeuvre": m.name, "fault": fault, "input": name, "value": v,
                               "time": round(rng.uniform(0.0, horizons[m.name]), 2)})
    return points


_MANOEUVRES = {}   # name -> Manoeuvre, per worker


def run_point(index, point, _base, ssp_bytes):
    """Row of one injected run: its draw, outcome, time to detect, final error (or its error)."""
    from .. import sil
    from .runner import _WORKER_SYSTEMS, _worker_system

    row = {"index": index, **point}
    key = None
    try:
        manoeuvre = _MANOEUVRES.setdefault(point["manoeuvre"], sil.load_manoeuvre(point["manoeuvre"]))
        key, (ssd, master) = _worker_system(ssp_bytes, manoeuvre)
        value = int(point["value"]) if point["input"] == "fault_wheel_sensor" else float(point["value"])
        result = master.run(record_timing=False, events=[(point["time"], sil.PLANT, point["input"], value)])
        legs, cruise = sil.legs_of(ssd)
        m = sil.metrics(result, legs, cruise)
    except Exception as e:
        if key is not None:
            _WORKER_SYSTEMS.pop(key)[1].close()
        return {**row, "outcome": "failed", "error": f"{type(e).__name__}: {e}"}
    t, fault = result["time"], result["fault"]
    raised = [i for i in range(len(t)) if fault[i]]
    x = result["position"]
    return {**row, "outcome": m["outcome"], "fault_code": m["fault"],
            "time_to_detect_s": float(t[raised[0]] - point["time"]) if raised else math.nan,
            "final_error_m": float(x[-1] - (x[0] + sum(legs))), "max_against_m": m["max_against_m"],
            "end_speed_m_s": m["end_speed_m_s"], "error": ""}


class _Campaign:
    """What runner.run_dask needs of a sweep."""
    kind = "campaign"
    base = None

    def __init__(self, points):
        self.points = points


def horizons(manoeuvres, ssp_file):
    """Healthy time to complete of each manoeuvre (a run without fault)."""
    from .. import sil
    from .runner import _worker_system

    out = {}
    data = Path(ssp_file).read_bytes()
    for m in manoeuvres:
        _, (ssd, master) = _worker_system(data, m)
        legs, cruise = sil.legs_of(ssd)
        done = sil.metrics(master.run(record_timing=False), legs, cruise)["time_to_complete_s"]
        out[m.name] = done if math.isfinite(done) else m.stop_time
    return out


def summary(rows):
    """Per fault: counts of each outcome, time to detect (median, max), final error."""
    out = []
    for fault in FAULTS:
        sel = [r for r in rows if r["fault"] == fault]
        detect = sorted(r["time_to_detect_s"] for r in sel if math.isfinite(r.get("time_to_detect_s", math.nan)))
        errors = [abs(r["final_error_m"]) for r in sel if r["outcome"] == "completed"]
        out.append({"fault": fault, "runs": len(sel), **{o: sum(r["outcome"] == o for r in sel) for o in OUTCOMES},
                    "detected": len(detect),
                    "detect_median_s": detect[len(detect) // 2] if detect else math.nan,
                    "detect_max_s": detect[-1] if detect else math.nan,
                    "completed_max_error_m": max(errors) if errors else math.nan,
                    "max_against_m": max((r["max_against_m"] for r in sel if r["outcome"] != "failed"),
                                         default=math.nan)})
    return out


def summary_text(table):
    lines = [f"{'fault':<22}{'runs':>5}{'completed':>10}{'safe stop':>10}{'unsafe':>7}{'failed':>7}"
             f"{'detected':>9}{'detect median':>14}{'max':>7}{'error (completed)':>18}{'against':>9}",
             f"{'':<22}{'':>5}{'':>10}{'':>10}{'':>7}{'':>7}{'':>9}{'[s]':>14}{'[s]':>7}{'max [cm]':>18}{'[cm]':>9}"]
    for r in table:
        lines.append(f"{r['fault']:<22}{r['runs']:>5}{r['completed']:>10}{r['safe stop with fault']:>10}"
                     f"{r['unsafe']:>7}{r['failed']:>7}{r['detected']:>9}{r['detect_median_s']:>14.2f}"
                     f"{r['detect_max_s']:>7.2f}{100 * r['completed_max_error_m']:>18.2f}"
                     f"{100 * r['max_against_m']:>9.1f}")
    return "\n".join(lines)


def write_figure(rows, out_dir, name):
    """Outcome per fault (stacked bars) and time to detect per fault (dots over the runs, on a
    logarithmic axis; a fault raised within the injection's step is drawn at the axis' floor)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..run.figures import finish, legend_outside
    from .maps import OUTCOME_COLOURS

    faults = list(FAULTS)
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(14, 4.8), layout="constrained")
    bottom = [0] * len(faults)
    for outcome in OUTCOMES:
        counts = [sum(r["fault"] == f and r["outcome"] == outcome for r in rows) for f in faults]
        if any(counts):
            ax.bar(faults, counts, bottom=bottom, color=OUTCOME_COLOURS[outcome], label=f"{outcome} ({sum(counts)})")
            bottom = [b + c for b, c in zip(bottom, counts)]
    ax.set_ylabel("runs")
    ax.set_xlabel("fault injected")
    ax.set_title(f"outcome per fault ({len(rows)} runs)", fontsize=10)
    legend_outside(ax)
    detected = [r["time_to_detect_s"] for r in rows if math.isfinite(r.get("time_to_detect_s", math.nan))]
    positive = [t for t in detected if t > 0]
    floor = min(positive) / 2 if positive else 0.01
    rng = random.Random(0)
    for i, f in enumerate(faults):
        sel = [r for r in rows if r["fault"] == f and math.isfinite(r.get("time_to_detect_s", math.nan))]
        bx.scatter([i + rng.uniform(-0.2, 0.2) for _ in sel], [max(r["time_to_detect_s"], floor) for r in sel], s=10,
                   c=[OUTCOME_COLOURS[r["outcome"]] for r in sel])
    bx.set_xticks(range(len(faults)), faults)
    bx.set_xlabel("fault injected")
    bx.set_yscale("log")
    if detected:
        bx.set_ylim(floor / 1.5, max(detected + [floor]) * 1.5)      # every point inside the axes
    bx.set_ylabel("time from injection to the ECU's fault [s]")
    bx.set_title("time to detect (runs in which the ECU raised a fault)", fontsize=10)
    return finish(fig, Path(out_dir) / f"{name}_campaign.png",
                  f"{name}: faults injected at random times into each manoeuvre", dpi=100)


def run(spec, workers=2, scheduler=None, out="out", ssp_file=None, serial=False, limit=None):
    """Run a campaign file: table (CSV), summary (text), figure; returns the rows. `limit`: only
    the first that many of the drawn runs (a quick check)."""
    from .. import sil
    from .runner import run_dask, write_table
    from .sweep import _failed_sil

    name, manoeuvres, runs, seed = load(spec)
    ssp_file = sil.ensure_ssp(ssp_file or sil.DEFAULT_NATIVE_SSP)
    points = draw(manoeuvres, runs, seed, horizons(manoeuvres, ssp_file))[:limit]
    started = time.perf_counter()
    if serial:
        data = Path(ssp_file).read_bytes()
        rows = [run_point(i, p, None, data) for i, p in enumerate(points)]
    else:
        rows = run_dask(_Campaign(points), ssp_file, run_point, _failed_sil, workers=workers, scheduler=scheduler)
    wall = time.perf_counter() - started
    table = summary(rows)
    text = summary_text(table)
    where = "serially" if serial else scheduler or f"on a LocalCluster of {workers} worker processes"
    text += f"\n{len(rows)} runs in {wall:.1f} s {where}: {len(rows) / wall:.1f} runs/s"
    out = Path(out)
    paths = [write_table(rows, out / f"{name}_campaign.csv"), write_figure(rows, out, name)]
    (out / f"{name}_campaign.txt").write_text(text + "\n")
    print(text)
    for p in paths + [out / f"{name}_campaign.txt"]:
        print(f"wrote {p}")
    return rows

