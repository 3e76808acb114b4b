"""The reference ECU's safety monitor (fmu_src/parking_controller/monitor.py) in process, on
scripted sensor signals, for the checks of the actuators and of the pulse rate: the fault each
raises, how soon, what does not trip it (a healthy lagging brake, a roll-back against the gear
with the tires pushing the right way, a 100 ms freeze of the sensors), the safe state's hold by the
drive, and the pulse counter over its whole int32 range. Closed-loop: tests/test_campaign.py."""
import math

import pytest

from parking_controller.ecu import ReferenceEcu
from parking_controller.estimator import count_difference
from parking_controller.law import HOLD
from parking_controller.monitor import AGAINST_GEAR, BRAKE_NOT_DELIVERED, PULSE_RATE, SENSOR_FAULT
from parking_controller.variables import BY_NAME, DEFAULTS

DT = 0.01
R, Z = DEFAULTS["wheel_radius"], DEFAULTS["wheel_pulses_per_revolution"]
PULSE = 2.0 * math.pi * R / Z
G6 = 9.81 * math.sin(math.radians(6.0))
INT32_MIN, INT32_MAX = -2 ** 31, 2 ** 31 - 1


class Car:
    """A scripted car: position x, speed v (m/s), a first-order brake actuator (time constant
    `lag`) behind the ECU's command, a count offset (a counter anywhere in its range)."""

    def __init__(self, leg, lag=0.15, offset=0, accel=G6):
        self.ecu = ReferenceEcu({**DEFAULTS, "leg_1_distance": leg})
        self.s = 1 if leg > 0 else -1
        self.x = self.v = 0.0
        self.applied = DEFAULTS["hold_brake"]
        self.lag, self.offset, self.accel = lag, offset, accel
        self.out = self.ecu.outputs()

    def sensors(self, **over):
        wheel = self.v / R if abs(self.v) >= DEFAULTS["wheel_speed_sensor_min_speed"] else 0.0
        count = (math.floor(self.x / PULSE) + self.offset - INT32_MIN) % 2 ** 32 + INT32_MIN
        held = self.applied > 0.5 and abs(self.v) < 1e-3
        sensors = {"wheel_pulse_count": count, "wheel_speed_measured": wheel, "acceleration_measured": self.accel,
                   "gear_engaged": self.out["gear"], "brake_locked": held, "parking_brake_engaged": False,
                   "brake_applied": self.applied}
        sensors.update(over)
        return sensors

    def step(self, v=None, brake_fails=False, accel=None, **over):
        if accel is not None:
            self.accel = accel
        if v is not None:
            self.x += v * DT
            self.v = v
        target = 0.0 if brake_fails else self.out["brake"]
        self.applied += (target - self.applied) * DT / self.lag if self.lag else target - self.applied
        self.out = self.ecu.step(DT, self.sensors(**over))
        return self.out

    def until_drive(self):
        for _ in range(1000):
            self.step()
            if self.ecu.law.phase != HOLD:
                return
        raise AssertionError("never released")


def test_count_difference_is_modulo_2_to_the_32():
    assert count_difference(INT32_MIN, INT32_MAX) == 1 and count_difference(INT32_MAX, INT32_MIN) == -1
    assert count_difference(5, -3) == 8 and count_difference(-3, 5) == -8
    assert count_difference(INT32_MIN + 10, INT32_MAX - 10) == 21


def test_the_pulse_count_has_the_whole_int32_range():
    var = BY_NAME["wheel_pulse_count"]
    assert (var.min, var.max) == (INT32_MIN, INT32_MAX)


@pytest.mark.parametrize("offset", [0, INT32_MAX - 40, INT32_MIN - 40 + 2 ** 32, INT32_MIN + 3])
def test_driving_across_the_counter_wrap_is_healthy_and_the_odometry_continuous(offset):
    """A leg of 2 m at 0.5 m/s whose count passes INT32_MAX -> INT32_MIN (or starts at
    INT32_MIN): no fault, the odometry follows the true travel (75 pulses)."""
    car = Car(2.0, offset=offset)
    car.until_drive()
    for _ in range(400):
        car.step(v=0.5)
        if car.ecu.x > 1.9:
            break
    assert car.out["fault"] == 0 and car.ecu.x > 1.9
    assert abs(car.ecu.x - car.x) < 2 * PULSE


