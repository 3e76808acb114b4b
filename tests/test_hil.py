"""The HIL bridge (python -m test_harness hil) on python-can's virtual bus.

- The plant interface: request frames end-to-end checked, the last valid value kept, the
  documented timeout reaction (throttle 0, brake at least 0.5, gear, EPB and steering kept), no crash.
- The emulated ECU's estimator against kinematics: below the wheel-speed sensor's minimum speed
  the accelerometer carries the speed, the pulse count bounds the position.
- End to end, in real time (one manoeuvre, about 17 s, and one stopped-ECU run, about 10 s): the
  reference ECU on the bus completes reverse_uphill within the SIL targets, while a test node on
  the same bus injects frames with a replayed or jumping alive counter, a wrong CRC, a short
  length or an out-of-range value, one at a time (can_injector.py; each counted exactly, none ever
  applied, no timeout) and corrupted plant frames (counted by the ECU); an ECU that stops
  sending gets the timeout reaction and the car stops and is held.
- The bus log reads back in python-can, the docs' mapping table is the generated one.
"""
import math
import threading
from pathlib import Path

import can
import numpy as np
import pytest

from test_harness import hil
from test_harness.hil import bridge, ecu as hil_ecu
from test_harness.run import results
from test_harness.hil import codec
from vehicle4wd_build import can_mapping as mapping

from can_injector import Injector

PEDAL, GEAR = mapping.BY_NAME["ECU_PedalRequest"], mapping.BY_NAME["ECU_GearRequest"]
WHEEL = mapping.BY_NAME["V4_WheelSpeed"]
DOCS = Path(__file__).resolve().parent.parent / "docs" / "hil.md"


def _msg(frame, values, counter, stamp=0.0):
    return can.Message(timestamp=stamp, arbitration_id=frame.frame_id, is_extended_id=False,
                       data=codec.encode(frame, values, counter))


# -- the plant interface, without a bus -----------------------------------------------------------
START = {"throttle": 0.4, "brake": 0.0, "gear": 1, "parking_brake": False, "done": False, "steering_angle": 0.0}
STEER = mapping.BY_NAME["ECU_SteeringRequest"]


def test_requests_before_the_first_frame_are_the_safe_reaction():
    values, lost = bridge.RequestInputs(START).values(0.0)
    assert values == {"throttle": 0.0, "brake": mapping.SAFE_BRAKE, "gear": 1, "parking_brake": False, "done": False,
                      "steering_angle": 0.0}
    assert lost == {"ECU_PedalRequest": True, "ECU_GearRequest": True, "ECU_SteeringRequest": True}


def test_steering_request_is_applied_checked_and_kept_on_timeout():
    """The ECU's steering request reaches the plant's input under the same profile 1 checks as the
    other requests (the first frame initialises, the next is used); a replayed or corrupted one
    changes nothing; when the frame times out (5 cycle times without an OK check) the last request
    is kept while the pedals go safe."""
    req = bridge.RequestInputs(START)
    req.values(0.0)
    assert not req.receive(_msg(STEER, {"steering_angle": -20.0}, 2, 4.0), 0.001)          # initialises
    assert not req.receive(_msg(PEDAL, {"throttle": 0.2, "brake": 0.0}, 2, 4.0), 0.001)
    assert req.values(0.002)[0]["steering_angle"] == 0.0                                   # not used yet
    assert req.receive(_msg(STEER, {"steering_angle": -27.5}, 3, 5.0), 0.011)
    assert req.receive(_msg(PEDAL, {"throttle": 0.2, "brake": 0.0}, 3, 5.0), 0.011)
    assert req.values(0.012)[0]["steering_angle"] == pytest.approx(-27.5)
    assert not req.receive(_msg(STEER, {"steering_angle": 60.0}, 3), 0.013)          # replayed counter
    bad = _msg(STEER, {"steering_angle": 60.0}, 4)
    bad.data[2] ^= 0x01
    assert not req.receive(bad, 0.014)
    assert req.values(0.015)[0]["steering_angle"] == pytest.approx(-27.5)
    values, lost = req.values(0.0701)
    assert lost["ECU_SteeringRequest"] and values["steering_angle"] == pytest.approx(-27.5)
    assert values["throttle"] == 0.0 and values["brake"] == mapping.SAFE_BRAKE
    frames = req.report(0.08)["frames"]["ECU_SteeringRequest"]
    assert (frames["used"], frames["counter_errors"], frames["crc_errors"], frames["timeouts"]) == (1, 1, 1, 1)


