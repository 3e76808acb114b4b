"""FMI 2.0 co-simulation adapter of the reference parking controller (pythonfmu).

A thin layer over `parking_controller.law`, with the error handling of the plant's adapter
(pythonfmu turns an exception into fmi2Fatal, so nothing here raises):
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

from parking_controller.law import ParkingController as Law
from parking_controller.variables import (BOOLEAN, INPUT, INPUTS, INTEGER, OUTPUT, OUTPUTS,
                                          PARAMETER, PARAMETERS, VARIABLES, check_consistency,
                                          check_value)

_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean}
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
        self._errors = {}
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

    def exit_initialization_mode(self):
        self._init_error = check_consistency(self._values)
        if self._init_error:
            self._init_error = f"invalid parameters: {self._init_error}"
            self.log(self._init_error, Fmi2Status.error)
            return
        self._law = Law(self._values)
        self._outputs = self._law.outputs()

    def _get_fmu_state(self):
        return copy.deepcopy({"values": self._values, "errors": self._errors,
                              "init_error": self._init_error, "outputs": self._outputs,
                              "law": None if self._law is None else self._law.snapshot()})

    def _set_fmu_state(self, state):
        state = copy.deepcopy(state)
        self._values, self._errors = state["values"], state["errors"]
        self._init_error, self._outputs = state["init_error"], state["outputs"]
        self._law = None
        if state["law"] is not None:
            self._law = Law(self._values)
            self._law.restore(state["law"])

    def do_step(self, current_time, step_size):
        problem = self._init_error or next(iter(self._errors.values()), None)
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
