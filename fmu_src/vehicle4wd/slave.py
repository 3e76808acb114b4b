"""FMI 2.0 co-simulation adapter of the Vehicle4WD model (pythonfmu 0.7.0).

A thin layer over `parameters` (the variable table) and `model.Simulator` / `kernel` (the
physics). `fmu_src/vehicle4wd_slave.py` only imports the class from here: pythonfmu's binary
re-executes the slave script's source at every fmi2Instantiate and keeps every class it defines,
so the script defines none (see its docstring; pythonfmu's own leak per instance remains, see the
README).

Contract (every call a master can make): the rules of vehicle4wd_fmi_access.TableSlave, shared with the
parking controller's adapter (no callback raises; a refused call is logged, fmi2Error through the
FMU's loader, and reported once by the next fmi2DoStep; a bad value stays refused until a valid one
is set; a write to an output, to a fixed parameter after initialization or after fmi2Terminate is
reported once; getters answer a refused value reference with NaN / 0 / false / ""), and:
- fmi2DoStep takes a finite communication step 0 < h <= MAX_COMMUNICATION_STEP from the FMU's
  current time (the start time of fmi2SetupExperiment, then the end of the last step); anything
  else is refused before any work, and the instance continues. A step that fails in the physics
  (non-finite state, load loop without convergence, the integrator's bound of
  MAX_STEPS_PER_ADVANCE internal steps) returns fmi2Discard with the message; both backends then
  keep their last good state, so the master may retry (e.g. with a shorter step). A step that
  ends with a non-finite output (never seen; checked all the same) leaves the simulator
  untrustworthy: later steps are refused until an FMU state is restored or the instance reset.
- FMI modes are tracked (instantiated -> initialization -> step -> terminated): a call outside
  its modes is refused. fmi2Reset is handled by pythonfmu, which builds a fresh instance.
- An FMU state restored by fmi2SetFMUstate is validated like set values (format and build, every
  value by check_value, the parameters by the model, the simulator's state by its backend); a
  bad one is refused with a message and the instance keeps its current state.
"""
import copy
import json
import math
import operator

from pythonfmu import Boolean, Fmi2Causality, Fmi2Variability, Integer, Real
from pythonfmu.default_experiment import DefaultExperiment
from vehicle4wd_fmi_access import (INITIALIZATION, INSTANTIATED, MAX_COMMUNICATION_STEP, MAX_START_TIME,  # noqa: F401
                                   STEP, TERMINATED, TableSlave, typed)

from . import kernel, state_check
from .integrator import IntegrationError
from .model import PhysicsError, Simulator, Vehicle4WDModel
from .limits import check_parameters
from .parameters import (BOOLEAN, INPUT, INPUT_NAMES, INPUTS, INTEGER, OUTPUT, OUTPUTS, PARAMETER,
                         PARAMETERS, REAL, VARIABLES, check_value)

# The name of this package: "vehicle4wd" in the checkout, "vehicle4wd_<hash of the sources>" in
# an FMU (build_fmu.py), so an FMU always runs its own code and its states name their build.
BUILD = __package__
# one reference to the slave script's globals per execution of the script (vehicle4wd_slave.py):
# pythonfmu 0.7.0 releases one it never took at every fmi2Instantiate (8 bytes per instance)
PYTHONFMU_GLOBALS_REFERENCES = []
STATE_FORMAT = 3

# value reference = index in parameters.VARIABLES (the order in which they are registered)
_BY_VR = dict(enumerate(VARIABLES))
_OUTPUT_INDEX = {v.name: i for i, v in enumerate(OUTPUTS)}
_SETTABLE = PARAMETERS + INPUTS
_TYPES = {REAL: Real, INTEGER: Integer, BOOLEAN: Boolean}
_CAUSALITY = {PARAMETER: Fmi2Causality.parameter, INPUT: Fmi2Causality.input,
              OUTPUT: Fmi2Causality.output}
