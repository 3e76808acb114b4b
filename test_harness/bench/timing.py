"""The native FMU's step times in a C host (step_timing.c): the timer, the right-hand-side
evaluations per step, and the fixed-step mode against the adaptive one (`bench --only fixed-step`)."""
import statistics
import tempfile
from pathlib import Path

import fmpy

from vehicle4wd_build import paths

HERE = Path(__file__).resolve().parent


def _tests_dir():
    """tests/ of the clone: the benchmark measures accuracy against its oracle (tests/oracle.py)."""
    if paths.CLONE is None:
        raise FileNotFoundError("the benchmark runs in a clone of the repository (it uses tests/oracle.py)")
    return paths.CLONE / "tests"


NATIVE_TIMING_SOURCE = HERE / "step_timing.c"
RT_STEP, RT_BUDGET = 0.001, 0.05        # HIL targets: 1 ms step, worst step <= 5 % of it
RT_TARGET_RTF = 1000.0                  # >= 1000x real time at 1 ms in the C master


def step_timing(exe, unzipdir, step, stop, budget_us, env, retime=False, start=None, outputs=None):
    """Figures of test_harness/bench/step_timing.c for one FMU: {median, p99, p9999, max, over_budget, ...};
    `start`: Real or Integer start values by name (e.g. the solver mode); `outputs`: the names of the
    Real outputs read at every step (default: all of them)."""
    import subprocess
    from fmpy.model_description import read_model_description

    md = read_model_description(unzipdir)
    vrs = {v.name: v.valueReference for v in md.modelVariables}
    inputs = ",".join(str(vrs[n]) for n in ("slope", "wind_speed", "throttle", "brake", "gear"))
    outputs = ",".join(str(v.valueReference) for v in md.modelVariables if v.causality == "output" and v.type == "Real"
                       and (outputs is None or v.name in outputs))
    types = {v.name: v.type for v in md.modelVariables}
    values = [f"{'i' if types[n] == 'Integer' else 'r'}:{vrs[n]}={x!r}" for n, x in (start or {}).items()]
    binary = Path(unzipdir) / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
    proc = subprocess.run([str(exe), str(binary), md.guid, Path(unzipdir, "resources").as_uri(), str(step), str(stop),
                           str(budget_us), inputs, outputs, "retime" if retime else "-", *values], env=env,
                          capture_output=True, text=True, timeout=3600)
    if proc.returncode != 0:
        raise RuntimeError(f"step_timing failed: {proc.stderr}")
    words = proc.stdout.split()
    return {k: float(words[words.index(k) + 1]) for k in ("steps", "median", "p99", "p9999", "max", "over_budget",
                                                          "max_change", "max_held", "retimed", "retimed_over",
                                                          "rt_priority", "total", "mean")}


def _timing_executable(tmp):
    """test_harness/bench/step_timing.c compiled into `tmp`."""
    import subprocess

    from vehicle4wd_build import fmus as build_fmu
    exe = Path(tmp) / "step_timing"
    subprocess.run(["gcc", "-O2", "-Wall", f"-I{build_fmu.fmi_headers()}", "-o", str(exe), str(NATIVE_TIMING_SOURCE),
                    "-ldl"], check=True)
    return exe


