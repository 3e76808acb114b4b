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
- Heading: the gyro's yaw rate integrated (trapezoidal); the pose (x, y) integrated along the
  mid-step heading.
The frame is the ECU's start frame: the rear-axle centre at the first step at (0, 0), heading 0.
"""
import math

from .estimator import MotionEstimator


class PlanarOdometry:
    def __init__(self, radius, pulses_per_revolution, sensor_min_speed, slip_stiffness, turn_slip):
        self.turn_slip = turn_slip
        self.estimator = MotionEstimator(radius, pulses_per_revolution, sensor_min_speed, slip_stiffness)
        self.x = self.y = self.psi = 0.0        # pose estimate (m, m, rad)
        self.travel = None                      # the estimator's wheel travel at the last step
        self.rate = None                        # the gyro's last reading (rad/s)
        self.speed = 0.0                        # rear-axle speed estimate (m/s)

    @property
    def pose(self):
        return (self.x, self.y, self.psi)

    def update(self, counts, wheel_speed, accel, held, yaw_rate_deg, steering_deg, dt):
        """counts: (fl, fr, rl, rr). Returns the pose estimate and the rear-axle speed."""
        mean = sum(counts) // 4
        wheel_x, wheel_v = self.estimator.update(mean, wheel_speed, accel, held, dt)
        c = math.cos(math.radians(steering_deg))
        k = 1.0 - self.turn_slip * (1.0 - c)
        rate = math.radians(yaw_rate_deg)
        if self.travel is not None:
            ds = (wheel_x - self.travel) * k
            dpsi = 0.5 * (rate + self.rate) * dt
            mid = self.psi + 0.5 * dpsi
            self.x += ds * math.cos(mid)
            self.y += ds * math.sin(mid)
            self.psi += dpsi
        self.travel, self.rate, self.speed = wheel_x, rate, wheel_v * k
        return self.pose, self.speed

    STATE = ("x", "y", "psi", "travel", "rate", "speed")

    def snapshot(self):
        return {"estimator": self.estimator.snapshot(), **{k: getattr(self, k) for k in self.STATE}}

    def restore(self, snap):
        if set(snap) != {"estimator", *self.STATE}:
            raise ValueError("not a state of this odometry")
        self.estimator.restore(snap["estimator"])
        for k in self.STATE:
            setattr(self, k, snap[k])
