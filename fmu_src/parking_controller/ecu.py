"""The reference ECU (controller contract v3; v2 in legs mode): the parking law (law.py) on the
signals an ECU has, with a safety monitor. Standard library only.

Two modes, by the parameter slot_kind:
- legs mode (0, contract v2): the legs leg_N_distance driven straight ahead, the position from the
  axle-average wheel pulses (estimator.py); the steering request stays 0.
- slot mode (1 parallel, 2 perpendicular; contract v3): at construction the planner (planner.py)
  plans the moves into the slot described by the slot_* parameters (in the ECU's start frame);
  each step the pose is dead-reckoned from the four wheel counters and the gyro (odometry.py, no
  true pose), the follower (follower.py) projects it on the current move and steers, and the law
  drives the move's length on the path's arc length: its "position" is the progress along the
  path (the previous moves' signed lengths plus the current move's direction times the progress
  along it). A move starts (HOLD) only once the steering is within `steering_tolerance` of its
  request (steering at standstill), and the speed reference falls linearly to creep speed as the
  steering error grows to `steering_slow_error`.
  What a safety monitor can read (attributes, kept up to date each step): `path` (the moves: lists
  of planner.Segment, start frame), `follower.lateral_deviation` (m) and
  `follower.heading_deviation` (rad) from the current move, `steering_request` (deg),
  `pose` (x, y, heading in rad: the estimate), `x` (the progress coordinate the law drives on).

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
import math

from .estimator import MotionEstimator
from .follower import PathFollower
from .law import DONE, HOLD, RELEASE, ParkingController
from .odometry import PlanarOdometry
from .planner import SlotPlanner
from .variables import WHEELS

KMH = 1.0 / 3.6
SENSOR_FAULT, MOTION_FAULT = 4, 5


class ReferenceEcu:
    """`step(dt, inputs)` (inputs: the contract's input names -> values) returns the outputs to
    apply over the next step. `p` maps parameter names (variables.PARAMETERS) to values."""

    STATE = ("fault", "peak", "leg_seen", "last_count", "since_edge", "v_acc", "phase_time", "phase_seen",
             "parked_at", "x", "v", "target_seen", "fault_gear")

    def __init__(self, p, plan=True):
        """`plan`: in slot mode, plan the path (else the ECU has no moves yet: its outputs are
        those before the plan, N and held)."""
        self.p = dict(p)
        calibration = (p["wheel_radius"], int(p["wheel_pulses_per_revolution"]), p["wheel_speed_sensor_min_speed"],
                       p["tire_slip_stiffness"])
        self.slot_mode = bool(p["slot_kind"])
        self.path, self.odometry, self.follower = [], None, None
        self.steering_request = 0.0
        if self.slot_mode:
            self.odometry = PlanarOdometry(*calibration, p["odometry_turn_slip"], p["wheelbase"])
            self.estimator = self.odometry.estimator
            if plan:
                self.path = SlotPlanner(int(p["slot_kind"]), int(p["slot_side"]), p["slot_center"], p["slot_offset"],
                                        p["slot_length"], p["slot_depth"], p["slot_curb_offset"], p["car_length"],
                                        p["car_width"], p["car_rear_overhang"], p["wheelbase"],
                                        p["max_steering_angle"], p["plan_steering_margin"],
                                        p["plan_margin"]).plan()
            self.follower = PathFollower(self.path, p["wheelbase"], p["max_steering_angle"], p["path_length_scale"],
                                         p["path_damping"], p["path_preview_time"])
            self.law = ParkingController(p, legs=[m[0].direction * sum(g.length for g in m) for m in self.path])
            self.law.origin = 0.0             # the progress coordinate starts at 0
        else:
            self.estimator = MotionEstimator(*calibration)
            self.law = ParkingController(p)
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
        out.update(fault=self.fault, position_estimate=self.x, speed_estimate=self.v,
                   steering_angle=self.steering_request, moves=len(self.law.legs))
        pose = self.odometry.pose if self.slot_mode else (0.0, 0.0, 0.0)
        out.update(x_estimate=pose[0], y_estimate=pose[1], yaw_estimate=math.degrees(pose[2]),
                   lateral_deviation=self.follower.lateral_deviation if self.slot_mode else 0.0,
                   heading_deviation=math.degrees(self.follower.heading_deviation) if self.slot_mode else 0.0)
        return out

    @property
    def pose(self):
        return self.odometry.pose if self.slot_mode else (self.x, 0.0, 0.0)

    # -- state -------------------------------------------------------------------------------
    def snapshot(self):
        snap = {"law": self.law.snapshot(), "estimator": self.estimator.snapshot(), "engaged": self._engaged,
                "steering_request": self.steering_request, **{k: getattr(self, k) for k in self.STATE}}
        if self.slot_mode:
            snap.update(odometry=self.odometry.snapshot(), follower=self.follower.snapshot())
        return snap

    def restore(self, snap):
        extra = {"odometry", "follower"} if self.slot_mode else set()
        if set(snap) != {"law", "estimator", "engaged", "steering_request", *self.STATE, *extra}:
            raise ValueError("not a state of this ECU")
        self.law.restore(snap["law"])
        if self.slot_mode:
            self.odometry.restore(snap["odometry"])
            self.follower.restore(snap["follower"])
        else:
            self.estimator.restore(snap["estimator"])
        self.steering_request = float(snap["steering_request"])
        self._engaged = bool(snap["engaged"])
        for k in self.STATE:
            setattr(self, k, snap[k])

    # -- the step ----------------------------------------------------------------------------
    def step(self, dt, inputs):
        count, wheel_speed = int(inputs["wheel_pulse_count"]), float(inputs["wheel_speed_measured"])
        accel = float(inputs["acceleration_measured"])
        held = bool(inputs["brake_locked"]) or bool(inputs["parking_brake_engaged"])
        self._engaged = bool(inputs["parking_brake_engaged"])
        ready = True
        if self.slot_mode:
            ready = self._path_step(dt, inputs, wheel_speed, accel, held)
            accel = self.odometry.compensated        # as at the start's heading (odometry.py)
        else:
            self.x, self.v = self.estimator.update(count, wheel_speed, accel, held, dt)
        if not self.fault:
            self.fault = self._sensor_check(count, wheel_speed, accel, held, dt)
        if not self.fault:
            self.law.step(dt, self.v, self.x, int(inputs["gear_engaged"]), ready)
            self.fault = self._motion_check(dt)
            if self.fault == 1:
                self.fault_gear = self.law.direction
        return self.outputs()

    def _path_step(self, dt, inputs, wheel_speed, accel, held):
        """Slot mode: the pose estimate, the progress coordinate self.x, the steering request and
        the speed cap; True if the steering is where the next start wants it."""
        p, law = self.p, self.law
        counts = [int(inputs[f"wheel_pulse_count_{w}"]) for w in WHEELS]
        measured = float(inputs["steering_angle_measured"])
        pose, self.v = self.odometry.update(counts, wheel_speed, accel, float(inputs["lateral_acceleration_measured"]),
                                            held, float(inputs["yaw_rate"]), measured, dt)
        if law.phase == DONE or not self.path:
            return True
        move = law.leg
        self.steering_request = self.follower.step(move, pose, self.v)
        done_before = sum(law.legs[:move])
        self.x = law.origin_or_zero + done_before + law.legs[move] / abs(law.legs[move]) * self.follower.s
        error = abs(self.steering_request - measured)
        law.speed_limit = p["cruise_speed"] / 3.6 * max(0.0, 1.0 - error / p["steering_slow_error"])
        return error <= p["steering_tolerance"]

    def _sensor_check(self, count, wheel_speed, accel, held, dt):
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
