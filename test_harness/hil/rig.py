"""`vehicle4wd-rt` (and `vehicle4wd rt`): the C rig runner, from Python only to find and start it.

    vehicle4wd-rt [--fmu FMU_OR_DIR] [runner options ...]        the runner alone (exec'd)
    vehicle4wd-rt --manoeuvre NAME [--ecu reference|none] [--out DIR] [runner options ...]

The runner (fmu_src/rig/, built by vehicle4wd_build/rig.py into the artefact folder on first use
and whenever its sources or the CAN mapping change) is a C program: once started nothing of
Python is in its loop. Its FMU is the native plant (Vehicle4WD_native.fmu, built when missing),
unzipped once next to it; `--fmu` names another (.fmu or a folder).

With --manoeuvre the shipped manoeuvre runs against it: its plant values (--set), its duration,
the end 1 s after the ECU reported done, and (--ecu reference, the default) the reference ECU of
test_harness/hil/ecu.py in this process on the loopback transport (UDP on 127.0.0.1, python-can
interface v4udp), unless --can names a SocketCAN interface. Written to --out (default out/): NAME_rt.csv
(the plant's trajectory and the requests applied, each cycle), NAME_rt_bus.log (candump -l),
NAME_rt_report.json (the runner's report), NAME_rt_timing.csv (every cycle's timestamps),
NAME_rt_summary.json (report, the manoeuvre's metrics, the ECU's report), NAME_rt.txt (the
text report), NAME_rt.md (its figures as Markdown, for docs/hil.md) and NAME_rt_timing.png.
"""
import json
import os
import shutil
import socket
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np

RECORD_AFTER_DONE = 1.0       # s: the run ends this long after the ECU reported done


class RigError(RuntimeError):
    """The runner could not be built or started, or a manoeuvre run failed to start."""


def runner():
    """Path of the built runner (vehicle4wd_build.rig.ensure_rt)."""
    from vehicle4wd_build import rig
    try:
        return rig.ensure_rt()
    except rig.RigBuildError as e:
        raise RigError(str(e)) from None


def unzipped(fmu=None):
    """The folder of the plant FMU unzipped (the runner loads the folder): `fmu` as it is when a
    folder, else unzipped next to the runner (refreshed when the .fmu is newer)."""
    from vehicle4wd_build import fmus, rig

    if fmu is not None and Path(fmu).is_dir():
        return Path(fmu)
    path = Path(fmu) if fmu is not None else fmus.NATIVE_DEST
    if fmu is None and (not path.exists() or path.stat().st_mtime < _newest_native_source()):
        fmus.build_native(path)
    if not path.is_file():
        raise RigError(f"FMU {path} not found")
    dest = rig.RIG_BUILD / path.stem
    stamp = dest / ".unzipped"
    if not stamp.exists() or stamp.stat().st_mtime < path.stat().st_mtime:
        shutil.rmtree(dest, ignore_errors=True)
        with zipfile.ZipFile(path) as z:
            z.extractall(dest)
        stamp.touch()
    return dest


def _newest_native_source():
    from vehicle4wd_build import fmus
    return max(p.stat().st_mtime for p in fmus.native_sources().values())


def free_ports(n):
    """n UDP ports of 127.0.0.1 free now."""
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(n)]
    try:
        for s in socks:
            s.bind(("127.0.0.1", 0))
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def _recorded():
    from vehicle4wd_build import can_mapping as mapping
    from .bridge import RECORDED
    sent = [s.name for f in mapping.PLANT_FRAMES for s in f.signals]
    return list(RECORDED) + [n for n in sent if n not in RECORDED]


def read_csv(path):
    """{column: array} of the runner's --csv file."""
    with open(path) as f:
        names = f.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {n: data[:, j] for j, n in enumerate(names)}


