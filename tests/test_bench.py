"""Smoke test of the benchmark: it runs and reports the three candidates (no timing asserted)."""
from test_harness import bench


def test_benchmark_runs_and_reports_ratios():
    lines = []
    summary = bench.run(repeats=1, stop_time=0.2, out=lines.append)
    assert set(summary) == {(c, s) for c in ("floor", "model", "python", "peer") for s in bench.STEPS}
    assert any(line.startswith("step 0.01 s: model/floor =") for line in lines)
    assert all(wall > 0 for wall in summary.values())


def test_native_side_by_side_runs_and_reports_ratios(tmp_path):
    from vehicle4wd_build import fmus
    baseline = fmus.build_native(tmp_path / "Vehicle4WD_native.fmu")     # the candidate as its own baseline
    lines = []
    figures = bench.fixed_step(stop=0.2, out=lines.append, baseline=baseline, repeats=1, compare_stop=0.2)
    table = lines[lines.index(next(line for line in lines if line.startswith("Side by side"))) + 2:]
    assert [row.split()[0] for row in table[:2]] == ["adaptive", "fixed"]
    assert all(len(row.split()) == 13 and float(row.split()[5]) > 0 and float(row.split()[11]) > 0 for row in table[:2])
    assert table[2].startswith("goal (defaults: candidate/baseline median step <= 1.05 in both modes): ")
    assert set(figures["side by side"]) == {(w, m) for w in ("candidate", "baseline", "shared outputs", "steering")
                                            for m in ("adaptive", "fixed")}


def test_bench_baseline_of_the_wrong_kind_is_refused(tmp_path, capsys):
    from test_harness import cli
    from vehicle4wd_build import fmus
    native = fmus.build_native(tmp_path / "Vehicle4WD_native.fmu")
    assert cli.main(["bench", "--only", "model", "--baseline", str(native)]) == 2
    assert capsys.readouterr().err.strip().endswith("a native FMU, but --only model takes a pythonfmu one")
    (tmp_path / "not.fmu").write_text("text")
    assert cli.main(["bench", "--only", "fixed-step", "--baseline", str(tmp_path / "not.fmu")]) == 2
    assert "not an FMU" in capsys.readouterr().err and capsys.readouterr().err.count("\n") <= 1
