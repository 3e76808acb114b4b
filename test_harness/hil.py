"""HIL bridge: the native plant FMU paced to the wall clock, talking CAN through python-can.

    python -m test_harness hil MANOEUVRE --interface virtual|socketcan --channel NAME
        [--ecu reference] [--duration S] [--out DIR]

The plant (dist/Vehicle4WD_native.fmu, fmpy's FMU2Slave) runs in frames of FRAME = 1 ms on an
absolute schedule: frame k starts at start + k * 1 ms (a late frame is caught up, the schedule
never drifts). In its fixed-step mode (solver = 1, fixed_step = 1 ms, docs/model.md, Fixed-step mode) when the
FMU has one, else in its adaptive mode (noted in the report). Each frame:
 1. every frame received since the last one is end-to-end checked (codec.Receiver: AUTOSAR E2E
    profile 1 and its state machine, vehicle4wd_build/e2e_profile.py): the newest used value of
    each request signal is applied; a request frame timed out (its state machine not VALID: 5
    cycle times without a frame, too many errors) or not received yet gives its signals' timeout
    reaction (vehicle4wd_build/can_mapping.py: throttle 0, brake at least 0.5, gear and EPB
    request kept);
 2. fmi2DoStep over [k, k + 1] ms with those inputs;
 3. the plant frames due at (k + 1) ms (their cycle times) are sent with the outputs, values
    outside a signal's range limited to it (counted).
With --ecu reference the reference parking controller runs as an emulated ECU in its own thread
on its own bus connection (hil_ecu.py), seeing the plant's frames only.

Written to --out: NAME_hil.csv (the plant's true trajectory and the inputs it applied, each
frame), NAME_hil_ecu.csv (the ECU's estimates and requests), the bus log NAME_hil_bus.log
(candump -l format; --bus-log asc: Vector ASC), the figures, and NAME_hil_timing.txt /
NAME_hil_summary.json: frame start lateness and period jitter, compute time per frame, late
frames (work ended after the next frame's start), ECU-to-plant latency (a request's bus
timestamp to the start of the step that applies it), the receivers' counters and, with the
reference ECU, the manoeuvre's metrics (test_harness.sil.metrics).
"""
from ctypes import byref
import json
import math
import shutil
import sys
import time
from pathlib import Path

import can
import numpy as np

from . import sil
from vehicle4wd_build import can_mapping as mapping, controller

from .can import codec

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_FMU = ROOT / "dist" / "Vehicle4WD_native.fmu"
FRAME = 0.001                   # s, the plant's frame
LEAD = 0.05                     # s between opening the buses and t = 0 (threads start)
RECORDED = ("position", "vehicle_speed", "vehicle_speed_kmh", "acceleration", "engine_speed", "brake_torque",
            "brake_locked", "throttle_effective")


class HilError(RuntimeError):
    """The bridge could not run (FMU missing a variable, bus not available, FMU refused a step)."""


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