def run_manoeuvre(name, out="out", ecu="reference", can=None, fmu=None, extra=(), ecu_stop_at=None,
                  duration=None, quiet=False, on_start=None, monitor_ports=()):
    """One run of the runner against the manoeuvre `name` (see the module's docstring); returns
    the summary (dict; "result" the trajectory as sil.Result). On the loopback, both sides also
    send to `monitor_ports` (listeners); `on_start(plant_port, ecu_port)` is called once the
    runner is started (the tests inject frames with it)."""
    from .. import sil
    from . import ecu as hil_ecu
    from .bridge import open_bus
    from .ecu import _controller_values, _legs, ecu_calibration
    from .udp_bus import INTERFACE, parse_channel

    manoeuvre = sil.load_manoeuvre(name)
    vehicle = dict(manoeuvre.values.get(sil.PLANT, {}))
    controller = _controller_values(manoeuvre)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    stem = f"{manoeuvre.name}_rt"
    files = {k: out / f"{stem}{suffix}" for k, suffix in (("csv", ".csv"), ("log", "_bus.log"),
                                                            ("report", "_report.json"), ("timing", "_timing.csv"))}
    plant_port = ecu_port = None
    if can is None:
        plant_port, ecu_port = free_ports(2)
        monitors = "".join(f",{p}" for p in monitor_ports)
        can = f"udp:{plant_port}:{ecu_port}{monitors}"
        ecu_bus = lambda: open_bus(INTERFACE, f"{ecu_port}:{plant_port}{monitors}")   # noqa: E731
    elif can.startswith("udp:"):           # the ECU on the first peer port, sending to the runner's
        local, peers = parse_channel(can[4:])
        ecu_bus = lambda: open_bus(INTERFACE, f"{peers[0]}:{local}")        # noqa: E731
    else:
        ecu_bus = lambda: open_bus("socketcan", can.split(":", 1)[-1])     # noqa: E731
    args = [str(runner()), "--fmu", str(unzipped(fmu)), "--can", can,
            "--duration", str(manoeuvre.stop_time if duration is None else duration),
            "--stop-after-done", str(RECORD_AFTER_DONE), "--record", ",".join(_recorded()),
            *[x for k, p in files.items() for x in (f"--{k}", str(p))],
            *(x for k, v in vehicle.items() for x in ("--set", f"{k}={v}")), *extra]
    emulated = None
    if ecu == "reference":
        emulated = hil_ecu.ReferenceEcu(ecu_bus, controller, ecu_calibration(vehicle), manoeuvre.step_size,
                                        stop_at=ecu_stop_at, offset=0.0)
    elif ecu is not None:
        raise RigError(f"unknown ECU {ecu!r} (reference, or none for a real ECU on the bus)")
    try:
        proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        if emulated is not None:
            emulated.start_time = time.perf_counter() + 0.05    # the runner's t = 0 (its --lead-ms)
            emulated.start()
        if on_start is not None:
            on_start(plant_port, ecu_port)
        stdout, stderr = proc.communicate()
    finally:
        if emulated is not None:
            emulated.quit()
            emulated.join(timeout=2.0)
            emulated.close()
    if proc.returncode == 2 or not files["report"].exists():
        raise RigError(f"vehicle4wd-rt failed (exit status {proc.returncode}): {stderr.strip()}")
    report = json.loads(files["report"].read_text())
    columns = read_csv(files["csv"])
    result = sil.Result("vehicle4wd-rt", columns, report["timing"]["period_us"] * 1e-6, real_time=True)
    summary = {"manoeuvre": manoeuvre.name, "returncode": proc.returncode, "report": report, "stderr": stderr,
               "ecu": emulated.report() if emulated is not None else None}
    text = stdout
    if len(columns["time"]):             # the manoeuvre's metrics, whichever ECU drove it
        m = sil.metrics(result, _legs(controller), float(controller["cruise_speed"]))
        summary["metrics"] = m
        text = sil.summary_text(manoeuvre.name, "vehicle4wd-rt", m, result) + "\n\n" + stdout
    # with the emulated ECU the run succeeds when the manoeuvre met its targets; with an ECU of its
    # own on the bus (--ecu none) when the runner ran (as the bridge's --ecu none)
    summary["success"] = bool(proc.returncode == 0 and (ecu is None or summary.get("metrics", {}).get("success")))
    (out / f"{stem}.txt").write_text(text)
    (out / f"{stem}.md").write_text(markdown_report(summary))
    summary["files"] = files
    write_timing_figure(summary, out / f"{stem}_timing.png")
    (out / f"{stem}_summary.json").write_text(json.dumps({k: v for k, v in summary.items() if k != "files"}, indent=1,
                                                         default=float))
    if not quiet:
        print(text)
        for p in [*files.values(), out / f"{stem}.txt", out / f"{stem}.md", out / f"{stem}_timing.png",
                  out / f"{stem}_summary.json"]:
            print(f"wrote {p}")
    summary["result"] = result
    summary["ecu_trace"] = emulated.trace if emulated is not None else None
    return summary


