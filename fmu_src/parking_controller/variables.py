"""The one table of the parking controller's FMU interface: parameters, inputs, outputs.

It generates the FMU variables (parking_controller_slave.py), their units and ranges in
modelDescription.xml (vehicle4wd_build/fmus.py), the validation of values set by a master (`check_value`) and
the table of docs/variables.md. The interface contract (v2, docs/sil.md) a replacement controller
keeps is INPUTS, the first six OUTPUTS (throttle, brake, gear, parking_brake, done, fault) and the
leg/cruise parameters; the gains, the car's calibration, the monitor's limits and the extra
outputs (leg, phase, references, estimates) are this controller's own.
"""
from dataclasses import dataclass
import math
from typing import Optional

PARAMETER, INPUT, OUTPUT = "parameter", "input", "output"
REAL, INTEGER, BOOLEAN = "Real", "Integer", "Boolean"
MAX_LEGS = 4
# units of this table that the plant's unit table (vehicle4wd.units) does not have:
# name -> (SI base-unit exponents, factor), as FMI 2.0 <BaseUnit> expects
EXTRA_UNITS = {"1/s": ({"s": -1}, 1.0), "s/m": ({"s": 1, "m": -1}, 1.0), "1/m": ({"m": -1}, 1.0),
               "s2/m": ({"s": 2, "m": -1}, 1.0)}


@dataclass(frozen=True)
class Variable:
    name: str
    causality: str
    type: str
    start: Optional[float]
    unit: Optional[str]
    min: Optional[float]
    max: Optional[float]
    description: str


def _p(name, start, unit, lo, hi, description, type_=REAL):
    return Variable(name, PARAMETER, type_, start, unit, lo, hi, description)


def _i(name, start, unit, lo, hi, description, type_=REAL):
    return Variable(name, INPUT, type_, start, unit, lo, hi, description)


def _o(name, unit, description, type_=REAL):
    return Variable(name, OUTPUT, type_, None, unit, None, None, description)


LEG_NAMES = tuple(f"leg_{i}_distance" for i in range(1, MAX_LEGS + 1))

PARAMETERS = [
    _p(LEG_NAMES[0], -5.0, "m", -100.0, 100.0,
       "Signed length of leg 1 (negative = reverse); 0 ends the list of legs"),
    *[_p(n, 0.0, "m", -100.0, 100.0, f"Signed length of leg {i + 2}; 0 ends the list of legs")
      for i, n in enumerate(LEG_NAMES[1:])],
    _p("cruise_speed", 5.0, "km/h", 0.5, 20.0, "Highest speed of the speed profile"),
    _p("creep_speed", 0.6, "km/h", 0.1, 5.0, "Lowest speed of the profile before the stop (creep band)"),
    _p("creep_distance", 0.15, "m", 0.0, 5.0, "Distance before the target from which the profile is at creep speed"),
    _p("acceleration", 0.4, "m/s2", 0.05, 3.0, "Rate at which the speed reference may rise"),
    _p("deceleration", 0.3, "m/s2", 0.05, 3.0,
       "Deceleration of the profile v_ref = sqrt(2 a |distance to go|)"),
    _p("speed_kp", 0.6, "s/m", 0.0, 10.0, "Speed loop proportional gain (effort per m/s of error)"),
    _p("speed_ki", 0.6, "1/m", 0.0, 50.0, "Speed loop integral gain (effort per m of integrated error)"),
    _p("acceleration_feedforward", 0.1, "s2/m", 0.0, 10.0,
       "Effort per m/s2 of the speed reference's rate (feed-forward of the profile)"),
    _p("anti_windup_time", 0.3, "s", 0.01, 10.0, "Back-calculation time constant of the integrator"),
    _p("throttle_max", 0.6, "1", 0.05, 1.0, "Highest throttle the controller commands"),
    _p("brake_gain", 1.5, "1", 0.1, 10.0, "Brake per unit of negative effort"),
    _p("hold_brake", 1.0, "1", 0.1, 1.0, "Brake that holds the vehicle at each start and at the end"),
    _p("settle_time", 0.5, "s", 0.0, 10.0, "Time at rest with the brake held before a start (gear engaged)"),
    _p("release_rate", 0.6, "1/s", 0.05, 20.0, "Rate at which the hold brake is released"),
    _p("hold_margin", 0.1, "1", 0.0, 1.0, "Brake added to the level at which a roll-back began, to hold the vehicle"),
    _p("reapply_rate", 4.0, "1/s", 0.1, 50.0, "Rate at which the brake is re-applied when the vehicle rolls back"),
    _p("throttle_ramp", 0.4, "1/s", 0.01, 10.0, "Rate of the throttle rise under the brake once a roll-back showed the slope"),
    _p("rollback_speed", 0.005, "m/s", 1e-4, 0.5, "Backward speed that counts as a roll-back"),
    _p("rollback_distance", 0.003, "m", 0.0, 0.1, "Backward travel since the release began that counts as a roll-back"),
    _p("go_speed", 0.02, "m/s", 1e-4, 0.5, "Speed in the leg's direction at which the speed loop takes over"),
    _p("go_distance", 0.005, "m", 0.0, 0.5, "Travel in the leg's direction since the release began before the speed loop takes over"),
    _p("stop_brake_rate", 3.0, "1/s", 0.1, 100.0, "Rate at which the brake is applied to stop at a leg's end"),
    _p("stop_deceleration", 1.0, "m/s2", 0.1, 10.0, "Deceleration assumed to predict the stopping distance"),
    _p("stop_lag", 0.05, "s", 0.0, 2.0, "Brake build-up time assumed to predict the stopping distance"),
    _p("standstill_speed", 0.01, "m/s", 1e-5, 0.5, "Speed below which the vehicle counts as stopped"),
    _p("standstill_time", 0.3, "s", 0.0, 10.0, "Time below standstill_speed before a leg counts as ended"),
]

