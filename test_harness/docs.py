"""`python -m test_harness docs [--check] [NAME ...]`: the numbers the pages state, from the
commands that produce them.

A page marks each generated part with HTML comments the rendered page does not show:

    <!-- docs: NAME -->
    ... text written by the generator NAME ...
    <!-- /docs: NAME -->

`docs` runs the generators (all, or the NAMEs given), writes their parts into the pages (and the
figures they draw into docs/figures/) and prints what changed; `--check` writes nothing and exits
1 if a page disagrees with its generator beyond the tolerance: every number of the part, in
order, equal to the generated one within one unit of its last printed digit (the physics and the
closed loop are deterministic), a measured time within a factor TIME_FACTOR (marked `~` before
the number: this machine is shared). FAST lists the generators quick enough for every test run
(tests/test_docs_numbers.py); the others (real-time HIL runs, the full sweep) run with this command.
"""
import argparse
import re
import shutil
import sys
import tempfile
import textwrap
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PAGES = ("README.md", "docs")
TIME_FACTOR = 3.0
REGION = re.compile(r"(<!-- docs: (?P<name>[\w-]+) -->\n)(?P<body>.*?)(<!-- /docs: (?P=name) -->)", re.S)
NUMBER = re.compile(r"(~)?([−+-]?\d+(?:\.\d+)?)")


def _pages(root=ROOT):
    return [root / "README.md", *sorted((root / "docs").glob("*.md"))]


# -- the generators -------------------------------------------------------------------------------
def calibrations(out):
    """README's table: calibration 1 and 2 at 10 s against the paper."""
    from .run import scenario, simulation

    fmu = simulation.ensure_fmu()
    rows = ["| scenario | parameters | vehicle speed (ours / paper) | engine speed (ours / paper) |",
            "|---|---|---|---|"]
    for name, label, params in (("calibration1", "calibration 1", "1500 kg, engine at 800 rpm"),
                                ("calibration2", "calibration 2", "1800 kg, engine at 2500 rpm")):
        sc = scenario.load(name)
        end = simulation.simulate(sc, fmu)[-1]
        rows.append(f"| {label} | {params} | {end['vehicle_speed_kmh']:.2f} / ≈ {sc.paper['vehicle_speed_kmh']:g} km/h "
                    f"| {end['engine_speed']:.0f} / ≈ {sc.paper['engine_speed']:g} rpm |")
    return "\n".join(rows) + "\n"


def hill_start(out):
    """harness.md: what the hill-start sweep shows and how long it takes."""
    from .studies import sweep

    started = time.perf_counter()
    rows = sweep.run("hill_start", workers=2, out=out)
    wall = time.perf_counter() - started
    ok = [r for r in rows if r["status"] == "ok"]
    masses, slopes = sorted({r["mass"] for r in ok}), sorted({r["slope"] for r in ok})

    def steepest(throttle, mass):
        climbed = [r["slope"] for r in ok if r["throttle"] == throttle and r["mass"] == mass and r["end_speed_kmh"] > 0]
        return max(climbed, default=None)

    parts = []
    for throttle in sorted({r["throttle"] for r in ok}):
        per_mass = {m: steepest(throttle, m) for m in masses}
        if all(v == slopes[-1] for v in per_mass.values()):
            parts.append(f"at {throttle:g} it climbs every slope of the grid ({slopes[-1]:g}°) at every mass")
        else:
            parts.append(f"at {throttle:g} it climbs " + ", ".join(
                f"{v:g}°" if v is not None else "no slope" for v in per_mass.values())
                + f" ({', '.join(f'{m:g}' for m in masses)} kg)")
    stop = sweep.load("hill_start").base.stop_time
    for kind in ("end_speed_kmh", "rollback_distance_m"):
        shutil.copy(Path(out) / f"hill_start_{kind}.png", ROOT / "docs" / "figures" / f"hill_start_{kind}.png")
    return (_fill(f"On this project's machine (2 cores, shared) the {len(rows)} points took ~{wall:.0f} s with 2 "
                  "workers, cluster start-up included.") + "\n\n"
            + _fill(f"The black line is the climb/no-climb boundary (speed 0 km/h after {stop:g} s): the steepest "
                    "slope of the grid the car climbs, by throttle; " + "; ".join(parts) + ".") + "\n")


def _fill(text):
    return textwrap.fill(text, 100, break_on_hyphens=False)


