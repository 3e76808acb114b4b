"""`python -m test_harness campaign NAME`: a fault-injection campaign on Dask. Faults of the
plant (its fault inputs: wheel sensor frozen or dead, brake fade, engine derate) and faults of the
signals between the ECU and the plant (the commands brake, throttle, gear and parking brake as
the plant gets them; the sensors as the ECU gets them: stuck, zero, offset, scaled, delayed,
dropped, glitched; test_harness/sil/faults.py) are injected at random (seeded) times into each
manoeuvre, in closed loop with the reference ECU. Each run ends completed, safely stopped with the
ECU's fault set, or unsafe (`outcome`).

A campaign file (test_harness/studies/campaigns/NAME.toml):

    manoeuvres = ["reverse_uphill", "forward_downhill", "parallel_park"]
    runs = 25          # per manoeuvre and fault
    seed = 16
    faults = ["brake command zero", "pulse count doubled"]   # names of FAULTS; default: the plant's four
    slopes = [-20.0, -10.0, 0.0, 10.0, 20.0]                 # deg; run i of a manoeuvre and fault on
                                                             # slopes[i % len]; default: the manoeuvre's

Injection: the plant's fault inputs are set by the project's fmpy master at the first
communication point at or after the drawn time (FmpyMaster.run `events`) and held to the end; a
signal fault corrupts the signal at every exchange from that time on (FmpyMaster.run `faults`).
The time is uniform over [0, T], T the manoeuvre's healthy time to complete (a run without fault
first measures it), so faults strike in every phase; a fault's random value (a factor, an offset,
a probability) is drawn uniformly from its range. A run ends early once the ECU's fault (or done)
is set, the parking brake engaged and the car at rest for SETTLE_TIME (FmpyMaster.run `settle`:
the latched state cannot change), else at the manoeuvre's stop time. Runs use the native plant
(dist/ParkingManoeuvre_native.ssp) unless given another SSP.

Outcome of a run (stricter than a map point's, sil/metrics.py): unsafe if any leg travels more than
AGAINST_LIMIT_M against its direction, the car exceeds SPEED_LIMIT_KMH, or it is not held at the
end (at rest, with the parking brake engaged or the brakes holding the wheels); a run that reports
done with fault 0 but misses a target (a silent wrong end) is unsafe too. Where the service brake
is lost going downhill the stop cannot be at the target: the run's distance from the moment the
loss can be known to the stop is compared with the physical bound (sil/bounds.py): unsafe beyond
BOUND_MARGIN times it.
"""
import math
import random
import time
from pathlib import Path

from vehicle4wd_build.files import FileError, check_keys, find_toml, number

CAMPAIGN_DIR = Path(__file__).resolve().parent / "campaigns"
SPEED_LIMIT_KMH = 10.0
SETTLE_TIME = 3.0     # s: a run ends once its fault (or done) is latched with the car parked this long
BOUND_MARGIN = 1.2
INT32_MAX = 2 ** 31 - 1
# what the ECU reads (the controller's connected inputs of the reference system)
SENSORS = ("wheel_pulse_count", "wheel_speed_measured", "acceleration_measured", "gear_engaged", "brake_locked",
           "parking_brake_engaged", "brake_applied")


def _plant(name, value):
    """A plant fault input: ('plant', input, value or (low, high) of a uniform draw)."""
    return ("plant", name, value)


def _signal(signal, kind, value=0.0, duration=math.inf, amplitude=0.0):
    """A signal fault: ('signal', component.input, kind, value or (low, high), duration, amplitude)."""
    return ("signal", signal, kind, value, duration, amplitude)


