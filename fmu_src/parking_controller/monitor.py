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

from .estimator import count_difference
from .law import DONE, HOLD, RELEASE, STOP

KMH = 1.0 / 3.6
(REVERSE, OVERSPEED, OVERSHOOT, SENSOR_FAULT, MOTION_FAULT, START_TIMEOUT, PARKED_MOVED, LEG_MISSED,
 BRAKE_NOT_DELIVERED, AGAINST_GEAR, PULSE_RATE, GEAR_LOST, PARKING_BRAKE_FAILED, STEERING_NOT_FOLLOWING,
 OFF_CORRIDOR, WHEEL_COUNTER) = range(1, 17)
# the faults after which the leg's gear stays in and the throttle holds the car against the slope
# while the parking brake applies (the service brake cannot be trusted to)
HOLD_BY_DRIVE = (REVERSE, BRAKE_NOT_DELIVERED)
PUSH_SPECIFIC_FORCE = 0.3    # m/s2: tires pushing against the gear (fault 10); bias and ringing below it
AGAINST_GEAR_SPEED = 0.03    # m/s: rolling against the leg (the safe state's hold)
AGAINST_GEAR_WINDOW, AGAINST_GEAR_PULSES = 0.3, 2   # s, pulses: moving against the gear (fault 10)
HOLD_APPLIED, HOLD_ARMED = 0.8, 0.3   # brake delivered that must hold the wheels (fault 9), once held [s]
STOP_APPLIED = 0.9                     # in a stop: a 2500 kg car on 20 deg needs 0.85 of it
DRAIN_STEPS, DRAIN_TOLERANCE = 2, 0.05   # fault 9 at once: the brake delivered falling this long, this far
HOLD_KP, HOLD_KI = 4.0, 8.0
# the hold gives up when its throttle rose this much and the tires' force along the leg, per
# mass, not this much (the drive pushes the other way: a gear that is not the one reported)
# (its time to follow: twice the engine's lag); it holds only if the law's throttle was below
# the first when the fault came
HOLD_GIVE_UP = (0.2, 0.3, 0.4)  # effort per m/s, per m of roll against the leg (the safe state's hold)