_CONVERT = {REAL: float, INTEGER: int, BOOLEAN: bool, "String": str}
# The per-step fast paths (a master sets the inputs and reads the outputs at every step):
# output value reference -> index in the output vector, per type; input value reference ->
# (name, min, max, Python type of a valid value) for the range check of parameters.check_value
_OUTPUT_BY_VR = {t: {vr: _OUTPUT_INDEX[v.name] for vr, v in _BY_VR.items() if v.causality == OUTPUT and v.type == t}
                 for t in (REAL, INTEGER, BOOLEAN)}
_INPUT_VALUES = operator.itemgetter(*INPUT_NAMES)
_INPUT_BY_VR = {vr: (v.name, v.min, v.max, float if v.type == REAL else int) if v.type != BOOLEAN else
                (v.name, False, True, bool) for vr, v in _BY_VR.items() if v.causality == INPUT}
_STATE_KEYS = {"format", "build", "mode", "start_time", "values", "errors", "pending", "discarded",
               "init_error", "failed", "outputs", "sim"}
_STEP_ERRORS = (PhysicsError, IntegrationError, ValueError, ZeroDivisionError, OverflowError)


def _variability(var):
    if var.causality == PARAMETER:
        return Fmi2Variability.fixed
    return Fmi2Variability.discrete if var.type in (BOOLEAN, INTEGER) else Fmi2Variability.continuous


def _unused(*_args):
    """Getter/setter handed to pythonfmu's register_variable: this class overrides every method
    that would call them. (Left to pythonfmu, they would be closures over the instance: a
    reference cycle per variable.)"""
    return None


class StateError(ValueError):
    """A malformed or foreign FMU state."""


