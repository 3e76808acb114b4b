"""Software-in-the-loop: the parking controller FMU in closed loop with the plant FMU, described
by an SSP system (dist/ParkingManoeuvre.ssp), run by libcosim or by this module's fmpy master.

Communication scheme (both engines): libcosim's fixed-step algorithm, a Jacobi scheme.
- Initialization: both FMUs get their parameter values (fmi2Set* after
  fmi2EnterInitializationMode); then, as many times as there are FMUs, every FMU gets its
  connected inputs and gives its outputs, and the outputs are passed along the connections; then
  fmi2ExitInitializationMode.
- Each step from t to t + h: every FMU gets the inputs staged by the previous exchange and does
  fmi2DoStep(t, h) (all from the same values, in no particular order); then all outputs are read
  and passed along the connections, to be applied before the next step. A controller output
  computed in the step [t, t + h] therefore acts on the plant in [t + h, t + 2h].
- Time: libcosim counts time in integer nanoseconds; step n goes from t_n = n h_ns / 1e9 with
  the step size t_(n+1) - t_n computed in double (libcosim's to_double_duration), which differs
  from h by an ulp now and then. The fmpy master does the same, so both engines make the same
  FMI calls with the same arguments.

A manoeuvre file (test_harness/manoeuvres/NAME.toml) names the SSP parameter values it overrides:

    description = "..."
    stop_time = 30.0              # s, the experiment
    step_size = 0.01              # s, the communication step
    [vehicle]                     # plant parameters and unconnected inputs (slope ...)
    slope = 6.0
    [controller]
    leg_1_distance = -4.0

`prepare` writes the resulting SystemStructure.ssd next to the extracted FMUs: that file is what
both engines run, unchanged.
"""
from dataclasses import dataclass, field
import math
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from . import scenario, ssp

ROOT = Path(__file__).resolve().parent.parent
MANOEUVRE_DIR = Path(__file__).resolve().parent / "manoeuvres"
DEFAULT_SSP = ROOT / "dist" / "ParkingManoeuvre.ssp"
DEFAULT_CONTROLLER = ROOT / "dist" / "ParkingController.fmu"
PLANT, CONTROLLER = "vehicle", "controller"
PLANT_SOURCE, CONTROLLER_SOURCE = "resources/Vehicle4WD.fmu", "resources/ParkingController.fmu"
# the interface contract between the two FMUs: (from, output, to, input)
CONNECTIONS = [(PLANT, "vehicle_speed", CONTROLLER, "vehicle_speed"),
               (PLANT, "position", CONTROLLER, "position"),
               (CONTROLLER, "throttle", PLANT, "throttle"),
               (CONTROLLER, "brake", PLANT, "brake"),
               (CONTROLLER, "gear", PLANT, "gear")]
# the manoeuvre the shipped SSP carries: the values it binds
SSP_MANOEUVRE = "parallel_park"
# recorded besides the connected variables, where the FMU has them
RECORDED = {PLANT: ("vehicle_speed_kmh", "engine_speed", "acceleration", "brake_torque", "brake_locked",
                    "throttle_effective", "engine_stalled"),
            CONTROLLER: ("done", "leg", "phase", "speed_reference", "position_target")}
# targets of issue 9
LEG_TOLERANCE_M = 0.05
ROLLBACK_LIMIT_M = 0.05
SPEED_MARGIN_KMH = 1.0
# how the metrics find the end of a leg in a trace (independent of the controller's internals)
REST_SPEED = 0.02       # m/s (the tire carcass rings for a while after the brake locks)
REST_TIME = 0.3         # s


class SilError(RuntimeError):
    """A co-simulation failed: an FMU refused a value or a step (message with the FMU's log)."""


# -- the system ---------------------------------------------------------------------------------
def _connectors(md, component):
    """Connectors of `component` (name, kind, type) for the connected variables, from its
    model description."""
    by_name = {v.name: v for v in md.modelVariables}
    names = [(b, "output") for a, b, _, _ in CONNECTIONS if a == component]
    names += [(d, "input") for _, _, c, d in CONNECTIONS if c == component]
    missing = [n for n, _ in names if n not in by_name]
    if missing:
        raise ValueError(f"{component}: the FMU has no variable {', '.join(missing)} (see the interface contract)")
    return [(n, kind, by_name[n].type) for n, kind in names]


