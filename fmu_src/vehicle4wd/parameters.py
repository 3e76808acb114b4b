"""The one table of Vehicle4WD's interface: every parameter, input and output.

This table is the single source for the FMU variables (the slave registers exactly these), their
units, ranges and descriptions in modelDescription.xml (vehicle4wd_build/fmus.py), the validation of
values set by a master (`check_value`), and the variable list in docs/variables.md (`markdown_table`).

Names, defaults and units: docs/model.md (their provenance: its "Provenance of the values"). Ranges
are this project's choice: the region where the model's equations are well posed and physically
meaningful; a value outside it is rejected with an FMI error (see vehicle4wd_slave.py).
"""
from dataclasses import dataclass
import math
from typing import Optional

PARAMETER, INPUT, OUTPUT = "parameter", "input", "output"
REAL, INTEGER, BOOLEAN = "Real", "Integer", "Boolean"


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


# Torque-converter tables (docs/model.md, "Torque converter"), exposed as indexed scalar parameters.
TC_SPEED_RATIO = (0.0, 0.50, 0.60, 0.70, 0.80, 0.87, 0.92, 0.94, 0.96, 0.97)
TC_TORQUE_RATIO = (2.2320, 1.5462, 1.4058, 1.2746, 1.1528, 1.0732, 1.0192, 0.9983, 0.9983, 0.9983)
TC_CAPACITY_FACTOR = (12.2938, 12.8588, 13.1452, 13.6285, 14.6163, 16.2675, 19.3503, 22.1046,
                      29.9986, 50.00)
TC_POINTS = len(TC_SPEED_RATIO)


def tc_names(kind):
    """Names of the indexed torque-converter parameters, e.g. tc_speed_ratio_1 ... _10."""
    return [f"tc_{kind}_{i + 1}" for i in range(TC_POINTS)]


