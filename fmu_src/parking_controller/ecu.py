"""The reference ECU (controller contract v3; v2 in legs mode): the parking law (law.py) on the
signals an ECU has, with a safety monitor (monitor.py). Standard library only.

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
import math

from .estimator import MotionEstimator
from .follower import PathFollower
from .law import DONE, ParkingController
from .monitor import SafetyMonitor
from .odometry import PlanarOdometry
from .planner import SlotPlanner
from .variables import WHEELS


class ReferenceEcu:
    """`step(dt, inputs)` (inputs: the contract's input names -> values) returns the outputs to
    apply over the next step. `p` maps parameter names (variables.PARAMETERS) to values."""

    STATE = ("x", "v", "_hold_throttle", "steering_request", "started")

    def __init__(self, p, plan=True):
        """`plan`: in slot mode, plan the path (else the ECU has no moves yet: its outputs are
        those before the plan, N and held)."""
        self.p = dict(p)
        calibration = (p["wheel_radius"], int(p["wheel_pulses_per_revolution"]), p["wheel_speed_sensor_min_speed"],
                       p["tire_slip_stiffness"])
        self.slot_mode = bool(p["slot_kind"])
        self.path, self.odometry, self.follower = [], None, None
        self.steering_request = 0.0
        self.started = False      # a step was taken (slot mode: before it, N and the hold brake, the plan unseen)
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
        self.monitor = SafetyMonitor(p, self.estimator)
        self.x = self.v = 0.0
        self._engaged = False     # the plant's parking_brake_engaged
        self._hold_throttle = 0.0

    @property
    def fault(self):
        return self.monitor.fault

    @property
    def pose(self):
        """The pose estimate (x, y, heading in rad; start frame); legs mode: (position, 0, 0)."""
        return self.odometry.pose if self.slot_mode else (self.x, 0.0, 0.0)

    # -- outputs -----------------------------------------------------------------------------
    def outputs(self):
        out = self.law.outputs()
        if self.fault:
            out.update(throttle=self._hold_throttle, brake=1.0, gear=self.monitor.fault_gear, parking_brake=True,
                       done=False)
        else:
            out["parking_brake"] = self.law.done
            out["done"] = self.law.done and self._engaged
        if self.slot_mode and not self.started:
            # the same outputs with and without the plan (the FMU plans at the end of
            # initialization, after its start outputs were read): N, held, no moves yet
            out.update(gear=0, parking_brake=False, done=False, leg=0, phase=0, position_target=0.0)
        pose = self.pose if self.slot_mode else (0.0, 0.0, 0.0)
        out.update(fault=self.fault, position_estimate=self.x, speed_estimate=self.v,
                   steering_angle=self.steering_request,
                   moves=0 if self.slot_mode and not self.started else len(self.law.legs),
                   x_estimate=pose[0], y_estimate=pose[1], yaw_estimate=math.degrees(pose[2]),
                   lateral_deviation=self.follower.lateral_deviation if self.slot_mode else 0.0,
                   heading_deviation=math.degrees(self.follower.heading_deviation) if self.slot_mode else 0.0)
        return out

    # -- state -------------------------------------------------------------------------------
    def snapshot(self):
        snap = {"law": self.law.snapshot(), "estimator": self.estimator.snapshot(),
                "monitor": self.monitor.snapshot(), "engaged": self._engaged,
                **{k: getattr(self, k) for k in self.STATE}}
        if self.slot_mode:
            snap.update(odometry=self.odometry.snapshot(), follower=self.follower.snapshot())
        return snap

    def restore(self, snap):
        extra = {"odometry", "follower"} if self.slot_mode else set()
        if set(snap) != {"law", "estimator", "monitor", "engaged", *self.STATE, *extra}:
            raise ValueError("not a state of this ECU")
        self.law.restore(snap["law"])
        if self.slot_mode:
            self.odometry.restore(snap["odometry"])
            self.follower.restore(snap["follower"])
        else:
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
        self.started = True
        ready = True
        if self.slot_mode:
            ready = self._path_step(dt, inputs, wheel_speed, accel, held)
            accel = self.odometry.compensated        # as at the start's heading (odometry.py)
        else:
            self.x, self.v = self.estimator.update(count, wheel_speed, accel, held, dt)
        monitor, law = self.monitor, self.law
        a_rest = self.estimator.a_rest
        if not self.fault:
            monitor.latch(monitor.sensor_check(count, wheel_speed, accel, held, dt) or
                          monitor.actuator_check(dt, sent["brake"], float(inputs.get("brake_applied", -1.0)),
                                                 gear_engaged, accel, wheel_speed, held, law, self._engaged),
                          law, a_rest, gear_engaged)
        if not self.fault and self.slot_mode:
            counts = [int(inputs[f"wheel_pulse_count_{w}"]) for w in WHEELS]
            monitor.latch(monitor.path_check(dt, sent["steering_angle"], float(inputs["steering_angle_measured"]),
                                             self.follower.lateral_deviation, counts, law),
                          law, a_rest, gear_engaged)
        if not self.fault:
            law.step(dt, self.v, self.x, gear_engaged, ready)
            monitor.latch(monitor.motion_check(dt, law, self.x, self.v), law, a_rest, gear_engaged)
        if self.fault:
            self._hold_throttle = monitor.hold_throttle(dt, self.v, accel, gear_engaged, self._engaged, held)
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
