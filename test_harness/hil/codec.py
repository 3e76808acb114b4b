"""Encoder/decoder of the frames of mapping.py, with the end-to-end protection described there
(AUTOSAR E2E profile 1: CRC-8 SAE J1850 over data ID and payload, alive counter), the
receiver's checks (profile 1 and the E2E state machine, e2e.py) and its timeout.

Plain integer arithmetic, no cantools at run time: a frame is packed in a few microseconds, which
the 1 ms plant frame needs. The tests check it against cantools reading dist/Vehicle4WD.dbc.
"""
import math

from vehicle4wd_build.can_mapping import BOOLEAN, COUNTER_MODULO, COUNTER_START_BIT, CRC_BYTE, DLC, INTEGER
from vehicle4wd_build.e2e_profile import CRC_START

from . import e2e


def _crc8_table():
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return tuple(table)


_CRC8 = _crc8_table()


def crc8_sae_j1850(data, crc=0xFF):
    """CRC-8 SAE J1850: polynomial 0x1D, initial value `crc` (0xFF), final XOR 0xFF, not
    reflected (check value of b"123456789": 0x4B)."""
    for b in data:
        crc = _CRC8[crc ^ b]
    return crc ^ 0xFF


def crc8_p01(data_id, payload):
    """AUTOSAR E2E profile 1's CRC in data-ID mode BOTH (vehicle4wd_build/e2e_profile.py): CRC-8
    SAE J1850 over the data ID (low, high byte) and payload bytes 1..7, start value 0x00 and no
    final XOR."""
    head = bytes((data_id & 0xFF, (data_id >> 8) & 0xFF))
    return crc8_sae_j1850(head + bytes(payload[1:DLC]), crc=CRC_START) ^ 0xFF


def frame_crc(frame, payload):
    """The CRC of byte 0 of `frame` (crc8_p01 over its data ID and payload bytes 1..7)."""
    return crc8_p01(frame.data_id, payload)


class EncodeError(ValueError):
    """A value that the frame cannot carry (outside its signal's range, not finite, wrong type)."""


def _raw(signal, value):
    if signal.type == BOOLEAN:
        if value not in (0, 1):           # True/False, 0/1
            raise EncodeError(f"{signal.name} = {value!r} is not a Boolean")
        return int(bool(value))
    if signal.type == INTEGER and (isinstance(value, bool) or not math.isfinite(value) or value != int(value)):
        raise EncodeError(f"{signal.name} = {value!r} is not an integer")
    try:
        raw = round(value / signal.factor)
    except (TypeError, ValueError, OverflowError) as e:
        raise EncodeError(f"{signal.name} = {value!r} is not a finite number") from e
    if not signal.raw_min <= raw <= signal.raw_max:
        raise EncodeError(f"{signal.name} = {value!r} is outside [{signal.minimum}, {signal.maximum}]")
    return raw


def saturate(signal, value):
    """`value` limited to the signal's range (a sensor interface reports its limit)."""
    if signal.type == BOOLEAN:
        return bool(value)
    return min(max(value, signal.minimum), signal.maximum)


def encode(frame, values, counter):
    """The 8 data bytes of `frame` carrying `values` (name -> physical value; every signal of
    the frame) and alive counter `counter` (0..14), CRC in byte 0. Raises EncodeError for a
    value the frame cannot carry."""
    if not 0 <= counter < COUNTER_MODULO:
        raise EncodeError(f"{frame.name}: alive counter {counter!r} outside 0..{COUNTER_MODULO - 1}")
    word = counter << COUNTER_START_BIT
    for s in frame.signals:
        word |= (_raw(s, values[s.name]) & ((1 << s.length) - 1)) << s.start
    data = bytearray(word.to_bytes(DLC, "little"))
    data[CRC_BYTE] = frame_crc(frame, data)
    return bytes(data)


def unpack(frame, data):
    """(counter, values, problem) of 8 data bytes, without checking the CRC; problem names the
    first signal outside its range (None when all are in range)."""
    word = int.from_bytes(bytes(data), "little")
    counter = (word >> COUNTER_START_BIT) & 0xF
    values, problem = {}, None
    for s in frame.signals:
        raw = (word >> s.start) & ((1 << s.length) - 1)
        if s.signed and raw >> (s.length - 1):
            raw -= 1 << s.length
        if problem is None and not s.raw_min <= raw <= s.raw_max:
            problem = f"{s.name} raw {raw} outside [{s.raw_min}, {s.raw_max}]"
        values[s.name] = bool(raw) if s.type == BOOLEAN else raw if s.type == INTEGER else raw * s.factor
    if problem is None and counter >= COUNTER_MODULO:
        problem = f"alive counter {counter} outside 0..{COUNTER_MODULO - 1}"
    return counter, values, problem


def decode(frame, data):
    """(counter, values) of a frame whose CRC and ranges are right; raises ValueError otherwise."""
    if len(data) != DLC:
        raise ValueError(f"{frame.name}: {len(data)} data bytes, expected {DLC}")
    if data[CRC_BYTE] != frame_crc(frame, data):
        raise ValueError(f"{frame.name}: CRC mismatch")
    counter, values, problem = unpack(frame, data)
    if problem:
        raise ValueError(f"{frame.name}: {problem}")
    return counter, values