def parking_system(plant_fmu, controller_fmu, manoeuvre=SSP_MANOEUVRE):
    """The SSP System of the parking manoeuvre: both FMUs, their connections, the parameter
    values and the experiment of `manoeuvre`."""
    from fmpy.model_description import read_model_description

    components = [ssp.Component(PLANT, PLANT_SOURCE, _connectors(read_model_description(str(plant_fmu)), PLANT)),
                  ssp.Component(CONTROLLER, CONTROLLER_SOURCE,
                                _connectors(read_model_description(str(controller_fmu)), CONTROLLER))]
    system = ssp.System("ParkingManoeuvre", components, list(CONNECTIONS))
    load_manoeuvre(manoeuvre).apply(system, {PLANT: plant_fmu, CONTROLLER: controller_fmu})
    return system


def build_ssp(dest=DEFAULT_SSP, plant_fmu=None, controller_fmu=DEFAULT_CONTROLLER, manoeuvre=SSP_MANOEUVRE):
    """Write the .ssp archive of the parking manoeuvre with the given FMUs."""
    plant_fmu = plant_fmu or ROOT / "dist" / "Vehicle4WD.fmu"
    system = parking_system(plant_fmu, controller_fmu, manoeuvre)
    return ssp.write_ssp(system, dest, {PLANT_SOURCE: plant_fmu, CONTROLLER_SOURCE: controller_fmu})


def ensure_ssp(path=DEFAULT_SSP):
    """The SSP to run; the default one (and its FMUs) is (re)built when missing or stale."""
    from . import simulation

    path = Path(path)
    if path == DEFAULT_SSP:
        plant = simulation.ensure_fmu()
        sources = [*simulation.SOURCES, *sorted(MANOEUVRE_DIR.glob("*.toml")), Path(__file__), Path(ssp.__file__)]
        newest = max(p.stat().st_mtime for p in sources)
        if not path.exists() or path.stat().st_mtime < newest:
            import build_fmu
            if not DEFAULT_CONTROLLER.exists() or DEFAULT_CONTROLLER.stat().st_mtime < newest:
                build_fmu.build_controller(DEFAULT_CONTROLLER)
            build_ssp(path, plant, DEFAULT_CONTROLLER)
            print(f"built {path}")
    if not path.exists():
        raise FileNotFoundError(f"SSP {path} not found")
    return path


# -- manoeuvres ---------------------------------------------------------------------------------
@dataclass
class Manoeuvre:
    name: str
    description: str
    stop_time: float
    step_size: float
    values: dict = field(default_factory=dict)     # component -> {name: value}

    def apply(self, system, fmus=None):
        """Set this manoeuvre's experiment and values in `system`; names are checked against the
        FMUs' model descriptions (`fmus`: component -> FMU file or folder), when given."""
        system.stop_time, system.step_size = self.stop_time, self.step_size
        for component, values in self.values.items():
            known = None
            if fmus is not None:
                from fmpy.model_description import read_model_description
                md = read_model_description(str(fmus[component]))
                known = {v.name: v for v in md.modelVariables}
            for name, value in values.items():
                if known is not None:
                    var = known.get(name)
                    if var is None or var.causality not in ("parameter", "input"):
                        raise ValueError(f"manoeuvre {self.name}: {component} has no parameter or input {name!r}")
                    if any(name == d for _, _, c, d in CONNECTIONS if c == component):
                        raise ValueError(f"manoeuvre {self.name}: {component}.{name} is connected, not a parameter")
                    comp = system.component(component)
                    comp.parameters[name] = (var.type, ssp._coerce(var.type, value))
                else:
                    system.set_parameter(component, name, value)


def load_manoeuvre(name_or_path):
    path, data = scenario.find_toml(name_or_path, MANOEUVRE_DIR, "manoeuvre")
    unknown = set(data) - {"description", "stop_time", "step_size", PLANT, CONTROLLER}
    if unknown:
        raise ValueError(f"{path}: unknown keys {', '.join(sorted(unknown))}")
    return Manoeuvre(path.stem, data.get("description", ""), float(data["stop_time"]),
                     float(data["step_size"]),
                     {c: dict(data.get(c, {})) for c in (PLANT, CONTROLLER) if data.get(c)})