PARAMETERS = [
    _p("mass", 1500.0, "kg", 100.0, 20000.0, "Vehicle mass"),
    _p("cg_to_front_axle", 1.4, "m", 0.5, 5.0, "Horizontal distance from CG to front axle"),
    _p("cg_to_rear_axle", 1.6, "m", 0.5, 5.0, "Horizontal distance from CG to rear axle"),
    _p("cg_height", 0.5, "m", 0.0, 3.0, "CG height above ground"),
    _p("wheels_per_axle", 2, "1", 1, 4, "Number of wheels on each axle", INTEGER),
    _p("frontal_area", 3.0, "m2", 0.0, 20.0, "Frontal area"),
    _p("drag_coefficient", 0.4, "1", 0.0, 3.0, "Aerodynamic drag coefficient"),
    _p("air_density", 1.18, "kg/m3", 0.0, 5.0, "Air density"),
    _p("gravity", 9.81, "m/s2", 1.0, 30.0, "Gravitational acceleration"),
    _p("wheel_radius", 0.4064, "m", 0.1, 2.0, "Wheel rolling radius (16 in)"),
    _p("wheel_inertia", 2.0645, "kg.m2", 0.01, 100.0, "Inertia of one wheel"),
    _p("tire_stiffness", 2.0e5, "N/m", 1.0e3, 1.0e8, "Longitudinal carcass stiffness per tire"),
    _p("tire_damping", 1.0e3, "N.s/m", 0.0, 1.0e6, "Longitudinal carcass damping per tire"),
    _p("rolling_resistance", 0.015, "1", 0.0, 0.5, "Rolling resistance coefficient"),
    _p("rolling_resistance_speed", 0.01, "m/s", 1.0e-4, 10.0,
       "Smoothing speed of the rolling-resistance sign (tanh)"),
    _p("rated_load", 3000.0, "N", 100.0, 1.0e5, "Magic Formula rated vertical load"),
    _p("peak_force", 3500.0, "N", 100.0, 1.0e5, "Magic Formula peak longitudinal force at rated load"),
    _p("peak_slip", 0.10, "1", 0.01, 0.5, "Magic Formula slip at the peak force"),
    _p("mf_shape_C", 1.65, "1", 1.05, 1.95, "Magic Formula shape factor C"),
    _p("mf_curvature_E", 0.01, "1", -1.0, 0.9, "Magic Formula curvature factor E"),
    _p("engine_max_power", 150.0e3, "W", 1.0e3, 1.0e6, "Engine maximum power"),
    _p("engine_speed_at_max_power", 4500.0, "rpm", 1000.0, 10000.0, "Engine speed at maximum power"),
    _p("engine_max_speed", 6000.0, "rpm", 1000.0, 15000.0, "Engine maximum speed"),
    _p("engine_stall_speed", 500.0, "rpm", 100.0, 3000.0, "Engine stall speed"),
    _p("engine_inertia", 0.2, "kg.m2", 0.01, 10.0, "Engine (and impeller) inertia"),
    _p("engine_initial_speed", 800.0, "rpm", 0.0, 15000.0, "Engine speed at t = 0"),
    _p("gear_ratio", 2.0, "1", 0.1, 20.0, "Gearbox ratio, turbine : driveshaft"),
    _p("differential_ratio", 4.0, "1", 0.5, 20.0, "Differential ratio, driveshaft : wheel (each axle)"),
    _p("driveshaft_inertia", 12.0, "kg.m2", 0.0, 1000.0, "Driveshaft inertia"),
    _p("initial_speed", 0.0, "m/s", -30.0, 60.0,
       "Vehicle speed at t = 0 (wheels start rolling without slip)"),
    # parking extension (docs/model.md, "Parking")
    _p("brake_max_torque", 4000.0, "N.m", 0.0, 1.0e5, "Total brake torque of the four wheels at brake = 1"),
    _p("brake_stick_speed", 0.01, "rad/s", 1.0e-4, 1.0, "Wheel speed below which the brake can hold the wheels"),
    _p("brake_stick_time", 0.01, "s", 1.0e-3, 1.0,
       "Time constant with which a holding brake brings the wheels to rest"),
    _p("reverse_gear_ratio", 2.0, "1", 0.1, 20.0, "Magnitude of the gearbox ratio in R"),
    _p("engine_idle_speed", 0.0, "rpm", 0.0, 3000.0,
       "Idle governor target speed; 0 = no governor (the paper's engine)"),
    _p("engine_idle_band", 100.0, "rpm", 1.0, 1000.0, "Idle governor proportional band"),
    # what an ECU sees and drives (docs/model.md, "Sensors, actuators, parking brake and faults")
    _p("wheel_pulses_per_revolution", 96, None, 1, 1000, "Pulse edges of the wheel-speed sensor per wheel revolution",
       INTEGER),
    _p("wheel_speed_sensor_min_speed", 0.1, "m/s", 0.0, 2.0,
       "Wheel surface speed below which the wheel-speed sensor reports 0"),
    _p("accelerometer_bias", 0.0, "m/s2", -2.0, 2.0, "Constant offset of the longitudinal accelerometer"),
    _p("engine_time_constant", 0.0, "s", 0.0, 2.0, "First-order lag of the engine torque; 0 = none"),
    _p("brake_time_constant", 0.0, "s", 0.0, 2.0, "First-order lag of the service-brake actuator; 0 = none"),
    _p("gear_shift_time", 0.0, "s", 0.0, 3.0,
       "Time the gearbox transmits nothing after a change of gear; 0 = instant"),
    _p("parking_brake_max_torque", 2500.0, "N.m", 0.0, 1.0e5,
       "Electric parking brake torque at the wheels when fully applied"),
    _p("parking_brake_apply_time", 1.0, "s", 0.01, 10.0,
       "Time the electric parking brake takes from released to applied (and back)"),
    # planar motion for parking (docs/model.md, "Planar motion: steering, pose, yaw, four wheel sensors")
    _p("track_width", 1.6, "m", 0.5, 3.0, "Distance between the left and right wheel centres (both axles)"),
    _p("yaw_radius_of_gyration", 1.5, "m", 0.5, 3.0, "Yaw radius of gyration k_z: yaw inertia I_z = mass k_z^2"),
    _p("max_steering_angle", 35.0, "deg", 1.0, 60.0, "Largest road-wheel angle; the request is clamped to it"),
    _p("steering_rate_max", 25.0, "deg/s", 0.1, 500.0, "Rate limit of the steering actuator at the road wheel"),
    _p("steering_time_constant", 0.0, "s", 0.0, 2.0,
       "First-order lag of the steering actuator behind its rate limit; 0 = pure rate limit"),
    _p("steering_dead_time", 0.0, "s", 0.0, 0.5, "Transport delay of the steering request (bus and EPS)"),
    _p("steering_ratio", 16.0, "1", 1.0, 40.0, "Steering-wheel angle : road-wheel angle"),
    _p("initial_yaw", 0.0, "deg", -180.0, 180.0,
       "Heading at t = 0 in the road plane, from the uphill fall line (0 = facing straight uphill)"),
]
PARAMETERS += [_p(n, v, "1", 0.0, 0.999, f"Torque converter: speed ratio of table point {i + 1}")
               for i, (n, v) in enumerate(zip(tc_names("speed_ratio"), TC_SPEED_RATIO))]
