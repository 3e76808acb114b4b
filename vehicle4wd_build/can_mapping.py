"""The one CAN mapping table of the plant's ECU interface: which variable travels in which frame,
with which resolution, range, bits and cycle time, and how the plant reacts when a request frame
is missing. dist/Vehicle4WD.dbc (dbc.py), the encoder/decoder (codec.py) and the table in
docs/hil.md (`markdown_table`) are all generated from FRAMES below.

Names, types, units and descriptions come from the variable tables: the plant's
(vehicle4wd.parameters) and the reference controller's (parking_controller.variables). A request
signal is a plant input (its range is the plant's); a plant signal is an output, whose range on
the bus is chosen here (outputs have no range in the plant's table).

Frame layout (every frame, 8 bytes, Intel byte order), AUTOSAR E2E profile 1 (e2e_profile.py):
  byte 0        CRC-8 SAE J1850 (polynomial 0x1D) as E2E_P01 computes it (start value 0x00, no
                final XOR) over the frame's data ID (low byte, then high byte) and bytes 1..7
  byte 1, 0..3  alive counter 0..14, incremented by one per frame sent, 14 wraps to 0
  from bit 12   the signals in table order, each at the fewest bits that hold its range at its
                resolution: unsigned when the range starts at 0, else two's complement; the
                factor is the resolution and the offset 0
The data ID of a frame is its CAN identifier (11-bit, standard frames).

Reception (e2e_profile.py: E2E_P01Check and the E2E state machine; codec.Receiver in Python and
the C rig runner alike, on both sides of the bus): a frame is used only if its CRC is right, its
counter moved on by 1..MAX_DELTA_COUNTER from the last frame used (more after cycles without a
frame; a repeated counter or a larger jump is rejected without moving the reference), every value
is in its range and the state machine is VALID. When TIMEOUT_CYCLES checks (one per cycle time
without a frame) held no OK one, or too many errors, the frame is timed out: the plant applies
each request signal's `on_timeout` reaction (throttle 0, brake at least SAFE_BRAKE, gear and EPB
request kept) until the state machine is VALID again.
"""
from dataclasses import dataclass
import math
import sys
from pathlib import Path
from typing import Optional

from vehicle4wd import parameters as plant_table

from . import controller

controller_table = controller.module("variables")

REAL, INTEGER, BOOLEAN = plant_table.REAL, plant_table.INTEGER, plant_table.BOOLEAN
PLANT_NODE, ECU_NODE = "Vehicle4WD", "ParkingECU"
DLC = 8
CRC_BYTE = 0
COUNTER_START_BIT, COUNTER_BITS, COUNTER_MODULO = 8, 4, 15     # counter 0..14
FIRST_SIGNAL_BIT = 12
MAX_DELTA_COUNTER = 3          # counter steps accepted between two used frames (2 lost frames)
TIMEOUT_CYCLES = 5             # cycle times without a used frame before the timeout reaction
SAFE_BRAKE = 0.5               # holds the car on 15 deg (docs/model.md, Parking), stops it from parking speed
GEAR_CHOICES = {-1: "R", 0: "N", 1: "D"}

# keep: the last value used; ("value", x): x; ("at_least", x): max(last value used, x)
KEEP = "keep"


@dataclass(frozen=True)
class SignalSpec:
    variable: str
    resolution: float = 1.0
    range: Optional[tuple] = None      # physical range on the bus; None: the variable's own
    on_timeout: object = KEEP          # request signals: the reaction when their frame times out
    choices: Optional[dict] = None     # value table (DBC VAL_)


@dataclass(frozen=True)
class FrameSpec:
    name: str
    frame_id: int
    cycle_ms: int
    sender: str
    signals: tuple
    comment: str


