"""Slot manoeuvres: the [slot] section of a manoeuvre file (vehicle4wd_build/system.py), which
describes a parking slot, the car and the street; it sets the plant's slope and initial heading and
the reference ECU's slot parameters (contract v3), and keeps the geometry the metrics measure
against (the goal pose, the neighbours, the curb).

    [slot]
    kind = "parallel"          # or "perpendicular" (reversed in)
    side = "right"             # or "left"
    length = 5.79              # m, along the parked car (default ISO 16787: parallel 1.25 x car
    width = 2.1                # length by car width + 0.2; perpendicular car length + 0.5 by car width + 1.2)
    slope = 10.0               # deg, the street's slope (the plant's `slope`)
    street_heading = 0.0       # deg, the street's direction (the car's heading at the start) from
                               # the uphill fall line: 0 the street runs uphill, 180 downhill, 90 across
    center = -6.0              # m, the slot's centre along the street from the start's rear axle
    offset = 1.75              # m, from the start's rear-axle line to the slot's street-side edge
    car = {length = 4.63, width = 1.905, rear_overhang = 0.813}   # the car's outline
    neighbours = "ends"        # "ends": car outlines just beyond both ends of the slot; "none";
                               # or a list of rectangles [x_min, y_min, x_max, y_max] (start frame)
    curb = 0.5                 # optional: a curb this far beyond the slot's far edge

All lengths are in the start frame (the ECU's): the rear-axle centre at the start at (0, 0), x
along the street, y to the left. The ECU is told the slot (a parking sensor system's report), not
the neighbours: it keeps its margin from anything beyond the slot's ends. Without a curb it plans
with the free space ending NO_CURB_SPACE behind the slot.
"""
from dataclasses import dataclass
import math

from .files import FileError, check_keys, number, text

KINDS = {"parallel": 1, "perpendicular": 2}
SIDES = {"left": 1, "right": -1}
CAR = {"length": 4.63, "width": 1.905, "rear_overhang": 0.813}
NO_CURB_SPACE = 2.0
KEYS = ("kind", "side", "length", "width", "slope", "street_heading", "center", "offset", "car", "neighbours", "curb")


@dataclass
class Slot:
    kind: str
    side: str
    length: float             # along the parked car
    width: float
    slope: float
    street_heading: float
    center: float
    offset: float
    car: dict
    neighbours: list          # rectangles (x_min, y_min, x_max, y_max), start frame
    curb: float = None        # beyond the far edge, or None

    @property
    def along_street(self):
        return self.length if self.kind == "parallel" else self.width

    @property
    def depth(self):
        return self.width if self.kind == "parallel" else self.length

    def rect(self):
        """The slot (x_min, y_min, x_max, y_max) in the start frame."""
        s = SIDES[self.side]
        near, far = s * self.offset, s * (self.offset + self.depth)
        return (self.center - 0.5 * self.along_street, min(near, far), self.center + 0.5 * self.along_street,
                max(near, far))

    def curb_rect(self):
        if self.curb is None:
            return None
        s = SIDES[self.side]
        line = s * (self.offset + self.depth + self.curb)
        x0, _, x1, _ = self.rect()
        return (x0 - 20.0, min(line, line + 5.0 * s), x1 + 20.0, max(line, line + 5.0 * s))

    def obstacles(self):
        return list(self.neighbours) + ([self.curb_rect()] if self.curb is not None else [])

    def controller_values(self):
        return {"slot_kind": KINDS[self.kind], "slot_side": SIDES[self.side], "slot_center": self.center,
                "slot_offset": self.offset, "slot_length": self.along_street, "slot_depth": self.depth,
                "slot_curb_offset": NO_CURB_SPACE if self.curb is None else self.curb,
                "car_length": self.car["length"], "car_width": self.car["width"],
                "car_rear_overhang": self.car["rear_overhang"]}

    def vehicle_values(self):
        return {"slope": self.slope, "initial_yaw": self.street_heading}

    def with_length(self, length):
        """This slot with another length (along the parked car), the neighbours at its ends
        moved with it (only for neighbours = "ends")."""
        return parse_slot("sweep", {**self.source, "length": length})