# -- the plant FMU ------------------------------------------------------------------------------
class PlantFmu:
    """The plant FMU on fmpy's FMU2Slave: typed access by name, messages kept for errors."""

    def __init__(self, path):
        import fmpy
        from fmpy import calloc, free
        from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
        from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE
        from fmpy.model_description import read_model_description

        self.messages = []

        def logger(_env, _instance, _status, _category, message):
            self.messages.append(message.decode(errors="replace"))

        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:                              # fmpy's C proxy formats printf-style messages
            from fmpy.logging import addLoggerProxy
            addLoggerProxy(byref(self._callbacks))
        except Exception:
            pass
        self.dir = fmpy.extract(str(path))
        self.md = read_model_description(self.dir)
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.slave = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir,
                               modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName="plant")
        self.slave.instantiate(callbacks=self._callbacks, loggingOn=True)

    def has(self, name):
        return name in self.vars

    def set(self, name, value):
        v = self.vars[name]
        if v.type == "Real":
            self.slave.setReal([v.valueReference], [float(value)])
        elif v.type == "Integer":
            self.slave.setInteger([v.valueReference], [int(value)])
        else:
            self.slave.setBoolean([v.valueReference], [bool(value)])

    def start(self, name):
        v = self.vars[name]
        return {"Real": float, "Integer": int, "Boolean": lambda s: str(s).lower() in ("true", "1")}[v.type](v.start)

    _CTYPES = {"Real": "fmi2Real", "Integer": "fmi2Integer", "Boolean": "fmi2Boolean"}

    def _arrays(self, names):
        """[(type, FMI function suffix, value references array, values array, positions)] of
        `names`, grouped by type: preallocated once, for the per-frame calls."""
        from fmpy import fmi2
        groups = {}
        for j, n in enumerate(names):
            v = self.vars[n]
            groups.setdefault(v.type, ([], []))
            groups[v.type][0].append(v.valueReference)
            groups[v.type][1].append(j)
        out = []
        for type_, (vrs, positions) in groups.items():
            ctype = getattr(fmi2, self._CTYPES[type_])
            out.append((type_, (fmi2.fmi2ValueReference * len(vrs))(*vrs), (ctype * len(vrs))(), positions))
        return out

    def reader(self, names):
        """read() -> [values of `names`]: one FMI call per type, into preallocated arrays."""
        s, n = self.slave, len(names)
        calls = [(getattr(s, f"fmi2Get{t}"), vrs, values, positions, t == "Boolean")
                 for t, vrs, values, positions in self._arrays(names)]

        def read():
            row = [0] * n
            for get, vrs, values, positions, boolean in calls:
                get(s.component, vrs, len(vrs), values)
                for j, value in zip(positions, values):
                    row[j] = bool(value) if boolean else value
            return row
        return read

    def writer(self, names):
        """write(values) sets `names` from the dict `values`: one FMI call per type."""
        s = self.slave
        casts = {"Real": float, "Integer": int, "Boolean": int}
        calls = [(getattr(s, f"fmi2Set{t}"), vrs, values, [names[j] for j in positions], casts[t])
                 for t, vrs, values, positions in self._arrays(names)]

        def write(new):
            for set_, vrs, values, keys, cast in calls:
                for i, key in enumerate(keys):
                    values[i] = cast(new[key])
                set_(s.component, vrs, len(vrs), values)
        return write

    def fail(self, what, e):
        return HilError(f"{what}: {e}; " + "; ".join(self.messages[-5:]))

    def close(self):
        try:
            self.slave.terminate()
        except Exception:
            pass
        try:
            self.slave.freeInstance()
        except Exception:
            pass
        shutil.rmtree(self.dir, ignore_errors=True)


def ensure_native_fmu(path=DEFAULT_FMU):
    """The native FMU; the default one is (re)built when missing or older than its sources."""
    from . import simulation

    path = Path(path)
    if path == DEFAULT_FMU:
        sources = [*simulation.SOURCES, *(ROOT / "fmu_src").rglob("*.c")]
        if not path.exists() or path.stat().st_mtime < max(p.stat().st_mtime for p in sources):
            from vehicle4wd_build import fmus as build_fmu
            build_fmu.build_native(path)
            print(f"built {path}")
    if not path.exists():
        raise FileNotFoundError(f"FMU {path} not found")
    return path


# -- the bridge ---------------------------------------------------------------------------------
def tight_timer_slack():
    """Linux: wake the calling thread from sleep within 1 us of its deadline instead of the
    default timer slack of 50 us (prctl PR_SET_TIMERSLACK; threads under SCHED_FIFO have none
    anyway). Returns the previous slack in ns, None where not available."""
    import ctypes
    import platform
    if platform.system() != "Linux":
        return None
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        previous = libc.prctl(30, 0, 0, 0, 0)          # PR_GET_TIMERSLACK
        return previous if libc.prctl(29, 1000, 0, 0, 0) == 0 else None   # PR_SET_TIMERSLACK
    except (OSError, AttributeError):
        return None


def restore_timer_slack(previous):
    if previous:
        import ctypes
        ctypes.CDLL(None).prctl(29, previous, 0, 0, 0)


def open_bus(interface, channel):
    try:
        return can.Bus(interface=interface, channel=channel, receive_own_messages=False)
    except Exception as e:     # no such interface, interface down, python-can backend missing
        raise HilError(f"cannot open CAN interface {interface!r} channel {channel!r}: {e}") from e


def _stats(seconds, scale=1e6):
    s = np.asarray(seconds, dtype=float)
    if s.size == 0:
        return {"median": math.nan, "p99": math.nan, "max": math.nan, "n": 0}
    return {"median": float(np.median(s) * scale), "p99": float(np.percentile(s, 99) * scale),
            "max": float(np.max(s) * scale), "n": int(s.size)}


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