PARAMETERS += [_p(n, v, "1", 0.1, 10.0, f"Torque converter: torque ratio at table point {i + 1}")
               for i, (n, v) in enumerate(zip(tc_names("torque_ratio"), TC_TORQUE_RATIO))]
PARAMETERS += [_p(n, v, "(rad/s)/(N.m)0.5", 0.1, 1000.0,
                  f"Torque converter: capacity factor K at table point {i + 1}")
               for i, (n, v) in enumerate(zip(tc_names("capacity_factor"), TC_CAPACITY_FACTOR))]
PARAMETERS += [
    _p("solver_tolerance", 1.0e-6, "1", 1.0e-12, 1.0e-3,
       "Relative error tolerance of the internal adaptive integrator"),
    _p("solver", 0, None, 0, 1, "Integrator: 0 = adaptive Dormand-Prince 5(4) (accurate, cost varies); "
       "1 = classical Runge-Kutta 4 with fixed substeps (bounded cost per step, for real-time targets)", INTEGER),
    _p("fixed_step", 0.001, "s", 1.0e-5, 0.1,
       "Substep of the fixed-step mode (solver = 1): a communication step H takes ceil(H / fixed_step) equal substeps"),
    _p("use_compiled_kernel", True, None, None, None,
       "Run the compiled C kernel where the FMU ships one for this platform (Linux x86_64); "
       "false: the pure-Python reference implementation of the same equations", BOOLEAN),
]

INPUTS = [
    _i("slope", 15.0, "deg", -45.0, 45.0, "Road incline; positive = vehicle faces uphill"),
    _i("wind_speed", 0.0, "m/s", -50.0, 50.0, "Wind speed; positive = headwind"),
    _i("throttle", 0.4, "1", 0.0, 1.0, "Normalised throttle"),
    _i("brake", 0.0, "1", 0.0, 1.0, "Normalised brake pedal"),
    _i("gear", 1, None, -1, 1, "Gear selector: -1 = R, 0 = N, 1 = D", INTEGER),
    _i("parking_brake", False, None, None, None, "Electric parking brake request", BOOLEAN),
    _i("fault_wheel_sensor", 0, None, 0, 2, "Wheel-speed sensor fault: 0 healthy, 1 frozen, 2 dead", INTEGER),
    _i("fault_brake_efficiency", 1.0, "1", 0.0, 1.0,
       "Factor on the service-brake capacity (fade, circuit loss); 1 = healthy"),
    _i("fault_engine_torque", 1.0, "1", 0.0, 1.0, "Factor on the engine torque (limp mode); 1 = healthy"),
    _i("steering_angle", 0.0, "deg", -60.0, 60.0,
       "Requested road-wheel angle of the single-track front wheel; positive = left"),
    _i("fault_steering", 0, None, 0, 1, "Steering actuator fault: 0 healthy, 1 stuck (holds its angle)", INTEGER),
    _i("fault_wheel_sensor_wheel", 0, None, 0, 4,
       "Wheel that fault_wheel_sensor hits: 0 all (and the axle-average signals), 1 FL, 2 FR, 3 RL, 4 RR", INTEGER),
]

