"""The parking SSP system: the plant and controller FMUs, the interface contract between them
(SIGNALS: what a controller may read and drive; `connections` wires what a controller declares),
and the manoeuvre files (test_harness/sil/manoeuvres/NAME.toml) whose values a system
binds. build_ssp writes dist/ParkingManoeuvre.ssp (with the `parallel_park` manoeuvre's values).

A manoeuvre file names the SSP parameter values it overrides:

    description = "..."
    stop_time = 30.0              # s, the experiment (> 0)
    step_size = 0.01              # s, the communication step (> 0, a whole number of ns)
    [vehicle]                     # plant parameters and unconnected inputs (slope ...)
    slope = 6.0
    [controller]
    leg_1_distance = -4.0

Every key is checked (files.py): unknown keys and sections are refused with the nearest valid
name; a value must have the type of its variable (Real, Integer, Boolean) and be in its range.
"""
from dataclasses import dataclass, field
from pathlib import Path

from . import slots, ssp
from .files import FileError, check_keys, find_toml, nearest, number, text, typed_value
from .paths import DIST, MANOEUVRE_DIR

PLANT, CONTROLLER = "vehicle", "controller"
PLANT_SOURCE, CONTROLLER_SOURCE = "resources/Vehicle4WD.fmu", "resources/ParkingController.fmu"
# the interface contract: the plant's outputs a controller may read (contract v3: v2 and the
# steering, gyro, lateral accelerometer and four wheel counters; v2: the sensors; v1: the true
# vehicle_speed and position) and the plant's inputs it may drive (v3: also the steering). A
# controller is wired to those of its inputs and outputs it declares (`connections`): the
# reference ECU (v3) to the sensors, a v2 one to the v2 sensors, a v1 one to vehicle_speed and
# position.
TO_CONTROLLER = ("vehicle_speed", "position", "wheel_pulse_count", "wheel_speed_measured", "acceleration_measured",
                 "gear_engaged", "brake_locked", "parking_brake_engaged", "brake_applied",
                 # contract v3: the steering, the gyro, the lateral accelerometer, the four wheel counters
                 "steering_angle_measured", "yaw_rate", "lateral_acceleration_measured",
                 "wheel_pulse_count_fl", "wheel_pulse_count_fr", "wheel_pulse_count_rl", "wheel_pulse_count_rr")
TO_PLANT = ("throttle", "brake", "gear", "parking_brake", "steering_angle")
REQUIRED_OUTPUTS = ("throttle", "brake", "gear")
# unconnected outputs that are connectors too, where the FMU has them: engines that record only
# connectors (fmpy.ssp.simulate_ssp) then record what the metrics need
MEASURED = {PLANT: ("position", "vehicle_speed"), CONTROLLER: ("done", "fault")}
# the connections of the reference controller (dist/ParkingController.fmu), for reference
V1_CONNECTIONS = [(PLANT, n, CONTROLLER, n) for n in TO_CONTROLLER[:2]] + \
                 [(CONTROLLER, n, PLANT, n) for n in TO_PLANT[:3]]
V2_CONNECTIONS = [(PLANT, n, CONTROLLER, n) for n in TO_CONTROLLER[2:8]] + \
                 [(CONTROLLER, n, PLANT, n) for n in TO_PLANT[:4]]
CONNECTIONS = [(PLANT, n, CONTROLLER, n) for n in TO_CONTROLLER[2:]] + [(CONTROLLER, n, PLANT, n) for n in TO_PLANT]


def connections(controller_md):
    """The connections (from, output, to, input) of a controller with model description
    `controller_md`: each of TO_CONTROLLER it has as an input, each of TO_PLANT it has as an
    output. It must drive throttle, brake and gear, and read something of the plant."""
    causality = {v.name: v.causality for v in controller_md.modelVariables}
    reads = [n for n in TO_CONTROLLER if causality.get(n) == "input"]
    drives = [n for n in TO_PLANT if causality.get(n) == "output"]
    missing = [n for n in REQUIRED_OUTPUTS if n not in drives]
    if missing or not reads:
        raise ValueError(f"controller: the FMU has no output {', '.join(missing)}" if missing else
                         f"controller: the FMU reads none of the plant's signals ({', '.join(TO_CONTROLLER)}: "
                         "see the interface contract)")
    return [(PLANT, n, CONTROLLER, n) for n in reads] + [(CONTROLLER, n, PLANT, n) for n in drives]


# the manoeuvre the shipped SSP carries: the values it binds
SSP_MANOEUVRE = "parallel_park"
MANOEUVRE_KEYS = ("description", "stop_time", "step_size", PLANT, CONTROLLER, "slot")


def _connectors(md, component, wiring):
    """Connectors of `component` (name, kind, type) for the variables connected by `wiring`, from
    its model description."""
    by_name = {v.name: v for v in md.modelVariables}
    names = [(b, "output") for a, b, _, _ in wiring if a == component]
    names += [(d, "input") for _, _, c, d in wiring if c == component]
    missing = [n for n, _ in names if n not in by_name]
    if missing:
        raise ValueError(f"{component}: the FMU has no variable {', '.join(missing)} (see the interface contract)")
    names += [(n, "output") for n in MEASURED[component]
              if n in by_name and by_name[n].causality == "output" and (n, "output") not in names]
    return [(n, kind, by_name[n].type) for n, kind in names]


