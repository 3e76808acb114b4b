"""`python -m test_harness bench`: cost per step of Vehicle4WD against the pythonfmu floor and a
scipy peer, all timed through fmpy.simulate_fmu in one run, interleaved, on this machine.

Candidates (all with Vehicle4WD's inputs and outputs, calibration 1, 10 s simulated):
- floor:  an empty pythonfmu slave (do_step returns at once) with the model's inputs and outputs
          (names, types: floor_slave_source): the cost of any pythonfmu FMU with that interface;
- model:  dist/Vehicle4WD.fmu (its compiled kernel where there is one);
- python: the same FMU with use_compiled_kernel = false (the pure-Python implementation);
- peer:   the same equations integrated by scipy.integrate.solve_ivp (RK45) inside do_step;
- baseline (with --baseline FMU): another build of Vehicle4WD, e.g. of an earlier commit, with a
  floor of its own interface ("baseline floor"), so that a change's cost is its model/floor ratio
  against the baseline's baseline/(baseline floor), measured side by side.
Each is run REPEATS times per communication step, the candidates interleaved so that machine
noise hits all alike; medians are reported. Accuracy is measured against the Radau oracle.
"""
import statistics
import tempfile
import time
from pathlib import Path

import fmpy
import numpy as np

from vehicle4wd_build import paths

from ..run import scenario, simulation

HERE = Path(__file__).resolve().parent
SLAVES = HERE / "bench_slaves"
PACKAGE = paths.PACKAGE
STEPS = (0.01, 0.001)


def _tests_dir():
    """tests/ of the clone: the benchmark measures accuracy against its oracle (tests/oracle.py)."""
    if paths.CLONE is None:
        raise FileNotFoundError("the benchmark runs in a clone of the repository (it uses tests/oracle.py)")
    return paths.CLONE / "tests"


def floor_slave_source(fmu, cls):
    """Source of the floor of `fmu`: a pythonfmu slave with its inputs and outputs (names,
    causalities, types, from its modelDescription, written into the source: the floor imports
    nothing of the model, so floors of two builds run in one process) and an empty do_step."""
    md = fmpy.read_model_description(str(fmu))
    variables = [(v.name, v.causality, v.type) for v in md.modelVariables if v.causality in ("input", "output")]
    return f'''"""Benchmark floor of {md.modelName}: its inputs and outputs, a do_step that does nothing."""
from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real

VARIABLES = {variables!r}
TYPES = {{"Real": (Real, 0.0), "Integer": (Integer, 0), "Boolean": (Boolean, False)}}


class {cls}(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name, causality, type_ in VARIABLES:
            kind, zero = TYPES[type_]
            setattr(self, name, zero)
            self.register_variable(kind(name, causality=getattr(Fmi2Causality, causality), variability=(
                Fmi2Variability.continuous if type_ == "Real" else Fmi2Variability.discrete)))

    def do_step(self, current_time, step_size):
        return True
'''


def build_floor(fmu, folder, cls="Vehicle4WDFloor"):
    """The floor FMU of `fmu` (floor_slave_source), built in `folder`; its class `cls` (and
    script) named apart from other floors' (pythonfmu finds a slave's class by its script's name)."""
    from pythonfmu import FmuBuilder

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    script = folder / f"{cls.lower()}_slave.py"
    script.write_text(floor_slave_source(fmu, cls))
    return FmuBuilder.build_FMU(script, dest=folder)


def build_candidates(tmp, baseline=None):
    """Build the floor(s) and the peer FMU into `tmp`; return {name: extracted FMU directory}."""
    from pythonfmu import FmuBuilder

    model = simulation.ensure_fmu()
    fmus = {"floor": build_floor(model, Path(tmp) / "floor_src"), "model": model,
            "peer": FmuBuilder.build_FMU(SLAVES / "vehicle4wd_scipy_slave.py", dest=tmp,
                                         project_files=[PACKAGE])}
    if baseline is not None:
        fmus.update({"baseline": baseline, "baseline floor": build_floor(baseline, Path(tmp) / "baseline_floor_src",
                                                                     "Vehicle4WDBaselineFloor")})
    paths = {name: fmpy.extract(str(path), unzipdir=str(Path(tmp) / name.replace(" ", "_")))
             for name, path in fmus.items()}
    paths["python"] = paths["model"]
    return {name: paths[name] for name in CANDIDATES + ("baseline", "baseline floor") if name in paths}


