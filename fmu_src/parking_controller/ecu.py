"""The reference ECU (controller contract v2): the parking law (law.py) on the signals an ECU has,
with a safety monitor. Standard library only.

Each step, from the inputs at t:
1. Estimate: position and speed from the wheel pulses, the measured wheel speed, the accelerometer
   and the brake-holding flags (estimator.MotionEstimator; never the true position or speed). The
   accelerometer's mean reading while the wheels are held is the slope signal, g sin(slope) + bias.
2. Sensor plausibility (monitor.SafetyMonitor.sensor_check, before the law uses the estimate:
   frozen or jumping pulses, fault 4; motion the accelerometer shows while the sensor reports 0,
   fault 5).
3. The law, given the estimate and `gear_engaged` (a leg's hold ends only once its gear is engaged:
   the shift time is waited for, never assumed).
4. Motion monitor (monitor.SafetyMonitor.motion_check: travel against the leg, overspeed,
   overshoot, start timeout, the parked car moving, a leg ended off its target: faults 1-3, 6-8).
A fault latches (until fmi2Reset): throttle 0, full service brake, parking brake on, `fault` = its
code, `done` false, and gear N, except after travel against the leg (fault 1), where the leg's gear
stays in: the idle creep then pushes against the roll while the parking brake comes on (with a
brake that has faded to nothing, the creep is what slows the roll in that second).

The end of the manoeuvre: when the law is done (last leg at rest, gear N, hold brake), the parking
brake is requested; `done` turns true once the plant reports it engaged. The service brake stays at
the hold level besides (choice: a slope beyond the parking brake's capacity stays held).
"""
from .estimator import MotionEstimator
from .law import ParkingController
from .monitor import SafetyMonitor


class ReferenceEcu:
    """`step(dt, inputs)` (inputs: the contract's input names -> values) returns the outputs to
    apply over the next step. `p` maps parameter names (variables.PARAMETERS) to values."""

    STATE = ("x", "v", "_hold_throttle")

    def __init__(self, p):
        self.p = dict(p)
        self.law = ParkingController(p)
        self.estimator = MotionEstimator(p["wheel_radius"], int(p["wheel_pulses_per_revolution"]),
                                         p["wheel_speed_sensor_min_speed"], p["tire_slip_stiffness"])
        self.monitor = SafetyMonitor(p, self.estimator)
        self.x = self.v = 0.0
        self._engaged = False     # the plant's parking_brake_engaged
        self._hold_throttle = 0.0

    @property
    def fault(self):
        return self.monitor.fault

    # -- outputs -----------------------------------------------------------------------------
    def outputs(self):
        out = self.law.outputs()
        if self.fault:
            out.update(throttle=self._hold_throttle, brake=1.0, gear=self.monitor.fault_gear, parking_brake=True,
                       done=False)
        else:
            out["parking_brake"] = self.law.done
            out["done"] = self.law.done and self._engaged
        out.update(fault=self.fault, position_estimate=self.x, speed_estimate=self.v)
        return out

    # -- state -------------------------------------------------------------------------------
    def snapshot(self):
        return {"law": self.law.snapshot(), "estimator": self.estimator.snapshot(),
                "monitor": self.monitor.snapshot(), "engaged": self._engaged,
                **{k: getattr(self, k) for k in self.STATE}}

    def restore(self, snap):
        if set(snap) != {"law", "estimator", "monitor", "engaged", *self.STATE}:
            raise ValueError("not a state of this ECU")
        self.law.restore(snap["law"])
        self.estimator.restore(snap["estimator"])
        self.monitor.restore(snap["monitor"])
        self._engaged = bool(snap["engaged"])
        for k in self.STATE:
            setattr(self, k, snap[k])

    # -- the step ----------------------------------------------------------------------------
    def step(self, dt, inputs):
        count, wheel_speed = int(inputs["wheel_pulse_count"]), float(inputs["wheel_speed_measured"])
        accel = float(inputs["acceleration_measured"])
        held = bool(inputs["brake_locked"]) or bool(inputs["parking_brake_engaged"])
        gear_engaged = int(inputs["gear_engaged"])
        self._engaged = bool(inputs["parking_brake_engaged"])
        sent = self.outputs()                       # what this ECU sent over the last step
        self.x, self.v = self.estimator.update(count, wheel_speed, accel, held, dt)
        monitor, law = self.monitor, self.law
        a_rest = self.estimator.a_rest
        if not self.fault:
            monitor.latch(monitor.sensor_check(count, wheel_speed, accel, held, dt) or
                          monitor.actuator_check(dt, sent["brake"], float(inputs.get("brake_applied", -1.0)),
                                                 gear_engaged, accel, wheel_speed, held, law, self._engaged),
                          law, a_rest, gear_engaged)
        if not self.fault:
            law.step(dt, self.v, self.x, gear_engaged)
            monitor.latch(monitor.motion_check(dt, law, self.x, self.v), law, a_rest, gear_engaged)
        if self.fault:
            self._hold_throttle = monitor.hold_throttle(dt, self.v, accel, gear_engaged, self._engaged, held)
        return self.outputs()