# -- reports ------------------------------------------------------------------------------------
def timing_report(record):
    lat, comp, over = record["lateness"], record["compute"], record["overrun"]
    starts = np.arange(len(lat)) * FRAME + lat
    periods = np.diff(starts)
    late = int(np.sum(over > 0))
    return {"frames": int(len(lat)), "frame_s": FRAME,
            "start_lateness_us": _stats(lat),
            "period_us": {"mean": float(np.mean(periods) * 1e6) if len(periods) else math.nan,
                          "std": float(np.std(periods) * 1e6) if len(periods) else math.nan,
                          "min": float(np.min(periods) * 1e6) if len(periods) else math.nan,
                          "max": float(np.max(periods) * 1e6) if len(periods) else math.nan},
            "compute_us": _stats(comp),
            "plant_step_us": _stats(record["stepping"]),
            "late_frames": late,
            "ecu_to_plant_latency_ms": _stats(record["latencies"], 1e3)}


def _spread(st, digits=1):
    return f"median {st['median']:.{digits}f}  p99 {st['p99']:.{digits}f}  max {st['max']:.{digits}f}"


def _counts(c):
    return (f"received {c['received']}, used {c['used']}, CRC errors {c['crc_errors']}, counter errors "
            f"{c['counter_errors']}, range errors {c['range_errors']}, length errors {c['length_errors']}, "
            f"timeouts {c['timeouts']} ({c['time_timed_out_s']:.3f} s timed out)")


def timing_text(name, bridge, timing, record):
    t, p = timing, timing["period_us"]
    latency = t["ecu_to_plant_latency_ms"]
    lines = [f"{name}: HIL bridge on {bridge.interface}:{bridge.channel}, frame {FRAME * 1e3:g} ms, "
             f"plant {bridge.solver}",
             f"frames run                 {t['frames']}",
             f"start lateness [us]        {_spread(t['start_lateness_us'])}",
             f"period [us]                mean {p['mean']:.2f}  std {p['std']:.1f}  min {p['min']:.1f}  "
             f"max {p['max']:.1f}",
             f"compute per frame [us]     {_spread(t['compute_us'])}",
             f"  of which fmi2DoStep    {_spread(t['plant_step_us'])}",
             f"late frames (work ended after the next frame's start): {t['late_frames']} / {t['frames']}",
             f"ECU->plant latency [ms]    {_spread(latency, 3)}  ({latency['n']} request frames applied)",
             "request frames (plant side):"]
    requests = record["requests"]
    lines += [f"  {fname:<18} {_counts(c)}" for fname, c in requests["frames"].items()]
    lines.append(f"  superseded before use {requests['superseded']}, unknown frames {requests['unknown_frames']}")
    lines.append("plant frames sent: " + ", ".join(
        f"{k} {v['sent']} ({v['saturated']} values limited, {v['send_errors']} send errors)"
        for k, v in record["sent"].items()))
    ecu = record["ecu"]
    if ecu is not None:
        lines.append(f"ECU: {ecu['cycles']} cycles of {ecu['period_s'] * 1e3:g} ms, start lateness [us] "
                     f"{_spread(ecu['lateness_us'])}"
                     + (f", stopped at {ecu['stopped_at_s']:.3f} s" if ecu["stopped_at_s"] is not None else "")
                     + (f", ERROR {ecu['error']}" if ecu["error"] else ""))
        lines += [f"  {fname:<18} {_counts(c)}" for fname, c in ecu["plant_frames"].items()]
    if record["error"]:
        lines.append(f"STOPPED: {record['error']}")
    return "\n".join(lines)


def write_bus_log(messages, path):
    """The frames the plant sent and received, in time order, in a format CAN tools read
    (python-can's writer for the suffix: .log candump -l, .asc Vector ASC, .blf, .trc, .csv)."""
    path = Path(path)
    writer = can.Logger(str(path))
    try:
        for msg in sorted(messages, key=lambda m: m.timestamp):
            writer.on_message_received(msg)
    finally:
        writer.stop()
    return path


def _controller_values(manoeuvre):
    DEFAULTS = controller.module("variables").DEFAULTS
    return {**{k: v for k, v in DEFAULTS.items() if k not in ("vehicle_speed", "position")},
            **manoeuvre.values.get(sil.CONTROLLER, {})}


