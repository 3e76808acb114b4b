"""The rig runner vehicle4wd-rt (fmu_src/rig/, C99 and POSIX) and the frames it speaks.

- The C codec generated from the mapping table (libv4can.so, loaded with ctypes) packs every
  signal to the same bytes as the Python codec, cantools reads them back from the DBC, and it
  refuses the same values.
- E2E: the frames are AUTOSAR E2E profile 1 (data-ID mode BOTH) by the independent autosar-e2e
  package, on recorded and forged frames; the C check and state machine give the same statuses
  and states as the Python receiver's (test_harness/hil/e2e.py) on random sequences.
- End to end, in real time (one manoeuvre, about 17 s, and one stopped-ECU run, about 8 s):
  vehicle4wd-rt against the Python reference ECU over the UDP loopback transport completes
  reverse_uphill within its targets while forged frames are rejected one by one, an ECU that stops
  gets the timeout reaction; the report is consistent with the per-cycle timestamps (a deadline
  miss is a cycle whose work ended after the next deadline, put down to a late wake-up or a long
  cycle; the test does not fail on this shared machine's timing); the FMI 3.0 edition runs;
  without privileges it runs and says what it could not get; a new mapping row needs no code; bad
  arguments: one line, exit 2 (an FMU's refusal: exit 3).
"""
import ctypes
import json
import random
import shutil
import subprocess
import tempfile
import zipfile
from pathlib import Path

import can
import cantools
import numpy as np
import pytest

from test_harness.hil import rig
from test_harness.hil import codec, e2e
from test_harness.hil.udp_bus import INTERFACE
from vehicle4wd_build import can_mapping as mapping, e2e_profile, rig as rig_build

from can_injector import Injector

autosar_e2e = pytest.importorskip("e2e", reason="the autosar-e2e package (the independent E2E profile 1)")

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="the rig runner needs gcc")


class Signal(ctypes.Structure):
    _fields_ = [("name", ctypes.c_char_p), ("type", ctypes.c_char), ("start", ctypes.c_int), ("length", ctypes.c_int),
                ("is_signed", ctypes.c_int), ("factor", ctypes.c_double), ("minimum", ctypes.c_double),
                ("maximum", ctypes.c_double), ("raw_min", ctypes.c_int64), ("raw_max", ctypes.c_int64),
                ("on_timeout", ctypes.c_int), ("timeout_value", ctypes.c_double)]


class Frame(ctypes.Structure):
    _fields_ = [("name", ctypes.c_char_p), ("id", ctypes.c_uint32), ("cycle_ms", ctypes.c_int),
                ("plant_sends", ctypes.c_int), ("first_signal", ctypes.c_int), ("nsignals", ctypes.c_int)]


def load_codec(path):
    """libv4can.so (the generated codec and the E2E check) with its functions' types."""
    lib = ctypes.CDLL(str(path))
    lib.v4_can_frame.restype = ctypes.POINTER(Frame)
    lib.v4_can_frame.argtypes = [ctypes.c_uint32]
    lib.v4_can_signals.restype = ctypes.POINTER(Signal)
    lib.v4_can_pack.argtypes = [ctypes.POINTER(Frame), ctypes.POINTER(Signal), ctypes.POINTER(ctypes.c_double),
                                ctypes.c_uint, ctypes.c_char_p]
    lib.v4_can_unpack.argtypes = [ctypes.POINTER(Frame), ctypes.POINTER(Signal), ctypes.c_char_p,
                                  ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_uint)]
    lib.v4_e2e_config.restype = ctypes.c_void_p
    lib.v4_p01_check.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_uint16, ctypes.c_char_p, ctypes.c_int]
    lib.v4_sm_check.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int]
    lib.v4_e2e_init.argtypes = [ctypes.c_void_p]
    lib.v4_e2e_sm_state.argtypes = [ctypes.c_void_p]
    lib.v4_e2e_state_size.restype = ctypes.c_size_t
    return lib


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    return load_codec(rig_build.build_codec_library(tmp_path_factory.mktemp("codec") / "libv4can.so"))


