"""Command line of the harness: `vehicle4wd run calibration1 [--out DIR]`, the same as
`python -m test_harness run calibration1`. Every command exits with status 2 and a one-line
message (no traceback) on a bad file, a missing FMU or a refused run."""
import argparse
import sys
import time
from pathlib import Path

import numpy as np

from . import loader_cli
from .run import ecu_figures, figures, planar_figures, results, scenario, simulation, top_view
from .hil import HilError
from .sil import SilError

COMPARED = (("vehicle_speed_kmh", "vehicle speed", "km/h"), ("engine_speed", "engine speed", "rpm"))
DEFAULT_CHANNELS = {"virtual": "vehicle4wd", "socketcan": "vcan0"}   # a bus command's channel per interface


class Parser(argparse.ArgumentParser):
    """argparse with a one-line error (`vehicle4wd run: error: argument --x: ...`) and exit status 2,
    as the strict files: no usage block, no traceback."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def number(low=None, high=None, *, above=None, integer=False, unit=""):
    """An argparse type: a finite number (an integer with `integer`) >= low (or > above) and <= high;
    the error names the range (argparse adds the option's name)."""
    import math

    kind = "an integer" if integer else "a number"
    parts = ([f"> {above:g}"] if above is not None else []) + ([f">= {low:g}"] if low is not None else []) \
        + ([f"<= {high:g}"] if high is not None else [])
    want = f"{kind}{' ' + ' and '.join(parts) if parts else ''}{' ' + unit if unit and parts else ''}"

    def convert(text):
        try:
            value = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {kind}") from None
        if not math.isfinite(value) or (above is not None and not value > above) \
                or (low is not None and value < low) or (high is not None and value > high):
            raise argparse.ArgumentTypeError(f"{text} is not {want}")
        return value

    convert.__name__ = kind
    return convert


def steps(text):
    """--rt-steps: comma-separated communication steps [s], each > 0 and <= 1."""
    check = number(high=1.0, above=0.0, unit="s")
    values = [check(x) for x in text.split(",") if x.strip()]
    if not values:
        raise argparse.ArgumentTypeError("no step given")
    return values


POSITIVE_SECONDS = number(above=0.0, unit="s")
AT_LEAST_ONE = number(low=1, integer=True)


def comparison_table(sc, result):
    """Our values at the end of the run next to the paper's."""
    end = result[-1]
    lines = [f"{sc.name} at t = {end['time']:g} s", f"{'quantity':<16}{'ours':>12}{'paper':>10}  unit",
             "-" * 44]
    for key, label, unit in COMPARED:
        paper = sc.paper.get(key)
        paper_text = f"{paper:>10g}" if paper is not None else f"{'-':>10}"
        lines.append(f"{label:<16}{end[key]:>12.2f}{paper_text}  {unit}")
    return "\n".join(lines)


def parking_summary(sc, result):
    """What a parking run did: drift, speeds, engine, brake (docs/model.md, "Parking")."""
    end, x = result[-1], result["position"]
    locked = result["brake_locked"]
    lines = [f"{sc.name}: {sc.description}",
             f"position: final {end['position']:+.4f} m, range [{x.min():+.4f}, {x.max():+.4f}] m",
             f"vehicle speed: final {end['vehicle_speed_kmh']:+.3f} km/h, "
             f"range [{result['vehicle_speed_kmh'].min():+.2f}, {result['vehicle_speed_kmh'].max():+.2f}] km/h",
             f"engine speed: final {end['engine_speed']:.1f} rpm"
             + (", stalled" if end["engine_stalled"] else ""),
             f"brake: torque at the end {end['brake_torque']:+.1f} N.m, locked {100 * locked.mean():.0f} % "
             f"of the time" + (", locked at the end" if end["brake_locked"] else "")]
    return "\n".join(lines)


def planar_summary(result):
    """Where a run that steers went: pose at the end, path, heading, pitch, lateral acceleration."""
    end = result[-1]
    x, y = result["x_position"], result["y_position"]
    path = float(np.sum(np.hypot(np.diff(x), np.diff(y))))
    limit = result["kinematic_limit"]
    return "\n".join([
        f"pose at the end: X {end['x_position']:+.3f} m, Y {end['y_position']:+.3f} m, yaw {end['yaw']:+.2f} deg "
        f"(path of the rear-axle centre {path:.2f} m)",
        f"steering angle delivered: range [{result['steering_angle_measured'].min():+.2f}, "
        f"{result['steering_angle_measured'].max():+.2f}] deg; pitch range [{result['pitch'].min():+.2f}, "
        f"{result['pitch'].max():+.2f}] deg",
        f"lateral accelerometer: range [{result['lateral_acceleration_measured'].min():+.3f}, "
        f"{result['lateral_acceleration_measured'].max():+.3f}] m/s2"
        + (f"; outside the kinematic model's validity {100 * limit.mean():.0f} % of the time" if limit.any() else "")])


def cmd_run(args):
    sc = scenario.load(args.scenario)
    if args.output_interval is not None and args.output_interval > sc.stop_time:
        raise ValueError(f"--output-interval {args.output_interval:g} s is above {sc.name}'s stop time "
                         f"{sc.stop_time:g} s")
    fmu = simulation.ensure_fmu(args.fmu)
    out = Path(args.out)
    t0 = time.perf_counter()
    result = simulation.simulate(sc, fmu, output_interval=args.output_interval)
    wall = time.perf_counter() - t0
    csv = results.write_csv(result, out / f"{sc.name}.csv")
    signals = sc.input_signals()
    pngs = figures.write_figures(result, signals, sc.name, out, parking=sc.parking,
                                 paper=sc.paper, paper_figures=sc.paper_figures)
    if ecu_figures.applies(sc):
        pngs.append(ecu_figures.write(result, signals, sc, out))
    planar = planar_figures.applies(sc)
    if planar:
        pngs += planar_figures.write(result, sc, out)
    print(parking_summary(sc, result) if sc.parking else comparison_table(sc, result))
    if planar:
        print(planar_summary(result))
    print(f"\nsimulated {sc.stop_time:g} s in {wall:.2f} s wall time "
          f"(communication step {args.output_interval or sc.output_interval:g} s)")
    for path in [csv, *pngs]:
        print(f"wrote {path}")
    return 0


def cmd_build(args):
    from vehicle4wd_build import fmus
    return fmus.main([] if args.dest is None else ["--dest", str(args.dest)])


def _runs(files, names):
    """[(label, columns, units)] of result CSVs (label: the file's stem, with its folder when two
    files share a stem) and the variables to show."""
    stems = [Path(f).stem for f in files]
    runs = []
    for f, stem in zip(files, stems):
        columns, units = results.read_csv(f)
        label = f"{Path(f).parent.name}_{stem}" if stems.count(stem) > 1 else stem
        runs.append((label, columns, units))
    return runs, results.choose(runs[0][1], names, files[0])


def _names(text):
    return [n.strip() for n in text.split(",") if n.strip()] if text else []


def cmd_plot(args):
    runs, names = _runs(args.csv, _names(args.vars))
    stem = "_vs_".join(label for label, _, _ in runs)
    print(f"wrote {results.plot(runs, names, Path(args.out) / f'{stem}_plot.png')}")
    vehicle = scenario.load(args.scenario).start_values if args.scenario else {}
    for label, columns, _ in runs:        # a run that turns: its top view too
        if top_view.turns(columns):
            print(f"wrote {top_view.write(columns, label, args.out, values=vehicle)}")
    return 0


def cmd_compare(args):
    runs, names = _runs([args.a, args.b], _names(args.vars))
    (_, a, _), (_, b, _) = runs
    if args.vars and args.vars != results.ALL:
        results.choose(b, names, args.b)                 # every variable asked for is in both files
        table = names
    else:                                                # the variables both files have
        table = [n for n in results.choose(a, [results.ALL], args.a) if n in b]
        names = [n for n in names if n in b] or table[:results.MAX_KEY]
    rows = results.differences(a, b, table)
    print(f"{runs[1][0]} against {runs[0][0]} (on the times of {runs[0][0]}):")
    print(f"{'variable':<24}{'max |difference|':>18}{'relative':>12}")
    for n, worst, rel in rows:
        print(f"{n:<24}{worst:>18.6g}{rel:>12.3g}")
    dest = Path(args.out) / f"{runs[0][0]}_vs_{runs[1][0]}_compare.png"
    print(f"wrote {results.plot(runs, names, dest, difference=True)}")
    if args.tolerance is not None:
        worse = [n for n, _, rel in rows if not rel <= args.tolerance]
        if worse:
            print(f"relative difference above {args.tolerance:g}: {', '.join(worse)}")
            return 1
    return 0


def baseline_kind(fmu):
    """"native" or "pythonfmu" for a --baseline FMU, told apart by its modelIdentifier (ValueError
    for a file that is not an FMU)."""
    from fmpy.model_description import read_model_description
    from vehicle4wd_build.fmus import NATIVE_IDENTIFIER
    try:
        md = read_model_description(str(fmu))
    except Exception as e:       # a missing file, not a zip, no or a bad modelDescription.xml
        raise ValueError(f"--baseline {fmu}: not an FMU ({e})") from None
    if md.coSimulation is None:
        raise ValueError(f"--baseline {fmu}: not a co-simulation FMU")
    return "native" if md.coSimulation.modelIdentifier == NATIVE_IDENTIFIER else "pythonfmu"


def cmd_bench(args):
    from . import bench
    kind = None if args.baseline is None else baseline_kind(args.baseline)
    wanted = {"model": "pythonfmu", "fixed-step": "native", "ecu-features": None}.get(args.only, kind)
    if kind is not None and kind != wanted:
        raise ValueError(f"--baseline {args.baseline}: a {kind} FMU, but --only {args.only} "
                         + (f"takes a {wanted} one" if wanted else "takes no baseline"))
    native_baseline = args.baseline if kind == "native" else None
    if args.only == "fixed-step":
        bench.fixed_step(baseline=native_baseline, repeats=args.repeats, compare_stop=args.stop_time)
        return 0
    if args.only == "ecu-features":
        bench.ecu_features(repeats=args.repeats)
        return 0
    bench.run(repeats=args.repeats, stop_time=args.stop_time, baseline=args.baseline if kind == "pythonfmu" else None)
    if args.only == "model":
        return 0
    print()
    bench.c_host(repeats=args.repeats, stop_time=args.stop_time)
    print()
    bench.parking(repeats=args.repeats)
    print()
    bench.native(repeats=args.repeats, stop_time=args.stop_time)
    print()
    bench.fixed_step(baseline=native_baseline, repeats=args.repeats, compare_stop=args.stop_time)
    print()
    bench.ecu_features(repeats=args.repeats)
    if args.sweep_points:
        print()
        bench.sweep_scaling(points=args.sweep_points)
    return 0


def cmd_campaign(args):
    from .studies import campaign
    rows = campaign.run(args.spec, workers=args.workers, scheduler=args.scheduler, out=args.out, ssp_file=args.ssp,
                        limit=args.limit)
    return int(any(r["outcome"] in ("unsafe", "failed") for r in rows))   # 1: a run was unsafe or failed


def cmd_sweep(args):
    from .studies import sweep
    sweep.run(args.spec, workers=args.workers, scheduler=args.scheduler, out=args.out, fmu=args.fmu, limit=args.limit)
    return 0


def cmd_sil(args):
    from . import sil
    m = sil.run(args.manoeuvre, engine=args.engine, ssp_file=args.ssp, out=args.out,
                real_time=args.real_time, rt_steps=args.rt_steps, rt_stop=args.rt_stop, animate=args.animate)
    return 0 if m["success"] else 1


def cmd_hil(args):
    from . import hil
    summary = hil.run(args.manoeuvre, interface=args.interface, channel=_channel(args),
                      ecu=None if args.ecu == "none" else args.ecu, duration=args.duration, out=args.out,
                      fmu=args.fmu, after_done=None if args.after_done < 0 else args.after_done,
                      ecu_stop_at=args.ecu_stop_at, bus_log=args.bus_log, solver=args.solver)
    return 0 if summary["success"] else 1


def cmd_hil_ecu(args):
    from . import hil
    report = hil.run_ecu(args.manoeuvre, interface=args.interface, channel=_channel(args), duration=args.duration,
                         after_done=None if args.after_done < 0 else args.after_done)
    return 0 if report["error"] is None else 1


def cmd_docs(args):
    from . import docs
    return docs.run(args)


def _channel(args):
    if args.channel is not None:
        return args.channel
    if args.interface not in DEFAULT_CHANNELS:
        raise ValueError(f"--channel is needed with --interface {args.interface} "
                         f"(defaults: {', '.join(f'{k} {v}' for k, v in DEFAULT_CHANNELS.items())})")
    return DEFAULT_CHANNELS[args.interface]


def _bus_command(sub, name, help_text, interface, done_text):
    """A subcommand on a CAN bus: manoeuvre, --interface, --channel, --duration, --after-done."""
    cmd = sub.add_parser(name, help=help_text)
    cmd.add_argument("manoeuvre", help="manoeuvre name (test_harness/sil/manoeuvres/NAME.toml) or path")
    cmd.add_argument("--interface", default=interface,
                     help="python-can interface: virtual (in this process) or socketcan (default: %(default)s)")
    cmd.add_argument("--channel", default=None, help="CAN channel, e.g. vcan0 or can0 (default: "
                     + ", ".join(f"{v} with {k}" for k, v in DEFAULT_CHANNELS.items()) + ")")
    cmd.add_argument("--duration", type=POSITIVE_SECONDS, default=None,
                     help="run time [s] (default: the manoeuvre's stop_time)")
    cmd.add_argument("--after-done", type=number(), default=1.0,
                     help=f"end this long after {done_text} [s]; negative: run the whole duration")
    return cmd


def build_parser():
    parser = Parser(prog="vehicle4wd", description="fmpy master of the Vehicle4WD FMU "
                                     "(vehicle4wd is the same as python -m test_harness)")
    sub = parser.add_subparsers(dest="command", required=True)
    build = sub.add_parser("build", help="build the FMUs and SSPs (as python -m vehicle4wd_build)")
    build.add_argument("--dest", default=None, type=Path, help="plant FMU file to write (default: in the "
                       "artefact folder: dist/ in a clone, else the user cache or $VEHICLE4WD_BUILD_DIR)")
    build.set_defaults(func=cmd_build)
    plot = sub.add_parser("plot", help="plot variables of result CSVs over time, runs overlaid")
    plot.add_argument("csv", nargs="+", type=Path, help="result CSV files (run, sil, fmpy or C master)")
    plot.add_argument("--vars", default="", help="comma-separated variables, or all (default: the key outputs "
                      "the file has: " + ", ".join(results.KEY) + ")")
    plot.add_argument("--out", default="out", help="output folder (default: %(default)s)")
    plot.add_argument("--scenario", default=None,
                      help="scenario (name or path) whose start values give the car's dimensions for the top "
                           "view of a run with x_position, y_position and yaw (default: the plant's defaults)")
    plot.set_defaults(func=cmd_plot)
    compare = sub.add_parser("compare", help="compare two result CSVs: largest differences, overlay figure")
    compare.add_argument("a", type=Path, help="reference CSV")
    compare.add_argument("b", type=Path, help="CSV compared with it (interpolated on its times)")
    compare.add_argument("--vars", default="", help="comma-separated variables, or all (default: every "
                         "variable of a in the table, the key outputs in the figure)")
    compare.add_argument("--tolerance", type=number(low=0.0), default=None,
                         help="exit with status 1 when a relative difference exceeds this")
    compare.add_argument("--out", default="out", help="output folder (default: %(default)s)")
    compare.set_defaults(func=cmd_compare)
    run = sub.add_parser("run", help="simulate a scenario, write its CSV and figures")
    run.add_argument("scenario", help="scenario name (test_harness/run/scenarios/NAME.toml) or path")
    run.add_argument("--out", default="out", help="output folder (default: %(default)s)")
    run.add_argument("--fmu", default=simulation.DEFAULT_FMU, type=Path,
                     help="FMU to run (default: Vehicle4WD.fmu of the artefact folder, built when missing "
                          "or stale)")
    run.add_argument("--output-interval", type=POSITIVE_SECONDS, default=None,
                     help="communication step [s], > 0 and <= the stop time (default: the scenario's)")
    run.set_defaults(func=cmd_run)
    bench = sub.add_parser("bench", help="time the FMU against the pythonfmu floor and a scipy peer")
    bench.add_argument("--repeats", type=number(low=1, integer=True), default=5, help="runs per candidate (default: %(default)s)")
    bench.add_argument("--stop-time", type=POSITIVE_SECONDS, default=10.0, help="simulated time [s] (default: %(default)s)")
    bench.add_argument("--baseline", type=Path, default=None,
                       help="another Vehicle4WD FMU (e.g. built from an earlier commit) timed side by side: a "
                            "pythonfmu one in the model table, a native one (modelIdentifier Vehicle4WD_native) "
                            "in the fixed-step table (its side-by-side rounds simulate --stop-time)")
    bench.add_argument("--only", choices=("model", "fixed-step", "ecu-features"), default=None,
                       help="only the first table (model, python, peer, baseline against the floor), or only the "
                            "fixed-step mode against the adaptive one in a C host")
    bench.add_argument("--sweep-points", type=number(low=0, integer=True), default=80,
                       help="also time a Dask sweep of this many points on 1 and 2 workers (0: skip)")
    bench.set_defaults(func=cmd_bench)
    sweep = sub.add_parser("sweep", help="run a parameter sweep on Dask, write its table and maps")
    sweep.add_argument("spec", help="sweep file (test_harness/studies/sweeps/NAME.toml) or path")
    sweep.add_argument("--workers", type=AT_LEAST_ONE, default=2, help="LocalCluster worker processes (default: %(default)s)")
    sweep.add_argument("--scheduler", default=None, help="address of an existing distributed scheduler")
    sweep.add_argument("--out", default="out", help="output folder (default: %(default)s)")
    sweep.add_argument("--fmu", default=None, type=Path,
                       help="FMU to run (default: dist/Vehicle4WD.fmu), or for a closed-loop sweep "
                            "(kind = \"sil\") the SSP (default: dist/ParkingManoeuvre_native.ssp, the native plant)")
    sweep.add_argument("--limit", type=AT_LEAST_ONE, default=None,
                       help="run only the first N points of the file (a quick check; default: all)")
    sweep.set_defaults(func=cmd_sweep)
    camp = sub.add_parser("campaign", help="fault-injection campaign on Dask: every plant fault at random times "
                          "into each manoeuvre")
    camp.add_argument("spec", help="campaign file (test_harness/studies/campaigns/NAME.toml) or path")
    camp.add_argument("--workers", type=AT_LEAST_ONE, default=2, help="LocalCluster worker processes (default: %(default)s)")
    camp.add_argument("--scheduler", default=None, help="address of an existing distributed scheduler")
    camp.add_argument("--out", default="out", help="output folder (default: %(default)s)")
    camp.add_argument("--ssp", default=None, type=Path,
                      help="SSP to run (default: dist/ParkingManoeuvre_native.ssp, the native plant)")
    camp.add_argument("--limit", type=AT_LEAST_ONE, default=None,
                      help="run only the first N of the drawn runs (a quick check; default: all)")
    camp.set_defaults(func=cmd_campaign)
    sil = sub.add_parser("sil", help="closed loop: parking controller FMU + plant FMU as an SSP system")
    sil.add_argument("manoeuvre", help="manoeuvre name (test_harness/sil/manoeuvres/NAME.toml) or path")
    sil.add_argument("--engine", choices=("fmpy", "libcosim"), default="fmpy",
                     help="co-simulation engine (default: %(default)s)")
    sil.add_argument("--real-time", action="store_true",
                     help="also run paced to the wall clock at each --rt-steps step; report compute times")
    sil.add_argument("--rt-steps", type=steps, default=[0.01, 0.001],
                     help="comma-separated steps [s] of the real-time runs (default: 0.01,0.001)")
    sil.add_argument("--rt-stop", type=POSITIVE_SECONDS, default=None,
                     help="the real-time runs cover the first S seconds (default: the whole manoeuvre)")
    sil.add_argument("--ssp", default=None, type=Path,
                     help="SSP to run (default: dist/ParkingManoeuvre.ssp, built when missing or stale)")
    sil.add_argument("--out", default="out", help="output folder (default: %(default)s)")
    sil.add_argument("--animate", action="store_true",
                     help="a slot manoeuvre: also write its animation, NAME_ENGINE_animation.gif")
    sil.set_defaults(func=cmd_sil)
    hil = _bus_command(sub, "hil", "HIL bridge: the native plant paced to the wall clock, on a CAN bus (DBC frames)",
                       "virtual", "the ECU reports done")
    hil.add_argument("--ecu", choices=("reference", "none"), default="none",
                     help="reference: run the reference controller as an emulated ECU on the bus; "
                          "none: the ECU is on the bus already (default: %(default)s)")
    hil.add_argument("--ecu-stop-at", type=number(low=0.0, unit="s"), default=None,
                     help="silence the emulated ECU at this time [s] (shows the plant's timeout reaction)")
    hil.add_argument("--solver", choices=("fixed", "adaptive"), default="fixed",
                     help="plant integration: fixed 1 ms RK4 steps where the FMU has them (default), or adaptive")
    hil.add_argument("--bus-log", choices=("log", "asc", "blf", "trc"), default="log",
                     help="bus log format: candump -l (log), Vector ASC/BLF, PCAN TRC (default: %(default)s)")
    hil.add_argument("--fmu", default=None, type=Path,
                     help="plant FMU (default: dist/Vehicle4WD_native.fmu, built when missing or stale)")
    hil.add_argument("--out", default="out", help="output folder (default: %(default)s)")
    hil.set_defaults(func=cmd_hil)
    ecu = _bus_command(sub, "hil-ecu",
                       "the emulated reference ECU alone on a CAN bus (for a bridge run with --ecu none)",
                       "socketcan", "its law reports done")
    ecu.set_defaults(func=cmd_hil_ecu)
    docs = sub.add_parser("docs", help="run the commands behind the pages' numbers and write them into the pages")
    docs.add_argument("names", nargs="*", help="generators (default: all; see test_harness/docs.py)")
    docs.add_argument("--check", action="store_true", help="compare only; exit 1 when a page disagrees")
    docs.set_defaults(func=cmd_docs)
    # `vehicle4wd rt ...` is handed to rig.main as it is (main below): listed here for --help
    sub.add_parser("rt", help="the C rig runner vehicle4wd-rt (the same as the command vehicle4wd-rt; "
                   "`vehicle4wd rt --help`)", add_help=False)
    loader_cli.add_parser(sub)
    return parser


def main(argv=None):
    from vehicle4wd_build.fmus import BuildError

    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["rt"]:
        from .hil import rig
        return rig.main(argv[1:])
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (OSError, ValueError, simulation.SimulationError, SilError, HilError, BuildError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