# The mapping. Plant frames carry what an ECU sees (docs/model.md, Sensors, actuators, parking brake and faults); ECU frames what it drives.
FRAME_SPECS = (
    FrameSpec("V4_WheelSpeed", 0x110, 10, PLANT_NODE, (
        SignalSpec("wheel_pulse_count", 1, (-2 ** 31, 2 ** 31 - 1)),
        SignalSpec("wheel_speed_measured", 0.01, (-300.0, 300.0)),
    ), "Wheel-speed sensor: signed pulse count and measured wheel speed"),
    FrameSpec("V4_Dynamics", 0x111, 10, PLANT_NODE, (
        SignalSpec("acceleration_measured", 0.001, (-30.0, 30.0)),
        SignalSpec("brake_applied", 0.001, (0.0, 1.0)),
    ), "Accelerometer (body-fixed, includes g sin(slope)) and the service brake as the actuator delivers it"),
    FrameSpec("V4_DriveStatus", 0x112, 20, PLANT_NODE, (
        SignalSpec("gear_engaged", 1, (-1, 1), choices=GEAR_CHOICES),
        SignalSpec("brake_locked"),
        SignalSpec("parking_brake_engaged"),
    ), "Gear the gearbox transmits (0 in N and while shifting), brake holding, EPB fully applied"),
    FrameSpec("ECU_PedalRequest", 0x100, 10, ECU_NODE, (
        SignalSpec("throttle", 0.001, on_timeout=("value", 0.0)),
        SignalSpec("brake", 0.001, on_timeout=("at_least", SAFE_BRAKE)),
    ), "Throttle and service-brake requests of the ECU"),
    FrameSpec("ECU_GearRequest", 0x101, 20, ECU_NODE, (
        SignalSpec("gear", 1, choices=GEAR_CHOICES),
        SignalSpec("parking_brake"),
        SignalSpec("done"),
    ), "Gear selector and EPB requests of the ECU; done: the ECU reports its manoeuvre over (car held)"),
)

@dataclass(frozen=True)
class Signal:
    name: str
    type: str
    unit: Optional[str]
    description: str
    start: int           # Intel start bit (least significant bit)
    length: int
    signed: bool
    factor: float
    minimum: float
    maximum: float
    raw_min: int
    raw_max: int
    on_timeout: object
    choices: Optional[dict]

    @property
    def offset(self):
        return 0.0


@dataclass(frozen=True)
class Frame:
    name: str
    frame_id: int
    cycle_ms: int
    sender: str
    receiver: str
    signals: tuple
    comment: str

    @property
    def data_id(self):
        return self.frame_id

    @property
    def timeout_ms(self):
        return TIMEOUT_CYCLES * self.cycle_ms

    def signal(self, name):
        return next(s for s in self.signals if s.name == name)


def _variable(name, sender):
    """The table entry of a signal: a plant output (plant frames), a plant input or a controller
    output (ECU frames)."""
    plant = plant_table.BY_NAME.get(name)
    controller = controller_table.BY_NAME.get(name)
    if sender == PLANT_NODE:
        if plant is None or plant.causality != plant_table.OUTPUT:
            raise ValueError(f"CAN mapping: {name} is not an output of the plant")
        return plant
    if plant is not None and plant.causality == plant_table.INPUT:
        if controller is not None and controller.type != plant.type:
            raise ValueError(f"CAN mapping: {name} is {controller.type} in the controller, {plant.type} in the plant")
        return plant
    if controller is not None and controller.causality == controller_table.OUTPUT:
        return controller
    raise ValueError(f"CAN mapping: {name} is neither a plant input nor a controller output")


def _whole(x, what):
    r = round(x)
    if abs(x - r) > 1e-6 * max(1.0, abs(x)):
        raise ValueError(f"CAN mapping: {what} = {x!r} is not a whole number of resolution steps")
    return int(r)


