"""Slot parking (issue 24, contract v3): the planner's paths, the follower on an exact kinematic
car, the slot files, and the shipped slot manoeuvres in closed loop with the native plant (the
plant's lags, shift time, wheel pulses and steering lag on), in the fmpy master and in libcosim.

Oracles: the planner's path is checked against the geometry independently of how it was found
(continuity, the lock, the clearance of the car's outline to the slot's surroundings at every
2 cm, the goal); the follower against the exact kinematic single track (geometry.advance, arcs
integrated in closed form); the closed loop by the plant's true pose.
"""
import math

import numpy as np
import pytest

from vehicle4wd_build import controller
from vehicle4wd_build.files import FileError
from vehicle4wd_build import slots
from test_harness import sil
from test_harness.sil import slot_metrics

planner = controller.module("planner")
geometry = controller.module("geometry")
follower_mod = controller.module("follower")
CAR = (4.63, 1.905, 0.813)
WHEELBASE, LOCK = 3.0, 35.0
SLOTS = {  # name: (kind, side, centre, offset, along the street, depth, curb offset)
    "parallel ISO right": (1, -1, -(0.5 * 1.25 * 4.63 + 3.0), 1.75, 1.25 * 4.63, 2.105, 0.5),
    "parallel 1.3 left": (1, 1, -6.0, 1.75, 6.02, 2.105, 0.5),
    "perpendicular right": (2, -1, 3.05, 1.75, 3.105, 5.13, 0.3),
    "perpendicular left": (2, 1, 3.05, 1.75, 3.105, 5.13, 0.3),
}
SHIPPED = ("slot_parallel_iso_right", "slot_parallel_left_uphill", "slot_parallel_right_downhill",
           "slot_perpendicular_right", "slot_perpendicular_left_across")


def make(name, margin=0.25, steering_margin=0.0):
    kind, side, center, offset, length, depth, curb = SLOTS[name]
    return planner.SlotPlanner(kind, side, center, offset, length, depth, curb, *CAR, WHEELBASE, LOCK, steering_margin,
                               margin)


@pytest.mark.parametrize("name", SLOTS)
def test_plan_is_continuous_within_the_lock_and_clear_of_the_surroundings(name):
    p = make(name)
    moves = p.plan()
    segs = [g for m in moves for g in m]
    assert segs[0].start == (0.0, 0.0, 0.0)
    for a, b in zip(segs, segs[1:]):
        assert np.allclose(a.end, b.start, atol=1e-9)
    assert np.allclose(segs[-1].end, p.goal_pose(), atol=1e-6)
    kappa_max = math.tan(math.radians(LOCK)) / WHEELBASE
    assert all(abs(g.curvature) <= kappa_max + 1e-12 for g in segs)
    # moves alternate their direction; each is driven one way
    assert all(len({g.direction for g in m}) == 1 for m in moves)
    assert all(a[0].direction != b[0].direction for a, b in zip(moves, moves[1:]))
    kind, side, center, offset, length, depth, curb = SLOTS[name]
    s = 1 if side > 0 else -1
    x0, x1 = center - 0.5 * length, center + 0.5 * length
    near, wall = s * offset, s * (offset + depth + curb)
    band = sorted((near, wall + s))                   # the neighbours: beyond the ends, to 1 m behind the curb
    behind = sorted((wall, wall + 5 * s))             # the curb
    rects = [(x0 - 50, band[0], x0, band[1]), (x1, band[0], x1 + 50, band[1]), (x0 - 50, behind[0], x1 + 50, behind[1])]
    worst = math.inf
    for g in segs:
        for u in np.arange(0.0, g.length + 1e-9, 0.02):
            corners = geometry.outline(g.pose(min(u, g.length)), *CAR)
            worst = min(worst, geometry.min_clearance(corners, rects))
    assert worst >= 0.25 - 1e-9


def test_moves_the_slots_need():
    assert len(make("perpendicular right").plan()) <= 3
    assert len(make("parallel 1.3 left").plan()) <= 5
    assert len(make("parallel ISO right").plan()) <= 8      # the published figure (see docs/sil.md)


def test_a_slot_the_car_does_not_fit_is_refused():
    with pytest.raises(planner.PlanError, match="does not fit"):
        planner.SlotPlanner(1, -1, -6.0, 1.75, 4.8, 2.105, 0.5, *CAR, WHEELBASE, LOCK, 0.0, 0.25)