OUTPUTS = [
    _o("vehicle_speed", "m/s", "Vehicle speed V_x"),
    _o("vehicle_speed_kmh", "km/h", "Vehicle speed V_x in km/h"),
    _o("engine_speed", "rpm", "Engine speed"),
    _o("acceleration", "m/s2", "Vehicle acceleration dV_x/dt"),
    _o("NF", "N", "Normal force on each front wheel"),
    _o("NR", "N", "Normal force on each rear wheel"),
    _o("position", "m", "Distance travelled along the road"),
    _o("wheel_speed", "rad/s", "Wheel angular speed (all four wheels)"),
    _o("turbine_speed", "rpm", "Torque-converter turbine speed"),
    _o("engine_torque", "N.m", "Torque delivered by the engine"),
    _o("impeller_torque", "N.m", "Torque-converter impeller (engine load) torque"),
    _o("turbine_torque", "N.m", "Torque-converter turbine torque"),
    _o("speed_ratio", "1", "Torque-converter speed ratio turbine/impeller"),
    _o("slip_front", "1", "Transient longitudinal slip of each front tire"),
    _o("slip_rear", "1", "Transient longitudinal slip of each rear tire"),
    _o("tire_force_front", "N", "Longitudinal force of each front tire"),
    _o("tire_force_rear", "N", "Longitudinal force of each rear tire"),
    _o("drag_force", "N", "Aerodynamic drag force"),
    _o("engine_stalled", None, "True while the engine speed is below the stall speed", BOOLEAN),
    _o("wheel_lift_off", None, "True while a normal load is clamped at zero", BOOLEAN),
    _o("brake_torque", "N.m", "Torque the brakes apply to the wheels (all four, signed)"),
    _o("brake_locked", None, "True while the brake holds the wheels (stuck branch)", BOOLEAN),
    _o("throttle_effective", "1", "Throttle after the idle governor"),
    _o("wheel_pulse_count", None, "Signed wheel-pulse count (counts down in reverse; wraps modulo 2^32)", INTEGER),
    _o("wheel_speed_measured", "rad/s", "Wheel speed as the wheel-speed sensor reports it (0 below its dead band)"),
    _o("acceleration_measured", "m/s2", "Longitudinal accelerometer: dV_x/dt + g sin(slope) + bias"),
    _o("gear_engaged", None, "Gear the gearbox transmits: -1 = R, 1 = D, 0 = N or shifting", INTEGER),
    _o("brake_applied", "1", "Service brake as the actuator delivers it (after its lag)"),
    _o("parking_brake_engaged", None, "True while the electric parking brake is fully applied", BOOLEAN),
    _o("x_position", "m", "X of the rear-axle centre in the road plane (up the fall line)"),
    _o("y_position", "m", "Y of the rear-axle centre in the road plane (left of the fall line)"),
    _o("yaw", "deg", "Heading in the road plane from the uphill fall line, not wrapped"),
    _o("yaw_rate", "deg/s", "Yaw rate (what the gyro reads)"),
    _o("steering_angle_measured", "deg", "Road-wheel angle the steering actuator delivers"),
    _o("steering_wheel_angle", "deg", "Steering-wheel angle: steering_ratio times the road-wheel angle"),
    _o("path_curvature", "1/m", "Curvature of the rear-axle centre's path, tan(steering angle) / wheelbase"),
    _o("pitch", "deg", "Grade along the car, asin(sin(slope) cos(yaw))"),
    _o("lateral_acceleration_measured", "m/s2", "Lateral accelerometer at the CG (positive = left)"),
    *[_o(f"wheel_pulse_count_{w}", None, f"Signed pulse count of the {name} wheel", INTEGER)
      for w, name in (("fl", "front-left"), ("fr", "front-right"), ("rl", "rear-left"), ("rr", "rear-right"))],
    *[_o(f"wheel_speed_measured_{w}", "rad/s", f"Speed of the {name} wheel as its sensor reports it")
      for w, name in (("fl", "front-left"), ("fr", "front-right"), ("rl", "rear-left"), ("rr", "rear-right"))],
    _o("kinematic_limit", None, "True while |V yaw_rate| > 0.4 g: outside the kinematic model's validity", BOOLEAN),
]
WHEELS = ("fl", "fr", "rl", "rr")