def test_requests_keep_the_last_valid_value_then_time_out():
    """Profile 1 and the E2E state machine on the request frames (codec.Receiver): the first frame
    of each initialises, the next is used; a replay and a corrupted frame change nothing; 5 cycle
    times without an OK check give the timeout reaction."""
    req = bridge.RequestInputs(START)
    req.values(0.0)                   # cycle times end at 0.01, 0.02, ... (the gear frame's at 0.02, 0.04, ...)
    assert not req.receive(_msg(PEDAL, {"throttle": 0.3, "brake": 0.2}, 3, 9.0), 0.001)     # initialises
    assert not req.receive(_msg(GEAR, {"gear": -1, "parking_brake": True, "done": False}, 8, 9.0), 0.001)
    assert req.values(0.002)[1] == {"ECU_PedalRequest": True, "ECU_GearRequest": True, "ECU_SteeringRequest": True}
    assert req.receive(_msg(PEDAL, {"throttle": 0.3, "brake": 0.2}, 4, 10.0), 0.011)
    assert req.receive(_msg(GEAR, {"gear": -1, "parking_brake": True, "done": False}, 9, 10.0), 0.021)
    assert req.values(0.022)[0] == {"throttle": 0.3, "brake": 0.2, "gear": -1, "parking_brake": True, "done": False,
                                    "steering_angle": 0.0}
    assert req.take_fresh() == [10.0, 10.0] and req.take_fresh() == []
    # a forged frame (replayed counter) and a corrupted one change nothing
    assert not req.receive(_msg(PEDAL, {"throttle": 1.0, "brake": 0.0}, 4), 0.023)
    bad = _msg(PEDAL, {"throttle": 1.0, "brake": 0.0}, 5)
    bad.data[0] ^= 0xFF
    assert not req.receive(bad, 0.024)
    assert req.values(0.025)[0]["throttle"] == 0.3
    # the pedal frame stops: the window of 5 checks (the 2 rejected ones, then one per cycle time
    # without a frame) holds no OK one at 0.06: throttle 0 and brake raised to 0.5
    assert req.values(0.0599)[0]["throttle"] == 0.3
    values, lost = req.values(0.0601)
    assert values["throttle"] == 0.0 and values["brake"] == mapping.SAFE_BRAKE
    assert lost["ECU_PedalRequest"] and not lost["ECU_GearRequest"]
    # the gear frame (20 ms) times out after 5 of its cycle times without one: gear and EPB kept
    assert not req.values(0.1399)[1]["ECU_GearRequest"]
    values, lost = req.values(0.1401)
    assert lost["ECU_GearRequest"] and values["gear"] == -1 and values["parking_brake"] is True
    # a brake above the safe value is kept
    assert req.receive(_msg(PEDAL, {"throttle": 0.0, "brake": 0.8}, 0), 0.2)   # MaxDeltaCounter grew: used
    assert req.values(0.2)[0]["brake"] == 0.8
    assert req.values(0.3)[0]["brake"] == 0.8 and req.values(0.3)[1]["ECU_PedalRequest"]
    frames = req.report(0.3)["frames"]
    assert frames["ECU_PedalRequest"]["timeouts"] == 2 and frames["ECU_PedalRequest"]["counter_errors"] == 1
    assert frames["ECU_PedalRequest"]["crc_errors"] == 1 and frames["ECU_GearRequest"]["timeouts"] == 1