class Vehicle4WD(TableSlave):
    author = "Vehicle4WD developers"
    description = "Longitudinal model of a road vehicle with four-wheel traction (4WD)"
    version = "0.1.0"
    license = "MIT"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=10.0, step_size=0.01)
    TABLE = VARIABLES
    _by_vr = _BY_VR
    CHECK_VALUE = staticmethod(check_value)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._values = {v.name: v.start for v in _SETTABLE}
        self._init_error = None      # message of a failed initialization
        self._failed = None          # message of a step that failed in the physics
        self._sim = None
        self._outputs = None         # output values in the order of OUTPUTS
        for var in VARIABLES:
            self.register_variable(_TYPES[var.type](
                var.name, causality=_CAUSALITY[var.causality], variability=_variability(var),
                description=var.description, getter=_unused, setter=_unused))

    # -- value access (vehicle4wd_fmi_access.TableSlave), with the per-step fast paths ---------------------
    def _get(self, fmi_name, type_, vrs):
        outputs, index = self._outputs, _OUTPUT_BY_VR.get(type_)
        if outputs is not None and index is not None:
            try:                                # fast path: outputs only
                convert = _CONVERT[type_]
                return [convert(outputs[index[vr]]) for vr in vrs]
            except (KeyError, TypeError):       # not only outputs of this type: the general path
                pass
        return super()._get(fmi_name, type_, vrs)

    def _value_of(self, var):
        if var.causality != OUTPUT:
            return self._values[var.name]
        if self._outputs is None:       # before initialization: the outputs of the start values
            self._build()               # sets them (zeros for unrunnable start values)
        return self._outputs[_OUTPUT_INDEX[var.name]]

    def _set(self, fmi_name, type_, vrs, values):
        try:
            if len(vrs) != len(values):
                return self._refuse_call(f"{fmi_name}: {len(vrs)} value references, {len(values)} values")
            stepping = self._mode == STEP
            for vr, value in zip(vrs, values):
                fast = _INPUT_BY_VR.get(vr) if stepping else None
                if fast is not None and type(value) is fast[3] and fast[1] <= value <= fast[2]:
                    self._values[fast[0]] = value       # fast path: a valid input while stepping
                    if self._errors:
                        self._errors.pop(fast[0], None)
                    continue
                self._set_one(fmi_name, type_, vr, value)
        except Exception as e:     # never raise into pythonfmu
            self._refuse_call(f"{fmi_name} failed: {e!r}")

    def _store(self, var, value):
        self._values[var.name] = value
        if self._mode != STEP:
            self._outputs = None         # start outputs follow the start values (parameters and inputs)

    def _current_time(self):
        """The simulator's time; the start time when there is none (terminated before, or after a
        refused, initialization), as the native FMU."""
        return self._sim.time if self._sim is not None else self._start_time

    # -- life cycle ------------------------------------------------------------------------------
    def exit_initialization_mode(self):
        try:
            if not self._in_mode("fmi2ExitInitializationMode", INITIALIZATION):
                return
            self._mode = STEP
            self._sim = self._build()
            if self._init_error:
                self._error(self._init_error)
            elif self._values["use_compiled_kernel"] and self._sim.backend != "compiled":
                self.log("no compiled kernel for this platform: running the Python implementation")
        except Exception as e:
            self._sim, self._init_error = None, f"initialization failed: {e!r}"
            self._error(self._init_error)

    def _build(self):
        """A simulator at the start time built from the current start values, or None (with
        _init_error set) if they are inconsistent."""
        params = {v.name: self._values[v.name] for v in PARAMETERS}
        try:
            problem = check_parameters(params)
            if problem:
                raise ValueError(problem)
            model = Vehicle4WDModel(**params)
            model.set_inputs(*self._inputs())
            sim = kernel.make_simulator(model, compiled=self._values["use_compiled_kernel"],
                                        start_time=self._start_time)
        except (ValueError, PhysicsError, IntegrationError, ZeroDivisionError, OverflowError) as e:
            self._init_error = f"invalid parameters: {e}"
            self._outputs = [0.0] * len(OUTPUTS)
            return None
        self._init_error = None
        self._outputs = list(sim.output_vector)
        return sim

    def _inputs(self):
        """Input values in the order of parameters.INPUTS."""
        return _INPUT_VALUES(self._values)

    # -- fmi2DoStep ----------------------------------------------------------------------------
    def _blocking_problems(self):
        return [m for m in (self._init_error, self._failed) if m]

    def _take_step(self, current_time, step_size):
        sim = self._sim
        try:
            sim.set_inputs(*self._inputs())
            sim.advance_to(current_time + step_size)   # on failure the simulator keeps its state
        except _STEP_ERRORS as e:
            self._error(f"step from t = {current_time!r} failed in the physics: {e}")
            return False
        outputs = sim.output_vector[:]         # a copy: the compiled kernel's buffer is live
        total = sum(outputs)                   # finite unless an output is not (or they overflow)
        bad = [v.name for v, x in zip(OUTPUTS, outputs) if not math.isfinite(x)] if total - total else None
        if bad:          # the simulator has moved on: no later step can be trusted
            self._failed = (f"the step from t = {current_time!r} gave non-finite outputs {bad} "
                            "(restore an FMU state or reset the instance to continue)")
            self._error(self._failed)
            return False
        self._outputs = outputs
        return True

    # -- FMU state (fmi2GetFMUstate / SetFMUstate / (De)SerializeFMUstate) ----------------------
    def _get_fmu_state(self):
        try:
            return copy.deepcopy({
                "format": STATE_FORMAT, "build": BUILD, **self._common_state(), "values": self._values,
                "init_error": self._init_error, "failed": self._failed,
                "outputs": None if self._outputs is None else list(self._outputs),
                "sim": None if self._sim is None else self._sim.snapshot()})
        except Exception as e:
            self._refuse_call(f"fmi2GetFMUstate failed: {e!r}")
            return {"invalid": f"fmi2GetFMUstate failed: {e!r}"}

    def _set_fmu_state(self, state):
        try:
            fields = _validated_state(self, state)
        except Exception as e:
            return self._refuse_call(f"fmi2SetFMUstate refused: {e}; the instance keeps its state")
        (self._mode, self._start_time, self._errors, self._pending, self._discarded, self._values,
         self._init_error, self._failed, self._outputs, self._sim) = fields

    # pythonfmu calls these two on the class (static methods): they cannot log, so a failure is
    # carried to fmi2SetFMUstate, which refuses the state with the message
    @staticmethod
    def _fmu_state_to_bytes(state):
        try:
            return json.dumps(state).encode("utf-8")
        except Exception as e:
            return json.dumps({"invalid": f"the FMU state could not be serialized ({e!r})"}).encode("utf-8")

    @staticmethod
    def _fmu_state_from_bytes(data):
        try:
            return json.loads(bytes(data).decode("utf-8"))
        except Exception as e:
            return {"invalid": f"{len(data)} bytes that are not a serialized Vehicle4WD FMU state ({e})"}


