"""Benchmark peer: what a typical user would write, the same model equations integrated with
scipy.integrate.solve_ivp (RK45) over every communication step inside do_step."""
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from scipy.integrate import solve_ivp

from vehicle4wd.model import Vehicle4WDModel
from vehicle4wd.parameters import INPUTS, OUTPUTS

RTOL = 1e-6  # the same relative tolerance as Vehicle4WD's default solver_tolerance


class Vehicle4WDScipy(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.model = Vehicle4WDModel()
        self.state = self.model.initial_state()
        self.outputs = self.model.outputs(self.state)
        self.mass = 1500.0
        self.engine_initial_speed = 800.0
        for name in ("mass", "engine_initial_speed"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed))
        for var in INPUTS[:3]:           # the paper's inputs (slope, wind, throttle): the calibrations
            setattr(self, var.name, var.start)
            self.register_variable(Real(var.name, causality=Fmi2Causality.input,
                                        variability=Fmi2Variability.continuous))
        for var in OUTPUTS:
            if var.type == "Real":
                self.register_variable(Real(var.name, causality=Fmi2Causality.output,
                                            variability=Fmi2Variability.continuous,
                                            getter=lambda n=var.name: self.outputs[n]))

    def exit_initialization_mode(self):
        self.model = Vehicle4WDModel(mass=self.mass, engine_initial_speed=self.engine_initial_speed)
        self.model.set_inputs(self.slope, self.wind_speed, self.throttle)
        self.state = self.model.initial_state()
        self.outputs = self.model.outputs(self.state)

    def do_step(self, current_time, step_size):
        self.model.set_inputs(self.slope, self.wind_speed, self.throttle)
        nominal = self.model.nominal + (1.0,) * (len(self.state) - len(self.model.nominal))
        sol = solve_ivp(lambda t, y: self.model.derivatives(y), (current_time, current_time + step_size),
                        self.state, method="RK45", rtol=RTOL, atol=[RTOL * n for n in nominal])
        if not sol.success:
            return False
        self.state = list(sol.y[:, -1])
        self.outputs = self.model.outputs(self.state)
        return True
