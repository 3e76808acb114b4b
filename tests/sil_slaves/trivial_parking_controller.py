"""A deliberately trivial parking controller with the reference controller's interface (the
contract of the SSP system): creeps the first leg at idle in the leg's gear, brakes fully once the
distance is covered (less `stop_margin`), reports done when stopped. `gear_command` != 0 outputs
that gear instead (tests: an out-of-range gear must be refused by the plant).
Used by tests/test_sil.py, which builds it with pythonfmu and swaps it into the SSP."""
import sys

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real

# pythonfmu 0.7.0 re-executes this script at every fmi2Instantiate and releases one reference to
# its globals that it never took (see fmu_src/vehicle4wd_slave.py): hand it back, kept in a place
# that outlives the script's namespace
sys.__dict__.setdefault("_pythonfmu_globals_references", []).append(globals())


class TrivialParkingController(Fmi2Slave):
    description = "Trivial parking controller (tests): creep at idle, brake at the end"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.vehicle_speed = self.position = 0.0
        self.leg_1_distance, self.leg_2_distance, self.leg_3_distance, self.leg_4_distance = 2.0, 0.0, 0.0, 0.0
        self.cruise_speed, self.stop_margin, self.gear_command = 5.0, 0.1, 0
        self.throttle, self.brake, self.gear, self.done = 0.0, 1.0, 1, False
        self._held = 0.0
        par, inp, out = Fmi2Causality.parameter, Fmi2Causality.input, Fmi2Causality.output
        fixed, cont, disc = Fmi2Variability.fixed, Fmi2Variability.continuous, Fmi2Variability.discrete
        for name in ("leg_1_distance", "leg_2_distance", "leg_3_distance", "leg_4_distance", "cruise_speed",
                     "stop_margin"):
            self.register_variable(Real(name, causality=par, variability=fixed))
        self.register_variable(Integer("gear_command", causality=par, variability=fixed))
        for name in ("vehicle_speed", "position"):
            self.register_variable(Real(name, causality=inp, variability=cont))
        for name in ("throttle", "brake"):
            self.register_variable(Real(name, causality=out, variability=cont))
        self.register_variable(Integer("gear", causality=out, variability=disc))
        self.register_variable(Boolean("done", causality=out, variability=disc))

    def exit_initialization_mode(self):
        self.gear = self.gear_command or (1 if self.leg_1_distance > 0 else -1)

    def do_step(self, current_time, step_size):
        covered = abs(self.position) >= abs(self.leg_1_distance) - self.stop_margin
        self.brake = 1.0 if covered or current_time < 0.5 else 0.0
        self._held = self._held + step_size if covered and abs(self.vehicle_speed) < 0.01 else 0.0
        self.done = self._held >= 0.3
        return True
