"""The fault-injection campaign (test_harness/studies/campaign.py) on a small seeded subset, with the native
plant: every plant fault injected once at a drawn time into forward_downhill through the plant's
fault input; no run is unsafe, a fault the ECU raises comes after the injection, and the draw is
reproducible. The full campaign (300 runs) is a command (docs/sil.md, "Fault campaign")."""
import math

import pytest

from test_harness import sil
from test_harness.studies import campaign


def test_the_shipped_campaign_has_300_runs_of_every_fault():
    name, manoeuvres, runs, seed = campaign.load("plant_faults")
    points = campaign.draw(manoeuvres, runs, seed, {m.name: 10.0 for m in manoeuvres})
    assert len(points) == 300 == len(manoeuvres) * len(campaign.FAULTS) * runs
    assert points == campaign.draw(manoeuvres, runs, seed, {m.name: 10.0 for m in manoeuvres})   # seeded
    assert {p["input"] for p in points} == {"fault_wheel_sensor", "fault_brake_efficiency", "fault_engine_torque"}
    assert all(0.0 <= p["time"] <= 10.0 for p in points)


def test_a_small_campaign_has_no_unsafe_run(native_parking_ssp, tmp_path):
    spec = tmp_path / "tiny.toml"
    spec.write_text('manoeuvres = ["forward_downhill"]\nruns = 1\nseed = 3\n')
    rows = campaign.run(spec, out=tmp_path, ssp_file=native_parking_ssp, serial=True)
    assert len(rows) == len(campaign.FAULTS)
    for r in rows:
        assert r["outcome"] in (sil.COMPLETED, sil.SAFE_STOP), r
        assert r["max_against_m"] <= sil.AGAINST_LIMIT_M
        if r["outcome"] == sil.SAFE_STOP:
            assert r["fault_code"] != 0 and r["time_to_detect_s"] >= 0.0
        else:
            assert abs(r["final_error_m"]) <= sil.LEG_TOLERANCE_M
    dead = next(r for r in rows if r["fault"] == "wheel sensor dead")
    assert dead["outcome"] == sil.SAFE_STOP and math.isfinite(dead["time_to_detect_s"])   # it cannot finish blind
    assert (tmp_path / "tiny_campaign.png").stat().st_size > 10000
    assert "runs/s" in (tmp_path / "tiny_campaign.txt").read_text()


def test_campaign_file_errors_are_clear(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('manoeuvres = ["forward_downhill"]\nruns = 0\n')
    with pytest.raises(ValueError, match="runs"):
        campaign.load(bad)