def c_pack(lib, frame, values, counter):
    f = lib.v4_can_frame(frame.frame_id)
    array = (ctypes.c_double * len(frame.signals))(*[float(values[s.name]) for s in frame.signals])
    out = ctypes.create_string_buffer(8)
    return lib.v4_can_pack(f, lib.v4_can_signals(), array, counter, out), out.raw


def c_unpack(lib, frame, data):
    f = lib.v4_can_frame(frame.frame_id)
    values = (ctypes.c_double * len(frame.signals))()
    counter = ctypes.c_uint()
    problem = lib.v4_can_unpack(f, lib.v4_can_signals(), bytes(data), values, ctypes.byref(counter))
    return problem, counter.value, {s.name: values[j] for j, s in enumerate(frame.signals)}


def _samples(signal, rng, n=40):
    """Raw values: the range's ends, zero where in range, random ones."""
    raws = {signal.raw_min, signal.raw_max, *(rng.randint(signal.raw_min, signal.raw_max) for _ in range(n))}
    if signal.raw_min <= 0 <= signal.raw_max:
        raws.add(0)
    return sorted(raws)


def _physical(signal, raw):
    if signal.type == mapping.BOOLEAN:
        return bool(raw)
    return raw if signal.type == mapping.INTEGER else raw * signal.factor


def test_c_table_is_the_mapping(lib):
    assert lib.v4_can_nframes() == len(mapping.FRAMES)
    signals = lib.v4_can_signals()
    for frame in mapping.FRAMES:
        f = lib.v4_can_frame(frame.frame_id).contents
        assert (f.name.decode(), f.cycle_ms, bool(f.plant_sends)) == (frame.name, frame.cycle_ms,
                                                                       frame.sender == mapping.PLANT_NODE)
        for j, s in enumerate(frame.signals):
            c = signals[f.first_signal + j]
            assert (c.name.decode(), c.start, c.length, bool(c.is_signed), c.raw_min, c.raw_max) == \
                (s.name, s.start, s.length, s.signed, s.raw_min, s.raw_max)
            assert c.factor == s.factor and c.minimum == s.minimum and c.maximum == s.maximum
    assert not lib.v4_can_frame(0x7FF)


@pytest.mark.parametrize("frame", mapping.FRAMES, ids=lambda f: f.name)
def test_every_signal_round_trips_python_dbc_c(lib, frame):
    """Each signal at the ends of its range and at random values, the others random: the C codec
    packs the Python codec's bytes, unpacks them to the same values, cantools (reading the DBC the
    build writes) decodes the same physical values and the same CRC and counter."""
    db = cantools.database.load_string(__import__("vehicle4wd_build.dbc", fromlist=["dbc_text"]).dbc_text(),
                                       database_format="dbc", strict=True)
    message = db.get_message_by_frame_id(frame.frame_id)
    rng = random.Random(frame.frame_id)
    for s in frame.signals:
        for raw in _samples(s, rng):
            values = {o.name: _physical(o, rng.randint(o.raw_min, o.raw_max)) for o in frame.signals}
            values[s.name] = _physical(s, raw)
            counter = rng.randrange(mapping.COUNTER_MODULO)
            ours = codec.encode(frame, values, counter)
            problem, theirs = c_pack(lib, frame, values, counter)
            assert problem == -1 and theirs == ours, (s.name, raw)
            problem, c_counter, c_values = c_unpack(lib, frame, ours)
            assert problem == -1 and c_counter == counter
            py_counter, py_values = codec.decode(frame, ours)
            decoded = message.decode(ours, decode_choices=False)
            for o in frame.signals:
                assert c_values[o.name] == pytest.approx(float(py_values[o.name]), abs=0, rel=0), o.name
                assert decoded[o.name] == pytest.approx(float(py_values[o.name]), rel=1e-12, abs=1e-12), o.name
            assert decoded[frame.name + "_CRC"] == ours[0] and decoded[frame.name + "_AliveCounter"] == counter


