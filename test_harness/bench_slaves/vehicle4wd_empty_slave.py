"""Benchmark floor: a pythonfmu slave with Vehicle4WD's variables and a do_step that does nothing."""
from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real

from vehicle4wd.parameters import INPUTS, OUTPUTS


class Vehicle4WDEmpty(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for var in INPUTS:
            setattr(self, var.name, var.start)
            integer = var.type == "Integer"
            self.register_variable((Integer if integer else Real)(
                var.name, causality=Fmi2Causality.input,
                variability=Fmi2Variability.discrete if integer else Fmi2Variability.continuous))
        for var in OUTPUTS:
            boolean = var.type == "Boolean"
            setattr(self, var.name, False if boolean else 0.0)
            self.register_variable((Boolean if boolean else Real)(
                var.name, causality=Fmi2Causality.output,
                variability=Fmi2Variability.discrete if boolean else Fmi2Variability.continuous))

    def do_step(self, current_time, step_size):
        return True