# the car as this ECU knows it: its calibration, the plant's values of the same names (the SSP
# binds them alike); tire_slip_stiffness is B C D of the plant's Magic Formula (its C_k per unit of
# normal load) at the plant's defaults
CALIBRATION = [
    _p("wheel_radius", 0.4064, "m", 0.1, 2.0, "Wheel rolling radius (the odometry's scale)"),
    _p("wheel_pulses_per_revolution", 96, None, 1, 1000, "Pulse edges of the wheel-speed sensor per revolution",
       INTEGER),
    _p("wheel_speed_sensor_min_speed", 0.1, "m/s", 0.0, 2.0,
       "Wheel surface speed below which the wheel-speed sensor reads 0"),
    _p("tire_slip_stiffness", 27.120493580731985, "1", 1.0, 1000.0,
       "Tire slip stiffness per unit of normal load (Magic Formula B C D), for the slip correction"),
]

# the safety monitor (ecu.py): any of these latches `fault`, full brake and EPB
MONITOR = [
    _p("monitor_reverse_distance", 0.06, "m", 0.005, 1.0,
       "Travel against the leg's direction (from the furthest point reached) that is a fault"),
    _p("monitor_overspeed", 2.0, "km/h", 0.1, 20.0, "Speed above cruise_speed that is a fault"),
    _p("monitor_overshoot_distance", 0.15, "m", 0.01, 5.0, "Travel past a leg's target that is a fault"),
    _p("monitor_motion_speed", 0.3, "m/s", 0.05, 5.0,
       "Speed from the accelerometer, with no wheel-speed signal, that is a wheel-sensor fault"),
    _p("monitor_start_timeout", 10.0, "s", 1.0, 100.0,
       "Longest hold or brake release of a leg (gear not engaged, or the car does not go)"),
    _p("monitor_leg_tolerance", 0.03, "m", 0.001, 1.0,
       "Distance from its target (by the odometry) at which a leg that ended is a fault"),
]
PARAMETERS += CALIBRATION + MONITOR

# the ECU's sensors: the plant's outputs of the same names (docs/ecu.md)
INPUTS = [
    _i("wheel_pulse_count", 0, None, -2147483648, 2147483647,
       "Signed wheel-pulse count (from the plant; wraps modulo 2^32)", INTEGER),
    _i("wheel_speed_measured", 0.0, "rad/s", -1.0e4, 1.0e4, "Measured wheel speed, 0 below the sensor's minimum "
       "(from the plant)"),
    _i("acceleration_measured", 0.0, "m/s2", -1.0e3, 1.0e3, "Longitudinal accelerometer (from the plant)"),
    _i("gear_engaged", 0, None, -1, 1, "Gear the gearbox transmits: -1, 0 (N or shifting), 1 (from the plant)",
       INTEGER),
    _i("brake_locked", False, None, None, None, "The brakes hold the wheels (from the plant)", BOOLEAN),
    _i("parking_brake_engaged", False, None, None, None, "The parking brake is fully applied (from the plant)",
       BOOLEAN),
]