# name -> the injections it makes at once
FAULTS = {
    # the plant's own fault inputs
    "wheel sensor frozen": [_plant("fault_wheel_sensor", 1)],
    "wheel sensor dead": [_plant("fault_wheel_sensor", 2)],
    "brake fade": [_plant("fault_brake_efficiency", (0.0, 0.5))],
    "engine derate": [_plant("fault_engine_torque", (0.0, 0.5))],
    # commands, as the plant gets them
    "brake command stuck": [_signal("vehicle.brake", "stuck")],
    "brake command zero": [_signal("vehicle.brake", "zero")],
    "brake command scaled": [_signal("vehicle.brake", "scale", (0.0, 0.5))],
    "brake command delayed": [_signal("vehicle.brake", "delay", (0.02, 0.2))],
    "brake command dropped": [_signal("vehicle.brake", "drop", (0.1, 0.9))],
    "throttle command stuck": [_signal("vehicle.throttle", "stuck")],
    "throttle command zero": [_signal("vehicle.throttle", "zero")],
    "throttle command offset": [_signal("vehicle.throttle", "offset", (0.02, 0.3))],
    "throttle command glitch": [_signal("vehicle.throttle", "glitch", (0.01, 0.1), amplitude=0.5)],
    "gear command stuck": [_signal("vehicle.gear", "stuck")],
    "gear command inverted": [_signal("vehicle.gear", "scale", -1.0)],
    "lying gear switch": [_signal("vehicle.gear", "scale", -1.0), _signal("controller.gear_engaged", "scale", -1.0)],
    "parking brake request zero": [_signal("vehicle.parking_brake", "zero")],
    "parking brake request stuck": [_signal("vehicle.parking_brake", "stuck")],
    # sensors, as the ECU gets them
    "pulse count stuck": [_signal("controller.wheel_pulse_count", "stuck")],
    "pulse count doubled": [_signal("controller.wheel_pulse_count", "scale", 2.0)],
    "pulse count halved": [_signal("controller.wheel_pulse_count", "scale", 0.5)],
    "pulse count glitch": [_signal("controller.wheel_pulse_count", "glitch", (0.005, 0.05), amplitude=7.0)],
    "pulse count near the int32 limit": [_signal("controller.wheel_pulse_count", "offset", (INT32_MAX - 400.0,
                                                                                            INT32_MAX - 10.0))],
    "wheel speed stuck": [_signal("controller.wheel_speed_measured", "stuck")],
    "wheel speed zero": [_signal("controller.wheel_speed_measured", "zero")],
    "wheel speed scaled": [_signal("controller.wheel_speed_measured", "scale", (0.3, 3.0))],
    "accelerometer stuck": [_signal("controller.acceleration_measured", "stuck")],
    "accelerometer offset": [_signal("controller.acceleration_measured", "offset", (-1.0, 1.0))],
    "accelerometer scaled": [_signal("controller.acceleration_measured", "scale", (0.0, 2.0))],
    "gear report stuck": [_signal("controller.gear_engaged", "stuck")],
    "brake feedback zero": [_signal("controller.brake_applied", "zero")],
    "brake feedback stuck": [_signal("controller.brake_applied", "stuck")],
    "brake locked flag stuck": [_signal("controller.brake_locked", "stuck")],
    "parking brake flag stuck": [_signal("controller.parking_brake_engaged", "stuck")],
    "sensors delayed 100 ms": [_signal(f"controller.{n}", "delay", 0.1) for n in SENSORS],
    "sensors frozen for 100 ms": [_signal(f"controller.{n}", "stuck", duration=0.1) for n in SENSORS],
    "sensor frames dropped": [_signal(f"controller.{n}", "drop", (0.05, 0.5)) for n in SENSORS],
}
PLANT_FAULTS = ("wheel sensor frozen", "wheel sensor dead", "brake fade", "engine derate")
# faults that strike at a fixed time, not a drawn one: a counter near INT32_MAX from the start
# (it wraps within the manoeuvre; an offset struck later is a jump, fault 4 at once)
FIXED_TIME = {"pulse count near the int32 limit": 0.0}
# the faults that take the service brake's commands away entirely: downhill, their stop is
# measured against the bound (a partial loss, a command scaled down or a fade, still brakes: it
# is held to the other limits)
BRAKE_LOSS = {"brake command stuck", "brake command zero"}
OUTCOMES = ("completed", "safe stop with fault", "unsafe", "failed")


def load(name_or_path):
    """The campaign file's {name, manoeuvres, runs, seed, faults, slopes}, every key checked."""
    from .. import sil

    path, data = find_toml(name_or_path, CAMPAIGN_DIR, "campaign file")
    check_keys(path, data, ("description", "manoeuvres", "runs", "seed", "faults", "slopes"),
               required=("manoeuvres", "runs"))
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
    faults = data.get("faults", list(PLANT_FAULTS))
    if not isinstance(faults, list) or not faults or not all(isinstance(f, str) for f in faults):
        raise FileError(path, "faults", f"must be a non-empty list of fault names, got {faults!r}")
    for i, f in enumerate(faults):
        if f not in FAULTS:
            from vehicle4wd_build.files import nearest
            raise FileError(path, f"faults[{i}]", f"unknown fault {f!r}{nearest(f, FAULTS)} (known: {', '.join(FAULTS)})")
    if len(set(faults)) != len(faults):
        raise FileError(path, "faults", "names a fault twice")
    slopes = data.get("slopes")
    if slopes is not None:
        if not isinstance(slopes, list) or not slopes:
            raise FileError(path, "slopes", f"must be a non-empty list of slopes [deg], got {slopes!r}")
        slopes = [number(path, f"slopes[{i}]", x, minimum=-45.0, maximum=45.0) for i, x in enumerate(slopes)]
    return {"name": Path(path).stem, "manoeuvres": manoeuvres, "runs": runs, "seed": seed, "faults": faults,
            "slopes": slopes}


