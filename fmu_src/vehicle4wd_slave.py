"""FMI 2.0 co-simulation adapter of the Vehicle4WD model (pythonfmu).

A thin layer: it registers the variables of `vehicle4wd.parameters` and forwards to
`vehicle4wd.model.Simulator`. Error handling is designed around pythonfmu 0.7.0, where any Python
exception becomes fmi2Fatal and the log of that call is lost:
- setters never raise. A bad value (NaN, inf, out of range, a fixed parameter changed after
  initialization, a write to an output) is refused: the previous value is kept, an fmi2Error log
  message names the variable, the value and the allowed range, and the next fmi2DoStep returns
  fmi2Discard with the same message. Setting a valid value clears that variable's error.
- errors in initialization (inconsistent parameters) are logged with fmi2Error status and make
  every fmi2DoStep return fmi2Discard;
- errors in the physics (non-finite state, algebraic loop without convergence) end the step with
  fmi2Discard and a message; the instance keeps the last good state.
fmi2Reset rebuilds the instance from its start values.
"""
import copy
import math

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status
from pythonfmu.default_experiment import DefaultExperiment

from vehicle4wd import kernel
from vehicle4wd.integrator import IntegrationError
from vehicle4wd.model import PhysicsError, Simulator, Vehicle4WDModel
from vehicle4wd.parameters import (BOOLEAN, INPUT, INTEGER, INPUTS, OUTPUT, OUTPUTS, PARAMETER,
                                   PARAMETERS, VARIABLES, check_value)

_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean}
_CAUSALITY = {PARAMETER: Fmi2Causality.parameter, INPUT: Fmi2Causality.input,
              OUTPUT: Fmi2Causality.output}


def _variability(var):
    if var.causality == PARAMETER:
        return Fmi2Variability.fixed
    return Fmi2Variability.discrete if var.type in (BOOLEAN, INTEGER) else Fmi2Variability.continuous


class Vehicle4WD(Fmi2Slave):
    author = "Vehicle4WD developers"
    description = "Longitudinal model of a road vehicle with four-wheel traction (4WD)"
    version = "0.1.0"
    license = "MIT"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=10.0, step_size=0.01)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._values = {v.name: v.start for v in PARAMETERS + INPUTS}
        self._errors = {}            # variable name -> message of a refused value
        self._init_error = None      # message of a failed initialization
        self._sim = None
        self._outputs = None         # output values in the order of OUTPUTS (the simulator's vector)
        for var in VARIABLES:
            getter = self._output_getter(OUTPUTS.index(var)) if var.causality == OUTPUT else self._value_getter(var.name)
            self.register_variable(_TYPES[var.type](
                var.name, causality=_CAUSALITY[var.causality], variability=_variability(var),
                description=var.description, getter=getter, setter=self._setter(var)))

    # -- variable access -------------------------------------------------------------------
    def _value_getter(self, name):
        return lambda: self._values[name]

    def _output_getter(self, index):
        def get():
            if self._outputs is None:
                self._build()
            return self._outputs[index]
        return get

    def _setter(self, var):
        name = var.name
        if var.causality == OUTPUT:
            return lambda value: self._refuse(name, f"{name} is an output and cannot be set")

        def set_value(value):
            if var.causality == PARAMETER and self._sim is not None:
                return self._refuse(name, f"{name} is a fixed parameter and cannot change after initialization")
            problem = check_value(name, value)
            if problem:
                return self._refuse(name, problem)
            self._errors.pop(name, None)
            self._values[name] = value
            if var.causality == PARAMETER:
                self._outputs = None         # start outputs follow the start values
        return set_value

    def _refuse(self, name, message):
        self._errors[name] = message
        self.log(message + " (value refused)", Fmi2Status.error)

    # -- life cycle ------------------------------------------------------------------------
    def _build(self):
        """A simulator built from the current start values, or None (with _init_error set) if they
        are inconsistent."""
        params = {v.name: self._values[v.name] for v in PARAMETERS}
        try:
            model = Vehicle4WDModel(**params)
            model.set_inputs(*self._inputs())
            sim = kernel.make_simulator(model, compiled=self._values["use_compiled_kernel"])
        except (ValueError, PhysicsError) as e:
            self._init_error = f"invalid parameters: {e}"
            self._outputs = [0.0] * len(OUTPUTS)
            return None
        self._init_error = None
        self._outputs = sim.output_vector
        return sim

    def _inputs(self):
        v = self._values
        return v["slope"], v["wind_speed"], v["throttle"]

    def exit_initialization_mode(self):
        self._sim = self._build()
        if self._init_error:
            self.log(self._init_error, Fmi2Status.error)
        elif self._values["use_compiled_kernel"] and self._sim.backend != "compiled":
            self.log("no compiled kernel for this platform: running the Python implementation")

    # -- FMU state (fmi2GetFMUstate / fmi2SetFMUstate / serialization as JSON by pythonfmu) ---
    def _get_fmu_state(self):
        return copy.deepcopy({
            "values": self._values, "errors": self._errors, "init_error": self._init_error,
            "outputs": None if self._outputs is None else list(self._outputs),
            "sim": None if self._sim is None else self._sim.snapshot()})

    def _set_fmu_state(self, state):
        state = copy.deepcopy(state)
        self._values, self._errors = state["values"], state["errors"]
        self._init_error, self._outputs = state["init_error"], state["outputs"]
        self._sim = None
        snap = state["sim"]
        if snap is not None:
            params = {v.name: self._values[v.name] for v in PARAMETERS}
            if snap["backend"] == "compiled" and not kernel.available():
                self._init_error = "this FMU state was saved by the compiled kernel, absent here"
                self.log(self._init_error, Fmi2Status.error)
                return
            backend = kernel.CompiledSimulator if snap["backend"] == "compiled" else Simulator
            self._sim = backend.restore(Vehicle4WDModel(**params), snap)
            self._outputs = self._sim.output_vector

    def do_step(self, current_time, step_size):
        problem = self._init_error or next(iter(self._errors.values()), None)
        if problem is None and self._sim is None:
            problem = "fmi2DoStep called before initialization"
        if problem is None and not step_size > 0.0:
            problem = f"communication step size {step_size!r} must be > 0"
        if problem is None and not math.isclose(current_time, self._sim.time, rel_tol=1e-12, abs_tol=1e-12):
            problem = (f"fmi2DoStep from t = {current_time!r}, but the FMU is at t = {self._sim.time!r}"
                       " (restore an FMU state to go back in time)")
        if problem:
            self.log(f"step at t = {current_time} refused: {problem}", Fmi2Status.error)
            return False
        sim = self._sim
        try:
            sim.set_inputs(*self._inputs())
            sim.advance_to(current_time + step_size)
        except (PhysicsError, IntegrationError, ValueError, ZeroDivisionError, OverflowError) as e:
            self.log(f"step from t = {current_time} failed in the physics: {e}", Fmi2Status.error)
            return False
        self._outputs = sim.output_vector
        return True