def test_a_new_row_of_the_table_needs_no_code(monkeypatch, tmp_path):
    """A frame added to the mapping (here a plant frame of three signals, one of them signed) is in
    the generated C table and packs to the Python codec's bytes: the generator is table-driven."""
    extra = mapping._frame(mapping.FrameSpec("V4_Extra", 0x1F0, 20, mapping.PLANT_NODE, (
        mapping.SignalSpec("acceleration_measured", 0.01, (-20.0, 20.0)), mapping.SignalSpec("brake_locked"),
        mapping.SignalSpec("gear_engaged", 1, (-1, 1))), "a test frame"))
    monkeypatch.setattr(mapping, "FRAMES", (*mapping.FRAMES, extra))
    lib = load_codec(rig_build.build_codec_library(tmp_path / "libv4can.so"))
    assert lib.v4_can_nframes() == len(mapping.FRAMES)
    for values in ({"acceleration_measured": -19.99, "brake_locked": True, "gear_engaged": -1},
                   {"acceleration_measured": 20.0, "brake_locked": False, "gear_engaged": 1}):
        assert c_pack(lib, extra, values, 9) == (-1, codec.encode(extra, values, 9))


@pytest.mark.parametrize("frame", mapping.FRAMES, ids=lambda f: f.name)
def test_c_codec_refuses_what_python_refuses(lib, frame):
    base = {s.name: _physical(s, max(s.raw_min, 0)) for s in frame.signals}
    for j, s in enumerate(frame.signals):
        bad = [float("nan"), float("inf")]
        if s.type == mapping.BOOLEAN:
            bad.append(2)
        else:
            bad += [s.maximum + s.factor, s.minimum - s.factor]
        if s.type == mapping.INTEGER:
            bad.append(0.5)
        for value in bad:
            with pytest.raises(codec.EncodeError):
                codec.encode(frame, {**base, s.name: value}, 0)
            assert c_pack(lib, frame, {**base, s.name: value}, 0)[0] == j, (s.name, value)
    assert c_pack(lib, frame, base, mapping.COUNTER_MODULO)[0] == -2      # counter 15 is not one
    # a raw value outside the range (e.g. throttle raw 1023): unpack names the signal
    for j, s in enumerate(frame.signals):
        if s.raw_max < (1 << s.length) - 1 and not s.signed:
            word = (s.raw_max + 1) << s.start
            assert c_unpack(lib, frame, word.to_bytes(8, "little"))[0] == j
            assert codec.unpack(frame, word.to_bytes(8, "little"))[2] is not None