def parking_system(plant_fmu, controller_fmu, manoeuvre=SSP_MANOEUVRE):
    """The SSP System of the parking manoeuvre: both FMUs, their connections, the parameter
    values and the experiment of `manoeuvre` (a Manoeuvre, or a manoeuvre file's name or path)."""
    from fmpy.model_description import read_model_description

    controller_md = read_model_description(str(controller_fmu))
    wiring = connections(controller_md)
    plant_md = read_model_description(str(plant_fmu))
    components = [ssp.Component(PLANT, PLANT_SOURCE, _connectors(plant_md, PLANT, wiring)),
                  ssp.Component(CONTROLLER, CONTROLLER_SOURCE, _connectors(controller_md, CONTROLLER, wiring))]
    system = ssp.System("ParkingManoeuvre", components, wiring)
    if not isinstance(manoeuvre, Manoeuvre):
        manoeuvre = load_manoeuvre(manoeuvre)
    manoeuvre.apply(system, {PLANT: plant_fmu, CONTROLLER: controller_fmu})
    return system


def build_ssp(dest=DIST / "ParkingManoeuvre.ssp", plant_fmu=None, controller_fmu=DIST / "ParkingController.fmu",
              manoeuvre=SSP_MANOEUVRE):
    """Write the .ssp archive of the parking manoeuvre (a Manoeuvre, or a manoeuvre file's name
    or path) with the given FMUs."""
    plant_fmu = plant_fmu or DIST / "Vehicle4WD.fmu"
    system = parking_system(plant_fmu, controller_fmu, manoeuvre)
    return ssp.write_ssp(system, dest, {PLANT_SOURCE: plant_fmu, CONTROLLER_SOURCE: controller_fmu})


def _bound(x):
    try:
        return float(x) if x is not None else None
    except ValueError:
        return None


@dataclass
class Manoeuvre:
    name: str
    description: str
    stop_time: float
    step_size: float
    values: dict = field(default_factory=dict)     # component -> {name: value}
    path: str = ""                                  # the file, for error messages
    slot: object = None                             # slots.Slot of a slot manoeuvre

    def apply(self, system, fmus=None):
        """Set this manoeuvre's experiment and values in `system`; names, types and ranges are
        checked against the FMUs' model descriptions (`fmus`: component -> FMU file or folder),
        when given."""
        system.stop_time, system.step_size = self.stop_time, self.step_size
        where = self.path or f"manoeuvre {self.name}"
        for component, values in self.values.items():
            known = None
            if fmus is not None:
                from fmpy.model_description import read_model_description
                md = read_model_description(str(fmus[component]))
                known = {v.name: v for v in md.modelVariables if v.causality in ("parameter", "input")}
            for name, value in values.items():
                if known is not None:
                    var = known.get(name)
                    if var is None:
                        valid = sorted(known)
                        raise FileError(where, f"{component}.{name}", f"{component} has no parameter or input "
                                        f"{name!r}{nearest(name, valid)}")
                    if any(name == d for _, _, c, d in system.connections if c == component):
                        raise FileError(where, f"{component}.{name}", "is connected (set by the other FMU), "
                                        "not a parameter")
                    value = typed_value(where, f"{component}.{name}", name, var.type, value,
                                        _bound(var.min), _bound(var.max))
                    comp = system.component(component)
                    comp.parameters[name] = (var.type, ssp._coerce(var.type, value))
                else:
                    system.set_parameter(component, name, value)


def load_manoeuvre(name_or_path, folder=MANOEUVRE_DIR):
    """A manoeuvre by name (test_harness/sil/manoeuvres/NAME.toml) or by path, its keys and
    experiment checked (its values are checked against the FMUs when applied)."""
    path, data = find_toml(name_or_path, folder, "manoeuvre")
    check_keys(path, data, MANOEUVRE_KEYS, required=("stop_time", "step_size"), sections=(PLANT, CONTROLLER, "slot"))
    stop = number(path, "stop_time", data["stop_time"], minimum=0.0, strict_minimum=True)
    step = number(path, "step_size", data["step_size"], minimum=0.0, strict_minimum=True, maximum=stop)
    if abs(round(step * 1e9) - step * 1e9) > 1e-3:
        raise FileError(path, "step_size", f"must be a whole number of nanoseconds, got {step!r}")
    values = {}
    for c in (PLANT, CONTROLLER):
        for name, value in data.get(c, {}).items():
            if isinstance(value, dict) or (not isinstance(value, (bool, int, float))):
                raise FileError(path, f"{c}.{name}", f"must be a number or true/false, got {value!r}")
        if data.get(c):
            values[c] = dict(data[c])
    slot = None
    if "slot" in data:
        slot = slots.parse_slot(path, data["slot"])
        for c, derived in ((PLANT, slot.vehicle_values()), (CONTROLLER, slot.controller_values())):
            twice = sorted(set(derived) & set(values.get(c, {})))
            if twice:
                raise FileError(path, f"{c}.{twice[0]}", "is set by the [slot] section")
            values[c] = {**derived, **values.get(c, {})}
    return Manoeuvre(Path(path).stem, text(path, "description", data.get("description", "")), stop, step,
                     values, str(path), slot)