CANDIDATES = ("floor", "model", "python", "peer")


def start_values(name, sc):
    """The floors have no parameters; the python candidate is the model without its kernel."""
    if "floor" in name:
        return {}
    return {**sc.start_values, **({"use_compiled_kernel": False} if name == "python" else {})}


def run_once(path, sc, step, values):
    """Wall time of one simulate_fmu call and its result (validate=False: fmpy would ignore an
    unknown start value; start_values() gives only existing ones)."""
    t0 = time.perf_counter()
    result = fmpy.simulate_fmu(path, start_time=0.0, stop_time=sc.stop_time, output_interval=step,
                               start_values=values, input=sc.input_signals(), validate=False)
    return time.perf_counter() - t0, result


def accuracy(result, oracle_t, oracle_y):
    """Max error of vehicle speed (relative to its largest magnitude) and engine speed (relative)."""
    v = np.interp(oracle_t, result["time"], result["vehicle_speed"])
    w = np.interp(oracle_t, result["time"], result["engine_speed"]) * np.pi / 30
    return (np.max(np.abs(v - oracle_y[:, 2])) / np.max(np.abs(oracle_y[:, 2])),
            np.max(np.abs(w / oracle_y[:, 0] - 1)))


def oracle_solution(stop_time):
    import sys
    sys.path.insert(0, str(_tests_dir()))
    from oracle import Oracle
    t = np.linspace(0.0, stop_time, int(round(stop_time / 0.01)) + 1)
    return Oracle().simulate(t)


def run(repeats=5, stop_time=10.0, out=print, baseline=None):
    sc = scenario.load("calibration1")
    sc.stop_time = stop_time
    with tempfile.TemporaryDirectory() as tmp:
        paths = build_candidates(tmp, baseline)
        times = {(name, step): [] for name in paths for step in STEPS}
        results = {}
        for _ in range(repeats):
            for step in STEPS:
                for name, path in paths.items():
                    wall, results[name, step] = run_once(path, sc, step, start_values(name, sc))
                    times[name, step].append(wall)
    t_ref, y_ref = oracle_solution(stop_time)
    out(f"Vehicle4WD benchmark: calibration 1, {stop_time:g} s simulated, median of {repeats} runs "
        f"through fmpy.simulate_fmu, candidates interleaved")
    out(f"{'candidate':<15}{'step':>8}{'wall [s]':>10}{'us/step':>10}{'RTF':>9}{'x floor':>9}"
        f"{'err V':>10}{'err w_e':>10}")
    summary = {}
    for step in STEPS:
        n = int(round(stop_time / step))
        floor = statistics.median(times["floor", step])
        for name in paths:
            wall = statistics.median(times[name, step])
            summary[name, step] = wall
            err = ("", "") if "floor" in name else tuple(f"{e:.1e}" for e in accuracy(results[name, step], t_ref, y_ref))
            out(f"{name:<15}{step:>8g}{wall:>10.3f}{wall / n * 1e6:>10.1f}{stop_time / wall:>9.1f}"
                f"{wall / floor:>9.2f}{err[0]:>10}{err[1]:>10}")
    out("RTF = simulated seconds per wall-clock second. err = max deviation from scipy Radau "
        "(rtol = atol = 1e-9); vehicle speed relative to its peak, engine speed pointwise.")
    for step in STEPS:
        out(f"step {step:g} s: model/floor = {summary['model', step] / summary['floor', step]:.2f}, "
            f"peer/model = {summary['peer', step] / summary['model', step]:.2f}, "
            f"python/floor = {summary['python', step] / summary['floor', step]:.2f}"
            + (f", baseline/(baseline floor) = {summary['baseline', step] / summary['baseline floor', step]:.2f}, "
               f"(model/floor) / (baseline/(baseline floor)) = "
               f"{summary['model', step] / summary['floor', step] / (summary['baseline', step] / summary['baseline floor', step]):.3f}"
               if baseline else ""))
    return summary