def test_requests_ignore_other_frames():
    req = bridge.RequestInputs(START)
    assert not req.receive(_msg(WHEEL, {"wheel_pulse_count": 1, "wheel_speed_measured": 0.0}, 0), 0.0)
    assert not req.receive(can.Message(arbitration_id=PEDAL.frame_id, is_extended_id=True, data=bytes(8)), 0.0)
    assert req.report(0.0)["unknown_frames"] == 2


# -- the ECU's estimator --------------------------------------------------------------------------
def test_estimator_follows_a_slow_roll_below_the_sensor_threshold():
    """Rolling away from rest at 0.4 m/s2 on a slope (accelerometer at rest: g sin(-10 deg)):
    the wheel-speed sensor reports 0 below 0.1 m/s, the estimate still follows v = a t and the
    position within a few mm; above 0.1 m/s the measured speed takes over."""
    r, z, v_min, dt = 0.4064, 96, 0.1, 0.01
    est = hil_ecu.MotionEstimator(r, z, v_min, math.inf)         # no slip: the wheel is the body
    g_sin = 9.81 * math.sin(math.radians(-10.0))
    pulse = 2 * math.pi * r / z
    for k in range(50):                          # held at rest for 0.5 s
        est.update(0, 0.0, g_sin, True, dt)
    a = 0.4
    worst_v = worst_x = 0.0
    for k in range(1, 60):
        t = k * dt
        v, x = a * t, 0.5 * a * t * t
        measured = v / r if v >= v_min else 0.0
        x_est, v_est = est.update(math.floor(x / pulse), measured, g_sin + a, False, dt)
        worst_v, worst_x = max(worst_v, abs(v_est - v)), max(worst_x, abs(x_est - x))
    assert worst_v < 1e-9 and worst_x < 0.003
    assert v_est == pytest.approx(a * 0.59)


def test_estimator_at_rest_on_ringing_tires_does_not_drift():
    """Wheels held, the body rocking on the tires (accelerometer oscillating about g sin(slope)
    with an offset the ECU first has wrong): the speed estimate settles to ~0, the position stays
    in the count's interval."""
    est = hil_ecu.MotionEstimator(0.4064, 96, 0.1, 27.0)
    for k in range(400):
        t = k * 0.01
        accel = -1.7 + 1.5 * math.exp(-t) * math.sin(2 * math.pi * 3.7 * t) + (0.0 if k else 1.0)
        x, v = est.update(0, 0.0, accel, True, 0.01)
        assert 0.0 <= x <= est.pulse_length
    assert abs(v) < 0.005


def test_estimator_takes_the_tire_slip_off_the_wheel_travel():
    """Reversing up 10 deg at a steady 0.3 m/s: the tires push with m g sin(10 deg), the
    accelerometer reads g sin(-10 deg); with the linear tire law the wheel turns faster than the
    car by kappa = a / (g B C D). Fed the wheel's pulses and speed, the estimator returns the car's
    travel, not the wheel's (an independent oracle: the slip from the force balance)."""
    r, z, bcd, dt = 0.4064, 96, 27.12, 0.01
    accel = 9.81 * math.sin(math.radians(-10.0))
    kappa = accel / (9.81 * bcd)                                      # negative: pushing backwards
    v_car = -0.3
    v_wheel = v_car * (1.0 - kappa)                                   # |wheel| > |car|
    est = hil_ecu.MotionEstimator(r, z, 0.1, bcd)
    pulse = 2 * math.pi * r / z
    for k in range(1001):
        x_est, v_est = est.update(math.floor(v_wheel * k * dt / pulse), v_wheel / r, accel, False, dt)
    assert abs(v_wheel * 10.0 - v_car * 10.0) > 0.018                 # the slip is worth 1.9 cm here
    assert x_est == pytest.approx(v_car * 10.0, abs=0.004)
    assert v_est == pytest.approx(v_car, rel=1e-4)


# -- the bus log -----------------------------------------------------------------------------------
@pytest.mark.parametrize("suffix", ["log", "asc"])
def test_bus_log_reads_back(tmp_path, suffix):
    msgs = [_msg(PEDAL, {"throttle": 0.001 * k, "brake": 0.0}, k % 15, 1.0e9 + 0.01 * k) for k in range(20)]
    path = hil.write_bus_log(list(reversed(msgs)), tmp_path / f"bus.{suffix}")
    back = list(can.LogReader(str(path)))
    assert [(m.arbitration_id, bytes(m.data)) for m in back] == [(m.arbitration_id, bytes(m.data)) for m in msgs]