def prepare(ssp_file, workdir, manoeuvre=None, step_size=None, values=None):
    """Extract `ssp_file` into `workdir`, apply the manoeuvre (and `values`: component ->
    {name: value}; `step_size`) to its system, write the resulting SystemStructure.ssd there;
    returns its path."""
    ssd = ssp.extract(ssp_file, workdir)
    system = ssp.read_ssd(ssd)
    fmus = {c.name: ssd.parent / c.source for c in system.components}
    if manoeuvre is not None:
        manoeuvre.apply(system, fmus)
    if values:
        Manoeuvre("override", "", system.stop_time, system.step_size, values).apply(system, fmus)
    if step_size is not None:
        system.step_size = float(step_size)
    ssd.write_text(ssp.ssd_text(system))
    return ssd


# -- results ------------------------------------------------------------------------------------
@dataclass
class Result:
    engine: str
    columns: dict                 # name -> np.array, "time" first; one row after each step
    step_size: float
    timing: dict = field(default_factory=dict)   # FMU or "step" -> np.array of seconds per step
    wall_time: float = 0.0
    real_time: bool = False

    def __getitem__(self, name):
        return self.columns[name]


def _step_ns(step_size):
    ns = round(step_size * 1e9)
    if ns <= 0 or abs(ns - step_size * 1e9) > 1e-3:
        raise ValueError(f"step size {step_size!r} s is not a whole number of nanoseconds")
    return ns


def _recorded(system, md_by_component):
    """[(column, component, variable name)] recorded by both engines."""
    cols = []
    for comp in (PLANT, CONTROLLER):
        names = {v.name for v in md_by_component[comp].modelVariables}
        own = [b for a, b, _, _ in CONNECTIONS if a == comp] + [n for n in RECORDED[comp] if n in names]
        cols += [(n, comp, n) for n in own]
    return cols