def write_timing_figure(summary, path):
    """NAME_rt_timing.png: histograms of the wake-up latency and the cycle's work (the deadline
    marked), and the wake-up latency over the run."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cycles = np.loadtxt(summary["files"]["timing"], delimiter=",", skiprows=1, ndmin=2)
    deadline, wake, _, _, end = cycles.T
    period = summary["report"]["timing"]["period_us"]
    latency, work = (wake - deadline) / 1e3, (end - wake) / 1e3
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4))
    r = summary["report"]
    fig.suptitle(f"{summary['manoeuvre']}: vehicle4wd-rt, {r['privileges']['scheduling'].split(' (')[0]}")
    top = 3 * period
    bins = np.linspace(0.0, top, 61)
    for label, us in (("wake-up latency", latency), ("cycle work", work)):
        left.hist(np.clip(us, 0.0, top), bins=bins, histtype="step", lw=1.4,
                  label=f"{label}: median {np.median(us):.1f} us, max {np.max(us):.0f} us")
    left.axvline(period, color="r", ls="--", lw=1, label=f"period ({period:g} us)")
    left.set_yscale("log")
    left.set_xlabel("per cycle [us] (last bin: all above)")
    left.legend(fontsize=8)
    right.plot(deadline / 1e9, latency, lw=0.6)
    right.set_yscale("symlog", linthresh=10.0)
    right.set_xlabel("time [s]")
    right.set_ylabel("wake-up latency [us]")
    right.set_title(f"deadline misses: {r['timing']['deadline_misses']} of {r['timing']['cycles']}")
    for a in (left, right):
        a.grid(True, alpha=0.4)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def markdown_report(summary):
    """The run's figures as Markdown (NAME_rt.md; docs/hil.md quotes it)."""
    r = summary["report"]
    t, p = r["timing"], r["timing"]["period_stats_us"]

    def row(label, st, digits=1):
        return f"| {label} | {st['median']:.{digits}f} | {st['p99']:.{digits}f} | {st['max']:.{digits}f} |"

    lines = [f"`{summary['manoeuvre']}`, {t['cycles']} cycles of {t['period_us']:g} µs, {r['fmu']} FMI "
             f"{r['fmi_version']}.0 {r['solver']} step; {r['privileges']['scheduling']}, "
             f"{r['privileges']['affinity']}, memory {r['privileges']['memory']}", "",
             "| per cycle [µs] | median | p99 | max |", "|---|---|---|---|",
             row("wake-up latency (wake-up less deadline)", t["wake_latency_us"]),
             row("FMU step (`doStep`)", t["step_us"]),
             row("cycle work (receive, check, set, step, get, send)", t["compute_us"]), "",
             f"Period: mean {p['mean']:.3f} µs, standard deviation {p['std']:.1f} µs, min {p['min']:.1f}, "
             f"max {p['max']:.1f}. Deadline misses (work ended after the next deadline): "
             f"{t['deadline_misses']} of {t['cycles']}, {t['misses_late_wake']} of them a late wake-up, "
             f"{t['misses_long_compute']} a long cycle."]
    m = summary.get("metrics")
    if m:
        legs = ", ".join(f"{100 * leg['final_error_m']:+.2f}" for leg in m["legs"])
        lines.append(f"Manoeuvre: leg errors {legs} cm, largest roll-back "
                     f"{100 * max(leg['rollback_m'] for leg in m['legs']):.2f} cm, done at "
                     f"{m['time_to_complete_s']:.2f} s, targets {'met' if m['success'] else 'NOT met'}.")
    return "\n".join(lines) + "\n"


def main(argv=None):
    """The console command vehicle4wd-rt (see the module's docstring)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    own, rest, i = {}, [], 0
    while i < len(argv):
        a = argv[i]
        key = a.split("=", 1)[0]
        if key in ("--manoeuvre", "--ecu", "--out", "--fmu"):
            if "=" in a:
                own[key] = a.split("=", 1)[1]
            elif i + 1 < len(argv):
                own[key] = argv[i + 1]
                i += 1
            else:
                print(f"vehicle4wd-rt: {a} needs a value", file=sys.stderr)
                return 2
        else:
            rest.append(a)
        i += 1
    try:
        if "--manoeuvre" not in own:
            exe = str(runner())
            if "--help" in rest or "-h" in rest:
                print(__doc__, flush=True)
                os.execv(exe, [exe, "--help"])
            fmu = str(unzipped(own.get("--fmu")))
            sys.stdout.flush()
            os.execv(exe, [exe, "--fmu", fmu, *rest])
        can = None
        if "--can" in rest:
            j = rest.index("--can")
            can = rest[j + 1] if j + 1 < len(rest) else None
            del rest[j:j + 2]
        ecu = own.get("--ecu", "reference")
        summary = run_manoeuvre(own["--manoeuvre"], out=own.get("--out", "out"), ecu=None if ecu == "none" else ecu,
                                can=can, fmu=own.get("--fmu"), extra=rest)
    except (RigError, OSError, ValueError) as e:
        print(f"vehicle4wd-rt: {e}", file=sys.stderr)
        return 2
    return 0 if summary["success"] else 1


if __name__ == "__main__":
    sys.exit(main())