def _bits(spec, var):
    """(length, signed, factor, minimum, maximum, raw_min, raw_max) of a signal."""
    if var.type == BOOLEAN:
        return 1, False, 1.0, 0, 1, 0, 1
    lo, hi = spec.range if spec.range is not None else (var.min, var.max)
    if lo is None or hi is None:
        raise ValueError(f"CAN mapping: {var.name} needs a range")
    if var.type == INTEGER and spec.resolution != 1:
        raise ValueError(f"CAN mapping: the Integer {var.name} has resolution 1")
    raw_lo, raw_hi = _whole(lo / spec.resolution, f"{var.name} min"), _whole(hi / spec.resolution, f"{var.name} max")
    if raw_lo >= 0:
        length, signed = max(1, raw_hi.bit_length()), False
    else:
        length, signed = 1 + max((-raw_lo - 1).bit_length(), raw_hi.bit_length()), True
    factor = float(spec.resolution) if var.type == REAL else 1
    return length, signed, factor, lo, hi, raw_lo, raw_hi


def _frame(spec):
    start, signals = FIRST_SIGNAL_BIT, []
    for s in spec.signals:
        var = _variable(s.variable, spec.sender)
        length, signed, factor, lo, hi, raw_lo, raw_hi = _bits(s, var)
        if spec.sender == PLANT_NODE and s.on_timeout != KEEP:
            raise ValueError(f"CAN mapping: {s.variable}: only request signals have a timeout reaction")
        signals.append(Signal(var.name, var.type, var.unit if var.unit != "1" else None, var.description, start,
                              length, signed, factor, lo, hi, raw_lo, raw_hi, s.on_timeout, s.choices))
        start += length
    if start > 8 * DLC:
        raise ValueError(f"CAN mapping: {spec.name} needs {start} bits, a frame has {8 * DLC}")
    receiver = ECU_NODE if spec.sender == PLANT_NODE else PLANT_NODE
    return Frame(spec.name, spec.frame_id, spec.cycle_ms, spec.sender, receiver, tuple(signals), spec.comment)


FRAMES = tuple(_frame(s) for s in FRAME_SPECS)
BY_NAME = {f.name: f for f in FRAMES}
BY_ID = {f.frame_id: f for f in FRAMES}
PLANT_FRAMES = tuple(f for f in FRAMES if f.sender == PLANT_NODE)
ECU_FRAMES = tuple(f for f in FRAMES if f.sender == ECU_NODE)
if len(BY_ID) != len(FRAMES) or len(BY_NAME) != len(FRAMES):
    raise ValueError("CAN mapping: frame names and identifiers must be unique")


def signal_frame(name):
    """The frame that carries signal `name`."""
    return next(f for f in FRAMES if any(s.name == name for s in f.signals))


def _number(x):
    return f"{x:g}" if isinstance(x, float) else str(x)


def _reaction(s):
    if s.on_timeout == KEEP:
        return "keep last"
    kind, value = s.on_timeout
    return f"{_number(value)}" if kind == "value" else f"max(last, {_number(value)})"


def markdown_table():
    """The mapping as a Markdown table (docs/hil.md)."""
    rows = ["| frame | ID | cycle [ms] | sender | signal | bits (start, length) | type | resolution | range | unit "
            "| on timeout |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for f in FRAMES:
        rows.append(f"| `{f.name}` | 0x{f.frame_id:03X} | {f.cycle_ms} | {f.sender} | CRC-8, alive counter | "
                    f"0, 8; {COUNTER_START_BIT}, {COUNTER_BITS} | | | | | |")
        for s in f.signals:
            sign = "signed" if s.signed else "unsigned"
            res = "" if s.type == BOOLEAN else _number(s.factor)
            reaction = _reaction(s) if f.sender == ECU_NODE and s.name in plant_table.BY_NAME else ""
            rows.append(f"| | | | | `{s.name}` | {s.start}, {s.length} {sign} | {s.type} | {res} | "
                        f"[{_number(s.minimum)}, {_number(s.maximum)}] | {s.unit or ''} | {reaction} |")
    return "\n".join(rows)


def period_frames(frame, frame_ms=1):
    """How many plant frames of `frame_ms` make one cycle of `frame`."""
    n = frame.cycle_ms / frame_ms
    if n < 1 or not math.isclose(n, round(n)):
        raise ValueError(f"{frame.name}: cycle {frame.cycle_ms} ms is not a multiple of {frame_ms} ms")
    return int(round(n))