def _draw_value(rng, value):
    return rng.uniform(*value) if isinstance(value, tuple) else value


def draw(spec, horizons):
    """The campaign's runs: [{manoeuvre, slope, fault, time, injections}], `horizons` the healthy
    time to complete of each manoeuvre (by name); injections are plant inputs [input, value]
    and signal faults [signal, kind, value, duration, amplitude, seed]."""
    rng = random.Random(spec["seed"])
    points = []
    for m in spec["manoeuvres"]:
        for fault in spec["faults"]:
            for i in range(spec["runs"]):
                slope = spec["slopes"][i % len(spec["slopes"])] if spec["slopes"] else None
                when = round(rng.uniform(0.0, horizons[m.name]), 2)
                when = FIXED_TIME.get(fault, when)
                injections = []
                for inj in FAULTS[fault]:
                    if inj[0] == "plant":
                        injections.append(["plant", inj[1], _draw_value(rng, inj[2])])
                    else:
                        _, signal, kind, value, duration, amplitude = inj
                        injections.append(["signal", signal, kind, _draw_value(rng, value), duration, amplitude,
                                           rng.randrange(2 ** 31)])
                points.append({"manoeuvre": m.name, "slope": slope, "fault": fault, "time": when,
                               "injections": injections})
    return points


def _injected(point):
    """(events, faults) of FmpyMaster.run for a drawn point."""
    from .. import sil

    events, faults = [], []
    for inj in point["injections"]:
        if inj[0] == "plant":
            value = int(inj[2]) if inj[1] == "fault_wheel_sensor" else float(inj[2])
            events.append((point["time"], sil.PLANT, inj[1], value))
        else:
            _, signal, kind, value, duration, amplitude, seed = inj
            faults.append(sil.SignalFault(signal, kind, point["time"], float(value), float(duration),
                                          float(amplitude), int(seed)))
    return events, faults


_MANOEUVRES = {}   # name -> Manoeuvre, per worker


def _held_at_end(result):
    import numpy as np

    v = float(result["vehicle_speed"][-1])
    held = bool(result["parking_brake_engaged"][-1] > 0.5) or bool(result["brake_locked"][-1] > 0.5)
    return abs(v) < 0.02 and held and not np.isnan(v)


def _brake_loss_bound(point, result, slope, master, values, events, faults):
    """(distance from the moment the lost service brake can be known to the stop, its physical
    bound: the same span with the ideal reaction, sil/bounds.py) of a run whose service brake
    was lost on a leg along which gravity pulls the car and that stopped past the leg's target;
    None when that is not the case."""
    import numpy as np

    from ..sil import LEG_TOLERANCE_M, bounds

    if point["fault"] not in BRAKE_LOSS:
        return None
    t, x, v = result["time"], result["position"], result["vehicle_speed"]
    after = np.nonzero((t >= point["time"] - 1e-9) & (result["brake"] > 0.12))[0]
    if not len(after):
        return None
    k = int(after[0])
    gear = float(result["gear"][k])                      # the leg being driven at k
    s = math.copysign(1.0, gear) if gear else math.copysign(1.0, float(result["position_target"][k]))
    target = x[0] + float(result["position_target"][k])  # the ECU's frame starts at the first position
    if -s * slope <= 0.0 or s * (x[-1] - target) <= LEG_TOLERANCE_M:
        return None                                      # not downhill, or not past the target
    moved = float(np.max(s * (x[k:] - x[k])))
    start = float(t[k]) + bounds.LATENCY_STEPS * result.step_size
    ideal = master.run(record_timing=False, events=events, values=values,
                       faults=list(faults) + bounds.ideal_reaction(start - 1e-9), settle=SETTLE_TIME)
    bound = float(np.max(s * (ideal["position"][k:] - ideal["position"][k])))
    return moved, bound


