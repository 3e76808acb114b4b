"""Software-in-the-loop: the parking controller FMU in closed loop with the plant FMU, described
by an SSP system (dist/ParkingManoeuvre.ssp), run by libcosim or by this module's fmpy master.

Modules, by concern: system (the default SSP, `prepare`; the system itself is
vehicle4wd_build.system), master (the fmpy master, the communication scheme), libcosim (the
libcosim runner), engines (the two by name), metrics, realtime (paced runs, compute time per
step), figures (the run's figures), manoeuvres/*.toml; this module re-exports
their public names and holds the `sil` command.
"""
import shutil
import tempfile
from pathlib import Path


from .engines import ENGINES  # noqa: F401
from .libcosim import run_libcosim, run_libcosim_paced  # noqa: F401
from .faults import KINDS as FAULT_KINDS, SignalFault  # noqa: F401
from .master import RECORDED, FmpyMaster, Result, SilError, SilWarning, run_fmpy  # noqa: F401
from .metrics import (AGAINST_LIMIT_M, COMPLETED, LEG_TOLERANCE_M, REST_SPEED, REST_TIME,  # noqa: F401
                      ROLLBACK_LIMIT_M, SAFE_STOP, SPEED_MARGIN_KMH, UNSAFE, compare, leg_ends, legs_of, metrics,
                      summary_text)
from .realtime import realtime_text, run_real_time, timing_stats  # noqa: F401
from .system import (CONNECTIONS, CONTROLLER, CONTROLLER_SOURCE, DEFAULT_CONTROLLER, DEFAULT_NATIVE_SSP,  # noqa: F401
                     DEFAULT_SSP, V1_CONNECTIONS, MANOEUVRE_DIR, PLANT, PLANT_SOURCE, SSP_MANOEUVRE, Manoeuvre,
                     build_ssp, ensure_ssp, load_manoeuvre, parking_system, prepare)



def write_csv(result, path):
    """The run's CSV (test_harness/run/results.py format: `name [unit]` headers), units from the
    plant's and the controller's tables."""
    from ..run import results

    return results.write_csv(result.columns, path, results.units_of(result.columns, results._controller_units()))


def controller_values(ssd):
    """The controller's parameter values in system `ssd`: its FMU's start values, the bound ones
    over them (name -> value)."""
    from fmpy.model_description import read_model_description

    from vehicle4wd_build import ssp

    ssd = Path(ssd)
    comp = ssp.read_ssd(ssd).component(CONTROLLER)
    md = read_model_description(str(ssd.parent / comp.source))
    values = {v.name: v.start for v in md.modelVariables if v.causality == "parameter"}
    typed = {"Real": float, "Integer": int, "Boolean": lambda x: str(x).lower() == "true"}
    types = {v.name: v.type for v in md.modelVariables}
    values = {k: typed[types[k]](v) for k, v in values.items()}
    values.update({k: typed[types[k]](v) for k, (_, v) in comp.parameters.items() if k in values})
    return values


def run_label(engine, ssp_file):
    """The files' label of a run: the engine, and the SSP's variant when it is not the default
    system (ParkingManoeuvre_native.ssp -> fmpy_native), so that runs of the native and the
    pythonfmu system do not overwrite each other's files."""
    stem = Path(ssp_file).stem
    variant = stem[len("ParkingManoeuvre"):].lstrip("_") if stem.startswith("ParkingManoeuvre") else stem
    return f"{engine}_{variant}" if variant else engine


def run(name, engine="fmpy", ssp_file=None, out="out", real_time=False, rt_steps=(0.01, 0.001), rt_stop=None,
        animate=False):
    """`python -m test_harness sil NAME`: run, print the summary, write CSV, figures, summary; a
    slot manoeuvre also gets its slot metrics, its top view and (`animate`) its animation."""
    import json

    from . import figures as sil_figures, slot_figures

    manoeuvre = load_manoeuvre(name)
    ssp_file = ensure_ssp(ssp_file or DEFAULT_SSP)
    label = run_label(engine, ssp_file)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="vehicle4wd_sil_") as work:
        ssd = prepare(ssp_file, Path(work) / "system", manoeuvre)
        shutil.copy(ssd, out / f"{manoeuvre.name}.ssd")
        legs, cruise = legs_of(ssd)
        if manoeuvre.slot is not None:
            legs = []                  # the ECU plans its moves: measured by the slot metrics
        result = ENGINES[engine](ssd)
        m = metrics(result, legs, cruise)
        text = summary_text(manoeuvre.name, engine, m, result)
        written = [write_csv(result, out / f"{manoeuvre.name}_{label}.csv"),
                   *sil_figures.write(result, m, manoeuvre.name, out, label=label)]
        if manoeuvre.slot is not None:
            from .slot_metrics import slot_metrics, slot_text

            m["slot"] = slot_metrics(result, manoeuvre.slot, controller_values(ssd))
            m["success"] = m["slot"]["meets"]
            text = slot_text(manoeuvre.name, m["slot"])
            written.append(slot_figures.write_top_view(result, manoeuvre.slot, m["slot"], f"{manoeuvre.name}_{label}",
                                                       out))
            if animate:
                written.append(slot_figures.write_animation(result, manoeuvre.slot, f"{manoeuvre.name}_{label}", out))
        if real_time:
            reports = run_real_time(ssp_file, manoeuvre, engine, rt_steps, work, rt_stop)
            text += "\n\nreal time, compute time per step (budget = the step):\n" + realtime_text(reports)
            written.append(sil_figures.write_timing(reports, manoeuvre.name, out, label=label))
            m["real_time"] = [{k: r[k] for k in r if k != "result"} for r in reports]
    print(text)
    stem = f"{manoeuvre.name}_{label}"
    (out / f"{stem}_summary.txt").write_text(text + "\n")
    (out / f"{stem}_summary.json").write_text(json.dumps(m, indent=1))
    for p in written + [out / f"{stem}_summary.txt"]:
        print(f"wrote {p}")
    return m
