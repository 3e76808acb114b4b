"""The reference ECU v3's pose estimate: dead reckoning in the road plane from the four wheel
counters and the gyro (never the true pose). Standard library only.

- Travel: the mean of the four counts (each axle's two wheels turn, on average, at the axle's
  speed, docs/model.md) through the v2 estimator (estimator.MotionEstimator: the count refined
  between edges by the measured wheel speed, the accelerometer's slip correction). In a turn the
  front axle travels 1/cos(delta) as far as the rear while both turn alike (no centre
  differential): the front tires are dragged, sliding, and the rear ones push with the slip of the
  force the front ones' drag takes. The rear-axle centre then travels 1 - lambda (1 - cos delta)
  of the wheels' travel (delta the measured steering angle), lambda the calibration
  `odometry_turn_slip`, measured on the plant with its default tires: the rear-axle travel over
  the wheels' is 0.865-0.872 on the moves of the parallel slot at 29-31 deg of mean lock
  (cos 0.82), lambda = 0.7.
- In a turn the gyro says more: the car has no lateral slip at parking speeds (the kinematic
  single track, docs/model.md), so the rear-axle centre travels dpsi L / tan(delta) while the
  heading turns by dpsi (L the wheelbase), exactly, whatever the tires' longitudinal slip, the
  slope or the load. The travel of a step is that, weighted by min(1, |delta| / TURN_BLEND),
  and the wheels' travel above for the rest (straight ahead the gyro says nothing of it).
- Heading: the gyro's yaw rate integrated (trapezoidal); the pose (x, y) integrated along the
  mid-step heading.
- Gravity as the car turns on a slope: the longitudinal accelerometer reads g sin(slope)
  cos(heading from uphill) at rest, which changes as the car turns. The two accelerometers'
  readings at rest before the car first moves, (a_lon0, a_lat0), give gravity's component along the
  car at any heading change dpsi: a_lon0 cos(dpsi) + a_lat0 sin(dpsi) (the lateral one reads
  -g sin(slope) sin(heading)). The longitudinal reading is given to the estimator (and to the
  monitor's checks) as if at the start's heading, `compensated`: a_lon less that component plus
  a_lon0, so its rest value stays the one it learnt.
The frame is the ECU's start frame: the rear-axle centre at the first step at (0, 0), heading 0.
"""
import math

from .estimator import MotionEstimator, count_difference


class PlanarOdometry:
    TURN_BLEND = 10.0     # deg of steering from which the travel is the gyro's

    def __init__(self, radius, pulses_per_revolution, sensor_min_speed, slip_stiffness, turn_slip, wheelbase):
        self.turn_slip, self.wheelbase = turn_slip, wheelbase
        self.steering = None                    # the last measured steering angle (deg)
        self.estimator = MotionEstimator(radius, pulses_per_revolution, sensor_min_speed, slip_stiffness)
        self.x = self.y = self.psi = 0.0        # pose estimate (m, m, rad)
        self.travel = None                      # the estimator's wheel travel at the last step
        self.rate = None                        # the gyro's last reading (rad/s)
        self.speed = 0.0                        # rear-axle speed estimate (m/s)
        self.counts = None                      # the four counters unwrapped (modulo 2^32), and their last raw values
        self.raw = None
        self.rest = [0.0, 0.0, 0]               # sums of a_lon, a_lat at rest before the first motion; count
        self.compensated = 0.0                  # the last longitudinal reading as at the start's heading

    @property
    def pose(self):
        return (self.x, self.y, self.psi)

    def update(self, counts, wheel_speed, accel, lateral, held, yaw_rate_deg, steering_deg, dt):
        """counts: (fl, fr, rl, rr). Returns the pose estimate and the rear-axle speed."""
        if self.raw is None:
            self.counts = list(counts)
        else:
            self.counts = [c + count_difference(new, old) for c, new, old in zip(self.counts, counts, self.raw)]
        self.raw = list(counts)
        mean = sum(self.counts) // 4
        if held and self.psi == 0.0 and abs(self.estimator.x) < 1e-3:     # not moved yet
            self.rest = [self.rest[0] + accel, self.rest[1] + lateral, self.rest[2] + 1]
        n = max(self.rest[2], 1)
        lon0, lat0 = self.rest[0] / n, self.rest[1] / n
        accel = accel - (lon0 * math.cos(self.psi) + lat0 * math.sin(self.psi)) + lon0
        self.compensated = accel
        wheel_x, wheel_v = self.estimator.update(mean, wheel_speed, accel, held, dt)
        c = math.cos(math.radians(steering_deg))
        k = 1.0 - self.turn_slip * (1.0 - c)
        rate = math.radians(yaw_rate_deg)
        if self.travel is not None:
            ds = (wheel_x - self.travel) * k
            dpsi = 0.5 * (rate + self.rate) * dt
            delta = 0.5 * (steering_deg + self.steering)
            w = min(1.0, abs(delta) / self.TURN_BLEND)
            if w > 0.0:
                ds = w * dpsi * self.wheelbase / math.tan(math.radians(delta)) + (1.0 - w) * ds
            mid = self.psi + 0.5 * dpsi
            self.x += ds * math.cos(mid)
            self.y += ds * math.sin(mid)
            self.psi += dpsi
        self.travel, self.rate, self.speed, self.steering = wheel_x, rate, wheel_v * k, steering_deg
        return self.pose, self.speed

    STATE = ("x", "y", "psi", "travel", "rate", "speed", "rest", "compensated", "steering", "counts", "raw")

    def snapshot(self):
        return {"estimator": self.estimator.snapshot(), **{k: getattr(self, k) for k in self.STATE}}

    def restore(self, snap):
        if set(snap) != {"estimator", *self.STATE}:
            raise ValueError("not a state of this odometry")
        self.estimator.restore(snap["estimator"])
        for k in self.STATE:
            setattr(self, k, list(snap[k]) if k in ("rest", "counts", "raw") and snap[k] is not None else snap[k])
