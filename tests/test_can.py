"""The CAN interface of the plant: dist/Vehicle4WD.dbc and the codec, both from the one mapping
table (vehicle4wd_build/can_mapping.py).

- the DBC loads in cantools (strict: no overlapping signals, every signal inside its frame) and
  says what the table says: identifiers, senders, cycle times, E2E attributes, bits, scaling,
  ranges, units, value tables;
- every signal round-trips between the project's codec and cantools reading the DBC, both ways:
  range ends, one resolution step inside them, zero, negative values, values between two steps;
- the CRC is CRC-8 SAE J1850 (the catalogue's check value), covers the data ID and every payload
  byte; the receiver's checks (CRC, alive counter, ranges, timeout, resynchronisation) behave as
  documented.
"""
import math
import random

import cantools
import pytest

from vehicle4wd_build import fmus as build_fmu
from test_harness.hil import codec, e2e
from vehicle4wd_build import can_mapping as mapping, dbc


@pytest.fixture(scope="module")
def db(tmp_path_factory):
    path = build_fmu.build_dbc(tmp_path_factory.mktemp("dbc") / "Vehicle4WD.dbc")
    return cantools.database.load_file(str(path), strict=True)


def test_dbc_frames_match_the_table(db):
    assert sorted(m.frame_id for m in db.messages) == sorted(f.frame_id for f in mapping.FRAMES)
    for f in mapping.FRAMES:
        m = db.get_message_by_frame_id(f.frame_id)
        assert m.name == f.name and m.length == 8 and not m.is_extended_frame
        assert m.senders == [f.sender]
        assert m.cycle_time == f.cycle_ms
        attrs = m.dbc.attributes
        assert attrs["E2E_DataID"].value == f.data_id
        assert attrs["E2E_TimeoutTime"].value == mapping.TIMEOUT_CYCLES * f.cycle_ms
        names = [s.name for s in m.signals]
        assert names == [f.name + dbc.CRC_SUFFIX, f.name + dbc.COUNTER_SUFFIX, *(s.name for s in f.signals)]
        crc, counter = m.get_signal_by_name(names[0]), m.get_signal_by_name(names[1])
        assert (crc.start, crc.length, counter.start, counter.length) == (0, 8, 8, 4)
        for s in f.signals:
            c = m.get_signal_by_name(s.name)
            assert (c.start, c.length, c.is_signed, c.byte_order) == (s.start, s.length, s.signed, "little_endian")
            assert c.scale == s.factor and c.offset == 0
            assert (c.minimum, c.maximum) == (s.minimum, s.maximum)
            assert (c.unit or None) == s.unit
            assert c.receivers == [f.receiver]
            assert c.comment == _table(s.name).description.replace('"', "'")
            if s.choices:
                assert {int(k): str(v) for k, v in c.choices.items()} == s.choices


def _table(name):
    """The variable-table entry of a signal: the plant's, else the controller's."""
    from parking_controller.variables import BY_NAME as CONTROLLER
    from vehicle4wd.parameters import BY_NAME as PLANT
    return PLANT.get(name) or CONTROLLER[name]


def test_signals_are_the_tables_variables():
    """Every signal is a variable of the tables with its type and unit: plant frames carry plant
    outputs, ECU frames plant inputs (the ECU's requests) or the controller's outputs."""
    for f in mapping.FRAMES:
        for s in f.signals:
            var = _table(s.name)
            assert var.causality == ("output" if f.sender == mapping.PLANT_NODE or s.name == "done" else "input")
            assert var.type == s.type and (var.unit if var.unit != "1" else None) == s.unit


def test_request_ranges_are_the_plant_inputs_ranges():
    """A request the DBC allows is one the plant accepts, and the other way round."""
    from vehicle4wd.parameters import BY_NAME
    for f in mapping.ECU_FRAMES:
        for s in f.signals:
            var = BY_NAME.get(s.name)
            if var is not None and var.min is not None:
                assert (s.minimum, s.maximum) == (var.min, var.max)


def test_crc8_sae_j1850_check_value():
    assert codec.crc8_sae_j1850(b"123456789") == 0x4B      # the CRC catalogue's CRC-8/SAE-J1850
    assert codec.crc8_sae_j1850(b"") == 0x00


def _cases(s):
    """Physical values to round-trip: range ends, a step inside them, zero, between steps."""
    if s.type == mapping.BOOLEAN:
        return [False, True]
    step = s.factor
    cases = {s.minimum, s.maximum, s.minimum + step, s.maximum - step}
    if s.minimum < 0 < s.maximum:
        cases |= {0, -step, step}
    if s.type == mapping.REAL:
        cases |= {s.minimum + 0.4 * step, s.maximum - 0.6 * step, 0.5 * (s.minimum + s.maximum) + 0.37 * step}
        if s.minimum < 0:
            cases |= {s.minimum / 3 + 0.26 * step, -7.3 * step}
    return sorted(cases)


