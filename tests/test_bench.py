"""Smoke test of the benchmark: it runs and reports the three candidates (no timing asserted)."""
from test_harness import bench


def test_benchmark_runs_and_reports_ratios():
    lines = []
    summary = bench.run(repeats=1, stop_time=0.2, out=lines.append)
    assert set(summary) == {(c, s) for c in ("floor", "model", "python", "peer") for s in bench.STEPS}
    assert any(line.startswith("step 0.01 s: model/floor =") for line in lines)
    assert all(wall > 0 for wall in summary.values())