def c_host(repeats=5, stop_time=10.0, out=print):
    """Per-step cost of dist/Vehicle4WD.fmu in a C host (tests/c_master, clean environment: the
    FMU's loader finds Python and keeps one thread state per host thread) against fmpy in-process.
    C: the master's own clock around its step loop (fmi2DoStep + fmi2GetReal/Integer/Boolean of
    every output). fmpy: (wall of the run - wall of a one-step run) / (steps - 1), so that both
    leave out instantiation. Calibration 1 (its inputs are constant: set once in the C host)."""
    import sys

    sys.path.insert(0, str(_tests_dir()))
    import c_host as master
    from fmpy.model_description import read_model_description

    sc = scenario.load("calibration1")
    sc.stop_time = stop_time
    constant = {n: v[0] for n, (_, v) in sc.inputs.items() if len(set(v)) == 1}
    assert len(constant) == len(sc.inputs), "the C host holds every input constant"
    with tempfile.TemporaryDirectory() as tmp:
        exe = master.compile_master(tmp)
        if exe is None:
            out("C host: no gcc, not measured")
            return {}
        path = fmpy.extract(str(simulation.ensure_fmu()), unzipdir=str(Path(tmp) / "fmu"))
        outputs = [v.name for v in read_model_description(path).modelVariables if v.causality == "output"]
        args = [f"{k}={v:g}" for k, v in {**sc.start_values, **constant}.items()]
        times = {(host, step): [] for host in ("C", "fmpy") for step in STEPS}
        for _ in range(repeats):
            for step in STEPS:
                proc = master.run_master(exe, path, step, stop_time, Path(tmp) / "c.csv", outputs, *args)
                if proc.returncode != 0:
                    raise RuntimeError(f"C master failed: {proc.stderr}")
                times["C", step].append(master.per_step_us(proc.stdout))
                n = int(round(stop_time / step))
                one = replace_stop(sc, step)
                full, _ = run_once(path, sc, step, sc.start_values)
                short, _ = run_once(path, one, step, sc.start_values)
                times["fmpy", step].append((full - short) / (n - 1) * 1e6)
    out(f"C host vs fmpy in-process: calibration 1, {stop_time:g} s, {len(outputs)} outputs read per step, "
        f"median of {repeats}")
    out(f"{'step':>8}{'C [us/step]':>13}{'fmpy [us/step]':>16}{'C/fmpy':>8}")
    summary = {}
    for step in STEPS:
        c, f = statistics.median(times["C", step]), statistics.median(times["fmpy", step])
        summary[step] = (c, f)
        out(f"{step:>8g}{c:>13.1f}{f:>16.1f}{c / f:>8.2f}")
    return summary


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


