"""The fmpy master of the SSP system (FmpyMaster), and the result both engines return.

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
"""
from dataclasses import dataclass, field
import shutil
import time
import warnings
from pathlib import Path

import numpy as np

from vehicle4wd_build import ssp

from .faults import Injector
from .system import CONTROLLER, PLANT

# recorded besides the connected variables, where the FMU has them
# (the metrics need the plant's true position and vehicle_speed, whatever the controller reads)
RECORDED = {PLANT: ("position", "vehicle_speed", "vehicle_speed_kmh", "engine_speed", "acceleration", "brake_torque",
                    "brake_locked", "throttle_effective", "engine_stalled", "gear_engaged", "brake_applied",
                    "parking_brake_engaged", "x_position", "y_position", "yaw", "steering_angle_measured"),
            CONTROLLER: ("throttle", "brake", "gear", "parking_brake", "done", "fault", "leg", "phase",
                         "speed_reference", "position_target", "position_estimate", "speed_estimate",
                         "steering_angle", "x_estimate", "y_estimate", "yaw_estimate", "lateral_deviation",
                         "heading_deviation", "moves")}


SETTLED_SPEED = 1e-3   # m/s: at rest, for `settle`


class SilError(RuntimeError):
    """A co-simulation failed: an FMU refused a value or a step (message with the FMU's log)."""


class SilWarning(UserWarning):
    """A system that runs, but not alike in every engine (e.g. an output set only in
    fmi2ExitInitializationMode)."""


@dataclass
class Result:
    engine: str
    columns: dict                 # name -> np.array, "time" first; one row after each step
    step_size: float
    timing: dict = field(default_factory=dict)   # FMU or "step" -> np.array of seconds per step
    wall_time: float = 0.0
    real_time: bool = False
    warnings: list = field(default_factory=list)  # SilWarning texts of the run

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
        own = [b for a, b, _, _ in system.connections if a == comp] + [n for n in RECORDED[comp] if n in names]
        cols += [(n, comp, n) for n in dict.fromkeys(own)]
    return cols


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

    def run(self, real_time=False, record_timing=True, values=None, events=(), faults=(), settle=None):
        """One run of the system's experiment; `values` ({component: {name: value}}) override
        the SSD's parameter values for this run (sweeps); `events` [(time, component, name,
        value)] set an unconnected input at the first communication point >= time, after the
        staged inputs and before that step (the plant's fault inputs); `faults` [faults.SignalFault]
        corrupt connected signals on their way (faults.py), at every exchange from their time on.
        `settle` [s]: end the run early once it has been settled that long, the controller's
        `fault` or `done` set, the plant's parking brake engaged and its vehicle_speed below
        SETTLED_SPEED, after the last event and fault (a latched safe state or a parked car: what
        follows cannot change; campaigns)."""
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
        pending = sorted(events, key=lambda e: e[0])
        injector = Injector(faults, system.connections, self.vars)
        self.warnings = []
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
                self._transfer(outputs, staged, injector, system.start_time)
            for n in names:
                self.slaves[n].exitInitializationMode()
            self._check_initial_outputs(outputs)
        except Exception as e:
            self._fail("initialization", e)
        wall0 = clock()
        applied = set()
        settled, settle_steps = 0, None if settle is None else max(1, int(round(settle / h)))
        # only once every event and fault has struck (and a fault of limited duration ended)
        last_change = max([e[0] for e in events] + [f.time + (f.duration if f.duration < float("inf") else 0.0)
                                                    for f in faults] + [system.start_time])
        watch = None
        if settle_steps is not None:
            index = {(comp, name): j for j, (_, comp, name) in enumerate(columns)}
            watch = [index[(CONTROLLER, "fault")], index[(CONTROLLER, "done")],
                     index[(PLANT, "parking_brake_engaged")], index[(PLANT, "vehicle_speed")]]
        for k in range(n_steps):
            t = (t0_ns + k * h_ns) / 1e9
            dt = (t0_ns + (k + 1) * h_ns) / 1e9 - t        # libcosim's to_double_duration
            step_start = clock()
            for n in names:                                   # Jacobi: all from the same inputs
                c0 = clock()
                try:
                    for name, value in staged[n].items():
                        self._set(n, name, value)
                    for when, comp, name, value in pending:
                        if comp == n and when <= t + 1e-12 and (when, comp, name, value) not in applied:
                            self._set(n, name, value)
                            applied.add((when, comp, name, value))
                    self.slaves[n].doStep(currentCommunicationPoint=t, communicationStepSize=dt)
                except Exception as e:
                    self._fail(f"{n}: step from t = {t:g} s", e)
                timing[n][k] = clock() - c0
            try:
                for getter, vrs, index in readers:        # recorded values, one call per type
                    data[k, index] = getter(vrs)
            except Exception as e:
                self._fail(f"outputs after t = {t:g} s", e)
            t_next = (t0_ns + (k + 1) * h_ns) / 1e9
            for a, b, c, d in system.connections:
                value = data[k, position[(a, b)]]
                staged[c][d] = injector.deliver(c, d, t_next, value) if injector else value
            timing["whole step"][k] = clock() - step_start
            if watch is not None:
                f, d, epb, v = data[k, watch]
                settled = settled + 1 if (f or d) and epb and abs(v) < SETTLED_SPEED and t_next > last_change else 0
                if settled >= settle_steps:
                    n_steps = k + 1
                    data, timing = data[:n_steps], {n: a[:n_steps] for n, a in timing.items()}
                    break
            if real_time:
                delay = wall0 + (k + 1) * h - clock()
                if delay > 0:
                    time.sleep(delay)
        wall = clock() - wall0
        cols = {"time": (t0_ns + np.arange(1, n_steps + 1) * h_ns) / 1e9}
        cols.update({name: data[:, j] for j, (name, _, _) in enumerate(columns)})
        return Result("fmpy", cols, h, timing if record_timing else {}, wall, real_time, list(self.warnings))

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
        return {n: {b: self._get(a, b) for a, b, _, _ in self.system.connections if a == n} for n in self.slaves}

    def _transfer(self, outputs, staged, injector=None, t=0.0):
        for a, b, c, d in self.system.connections:
            staged[c][d] = injector.deliver(c, d, t, outputs[a][b]) if injector else outputs[a][b]

    def _check_initial_outputs(self, outputs):
        """Warn of a connected output that changed in fmi2ExitInitializationMode: this master
        passes on the values of the initialization exchange, libcosim the ones it reads after
        exit-initialization, so the two engines would differ from the first step."""
        for comp, values in outputs.items():
            for name, value in values.items():
                after = self._get(comp, name)
                if after != value:
                    text = (f"{comp}.{name} changed in fmi2ExitInitializationMode ({value!r} -> {after!r}): "
                            "an output must have its value before the end of initialization (the engines "
                            "disagree on which value the first step gets)")
                    self.warnings.append(text)
                    warnings.warn(text, SilWarning, stacklevel=3)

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