# ---- ModelStructure: what each output depends on (build_fmu.py writes it, tests/test_dependencies.py
# checks it against both FMUs). The knowns are the inputs and the parameters.
# - At a communication point (ModelStructure/Outputs) no output depends on an input: the outputs are
#   the values at the end of the last step, the algebraic ones computed with the inputs held during
#   that step (docs/model.md, "Numerics and accuracy"), so an input set now acts on them only
#   through the next step. An output with a direct feedthrough would be listed in
#   STEP_DEPENDENCIES (output -> inputs); none is.
# - In Initialization Mode (ModelStructure/InitialUnknowns) the outputs are those of the start state
#   (docs/model.md, "States and initial conditions": engine at engine_initial_speed, wheels rolling
#   without slip at initial_speed, no carcass deflection) under the start values.
#   INITIAL_DEPENDENCIES lists, for every output, the inputs and parameters its value there depends
#   on. With no slip and no deflection the tires carry no longitudinal force, so the normal loads
#   are the static ones (no transfer), the acceleration is -(drag + m g sin(slope)) / m, and slips,
#   tire forces and lift-off depend on nothing. CONSTANT_FACTOR: (output, known) pairs where the
#   known enters as c * known.
# A new output needs an entry in INITIAL_DEPENDENCIES (a test checks that every output has one).
_STATIC_LOADS = ("slope", "mass", "gravity", "cg_to_front_axle", "cg_to_rear_axle", "wheels_per_axle")
_DRAG = ("wind_speed", "frontal_area", "drag_coefficient", "air_density", "initial_speed")
_ENGINE = ("engine_max_power", "engine_speed_at_max_power", "engine_max_speed", "engine_stall_speed",
           "engine_idle_speed", "engine_idle_band", "engine_initial_speed")     # torque map, fade, governor
# the converter's speeds: the engine's, and the turbine's through the gear from the wheels' (in N the
# turbine turns with the impeller)
_SPEEDS = ("gear", "gear_ratio", "differential_ratio", "reverse_gear_ratio", "engine_initial_speed",
           "initial_speed", "wheel_radius")
_CAPACITY = (*tc_names("speed_ratio"), *tc_names("capacity_factor"))
# a holding brake balances the converter's and the rolling resistance's torque on the wheels
# (Brake.torque, in the wheels' equivalent inertia), else it slides at +- its capacity: the service
# brake's (brake, its actuator starting at the pedal, fault_brake_efficiency) plus the EPB's (engaged
# at the start if parking_brake is)
_BRAKE = ("brake", "brake_max_torque", "fault_brake_efficiency", "parking_brake", "parking_brake_max_torque",
          "brake_stick_speed", "brake_stick_time", "wheel_inertia", "driveshaft_inertia", "rolling_resistance",
          "rolling_resistance_speed", *_STATIC_LOADS, *_SPEEDS, *_CAPACITY, *tc_names("torque_ratio"))
# planar motion: the steering starts where it is asked to be and the car at the initial yaw; with a
# steering angle the front tires, moving at V / cos(delta), slip against wheels that roll with the
# rear ones, and M(delta), the grade along the car and the load transfer bring in the whole loop
_CURVATURE = ("steering_angle", "max_steering_angle", "cg_to_front_axle", "cg_to_rear_axle")
_PLANAR_LOOP = (*_STATIC_LOADS, *_DRAG, *_CURVATURE, "initial_yaw", "yaw_radius_of_gyration", "cg_height",
                "wheel_radius", "tire_damping", "rated_load", "peak_force", "peak_slip", "mf_shape_C", "mf_curvature_E")
_WHEEL_SENSOR = ("fault_wheel_sensor", "fault_wheel_sensor_wheel", "initial_speed", "wheel_radius",
                 "wheel_speed_sensor_min_speed")
