"""`python -m test_harness bench`: cost per step of Vehicle4WD against the pythonfmu floor and a
scipy peer, all timed through fmpy.simulate_fmu in one run, interleaved, on this machine.

Candidates (all with Vehicle4WD's inputs and outputs, calibration 1, 10 s simulated):
- floor:  an empty pythonfmu slave (do_step returns at once): the cost of any pythonfmu FMU;
- model:  dist/Vehicle4WD.fmu (its compiled kernel where there is one);
- python: the same FMU with use_compiled_kernel = false (the pure-Python implementation);
- peer:   the same equations integrated by scipy.integrate.solve_ivp (RK45) inside do_step.
Each is run REPEATS times per communication step, the candidates interleaved so that machine
noise hits all alike; medians are reported. Accuracy is measured against the Radau oracle.
"""
import statistics
import tempfile
import time
from pathlib import Path

import fmpy
import numpy as np

from . import scenario, simulation

HERE = Path(__file__).resolve().parent
SLAVES = HERE / "bench_slaves"
PACKAGE = simulation.ROOT / "fmu_src" / "vehicle4wd"
STEPS = (0.01, 0.001)


def build_candidates(tmp):
    """Build the floor and peer FMUs into `tmp`; return {name: extracted FMU directory}."""
    from pythonfmu import FmuBuilder

    fmus = {"floor": FmuBuilder.build_FMU(SLAVES / "vehicle4wd_empty_slave.py", dest=tmp,
                                          project_files=[PACKAGE]),
            "model": simulation.ensure_fmu(),
            "peer": FmuBuilder.build_FMU(SLAVES / "vehicle4wd_scipy_slave.py", dest=tmp,
                                         project_files=[PACKAGE])}
    paths = {name: fmpy.extract(str(path), unzipdir=str(Path(tmp) / name)) for name, path in fmus.items()}
    paths["python"] = paths["model"]
    return {name: paths[name] for name in CANDIDATES}


CANDIDATES = ("floor", "model", "python", "peer")


def start_values(name, sc):
    """The floor has no parameters; the python candidate is the model without its kernel."""
    if name == "floor":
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
    sys.path.insert(0, str(simulation.ROOT / "tests"))
    from oracle import Oracle
    t = np.linspace(0.0, stop_time, int(round(stop_time / 0.01)) + 1)
    return Oracle().simulate(t)


def run(repeats=5, stop_time=10.0, out=print):
    sc = scenario.load("calibration1")
    sc.stop_time = stop_time
    with tempfile.TemporaryDirectory() as tmp:
        paths = build_candidates(tmp)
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
    out(f"{'candidate':<8}{'step':>8}{'wall [s]':>10}{'us/step':>10}{'RTF':>9}{'x floor':>9}"
        f"{'err V':>10}{'err w_e':>10}")
    summary = {}
    for step in STEPS:
        n = int(round(stop_time / step))
        floor = statistics.median(times["floor", step])
        for name in paths:
            wall = statistics.median(times[name, step])
            summary[name, step] = wall
            err = ("", "") if name == "floor" else tuple(f"{e:.1e}" for e in accuracy(results[name, step], t_ref, y_ref))
            out(f"{name:<8}{step:>8g}{wall:>10.3f}{wall / n * 1e6:>10.1f}{stop_time / wall:>9.1f}"
                f"{wall / floor:>9.2f}{err[0]:>10}{err[1]:>10}")
    out("RTF = simulated seconds per wall-clock second. err = max deviation from scipy Radau "
        "(rtol = atol = 1e-9); vehicle speed relative to its peak, engine speed pointwise.")
    for step in STEPS:
        out(f"step {step:g} s: model/floor = {summary['model', step] / summary['floor', step]:.2f}, "
            f"peer/model = {summary['peer', step] / summary['model', step]:.2f}, "
            f"python/floor = {summary['python', step] / summary['floor', step]:.2f}")
    return summary


def sweep_scaling(points=80, worker_counts=(1, 2), out=print):
    """Points per second of the default hill-start sweep (its first `points` points) on a
    LocalCluster of 1 and 2 worker processes, cluster start-up included."""
    from . import sweep as sweeps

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