@pytest.mark.parametrize("name", SLOTS)
def test_follower_drives_an_exact_kinematic_car_onto_the_goal(name):
    """The rear-axle follower on the exact single track with the actuator's rate limit (25 deg/s),
    steering at standstill before each move as the ECU does, at 0.5 m/s both ways: the goal within 3 cm
    and 0.5 deg (the last moves of a tight slot are short: a deviation left has little travel to decay).
    The plan leaves the follower 3 deg of lock (on an arc at full lock it cannot correct), except
    in the ISO slot, which needs the full lock."""
    p = make(name, steering_margin=0.0 if "ISO" in name else 3.0)
    moves = p.plan()
    f = follower_mod.PathFollower(moves, WHEELBASE, LOCK)
    pose, dt, v = (0.0, 0.0, 0.0), 0.01, 0.5
    for k, m in enumerate(moves):
        total, d = sum(g.length for g in m), m[0].direction
        delta = f.step(k, pose, 0.0)
        while f.s < total:
            request = f.step(k, pose, v)
            delta += max(-25 * dt, min(25 * dt, request - delta))
            speed = v * max(0.1, 1 - abs(request - delta) / 8.0)
            pose = geometry.advance(pose, d * speed * dt, math.tan(math.radians(delta)) / WHEELBASE)
    goal = p.goal_pose()
    assert math.hypot(pose[0] - goal[0], pose[1] - goal[1]) < 0.03
    assert abs(math.degrees(pose[2] - goal[2])) < 0.5


def test_follower_reverses_back_onto_a_line_with_the_rear_axle():
    """Reversing along a straight line from 0.3 m to its left and 5 deg off: the deviation decays
    (rear axle), no oscillation beyond 10 % of the start."""
    line = [[planner.Segment(-1, 0.0, 8.0, (0.0, 0.0, 0.0))]]
    f = follower_mod.PathFollower(line, WHEELBASE, LOCK)
    pose, delta, e = (0.0, 0.3, math.radians(5.0)), 0.0, []
    while f.s < 7.0:
        request = f.step(0, pose, 0.5)
        delta += max(-0.25, min(0.25, request - delta))
        pose = geometry.advance(pose, -0.005, math.tan(math.radians(delta)) / WHEELBASE)
        e.append(f.lateral_deviation)
    assert abs(e[-1]) < 0.005 and min(e) > -0.03


def test_clearance_geometry():
    corners = geometry.outline((0.0, 0.0, 0.0), 4.0, 2.0, 1.0)
    assert geometry.clearance(corners, (3.5, -1.0, 5.0, 1.0)) == pytest.approx(0.5)
    assert geometry.clearance(corners, (0.0, 1.2, 1.0, 2.0)) == pytest.approx(0.2)
    assert geometry.clearance(corners, (2.9, 0.9, 5.0, 2.0)) == -1.0
    # corner to corner, diagonally
    assert geometry.clearance(corners, (4.0, 2.0, 5.0, 3.0)) == pytest.approx(math.hypot(1.0, 1.0))


def test_slot_file_errors(tmp_path):
    def load(text):
        path = tmp_path / "m.toml"
        path.write_text('stop_time = 10.0\nstep_size = 0.01\n[slot]\n' + text)
        return sil.load_manoeuvre(path)

    with pytest.raises(FileError, match="slot.kind: must be one of parallel, perpendicular"):
        load('kind = "diagonal"\n')
    with pytest.raises(FileError, match="slot.sied: unknown key; did you mean 'side'"):
        load('sied = "left"\n')
    with pytest.raises(FileError, match=r"slot.neighbours\[0\]: overlaps the slot"):
        load('neighbours = [[-7.0, -3.0, -5.0, -2.0]]\n')
    with pytest.raises(FileError, match="vehicle.slope: is set by the .slot. section"):
        load('slope = 3.0\n[vehicle]\nslope = 2.0\n')
    m = load('kind = "perpendicular"\nside = "left"\nslope = 8.0\nstreet_heading = 90.0\n')
    assert m.values["vehicle"] == {"slope": 8.0, "initial_yaw": 90.0}
    assert m.values["controller"]["slot_kind"] == 2 and m.values["controller"]["slot_side"] == 1
    assert m.slot.width == pytest.approx(1.905 + 1.2)        # ISO 16787's perpendicular slot


