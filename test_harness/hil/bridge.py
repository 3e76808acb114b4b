"""The HIL bridge: the plant FMU paced to the wall clock in frames of FRAME, its request frames
(end-to-end checked, timeout reactions) and the plant frames it sends (see the package's docstring)."""
import sys
import time

import can
import numpy as np

from vehicle4wd_build import can_mapping as mapping

from . import codec
from .fmu import HilError, PlantFmu
from .timing import FRAME, restore_timer_slack, tight_timer_slack

LEAD = 0.05                     # s between opening the buses and t = 0 (threads start)
RECORDED = ("position", "vehicle_speed", "vehicle_speed_kmh", "acceleration", "engine_speed", "brake_torque",
            "brake_locked", "throttle_effective")


# -- the plant's side of the request frames ----------------------------------------------------
class RequestInputs:
    """The request frames as the plant interface sees them: end-to-end checks, the last values
    used, the timeout reaction, and the bus timestamps of the frames not applied yet (latency)."""

    def __init__(self, start_values):
        self.receivers = {f.frame_id: codec.Receiver(f) for f in mapping.ECU_FRAMES}
        self.last = dict(start_values)          # last value used of each request signal
        self.fresh = {}                         # frame id -> bus timestamp of the newest used frame
        self.superseded = 0                     # used frames replaced by a newer one before a step
        self.unknown_frames = 0

    def receive(self, msg, now):
        rx = self.receivers.get(msg.arbitration_id)
        if rx is None or msg.is_extended_id or msg.is_remote_frame:
            self.unknown_frames += 1
            return False
        if rx.accept(msg.data, now) is None:
            return False
        self.superseded += msg.arbitration_id in self.fresh
        self.fresh[msg.arbitration_id] = msg.timestamp
        return True

    def values(self, now):
        """({signal: value to apply}, {frame name: timed out}) at wall time `now`."""
        out, timed_out = {}, {}
        for rx in self.receivers.values():
            lost = rx.poll(now)
            timed_out[rx.frame.name] = lost
            for s in rx.frame.signals:
                if not lost:
                    out[s.name] = self.last[s.name] = rx.values[s.name]
                elif s.on_timeout == mapping.KEEP:
                    out[s.name] = self.last[s.name]
                else:
                    kind, x = s.on_timeout
                    out[s.name] = x if kind == "value" else max(self.last[s.name], x)
        return out, timed_out

    def take_fresh(self):
        stamps, self.fresh = list(self.fresh.values()), {}
        return stamps

    def report(self, now):
        return {"frames": {rx.frame.name: rx.report(now) for rx in self.receivers.values()},
                "superseded": self.superseded, "unknown_frames": self.unknown_frames}


def open_bus(interface, channel):
    try:
        return can.Bus(interface=interface, channel=channel, receive_own_messages=False)
    except Exception as e:     # no such interface, interface down, python-can backend missing
        raise HilError(f"cannot open CAN interface {interface!r} channel {channel!r}: {e}") from e