def test_a_healthy_lagging_brake_is_no_fault_a_lost_one_is_fault_9_within_0_3_s():
    healthy = Car(-2.0)
    for _ in range(300):
        healthy.step()                                # the hold, the release: the brake follows its commands
    assert healthy.out["fault"] == 0
    lost = Car(-2.0, lag=0.15)
    for k in range(300):
        out = lost.step(brake_fails=k >= 10)          # the actuator drains to 0 from t = 0.1 s
        if out["fault"]:
            break
    assert out["fault"] == BRAKE_NOT_DELIVERED
    assert 0.1 <= k * DT <= 0.1 + 0.3
    assert (out["brake"], out["parking_brake"]) == (1.0, True)


def test_a_brake_lost_with_the_slope_against_the_leg_is_held_by_the_drive():
    """Uphill leg (D facing uphill): the safe state keeps D and raises the throttle against the
    roll-back until the parking brake is engaged, then lets it go."""
    car = Car(2.0)
    car.until_drive()
    for k in range(100):
        out = car.step(v=-0.05 if k > 20 else 0.0, brake_fails=True)
        if out["fault"]:
            break
    assert out["fault"] == BRAKE_NOT_DELIVERED and out["gear"] == 1
    throttles = [car.step(v=-0.1, brake_fails=True)["throttle"] for _ in range(20)]
    assert throttles[-1] > throttles[0] > 0.0 and max(throttles) <= DEFAULTS["hold_throttle_max"]
    assert car.step(v=0.0, parking_brake_engaged=True)["throttle"] == 0.0


def test_a_brake_lost_with_the_slope_along_the_leg_goes_to_neutral():
    car = Car(-2.0)                                   # R with the car facing uphill: downhill leg
    for k in range(100):
        out = car.step(brake_fails=k >= 10)
        if out["fault"]:
            break
    assert out["fault"] == BRAKE_NOT_DELIVERED and out["gear"] == 0 and out["throttle"] == 0.0


def test_a_brake_delivered_that_does_not_hold_is_fault_9_at_the_first_pulse():
    """A hold (brake delivered at 1, wheels locked for a while), then the wheels turn (a faded
    brake: it delivers, nothing holds): fault 9 at the first pulse."""
    car = Car(2.0)
    for _ in range(40):
        car.step()                                    # held at rest: brake_locked
    assert car.ecu.law.phase == HOLD and car.out["fault"] == 0
    for k in range(20):
        out = car.step(v=-0.3, brake_locked=False)
        if out["fault"]:
            break
    assert out["fault"] == BRAKE_NOT_DELIVERED and car.x > -2 * PULSE


def test_moving_against_the_gear_with_the_tires_pushing_that_way_is_fault_10():
    """D engaged, the car moving backwards while the tires push backwards (a gearbox in R that
    reports D): fault 10 within the confirmation time; a roll-back in D under gravity (the tires
    push forwards) is not."""
    rollback = Car(2.0, accel=G6)
    rollback.until_drive()
    while rollback.applied > 0.7:
        rollback.step()
    for _ in range(5):
        rollback.step(v=-0.04, accel=G6 - 0.2)        # gravity: the tires' force forwards
    assert rollback.out["fault"] != AGAINST_GEAR
    lying = Car(2.0, accel=0.0)
    lying.until_drive()
    while lying.applied > 0.7:                         # the brake released (below the hold level)
        lying.step()
    for k in range(50):
        out = lying.step(v=-0.05 - 0.01 * k, accel=-0.6)
        if out["fault"]:
            break
    assert out["fault"] == AGAINST_GEAR and out["gear"] == 0 and k * DT <= 0.25


@pytest.mark.parametrize("factor", [2.0, 0.5])
def test_a_pulse_count_doubled_or_halved_is_fault_11_within_the_window(factor):
    car = Car(5.0)
    car.until_drive()
    base = None
    for k in range(300):
        true = math.floor((car.x + 0.8 * DT) / PULSE)
        if k >= 100:
            base = base if base is not None else true
            true = int(base + (true - base) * factor)
        out = car.step(v=0.8, wheel_pulse_count=true)
        if out["fault"]:
            break
    assert out["fault"] == PULSE_RATE, out["fault"]
    assert 0.3 <= (k - 100) * DT <= DEFAULTS["monitor_pulse_window"] + DEFAULTS["monitor_confirm_time"] + 0.05


def test_a_100_ms_freeze_of_every_sensor_trips_nothing_a_lasting_one_does():
    def drive(freeze_steps):
        car = Car(8.0)
        car.until_drive()
        frozen = None
        for k in range(200):
            over = {}
            if 50 <= k < 50 + freeze_steps:
                frozen = frozen or car.sensors()
                over = frozen
            out = car.step(v=1.4, **over)
            if out["fault"]:
                return out["fault"]
        return 0
    assert drive(10) == 0
    assert drive(100) == SENSOR_FAULT