def test_docs_mapping_table_is_the_generated_one():
    text = DOCS.read_text()
    table = text.split("<!-- can-mapping:begin -->\n")[1].split("\n<!-- can-mapping:end -->")[0]
    assert table == mapping.markdown_table(), "docs/hil.md: paste mapping.markdown_table()"


# -- end to end on the virtual bus, in real time ---------------------------------------------------
@pytest.fixture(scope="module")
def hil_fmu(native_fmu):
    return native_fmu


@pytest.fixture(scope="module")
def through_the_bus(hil_fmu, tmp_path_factory):
    """reverse_uphill through the virtual bus with the reference ECU and the injector."""
    out = tmp_path_factory.mktemp("hil")
    injector = Injector(can.Bus(interface="virtual", channel="test_hil_e2e"))
    injector.start()
    try:
        summary = hil.run("reverse_uphill", interface="virtual", channel="test_hil_e2e", ecu="reference",
                          out=out, fmu=hil_fmu, after_done=0.5, quiet=True)
    finally:
        injector.stop()
    return summary, injector.sent, out


def test_manoeuvre_through_the_bus_meets_the_sil_targets(through_the_bus, hil_fmu):
    summary, _, _ = through_the_bus
    assert summary["error"] is None and summary["ecu"]["error"] is None
    m = summary["metrics"]
    assert m["success"], m
    (leg,) = m["legs"]
    assert abs(leg["final_error_m"]) <= 0.05 and leg["rollback_m"] <= 0.05
    assert summary["result"]["done"][-1] > 0.5                    # ended after the ECU reported done
    # the plant ran in its fixed-step mode where it has one
    from fmpy.model_description import read_model_description
    has_fixed = any(v.name == "fixed_step" for v in read_model_description(str(hil_fmu)).modelVariables)
    assert ("fixed step" in summary["solver"]) == has_fixed


def test_forged_and_corrupted_frames_are_counted_and_never_applied(through_the_bus):
    summary, sent, _ = through_the_bus
    assert min(sent.values()) >= 1, f"the injector found too few fresh frames: {sent}"
    pedal = summary["requests"]["frames"]["ECU_PedalRequest"]
    # a forged out-of-range frame takes the next counter: the genuine frame after it is repeated
    assert pedal["counter_errors"] == sent["replay"] + sent["jump"] + sent["range"]
    assert pedal["timeouts"] == 0                 # one forged frame at a time: the state machine stays valid
    assert pedal["crc_errors"] == sent["crc"]
    assert pedal["length_errors"] == sent["length"]
    assert pedal["range_errors"] == sent["range"]
    assert summary["requests"]["unknown_frames"] == sent["plant_crc"]   # a plant frame is not for the plant
    assert summary["ecu"]["plant_frames"]["V4_WheelSpeed"]["crc_errors"] == sent["plant_crc"]
    throttle_max = 0.6                                                    # the reference law's
    assert np.max(summary["result"]["throttle"]) <= throttle_max


def test_ecu_odometry_tracks_the_true_position(through_the_bus):
    """The ECU saw pulses, wheel speed and accelerometer only; its estimate stays within one
    pulse (2.66 cm) of the plant's position at the same wall-clock time (the plant's frame k
    went out at its start plus lateness plus compute time), over the whole manoeuvre."""
    summary, _, _ = through_the_bus
    trace = np.array(summary["ecu_trace"], dtype=float)
    col = hil_ecu.TRACE.index
    ok = np.isfinite(trace[:, col("position_estimate")])
    ecu_wall = (trace[:, col("time")] + trace[:, col("lateness")])[ok]
    r = summary["result"]
    plant_wall = np.maximum.accumulate(r["time"] - hil.FRAME + r["frame_lateness"] + r["frame_compute"])
    x_true = np.interp(ecu_wall, plant_wall, r["position"])
    pulse = 2 * math.pi * 0.4064 / 96
    assert np.max(np.abs(trace[ok, col("position_estimate")] - x_true)) < pulse
    assert np.ptp(x_true) > 4.9                                      # it did drive the 5 m