def evaluations_per_step(start, step, stop):
    """Right-hand-side evaluations per communication step of the compiled kernel (the native FMU's
    physics) under step_timing.c's input cycle: (median, max)."""
    from vehicle4wd import Vehicle4WDModel, kernel
    cycle = dict(slope=[0, 5, 10, 15, 8, -5, -10, 3, 12, 0, -8], wind=[0, 5, -5, 10, 0, -10, 3],
                 throttle=[0.3, 0.5, 0.2, 0.0, 0.6, 0.4, 0.1, 0.8, 0.0], brake=[0, 0, 0.2, 0, 0.6, 0, 0, 1.0, 0, 0.3],
                 gear=[1, 1, 1, 0, 1, -1, -1, 1, 0, 1, 1, -1, 1])
    sim = kernel.CompiledSimulator(Vehicle4WDModel(**start))
    per_second, counts = int(round(1.0 / step)), []
    for k in range(int(round(stop / step))):
        if k % per_second == 0:
            s = k // per_second
            sim.set_inputs(*(float(cycle[n][s % len(cycle[n])]) for n in ("slope", "wind", "throttle", "brake")),
                           cycle["gear"][s % len(cycle["gear"])])
        before = sim.evaluations
        sim.advance_to((k + 1) * step)
        counts.append(sim.evaluations - before)
    return statistics.median(counts), max(counts)


def fixed_step(stop=120.0, out=print, baseline=None, repeats=5, compare_stop=20.0):
    """Per-step cost of the native FMU in a C host (step_timing.c, clean environment) at 1 ms in
    the adaptive and the fixed-step mode (fixed_step = 1 ms): median, p99, max of the first run of
    every step, and the FMU's own worst step (every step re-run from a saved FMU state, the fastest
    of three runs, the largest of those), with the right-hand-side evaluations per step. With
    `baseline` (a native FMU of another build): side_by_side() after the table."""
    import sys

    from vehicle4wd_build import fmus as build_fmu
    sys.path.insert(0, str(_tests_dir()))
    import c_host as master

    modes = {"adaptive": {}, "fixed": {"solver": 1, "fixed_step": RT_STEP}}
    budget = RT_STEP * RT_BUDGET * 1e6
    with tempfile.TemporaryDirectory() as tmp:
        path = fmpy.extract(str(build_fmu.build_native(Path(tmp) / "Vehicle4WD_native.fmu")),
                            unzipdir=str(Path(tmp) / "native"))
        exe = _timing_executable(tmp)
        figures = {mode: step_timing(exe, path, RT_STEP, stop, budget, master.CLEAN_ENV, retime=True, start=start)
                   for mode, start in modes.items()}
        if baseline is not None:
            base = fmpy.extract(str(baseline), unzipdir=str(Path(tmp) / "baseline"))
            comparison = side_by_side(exe, path, base, modes, compare_stop, repeats, master.CLEAN_ENV)
    out(f"Native FMU at {RT_STEP * 1e3:g} ms in a C host (step_timing.c), {stop:g} s simulated, inputs changing "
        f"every second; us per step (inputs, fmi2DoStep, outputs)")
    out(f"{'mode':<10}{'median':>8}{'p99':>8}{'max':>9}{'own worst':>11}{'worst/median':>14}{'evals median':>14}"
        f"{'evals max':>11}")
    for mode, f in figures.items():
        evals = evaluations_per_step(modes[mode], RT_STEP, stop)
        f["evaluations"] = evals
        out(f"{mode:<10}{f['median']:>8.2f}{f['p99']:>8.2f}{f['max']:>9.1f}{f['retimed']:>11.2f}"
            f"{f['retimed'] / f['median']:>14.2f}{evals[0]:>14g}{evals[1]:>11g}")
    f = figures["fixed"]
    goal = f["retimed"] <= 3 * f["median"] and f["retimed"] <= 10.0
    out(f"goal (fixed mode: own worst <= 3 x median and <= 10 us): {'met' if goal else 'NOT met'}; own worst = the "
        "largest over all steps of the fastest of three runs of that step from a saved state")
    if baseline is not None:
        report_side_by_side(comparison, baseline, compare_stop, repeats, out)
        figures["side by side"] = comparison
    return figures


STEERING_ACTIVE = {"steering_angle": 35.0}     # deg, held from the start: the default largest road-wheel angle