# -- the fmpy master ----------------------------------------------------------------------------
class FmpyMaster:
    """The SSP system on fmpy's FMU2Slave, with libcosim's fixed-step (Jacobi) scheme. The
    instances can be reset and run again (sweeps)."""

    def __init__(self, ssd_path):
        import fmpy
        from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
        from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE
        from fmpy.model_description import read_model_description
        from fmpy import calloc, free

        self.ssd = Path(ssd_path)
        self.system = ssp.read_ssd(self.ssd)
        self.messages = []

        def logger(_env, instance, status, _category, message):
            self.messages.append(f"{instance.decode(errors='replace')}: {message.decode(errors='replace')}")

        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:            # fmpy's C proxy formats printf-style messages (native FMUs log with %s)
            from ctypes import byref
            from fmpy.logging import addLoggerProxy
            addLoggerProxy(byref(self._callbacks))
        except Exception:
            pass
        self.slaves, self.md, self._dirs = {}, {}, []
        for comp in self.system.components:
            unzip = fmpy.extract(str(self.ssd.parent / comp.source))
            self._dirs.append(unzip)
            md = read_model_description(unzip)
            slave = FMU2Slave(guid=md.guid, unzipDirectory=unzip,
                              modelIdentifier=md.coSimulation.modelIdentifier, instanceName=comp.name)
            slave.instantiate(callbacks=self._callbacks, loggingOn=True)
            self.slaves[comp.name], self.md[comp.name] = slave, md
        self.vars = {c: {v.name: v for v in md.modelVariables} for c, md in self.md.items()}
        self._used = False

    # typed access by (component, name)
    def _get(self, comp, name):
        v = self.vars[comp][name]
        s = self.slaves[comp]
        if v.type == "Real":
            return s.getReal([v.valueReference])[0]
        if v.type == "Integer":
            return s.getInteger([v.valueReference])[0]
        return s.getBoolean([v.valueReference])[0]

    def _set(self, comp, name, value):
        v = self.vars[comp][name]
        s = self.slaves[comp]
        if v.type == "Real":
            s.setReal([v.valueReference], [float(value)])
        elif v.type == "Integer":
            s.setInteger([v.valueReference], [int(value)])
        else:
            s.setBoolean([v.valueReference], [bool(value)])

    def _fail(self, what, e):
        raise SilError(f"{what}: {e}; " + "; ".join(self.messages)) from e

    def run(self, real_time=False, record_timing=True, values=None):
        """One run of the system's experiment; `values` ({component: {name: value}}) override
        the SSD's parameter values for this run (sweeps)."""
        system = self.system
        h_ns = _step_ns(system.step_size)
        h = h_ns / 1e9
        n_steps = int(round((system.stop_time - system.start_time) / h))
        t0_ns = round(system.start_time * 1e9)
        if self._used:
            for s in self.slaves.values():
                s.reset()
        self._used = True
        self.messages.clear()
        names = list(self.slaves)
        columns = _recorded(system, self.md)
        data = np.zeros((n_steps, len(columns)))
        timing = {n: np.zeros(n_steps) for n in names}
        timing["whole step"] = np.zeros(n_steps)
        staged = {n: {} for n in names}          # inputs set at the next set_variables
        readers, position = self._readers(columns)
        clock = time.perf_counter
        try:
            for comp in system.components:
                self.slaves[comp.name].setupExperiment(startTime=system.start_time)
                self.slaves[comp.name].enterInitializationMode()
            for comp in system.components:                    # parameter values of the SSD
                bound = {name: value for name, (_, value) in comp.parameters.items()}
                bound.update((values or {}).get(comp.name, {}))
                for name, value in bound.items():
                    self._set(comp.name, name, value)
            for _ in names:                                   # libcosim's initialization iterations
                outputs = self._exchange_outputs(staged)
                self._transfer(outputs, staged)
            for n in names:
                self.slaves[n].exitInitializationMode()
        except Exception as e:
            self._fail("initialization", e)
        wall0 = clock()
        for k in range(n_steps):
            t = (t0_ns + k * h_ns) / 1e9
            dt = (t0_ns + (k + 1) * h_ns) / 1e9 - t        # libcosim's to_double_duration
            step_start = clock()
            for n in names:                                   # Jacobi: all from the same inputs
                c0 = clock()
                try:
                    for name, value in staged[n].items():
                        self._set(n, name, value)
                    self.slaves[n].doStep(currentCommunicationPoint=t, communicationStepSize=dt)
                except Exception as e:
                    self._fail(f"{n}: step from t = {t:g} s", e)
                timing[n][k] = clock() - c0
            try:
                for getter, vrs, index in readers:        # recorded values, one call per type
                    data[k, index] = getter(vrs)
            except Exception as e:
                self._fail(f"outputs after t = {t:g} s", e)
            for a, b, c, d in CONNECTIONS:
                staged[c][d] = data[k, position[(a, b)]]
            timing["whole step"][k] = clock() - step_start
            if real_time:
                delay = wall0 + (k + 1) * h - clock()
                if delay > 0:
                    time.sleep(delay)
        wall = clock() - wall0
        cols = {"time": (t0_ns + np.arange(1, n_steps + 1) * h_ns) / 1e9}
        cols.update({name: data[:, j] for j, (name, _, _) in enumerate(columns)})
        return Result("fmpy", cols, h, timing if record_timing else {}, wall, real_time)

    def _readers(self, columns):
        """[(get function, value references, column indices)] per component and type, and the
        column of each (component, variable)."""
        groups = {}
        for j, (_, comp, name) in enumerate(columns):
            v = self.vars[comp][name]
            groups.setdefault((comp, v.type), ([], []))
            groups[(comp, v.type)][0].append(v.valueReference)
            groups[(comp, v.type)][1].append(j)
        getters = {"Real": "getReal", "Integer": "getInteger", "Boolean": "getBoolean"}
        readers = [(getattr(self.slaves[comp], getters[type_]), vrs, np.array(index))
                   for (comp, type_), (vrs, index) in groups.items()]
        return readers, {(comp, name): j for j, (_, comp, name) in enumerate(columns)}

    def _exchange_outputs(self, staged):
        """Apply the staged inputs, then read every connected output."""
        for n, values in staged.items():
            for name, value in values.items():
                self._set(n, name, value)
        return {n: {b: self._get(a, b) for a, b, _, _ in CONNECTIONS if a == n} for n in self.slaves}

    @staticmethod
    def _transfer(outputs, staged):
        for a, b, c, d in CONNECTIONS:
            staged[c][d] = outputs[a][b]

    def close(self):
        for s in self.slaves.values():
            try:
                s.terminate()
            except Exception:
                pass
            s.freeInstance()
        for d in self._dirs:
            shutil.rmtree(d, ignore_errors=True)


