"""What a parking ECU measures (docs/model.md, "Sensors, actuators, parking brake and faults").

- Wheel-speed sensor: a direction-detecting pulse wheel on each wheel (all four turn at w_w). The
  wheel angle theta_w (a state of the model, d theta_w/dt = w_w) gives the signed pulse count
  floor(theta_w * z / 2 pi) for z pulse edges per revolution; the measured speed is w_w while the
  wheel's surface speed |w_w| r is at least the sensor's dead band v_min, else 0.
- Per-wheel sensors (planar motion): the same pulse wheel and dead band on each wheel, its angle
  theta_w -+ phi of its axle (- left, + right); `pulse_count` is the one routine of every count.
- Accelerometer: body-fixed and longitudinal with pitch off, so it reads the kinematic
  acceleration plus the component of gravity along the car, dV_x/dt - b (dpsi/dt)^2 + g sin(beta)
  cos(psi) + bias: at rest on a slope g sin(beta) cos(psi), the signal from which an ECU estimates
  the slope.
- fault_wheel_sensor acts on the wheel that fault_wheel_sensor_wheel names (0: every wheel and the
  axle average); a change of either keeps the values every sensor reports at that moment.
- Sensor faults (input fault_wheel_sensor): 1 frozen, the count and the speed keep the values they
  reported when the fault began; 2 dead, the speed reads 0 and the count keeps its value. The
  model's choice for a change between the two fault kinds: the values reported at that moment are
  kept (so 2 -> 1 freezes the speed at the 0 the dead sensor reported). Faults never touch the
  physics.
"""
import math

HEALTHY, FROZEN, DEAD = 0, 1, 2
SENSOR_FAULTS = (HEALTHY, FROZEN, DEAD)
SENSOR_WHEELS = (0, 1, 2, 3, 4)      # fault_wheel_sensor_wheel: all, FL, FR, RL, RR
TWO_PI = 2.0 * math.pi
COUNTER_MODULUS, COUNTER_HALF = 1 << 32, 1 << 31      # the pulse count is an int32 that wraps


class WheelSpeedSensor:
    def __init__(self, pulses_per_revolution, min_speed_m_per_s, wheel_radius_m):
        self.pulses_per_revolution = pulses_per_revolution
        self.min_speed = min_speed_m_per_s
        self.radius = wheel_radius_m

    def pulse_count(self, wheel_angle_rad):
        """Signed count of pulse edges since t = 0 (an int), wrapped modulo 2**32 into the int32 range
        (two's complement) as an ECU's 32-bit counter wraps: kernel.c pulse_count."""
        count = math.floor(wheel_angle_rad * self.pulses_per_revolution / TWO_PI)
        return (count + COUNTER_HALF) % COUNTER_MODULUS - COUNTER_HALF

    def measured_speed(self, wheel_speed_rad_per_s):
        """w_w [rad/s], or 0 inside the dead band |w_w| r < v_min."""
        return wheel_speed_rad_per_s if abs(wheel_speed_rad_per_s) * self.radius >= self.min_speed else 0.0

    @staticmethod
    def faulty(fault, held, count, speed):
        """(count, speed) as reported under `fault`; `held` = (count, speed) reported when it began."""
        if fault == HEALTHY:
            return count, speed
        return (held[0], held[1]) if fault == FROZEN else (held[0], 0.0)


class Accelerometer:
    def __init__(self, bias_m_per_s2):
        self.bias = bias_m_per_s2

    def reading(self, acceleration, gravity_along):
        """dV_x/dt + g sin(beta) + bias [m/s^2]; gravity_along = g sin(beta)."""
        return acceleration + gravity_along + self.bias
