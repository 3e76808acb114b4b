"""Sweeps on Dask: a small grid on a 2-worker LocalCluster gives exactly the serial rows; a
failing point is a failed row and the others complete."""
import math

import pytest

from test_harness.studies import maps, sweep as sweeps

SPEC = """
base = "calibration1"
stop_time = 1.5
[grid]
slope = [5.0, 25.0]
mass = [1200.0, 2200.0]
throttle = [0.2, 0.8]
"""


@pytest.fixture
def small(tmp_path):
    path = tmp_path / "small.toml"
    path.write_text(SPEC)
    return sweeps.load(path)


def same(a, b):
    return a == b or (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b))


def test_grid_points(small):
    assert len(small.points) == 8
    assert small.points[0] == {"slope": 5.0, "mass": 1200.0, "throttle": 0.2}
    assert small.base.stop_time == 1.5


def test_dask_rows_equal_serial_rows_and_failures_are_kept(small, fmu):
    small.points.append({"slope": 5.0, "mass": -100.0, "throttle": 0.4})      # invalid mass
    small.points.append({"slope": 10.0, "mass": 1500.0, "throttle": 0.4})     # after the failure
    serial = sweeps.run_serial(small, fmu)
    parallel = sweeps.run_dask(small, fmu, workers=2, progress=False)
    assert len(parallel) == len(serial) == 10
    for a, b in zip(parallel, serial):
        assert a.keys() == b.keys()
        assert all(same(a[k], b[k]) for k in a), (a, b)
    failed = [r for r in parallel if r["status"] == "failed"]
    assert len(failed) == 1 and failed[0]["mass"] == -100.0
    assert "mass = -100.0 is outside the allowed range" in failed[0]["error"]
    ok = [r for r in parallel if r["status"] == "ok"]
    assert len(ok) == 9 and all(math.isfinite(r["end_speed_kmh"]) for r in ok)
    steep_heavy_low = next(r for r in ok if r["slope"] == 25.0 and r["mass"] == 2200.0 and r["throttle"] == 0.2)
    assert steep_heavy_low["end_speed_kmh"] < 0 and steep_heavy_low["rollback_distance_m"] > 0
    assert math.isnan(steep_heavy_low["time_to_5kmh_s"])


def test_random_sample_spec(tmp_path):
    path = tmp_path / "sample.toml"
    path.write_text('base = "calibration1"\n[sample]\nn = 5\nseed = 3\nslope = [0.0, 30.0]\nmass = [1200.0, 2200.0]\n')
    sw = sweeps.load(path)
    assert len(sw.points) == 5
    assert all(0 <= p["slope"] <= 30 and 1200 <= p["mass"] <= 2200 for p in sw.points)
    assert sweeps.load(path).points == sw.points           # the seed makes it reproducible


def test_maps_are_written(small, fmu, tmp_path):
    rows = sweeps.run_serial(small, fmu)
    paths = maps.write_maps(rows, tmp_path, "small")
    assert [p.name for p in paths] == ["small_end_speed_kmh.png", "small_rollback_distance_m.png"]
    assert all(p.stat().st_size > 10000 for p in paths)


def test_map_panels_per_throttle_level_or_bin():
    grid = [{"throttle": t, "slope": 0.0, "mass": 1.0} for t in (0.2, 0.4, 0.2)]
    assert [(t, len(r)) for t, r in maps._throttle_panels(grid)] == [("throttle 0.2", 2), ("throttle 0.4", 1)]
    sample = [{"throttle": 0.1 + 0.01 * i} for i in range(81)]
    panels = maps._throttle_panels(sample)
    assert len(panels) == 4 and sum(len(r) for _, r in panels) == 81
    assert maps._throttle_panels([{"slope": 1.0}]) == [("", [{"slope": 1.0}])]


def test_sweep_command_on_an_existing_scheduler(small, fmu, tmp_path, capsys):
    """--scheduler ADDRESS: the same run submitted to a cluster that already exists."""
    from dask.distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        spec = tmp_path / "small.toml"
        spec.write_text(SPEC)
        rows = sweeps.run(spec, scheduler=cluster.scheduler_address, out=tmp_path / "out", fmu=fmu)
    assert len(rows) == 8 and all(r["status"] == "ok" for r in rows)
    printed = capsys.readouterr().out
    assert f"on {cluster.scheduler_address}" in printed
    table = (tmp_path / "out" / "small.csv").read_text().splitlines()
    assert table[0].startswith("index,slope,mass,throttle,status,end_speed_kmh") and len(table) == 9
    assert (tmp_path / "out" / "small_end_speed_kmh.png").exists()


def test_unknown_variable_names_are_refused(tmp_path):
    path = tmp_path / "typo.toml"
    path.write_text('base = "calibration1"\n[grid]\nmas = [1200.0, 1500.0]\n')
    with pytest.raises(ValueError, match="no FMU parameter or input named 'mas'"):
        sweeps.load(path)