def test_bus_log_and_reports(through_the_bus):
    summary, _, out = through_the_bus
    log = out / "reverse_uphill_hil_bus.log"
    ids = {}
    for msg in can.LogReader(str(log)):
        ids.setdefault(msg.arbitration_id, []).append(msg.timestamp)
    # every frame of the mapping is on the bus at its cycle time (mean period within 10 %)
    for f in mapping.FRAMES:
        stamps = np.array(ids[f.frame_id])
        period = np.median(np.diff(stamps[stamps > stamps[0] + 0.2]))
        assert period == pytest.approx(f.cycle_ms / 1000.0, rel=0.1), f.name
    timing = summary["timing"]
    assert timing["frames"] == len(summary["result"]["time"])
    assert timing["period_us"]["mean"] == pytest.approx(1000.0, rel=0.01)     # absolute schedule: no drift
    assert 0 <= timing["ecu_to_plant_latency_ms"]["median"] < 10.0
    for name in ("reverse_uphill_hil.csv", "reverse_uphill_hil_ecu.csv", "reverse_uphill_hil_timing.txt",
                 "reverse_uphill_hil_summary.json", "reverse_uphill_hil_motion.png", "reverse_uphill_hil_timing.png"):
        assert (out / name).stat().st_size > 0


def test_stopped_ecu_gets_the_timeout_reaction(hil_fmu, tmp_path):
    """The ECU goes silent while the car reverses: within 5 cycles the plant applies throttle 0
    and brake >= 0.5 and keeps the gear, until the end; the car stops and stays held; both request
    frames are counted as timed out; nothing crashes."""
    stop_at = 6.5                      # the car reverses from about 5 s on
    summary = hil.run("reverse_uphill", interface="virtual", channel="test_hil_stop", ecu="reference", out=tmp_path,
                      fmu=hil_fmu, duration=stop_at + 1.8, ecu_stop_at=stop_at, quiet=True)
    assert summary["error"] is None
    assert summary["ecu"]["stopped_at_s"] == pytest.approx(stop_at, abs=0.011)
    r = summary["result"]
    t = r["time"]
    moving = np.abs(r["vehicle_speed"][(t > stop_at - 0.5) & (t < stop_at)])
    assert np.min(moving) > 0.1, "the car should be moving when the ECU stops"
    frames = summary["requests"]["frames"]
    # (a busy machine may have stalled the ECU's thread for more than 5 cycles before: counted too)
    assert frames["ECU_PedalRequest"]["timeouts"] >= 1 and frames["ECU_GearRequest"]["timeouts"] >= 1
    assert frames["ECU_PedalRequest"]["time_timed_out_s"] >= t[-1] - stop_at - 0.2
    after = t > stop_at + PEDAL.timeout_ms / 1000.0 + 0.05      # 5 cycles, and a margin for a busy machine
    assert np.all(r["throttle"][after] == 0.0) and np.all(r["brake"][after] >= mapping.SAFE_BRAKE)
    assert np.all(r["gear"][after] == -1)
    assert np.all(r["ECU_PedalRequest_timed_out"][after] == 1.0)
    held = t > stop_at + 1.0           # stopped and held: the brake holds the wheels, the body
    assert np.all(r["brake_locked"][held] > 0.5) and np.ptp(r["position"][held]) < 0.01   # rocks a few mm