def native(repeats=5, stop_time=10.0, timing_stop=600.0, out=print):
    """The native FMU (dist/Vehicle4WD_native.fmu, no Python) next to the pythonfmu FMU: per-step
    cost in fmpy and in the C master (tests/c_master, clean environment) at 10 ms and 1 ms on
    calibration 1, the real-time factor, and the step-time distribution over `timing_stop` s
    simulated at 1 ms with inputs changing every second (test_harness/bench/step_timing.c). fmpy:
    (wall of the run - wall of a one-step run) / (steps - 1), as c_host() measures it."""
    import os
    import shutil
    import subprocess
    import sys

    from vehicle4wd_build import fmus as build_fmu
    sys.path.insert(0, str(_tests_dir()))
    import c_host as master

    sc = scenario.load("calibration1")
    sc.stop_time = stop_time
    constant = {n: v[0] for n, (_, v) in sc.inputs.items() if len(set(v)) == 1}
    args = [f"{k}={v:g}" for k, v in {**sc.start_values, **constant}.items()]
    fmus = {"native": None, "pythonfmu": simulation.ensure_fmu()}
    with tempfile.TemporaryDirectory() as tmp:
        fmus["native"] = build_fmu.build_native(Path(tmp) / "Vehicle4WD_native.fmu")
        paths = {k: fmpy.extract(str(p), unzipdir=str(Path(tmp) / k)) for k, p in fmus.items()}
        exe = master.compile_master(tmp)
        timing_exe = Path(tmp) / "step_timing"
        include = build_fmu.fmi_headers()
        subprocess.run(["gcc", "-O2", "-Wall", f"-I{include}", "-o", str(timing_exe), str(NATIVE_TIMING_SOURCE), "-ldl"],
                       check=True)
        outputs = [v.name for v in fmpy.read_model_description(paths["native"]).modelVariables if v.causality == "output"]
        chrt = shutil.which("chrt")
        rt_prefix = [chrt, "-f", "80"] if chrt and os.geteuid() == 0 else None
        hosts = ("fmpy", "C master") + (("C master RT",) if rt_prefix else ())
        times = {(host, fmu, step): [] for host in hosts for fmu in fmus for step in STEPS}
        for _ in range(repeats):
            for step in STEPS:
                n = int(round(stop_time / step))
                for fmu, path in paths.items():
                    full, _ = run_once(path, sc, step, sc.start_values)
                    short, _ = run_once(path, replace_stop(sc, step), step, sc.start_values)
                    times["fmpy", fmu, step].append((full - short) / (n - 1) * 1e6)
                    proc = master.run_master(exe, path, step, stop_time, Path(tmp) / "c.csv", outputs, *args)
                    if proc.returncode != 0:
                        raise RuntimeError(f"C master failed on {fmu}: {proc.stderr}")
                    times["C master", fmu, step].append(master.per_step_us(proc.stdout))
                    if rt_prefix:
                        proc = subprocess.run([*rt_prefix, str(exe), str(path), str(step), str(stop_time),
                                               str(Path(tmp) / "c.csv"), ",".join(outputs), *args],
                                              env=master.CLEAN_ENV, capture_output=True, text=True, timeout=600)
                        if proc.returncode != 0:
                            raise RuntimeError(f"C master (SCHED_FIFO) failed on {fmu}: {proc.stderr}")
                        times["C master RT", fmu, step].append(master.per_step_us(proc.stdout))
        budget = RT_STEP * RT_BUDGET * 1e6
        # every step of the native FMU is also re-run twice from a saved state, to tell its own work
        # from the interruptions of this shared machine (too slow with the pythonfmu FMU's JSON states)
        worst = {fmu: step_timing(timing_exe, path, RT_STEP, timing_stop, budget, master.CLEAN_ENV,
                                  retime=fmu == "native") for fmu, path in paths.items()}
    out(f"Native FMU vs pythonfmu FMU: calibration 1, {stop_time:g} s, median of {repeats}; us per step "
        "(fmi2DoStep + reading the outputs), RTF = step / cost")
    out(f"{'host':<12}{'step':>7}{'native':>10}{'RTF':>9}{'pythonfmu':>11}{'RTF':>8}{'ratio':>8}")
    summary = {}
    for host in hosts:
        for step in STEPS:
            nat, py = (statistics.median(times[host, f, step]) for f in ("native", "pythonfmu"))
            summary[host, step] = (nat, py)
            out(f"{host:<12}{step:>7g}{nat:>10.2f}{step * 1e6 / nat:>9.0f}{py:>11.2f}{step * 1e6 / py:>8.0f}"
                f"{py / nat:>8.1f}")
    w = worst["native"]
    out(f"Step times at {RT_STEP * 1e3:g} ms over {timing_stop:g} s simulated, inputs changing every second "
        f"(step_timing.c, clock_gettime per step, {'SCHED_FIFO + mlockall' if w['rt_priority'] else 'normal priority'}),"
        f" us; budget {budget:g} us = {RT_BUDGET:.0%} of the step")
    out(f"{'FMU':<11}{'median':>8}{'p99':>8}{'p99.99':>9}{'max':>9}{'> budget':>10}{'max, input change':>19}"
        f"{'max, held':>11}")
    for fmu, f in worst.items():
        out(f"{fmu:<11}{f['median']:>8.2f}{f['p99']:>8.2f}{f['p9999']:>9.2f}{f['max']:>9.1f}{int(f['over_budget']):>10d}"
            f"{f['max_change']:>19.1f}{f['max_held']:>11.1f}")
    if rt_prefix:
        out("C master RT: the same master under SCHED_FIFO (chrt -f 80), as on a real-time target")
    for host in hosts[1:]:
        rtf = RT_STEP * 1e6 / summary[host, RT_STEP][0]
        out(f"target (native, {host}): RTF at 1 ms {rtf:.0f} (>= {RT_TARGET_RTF:g}: "
            f"{'met' if rtf >= RT_TARGET_RTF else 'NOT met'})")
    out(f"target (native, step_timing): worst step {w['max']:.1f} us (<= {budget:g} us: "
        f"{'met' if w['max'] <= budget else 'NOT met'}; {int(w['over_budget'])} of {int(w['steps'])} steps over); "
        f"re-run from a saved state, the slowest step takes {w['retimed']:.1f} us "
        f"({'met' if w['retimed'] <= budget else 'NOT met'}; {int(w['retimed_over'])} steps still over)")
    return {"per_step": summary, "worst": worst}