def side_by_side(exe, candidate, baseline, modes, stop, repeats, env):
    """The candidate and the baseline native FMU (extracted folders) in step_timing.c at 1 ms, per
    mode of `modes` with the defaults, and the candidate with steering active (STEERING_ACTIVE):
    `repeats` rounds of all runs, interleaved (the order reversed every other round). A round runs
    on one CPU (the rounds take the CPUs in turn): the cores of a shared machine differ by up to
    1.7 times in these figures, so the ratios are taken within a round and their median reported.
    "shared outputs" is the candidate reading only the Real outputs the baseline has too (its cost
    without the new outputs' fmi2GetReal). Returns {(fmu, mode): [(median step, mean step) in us
    per round]}, fmu one of "candidate", "baseline", "shared outputs", "steering"."""
    import os

    from fmpy.model_description import read_model_description

    shared = {v.name for v in read_model_description(baseline).modelVariables if v.causality == "output"}
    runs = [(who, mode, folder, {**start, **extra}, names) for mode, start in modes.items()
            for who, folder, extra, names in (("candidate", candidate, {}, None), ("baseline", baseline, {}, None),
                                              ("shared outputs", candidate, {}, shared),
                                              ("steering", candidate, STEERING_ACTIVE, None))]
    samples = {(who, mode): [] for who, mode, *_ in runs}
    cpus = sorted(os.sched_getaffinity(0))
    try:
        for r in range(repeats):
            os.sched_setaffinity(0, {cpus[r % len(cpus)]})          # the children inherit it
            for who, mode, folder, start, names in (runs if r % 2 == 0 else runs[::-1]):
                f = step_timing(exe, folder, RT_STEP, stop, RT_STEP * RT_BUDGET * 1e6, env, start=start, outputs=names)
                samples[who, mode].append((f["median"], f["mean"]))
    finally:
        os.sched_setaffinity(0, set(cpus))
    return samples


def _ratio(samples, num, den, mode, k):
    """Median over the rounds of num/den (figure k: 0 median step, 1 mean step)."""
    return statistics.median(a[k] / b[k] for a, b in zip(samples[num, mode], samples[den, mode]))


def report_side_by_side(samples, baseline, stop, repeats, out=print):
    """Print side_by_side()'s figures (medians over the rounds) and ratios (medians of the rounds'
    ratios): candidate/baseline per mode with the defaults, the candidate reading the baseline's
    outputs only, and the candidate with steering active against its defaults."""
    out(f"Side by side with the baseline {Path(baseline).name} ({repeats} interleaved rounds of {stop:g} s simulated "
        f"at {RT_STEP * 1e3:g} ms, one CPU per round; us per step and ratios: median step / mean step)")
    out(f"{'mode':<10}{'candidate':>16}{'baseline':>16}{'candidate/baseline':>20}{'shared/baseline':>17}"
        f"{'steering':>16}{'steering/defaults':>19}")
    worst = 0.0
    for mode in dict.fromkeys(m for _, m in samples):
        c, b, s = ([statistics.median(x[k] for x in samples[who, mode]) for k in (0, 1)]
                   for who in ("candidate", "baseline", "steering"))
        ratios = [_ratio(samples, num, den, mode, k) for num, den in (("candidate", "baseline"),
                  ("shared outputs", "baseline"), ("steering", "candidate")) for k in (0, 1)]
        worst = max(worst, ratios[0])
        out(f"{mode:<10}{c[0]:>8.3f}{c[1]:>8.3f}{b[0]:>8.3f}{b[1]:>8.3f}{ratios[0]:>11.3f}{ratios[1]:>9.3f}"
            f"{ratios[2]:>8.3f}{ratios[3]:>9.3f}{s[0]:>8.3f}{s[1]:>8.3f}{ratios[4]:>10.3f}{ratios[5]:>9.3f}")
    out(f"goal (defaults: candidate/baseline median step <= 1.05 in both modes): {'met' if worst <= 1.05 else 'NOT met'}"
        f" (largest {worst:.3f}); steering: steering_angle = {STEERING_ACTIVE['steering_angle']:g} deg from the start")