def run_fmpy(ssd_path, real_time=False):
    master = FmpyMaster(ssd_path)
    try:
        return master.run(real_time=real_time)
    finally:
        master.close()


# -- libcosim -----------------------------------------------------------------------------------
def run_libcosim(ssd_path, real_time=False):
    """The same SystemStructure.ssd in libcosim (libcosimpy), fixed-step algorithm, stepped from
    Python: records the last values after each step and the wall time of each execution step
    (libcosim does not expose the time of each FMU)."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from fmpy.model_description import read_model_description

    ssd_path = Path(ssd_path)
    system = ssp.read_ssd(ssd_path)
    h_ns = _step_ns(system.step_size)
    n_steps = int(round((system.stop_time - system.start_time) / (h_ns / 1e9)))
    md = {c.name: read_model_description(str(ssd_path.parent / c.source)) for c in system.components}
    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_ssp_file(str(ssd_path.parent))
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    if real_time:          # libcosim paces simulate_until, not single steps: see run_libcosim_paced
        raise ValueError("run_libcosim steps from Python; use run_libcosim_paced for libcosim's real-time mode")
    index = {c.name: execution.slave_index_from_instance_name(c.name) for c in system.components}
    columns = _recorded(system, md)
    groups = {}                                  # (component, type) -> [(column index, vr)]
    for j, (_, comp, name) in enumerate(columns):
        var = next(v for v in md[comp].modelVariables if v.name == name)
        groups.setdefault((comp, var.type), []).append((j, var.valueReference))
    readers = {"Real": observer.last_real_values, "Integer": observer.last_integer_values,
               "Boolean": observer.last_boolean_values}
    data = np.zeros((n_steps, len(columns)))
    step_time = np.zeros(n_steps)
    clock = time.perf_counter
    wall0 = clock()
    for k in range(n_steps):
        c0 = clock()
        if not execution.step():
            raise SilError(f"libcosim: step {k + 1} (from t = {k * h_ns / 1e9:g} s) failed: "
                           f"{execution.status()}")
        step_time[k] = clock() - c0
        for (comp, type_), items in groups.items():
            values = readers[type_](index[comp], [vr for _, vr in items])
            for (j, _), value in zip(items, values):
                data[k, j] = value
    wall = clock() - wall0
    cols = {"time": (round(system.start_time * 1e9) + np.arange(1, n_steps + 1) * h_ns) / 1e9}
    cols.update({name: data[:, j] for j, (name, _, _) in enumerate(columns)})
    return Result("libcosim", cols, h_ns / 1e9, {"whole step": step_time}, wall, real_time)


def run_libcosim_paced(ssd_path):
    """libcosim's own real-time mode: the whole experiment in one simulate_until, paced by
    libcosim to the wall clock. Returns (wall time / simulated time, libcosim's real-time factor)."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    system = ssp.read_ssd(ssd_path)
    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_ssp_file(str(Path(ssd_path).parent))
    execution.real_time_simulation_enabled(True)
    stop_ns = round(system.stop_time * 1e9)
    wall0 = time.perf_counter()
    if not execution.simulate_until(stop_ns):
        raise SilError(f"libcosim: the real-time run failed: {execution.status()}")
    wall = time.perf_counter() - wall0
    return wall / (system.stop_time - system.start_time), execution.status().real_time_factor


ENGINES = {"fmpy": run_fmpy, "libcosim": run_libcosim}


# -- metrics ------------------------------------------------------------------------------------
def legs_of(ssd_path, overrides=None):
    """(signed leg lengths, cruise speed) the system's controller is given: `overrides`
    (controller name -> value, e.g. a sweep point's), else the bound values, else the FMU's
    defaults; the legs end at the first 0."""
    from fmpy.model_description import read_model_description

    ssd_path = Path(ssd_path)
    system = ssp.read_ssd(ssd_path)
    comp = system.component(CONTROLLER)
    md = read_model_description(str(ssd_path.parent / comp.source))
    start = {v.name: v.start for v in md.modelVariables}
    overrides = overrides or {}

    def value(name, default):
        if name in overrides:
            return float(overrides[name])
        return float(comp.parameters[name][1]) if name in comp.parameters else float(start.get(name) or default)

    legs = []
    for i in range(1, 5):
        d = value(f"leg_{i}_distance", 0.0)
        if d == 0.0:
            break
        legs.append(d)
    return legs, value("cruise_speed", 5.0)


def leg_ends(result, legs):
    """Index of the end of each leg in a trace (None: not ended), from the interface signals
    only, so that any controller is measured alike: before a leg of the other direction, the leg
    ends when the gear output first selects that direction; the last leg ends when `done` first
    turns true; between two legs of the same direction, at the first rest of REST_TIME after the
    vehicle covered half the leg."""
    t, x, v = result["time"], result["position"], result["vehicle_speed"]
    gear, done = result["gear"], result["done"] > 0.5
    rest_steps = max(1, int(round(REST_TIME / result.step_size)))
    at_rest = np.abs(v) < REST_SPEED
    ends, start = [], 0
    for k, d in enumerate(legs):
        s = math.copysign(1.0, d)
        end = None
        if k == len(legs) - 1:
            hits = np.nonzero(done[start:])[0]
            end = start + hits[0] if len(hits) else None
        elif math.copysign(1.0, legs[k + 1]) != s:
            engaged = np.nonzero(gear[start:] == s)[0]
            first = start + engaged[0] if len(engaged) else len(t)
            hits = np.nonzero(gear[first:] == -s)[0]
            end = first + hits[0] - 1 if len(hits) else None
        else:
            moved = s * (x - x[start]) >= 0.5 * abs(d)
            run = 0
            for i in range(start, len(t)):
                run = run + 1 if at_rest[i] else 0
                if run >= rest_steps and moved[i - run + 1]:
                    end = i
                    break
        ends.append(end)
        if end is None:
            ends += [None] * (len(legs) - k - 1)
            break
        start = end
    return ends


def metrics(result, legs, cruise_kmh):
    """Per-leg final error (position at the leg's end, see leg_ends, less the leg's target;
    targets are cumulative from the first position) and roll-back (largest travel against the
    leg's direction from where it started), peak speed, time to complete (`done`), peak jerk
    (difference quotient of the plant's acceleration over a communication step), and whether
    the targets are met (every leg ends at rest within LEG_TOLERANCE_M, no roll-back over
    ROLLBACK_LIMIT_M, speed <= cruise + SPEED_MARGIN_KMH, done)."""
    t, x, v = result["time"], result["position"], result["vehicle_speed"]
    h = result.step_size
    origin = x[0]
    targets = origin + np.cumsum(legs)
    rows, start = [], 0
    for k, (d, end) in enumerate(zip(legs, leg_ends(result, legs))):
        s = math.copysign(1.0, d)
        stop = end if end is not None else len(t) - 1
        rollback = float(max(0.0, np.max(-s * (x[start:stop + 1] - x[start])))) if start <= stop else math.nan
        rows.append({"leg": k + 1, "distance_m": d, "target_m": float(targets[k]),
                     "final_error_m": float(x[end] - targets[k]) if end is not None else math.nan,
                     "rollback_m": rollback,
                     "end_time_s": float(t[end]) if end is not None else math.nan,
                     "end_speed_m_s": float(v[end]) if end is not None else math.nan})
        start = end if end is not None else len(t)
    done = np.nonzero(result["done"] > 0.5)[0] if "done" in result.columns else []
    jerk = np.diff(result["acceleration"]) / h if "acceleration" in result.columns else np.array([0.0])
    peak = float(np.max(np.abs(v)) * 3.6)
    out = {"legs": rows, "peak_speed_kmh": peak, "cruise_speed_kmh": cruise_kmh,
           "time_to_complete_s": float(t[done[0]]) if len(done) else math.nan,
           "peak_jerk_m_s3": float(np.max(np.abs(jerk)))}
    ok = all(abs(r["final_error_m"]) <= LEG_TOLERANCE_M for r in rows)   # nan compares False
    ok &= all(r["rollback_m"] <= ROLLBACK_LIMIT_M and abs(r["end_speed_m_s"]) < REST_SPEED for r in rows)
    ok &= peak <= cruise_kmh + SPEED_MARGIN_KMH and len(done) > 0
    out["success"] = bool(ok)
    return out


def summary_text(name, engine, m, result):
    lines = [f"{name} ({engine}, step {result.step_size * 1e3:g} ms{', real time' if result.real_time else ''})",
             f"{'leg':>4}{'distance':>10}{'target':>9}{'error':>9}{'roll-back':>11}{'ends at':>9}",
             f"{'':>4}{'[m]':>10}{'[m]':>9}{'[cm]':>9}{'[cm]':>11}{'[s]':>9}"]
    for r in m["legs"]:
        lines.append(f"{r['leg']:>4}{r['distance_m']:>10.2f}{r['target_m']:>9.3f}{100 * r['final_error_m']:>9.2f}"
                     f"{100 * r['rollback_m']:>11.2f}{r['end_time_s']:>9.2f}")
    lines += [f"peak speed        {m['peak_speed_kmh']:.2f} km/h (limit {m['cruise_speed_kmh'] + SPEED_MARGIN_KMH:g})",
              f"time to complete  {m['time_to_complete_s']:.2f} s",
              f"peak jerk         {m['peak_jerk_m_s3']:.1f} m/s^3",
              f"targets (each leg within {100 * LEG_TOLERANCE_M:g} cm, roll-back <= {100 * ROLLBACK_LIMIT_M:g} cm, "
              f"speed <= cruise + {SPEED_MARGIN_KMH:g} km/h): {'MET' if m['success'] else 'NOT MET'}"]
    return "\n".join(lines)


def compare(a, b):
    """Largest relative difference of the columns both results have (scaled by each column's
    largest magnitude)."""
    worst = 0.0
    for name in a.columns:
        if name in b.columns:
            scale = max(np.max(np.abs(a[name])), 1e-300)
            worst = max(worst, float(np.max(np.abs(a[name] - b[name])) / scale))
    return worst


# -- real time ----------------------------------------------------------------------------------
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


def run_real_time(ssp_file, manoeuvre, engine, steps, workdir):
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
        ssd = prepare(ssp_file, Path(workdir) / f"rt_{engine}_{h:g}", manoeuvre, step_size=h)
        result = ENGINES[engine](ssd, real_time=engine == "fmpy")
        sim = result["time"][-1] - result["time"][0] + h
        report = {"engine": engine, "step": h, "result": result, "wall_over_sim": result.wall_time / sim,
                  "stats": {part: timing_stats(sec, h) for part, sec in result.timing.items()}}
        if engine == "libcosim":
            report["wall_over_sim"], report["libcosim_rtf"] = run_libcosim_paced(ssd)
        reports.append(report)
    return reports


# -- the command --------------------------------------------------------------------------------
def write_csv(result, path):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    names = list(result.columns)
    np.savetxt(path, np.column_stack([result[n] for n in names]), delimiter=",", header=",".join(names),
               comments="", fmt="%.17g")
    return path


def run(name, engine="fmpy", ssp_file=None, out="out", real_time=False, rt_steps=(0.01, 0.001)):
    """`python -m test_harness sil NAME`: run, print the summary, write CSV, figures, summary."""
    import json

    from . import sil_figures

    manoeuvre = load_manoeuvre(name)
    ssp_file = ensure_ssp(ssp_file or DEFAULT_SSP)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="vehicle4wd_sil_") as work:
        ssd = prepare(ssp_file, Path(work) / "system", manoeuvre)
        shutil.copy(ssd, out / f"{manoeuvre.name}.ssd")
        legs, cruise = legs_of(ssd)
        result = ENGINES[engine](ssd)
        m = metrics(result, legs, cruise)
        text = summary_text(manoeuvre.name, engine, m, result)
        written = [write_csv(result, out / f"{manoeuvre.name}_{engine}.csv"),
                   *sil_figures.write(result, m, manoeuvre.name, out)]
        if real_time:
            reports = run_real_time(ssp_file, manoeuvre, engine, rt_steps, work)
            text += "\n\nreal time, compute time per step (budget = the step):\n" + realtime_text(reports)
            written.append(sil_figures.write_timing(reports, manoeuvre.name, out))
            m["real_time"] = [{k: r[k] for k in r if k != "result"} for r in reports]
    print(text)
    (out / f"{manoeuvre.name}_summary.txt").write_text(text + "\n")
    (out / f"{manoeuvre.name}_summary.json").write_text(json.dumps(m, indent=1))
    for p in written + [out / f"{manoeuvre.name}_summary.txt"]:
        print(f"wrote {p}")
    return m
