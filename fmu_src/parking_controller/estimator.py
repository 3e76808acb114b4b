"""The ECU's motion estimate from its sensors: odometry by wheel pulses, the measured wheel speed,
the accelerometer and the brake-holding flags, never the true position or speed. Shared by the
reference ECU v2 (ecu.py, in the controller FMU) and the HIL bridge's emulated ECU
(test_harness/hil/ecu.py). Standard library only."""
import collections
import math


COUNTER_MODULUS, COUNTER_HALF = 1 << 32, 1 << 31      # the plant's pulse count: an int32 that wraps


def count_difference(new, old):
    """new - old of two readings of the wheel-pulse counter, which wraps modulo 2**32 (two's
    complement, docs/model.md): the difference modulo 2**32 in [-2**31, 2**31), right across the
    wrap as long as the wheel turns less than 2**31 pulses between the two readings."""
    return (new - old + COUNTER_HALF) % COUNTER_MODULUS - COUNTER_HALF


class MotionEstimator:
    """Position and speed as the ECU estimates them from its sensors (no true position or speed).

    - Wheel travel: odometry, count * 2 pi r / z, refined between two pulse edges by integrating
      the wheel's speed and kept inside [count, count + 1) pulse lengths, the interval the count
      allows (count = floor of the wheel angle in pulses). The wheel's speed is the measured one
      while the sensor reports one (|v| >= its minimum speed v_min), 0 while the brake (or the
      EPB) holds the wheels, and in between, where the sensor reports 0, the speed below.
    - Speed (what the law gets): the measured wheel speed times r while the sensor reports one;
      below, the accelerometer integrated, v += (a - a_rest) dt, kept within +-v_min (the sensor
      says no more). a_rest is the accelerometer's reading at rest, g sin(slope) + bias: the mean
      of its last REST_SAMPLES readings taken while the wheels were held (a mean over whole
      periods of the body rocking on the tires). While the wheels are held the integral decays
      with LEAK_TIME: it then shows the body rocking on the tires (as the true speed does), not
      a drift; it decays too while the travel is pinned at an end of its interval.
    - Slip: the wheels turn a little more (driving) or less (braking) than the car moves, by the
      tires' longitudinal slip kappa = F_x / C_k. The tires' total force is F_x = m a (the
      accelerometer reads the body's acceleration plus g sin(slope), which is what the tires
      must provide), the Magic Formula's slope at zero slip C_k = B C D F_z, the load m g:
      kappa = a / (g B C D), limited to +-MAX_SLIP. Position and speed are the wheel's less
      kappa times their magnitude (0.7 % of the travel reversing up 10 deg: 3.4 cm over 5 m).
    r, z, v_min and B C D are the ECU's calibration of the car (the plant's wheel_radius,
    wheel_pulses_per_revolution, wheel_speed_sensor_min_speed and Magic Formula parameters)."""

    LEAK_TIME = 0.3       # s
    REST_SAMPLES = 100    # 1 s of 10 ms cycles
    MAX_SLIP = 0.05       # the linear range of the tire curve
    GRAVITY = 9.81

    def __init__(self, radius, pulses_per_revolution, sensor_min_speed, slip_stiffness):
        self.radius = radius
        self.pulse_length = 2.0 * math.pi * radius / pulses_per_revolution
        self.v_min = sensor_min_speed
        self.slip_stiffness = slip_stiffness          # B C D, per unit of normal load
        self.w = None                                 # wheel travel
        self.count = None                             # the pulse count unwrapped (count_difference)
        self.raw = None                               # the last count read
        self.x = 0.0                                  # body position
        self.v = 0.0                                  # speed below the sensor's threshold
        self.rest = collections.deque(maxlen=self.REST_SAMPLES)
        self.a_rest = None

    def update(self, count, wheel_speed, accel, held, dt):
        if held or self.a_rest is None:
            self.rest.append(accel)
            self.a_rest = sum(self.rest) / len(self.rest)
        if wheel_speed != 0.0:
            v = v_wheel = wheel_speed * self.radius
        else:
            v = min(max(self.v + (accel - self.a_rest) * dt, -self.v_min), self.v_min)
            v_wheel = 0.0 if held else v
        self.count = count if self.count is None else self.count + count_difference(count, self.raw)
        self.raw = count
        lo = self.count * self.pulse_length
        w = lo if self.w is None else self.w + v_wheel * dt
        pinned = not lo <= w <= lo + self.pulse_length
        if pinned:
            w = min(max(w, lo), lo + self.pulse_length)
        if (held or pinned) and wheel_speed == 0.0:
            v *= max(0.0, 1.0 - dt / self.LEAK_TIME)
        kappa = min(max(accel / (self.GRAVITY * self.slip_stiffness), -self.MAX_SLIP), self.MAX_SLIP)
        travel = 0.0 if self.w is None else w - self.w
        self.x += travel - kappa * abs(travel)
        self.w, self.v = w, v
        return self.x, v - kappa * abs(v)

    # -- state (the controller FMU's get/set state) -------------------------------------------
    def snapshot(self):
        return {"w": self.w, "x": self.x, "v": self.v, "rest": list(self.rest), "a_rest": self.a_rest,
                "count": self.count, "raw": self.raw}

    def restore(self, snap):
        if set(snap) != {"w", "x", "v", "rest", "a_rest", "count", "raw"}:
            raise ValueError("not a state of this estimator")
        if (snap["count"] is None) != (snap["raw"] is None) or snap["raw"] is not None and not (
                isinstance(snap["count"], int) and isinstance(snap["raw"], int) and -COUNTER_HALF <= snap["raw"] < COUNTER_HALF):
            raise ValueError("malformed pulse count")
        self.w, self.x, self.v, self.a_rest = snap["w"], snap["x"], snap["v"], snap["a_rest"]
        self.count, self.raw = snap["count"], snap["raw"]
        self.rest = collections.deque((float(a) for a in snap["rest"]), maxlen=self.REST_SAMPLES)
