"""A test node on a CAN bus that forges request frames (test_hil.py on python-can's virtual bus,
test_rig.py on the rig runner's UDP loopback): right after a fresh genuine ECU_PedalRequest of the
ECU's steady cadence (so the plant has just used it and no timeout is pending) it sends, once per
`every` wheel frames, one forged request asking for full throttle, of the kinds in turn: a replay
of the frame before it, a counter jump of 7, a wrong CRC, a short frame, an out-of-range throttle
(right CRC and the next counter: profile 1 takes it, so the genuine frame after it is a repeated
counter), and a V4_WheelSpeed with a wrong CRC (for the ECU). One forged frame at a time: the
E2E state machine (a window of 5 checks, at most 2 errors while valid) stays valid. It counts
what it sent."""
import threading
import time

import can

from test_harness.hil import codec
from vehicle4wd_build import can_mapping as mapping

PEDAL, WHEEL = mapping.BY_NAME["ECU_PedalRequest"], mapping.BY_NAME["V4_WheelSpeed"]
KINDS = ("replay", "jump", "crc", "length", "range", "plant_crc")


class Injector(threading.Thread):
    def __init__(self, bus, every=100, rounds=12, send_to=None):
        super().__init__(daemon=True)
        self.bus = bus
        self.send_to = send_to or bus          # where the forged frames go (the plant's side)
        self.every, self.rounds = every, rounds
        self.sent = dict.fromkeys(KINDS, 0)
        self.quit = threading.Event()

    def _send(self, frame_id, data, kind):
        self.send_to.send(can.Message(arbitration_id=frame_id, is_extended_id=False, data=data))
        self.sent[kind] += 1

    def run(self):
        wheel_frames, armed, done = 0, False, 0
        previous = None                     # (timestamp, counter) of the genuine pedal frame before
        pending = None                      # a message read ahead (the burst check below), handled next
        while not self.quit.is_set() and done < self.rounds:
            msg, pending = (pending, None) if pending is not None else (self.bus.recv(timeout=0.01), None)
            if msg is None:
                continue
            if msg.arbitration_id == WHEEL.frame_id:
                wheel_frames += 1
                armed = armed or wheel_frames % self.every == 0
            elif msg.arbitration_id == PEDAL.frame_id and len(msg.data) == 8:
                counter = codec.unpack(PEDAL, msg.data)[0]
                steady = (previous is not None and counter == (previous[1] + 1) % 15
                          and msg.timestamp - previous[0] > 0.008)
                previous = (msg.timestamp, counter)
                # forge right after a genuine frame of the ECU's steady 10 ms cadence (not in a
                # catch-up burst after a stall of its thread): the plant's reference counter is
                # then this frame's, and a frame with the counter before it or 7 ahead of it is
                # rejected (the plant's own frames may be queued behind it: the bus carries more of
                # them than the ECU's)
                if armed and steady and time.time() - msg.timestamp < 0.003:
                    pending = self.bus.recv(timeout=0)          # another pedal frame queued: a burst
                    if pending is None or pending.arbitration_id != PEDAL.frame_id:
                        self._forge(KINDS[done % len(KINDS)], counter)
                        armed, done = False, done + 1

    def _forge(self, kind, counter):
        full = {"throttle": 1.0, "brake": 0.0}
        if kind == "replay":
            self._send(PEDAL.frame_id, codec.encode(PEDAL, full, (counter - 1) % 15), kind)
        elif kind == "jump":
            self._send(PEDAL.frame_id, codec.encode(PEDAL, full, (counter + 7) % 15), kind)
        elif kind == "crc":
            bad = bytearray(codec.encode(PEDAL, full, (counter + 1) % 15))
            bad[0] ^= 0x5A
            self._send(PEDAL.frame_id, bytes(bad), kind)
        elif kind == "length":
            self._send(PEDAL.frame_id, codec.encode(PEDAL, full, (counter + 1) % 15)[:6], kind)
        elif kind == "range":
            raw = bytearray(((counter + 1) % 15 << 8 | 1023 << 12).to_bytes(8, "little"))   # throttle 1.023
            raw[0] = codec.frame_crc(PEDAL, raw)
            self._send(PEDAL.frame_id, bytes(raw), kind)
        else:
            wheel = bytearray(codec.encode(WHEEL, {"wheel_pulse_count": 10 ** 6, "wheel_speed_measured": 100.0}, 0))
            wheel[0] ^= 0x01
            self._send(WHEEL.frame_id, bytes(wheel), kind)

    def stop(self):
        self.quit.set()
        self.join(timeout=2.0)
        self.bus.shutdown()
        if self.send_to is not self.bus:
            self.send_to.shutdown()