def replace_stop(sc, step):
    """The scenario cut to one communication step."""
    from dataclasses import replace
    return replace(sc, stop_time=step)


PARKING_SCENARIO = "park_hold_15deg"


def integrator_steps(sc, step=0.01):
    """(accepted, rejected) internal steps of the compiled kernel over scenario `sc`, inputs held
    per communication step as fmpy holds them."""
    from vehicle4wd import Vehicle4WDModel, kernel
    from vehicle4wd.parameters import INPUT_NAMES

    signals = sc.input_signals()

    def inputs_at(t):
        row = signals[np.searchsorted(signals["time"], t + 1e-12, side="right") - 1]
        return tuple(row[name].item() for name in INPUT_NAMES)

    model = Vehicle4WDModel(**sc.start_values)
    model.set_inputs(*inputs_at(0.0))
    sim = kernel.CompiledSimulator(model)
    for i in range(int(round(sc.stop_time / step))):
        sim.set_inputs(*inputs_at(i * step))
        sim.advance_to((i + 1) * step)
    return int(sim._s.steps), int(sim._s.rejected)


def parking(repeats=5, out=print):
    """Cost per step of the parking scenario (brake holding, idle governor) against the floor,
    and the integrator steps it takes, with and without the governor, next to calibration 1."""
    sc = scenario.load(PARKING_SCENARIO)
    with tempfile.TemporaryDirectory() as tmp:
        paths = build_candidates(tmp)
        names = ("floor", "model", "python")
        times = {name: [] for name in names}
        for _ in range(repeats):
            for name in names:
                times[name].append(run_once(paths[name], sc, 0.01, start_values(name, sc))[0])
    n = int(round(sc.stop_time / 0.01))
    floor = statistics.median(times["floor"])
    out(f"Parking: {sc.name} ({sc.description}), 10 ms, median of {repeats} runs")
    out(f"{'candidate':<8}{'wall [s]':>10}{'us/step':>10}{'x floor':>9}")
    for name in names:
        wall = statistics.median(times[name])
        out(f"{name:<8}{wall:>10.3f}{wall / n * 1e6:>10.1f}{wall / floor:>9.2f}")
    out("integrator steps (compiled kernel): accepted / rejected per simulated second")
    for label, case in ((f"{sc.name}", sc), (f"{sc.name}, no governor", sc.with_values(engine_idle_speed=0.0)),
                        ("calibration1", scenario.load("calibration1"))):
        accepted, rejected = integrator_steps(case)
        out(f"  {label:<36}{accepted / case.stop_time:>8.1f} /{rejected / case.stop_time:>6.1f}")
    return {name: statistics.median(t) for name, t in times.items()}