def _legs(values):
    legs = []
    for i in range(1, 5):
        d = float(values[f"leg_{i}_distance"])
        if d == 0.0:
            break
        legs.append(d)
    return legs


def ecu_calibration(vehicle):
    """The emulated ECU's calibration of the car: the plant's values of the manoeuvre (else the
    plant's defaults) of wheel radius, pulses per revolution, the wheel-speed sensor's minimum
    speed, and the tires' slip stiffness per load B C D of their Magic Formula."""
    from vehicle4wd.parameters import DEFAULTS
    from vehicle4wd.tire import magic_formula_B

    def value(name):
        return float(vehicle.get(name, DEFAULTS[name]))

    shape = value("mf_shape_C")
    b = magic_formula_B(shape, value("mf_curvature_E"), value("peak_slip"))
    return {"radius": value("wheel_radius"), "pulses_per_revolution": int(value("wheel_pulses_per_revolution")),
            "sensor_min_speed": value("wheel_speed_sensor_min_speed"),
            "slip_stiffness": b * shape * value("peak_force") / value("rated_load")}


def run_ecu(name, interface="socketcan", channel="vcan0", duration=None, after_done=1.0):
    """`python -m test_harness hil-ecu NAME`: the emulated reference ECU alone, in this process,
    for a bridge (or a rig) started with --ecu none elsewhere on the bus. It waits for the
    plant's frames and ends `after_done` s after its law reports done (or after `duration`)."""
    from . import hil_ecu

    manoeuvre = sil.load_manoeuvre(name)
    vehicle = dict(manoeuvre.values.get(sil.PLANT, {}))
    ecu = hil_ecu.ReferenceEcu(lambda: open_bus(interface, channel), _controller_values(manoeuvre),
                               ecu_calibration(vehicle), manoeuvre.step_size, offset=0.0)
    duration = manoeuvre.stop_time if duration is None else float(duration)
    ecu.start_time = time.perf_counter()
    ecu.start()
    done_at = None
    try:
        while ecu.is_alive() and time.perf_counter() - ecu.start_time < duration:
            time.sleep(0.05)
            if ecu.law.done and done_at is None:
                done_at = time.perf_counter()
            if done_at is not None and after_done is not None and time.perf_counter() - done_at >= after_done:
                break
    finally:
        ecu.quit()
        ecu.join(timeout=2.0)
        ecu.close()
    report = ecu.report()
    print(json.dumps(report, indent=1, default=float))
    return report


def run(name, interface="virtual", channel="vehicle4wd", ecu=None, duration=None, out="out", fmu=None,
        after_done=1.0, ecu_stop_at=None, bus_log="log", solver="fixed", quiet=False):
    """`python -m test_harness hil NAME`: one HIL run; returns its summary (dict)."""
    from . import hil_ecu, sil_figures

    manoeuvre = sil.load_manoeuvre(name)
    vehicle = dict(manoeuvre.values.get(sil.PLANT, {}))
    controller = _controller_values(manoeuvre)
    duration = manoeuvre.stop_time if duration is None else float(duration)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    bridge = Bridge(ensure_native_fmu(fmu or DEFAULT_FMU), interface, channel, vehicle, solver)
    emulated = None
    try:
        if ecu == "reference":
            emulated = hil_ecu.ReferenceEcu(bridge.bus_factory, controller, ecu_calibration(vehicle),
                                            manoeuvre.step_size, stop_at=ecu_stop_at)
        elif ecu is not None:
            raise HilError(f"unknown ECU {ecu!r} (reference, or none for a real ECU on the bus)")
        record = bridge.run(duration, emulated, after_done if emulated is not None else None)
    finally:
        if emulated is not None:
            emulated.close()
        bridge.close()
    stem = f"{manoeuvre.name}_hil"
    result = sil.Result("hil", record["columns"], FRAME, real_time=True)
    timing = timing_report(record)
    text = timing_text(manoeuvre.name, bridge, timing, record)
    summary = {"manoeuvre": manoeuvre.name, "interface": interface, "channel": channel, "solver": bridge.solver,
               "timing": timing, "requests": record["requests"], "sent": record["sent"], "ecu": record["ecu"],
               "error": record["error"]}
    written = [sil.write_csv(result, out / f"{stem}.csv"),
               write_bus_log(record["log"], out / f"{stem}_bus.{bus_log}")]
    if emulated is not None:
        trace = np.array(emulated.trace, dtype=float).reshape(-1, len(hil_ecu.TRACE))
        ecu_path = out / f"{stem}_ecu.csv"
        np.savetxt(ecu_path, trace, delimiter=",", header=",".join(hil_ecu.TRACE), comments="", fmt="%.10g")
        written.append(ecu_path)
        legs = _legs(controller)
        if len(result["time"]):
            m = sil.metrics(result, legs, float(controller["cruise_speed"]))
            summary["metrics"] = m
            text = sil.summary_text(manoeuvre.name, f"HIL {interface}", m, result) + "\n\n" + text
            written += sil_figures.write(result, m, manoeuvre.name, out)      # NAME_hil_motion.png, ...actuation.png
        written.append(write_timing_figure(record, trace, stem, out))
    summary["success"] = bool(record["error"] is None and summary.get("metrics", {}).get("success", ecu is None))
    (out / f"{stem}_timing.txt").write_text(text + "\n")
    (out / f"{stem}_summary.json").write_text(json.dumps(summary, indent=1, default=float))
    written += [out / f"{stem}_timing.txt", out / f"{stem}_summary.json"]
    if not quiet:
        print(text)
        for path in written:
            print(f"wrote {path}")
    summary["record"], summary["result"] = record, result
    summary["ecu_trace"] = emulated.trace if emulated is not None else None
    return summary


