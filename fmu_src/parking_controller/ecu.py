"""The reference ECU (controller contract v2): the parking law (law.py) on the signals an ECU has,
with a safety monitor. Standard library only.

Each step, from the inputs at t:
1. Estimate: position and speed from the wheel pulses, the measured wheel speed, the accelerometer
   and the brake-holding flags (estimator.MotionEstimator; never the true position or speed). The
   accelerometer's mean reading while the wheels are held is the slope signal, g sin(slope) + bias.
2. Sensor plausibility (before the law uses the estimate): the pulses stop while the sensor reports
   a speed (a frozen sensor: no edge for 2 pulse periods at that speed + 0.1 s, counted while it
   reports one), or the count jumps by more than the speed allows (2 pulses + twice the travel of
   a step): fault 4; the accelerometer integrated from the last measured speed (0 while the
   wheels are held) exceeds `monitor_motion_speed` while the sensor reports 0: fault 5.
3. The law, given the estimate and `gear_engaged` (a leg's hold ends only once its gear is engaged:
   the shift time is waited for, never assumed).
4. Motion monitor: travel against the leg's direction from the furthest point the leg reached above
   `monitor_reverse_distance` (fault 1), speed above cruise_speed + `monitor_overspeed` (2), travel
   past the leg's target above `monitor_overshoot_distance` (3), a hold or release longer than
   `monitor_start_timeout` (6), the parked car moving by more than `monitor_reverse_distance` (7),
   a leg that ended (at rest) farther than `monitor_leg_tolerance` from its target (8: the ECU
   does not drive on from a wrong place; it says so and holds the car).
A fault latches (until fmi2Reset): throttle 0, full service brake, parking brake on, `fault` = its
code, `done` false, and gear N, except after travel against the leg (fault 1), where the leg's gear
stays in: the idle creep then pushes against the roll while the parking brake comes on (with a
brake that has faded to nothing, the creep is what slows the roll in that second).

The end of the manoeuvre: when the law is done (last leg at rest, gear N, hold brake), the parking
brake is requested; `done` turns true once the plant reports it engaged. The service brake stays at
the hold level besides (choice: a slope beyond the parking brake's capacity stays held).
"""
from .estimator import MotionEstimator, count_difference
from .law import DONE, HOLD, RELEASE, ParkingController

KMH = 1.0 / 3.6
SENSOR_FAULT, MOTION_FAULT = 4, 5


