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


def step_timing(exe, unzipdir, step, stop, budget_us, env, retime=False, start=None):
    """Figures of test_harness/bench/step_timing.c for one FMU: {median, p99, p9999, max, over_budget, ...};
    `start`: Real or Integer start values by name (e.g. the solver mode)."""
    import subprocess
    from fmpy.model_description import read_model_description

    md = read_model_description(unzipdir)
    vrs = {v.name: v.valueReference for v in md.modelVariables}
    inputs = ",".join(str(vrs[n]) for n in ("slope", "wind_speed", "throttle", "brake", "gear"))
    outputs = ",".join(str(v.valueReference) for v in md.modelVariables if v.causality == "output" and v.type == "Real")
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
                                                          "rt_priority", "total")}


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


def fixed_step(stop=120.0, out=print):
    """Per-step cost of the native FMU in a C host (step_timing.c, clean environment) at 1 ms in
    the adaptive and the fixed-step mode (fixed_step = 1 ms): median, p99, max of the first run of
    every step, and the FMU's own worst step (every step re-run from a saved FMU state, the fastest
    of three runs, the largest of those), with the right-hand-side evaluations per step."""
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
    return figures
