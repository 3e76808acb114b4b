"""How well a slot manoeuvre parked (issue 24): the final pose against the slot's goal
(longitudinal, lateral, heading), the number of moves, the peak speed, the smallest clearance of the
car's outline to the neighbours and the curb along the whole path, the time; against the targets.

The true pose comes from the plant (x_position, y_position, yaw: road-plane axes, X up the fall
line) turned into the start frame of the slot file (x along the street): by the street's heading.
The goal is the planner's (vehicle4wd_build.controller's planner.SlotPlanner.goal_pose), the
outline and the clearance the geometry module's, so the harness measures with the ECU's own
definitions of the goal but its own, true trajectory.
"""
import math

import numpy as np

from vehicle4wd_build import controller

# the targets (issue 24), beside the published acceptance figures (GB/T 41630-2022 / ISO 16787)
TARGETS = {"heading_deg": 1.5, "lateral_m": 0.07, "clearance_m": 0.2, "speed_kmh": 10.0,
           "moves": {"parallel": 5, "perpendicular": 3}}
PUBLISHED = {"heading_deg": 3.0, "lateral_m": 0.15, "clearance_m": 0.0, "speed_kmh": 10.0,
             "moves": {"parallel": 8, "perpendicular": 7}}
CLEARANCE_EVERY = 0.02    # m of travel between two clearance samples
MOVE_MIN = 0.05           # m: travel one way that counts as a move (not a tire's bounce)


def street_pose(result, slot):
    """(x, y, psi [rad]) arrays of the rear-axle centre in the start frame."""
    h = math.radians(slot.street_heading)
    X, Y = result["x_position"], result["y_position"]
    x = math.cos(h) * X + math.sin(h) * Y
    y = -math.sin(h) * X + math.cos(h) * Y
    return x, y, np.radians(result["yaw"]) - h


def goal(slot, p):
    planner = controller.module("planner")
    return planner.SlotPlanner(planner.PARALLEL if slot.kind == "parallel" else planner.PERPENDICULAR,
                               1 if slot.side == "left" else -1, slot.center, slot.offset, slot.along_street,
                               slot.depth, p["slot_curb_offset"], slot.car["length"], slot.car["width"],
                               slot.car["rear_overhang"], p["wheelbase"], p["max_steering_angle"], 0.0,
                               0.0).goal_pose()


def move_ends(result):
    """Indices where the moves end: the runs of one direction of travel of the plant's true
    position (each at least MOVE_MIN long) turn at these points; the last is the run's end."""
    x = result["position"]
    ends, direction, anchor, extreme, at = [], 0, x[0], x[0], 0
    for i, xi in enumerate(x):
        if direction != 0 and direction * (xi - extreme) > 0:
            extreme, at = xi, i
        if direction == 0 and abs(xi - anchor) >= MOVE_MIN:
            direction, extreme, at = (1 if xi > anchor else -1), xi, i
        elif direction != 0 and direction * (extreme - xi) >= MOVE_MIN:
            ends.append(at)
            direction, extreme, at = -direction, xi, i
    return ends + [len(x) - 1] if direction else []


def count_moves(result):
    return len(move_ends(result))


def clearances(result, slot):
    """Smallest clearance (m) of the outline to the neighbours and to the curb along the run, and
    the time of the closest approach."""
    geometry = controller.module("geometry")
    x, y, psi = street_pose(result, slot)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])
    marks = np.searchsorted(s, np.arange(0.0, s[-1] + CLEARANCE_EVERY, CLEARANCE_EVERY))
    picks = sorted(set(np.minimum(marks, len(s) - 1)) | {len(s) - 1})
    car = (slot.car["length"], slot.car["width"], slot.car["rear_overhang"])
    out = {"neighbours": (math.inf, math.nan), "curb": (math.inf, math.nan)}
    curb = slot.curb_rect()
    for k in picks:
        corners = geometry.outline((x[k], y[k], psi[k]), *car)
        c = geometry.min_clearance(corners, slot.neighbours)
        if c < out["neighbours"][0]:
            out["neighbours"] = (c, float(result["time"][k]))
        if curb is not None:
            c = geometry.clearance(corners, curb)
            if c < out["curb"][0]:
                out["curb"] = (c, float(result["time"][k]))
    return out


def slot_metrics(result, slot, p):
    """The slot's metrics of a run; `p` the controller's parameter values (name -> value)."""
    x, y, psi = street_pose(result, slot)
    gx, gy, gpsi = goal(slot, p)
    dx, dy = x[-1] - gx, y[-1] - gy
    c, s = math.cos(gpsi), math.sin(gpsi)
    heading = math.degrees((psi[-1] - gpsi + math.pi) % (2 * math.pi) - math.pi)
    done = np.nonzero(result["done"] > 0.5)[0]
    clear = clearances(result, slot)
    m = {"kind": slot.kind, "longitudinal_error_m": float(c * dx + s * dy), "lateral_error_m": float(-s * dx + c * dy),
         "heading_error_deg": heading, "moves": count_moves(result),
         "peak_speed_kmh": float(np.max(np.abs(result["vehicle_speed"])) * 3.6),
         "clearance_neighbours_m": clear["neighbours"][0], "clearance_curb_m": clear["curb"][0],
         "time_s": float(result["time"][done[0]]) if len(done) else math.nan,
         "done": bool(len(done)), "fault": int(result["fault"][-1])}
    m["clearance_m"] = min(m["clearance_neighbours_m"], m["clearance_curb_m"])
    m["meets"] = bool(m["done"] and not m["fault"] and abs(heading) <= TARGETS["heading_deg"]
                      and abs(m["lateral_error_m"]) <= TARGETS["lateral_m"]
                      and m["moves"] <= TARGETS["moves"][slot.kind] and m["clearance_m"] >= TARGETS["clearance_m"]
                      and m["peak_speed_kmh"] <= TARGETS["speed_kmh"])
    return m


def slot_text(name, m):
    t, pub = TARGETS, PUBLISHED
    rows = [("final heading error", f"{m['heading_error_deg']:+.2f} deg", f"<= {t['heading_deg']}", f"<= {pub['heading_deg']}"),
            ("final lateral error", f"{100 * m['lateral_error_m']:+.1f} cm", f"<= {100 * t['lateral_m']:g}",
             f"<= {100 * pub['lateral_m']:g}"),
            ("final longitudinal error", f"{100 * m['longitudinal_error_m']:+.1f} cm", "", ""),
            ("moves", f"{m['moves']}", f"<= {t['moves'][m['kind']]}", f"<= {pub['moves'][m['kind']]}"),
            ("peak speed", f"{m['peak_speed_kmh']:.2f} km/h", f"<= {t['speed_kmh']:g}", f"<= {pub['speed_kmh']:g}"),
            ("clearance to neighbours", f"{100 * m['clearance_neighbours_m']:.1f} cm", f">= {100 * t['clearance_m']:g}",
             "no contact"),
            ("clearance to the curb", f"{100 * m['clearance_curb_m']:.1f} cm", f">= {100 * t['clearance_m']:g}",
             "no contact"),
            ("time", f"{m['time_s']:.1f} s", "", "")]
    lines = [f"{name}: slot ({m['kind']})", f"{'':26}{'measured':>14}{'target':>10}{'published':>11}"]
    lines += [f"{a:26}{b:>14}{c:>10}{d:>11}" for a, b, c, d in rows]
    lines.append(f"targets: {'MET' if m['meets'] else 'NOT MET'} (done {m['done']}, fault {m['fault']})")
    return "\n".join(lines)
