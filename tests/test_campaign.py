"""The fault-injection campaign (test_harness/studies/campaign.py) on small seeded subsets, with the native
plant: the shipped campaigns' draws (every fault, every slope, reproducible), a tiny campaign run
end to end, and the known failures of the issue replayed at chosen times, each with its limit:
a service-brake command lost on a 15-20 deg uphill leg stays within 20 cm against the leg, lost
going downhill it stops within 20 % of the plant's own bound at <= 10 km/h, a pulse count doubled
or halved is caught, a lying gear switch stays within 20 cm, a counter passing INT32_MAX runs on,
a 100 ms freeze of every sensor trips nothing. The full campaign (>= 1000 runs) is a command
(docs/sil.md, "Fault campaign")."""
import math
from pathlib import Path

import pytest

from test_harness import sil
from test_harness.studies import campaign


def test_the_shipped_plant_campaign_has_300_runs_of_every_plant_fault():
    spec = campaign.load("plant_faults")
    points = campaign.draw(spec, {m.name: 10.0 for m in spec["manoeuvres"]})
    assert len(points) == 300 == len(spec["manoeuvres"]) * len(campaign.PLANT_FAULTS) * spec["runs"]
    assert points == campaign.draw(spec, {m.name: 10.0 for m in spec["manoeuvres"]})   # seeded
    assert {p["injections"][0][1] for p in points} == {"fault_wheel_sensor", "fault_brake_efficiency",
                                                       "fault_engine_torque"}
    assert all(0.0 <= p["time"] <= 10.0 for p in points)


def test_the_shipped_signal_campaign_has_every_fault_and_slope_in_over_1000_runs():
    spec = campaign.load("signal_faults")
    assert set(spec["faults"]) == set(campaign.FAULTS)
    points = campaign.draw(spec, {m.name: 20.0 for m in spec["manoeuvres"]})
    assert len(points) >= 1000
    for m in spec["manoeuvres"]:
        for f in campaign.FAULTS:
            slopes = {p["slope"] for p in points if p["manoeuvre"] == m.name and p["fault"] == f}
            assert slopes == set(spec["slopes"])                  # both ways, 0-20 deg, for every leg
    signals = {inj[1] for p in points for inj in p["injections"] if inj[0] == "signal"}
    assert {"vehicle.brake", "vehicle.throttle", "vehicle.gear", "vehicle.parking_brake"} <= signals
    assert {f"controller.{n}" for n in campaign.SENSORS} <= signals


