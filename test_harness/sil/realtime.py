"""Real time: the manoeuvre paced to the wall clock, compute time per step against the budget."""
from dataclasses import replace
from pathlib import Path

import numpy as np

from .engines import ENGINES
from .libcosim import run_libcosim_paced
from .system import prepare


def timing_stats(seconds, budget):
    s = np.asarray(seconds)
    return {"median_us": float(np.median(s) * 1e6), "p99_us": float(np.percentile(s, 99) * 1e6),
            "max_us": float(np.max(s) * 1e6), "overruns": int(np.sum(s > budget)), "steps": int(len(s))}


def realtime_text(reports):
    lines = [f"{'engine':<9}{'step':>7}  {'part':<11}{'median':>9}{'p99':>9}{'max':>10}{'overruns':>13}",
             f"{'':<9}{'[ms]':>7}  {'':<11}{'[us]':>9}{'[us]':>9}{'[us]':>10}{'(> step)':>13}"]
    for r in reports:
        for part, st in r["stats"].items():
            lines.append(f"{r['engine']:<9}{r['step'] * 1e3:>7g}  {part:<11}{st['median_us']:>9.1f}{st['p99_us']:>9.1f}"
                         f"{st['max_us']:>10.1f}{st['overruns']:>7}/{st['steps']:<5}")
        rtf = f", libcosim real-time factor {r['libcosim_rtf']:.3f}" if "libcosim_rtf" in r else ""
        lines.append(f"{'':<18}paced run: wall time / simulated time = {r['wall_over_sim']:.4f}{rtf}")
    return "\n".join(lines)


def run_real_time(ssp_file, manoeuvre, engine, steps, workdir, stop=None):
    """Run the manoeuvre paced to the wall clock at each communication step of `steps`; returns
    [{engine, step, stats: {part: timing_stats}, wall_over_sim, result}].

    fmpy: this module's master paces itself (sleeps until each step's wall-clock deadline, no
    drift) and times each FMU's share of each step (inputs set, fmi2DoStep, outputs read) and the
    whole step. libcosim: its real-time mode paces one simulate_until over the experiment (wall
    over simulated time and libcosim's real-time factor are reported); libcosim does not expose
    the time of each FMU, so the compute time per step is that of the whole execution step,
    measured in a second, unpaced run stepped from Python."""
    reports = []
    for h in steps:
        paced = manoeuvre if stop is None else replace(manoeuvre, stop_time=min(stop, manoeuvre.stop_time))
        ssd = prepare(ssp_file, Path(workdir) / f"rt_{engine}_{h:g}", paced, step_size=h)
        result = ENGINES[engine](ssd, real_time=engine == "fmpy")
        sim = result["time"][-1] - result["time"][0] + h
        report = {"engine": engine, "step": h, "result": result, "wall_over_sim": result.wall_time / sim,
                  "stats": {part: timing_stats(sec, h) for part, sec in result.timing.items()}}
        if engine == "libcosim":
            report["wall_over_sim"], report["libcosim_rtf"] = run_libcosim_paced(ssd)
        reports.append(report)
    return reports