FAULTS = {1: "moved against the leg's direction beyond monitor_reverse_distance",
          2: "faster than cruise_speed + monitor_overspeed",
          3: "passed the leg's target by more than monitor_overshoot_distance",
          4: "wheel sensor implausible: pulses stopped while it reports a speed (frozen), or the count jumped",
          5: "motion with no wheel-speed signal (accelerometer beyond monitor_motion_speed)",
          6: "a hold or brake release lasted longer than monitor_start_timeout",
          7: "the parked car moved",
          8: "a leg ended farther than monitor_leg_tolerance from its target"}

OUTPUTS = [
    _o("throttle", "1", "Throttle command (to the plant)"),
    _o("brake", "1", "Brake command (to the plant)"),
    _o("gear", None, "Gear command: -1 = R, 0 = N, 1 = D (to the plant)", INTEGER),
    _o("parking_brake", None, "Electric parking brake request (to the plant)", BOOLEAN),
    _o("done", None, "True once the last leg has ended and the car is held by the parking brake in N", BOOLEAN),
    _o("fault", None, "0 = none, else the safety monitor's code (docs/sil.md): latched, the car held", INTEGER),
    _o("leg", None, "Current leg (1-based); 0 when done", INTEGER),
    _o("phase", None, "0 hold, 1 release, 2 drive, 3 stop, 4 done", INTEGER),
    _o("speed_reference", "m/s", "Signed speed reference of the profile"),
    _o("position_target", "m", "Position at which the current leg ends (odometry frame)"),
    _o("position_estimate", "m", "Position from the odometry (0 at the start)"),
    _o("speed_estimate", "m/s", "Speed the law is given (from the sensors)"),
]

# ModelStructure (as the plant's, vehicle4wd/parameters.py): at a communication point no output
# depends on an input (fmi2DoStep computes the outputs from the inputs at its start and holds them
# over the step), so STEP_DEPENDENCIES is empty; in Initialization Mode the outputs are those of the
# controller before its first step, which depend on these parameters only (the first leg's sign and
# length, the hold brake).
STEP_DEPENDENCIES = {}
INITIAL_DEPENDENCIES = {
    "throttle": (),
    "brake": ("hold_brake",),
    "gear": (LEG_NAMES[0],),
    "parking_brake": (LEG_NAMES[0],),     # the law's done (no legs), before the first step
    "done": (),                           # also needs the plant's parking_brake_engaged, seen at the first step
    "fault": (),
    "position_estimate": (),
    "speed_estimate": (),
    "leg": (LEG_NAMES[0],),
    "phase": (LEG_NAMES[0],),
    "speed_reference": (),
    "position_target": (LEG_NAMES[0],),
}
CONSTANT_FACTOR = {("position_target", LEG_NAMES[0]), ("brake", "hold_brake")}

VARIABLES = PARAMETERS + INPUTS + OUTPUTS
BY_NAME = {v.name: v for v in VARIABLES}
DEFAULTS = {v.name: v.start for v in PARAMETERS + INPUTS}


def check_value(name, value):
    """None if `value` is allowed for variable `name`, else a message naming the allowed range."""
    var = BY_NAME[name]
    if var.type == BOOLEAN:
        return None if isinstance(value, bool) else f"{name} = {value!r} is not a Boolean"
    if var.type == INTEGER and (isinstance(value, bool) or not isinstance(value, int)):
        return f"{name} = {value!r} is not an integer; allowed range [{var.min}, {var.max}]"
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return f"{name} = {value!r} is not a finite number; allowed range [{var.min}, {var.max}] {var.unit}"
    if not var.min <= value <= var.max:
        unit = "" if var.unit in (None, "1") else f" {var.unit}"
        return f"{name} = {value!r} is outside the allowed range [{var.min}, {var.max}]{unit}"
    return None


def check_consistency(values):
    """None if the parameter set is consistent, else the message (checked at initialization)."""
    legs = [values[n] for n in LEG_NAMES]
    if 0.0 in legs:
        first_zero = legs.index(0.0)
        late = [LEG_NAMES[i] for i in range(first_zero + 1, MAX_LEGS) if legs[i] != 0.0]
        if late:
            return (f"{', '.join(late)} must be 0: {LEG_NAMES[first_zero]} = 0 ends the list of legs")
    short = [n for n, d in zip(LEG_NAMES, legs) if d != 0.0 and abs(d) < 0.01]
    if short:
        return f"{', '.join(short)}: a leg must be at least 0.01 m long (or 0 to end the list)"
    if values["creep_speed"] >= values["cruise_speed"]:
        return (f"creep_speed = {values['creep_speed']!r} km/h must be below "
                f"cruise_speed = {values['cruise_speed']!r} km/h")
    return None