class Sender:
    """Alive counter of one transmitted frame: encode() uses 0, 1, ..., 14, 0, ..."""

    def __init__(self, frame):
        self.frame = frame
        self.counter = 0
        self.sent = 0
        self.saturated = 0           # values limited to the signal's range (saturating encode)

    def encode(self, values, saturating=False):
        if saturating:
            limited = {}
            for s in self.frame.signals:
                v = values[s.name]
                limited[s.name] = saturate(s, v)
                self.saturated += limited[s.name] != v
            values = limited
        data = encode(self.frame, values, self.counter)
        self.counter = (self.counter + 1) % COUNTER_MODULO
        self.sent += 1
        return data


class Receiver:
    """The receiver's end-to-end check of one frame: AUTOSAR E2E profile 1 and the E2E state
    machine (e2e.py, configured by vehicle4wd_build/e2e_profile.py), the behaviour of the C rig
    runner (fmu_src/rig/v4_e2e.c).

    accept(data, now) checks one reception (after the checks with no new data of the frame's
    cycle times that ended by `now` without a reception) and returns its values when its status
    is OK and the state machine VALID after it, else None (counted by kind). poll(now) does the
    checks due by `now` and tells whether the frame is timed out: its state machine not VALID
    (no frames yet, or no OK status in the last WINDOW_SIZE checks, or too many errors).
    `values` are the last values used; `status` and `state` the last check's."""

    COUNTERS = ("received", "used", "crc_errors", "counter_errors", "range_errors", "length_errors",
                "timeouts")

    def __init__(self, frame):
        self.frame = frame
        self.cycle_s = frame.cycle_ms / 1000.0
        self.counts = dict.fromkeys(self.COUNTERS, 0)
        self.statuses = dict.fromkeys(e2e.P01_STATUSES, 0)
        self.p01 = e2e.P01Check(frame.data_id, crc8_p01)
        self.sm = e2e.StateMachine()
        self.values = None
        self.status = self.last_problem = None
        self.timeout_time = 0.0         # total time timed out after the first frame used [s]
        self._timeout_since = None
        self._anchor, self._cycles = None, 0    # cycle times end at anchor + j * cycle (the first call's time)
        self._checked = False           # a reception was checked in the current cycle time

    @property
    def state(self):
        return self.sm.state

    @property
    def timed_out(self):
        return self.sm.state != e2e.VALID

    def _check(self, sm_status, now):
        """The state machine with one check's status; True when VALID after it."""
        was_valid = self.sm.state == e2e.VALID
        valid = self.sm.check(sm_status) == e2e.VALID
        if was_valid and not valid:
            self.counts["timeouts"] += 1
            self._timeout_since = now
        elif valid and not was_valid and self._timeout_since is not None:
            self.timeout_time += now - self._timeout_since
            self._timeout_since = None
        return valid

    def _p01(self, data):
        self.status = self.p01.check(data)
        self.statuses[self.status] += 1
        return self.status

    def _advance(self, now):
        """The checks with no new data at the ends of the cycle times up to `now` without a reception."""
        if self._anchor is None:
            self._anchor = now
        while now >= self._anchor + (self._cycles + 1) * self.cycle_s:
            self._cycles += 1
            if not self._checked:
                self._check(e2e.map_status(self._p01(None)), self._anchor + self._cycles * self.cycle_s)
            self._checked = False

    def _reject(self, kind, problem):
        self.counts[kind] += 1
        self.last_problem = problem
        return None

    def accept(self, data, now):
        self._advance(now)
        self._checked = True
        self.counts["received"] += 1
        if len(data) != DLC:                  # not a frame of this profile: an error
            self.status = None
            self._check(e2e.P_ERROR, now)
            return self._reject("length_errors", f"{len(data)} data bytes")
        status = e2e.map_status(self._p01(bytes(data)))
        values = problem = None
        if status == e2e.P_OK:
            _, values, problem = unpack(self.frame, data)
            if problem:                       # right CRC and counter, a value out of range: an error
                status = e2e.P_ERROR
        valid = self._check(status, now)
        if self.status == e2e.WRONGCRC:
            return self._reject("crc_errors", "CRC mismatch or no alive counter")
        if problem:
            return self._reject("range_errors", problem)
        if self.status in (e2e.REPEATED, e2e.WRONGSEQUENCE):
            return self._reject("counter_errors", f"{self.status}: counter {data[1] & 0x0F}")
        if status != e2e.P_OK or not valid:   # INITIAL, or OK while the state machine is not VALID
            self.last_problem = f"{self.status}, state machine {self.sm.state}"
            return None
        self.values = values
        self.counts["used"] += 1
        return values

    def poll(self, now):
        """True while the frame is timed out (its state machine not VALID)."""
        self._advance(now)
        return self.sm.state != e2e.VALID

    def report(self, now):
        out = dict(self.counts)
        out["time_timed_out_s"] = self.timeout_time + (now - self._timeout_since if self._timeout_since is not None
                                                       else 0.0)
        out["state"] = self.sm.state
        out["p01"] = dict(self.statuses)
        return out