def test_campaign_file_errors_are_clear(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('manoeuvres = ["forward_downhill"]\nruns = 0\n')
    with pytest.raises(ValueError, match="runs"):
        campaign.load(bad)
    bad.write_text('manoeuvres = ["forward_downhill"]\nruns = 1\nfaults = ["brake comand zero"]\n')
    with pytest.raises(ValueError, match=r"faults\[0\]: unknown fault 'brake comand zero'; did you mean "
                                         r"'brake command zero'"):
        campaign.load(bad)
    bad.write_text('manoeuvres = ["forward_downhill"]\nruns = 1\nslopes = [10, "steep"]\n')
    with pytest.raises(ValueError, match=r"slopes\[1\]: must be a number"):
        campaign.load(bad)
    bad.write_text('manoeuvres = ["forward_downhill"]\nruns = 1\nslope = [10]\n')
    with pytest.raises(ValueError, match="unknown key; did you mean 'slopes'"):
        campaign.load(bad)


def test_a_tiny_campaign_runs_end_to_end(native_parking_ssp, tmp_path):
    spec = tmp_path / "tiny.toml"
    spec.write_text('manoeuvres = ["forward_downhill"]\nruns = 1\nseed = 3\nslopes = [-15.0]\n'
                    'faults = ["wheel sensor dead", "brake command zero", "pulse count doubled"]\n')
    rows = campaign.run(spec, out=tmp_path, ssp_file=native_parking_ssp, serial=True)
    assert [r["fault"] for r in rows] == ["wheel sensor dead", "brake command zero", "pulse count doubled"]
    for r in rows:
        assert r["outcome"] in (sil.COMPLETED, sil.SAFE_STOP), r
        if r["outcome"] == sil.SAFE_STOP:
            assert r["fault_code"] != 0 and r["time_to_detect_s"] >= 0.0
    assert (tmp_path / "tiny_campaign.png").stat().st_size > 10000
    assert "runs/s" in (tmp_path / "tiny_campaign.txt").read_text()


def _run(ssp_file, manoeuvre, fault, time, slope, **drawn):
    """One campaign run of catalogue fault `fault` at `time` on `slope`, its random values
    replaced by `drawn` (signal -> value) where given."""
    injections = []
    for inj in campaign.FAULTS[fault]:
        if inj[0] == "plant":
            injections.append(["plant", inj[1], drawn.get(inj[1], inj[2])])
        else:
            _, signal, kind, value, duration, amplitude = inj
            injections.append(["signal", signal, kind, drawn.get(signal, value), duration, amplitude, 1])
    point = {"manoeuvre": manoeuvre, "slope": slope, "fault": fault, "time": time, "injections": injections}
    return campaign.run_point(0, point, None, Path(ssp_file).read_bytes())


@pytest.mark.parametrize("fault", ["brake command zero", "brake command stuck"])
@pytest.mark.parametrize("slope", [-15.0, -20.0])
def test_a_lost_brake_command_on_a_steep_uphill_leg_rolls_back_less_than_20_cm(native_parking_ssp, fault, slope):
    """reverse_uphill with the car facing downhill (slope < 0): the leg is uphill; the command is
    lost at the end of the leg (t = 13.3 s: the stop), where the issue measured 32-64 cm."""
    r = _run(native_parking_ssp, "reverse_uphill", fault, 13.3, slope)
    assert r["outcome"] == sil.SAFE_STOP and r["fault_code"] == 9, r
    assert r["max_against_m"] <= sil.AGAINST_LIMIT_M and r["held"]
    if fault == "brake command zero":                # a stuck one shows only once the commands move
        assert r["time_to_detect_s"] <= 0.2


@pytest.mark.parametrize("slope,time", [(-18.0, 8.79), (-20.0, 9.5), (-15.0, 5.0)])
def test_a_lost_brake_command_going_downhill_stops_within_its_bound(native_parking_ssp, slope, time):
    """forward_downhill: the brake command falls to 0 while the car brakes downhill: the stop is
    within 20 % of the plant's own bound (the same run with the ideal reaction, sil/bounds.py),
    at <= 10 km/h, held."""
    r = _run(native_parking_ssp, "forward_downhill", "brake command zero", time, slope)
    assert r["outcome"] == sil.SAFE_STOP and r["fault_code"] == 9, r
    assert r["peak_speed_kmh"] <= campaign.SPEED_LIMIT_KMH and r["held"]
    if math.isfinite(r["brake_loss_bound_m"]):
        assert r["brake_loss_distance_m"] <= campaign.BOUND_MARGIN * r["brake_loss_bound_m"]


@pytest.mark.parametrize("fault", ["pulse count doubled", "pulse count halved"])
def test_a_pulse_count_doubled_or_halved_is_caught(native_parking_ssp, fault):
    r = _run(native_parking_ssp, "forward_downhill", fault, 0.0, -8.0)
    assert r["outcome"] == sil.SAFE_STOP and r["fault_code"] in (4, 11), r


@pytest.mark.parametrize("manoeuvre,slope", [("forward_downhill", 0.0), ("reverse_uphill", -15.0),
                                             ("forward_downhill", 20.0)])
def test_a_lying_gear_switch_stays_within_20_cm(native_parking_ssp, manoeuvre, slope):
    r = _run(native_parking_ssp, manoeuvre, "lying gear switch", 0.0, slope)
    assert r["outcome"] in (sil.SAFE_STOP, sil.COMPLETED), r
    assert r["max_against_m"] <= sil.AGAINST_LIMIT_M


def test_a_counter_passing_int32_max_runs_on(native_parking_ssp):
    """The count offset to 60 pulses below INT32_MAX: it wraps to INT32_MIN within the leg; the
    controller takes every value (no Discard) and the monitor sees no jump."""
    r = _run(native_parking_ssp, "forward_downhill", "pulse count near the int32 limit", 0.0, -8.0,
             **{"controller.wheel_pulse_count": float(campaign.INT32_MAX - 60)})
    assert r["error"] == "" and r["outcome"] == sil.COMPLETED, r


def test_a_100_ms_freeze_of_every_sensor_trips_nothing(native_parking_ssp):
    r = _run(native_parking_ssp, "forward_downhill", "sensors frozen for 100 ms", 6.0, -8.0)
    assert r["outcome"] == sil.COMPLETED and r["fault_code"] == 0, r