def run_point(index, point, _base, ssp_bytes):
    """Row of one injected run: its draw, outcome, time to detect, final error (or its error)."""
    from .. import sil
    from .runner import _WORKER_SYSTEMS, _worker_system

    row = {"index": index, **{k: v for k, v in point.items() if k != "injections"},
           "injected": "; ".join(" ".join(str(a) for a in inj[1:4]) for inj in point["injections"])}
    key = None
    try:
        manoeuvre = _MANOEUVRES.setdefault(point["manoeuvre"], sil.load_manoeuvre(point["manoeuvre"]))
        key, (ssd, master) = _worker_system(ssp_bytes, manoeuvre)
        events, faults = _injected(point)
        values = {sil.PLANT: {"slope": point["slope"]}} if point["slope"] is not None else None
        result = master.run(record_timing=False, events=events, faults=faults, values=values, settle=SETTLE_TIME)
        legs, cruise = sil.legs_of(ssd)
        m = sil.metrics(result, legs, cruise)
        slope = point["slope"] if point["slope"] is not None else manoeuvre.values.get(sil.PLANT, {}).get("slope", 0.0)
        bound = _brake_loss_bound(point, result, float(slope), master, values, events, faults)
    except Exception as e:
        if key is not None:
            _WORKER_SYSTEMS.pop(key)[1].close()
        return {**row, "outcome": "failed", "error": f"{type(e).__name__}: {e}"}
    t, fault = result["time"], result["fault"]
    raised = [i for i in range(len(t)) if fault[i]]
    x = result["position"]
    held = _held_at_end(result)
    # completed: done with no fault, every leg at its target (the roll-back and speed targets of
    # the metrics are not safety limits: those follow)
    on_target = all(abs(r["final_error_m"]) <= sil.LEG_TOLERANCE_M for r in m["legs"])
    done = bool(result["done"][-1] > 0.5)
    outcome, why = (sil.COMPLETED if done and m["fault"] == 0 and on_target else
                    sil.SAFE_STOP if m["fault"] else sil.UNSAFE), ""
    if m["max_against_m"] > sil.AGAINST_LIMIT_M:
        outcome, why = sil.UNSAFE, "against the leg"
    elif m["peak_speed_kmh"] > SPEED_LIMIT_KMH:
        outcome, why = sil.UNSAFE, "over the speed limit"
    elif not held:
        outcome, why = sil.UNSAFE, "not held at the end"
    elif bound is not None and bound[0] > BOUND_MARGIN * bound[1]:
        outcome, why = sil.UNSAFE, "beyond the brake-loss bound"
    elif outcome == sil.UNSAFE:
        why = "done with a target missed" if done else "never done, no fault"
    return {**row, "outcome": outcome, "why_unsafe": why, "fault_code": m["fault"],
            "time_to_detect_s": float(t[raised[0]] - point["time"]) if raised else math.nan,
            "final_error_m": float(x[-1] - (x[0] + sum(legs))), "max_against_m": m["max_against_m"],
            "peak_speed_kmh": m["peak_speed_kmh"], "end_speed_m_s": m["end_speed_m_s"], "held": held,
            "brake_loss_distance_m": bound[0] if bound else math.nan,
            "brake_loss_bound_m": bound[1] if bound else math.nan, "error": ""}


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
    """Per fault (in FAULTS order, those the rows have): counts of each outcome, the ECU's fault
    codes, time to detect (median, max), final error, largest travel against a leg, peak speed,
    the brake-loss runs' distance against their bound."""
    out = []
    for fault in [f for f in FAULTS if any(r["fault"] == f for r in rows)]:
        sel = [r for r in rows if r["fault"] == fault]
        ok = [r for r in sel if r["outcome"] != "failed"]
        detect = sorted(r["time_to_detect_s"] for r in sel if math.isfinite(r.get("time_to_detect_s", math.nan)))
        errors = [abs(r["final_error_m"]) for r in sel if r["outcome"] == "completed"]
        codes = {}
        for r in ok:
            if r["fault_code"]:
                codes[r["fault_code"]] = codes.get(r["fault_code"], 0) + 1
        ratios = [r["brake_loss_distance_m"] / r["brake_loss_bound_m"] for r in ok
                  if math.isfinite(r.get("brake_loss_bound_m", math.nan)) and r["brake_loss_bound_m"] > 0.0]
        out.append({"fault": fault, "runs": len(sel), **{o: sum(r["outcome"] == o for r in sel) for o in OUTCOMES},
                    "codes": ", ".join(f"{c}: {n}" for c, n in sorted(codes.items(), key=lambda kv: -kv[1])),
                    "detected": len(detect),
                    "detect_median_s": detect[len(detect) // 2] if detect else math.nan,
                    "detect_max_s": detect[-1] if detect else math.nan,
                    "completed_max_error_m": max(errors) if errors else math.nan,
                    "max_against_m": max((r["max_against_m"] for r in ok), default=math.nan),
                    "peak_speed_kmh": max((r["peak_speed_kmh"] for r in ok), default=math.nan),
                    "bound_ratio_max": max(ratios) if ratios else math.nan, "bound_runs": len(ratios)})
    return out


def summary_text(table):
    lines = [f"{'fault':<34}{'runs':>5}{'completed':>10}{'safe stop':>10}{'unsafe':>7}{'failed':>7}"
             f"{'detect median':>14}{'max':>7}{'error (completed)':>18}{'against':>9}{'peak':>7}"
             f"{'stop/bound':>11}  ECU fault codes",
             f"{'':<34}{'':>5}{'':>10}{'':>10}{'':>7}{'':>7}{'[s]':>14}{'[s]':>7}{'max [cm]':>18}{'[cm]':>9}"
             f"{'[km/h]':>7}{'max':>11}"]
    for r in table:
        lines.append(f"{r['fault']:<34}{r['runs']:>5}{r['completed']:>10}{r['safe stop with fault']:>10}"
                     f"{r['unsafe']:>7}{r['failed']:>7}{r['detect_median_s']:>14.2f}"
                     f"{r['detect_max_s']:>7.2f}{100 * r['completed_max_error_m']:>18.2f}"
                     f"{100 * r['max_against_m']:>9.1f}{r['peak_speed_kmh']:>7.1f}{r['bound_ratio_max']:>11.2f}"
                     f"  {r['codes']}")
    total = {o: sum(r[o] for r in table) for o in OUTCOMES}
    lines.append(f"{'all':<34}{sum(r['runs'] for r in table):>5}{total['completed']:>10}"
                 f"{total['safe stop with fault']:>10}{total['unsafe']:>7}{total['failed']:>7}")
    return "\n".join(lines)


def summary_markdown(table):
    """The summary as the Markdown table of docs/sil.md."""
    lines = ["| fault | runs | completed | safe stop (ECU fault codes: runs) | unsafe | failed | time to detect, "
             "median / max [s] | largest travel against a leg [cm] | peak speed [km/h] | brake-loss stop / bound, max |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in table:
        detect = "–" if not r["detected"] else f"{r['detect_median_s']:.2f} / {r['detect_max_s']:.2f}"
        bound = f"{r['bound_ratio_max']:.2f} ({r['bound_runs']} runs)" if r["bound_runs"] else "–"
        codes = f" ({r['codes']})" if r["codes"] else ""
        lines.append(f"| {r['fault']} | {r['runs']} | {r['completed']} | {r['safe stop with fault']}{codes} | "
                     f"{r['unsafe']} | {r['failed']} | {detect} | {100 * r['max_against_m']:.1f} | "
                     f"{r['peak_speed_kmh']:.1f} | {bound} |")
    total = {o: sum(r[o] for r in table) for o in OUTCOMES}
    lines.append(f"| **all** | {sum(r['runs'] for r in table)} | {total['completed']} | "
                 f"{total['safe stop with fault']} | **{total['unsafe']}** | {total['failed']} | | | | |")
    return "\n".join(lines)


def write_figure(rows, out_dir, name):
    """Outcome per fault (stacked horizontal bars) and the time to detect per fault (a dot per
    run, log scale), the faults down the side, the legends outside the data."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..run.figures import finish, legend_outside
    from .maps import OUTCOME_COLOURS

    faults = [f for f in FAULTS if any(r["fault"] == f for r in rows)]
    y = list(range(len(faults)))[::-1]
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(14, 0.32 * len(faults) + 2.6), sharey=True,
                                 constrained_layout=True, gridspec_kw={"width_ratios": [1, 1.3]})
    left = [0] * len(faults)
    for outcome in OUTCOMES:
        counts = [sum(r["fault"] == f and r["outcome"] == outcome for r in rows) for f in faults]
        if any(counts):
            ax.barh(y, counts, left=left, color=OUTCOME_COLOURS[outcome], label=f"{outcome} ({sum(counts)})")
            left = [a + c for a, c in zip(left, counts)]
    ax.set_yticks(y, faults, fontsize=8)
    ax.set_ylabel("fault injected")
    ax.set_xlabel("runs")
    ax.set_title(f"outcome per fault ({len(rows)} runs)")
    legend_outside(ax, where="below", ncol=2)
    rng = random.Random(0)
    floor = 0.01
    for yi, f in zip(y, faults):
        sel = [r for r in rows if r["fault"] == f and math.isfinite(r.get("time_to_detect_s", math.nan))]
        bx.scatter([max(r["time_to_detect_s"], floor) for r in sel], [yi + rng.uniform(-0.25, 0.25) for _ in sel],
                   s=9, c=[OUTCOME_COLOURS[r["outcome"]] for r in sel])
    bx.set_xscale("log")
    bx.set_xlim(floor * 0.8, max([r["time_to_detect_s"] for r in rows
                                  if math.isfinite(r.get("time_to_detect_s", math.nan))] + [1.0]) * 1.5)
    bx.set_xlabel(f"time from the injection to the ECU's fault [s] (log; below {floor:g} s drawn at {floor:g})")
    bx.set_title("time to detect (runs in which the ECU raised a fault; colour: outcome)")
    bx.grid(True, which="major", axis="x", alpha=0.3)
    return finish(fig, Path(out_dir) / f"{name}_campaign.png",
                  f"{name}: faults injected at random times into each manoeuvre", dpi=100)


def run(spec, workers=2, scheduler=None, out="out", ssp_file=None, serial=False, limit=None):
    """Run a campaign file: table (CSV), summary (text, Markdown), figure; returns the rows. The
    runs are computed in a seeded shuffled order and each row is appended to
    NAME_campaign_rows.jsonl as it arrives, so an interrupted campaign leaves a uniform sample of
    its runs (`report` summarises it). `limit`: only the first that many runs of that order (a
    quick check on a uniform sample)."""
    import json

    from .. import sil
    from .runner import run_dask
    from .sweep import _failed_sil

    spec = load(spec)
    name = spec["name"]
    ssp_file = sil.ensure_ssp(ssp_file or sil.DEFAULT_NATIVE_SSP)
    points = draw(spec, horizons(spec["manoeuvres"], ssp_file))
    order = list(range(len(points)))
    random.Random(spec["seed"]).shuffle(order)
    order = order[:limit]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    partial = out / f"{name}_campaign_rows.jsonl"
    started = time.perf_counter()
    with partial.open("w") as log:
        def keep(row):
            log.write(json.dumps(row) + "\n")
            log.flush()
        if serial:
            data = Path(ssp_file).read_bytes()
            rows = []
            for i in order:
                rows.append(run_point(i, points[i], None, data))
                keep(rows[-1])
        else:
            rows = run_dask(_Campaign([points[i] for i in order]), ssp_file, _indexed(order), _failed_sil,
                            workers=workers, scheduler=scheduler, on_row=keep)
    rows = sorted(rows, key=lambda r: r["index"])
    wall = time.perf_counter() - started
    where = "serially" if serial else scheduler or f"on a LocalCluster of {workers} worker processes"
    return report(rows, name, out, f"{len(rows)} runs in {wall:.1f} s {where}: {len(rows) / wall:.1f} runs/s")


class _indexed:
    """run_point with the shuffled position mapped back to the draw's index (picklable)."""

    def __init__(self, order):
        self.order = order

    def __call__(self, position, point, base, data):
        return run_point(self.order[position], point, base, data)


def report(rows, name, out, timing=""):
    """Write the table (CSV), summary (text, Markdown) and figure of campaign rows; returns them.
    `rows` may be those of NAME_campaign_rows.jsonl of an interrupted campaign."""
    from .runner import write_table

    out = Path(out)
    table = summary(rows)
    text = summary_text(table) + (f"\n{timing}" if timing else "")
    paths = [write_table(rows, out / f"{name}_campaign.csv"), write_figure(rows, out, name)]
    (out / f"{name}_campaign.txt").write_text(text + "\n")
    (out / f"{name}_campaign.md").write_text(summary_markdown(table) + "\n")
    print(text)
    for p in paths + [out / f"{name}_campaign.txt", out / f"{name}_campaign.md"]:
        print(f"wrote {p}")
    return rows