def _values(frame, name, value, rng):
    """`value` for signal `name`, random in-range values for the others."""
    out = {}
    for s in frame.signals:
        if s.name == name:
            out[s.name] = value
        elif s.type == mapping.BOOLEAN:
            out[s.name] = rng.random() < 0.5
        else:
            raw = rng.randint(s.raw_min, s.raw_max)
            out[s.name] = raw if s.type == mapping.INTEGER else raw * s.factor
    return out


def _close(s, got, expected):
    if s.type == mapping.BOOLEAN:
        return bool(got) == bool(expected)
    if s.type == mapping.INTEGER:
        return got == expected
    return abs(got - expected) <= 0.5 * s.factor * (1 + 1e-9)


@pytest.mark.parametrize("frame", mapping.FRAMES, ids=lambda f: f.name)
def test_every_signal_round_trips_through_cantools(db, frame):
    m = db.get_message_by_frame_id(frame.frame_id)
    rng = random.Random(frame.frame_id)
    counter = 0
    for s in frame.signals:
        for value in _cases(s):
            values = _values(frame, s.name, value, rng)
            data = codec.encode(frame, values, counter)
            # ours -> cantools
            decoded = m.decode(data, decode_choices=False, scaling=True)
            assert decoded[frame.name + dbc.COUNTER_SUFFIX] == counter
            assert decoded[frame.name + dbc.CRC_SUFFIX] == data[0]
            for t in frame.signals:
                assert _close(t, decoded[t.name], values[t.name]), (t.name, decoded[t.name], values[t.name])
            # ours -> ours
            got_counter, ours = codec.decode(frame, data)
            assert got_counter == counter
            for t in frame.signals:
                assert _close(t, ours[t.name], values[t.name])
                assert type(ours[t.name]) is {"Real": float, "Integer": int, "Boolean": bool}[t.type]
            # cantools -> ours (cantools packs the same bits; our CRC over its bytes)
            theirs = {t.name: (int(values[t.name]) if t.type == mapping.BOOLEAN else values[t.name])
                      for t in frame.signals}
            theirs[frame.name + dbc.COUNTER_SUFFIX] = counter
            theirs[frame.name + dbc.CRC_SUFFIX] = 0
            raw = bytearray(m.encode(theirs, scaling=True, strict=True))
            raw[0] = codec.frame_crc(frame, raw)
            assert bytes(raw) == data
            counter = (counter + 1) % mapping.COUNTER_MODULO


@pytest.mark.parametrize("frame", mapping.FRAMES, ids=lambda f: f.name)
def test_out_of_range_values_are_refused(frame):
    rng = random.Random(1)
    for s in frame.signals:
        bad = [2, "x", None] if s.type == mapping.BOOLEAN else [s.maximum + s.factor, s.minimum - s.factor]
        if s.type == mapping.REAL:
            bad += [math.nan, math.inf]
        if s.type == mapping.INTEGER:
            bad += [0.5]
        for value in bad:
            with pytest.raises(codec.EncodeError, match=s.name):
                codec.encode(frame, _values(frame, s.name, value, rng), 0)
    with pytest.raises(codec.EncodeError, match="counter"):
        codec.encode(frame, _values(frame, frame.signals[0].name, 0, rng), 15)


def test_saturating_sender_limits_and_counts():
    frame = mapping.BY_NAME["V4_WheelSpeed"]
    sender = codec.Sender(frame)
    data = sender.encode({"wheel_pulse_count": 2 ** 40, "wheel_speed_measured": -1000.0}, saturating=True)
    _, values = codec.decode(frame, data)
    assert values == {"wheel_pulse_count": 2 ** 31 - 1, "wheel_speed_measured": -300.0}
    assert sender.saturated == 2 and sender.counter == 1


def test_crc_covers_every_byte_and_the_data_id():
    frame = mapping.BY_NAME["ECU_PedalRequest"]
    data = codec.encode(frame, {"throttle": 0.25, "brake": 0.0}, 3)
    for i in range(1, 8):
        for bit in range(8):
            bad = bytearray(data)
            bad[i] ^= 1 << bit
            with pytest.raises(ValueError, match="CRC"):
                codec.decode(frame, bytes(bad))
    other = mapping.BY_NAME["ECU_GearRequest"]       # the same bytes under another data ID
    assert codec.frame_crc(other, data) != data[0]


def _request(throttle, counter, frame=mapping.BY_NAME["ECU_PedalRequest"]):
    return codec.encode(frame, {"throttle": throttle, "brake": 0.0}, counter)


