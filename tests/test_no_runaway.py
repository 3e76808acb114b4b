"""No runaway: the closed-loop safety map (test_harness/studies/sweeps/no_runaway.toml: parallel parking
over slope -20...20 deg, mass 1200-2500 kg, idle governor on and off) on a few of its hardest
points, with the native plant: each either meets the targets or ends at rest with the reference
ECU's fault set, and no leg travels more than 20 cm against its direction. The full map is a
command (docs/sil.md, "No runaway"). The point that made the issue: 15 deg with the engine stalled,
where the v1 controller let the car run away backwards at 79.7 km/h."""

from test_harness import sil
from test_harness.studies import maps, sweep as sweeps

# (slope, mass, idle governor) -> what the ECU must do there
POINTS = [((15.0, 2500.0, 0.0), {sil.SAFE_STOP}),              # stalled uphill start: rolls back, caught
          ((-20.0, 1200.0, 750.0), {sil.COMPLETED, sil.SAFE_STOP}),  # steep downhill legs with the brake lag
          ((0.0, 1500.0, 0.0), {sil.SAFE_STOP}),              # stalled on the flat: never goes, times out
          ((6.0, 1500.0, 750.0), {sil.COMPLETED})]            # the shipped manoeuvre's slope


def test_the_map_file_spans_the_issue_s_region():
    sw = sweeps.load("no_runaway")
    assert sw.kind == "sil" and len(sw.points) == 72
    assert {p["engine_idle_speed"] for p in sw.points} == {0.0, 750.0}
    assert min(p["slope"] for p in sw.points) == -20.0 and max(p["slope"] for p in sw.points) == 20.0
    assert min(p["mass"] for p in sw.points) == 1200.0 and max(p["mass"] for p in sw.points) == 2500.0


def test_hardest_points_end_completed_or_safely_stopped(native_parking_ssp, tmp_path):
    base = sweeps.load("no_runaway").base
    points = [dict(zip(("slope", "mass", "engine_idle_speed"), p)) for p, _ in POINTS]
    rows = sweeps.run_serial(sweeps.Sweep("subset", base, points, "sil"), native_parking_ssp)
    for row, (_, allowed) in zip(rows, POINTS):
        assert row["status"] == "ok", row["error"]
        assert row["outcome"] in allowed, row
        assert row["max_against_m"] <= sil.AGAINST_LIMIT_M, row
        assert abs(row["end_speed_m_s"]) < sil.REST_SPEED, row
        if row["outcome"] == sil.SAFE_STOP:
            assert row["fault"] != 0 and not row["success"]
        else:
            assert row["fault"] == 0 and row["success"]
    assert maps.write_safety_map(rows, tmp_path, "subset")[0].stat().st_size > 10000
