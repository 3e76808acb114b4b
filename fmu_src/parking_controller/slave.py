"""FMI 2.0 co-simulation adapter of the reference parking controller (pythonfmu); the slave
script fmu_src/parking_controller_slave.py only imports it (pythonfmu re-executes that script at
every fmi2Instantiate).

A thin layer over `parking_controller.law`, with the error handling of the plant's adapter
(pythonfmu turns an exception into fmi2Fatal, so nothing here raises):
- an unknown value reference or one of another type in fmi2Get*/fmi2Set*, or a malformed FMU
  state, is refused with a message (getters return 0 / false / "" for it), and the next
  fmi2DoStep returns fmi2Discard once with that message;
- a bad value (NaN, inf, out of range, a parameter changed after initialization, a write to an
  output) is refused: the previous value is kept, an fmi2Error message names the variable and the
  allowed range, and the next fmi2DoStep returns fmi2Discard with the same message;
- an inconsistent parameter set (a leg after a 0 leg, creep not below cruise) is reported at the
  end of initialization and makes every fmi2DoStep return fmi2Discard;
fmi2Reset rebuilds the instance from its start values.

Timing: at fmi2DoStep(t, h) the controller reads its inputs at t and computes the outputs it
holds over the next step (a sampled controller; in a Jacobi master they reach the plant at t + h).
"""
import copy

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Status

from .law import ParkingController as Law
from .variables import (BOOLEAN, INPUT, INPUTS, INTEGER, OUTPUT, PARAMETER, PARAMETERS, VARIABLES,
                        check_consistency, check_value)

# one reference to the slave script's globals per execution of the script: pythonfmu 0.7.0
# releases one it never took at every fmi2Instantiate
PYTHONFMU_GLOBALS_REFERENCES = []
_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean}
_DEFAULT = {"Real": 0.0, "Integer": 0, "Boolean": False, "String": ""}
_CAUSALITY = {PARAMETER: Fmi2Causality.parameter, INPUT: Fmi2Causality.input,
              OUTPUT: Fmi2Causality.output}


def _variability(var):
    if var.causality == PARAMETER:
        return Fmi2Variability.fixed
    return Fmi2Variability.discrete if var.type in (BOOLEAN, INTEGER) else Fmi2Variability.continuous