def test_receiver_checks_and_timeout():
    """AUTOSAR E2E profile 1 with the state machine (vehicle4wd_build/e2e_profile.py): the first
    frame initialises, a repeated counter or a jump beyond MaxDeltaCounter (which grows by one per
    check) is a counter error, a wrong CRC, a short frame and an out-of-range value are errors;
    3 errors in the window of 5 checks invalidate the frame (the timeout reaction) until the window
    holds at most 1; 5 cycle times without a reception time it out; it recovers on the next frame."""
    frame = mapping.BY_NAME["ECU_PedalRequest"]
    rx = codec.Receiver(frame)
    assert rx.poll(0.0)                                    # nothing yet: not usable, not a timeout
    # (cycle times end at 0.01, 0.02, ...: anchored at the first call)
    assert rx.accept(_request(0.1, 7), 0.005) is None and rx.status == e2e.INITIAL    # any counter
    assert rx.accept(_request(0.2, 8), 0.015)["throttle"] == pytest.approx(0.2)
    assert rx.accept(_request(0.9, 8), 0.016) is None and rx.status == e2e.REPEATED   # a replay
    assert rx.accept(_request(0.9, 14), 0.017) is None and rx.status == e2e.WRONGSEQUENCE   # 6 > 4
    assert rx.accept(_request(0.3, 11), 0.025) is not None and rx.status == e2e.OKSOMELOST  # 2 lost
    assert rx.accept(_request(0.3, 0), 0.035) is None and rx.status == e2e.WRONGSEQUENCE    # 4 > 3
    bad = bytearray(_request(0.4, 12))
    bad[3] ^= 0x10
    assert rx.accept(bytes(bad), 0.045) is None and rx.status == e2e.WRONGCRC
    assert rx.accept(bytes(8), 0.046) is None and not rx.poll(0.046)   # 2 errors in the window: valid
    assert rx.accept(_request(0.5, 12)[:7], 0.047) is None and rx.poll(0.047)   # 3: invalid
    raw = bytearray(8)                                      # throttle raw 1023 = 1.023: out of range
    word = 12 << 8 | 1023 << 12
    raw[:] = word.to_bytes(8, "little")
    raw[0] = codec.frame_crc(frame, raw)
    assert rx.accept(bytes(raw), 0.048) is None and rx.status == e2e.OK      # profile 1 takes it
    assert rx.counts == {"received": 10, "used": 2, "crc_errors": 2, "counter_errors": 3, "range_errors": 1,
                         "length_errors": 1, "timeouts": 1}
    assert rx.values["throttle"] == pytest.approx(0.3)     # the last frame used
    # recovery: OK frames until the window holds at most one error
    for counter, t in ((13, 0.055), (14, 0.065), (0, 0.075)):
        assert rx.accept(_request(0.6, counter), t) is None and rx.state == e2e.INVALID
    assert rx.accept(_request(0.6, 1), 0.085)["throttle"] == pytest.approx(0.6)
    # silence: a check with no new data at the end of each cycle time without a frame
    assert not rx.poll(0.1399)
    assert rx.poll(0.1401) and rx.counts["timeouts"] == 2  # 5 checks without an OK one
    assert rx.poll(0.2) and rx.counts["timeouts"] == 2     # one timeout, however long
    assert rx.accept(_request(0.7, 5), 0.305)["throttle"] == pytest.approx(0.7)   # MaxDeltaCounter grew to 14
    assert not rx.poll(0.305)
    assert rx.report(0.305)["time_timed_out_s"] == pytest.approx((0.085 - 0.047) + (0.305 - 0.14))


def test_mapping_refuses_what_a_frame_cannot_carry():
    spec = mapping.FrameSpec("Big", 0x300, 10, mapping.PLANT_NODE,
                             (mapping.SignalSpec("wheel_pulse_count", 1, (-2 ** 31, 2 ** 31 - 1)),
                              mapping.SignalSpec("wheel_speed_measured", 0.0001, (-300.0, 300.0))), "")
    with pytest.raises(ValueError, match="needs 67 bits"):
        mapping._frame(spec)
    with pytest.raises(ValueError, match="whole number"):
        mapping._frame(mapping.FrameSpec("Odd", 0x301, 10, mapping.PLANT_NODE,
                                         (mapping.SignalSpec("brake_applied", 0.003, (0.0, 1.0)),), ""))
    with pytest.raises(ValueError, match="not an output"):
        mapping._frame(mapping.FrameSpec("Wrong", 0x302, 10, mapping.PLANT_NODE,
                                         (mapping.SignalSpec("throttle", 0.001),), ""))