def _ends(kind, side, rect, car):
    x0, y0, x1, y1 = rect
    if kind == "parallel":
        return [(x0 - car["length"], y0, x0, y1), (x1, y0, x1 + car["length"], y1)]
    s = SIDES[side]
    near = y1 if s < 0 else y0
    far = near + s * car["length"]
    return [(x0 - car["width"], min(near, far), x0, max(near, far)),
            (x1, min(near, far), x1 + car["width"], max(near, far))]


def parse_slot(path, data):
    """The Slot of a [slot] section (a dict), every key checked."""
    check_keys(path, data, KEYS, "slot.")
    kind = text(path, "slot.kind", data.get("kind", "parallel"))
    if kind not in KINDS:
        raise FileError(path, "slot.kind", f"must be one of {', '.join(KINDS)}, got {kind!r}")
    side = text(path, "slot.side", data.get("side", "right"))
    if side not in SIDES:
        raise FileError(path, "slot.side", f"must be one of {', '.join(SIDES)}, got {side!r}")
    car = dict(CAR)
    if "car" in data:
        if not isinstance(data["car"], dict):
            raise FileError(path, "slot.car", "must be a table {length, width, rear_overhang}")
        check_keys(path, data["car"], tuple(CAR), "slot.car.")
        car.update({k: number(path, f"slot.car.{k}", v, minimum=0.0) for k, v in data["car"].items()})
        if not 0.0 <= car["rear_overhang"] < car["length"]:
            raise FileError(path, "slot.car.rear_overhang", "must be shorter than the car's length")
    default = ((1.25 * car["length"], car["width"] + 0.2) if kind == "parallel"
               else (car["length"] + 0.5, car["width"] + 1.2))
    length = number(path, "slot.length", data.get("length", default[0]), minimum=1.0, maximum=30.0)
    width = number(path, "slot.width", data.get("width", default[1]), minimum=1.0, maximum=30.0)
    along = length if kind == "parallel" else width
    slope = number(path, "slot.slope", data.get("slope", 0.0), minimum=-45.0, maximum=45.0)
    heading = number(path, "slot.street_heading", data.get("street_heading", 0.0), minimum=-180.0, maximum=180.0)
    default_center = -(0.5 * along + 3.0) if kind == "parallel" else 0.5 * along + 1.5
    center = number(path, "slot.center", data.get("center", default_center), minimum=-100.0, maximum=100.0)
    offset = number(path, "slot.offset", data.get("offset", 0.5 * car["width"] + 0.8), minimum=0.0, maximum=20.0)
    curb = data.get("curb")
    if curb is not None:
        curb = number(path, "slot.curb", curb, minimum=0.0, maximum=10.0)
    slot = Slot(kind, side, length, width, slope, heading, center, offset, car, [], curb)
    neighbours = data.get("neighbours", "ends")
    if neighbours == "ends":
        slot.neighbours = _ends(kind, side, slot.rect(), car)
    elif neighbours == "none":
        slot.neighbours = []
    elif isinstance(neighbours, list):
        x0, y0, x1, y1 = slot.rect()
        for i, r in enumerate(neighbours):
            where = f"slot.neighbours[{i}]"
            if not (isinstance(r, list) and len(r) == 4):
                raise FileError(path, where, "must be [x_min, y_min, x_max, y_max]")
            r = tuple(number(path, where, v) for v in r)
            if r[0] >= r[2] or r[1] >= r[3]:
                raise FileError(path, where, "x_min < x_max and y_min < y_max")
            if r[0] < x1 and r[2] > x0 and r[1] < y1 and r[3] > y0:
                raise FileError(path, where, "overlaps the slot")
            slot.neighbours.append(r)
    else:
        raise FileError(path, "slot.neighbours", f'must be "ends", "none" or a list of rectangles, got {neighbours!r}')
    slot.source = dict(data)
    return slot