def hil_sil(out):
    """hil.md: each manoeuvre's metrics through the bus (emulated ECU, virtual bus) and in SIL,
    and the figures of reverse_uphill through the bus."""
    from . import hil, sil

    rows = ["| manoeuvre | leg errors [cm], bus / SIL | largest roll-back [cm], bus / SIL | done at [s], bus / SIL |",
            "|---|---|---|---|"]
    labels = {"reverse_uphill": "R 5 m up 10°", "forward_downhill": "D 3 m down 8°",
              "parallel_park": "R 4, D 1.2, R 0.8 m on 6°"}
    for name, label in labels.items():
        bus = hil.run(name, interface="virtual", channel=f"docs_{name}", ecu="reference", out=out, quiet=True)["metrics"]
        sil_metrics = sil.run(name, ssp_file=sil.DEFAULT_NATIVE_SSP, out=Path(out) / "sil")

        def errors(m):
            return ", ".join(f"{100 * r['final_error_m']:+.2f}" for r in m["legs"])

        def rollback(m):
            return f"{100 * max(r['rollback_m'] for r in m['legs']):.2f}"

        rows.append(f"| `{name}` ({label}) | {errors(bus)} / {errors(sil_metrics)} | {rollback(bus)} / "
                    f"{rollback(sil_metrics)} | {bus['time_to_complete_s']:.1f} / {sil_metrics['time_to_complete_s']:.1f} |")
        if name == "reverse_uphill":
            for kind in ("motion", "timing"):
                shutil.copy(Path(out) / f"{name}_hil_{kind}.png", ROOT / "docs" / "figures" / f"hil_{name}_{kind}.png")
    return "\n".join(rows) + "\n"


def interface(out):
    """performance.md: the FMU's inputs and outputs today (from its modelDescription)."""
    from fmpy.model_description import read_model_description

    from .run import simulation

    variables = read_model_description(str(simulation.ensure_fmu())).modelVariables
    count = {c: sum(v.causality == c for v in variables) for c in ("input", "output")}
    return f"Today's FMU has {count['input']} inputs and {count['output']} outputs.\n"


GENERATORS = {"calibrations": calibrations, "interface": interface, "hill-start": hill_start, "hil-sil": hil_sil}
FAST = ("calibrations", "interface")


# -- pages ----------------------------------------------------------------------------------------
def regions(root=ROOT):
    """{name: (page, body)} of every generated part of the pages."""
    found = {}
    for page in _pages(root):
        for m in REGION.finditer(page.read_text()):
            found[m.group("name")] = (page, m.group("body"))
    return found


def numbers(text):
    return [(bool(m.group(1)), m.group(2).replace("−", "-")) for m in NUMBER.finditer(text)]


def disagreements(page_text, generated):
    """What differs beyond the tolerance between a page's part and its generator's text."""
    ours, theirs = numbers(page_text), numbers(generated)
    if len(ours) != len(theirs):
        return [f"{len(ours)} numbers in the page, {len(theirs)} generated"]
    out = []
    for (timed, a), (_, b) in zip(ours, theirs):
        x, y = float(a), float(b)
        if timed:
            if not (y / TIME_FACTOR <= x <= y * TIME_FACTOR):
                out.append(f"~{a} against ~{b} (time, factor {TIME_FACTOR:g})")
        else:
            unit = 10.0 ** -len(a.split(".")[1]) if "." in a else 1.0
            if abs(x - y) > unit * 1.0001:
                out.append(f"{a} against {b}")
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(prog="vehicle4wd docs", description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help=f"generators (default: all: {', '.join(GENERATORS)})")
    parser.add_argument("--check", action="store_true", help="compare only; exit 1 on a disagreement")
    return run(parser.parse_args(argv))


def run(args):
    unknown = [n for n in args.names if n not in GENERATORS]
    if unknown:
        raise ValueError(f"no generator {unknown[0]!r} (generators: {', '.join(GENERATORS)})")
    found = regions()
    bad = 0
    with tempfile.TemporaryDirectory(prefix="vehicle4wd_docs_") as out:
        for name in args.names or GENERATORS:
            if name not in found:
                raise ValueError(f"no page has a part <!-- docs: {name} --> ... <!-- /docs: {name} -->")
            page, body = found[name]
            generated = GENERATORS[name](out)
            problems = disagreements(body, generated)
            rel = page.relative_to(ROOT)
            if args.check:
                bad += bool(problems)
                print(f"{rel} [{name}]: " + ("; ".join(problems) if problems else "agrees"))
            elif body != generated:
                text = page.read_text()
                page.write_text(text.replace(f"<!-- docs: {name} -->\n{body}", f"<!-- docs: {name} -->\n{generated}"))
                print(f"wrote {rel} [{name}]" + (f" ({'; '.join(problems)})" if problems else ""))
            else:
                print(f"{rel} [{name}]: unchanged")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