class ReferenceEcu:
    """`step(dt, inputs)` (inputs: the contract's input names -> values) returns the outputs to
    apply over the next step. `p` maps parameter names (variables.PARAMETERS) to values."""

    STATE = ("fault", "peak", "leg_seen", "last_count", "since_edge", "v_acc", "phase_time", "phase_seen",
             "parked_at", "x", "v", "target_seen", "fault_gear")

    def __init__(self, p):
        self.p = dict(p)
        self.law = ParkingController(p)
        self.estimator = MotionEstimator(p["wheel_radius"], int(p["wheel_pulses_per_revolution"]),
                                         p["wheel_speed_sensor_min_speed"], p["tire_slip_stiffness"])
        self.fault = 0
        self.peak = None          # furthest progress s*x of the current leg
        self.leg_seen = None
        self.last_count = None
        self.since_edge = 0.0     # time since the pulse count last changed
        self.v_acc = 0.0          # speed from the accelerometer since the last measured one
        self.phase_time = 0.0
        self.phase_seen = None
        self.parked_at = None
        self.target_seen = None   # target of the leg being driven
        self.fault_gear = 0       # the gear of the safe state
        self.x = self.v = 0.0
        self._engaged = False     # the plant's parking_brake_engaged

    # -- outputs -----------------------------------------------------------------------------
    def outputs(self):
        out = self.law.outputs()
        if self.fault:
            out.update(throttle=0.0, brake=1.0, gear=self.fault_gear, parking_brake=True, done=False)
        else:
            out["parking_brake"] = self.law.done
            out["done"] = self.law.done and self._engaged
        out.update(fault=self.fault, position_estimate=self.x, speed_estimate=self.v)
        return out

    # -- state -------------------------------------------------------------------------------
    def snapshot(self):
        return {"law": self.law.snapshot(), "estimator": self.estimator.snapshot(), "engaged": self._engaged,
                **{k: getattr(self, k) for k in self.STATE}}

    def restore(self, snap):
        if set(snap) != {"law", "estimator", "engaged", *self.STATE}:
            raise ValueError("not a state of this ECU")
        self.law.restore(snap["law"])
        self.estimator.restore(snap["estimator"])
        self._engaged = bool(snap["engaged"])
        for k in self.STATE:
            setattr(self, k, snap[k])

    # -- the step ----------------------------------------------------------------------------
    def step(self, dt, inputs):
        count, wheel_speed = int(inputs["wheel_pulse_count"]), float(inputs["wheel_speed_measured"])
        accel = float(inputs["acceleration_measured"])
        held = bool(inputs["brake_locked"]) or bool(inputs["parking_brake_engaged"])
        self._engaged = bool(inputs["parking_brake_engaged"])
        self.x, self.v = self.estimator.update(count, wheel_speed, accel, held, dt)
        if not self.fault:
            self.fault = self._sensor_check(count, wheel_speed, accel, held, dt)
        if not self.fault:
            self.law.step(dt, self.v, self.x, int(inputs["gear_engaged"]))
            self.fault = self._motion_check(dt)
            if self.fault == 1:
                self.fault_gear = self.law.direction
        return self.outputs()

    def _sensor_check(self, count, wheel_speed, accel, held, dt):
        p, est = self.p, self.estimator
        fault = 0
        speed = abs(wheel_speed) * est.radius
        if self.last_count is not None:
            jump = abs(count_difference(count, self.last_count))      # the counter wraps
            allowed = 2 + 2.0 * max(speed, est.v_min) * dt / est.pulse_length
            if jump > allowed:
                fault = SENSOR_FAULT
            # time since an edge, counted while the sensor reports a speed
            self.since_edge = 0.0 if jump or speed == 0.0 else self.since_edge + dt
            if speed > 0.0 and self.since_edge > 2.0 * est.pulse_length / speed + 0.1:
                fault = SENSOR_FAULT
        if held:
            self.v_acc = 0.0
        elif wheel_speed != 0.0:
            self.v_acc = wheel_speed * est.radius
        else:
            self.v_acc += (accel - est.a_rest) * dt
            if count != self.last_count:      # an edge below the threshold: slower than v_min
                self.v_acc = min(max(self.v_acc, -est.v_min), est.v_min)
            if abs(self.v_acc) > p["monitor_motion_speed"]:
                fault = fault or MOTION_FAULT
        self.last_count = count
        return fault

    def _motion_check(self, dt):
        p, law = self.p, self.law
        if law.phase != self.phase_seen:
            self.phase_seen, self.phase_time = law.phase, 0.0
        else:
            self.phase_time += dt
        leg_ended = law.phase == DONE and self.parked_at is None or law.leg != self.leg_seen
        if leg_ended and self.target_seen is not None and abs(self.target_seen - self.x) > p["monitor_leg_tolerance"]:
            return 8
        self.target_seen = None if law.phase == DONE else law.target
        if law.phase == DONE:
            if self.parked_at is None:
                self.parked_at = self.x
            return 7 if abs(self.x - self.parked_at) > p["monitor_reverse_distance"] else 0
        s = law.direction
        progress = s * self.x
        if law.leg != self.leg_seen:
            self.leg_seen, self.peak = law.leg, progress
        self.peak = max(self.peak, progress)
        if self.peak - progress > p["monitor_reverse_distance"]:
            return 1
        if abs(self.v) > (p["cruise_speed"] + p["monitor_overspeed"]) * KMH:
            return 2
        if s * (self.x - law.target) > p["monitor_overshoot_distance"]:
            return 3
        if law.phase in (HOLD, RELEASE) and self.phase_time > p["monitor_start_timeout"]:
            return 6
        return 0