def test_plant_alone_holds_the_car_and_the_command_reports(hil_fmu, tmp_path, capsys):
    """No ECU on the bus (`--ecu none`): the plant sends its frames, applies the start-up reaction
    (throttle 0, brake 0.5), which holds the car, and counts no timeout (nothing was ever
    received); the command exits 0 and prints the report."""
    from test_harness import cli
    code = cli.main(["hil", "reverse_uphill", "--channel", "test_hil_alone", "--duration", "0.4", "--fmu", str(hil_fmu),
                     "--out", str(tmp_path)])
    text = capsys.readouterr().out
    assert code == 0 and "late frames" in text and "ECU->plant latency" in text
    import json
    summary = json.loads((tmp_path / "reverse_uphill_hil_summary.json").read_text())
    assert summary["timing"]["frames"] == 400
    assert summary["sent"]["V4_WheelSpeed"]["sent"] == 41 and summary["sent"]["V4_DriveStatus"]["sent"] == 21
    frames = summary["requests"]["frames"]
    assert all(c["received"] == 0 and c["timeouts"] == 0 for c in frames.values())
    data, _ = results.read_csv(tmp_path / "reverse_uphill_hil.csv")
    assert np.all(data["throttle"] == 0.0) and np.all(data["brake"] == mapping.SAFE_BRAKE)
    assert np.max(np.abs(data["position"])) < 0.01


def test_hil_command_without_fmu_runs_the_default_native_fmu(tmp_path, capsys, monkeypatch):
    """Without --fmu the command runs the build's native FMU (built when missing or stale, like
    every default FMU: vehicle4wd_build.paths.newest_source_time), as the documented commands do."""
    from test_harness import cli
    from test_harness.hil import fmu as hil_fmu_module

    default = tmp_path / "dist" / "Vehicle4WD_native.fmu"
    monkeypatch.setattr(hil_fmu_module, "DEFAULT_FMU", default)
    monkeypatch.setattr(hil, "DEFAULT_FMU", default)
    code = cli.main(["hil", "reverse_uphill", "--channel", "test_hil_default_fmu", "--duration", "0.2",
                     "--out", str(tmp_path / "out")])
    out = capsys.readouterr().out
    assert code == 0 and f"built {default}" in out and default.is_file()
    assert (tmp_path / "out" / "reverse_uphill_hil.csv").is_file()
    assert hil_fmu_module.ensure_native_fmu(default) == default            # up to date: not rebuilt
    assert "built" not in capsys.readouterr().out


def test_unavailable_interface_is_a_clear_error(hil_fmu, tmp_path, capsys):
    from test_harness import cli
    code = cli.main(["hil", "reverse_uphill", "--interface", "socketcan", "--channel", "no_such_can9",
                     "--fmu", str(hil_fmu), "--out", str(tmp_path)])
    assert code == 2
    assert "cannot open CAN interface 'socketcan' channel 'no_such_can9'" in capsys.readouterr().err


def test_ecu_alone_waits_for_the_plant_and_holds(capsys):
    """`hil-ecu` with no plant on the bus: the ECU sends its requests at their cycle times, valid
    end to end, asking to hold the car (throttle 0, the law's hold brake), and reports no plant
    frame; exit 0."""
    from test_harness import cli
    listener = can.Bus(interface="virtual", channel="test_hil_ecu_alone")
    try:
        code = cli.main(["hil-ecu", "reverse_uphill", "--interface", "virtual", "--channel", "test_hil_ecu_alone",
                         "--duration", "0.3"])
        got = []
        msg = listener.recv(timeout=0)
        while msg is not None:
            got.append(msg)
            msg = listener.recv(timeout=0)
    finally:
        listener.shutdown()
    assert code == 0 and '"received": 0' in capsys.readouterr().out
    rx = codec.Receiver(PEDAL)
    pedals = [rx.accept(m.data, 0.0) for m in got if m.arbitration_id == PEDAL.frame_id]
    assert len(pedals) >= 25 and pedals[0] is None and all(p is not None for p in pedals[1:])   # the first initialises
    assert all(p["throttle"] == 0.0 and p["brake"] == 1.0 for p in pedals[1:])
    gears = [codec.decode(GEAR, m.data)[1] for m in got if m.arbitration_id == GEAR.frame_id]
    assert len(gears) >= 12 and all(g["gear"] == -1 and not g["done"] for g in gears)