# -- E2E -----------------------------------------------------------------------------------------
def test_p01_crc_is_the_autosar_profile(lib):
    """The CRC of every frame is E2E_P01's (autosar-e2e, data-ID mode BOTH): its protect writes our
    CRC byte, its check accepts our frames and refuses any single flipped bit or another data ID."""
    p01 = autosar_e2e.p01
    rng = random.Random(1)
    assert e2e_profile.PROFILE.startswith("AUTOSAR E2E profile 1")
    for frame in mapping.FRAMES:
        for counter in range(mapping.COUNTER_MODULO):
            values = {s.name: _physical(s, rng.randint(s.raw_min, s.raw_max)) for s in frame.signals}
            data = codec.encode(frame, values, counter)
            theirs = bytearray(data)
            theirs[0] = 0
            p01.e2e_p01_protect(theirs, frame.data_id, data_id_mode=p01.E2E_P01_DATAID_BOTH, length=8,
                                increment_counter=False)
            assert bytes(theirs) == data
            assert c_pack(lib, frame, values, counter)[1] == data
            assert p01.e2e_p01_check(bytearray(data), frame.data_id, data_id_mode=p01.E2E_P01_DATAID_BOTH)
            bit = rng.randrange(64)
            flipped = bytearray(data)
            flipped[bit // 8] ^= 1 << (bit % 8)
            theirs_ok = p01.e2e_p01_check(bytearray(flipped), frame.data_id)
            assert not theirs_ok
            assert codec.frame_crc(frame, flipped) != flipped[0]
            assert not p01.e2e_p01_check(bytearray(data), frame.data_id ^ 0x001)


class CE2E:
    """The C receiver (v4_p01_check, v4_sm_check) of one frame."""

    STATUS = ("OK", "NONEWDATA", "WRONGCRC", "SYNC", "INITIAL", "REPEATED", "OKSOMELOST", "WRONGSEQUENCE")
    SM = ("OK", "REPEATED", "WRONGSEQUENCE", "ERROR", "NONEWDATA")
    STATE = ("NODATA", "INIT", "VALID", "INVALID")

    def __init__(self, lib, frame):
        self.lib, self.frame = lib, frame
        self.state = ctypes.create_string_buffer(lib.v4_e2e_state_size())
        lib.v4_e2e_init(self.state)

    def check(self, data):
        lib = self.lib
        status = self.STATUS[lib.v4_p01_check(lib.v4_e2e_config(), self.state, self.frame.data_id,
                                              None if data is None else bytes(data), 0 if data is None else len(data))]
        sm = self.SM.index(e2e.map_status(status))
        lib.v4_sm_check(lib.v4_e2e_config(), self.state, sm)
        return status, self.STATE[lib.v4_e2e_sm_state(self.state)]


def _sequence(frame, rng, n=600):
    """Receptions of a sender with lost frames, repeats, jumps, corrupted frames, silences."""
    counter, out = 0, []
    for _ in range(n):
        r = rng.random()
        values = {s.name: _physical(s, rng.randint(s.raw_min, s.raw_max)) for s in frame.signals}
        if r < 0.6:
            out.append(codec.encode(frame, values, counter))
            counter = (counter + 1) % 15
        elif r < 0.7:
            counter = (counter + rng.randint(1, 6)) % 15           # lost frames
        elif r < 0.78:
            out.append(codec.encode(frame, values, (counter - 1) % 15))  # a repeat
        elif r < 0.86:
            bad = bytearray(codec.encode(frame, values, counter))
            bad[rng.randrange(8)] ^= 1 << rng.randrange(8)
            out.append(bytes(bad))
        elif r < 0.9:
            bad = bytearray(codec.encode(frame, values, 0))
            bad[1] |= 0x0F                                            # counter 15, CRC recomputed
            bad[0] = codec.frame_crc(frame, bad)
            out.append(bytes(bad))
        else:
            out.extend([None] * rng.randint(1, 8))                   # cycles without a frame
    return out


@pytest.mark.parametrize("seed", range(4))
def test_c_and_python_receivers_agree(lib, seed):
    """The C check and state machine give the Python receiver's status and state on every step;
    autosar-e2e agrees with both on which frames have a right CRC."""
    rng = random.Random(seed)
    frame = mapping.ECU_FRAMES[seed % len(mapping.ECU_FRAMES)]
    c = CE2E(lib, frame)
    p01, sm = e2e.P01Check(frame.data_id, codec.crc8_p01), e2e.StateMachine()
    seen = set()
    for data in _sequence(frame, rng):
        status = p01.check(data)
        state = sm.check(e2e.map_status(status))
        assert c.check(data) == (status, state)
        seen.add((status, state))
        if data is not None and data[1] & 0x0F != 0x0F:
            assert autosar_e2e.p01.e2e_p01_check(bytearray(data), frame.data_id) == (status != e2e.WRONGCRC)
    statuses = {s for s, _ in seen}
    assert {e2e.OK, e2e.OKSOMELOST, e2e.REPEATED, e2e.WRONGSEQUENCE, e2e.WRONGCRC, e2e.NONEWDATA} <= statuses
    assert {e2e.VALID, e2e.INVALID} <= {s for _, s in seen}


def _fmu_dir(fmu, tmp_path):
    dest = tmp_path / Path(fmu).stem
    with zipfile.ZipFile(fmu) as z:
        z.extractall(dest)
    return dest


def test_udp_bus_carries_frames_both_ways():
    """python-can's side of the loopback transport: standard, extended and remote frames between
    two nodes, a star of three; a bad channel is a clear error."""
    from test_harness.hil import udp_bus

    a, b, c = rig.free_ports(3)
    buses = [can.Bus(interface=INTERFACE, channel=f"{a}:{b},{c}"), can.Bus(interface=INTERFACE, channel=f"{b}:{a}"),
             can.Bus(interface=INTERFACE, channel=f"{c}:{a}")]
    try:
        sent = [can.Message(arbitration_id=0x100, is_extended_id=False, data=bytes(range(8))),
                can.Message(arbitration_id=0x1ABCDEF0, is_extended_id=True, data=b"\x01\x02"),
                can.Message(arbitration_id=0x123, is_extended_id=False, is_remote_frame=True, dlc=0)]
        for msg in sent:
            buses[0].send(msg)
        for bus in buses[1:]:
            for msg in sent:
                got = bus.recv(timeout=1.0)
                assert (got.arbitration_id, got.is_extended_id, got.is_remote_frame, bytes(got.data)) == \
                    (msg.arbitration_id, msg.is_extended_id, msg.is_remote_frame, bytes(msg.data))
        buses[1].send(sent[0])
        assert bytes(buses[0].recv(timeout=1.0).data) == bytes(range(8)) and buses[2].recv(timeout=0.05) is None
        assert udp_bus.unpack(b"short") is None
    finally:
        for bus in buses:
            bus.shutdown()
    with pytest.raises(ValueError, match="LOCALPORT:PEERPORT"):
        can.Bus(interface=INTERFACE, channel="47000")


# -- the runner ------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def runner():
    return rig.runner()


@pytest.fixture(scope="module")
def native_dir(native_fmu, tmp_path_factory):
    """The native FMU unzipped (the runner loads a folder)."""
    return _fmu_dir(native_fmu, tmp_path_factory.mktemp("native_dir"))


@pytest.fixture(scope="module")
def native_fmu_fmi3(tmp_path_factory):
    from vehicle4wd_build import fmus
    return fmus.build_native_fmi3(tmp_path_factory.mktemp("fmi3") / "Vehicle4WD_native_fmi3.fmu")


@pytest.fixture(scope="module")
def through_the_loopback(tmp_path_factory, native_dir):
    """reverse_uphill: vehicle4wd-rt and the reference ECU on the UDP loopback, with the injector
    (it hears both sides on its own port and sends its forgeries to both)."""
    out = tmp_path_factory.mktemp("rig")
    (monitor,) = rig.free_ports(1)
    state = {}

    def start(plant_port, ecu_port):
        listen = can.Bus(interface=INTERFACE, channel=f"{monitor}:{plant_port},{ecu_port}")
        state["injector"] = Injector(listen)
        state["injector"].start()

    summary = rig.run_manoeuvre("reverse_uphill", out=out, fmu=native_dir, quiet=True, monitor_ports=(monitor,),
                                on_start=start)
    injector = state["injector"]
    injector.stop()
    return summary, injector.sent, out


def test_rig_runs_the_manoeuvre_within_its_targets(through_the_loopback):
    summary, _, _ = through_the_loopback
    report = summary["report"]
    assert summary["returncode"] == 0 and summary["ecu"]["error"] is None, summary["stderr"]
    assert report["solver"] == "fixed" and report["fmi_version"] == 2
    assert report["stopped"].startswith("done")
    m = summary["metrics"]
    assert m["success"], m
    (leg,) = m["legs"]
    assert abs(leg["final_error_m"]) <= 0.05 and leg["rollback_m"] <= 0.05
    assert summary["result"]["done"][-1] > 0.5


def test_rig_rejects_forged_frames(through_the_loopback):
    summary, sent, _ = through_the_loopback
    assert min(sent.values()) >= 1, f"the injector found too few fresh frames: {sent}"
    pedal = summary["report"]["requests"]["ECU_PedalRequest"]
    p01 = pedal["p01"]
    # the replayed frame before (a counter 14 behind) and a jump of 7 are wrong sequences; the
    # forged out-of-range frame takes the next counter, so the genuine frame after it is repeated
    assert p01["WRONGSEQUENCE"] == sent["replay"] + sent["jump"]
    assert p01["REPEATED"] == sent["range"]
    assert p01["WRONGCRC"] == sent["crc"]
    assert pedal["length_errors"] == sent["length"] and pedal["range_errors"] == sent["range"]
    assert pedal["timeouts"] == 0 and p01["INITIAL"] == 1
    assert summary["ecu"]["plant_frames"]["V4_WheelSpeed"]["crc_errors"] == sent["plant_crc"]
    assert summary["report"]["unknown_frames"] == sent["plant_crc"]      # a plant frame is not for the plant
    assert np.max(summary["result"]["throttle"]) <= 0.6                  # the reference law's, never 1.0


def test_rig_report_is_consistent_with_its_timestamps(through_the_loopback):
    """The report's numbers are those of the per-cycle timestamps: cycles, deadline misses (work
    ended after the next deadline) split into late wake-ups and long work, the wake-up latency, the
    period histogram; the absolute schedule does not drift. The machine may be busy: misses are
    allowed, and the report says which were late wake-ups (the machine) and which long cycles."""
    summary, _, out = through_the_loopback
    t = summary["report"]["timing"]
    cycles = np.loadtxt(summary["files"]["timing"], delimiter=",", skiprows=1, ndmin=2)
    deadline, wake, step_begin, step_end, end = cycles.T
    assert t["cycles"] == len(cycles) == len(summary["result"]["time"])
    period = t["period_us"] * 1e3
    assert np.allclose(np.diff(deadline), period)
    late = end > deadline + period
    assert t["deadline_misses"] == int(np.sum(late)) == t["misses_late_wake"] + t["misses_long_compute"]
    latency = (wake - deadline) / 1e3
    assert t["wake_latency_us"]["max"] == pytest.approx(np.max(latency), abs=1e-3)
    assert t["wake_latency_us"]["median"] == pytest.approx(np.median(latency), abs=1e-3)
    assert t["step_us"]["p99"] == pytest.approx(np.percentile((step_end - step_begin) / 1e3, 99), abs=1e-3)
    compute = (end - wake) / 1e3
    assert t["compute_us"]["median"] == pytest.approx(np.median(compute), abs=1e-3)
    # a miss is put down to a late wake-up when the wake-up alone left less than the median work
    assert t["misses_late_wake"] == int(np.sum(latency[late] > t["period_us"] - np.median(compute)))
    assert np.median(compute) < 0.1 * t["period_us"]      # the cycle's own work is a small part of it
    assert sum(t["period_histogram"]["counts"]) == len(cycles) - 1
    assert np.mean(np.diff(wake)) == pytest.approx(period, rel=0.01)      # absolute schedule: no drift
    for name in ("reverse_uphill_rt.csv", "reverse_uphill_rt_bus.log", "reverse_uphill_rt_report.json",
                 "reverse_uphill_rt_timing.csv", "reverse_uphill_rt.txt", "reverse_uphill_rt_summary.json",
                 "reverse_uphill_rt.md", "reverse_uphill_rt_timing.png"):
        assert (out / name).stat().st_size > 0


def test_rig_bus_log_reads_back(through_the_loopback):
    """The candump log reads back in python-can: every frame of the mapping at its cycle time,
    every logged frame a valid profile 1 frame except the forged ones."""
    summary, sent, _ = through_the_loopback
    ids = {}
    bad = 0
    for msg in can.LogReader(str(summary["files"]["log"])):
        ids.setdefault(msg.arbitration_id, []).append(msg.timestamp)
        bad += len(msg.data) != 8 or not autosar_e2e.p01.e2e_p01_check(bytearray(msg.data), msg.arbitration_id)
    assert bad == sent["crc"] + sent["length"] + sent["plant_crc"]
    for f in mapping.FRAMES:
        stamps = np.array(ids[f.frame_id])
        period = np.median(np.diff(stamps[stamps > stamps[0] + 0.2]))
        assert period == pytest.approx(f.cycle_ms / 1000.0, rel=0.1), f.name


def test_rig_stopped_ecu_gets_the_timeout_reaction(native_dir, tmp_path):
    """The ECU goes silent while the car reverses: within 5 cycle times the runner applies throttle
    0 and brake >= 0.5 and keeps the gear, until the end; the car stops and is held."""
    stop_at = 6.5
    summary = rig.run_manoeuvre("reverse_uphill", out=tmp_path, fmu=native_dir, quiet=True, ecu_stop_at=stop_at,
                                duration=stop_at + 1.8)
    assert summary["returncode"] == 0, summary["stderr"]
    r = summary["result"]
    t = r["time"]
    assert np.min(np.abs(r["vehicle_speed"][(t > stop_at - 0.5) & (t < stop_at)])) > 0.1
    requests = summary["report"]["requests"]
    assert requests["ECU_PedalRequest"]["timeouts"] >= 1 and requests["ECU_GearRequest"]["timeouts"] >= 1
    assert requests["ECU_PedalRequest"]["state"] == "INVALID"
    after = t > stop_at + (mapping.TIMEOUT_CYCLES + 1) * 0.010 + 0.05   # 5 to 6 cycles, a margin for a busy machine
    assert np.all(r["throttle"][after] == 0.0) and np.all(r["brake"][after] >= mapping.SAFE_BRAKE)
    assert np.all(r["gear"][after] == -1) and np.all(r["ECU_PedalRequest_timed_out"][after] == 1.0)
    held = t > stop_at + 1.0
    assert np.all(r["brake_locked"][held] > 0.5) and np.ptp(r["position"][held]) < 0.01


def test_rig_runs_the_fmi3_edition_and_without_privileges(runner, native_fmu_fmi3, request):
    """The FMI 3.0 edition, as user nobody without capabilities, no ECU: it asks for SCHED_FIFO
    and a CPU, runs all the same and says what it could not get; the plant holds the car."""
    setpriv = shutil.which("setpriv")
    tmp_path = Path(tempfile.mkdtemp(prefix="v4rt_"))       # a folder user nobody reaches
    request.addfinalizer(lambda: shutil.rmtree(tmp_path, ignore_errors=True))
    tmp_path.chmod(0o777)
    folder = _fmu_dir(native_fmu_fmi3, tmp_path)
    exe = tmp_path / "vehicle4wd-rt"
    shutil.copy(runner, exe)
    port, peer = rig.free_ports(2)
    args = [str(exe), "--fmu", str(folder), "--can", f"udp:{port}:{peer}", "--duration", "0.3", "--priority", "50",
            "--cpu", "0", "--report", str(tmp_path / "r.json"), "--record", "position", "--csv",
            str(tmp_path / "r.csv"), "--set", "slope=-10"]
    if setpriv is not None:
        args = [setpriv, "--reuid", "65534", "--regid", "65534", "--clear-groups", "--inh-caps", "-all",
                "--bounding-set", "-all", *args]
    done = subprocess.run(args, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["fmi_version"] == 3 and report["solver"] == "fixed"
    assert report["timing"]["cycles"] == 300
    assert report["sent"]["V4_WheelSpeed"]["sent"] == 31          # t = 0, then every 10 ms
    if setpriv is not None and subprocess.run([setpriv, "--reuid", "65534", "true"]).returncode == 0:
        assert report["privileges"]["scheduling"].startswith("NOT SCHED_FIFO")
        assert "NOT SCHED_FIFO 50" in done.stdout
    data = rig.read_csv(tmp_path / "r.csv")
    assert np.all(data["throttle"] == 0.0) and np.all(data["brake"] == mapping.SAFE_BRAKE)   # start-up reaction
    assert np.all(data["ECU_PedalRequest_timed_out"] == 1.0)
    assert np.max(np.abs(data["position"])) < 0.01                                  # which holds the car


@pytest.mark.parametrize("args, code, message", [
    ([], 2, "--fmu UNZIPDIR is required"),
    (["--fmu", "/nonexistent"], 2, "cannot read /nonexistent/modelDescription.xml"),
    (["--fmu", "{fmu}", "--duration", "-1"], 2, "--duration: expected a number in"),
    (["--fmu", "{fmu}", "--can", "udp:1"], 2, "expected udp:LOCALPORT:PEERPORT"),
    (["--fmu", "{fmu}", "--set", "nosuch=1"], 2, "the FMU has no variable nosuch"),
    (["--fmu", "{fmu}", "--set", "slope=abc"], 2, "--set slope=abc: expected NAME=NUMBER"),
    (["--fmu", "{fmu}", "--can", "nosuchcan0"], 2, "nosuchcan0"),
    (["--bogus"], 2, "unknown option --bogus"),
    # the FMU refuses it (at its first step, as it reports refused values): exit 3, its message
    (["--fmu", "{fmu}", "--set", "slope=90", "--can", "udp:{port}"], 3, "slope = 90.0 is outside the allowed range"),
])
def test_rig_bad_arguments_one_line(runner, native_dir, args, code, message):
    port = "%d:%d" % tuple(rig.free_ports(2))
    done = subprocess.run([str(runner), "--quiet", *[a.replace("{fmu}", str(native_dir)).replace("{port}", port)
                                                     for a in args]], capture_output=True, text=True, timeout=60)
    assert done.returncode == code and message in done.stderr, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1, done.stderr


def test_launcher_bad_manoeuvre_is_one_line(capsys):
    assert rig.main(["--manoeuvre", "nosuch_manoeuvre"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("vehicle4wd-rt: ") and len(err.strip().splitlines()) == 1


def _vcan0():
    import socket
    try:
        with socket.socket(socket.PF_CAN, socket.SOCK_RAW, socket.CAN_RAW) as s:
            s.bind(("vcan0",))
        return True
    except (OSError, AttributeError):
        return False


@pytest.mark.skipif(not _vcan0(), reason="no SocketCAN interface vcan0 (docs/hil.md, the rig recipe)")
def test_rig_on_socketcan_vcan0(runner, native_dir, tmp_path):
    """On a rig with vcan0: the runner's frames on SocketCAN, read by python-can, right profile 1 frames."""
    listener = can.Bus(interface="socketcan", channel="vcan0")
    try:
        done = subprocess.run([str(runner), "--fmu", str(native_dir), "--can", "vcan0", "--duration", "0.3",
                               "--quiet"], capture_output=True, text=True, timeout=60)
        assert done.returncode == 0, done.stderr
        got = []
        while (msg := listener.recv(timeout=0.1)) is not None:
            got.append(msg)
    finally:
        listener.shutdown()
    wheel = [m for m in got if m.arbitration_id == mapping.BY_NAME["V4_WheelSpeed"].frame_id]
    assert len(wheel) == 31 and all(autosar_e2e.p01.e2e_p01_check(bytearray(m.data), m.arbitration_id) for m in got)