class Bridge:
    """One HIL run: the plant FMU, its bus connection, optionally the emulated ECU."""

    def __init__(self, fmu, interface, channel, vehicle_values=None, solver="fixed"):
        self.interface, self.channel = interface, channel
        self.plant = PlantFmu(fmu)
        p = self.plant
        missing = [s.name for f in mapping.PLANT_FRAMES for s in f.signals if not p.has(s.name)]
        if missing:
            p.close()
            raise HilError(f"the plant FMU has no {', '.join(missing)} (the sensors of the CAN mapping)")
        # the request signals the plant takes as inputs (done is the ECU's report, recorded only)
        self.inputs = [s.name for f in mapping.ECU_FRAMES for s in f.signals
                       if p.has(s.name) and p.vars[s.name].causality == "input"]
        self.vehicle_values = dict(vehicle_values or {})
        self.solver = "adaptive"
        if solver == "fixed" and p.has("solver") and p.has("fixed_step"):
            self.vehicle_values.update(solver=1, fixed_step=FRAME)
            self.solver = f"fixed step {FRAME * 1e3:g} ms (RK4)"
        elif solver == "fixed":
            self.solver = "adaptive (this FMU has no fixed-step mode)"
        try:
            self.bus = open_bus(interface, channel)
        except HilError:
            p.close()
            raise

    def bus_factory(self):
        return open_bus(self.interface, self.channel)

    def _initialize(self, requests):
        """The plant in its start state: the manoeuvre's vehicle values, and the request inputs as
        the interface applies them before any request frame has arrived (its start-up reaction),
        so that the plant starts in that safe state (a lagging brake starts applied)."""
        s = self.plant.slave
        try:
            s.setupExperiment(startTime=0.0)
            s.enterInitializationMode()
            initial = {k: v for k, v in requests.values(time.perf_counter())[0].items() if self.plant.has(k)}
            for name, value in {**initial, **self.vehicle_values}.items():
                if not self.plant.has(name):
                    raise HilError(f"the plant has no parameter or input {name!r}")
                self.plant.set(name, value)
            s.exitInitializationMode()
        except HilError:
            raise
        except Exception as e:
            raise self.plant.fail("initialization", e) from e

    def run(self, duration, ecu=None, after_done=None):
        """Run for `duration` s (or until `after_done` s after the ECU reported done); returns
        the record (dict of arrays and reports)."""
        p = self.plant
        start_values = {s.name: (p.start(s.name) if p.has(s.name) else False)
                        for f in mapping.ECU_FRAMES for s in f.signals}
        requests = RequestInputs(start_values)
        self._initialize(requests)
        senders = [(f, codec.Sender(f), mapping.period_frames(f, int(round(FRAME * 1000))))
                   for f in mapping.PLANT_FRAMES]
        sent_names = [s.name for f in mapping.PLANT_FRAMES for s in f.signals]
        recorded = [n for n in RECORDED if p.has(n)] + [n for n in sent_names if n not in RECORDED]
        read = p.reader(recorded)
        pos = {n: j for j, n in enumerate(recorded)}
        frame_values = [(f, sender, every, [(s.name, pos[s.name]) for s in f.signals]) for f, sender, every in senders]
        write_inputs = p.writer(self.inputs)
        n = int(round(duration / FRAME))
        applied_names = [s.name for f in mapping.ECU_FRAMES for s in f.signals]
        rows = np.zeros((n, len(recorded)))
        applied = np.zeros((n, len(applied_names)))
        timed_out = np.zeros((n, len(mapping.ECU_FRAMES)), dtype=bool)
        lateness, compute, overrun, stepping = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
        latencies, log, error = [], [], None
        send_errors = {f.name: 0 for f in mapping.PLANT_FRAMES}
        clock, wall = time.perf_counter, time.time
        bus = self.bus

        def send_due(k, row):
            for f, sender, every, fields in frame_values:
                if (k + 1) % every == 0:
                    data = sender.encode({name: row[j] for name, j in fields}, saturating=True)
                    msg = can.Message(timestamp=wall(), arbitration_id=f.frame_id, data=data, is_extended_id=False,
                                      is_rx=False, channel=self.channel)
                    try:
                        bus.send(msg, timeout=0)
                    except can.CanError:    # e.g. ENOBUFS: nobody acknowledges on a real bus
                        send_errors[f.name] += 1
                        continue
                    log.append(msg)

        switch = sys.getswitchinterval()
        sys.setswitchinterval(2e-4)       # the ECU thread hands the interpreter back within 0.2 ms
        slack = tight_timer_slack()
        t0 = clock() + LEAD
        if ecu is not None:
            ecu.start_time = t0
            ecu.start()
        done_at, k_end = None, n
        try:
            while clock() < t0:
                time.sleep(max(0.0, t0 - clock()))
            send_due(-1, read())                   # every frame once at t = 0
            for k in range(n):
                deadline = t0 + k * FRAME
                delay = deadline - clock()
                if delay > 0:
                    time.sleep(delay)
                begin = clock()
                lateness[k] = begin - deadline
                while True:
                    msg = bus.recv(timeout=0)
                    if msg is None:
                        break
                    log.append(msg)
                    requests.receive(msg, begin)
                values, lost = requests.values(begin)
                stamp = wall()
                latencies.extend(stamp - ts for ts in requests.take_fresh())
                try:
                    write_inputs(values)
                    step_begin = clock()
                    p.slave.doStep(currentCommunicationPoint=k * FRAME, communicationStepSize=FRAME)
                    stepping[k] = clock() - step_begin
                    row = read()
                except Exception as e:
                    error = str(p.fail(f"step from t = {k * FRAME:g} s", e))
                    k_end = k
                    break
                rows[k] = row
                applied[k] = [values[nm] for nm in applied_names]
                timed_out[k] = [lost[f.name] for f in mapping.ECU_FRAMES]
                send_due(k, row)
                end = clock()
                compute[k] = end - begin
                overrun[k] = end - (deadline + FRAME)
                if after_done is not None and values.get("done"):
                    done_at = k if done_at is None else done_at
                    if (k - done_at) * FRAME >= after_done:
                        k_end = k + 1
                        break
        finally:
            sys.setswitchinterval(switch)
            restore_timer_slack(slack)
            if ecu is not None:
                ecu.quit()
                ecu.join(timeout=2.0)
        now = clock()
        k_end = min(k_end, n)
        cols = {"time": np.arange(1, k_end + 1) * FRAME}
        cols.update({name: rows[:k_end, j] for j, name in enumerate(recorded)})
        cols.update({name: applied[:k_end, j] for j, name in enumerate(applied_names)})
        cols.update({f"{f.name}_timed_out": timed_out[:k_end, j].astype(float)
                     for j, f in enumerate(mapping.ECU_FRAMES)})
        cols["frame_lateness"], cols["frame_compute"] = lateness[:k_end], compute[:k_end]
        cols["frame_step"] = stepping[:k_end]
        return {"columns": cols, "error": error, "lateness": lateness[:k_end], "compute": compute[:k_end],
                "stepping": stepping[:k_end],
                "overrun": overrun[:k_end], "latencies": np.asarray(latencies), "log": log,
                "requests": requests.report(now),
                "sent": {f.name: {"sent": s.sent - send_errors[f.name], "send_errors": send_errors[f.name],
                                  "saturated": s.saturated} for f, s, _ in senders},
                "ecu": ecu.report() if ecu is not None else None}

    def close(self):
        try:
            self.bus.shutdown()
        finally:
            self.plant.close()