def test_iso_slot_sizes():
    m = slots.parse_slot("x", {"kind": "parallel"})
    assert (m.length, m.width) == (pytest.approx(1.25 * 4.63), pytest.approx(1.905 + 0.2))
    assert len(m.neighbours) == 2 and m.neighbours[0][2] == pytest.approx(m.rect()[0])


# -- closed loop ----------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def slot_run(native_parking_ssp, tmp_path_factory):
    cache = {}

    def run(name, engine="fmpy"):
        if (name, engine) not in cache:
            m = sil.load_manoeuvre(name)
            ssd = sil.prepare(native_parking_ssp, tmp_path_factory.mktemp(f"{name}_{engine}"), m)
            result = sil.ENGINES[engine](ssd)
            cache[name, engine] = result, slot_metrics.slot_metrics(result, m.slot, sil.controller_values(ssd))
        return cache[name, engine]
    return run


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_slot_manoeuvre_meets_the_targets(slot_run, name):
    result, m = slot_run(name)
    kind_moves = slot_metrics.TARGETS["moves"][m["kind"]]
    if name == "slot_parallel_iso_right":
        kind_moves = slot_metrics.PUBLISHED["moves"]["parallel"]     # ISO's size needs more (docs/sil.md)
    assert m["done"] and m["fault"] == 0
    assert abs(m["heading_error_deg"]) <= slot_metrics.TARGETS["heading_deg"]
    assert abs(m["lateral_error_m"]) <= slot_metrics.TARGETS["lateral_m"]
    assert m["moves"] <= kind_moves
    assert m["clearance_m"] >= slot_metrics.TARGETS["clearance_m"]
    assert m["peak_speed_kmh"] <= slot_metrics.TARGETS["speed_kmh"]
    # the end state: N, parking brake engaged
    assert result["gear"][-1] == 0 and result["parking_brake_engaged"][-1]


@pytest.mark.parametrize("name", ("slot_perpendicular_right", "slot_parallel_left_uphill"))
def test_libcosim_runs_the_slot_manoeuvre_bit_identically(slot_run, name):
    a, _ = slot_run(name, "fmpy")
    b, _ = slot_run(name, "libcosim")
    common = [c for c in a.columns if c in b.columns]
    assert {"x_position", "y_position", "yaw", "steering_angle"} <= set(common)
    for c in common:
        assert np.array_equal(a[c], b[c]), c


def test_slot_sweep_subset_on_dask(native_parking_ssp, tmp_path):
    """Two points of the slot sweep (sweeps/slot_parallel.toml's machinery) on Dask: a slot the
    car parks in on a 7.5 deg street, and one (car length + 10 %) the
    planner finds no path into, a safe stop with its reason; the faceted map is written."""
    from test_harness.studies import sweep as sweeps

    spec = tmp_path / "tiny.toml"
    spec.write_text('kind = "sil"\nmanoeuvre = "slot_parallel_left_uphill"\n[grid]\n'
                    '"slot.slope" = [7.5]\nmass = [1800.0]\n"slot.length" = [5.093, 6.019]\n')
    sw = sweeps.load(spec)
    rows = sweeps.run_dask(sw, native_parking_ssp, workers=2, progress=False)
    by_length = {r["slot.length"]: r for r in rows}
    assert by_length[6.019]["outcome"] == sil.COMPLETED and by_length[6.019]["moves"] <= 5
    assert by_length[5.093]["outcome"] == sil.SAFE_STOP and by_length[5.093]["reason"].startswith("no path")
    assert sweeps.write_slot_map(rows, tmp_path, "tiny")[0].stat().st_size > 10000


def test_sweep_refuses_a_slot_key_without_a_slot(tmp_path):
    from test_harness.studies import sweep as sweeps

    spec = tmp_path / "bad.toml"
    spec.write_text('kind = "sil"\nmanoeuvre = "parallel_park"\n[grid]\n"slot.length" = [6.0]\n')
    with pytest.raises(FileError, match="the manoeuvre has no .slot. section"):
        sweeps.load(spec)
