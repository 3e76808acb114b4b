"""FMI 2.0 co-simulation adapter of the reference parking controller (pythonfmu); the slave
script fmu_src/parking_controller_slave.py only imports it (pythonfmu re-executes that script at
every fmi2Instantiate).

A thin layer over the reference ECU (`parking_controller.ecu`: the law of `law.py` on the sensor
signals, with its safety monitor) with the interface rules of the plant: the shared
value access and step checks of vehicle4wd_fmi_access.TableSlave (a package of its own, shipped in both
FMUs by vehicle4wd_build/fmus.py): refused calls and values, FMI modes, steps (finite 0 < h <= 1000 s from
the FMU's current time, none after fmi2Terminate), getters answering a refused value reference
with NaN / 0 / false / "". An inconsistent parameter set (a leg after a 0 leg, creep not below
cruise) is reported at the end of initialization and makes every fmi2DoStep return fmi2Discard;
fmi2Reset rebuilds the instance from its start values.

Timing: at fmi2DoStep(t, h) the controller reads its inputs at t and computes the outputs it
holds over the next step (a sampled controller; in a Jacobi master they reach the plant at t + h).
"""
import copy
import math

from pythonfmu import Boolean, Fmi2Causality, Fmi2Variability, Integer, Real
from pythonfmu.default_experiment import DefaultExperiment
from vehicle4wd_fmi_access import INITIALIZATION, STEP, TERMINATED, TableSlave, typed

from .ecu import ReferenceEcu as Law
from .variables import (BOOLEAN, INPUT, INPUTS, INTEGER, OUTPUT, PARAMETER, PARAMETERS, VARIABLES,
                        check_consistency, check_value)

# one reference to the slave script's globals per execution of the script: pythonfmu 0.7.0
# releases one it never took at every fmi2Instantiate
PYTHONFMU_GLOBALS_REFERENCES = []
STATE_FORMAT = 2
_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean}
_TYPED = {"Real": float, "Integer": int, "Boolean": bool}
_CAUSALITY = {PARAMETER: Fmi2Causality.parameter, INPUT: Fmi2Causality.input,
              OUTPUT: Fmi2Causality.output}
_SETTABLE = PARAMETERS + INPUTS
_OUTPUT_NAMES = {v.name for v in VARIABLES if v.causality == OUTPUT}
_STATE_KEYS = {"format", "mode", "start_time", "errors", "pending", "discarded", "values", "init_error",
               "outputs", "law", "time"}


def _variability(var):
    if var.causality == PARAMETER:
        return Fmi2Variability.fixed
    return Fmi2Variability.discrete if var.type in (BOOLEAN, INTEGER) else Fmi2Variability.continuous


def _non_finite(value, where):
    """Where the first number of a restored state's part that is NaN or infinite sits (its path,
    e.g. law.estimator.x), or None if every number is finite (as the plants' states are checked)."""
    if isinstance(value, float):
        return None if math.isfinite(value) else where
    items = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, (list, tuple)) else ()
    return next(filter(None, (_non_finite(v, f"{where}.{k}" if isinstance(value, dict) else f"{where}[{k}]")
                              for k, v in items)), None)


def _unused(*_args):
    """pythonfmu's getter/setter of a registered variable: TableSlave overrides what calls them."""
    return None