def write_timing_figure(record, trace, stem, out):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .hil_ecu import TRACE

    fig, axes = plt.subplots(2, 2, figsize=(11, 7))
    fig.suptitle(f"{stem}: real-time bridge timing")
    ax = axes[0][0]
    top = 3000.0                          # us: the last bin holds everything above
    bins = np.linspace(0.0, top, 61)
    for label, seconds in (("start lateness", record["lateness"]), ("compute", record["compute"])):
        us = np.asarray(seconds) * 1e6
        ax.hist(np.clip(us, 0.0, top), bins=bins, histtype="step", lw=1.4,
                label=f"{label}: median {np.median(us):.0f} us, {int(np.sum(us >= top))} >= {top / 1e3:g} ms")
    ax.axvline(FRAME * 1e6, color="r", ls="--", lw=1, label="frame (1 ms)")
    ax.set_yscale("log")
    ax.set_xlabel("per frame [us] (last bin: all above)")
    ax.legend(fontsize=8)
    ax.set_title("plant frame: start lateness and compute time")
    ax = axes[0][1]
    if len(record["latencies"]):
        ax.hist(record["latencies"] * 1e3, bins=60, histtype="step", lw=1.4)
    ax.set_xlabel("request bus timestamp -> applied [ms]")
    ax.set_yscale("log")
    ax.set_title("ECU-to-plant latency")
    cols = record["columns"]
    ax = axes[1][0]
    ax.plot(cols["time"], cols["position"], lw=1.4, label="true position (plant)")
    ok = np.isfinite(trace[:, TRACE.index("position_estimate")]) if len(trace) else []
    if np.any(ok):
        # the ECU's estimate against the plant's position at the same wall-clock time
        ecu_wall = (trace[:, TRACE.index("time")] + trace[:, TRACE.index("lateness")])[ok]
        plant_wall = np.maximum.accumulate(cols["time"] - FRAME + cols["frame_lateness"] + cols["frame_compute"])
        error = trace[ok, TRACE.index("position_estimate")] - np.interp(ecu_wall, plant_wall, cols["position"])
        twin = ax.twinx()
        twin.plot(trace[ok, TRACE.index("time")], error * 100.0, color="C1", lw=0.9,
                  label=f"ECU estimate - true (max {np.max(np.abs(error)) * 100:.1f} cm)")
        twin.set_ylabel("estimate - true [cm]")
        twin.legend(loc="lower left", fontsize=8)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("position [m]")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title("position: plant, and the ECU's odometry error")
    ax = axes[1][1]
    for f in mapping.ECU_FRAMES:
        ax.step(cols["time"], cols[f"{f.name}_timed_out"], where="post", lw=1.2, label=f"{f.name} timed out")
    ax.set_xlabel("time [s]")
    ax.set_ylim(-0.1, 1.1)
    ax.legend(fontsize=8)
    ax.set_title("request timeouts (plant side)")
    for a in axes.flat:
        a.grid(True, alpha=0.4)
    path = Path(out) / f"{stem}_timing.png"
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
