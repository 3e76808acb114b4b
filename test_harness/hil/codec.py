"""Encoder/decoder of the frames of mapping.py, with the end-to-end protection described there
(CRC-8 SAE J1850 over data ID and payload, alive counter), the receiver's checks and its timeout.

Plain integer arithmetic, no cantools at run time: a frame is packed in a few microseconds, which
the 1 ms plant frame needs. The tests check it against cantools reading dist/Vehicle4WD.dbc.
"""
from vehicle4wd_build.can_mapping import BOOLEAN, COUNTER_MODULO, COUNTER_START_BIT, CRC_BYTE, DLC, INTEGER, MAX_DELTA_COUNTER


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
    """CRC-8 SAE J1850: polynomial 0x1D, initial value 0xFF, final XOR 0xFF, not reflected
    (check value of b"123456789": 0x4B)."""
    for b in data:
        crc = _CRC8[crc ^ b]
    return crc ^ 0xFF


def frame_crc(frame, payload):
    """The CRC of byte 0: over the data ID (low, high byte) and payload bytes 1..7."""
    head = bytes((frame.data_id & 0xFF, (frame.data_id >> 8) & 0xFF))
    return crc8_sae_j1850(head + bytes(payload[1:DLC]))


class EncodeError(ValueError):
    """A value that the frame cannot carry (outside its signal's range, not finite, wrong type)."""


def _raw(signal, value):
    if signal.type == BOOLEAN:
        if value not in (0, 1):           # True/False, 0/1
            raise EncodeError(f"{signal.name} = {value!r} is not a Boolean")
        return int(bool(value))
    if signal.type == INTEGER and (isinstance(value, bool) or value != int(value)):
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
    """The receiver's end-to-end check and timeout of one frame (see mapping.py).

    accept(data, now) returns the values of a frame to use, or None for a rejected one (counted
    by kind); poll(now) tells whether the frame is timed out at wall time `now` [s] and counts
    the timeouts. `values` are the last values used."""

    COUNTERS = ("received", "used", "crc_errors", "counter_errors", "range_errors", "length_errors",
                "timeouts")

    def __init__(self, frame, timeout_s=None):
        self.frame = frame
        self.timeout_s = frame.timeout_ms / 1000.0 if timeout_s is None else timeout_s
        self.counts = dict.fromkeys(self.COUNTERS, 0)
        self.last_counter = None      # None: the next frame with a right CRC resynchronises
        self.last_used = None         # wall time of the last frame used
        self.values = None
        self.timed_out = False
        self.timeout_time = 0.0       # total time spent timed out [s]
        self._timeout_since = None
        self.last_problem = None

    def _reject(self, kind, problem):
        self.counts[kind] += 1
        self.last_problem = problem
        return None

    def accept(self, data, now):
        self.counts["received"] += 1
        if len(data) != DLC:
            return self._reject("length_errors", f"{len(data)} data bytes")
        if data[CRC_BYTE] != frame_crc(self.frame, data):
            return self._reject("crc_errors", "CRC mismatch")
        counter, values, problem = unpack(self.frame, data)
        if problem:
            return self._reject("range_errors", problem)
        if self.last_counter is not None:
            delta = (counter - self.last_counter) % COUNTER_MODULO
            if not 1 <= delta <= MAX_DELTA_COUNTER:
                return self._reject("counter_errors", f"counter {self.last_counter} -> {counter}")
        self.last_counter, self.last_used, self.values = counter, now, values
        self.counts["used"] += 1
        if self.timed_out:
            self.timed_out = False
            self.timeout_time += now - self._timeout_since
        return values

    def poll(self, now):
        """True while the frame is timed out (no frame used for the timeout, or none yet)."""
        if self.last_used is None:
            return True            # never received: not counted as a timeout (start-up)
        if not self.timed_out and now - self.last_used > self.timeout_s:
            self.timed_out, self._timeout_since = True, self.last_used + self.timeout_s
            self.counts["timeouts"] += 1
            self.last_counter = None   # resynchronise on the next frame with a right CRC
        return self.timed_out

    def report(self, now):
        out = dict(self.counts)
        out["time_timed_out_s"] = self.timeout_time + (now - self._timeout_since if self.timed_out else 0.0)
        return out
