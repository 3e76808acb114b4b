"""The reference ECU's safety monitor: plausibility of the sensors and of the motion the law
produces. Standard library only.

Each ECU step calls, in this order:
1. `sensor_check` (before the law uses the estimate): the pulses stop while the sensor reports
   a speed (a frozen sensor: no edge for 2 pulse periods at that speed + 0.1 s, counted while it
   reports one), or the count jumps by more than the speed allows (2 pulses + twice the travel of
   a step): fault 4; the accelerometer integrated from the last measured speed (0 while the
   wheels are held) exceeds `monitor_motion_speed` while the sensor reports 0: fault 5.
2. `motion_check` (after the law's step, on the ECU's position and speed estimate): travel against
   the leg's direction from the furthest point the leg reached above `monitor_reverse_distance`
   (fault 1), speed above cruise_speed + `monitor_overspeed` (2), travel past the leg's target
   above `monitor_overshoot_distance` (3), a hold or release longer than `monitor_start_timeout`
   (6), the parked car moving by more than `monitor_reverse_distance` (7), a leg that ended (at
   rest) farther than `monitor_leg_tolerance` from its target (8: the ECU does not drive on from
   a wrong place; it says so and holds the car).
A fault latches (until the ECU is rebuilt): `fault` is its code and `fault_gear` the gear of the
safe state: N, except after travel against the leg (fault 1), where the leg's gear stays in (the
idle creep then pushes against the roll while the parking brake comes on).
"""
from .law import DONE, HOLD, RELEASE

KMH = 1.0 / 3.6
REVERSE, OVERSPEED, OVERSHOOT, SENSOR_FAULT, MOTION_FAULT, START_TIMEOUT, PARKED_MOVED, LEG_MISSED = range(1, 9)


class SafetyMonitor:
    """The monitor's state and checks. `p` maps parameter names (variables.PARAMETERS) to values;
    `estimator` is the ECU's MotionEstimator (its calibration: pulse length, v_min, a_rest)."""

    STATE = ("fault", "peak", "leg_seen", "last_count", "since_edge", "v_acc", "phase_time", "phase_seen",
             "parked_at", "target_seen", "fault_gear")

    def __init__(self, p, estimator):
        self.p = dict(p)
        self.estimator = estimator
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

    # -- state -------------------------------------------------------------------------------
    def snapshot(self):
        return {k: getattr(self, k) for k in self.STATE}

    def restore(self, snap):
        if set(snap) != set(self.STATE):
            raise ValueError("not a state of this monitor")
        for k in self.STATE:
            setattr(self, k, snap[k])

    # -- the checks --------------------------------------------------------------------------
    def sensor_check(self, count, wheel_speed, accel, held, dt):
        """Latch and return the sensor fault (4 or 5) of this step's inputs, 0 if none."""
        fault = self._sensor_fault(count, wheel_speed, accel, held, dt)
        if not self.fault:
            self.fault = fault
        return fault

    def motion_check(self, dt, law, x, v):
        """Latch and return the motion fault of the law's state with the estimate (x, v), 0 if none."""
        fault = self._motion_fault(dt, law, x, v)
        if fault and not self.fault:
            self.fault = fault
            if fault == REVERSE:
                self.fault_gear = law.direction
        return fault

    def _sensor_fault(self, count, wheel_speed, accel, held, dt):
        p, est = self.p, self.estimator
        fault = 0
        speed = abs(wheel_speed) * est.radius
        if self.last_count is not None:
            jump = abs(count - self.last_count)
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

    def _motion_fault(self, dt, law, x, v):
        p = self.p
        if law.phase != self.phase_seen:
            self.phase_seen, self.phase_time = law.phase, 0.0
        else:
            self.phase_time += dt
        leg_ended = law.phase == DONE and self.parked_at is None or law.leg != self.leg_seen
        if leg_ended and self.target_seen is not None and abs(self.target_seen - x) > p["monitor_leg_tolerance"]:
            return LEG_MISSED
        self.target_seen = None if law.phase == DONE else law.target
        if law.phase == DONE:
            if self.parked_at is None:
                self.parked_at = x
            return PARKED_MOVED if abs(x - self.parked_at) > p["monitor_reverse_distance"] else 0
        s = law.direction
        progress = s * x
        if law.leg != self.leg_seen:
            self.leg_seen, self.peak = law.leg, progress
        self.peak = max(self.peak, progress)
        if self.peak - progress > p["monitor_reverse_distance"]:
            return REVERSE
        if abs(v) > (p["cruise_speed"] + p["monitor_overspeed"]) * KMH:
            return OVERSPEED
        if s * (x - law.target) > p["monitor_overshoot_distance"]:
            return OVERSHOOT
        if law.phase in (HOLD, RELEASE) and self.phase_time > p["monitor_start_timeout"]:
            return START_TIMEOUT
        return 0