class SteeringEcu(threading.Thread):
    """A test ECU on the bus asking for D, no throttle, no brake and a steering angle, each frame
    at its cycle time with its alive counter."""

    def __init__(self, channel, steering_angle):
        super().__init__(daemon=True)
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.requests = {"throttle": 0.0, "brake": 0.0, "gear": 1, "parking_brake": False, "done": False,
                         "steering_angle": steering_angle}
        self.senders = {f.name: codec.Sender(f) for f in mapping.ECU_FRAMES}
        self.quit = threading.Event()

    def run(self):
        cycle = 0
        while not self.quit.wait(0.01):
            for f in mapping.ECU_FRAMES:
                if cycle % (f.cycle_ms // 10) == 0:
                    self.bus.send(can.Message(arbitration_id=f.frame_id, is_extended_id=False,
                                              data=self.senders[f.name].encode(self.requests)))
            cycle += 1

    def stop(self):
        self.quit.set()
        self.join(timeout=2.0)
        self.bus.shutdown()


def test_steering_request_steers_the_plant_and_the_planar_sensors_come_back(hil_fmu, tmp_path):
    """An ECU asks for 20 deg while the car rolls down the manoeuvre's -10 deg slope: the plant
    applies the request and its actuator moves from the start-up angle 0 at its 25 deg/s rate limit; every V4_Steering and
    V4_Wheel* frame on the bus passes the end-to-end check and carries the plant's values of the
    step it follows; turning left, the right wheels turn faster and count more pulses than the left."""
    ecu = SteeringEcu("test_hil_steer", 20.0)
    ecu.start()
    try:
        summary = hil.run("reverse_uphill", interface="virtual", channel="test_hil_steer", out=tmp_path,
                          fmu=hil_fmu, duration=2.0, quiet=True)
    finally:
        ecu.stop()
    assert summary["error"] is None
    r = summary["result"]
    applied = r["steering_angle"]
    assert np.all(applied[r["time"] > 0.1] == pytest.approx(20.0))            # the ECU's request, from its frames
    delta = r["steering_angle_measured"]
    ramp = (delta > 1.0) & (delta < 19.0)
    rate = np.polyfit(r["time"][ramp], delta[ramp], 1)[0]
    assert rate == pytest.approx(25.0, rel=1e-3) and delta[-1] == pytest.approx(20.0)
    assert r["vehicle_speed"][-1] > 0.3 and r["yaw"][-1] > 0.0                # rolling forwards, turning left
    frames = {f.frame_id: f for f in (mapping.BY_NAME[n] for n in ("V4_Steering", "V4_WheelFL", "V4_WheelFR",
                                                                   "V4_WheelRL", "V4_WheelRR"))}
    got = {i: [] for i in frames}
    for msg in can.LogReader(str(tmp_path / "reverse_uphill_hil_bus.log")):
        if msg.arbitration_id in frames:
            got[msg.arbitration_id].append(codec.decode(frames[msg.arbitration_id], msg.data)[1])   # CRC checked
    for frame_id, values in got.items():
        frame = frames[frame_id]
        every = frame.cycle_ms                   # plant frames of 1 ms per cycle
        assert len(values) == len(r["time"]) // every + 1, frame.name          # one at t = 0, then each cycle
        for j, decoded in enumerate(values[1:], start=1):
            k = j * every - 1                    # sent after the step that ended at j cycles
            for s in frame.signals:
                tolerance = 0 if s.type == mapping.INTEGER else 0.5 * s.factor * (1 + 1e-9)
                assert abs(decoded[s.name] - r[s.name][k]) <= tolerance, (frame.name, s.name, k)
    last = {w: got[mapping.BY_NAME[f"V4_Wheel{w.upper()}"].frame_id][-1] for w in ("fl", "fr", "rl", "rr")}
    count = {w: last[w][f"wheel_pulse_count_{w}"] for w in last}
    assert count["fl"] > 5 and count["rl"] > 5
    assert count["fr"] >= count["fl"] and count["rr"] >= count["rl"]
    assert last["fr"]["wheel_speed_measured_fr"] > last["fl"]["wheel_speed_measured_fl"] > 0.0