def sweep_scaling(points=80, worker_counts=(1, 2), out=print):
    """Points per second of the default hill-start sweep (its first `points` points) on a
    LocalCluster of 1 and 2 worker processes, cluster start-up included."""
    from ..studies import sweep as sweeps

    sw = sweeps.load("hill_start")
    sw.points = sw.points[:points]
    fmu = simulation.ensure_fmu()
    out(f"Dask sweep scaling: {len(sw.points)} hill-start points of {sw.base.stop_time:g} s each")
    rates = {}
    for workers in worker_counts:
        t0 = time.perf_counter()
        rows = sweeps.run_dask(sw, fmu, workers=workers, progress=False)
        wall = time.perf_counter() - t0
        assert all(r["status"] == "ok" for r in rows)
        rates[workers] = len(rows) / wall
        out(f"{workers} worker(s): {wall:6.1f} s, {rates[workers]:5.1f} points/s")
    if len(rates) > 1:
        out(f"speed-up {worker_counts[-1]} vs {worker_counts[0]} workers: "
            f"{rates[worker_counts[-1]] / rates[worker_counts[0]]:.2f}")
    return rates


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


ECU_FEATURES = {
    "defaults": {},
    "engine lag 0.2 s": {"engine_time_constant": 0.2},
    "brake lag 0.15 s": {"brake_time_constant": 0.15},
    "shift time 0.5 s": {"gear_shift_time": 0.5},
    "parking brake": {},                         # applied at 1 s, released at 4 s (below)
    "all of them": {"engine_time_constant": 0.2, "brake_time_constant": 0.15, "gear_shift_time": 0.5},
}


def ecu_features(repeats=5, step=0.01, out=print):
    """What each of the ECU signals' features costs when switched on: the compiled kernel in
    process (the physics of both FMUs) on the D -> N -> R scenario park_gear_change with the
    parking brake applied 1-4 s where the case asks for it; us per communication step (median of
    `repeats`, cases interleaved), integrator steps and right-hand-side evaluations per second."""
    from vehicle4wd import Vehicle4WDModel, kernel
    sc = scenario.load("park_gear_change")
    signals = sc.input_signals()
    names = signals.dtype.names[1:]
    n = int(round(sc.stop_time / step))
    rows = [signals[np.searchsorted(signals["time"], k * step + 1e-12, side="right") - 1] for k in range(n)]
    schedule = [tuple(r[name].item() for name in names) for r in rows]

    def once(case):
        sim = kernel.CompiledSimulator(Vehicle4WDModel(**sc.start_values, **ECU_FEATURES[case]))
        epb = case in ("parking brake", "all of them")
        t0 = time.perf_counter()
        for k, inputs in enumerate(schedule):
            if epb:
                inputs = inputs[:5] + (1.0 <= k * step < 4.0,) + inputs[6:]
            sim.set_inputs(*inputs)
            sim.advance_to((k + 1) * step)
        return time.perf_counter() - t0, sim
    walls = {case: [] for case in ECU_FEATURES}
    for _ in range(repeats):
        for case in ECU_FEATURES:
            wall, sim = once(case)
            walls[case].append(wall)
            walls[case, "sim"] = sim
    out(f"ECU signals' features: compiled kernel in process, {sc.name} ({sc.stop_time:g} s, {step * 1e3:g} ms steps), "
        f"median of {repeats}")
    out(f"{'case':<20}{'us/step':>9}{'x defaults':>12}{'steps/s':>9}{'evals/s':>9}")
    base = statistics.median(walls["defaults"])
    for case in ECU_FEATURES:
        wall, sim = statistics.median(walls[case]), walls[case, "sim"]
        out(f"{case:<20}{wall / n * 1e6:>9.2f}{wall / base:>12.2f}{sim._s.steps / sc.stop_time:>9.0f}"
            f"{sim.evaluations / sc.stop_time:>9.0f}")