STEP_DEPENDENCIES = {}
INITIAL_DEPENDENCIES = {
    "vehicle_speed": ("initial_speed",),
    "vehicle_speed_kmh": ("initial_speed",),
    "engine_speed": ("engine_initial_speed",),
    "acceleration": ("slope", "mass", "gravity", *_DRAG, *_PLANAR_LOOP),
    "NF": _PLANAR_LOOP,
    "NR": _PLANAR_LOOP,
    "position": (),
    "wheel_speed": ("initial_speed", "wheel_radius"),
    "turbine_speed": _SPEEDS,
    "engine_torque": ("throttle", "fault_engine_torque", *_ENGINE),     # the lag starts at the map's torque
    "impeller_torque": (*_SPEEDS, *_CAPACITY),
    "turbine_torque": (*_SPEEDS, *_CAPACITY, *tc_names("torque_ratio")),
    "speed_ratio": _SPEEDS,
    "slip_front": _PLANAR_LOOP,
    "slip_rear": (),
    "tire_force_front": _PLANAR_LOOP,
    "tire_force_rear": (),
    "drag_force": _DRAG,
    "engine_stalled": ("engine_initial_speed", "engine_stall_speed"),
    "wheel_lift_off": _PLANAR_LOOP,
    "brake_torque": (*_BRAKE, *_PLANAR_LOOP),
    "brake_locked": (*_BRAKE, *_PLANAR_LOOP),
    "throttle_effective": ("throttle", "engine_idle_speed", "engine_idle_band", "engine_initial_speed"),
    # §11 (the wheel angle starts at 0; the accelerometer reads dV/dt + g sin(slope) = -drag / m)
    "wheel_pulse_count": (),
    "wheel_speed_measured": _WHEEL_SENSOR,
    "acceleration_measured": ("accelerometer_bias", "mass", *_DRAG, *_PLANAR_LOOP),
    "gear_engaged": ("gear",),
    "brake_applied": ("brake",),
    "parking_brake_engaged": ("parking_brake",),
    # §13 (the pose starts at the origin with the initial yaw, the wheel-angle differences at 0)
    "x_position": (),
    "y_position": (),
    "yaw": ("initial_yaw",),
    "yaw_rate": ("initial_speed", *_CURVATURE),
    "steering_angle_measured": ("steering_angle", "max_steering_angle"),
    "steering_wheel_angle": ("steering_angle", "max_steering_angle", "steering_ratio"),
    "path_curvature": _CURVATURE,
    "pitch": ("slope", "initial_yaw"),
    "lateral_acceleration_measured": ("slope", "mass", "gravity", *_DRAG, *_PLANAR_LOOP),
    **{f"wheel_pulse_count_{w}": () for w in WHEELS},
    **{f"wheel_speed_measured_{w}": (*_WHEEL_SENSOR, "track_width", *_CURVATURE) for w in WHEELS},
    "kinematic_limit": ("initial_speed", "gravity", *_CURVATURE),
}
CONSTANT_FACTOR = {("vehicle_speed", "initial_speed"), ("vehicle_speed_kmh", "initial_speed"),
                   ("engine_speed", "engine_initial_speed"), ("brake_applied", "brake")}

VARIABLES = PARAMETERS + INPUTS + OUTPUTS
INPUT_NAMES = tuple(v.name for v in INPUTS)
BY_NAME = {v.name: v for v in VARIABLES}
DEFAULTS = {v.name: v.start for v in PARAMETERS + INPUTS}


def check_value(name, value):
    """Return None if `value` is allowed for variable `name`, else a message naming the range."""
    var = BY_NAME[name]
    if var.type == REAL:
        if not isinstance(value, (int, float)) or not math.isfinite(value):
            return f"{name} = {value!r} is not a finite number; allowed range [{var.min}, {var.max}] {var.unit}"
    elif var.type == INTEGER and (isinstance(value, bool) or value != int(value)):
        return f"{name} = {value!r} is not an integer; allowed range [{var.min}, {var.max}]"
    elif var.type == BOOLEAN:
        return None if isinstance(value, bool) else f"{name} = {value!r} is not a Boolean"
    if var.min is not None and not (var.min <= value <= var.max):
        unit = "" if var.unit in (None, "1") else f" {var.unit}"
        return f"{name} = {value!r} is outside the allowed range [{var.min}, {var.max}]{unit}"
    return None


def markdown_table(variables):
    """Markdown rows (name | causality | start | unit | range | description) for the README."""
    rows = ["| name | causality | start | unit | range | description |",
            "|---|---|---|---|---|---|"]
    for v in variables:
        start = "" if v.start is None else (str(v.start).lower() if isinstance(v.start, bool) else f"{v.start:g}")
        rng = "" if v.min is None else f"[{v.min:g}, {v.max:g}]"
        rows.append(f"| `{v.name}` | {v.causality} | {start} | {v.unit or ''} | {rng} | {v.description} |")
    return "\n".join(rows)