class SafetyMonitor:
    """The monitor's state and checks. `p` maps parameter names (variables.PARAMETERS) to values;
    `estimator` is the ECU's MotionEstimator (its calibration: pulse length, v_min, a_rest)."""

    STATE = ("fault", "peak", "leg_seen", "last_count", "since_edge", "v_acc", "phase_time", "phase_seen",
             "parked_at", "target_seen", "fault_gear", "brake_cmds", "brake_seen", "brake_slow", "brake_bad", "against_gear",
             "pulse_window", "pulse_bad", "hold_integral", "hold_direction", "hold_from", "gear_off", "parking_wait", "hold_locked", "steer_model", "steer_bad", "wheel_window",
             "wheel_bad", "last_counts")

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
        self.brake_cmds = []      # the last brake commands sent (newest last)
        self.brake_seen = []      # the last brake_applied readings (newest last)
        self.brake_slow = None    # the commands through the slowest healthy actuator lag
        self.brake_bad = 0.0      # time the delivered brake has been outside its band
        self.against_gear = 0.0   # time moving against the engaged gear, the tires pushing that way
        self.pulse_window = []    # [(pulse count change, expected from the wheel speed)] per step
        self.pulse_bad = 0.0
        self.hold_integral = 0.0  # the safe state's hold by the drive (HOLD_BY_DRIVE)
        self.hold_direction = 0   # the leg's direction it holds towards, 0: none
        self.hold_from = None     # [tires' force along the leg per mass, throttle] when it began, time up
        self.gear_off = 0.0       # time the leg's gear has not been reported while driving it
        self.hold_locked = 0.0    # time the brakes have held the wheels (< 0: the last such spell, ended)
        self.steer_model = None   # the steering requests through the actuator's rate limit (slot mode)
        self.steer_bad = 0.0
        self.wheel_window = []    # [per-wheel count changes] per step (slot mode)
        self.wheel_bad = 0.0
        self.last_counts = None
        self.parking_wait = 0.0   # time the requested parking brake has not been reported engaged

    # -- state -------------------------------------------------------------------------------
    def snapshot(self):
        return {k: (list(map(list, v)) if k in ("pulse_window", "wheel_window") else
                    list(v) if k in ("brake_cmds", "brake_seen") and v is not None else v)
                for k in self.STATE for v in (getattr(self, k),)}

    def restore(self, snap):
        if set(snap) != set(self.STATE):
            raise ValueError("not a state of this monitor")
        for k in self.STATE:
            setattr(self, k, snap[k])
        self.brake_cmds = [float(b) for b in snap["brake_cmds"]]
        self.brake_seen = [float(b) for b in snap["brake_seen"]]
        self.pulse_window = [(int(a), float(b)) for a, b in snap["pulse_window"]]
        self.wheel_window = [[int(a) for a in w] for w in snap["wheel_window"]]

    # -- the safe state ----------------------------------------------------------------------
    def latch(self, fault, law, accel_rest, gear_engaged):
        """Latch `fault`; the safe state's gear: the leg's after travel against the leg or a
        service brake that does not deliver, where the slope pulls against the leg and the
        gearbox reports the leg's gear engaged or being engaged (the drive then holds the car
        while the parking brake applies, once the gear is in), else N."""
        if self.fault or not fault:
            return
        self.fault = fault
        s = law.direction
        uphill = s != 0 and accel_rest is not None and s * accel_rest > 0.0   # gravity pulls against the leg
        # the drive holds only where it was not already pushing: a roll against the leg with the
        # throttle up is a drive that does not push the leg's way
        idle = law.throttle < HOLD_GIVE_UP[0]
        if s != 0 and gear_engaged in (s, 0) and idle and (fault == REVERSE or fault == BRAKE_NOT_DELIVERED and uphill):
            self.fault_gear, self.hold_direction = s, s
            self.hold_integral = law.throttle
            self.hold_from = None
        else:
            self.fault_gear, self.hold_direction = 0, 0

    def hold_throttle(self, dt, v, accel, gear_engaged, parked, held):
        """The safe state's throttle: 0, or, holding towards the leg (hold_direction), a PI loop
        on the roll against it, started from the law's throttle, until the parking brake holds.
        The hold ends for good (gear N, throttle 0) if the tires push against the leg while the
        car rolls against it (the drive is not pushing the way it should: a gear not the one
        reported; not while the brakes hold the wheels), if its throttle rose by HOLD_GIVE_UP
        and the tires do not push harder along the leg (it does not help), or if the gearbox
        reports the other gear. While the leg's gear is still being engaged it waits (throttle 0)."""
        s = self.hold_direction
        if s and self.hold_from is None:
            self.hold_from = [s * accel, self.hold_integral, 0.0]
        wrong_push = not held and -s * v > AGAINST_GEAR_SPEED and s * accel < -PUSH_SPECIFIC_FORCE
        # a drive in the leg's gear pushes the tires harder along the leg as its throttle rises
        # (once the engine has had HOLD_GIVE_UP[2] to follow)
        no_help = False
        if s and self.hold_integral > self.hold_from[1] + HOLD_GIVE_UP[0]:
            self.hold_from[2] += dt
            no_help = self.hold_from[2] > HOLD_GIVE_UP[2] and s * accel < self.hold_from[0] + HOLD_GIVE_UP[1]
        if s and (gear_engaged == -s or wrong_push or no_help):
            self.hold_direction = self.fault_gear = s = 0
        if not s or parked or gear_engaged != s:          # (still shifting into the leg's gear: wait)
            self.hold_integral = 0.0
            return 0.0
        self.hold_from = list(self.hold_from)
        against = -s * v
        top = self.p["hold_throttle_max"]
        self.hold_integral = min(max(self.hold_integral + HOLD_KI * against * dt, 0.0), top)
        return min(max(self.hold_integral + HOLD_KP * against, 0.0), top)

    # -- the checks --------------------------------------------------------------------------
    def sensor_check(self, count, wheel_speed, accel, held, dt):
        """The sensor fault (4, 5 or 11) of this step's inputs, 0 if none (latched by the
        caller, `latch`)."""
        return self._sensor_fault(count, wheel_speed, accel, held, dt)

    def motion_check(self, dt, law, x, v):
        """The motion fault of the law's state with the estimate (x, v), 0 if none (latched by
        the caller, `latch`)."""
        return self._motion_fault(dt, law, x, v)

    def actuator_check(self, dt, commanded, applied, gear_engaged, accel, wheel_speed, held, law, parking_engaged):
        """An actuator fault (latched by the caller, `latch`): the service brake not delivering its commands
        (9), the car moving against the gear reported engaged (10), the gear lost while the leg
        is driven (12), the parking brake not engaged in time once requested (13); 0 if none.
        `commanded`: the brake this ECU sent last; `law`: its state before this step."""
        p = self.p
        fault = 0
        # 12: once the hold has handed over (the gear was engaged), gear_engaged must stay the
        # leg's: a gearbox that leaves it (a shift nobody asked for) is a fault at once
        driving = law.phase not in (HOLD, DONE)
        self.gear_off = self.gear_off + dt if driving and gear_engaged != law.gear else 0.0
        if self.gear_off > p["monitor_confirm_time"] + 1e-9:
            fault = GEAR_LOST
        # 13: the parking brake requested at the end and not reported engaged in time
        self.parking_wait = self.parking_wait + dt if law.phase == DONE and not parking_engaged else 0.0
        if self.parking_wait > p["monitor_parking_brake_time"]:
            fault = fault or PARKING_BRAKE_FAILED
        # 9: brake_applied outside the band a healthy actuator allows: between the commands of
        # the last steps (an instant actuator, the exchange's delay, the feedback's delay up to
        # brake_delay_max) and the commands that old through the slowest healthy lag, by more
        # than the tolerance, for the confirmation time
        if applied >= 0.0:
            window = 3 + int(round(p["brake_delay_max"] / dt))
            self.brake_cmds = (self.brake_cmds + [commanded])[-window:]
            lag = p["brake_lag_max"]
            oldest = self.brake_cmds[0]
            if self.brake_slow is None:
                self.brake_slow = applied
            elif lag > 0.0:
                self.brake_slow += (oldest - self.brake_slow) * min(1.0, dt / lag)
            else:
                self.brake_slow = oldest
            lo = min(min(self.brake_cmds), self.brake_slow) - p["monitor_brake_tolerance"]
            hi = max(max(self.brake_cmds), self.brake_slow) + p["monitor_brake_tolerance"]
            self.brake_bad = self.brake_bad + dt if not lo <= applied <= hi else 0.0
            # draining: the delivered brake falls, step after step, below commands that do not
            # fall (a frozen feedback does not fall; a healthy actuator rises towards them): no
            # confirmation time, every 10 ms counts when the car may be rolling
            self.brake_seen = (self.brake_seen + [applied])[-DRAIN_STEPS:]
            falling = len(self.brake_seen) == DRAIN_STEPS and all(
                b < a for a, b in zip(self.brake_seen, self.brake_seen[1:]))
            draining = falling and commanded >= self.brake_cmds[0] - 1e-9 and \
                applied < min(self.brake_cmds) - DRAIN_TOLERANCE
            # not holding: the brake delivered at the hold level and the wheels turn (a pulse; a
            # healthy brake locks them: the body rocks on the tires, the wheels do not)
            # (in a release, or a stop with the brake near full, those that turn against the leg:
            # the car rolls back); in a hold only after it held them HOLD_ARMED (at the start the
            # car may still settle onto its brakes)
            if held:
                self.hold_locked = max(self.hold_locked, 0.0) + dt
            elif self.hold_locked > 0.0:
                self.hold_locked = -self.hold_locked       # the held spell that just ended, kept
            turned = self.pulse_window[-1][0] if self.pulse_window else 0
            slipping = applied >= HOLD_APPLIED and not held and (
                law.phase == HOLD and -self.hold_locked >= HOLD_ARMED and turned != 0 or
                law.phase == RELEASE and law.direction * turned < 0 or
                law.phase == STOP and applied >= STOP_APPLIED and law.direction * turned < 0)
            if self.brake_bad > p["monitor_confirm_time"] + 1e-9 or draining or slipping:
                fault = fault or BRAKE_NOT_DELIVERED
        # 10: moving against the engaged gear while the tires push that way: a brake, the rolling
        # resistance and the gear's creep all push along the gear when the car moves against it
        # (the accelerometer reads the tires' force per mass, its bias below the threshold;
        # not while the brakes hold the wheels: the body then rings on the tires)
        g = gear_engaged
        # moving: the wheel-speed sensor reports the speed against the gear, or the pulses of the
        # last AGAINST_GEAR_WINDOW count AGAINST_GEAR_PULSES against it (not the accelerometer's
        # integral, which drifts while the slope is not yet known)
        recent = self.pulse_window[-max(1, int(round(AGAINST_GEAR_WINDOW / dt))):]
        moving = g * wheel_speed < 0.0 or g * sum(a for a, _ in recent) <= -AGAINST_GEAR_PULSES
        pushing = not held and g != 0 and moving and g * accel < -PUSH_SPECIFIC_FORCE
        self.against_gear = self.against_gear + dt if pushing else 0.0
        if self.against_gear > p["monitor_confirm_time"] + 1e-9:
            fault = fault or AGAINST_GEAR
        return fault

    def path_check(self, dt, requested, measured, lateral_deviation, counts, law):
        """Slot mode (latched by the caller, `latch`): the steering not following its request
        (14: the measured road-wheel angle farther than monitor_steering_tolerance from the
        requests sent through the actuator's rate limit, steering_rate_max, for
        monitor_steering_time), the car off the planned corridor (15: |lateral deviation| of the
        pose estimate from the current move above monitor_corridor while a move is driven), a wheel
        counter disagreeing with the other three (16: over monitor_pulse_window, its pulses
        farther from the median of the four than monitor_wheel_tolerance of it + 3 pulses: a
        turn at full lock spreads them by ~20 %); 0 if none. `requested`: the steering request
        sent last; `counts`: the four wheels' counts."""
        p = self.p
        fault = 0
        rate = p["steering_rate_max"] * dt
        if self.steer_model is None:
            self.steer_model = measured
        self.steer_model += min(max(requested - self.steer_model, -rate), rate)
        off = abs(measured - self.steer_model) > p["monitor_steering_tolerance"]
        self.steer_bad = self.steer_bad + dt if off else 0.0
        if self.steer_bad > p["monitor_steering_time"] + 1e-9:
            fault = STEERING_NOT_FOLLOWING
        if law.phase not in (HOLD, DONE) and abs(lateral_deviation) > p["monitor_corridor"]:
            fault = fault or OFF_CORRIDOR
        if self.last_counts is not None:
            deltas = [count_difference(c, o) for c, o in zip(counts, self.last_counts)]
            n = max(1, int(round(p["monitor_pulse_window"] / dt)))
            self.wheel_window = (self.wheel_window + [deltas])[-n:]
            sums = [sum(w[i] for w in self.wheel_window) for i in range(len(counts))]
            median = sorted(sums)[len(sums) // 2 - 1: len(sums) // 2 + 1]
            median = sum(median) / len(median)
            worst = max(abs(x - median) for x in sums)
            self.wheel_bad = self.wheel_bad + dt if worst > p["monitor_wheel_tolerance"] * abs(median) + 3.0 else 0.0
            if self.wheel_bad > p["monitor_confirm_time"] + 1e-9:
                fault = fault or WHEEL_COUNTER
        self.last_counts = [int(c) for c in counts]
        return fault

    def _pulse_rate_fault(self, delta, wheel_speed, dt):
        """11: over monitor_pulse_window, the pulses counted against those the measured wheel
        speed implies: beyond monitor_pulse_tolerance of them and 3 pulses, plus, for the steps
        where the sensor reads 0, what v_min allows (below it the sensor reports nothing)."""
        p, est = self.p, self.estimator
        expected = wheel_speed * est.radius * dt / est.pulse_length
        n = max(1, int(round(p["monitor_pulse_window"] / dt)))
        self.pulse_window = (self.pulse_window + [(delta, expected)])[-n:]
        counted = sum(a for a, _ in self.pulse_window)
        implied = sum(b for _, b in self.pulse_window)
        silent = sum(1 for _, b in self.pulse_window if b == 0.0) * est.v_min * dt / est.pulse_length
        bad = len(self.pulse_window) == n and \
            abs(counted - implied) > p["monitor_pulse_tolerance"] * abs(implied) + 3.0 + silent
        self.pulse_bad = self.pulse_bad + dt if bad else 0.0
        return PULSE_RATE if self.pulse_bad > p["monitor_confirm_time"] + 1e-9 else 0

    def _sensor_fault(self, count, wheel_speed, accel, held, dt):
        p, est = self.p, self.estimator
        fault = 0
        speed = abs(wheel_speed) * est.radius
        if self.last_count is not None:
            delta = count_difference(count, self.last_count)
            jump = abs(delta)
            # the travel since the last edge may arrive at once (a sensor frame late or frozen)
            allowed = 2 + 2.0 * max(speed, est.v_min) * (dt + self.since_edge) / est.pulse_length
            if jump > allowed:
                fault = SENSOR_FAULT
            fault = fault or self._pulse_rate_fault(delta, wheel_speed, dt)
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
            # only once the slope is known: the mean of half a REST_SAMPLES window of readings
            # with the wheels held (at the start the body still rocks on the tires)
            settled = len(est.rest) >= est.REST_SAMPLES // 2
            if settled and abs(self.v_acc) > p["monitor_motion_speed"]:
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