def _validated_state(slave, state):
    """The instance fields of an FMU state, every part checked; raises StateError naming the
    first problem."""
    if not isinstance(state, dict):
        raise StateError(f"not a Vehicle4WD FMU state ({type(state).__name__})")
    if "invalid" in state:
        raise StateError(str(state["invalid"]))
    if set(state) != _STATE_KEYS:
        raise StateError(f"not a Vehicle4WD FMU state (keys {sorted(map(str, state))[:8]})")
    state = copy.deepcopy(state)
    if state["format"] != STATE_FORMAT or state["build"] != BUILD:
        raise StateError(f"FMU state of another version (format {state['format']!r}, build {state['build']!r}); "
                         f"this FMU: format {STATE_FORMAT}, build {BUILD}")
    try:
        mode, start_time, errors, pending, discarded = slave._validated_common(state, [v.name for v in _SETTABLE])
    except ValueError as e:
        raise StateError(str(e)) from None
    values = state["values"]
    if not isinstance(values, dict) or set(values) != {v.name for v in _SETTABLE}:
        raise StateError("the values do not name exactly this FMU's parameters and inputs")
    for var in _SETTABLE:
        value = values[var.name]
        problem = check_value(var.name, value) if typed(var, value) else f"{var.name} = {value!r} is not of type {var.type}"
        if problem:
            raise StateError(problem)
    init_error, failed = state["init_error"], state["failed"]
    if not all(m is None or isinstance(m, str) for m in (init_error, failed)):
        raise StateError("malformed error messages")
    outputs = state["outputs"]
    if outputs is not None:
        try:
            outputs = state_check.outputs(outputs)
        except state_check.InvalidState as e:
            raise StateError(str(e)) from None
    snap = state["sim"]
    # a simulator in step mode (unless the parameters were refused), none before; a state
    # terminated before (or after a refused) initialization has none either
    needed = mode == STEP and init_error is None
    if snap is None and needed or snap is not None and not (mode in (STEP, TERMINATED) and init_error is None):
        raise StateError(f"a state in {mode} {'needs' if needed else 'has no'} simulator state")
    sim = None
    if snap is not None:
        params = {v.name: values[v.name] for v in PARAMETERS}
        problem = check_parameters(params)
        if problem:
            raise StateError(problem)
        if not isinstance(snap, dict):
            raise StateError("malformed simulator state")
        backend = snap.get("backend")
        if backend == "compiled":
            if not kernel.available():
                raise StateError("this FMU state was saved by the compiled kernel, absent here")
            cls = kernel.CompiledSimulator
        elif backend == "python":
            cls = Simulator
        else:
            raise StateError(f"unknown simulator backend {backend!r}")
        try:
            sim = cls.restore(Vehicle4WDModel(**params), snap)
        except (ValueError, TypeError, KeyError, PhysicsError, IntegrationError) as e:
            raise StateError(f"invalid simulator state: {e}") from None
        outputs = list(sim.output_vector)
    return mode, start_time, errors, pending, discarded, values, init_error, failed, outputs, sim