class ParkingController(Fmi2Slave):
    author = "Vehicle4WD developers"
    description = "Reference parking controller for Vehicle4WD: legs in D/R with hill-hold, speed profile and PI speed loop"
    version = "0.1.0"
    license = "MIT"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=30.0, step_size=0.01)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._values = {v.name: v.start for v in PARAMETERS + INPUTS}
        self._errors = {}            # variable name -> message of a refused value
        self._pending = []           # messages of refused calls, reported by the next fmi2DoStep
        self._init_error = None
        self._law = None
        self._outputs = Law(self._values).outputs()
        for var in VARIABLES:
            getter = (self._output_getter(var.name) if var.causality == OUTPUT
                      else self._value_getter(var.name))
            self.register_variable(_TYPES[var.type](
                var.name, causality=_CAUSALITY[var.causality], variability=_variability(var),
                description=var.description, getter=getter, setter=self._setter(var)))

    def _value_getter(self, name):
        return lambda: self._values[name]

    def _output_getter(self, name):
        return lambda: self._outputs[name]

    def _setter(self, var):
        name = var.name
        if var.causality == OUTPUT:
            return lambda value: self._refuse(name, f"{name} is an output and cannot be set")

        def set_value(value):
            if var.causality == PARAMETER and self._law is not None:
                return self._refuse(name, f"{name} is a fixed parameter and cannot change after initialization")
            problem = check_value(name, value)
            if problem:
                return self._refuse(name, problem)
            self._errors.pop(name, None)
            self._values[name] = float(value)
            if var.causality == PARAMETER:
                self._outputs = Law(self._values).outputs()   # start outputs follow the legs
        return set_value

    def _refuse(self, name, message):
        self._errors[name] = message
        self.log(message + " (value refused)", Fmi2Status.error)

    def _refuse_call(self, message):
        self._pending.append(message)
        self.log(message, Fmi2Status.error)

    # -- typed access that never raises into pythonfmu ---------------------------------------
    def _lookup(self, fmi_name, type_, vr):
        var = self.vars.get(vr) if isinstance(vr, int) else None
        if var is None or type(var).__name__ != type_:
            what = "no variable" if var is None else f"{var.name} is not a {type_}"
            self._refuse_call(f"{fmi_name}: value reference {vr!r}: {what}")
            return None
        return var

    def _get(self, fmi_name, type_, vrs):
        values = []
        for vr in vrs:
            try:
                var = self._lookup(fmi_name, type_, vr)
                values.append(_DEFAULT[type_] if var is None else type(_DEFAULT[type_])(var.getter()))
            except Exception as e:      # not expected; never raise into pythonfmu
                self._refuse_call(f"{fmi_name} failed: {e!r}")
                values.append(_DEFAULT[type_])
        return values

    def _set(self, fmi_name, type_, vrs, values):
        for vr, value in zip(vrs, values):
            try:
                var = self._lookup(fmi_name, type_, vr)
                if var is not None:
                    var.setter(value)
            except Exception as e:      # not expected; never raise into pythonfmu
                self._refuse_call(f"{fmi_name} failed: {e!r}")

    def get_real(self, vrs):
        return self._get("fmi2GetReal", "Real", vrs)

    def get_integer(self, vrs):
        return self._get("fmi2GetInteger", "Integer", vrs)

    def get_boolean(self, vrs):
        return self._get("fmi2GetBoolean", "Boolean", vrs)

    def get_string(self, vrs):
        return self._get("fmi2GetString", "String", vrs)

    def set_real(self, vrs, values):
        self._set("fmi2SetReal", "Real", vrs, values)

    def set_integer(self, vrs, values):
        self._set("fmi2SetInteger", "Integer", vrs, values)

    def set_boolean(self, vrs, values):
        self._set("fmi2SetBoolean", "Boolean", vrs, values)

    def set_string(self, vrs, values):
        self._set("fmi2SetString", "String", vrs, values)

    def exit_initialization_mode(self):
        try:
            self._init_error = check_consistency(self._values)
            if not self._init_error:
                self._law = Law(self._values)
                self._outputs = self._law.outputs()
        except Exception as e:          # not expected; never raise into pythonfmu
            self._init_error = repr(e)
        if self._init_error:
            self._init_error = f"invalid parameters: {self._init_error}"
            self.log(self._init_error, Fmi2Status.error)

    def _get_fmu_state(self):
        try:
            return copy.deepcopy({"values": self._values, "errors": self._errors, "pending": self._pending,
                                  "init_error": self._init_error, "outputs": self._outputs,
                                  "law": None if self._law is None else self._law.snapshot()})
        except Exception as e:          # not expected; never raise into pythonfmu
            self._refuse_call(f"fmi2GetFMUstate failed: {e!r}")
            return {}                   # refused by _set_fmu_state

    def _set_fmu_state(self, state):
        """Restore a state of _get_fmu_state, validated like set values; a malformed or foreign one
        is refused with a message and the current state kept."""
        try:
            state = copy.deepcopy(state)
            values = dict(state["values"])
            if set(values) != {v.name for v in PARAMETERS + INPUTS}:
                raise ValueError("its variables are not this FMU's")
            problem = next(filter(None, (check_value(n, x) for n, x in values.items())), None)
            if problem:
                raise ValueError(problem)
            errors, pending = dict(state["errors"]), [str(m) for m in state["pending"]]
            law = None
            if state["law"] is not None:
                law = Law(values)
                law.restore(state["law"])
                copy.deepcopy(law).step(0.01, values["vehicle_speed"], values["position"])  # it can step
            init_error, outputs = state["init_error"], dict(state["outputs"])
            if set(outputs) != {v.name for v in VARIABLES if v.causality == OUTPUT}:
                raise ValueError("its outputs are not this FMU's")
        except Exception as e:          # malformed or foreign state: keep the current one
            self._refuse_call(f"fmi2SetFMUstate: not a state of this FMU ({e}); state unchanged")
            return
        self._values, self._errors, self._pending, self._law = values, errors, pending, law
        self._init_error, self._outputs = init_error, outputs

    @staticmethod
    def _fmu_state_from_bytes(data):
        try:
            return Fmi2Slave._fmu_state_from_bytes(data)
        except Exception:               # refused by _set_fmu_state with a message
            return {}

    def do_step(self, current_time, step_size):
        try:
            return self._do_step(current_time, step_size)
        except Exception as e:          # not expected; never raise into pythonfmu
            self.log(f"step at t = {current_time} failed: {e!r}", Fmi2Status.error)
            return False

    def _do_step(self, current_time, step_size):
        pending, self._pending = "; ".join(self._pending), []
        problem = self._init_error or pending or next(iter(self._errors.values()), None)
        if problem is None and self._law is None:
            problem = "fmi2DoStep called before initialization"
        if problem is None and not step_size > 0.0:
            problem = f"communication step size {step_size!r} must be > 0"
        if problem:
            self.log(f"step at t = {current_time} refused: {problem}", Fmi2Status.error)
            return False
        try:
            self._outputs = self._law.step(step_size, self._values["vehicle_speed"], self._values["position"])
        except (ArithmeticError, ValueError) as e:       # not expected: inputs are checked finite
            self.log(f"step at t = {current_time} failed: {e}", Fmi2Status.error)
            return False
        return True