class ParkingController(TableSlave):
    author = "Vehicle4WD developers"
    description = ("Reference parking ECU for Vehicle4WD (controller contract v2): odometry from wheel pulses, "
                   "legs in D/R with hill-hold, speed profile, PI speed loop, parking brake, safety monitor")
    version = "0.2.0"
    license = "MIT"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=30.0, step_size=0.01)
    TABLE = VARIABLES
    _by_vr = dict(enumerate(VARIABLES))
    CHECK_VALUE = staticmethod(check_value)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._values = {v.name: v.start for v in _SETTABLE}
        self._init_error = None
        self._law = None
        self._time = 0.0
        self._outputs = Law(self._values).outputs()
        for var in VARIABLES:
            self.register_variable(_TYPES[var.type](
                var.name, causality=_CAUSALITY[var.causality], variability=_variability(var),
                description=var.description, getter=_unused, setter=_unused))

    # -- TableSlave hooks -------------------------------------------------------------------------
    def _value_of(self, var):
        return self._outputs[var.name] if var.causality == OUTPUT else self._values[var.name]

    def _store(self, var, value):
        self._values[var.name] = _TYPED[var.type](value)
        if var.causality == PARAMETER:
            self._outputs = Law(self._values).outputs()   # start outputs follow the legs

    def _current_time(self):
        return self._time if self._law is not None else self._start_time

    def _blocking_problems(self):
        return [self._init_error] if self._init_error else []

    def _take_step(self, current_time, step_size):
        try:
            self._outputs = self._law.step(step_size, self._values)
        except (ArithmeticError, ValueError) as e:       # not expected: inputs are checked finite
            self._error(f"step at t = {current_time!r} failed: {e}")
            return False
        self._time = current_time + step_size
        return True

    def exit_initialization_mode(self):
        try:
            if not self._in_mode("fmi2ExitInitializationMode", INITIALIZATION):
                return
            self._mode, self._time = STEP, self._start_time
            self._init_error = check_consistency(self._values)
            if not self._init_error:
                self._law = Law(self._values)
                self._outputs = self._law.outputs()
        except Exception as e:          # not expected; never raise into pythonfmu
            self._init_error = repr(e)
        if self._init_error:
            self._init_error = f"invalid parameters: {self._init_error}"
            self._error(self._init_error)

    # -- FMU state ---------------------------------------------------------------------------------
    def _get_fmu_state(self):
        try:
            return copy.deepcopy({"format": STATE_FORMAT, **self._common_state(), "values": self._values,
                                  "init_error": self._init_error, "outputs": self._outputs, "time": self._time,
                                  "law": None if self._law is None else self._law.snapshot()})
        except Exception as e:          # not expected; never raise into pythonfmu
            self._refuse_call(f"fmi2GetFMUstate failed: {e!r}")
            return {}                   # refused by _set_fmu_state

    def _set_fmu_state(self, state):
        """Restore a state of _get_fmu_state, validated like set values; a malformed or foreign one
        is refused with a message and the current state kept."""
        try:
            state = copy.deepcopy(state)
            if not isinstance(state, dict) or set(state) != _STATE_KEYS or state["format"] != STATE_FORMAT:
                raise ValueError("another format")
            mode, start_time, errors, pending, discarded = self._validated_common(state, [v.name for v in _SETTABLE])
            values = dict(state["values"])
            if set(values) != {v.name for v in _SETTABLE}:
                raise ValueError("its variables are not this FMU's")
            problem = next(filter(None, (check_value(v.name, values[v.name]) if typed(v, values[v.name])
                                         else f"{v.name} is not a number" for v in _SETTABLE)), None)
            if problem:
                raise ValueError(problem)
            time = state["time"]
            if not (isinstance(time, float) and math.isfinite(time)):
                raise ValueError(f"time {time!r} is not a finite number")
            where = _non_finite(state["law"], "law") or _non_finite(state["outputs"], "outputs")
            if where:
                raise ValueError(f"{where} is not a finite number")
            law = None
            if state["law"] is not None:
                law = Law(values)
                law.restore(state["law"])
                copy.deepcopy(law).step(0.01, values)                 # it can step
            init_error, outputs = state["init_error"], dict(state["outputs"])
            if not (init_error is None or isinstance(init_error, str)):
                raise ValueError("malformed error message")
            if set(outputs) != _OUTPUT_NAMES:
                raise ValueError("its outputs are not this FMU's")
            if law is None and mode == STEP and init_error is None or law is not None and mode not in (STEP, TERMINATED):
                raise ValueError(f"a state in {mode} with{'out' if law is None else ''} a control law state")
        except Exception as e:          # malformed or foreign state: keep the current one
            self._refuse_call(f"fmi2SetFMUstate: not a state of this FMU ({e}); state unchanged")
            return
        (self._mode, self._start_time, self._errors, self._pending, self._discarded, self._values,
         self._law, self._init_error, self._outputs, self._time) = (mode, start_time, errors, pending, discarded,
                                                                    values, law, init_error, outputs, time)

    @staticmethod
    def _fmu_state_from_bytes(data):
        try:
            return TableSlave._fmu_state_from_bytes(data)
        except Exception:               # refused by _set_fmu_state with a message
            return {}
