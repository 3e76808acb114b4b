"""HIL: the native plant FMU paced to the wall clock, talking CAN through python-can.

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
    reaction (vehicle4wd_build/can_mapping.py: throttle 0, brake at least 0.5, gear, EPB and
    steering requests kept);
 2. fmi2DoStep over [k, k + 1] ms with those inputs;
 3. the plant frames due at (k + 1) ms (their cycle times) are sent with the outputs, values
    outside a signal's range limited to it (counted).
With --ecu reference the reference parking controller runs as an emulated ECU in its own thread
on its own bus connection (ecu.py), seeing the plant's frames only.

Written to --out: NAME_hil.csv (the plant's true trajectory and the inputs it applied, each
frame), NAME_hil_ecu.csv (the ECU's estimates and requests), the bus log NAME_hil_bus.log
(candump -l format; --bus-log asc: Vector ASC), the figures, and NAME_hil_timing.txt /
NAME_hil_summary.json: frame start lateness and period jitter, compute time per frame, late
frames (work ended after the next frame's start), ECU-to-plant latency (a request's bus
timestamp to the start of the step that applies it), the receivers' counters and, with the
reference ECU, the manoeuvre's metrics (test_harness.sil.metrics).

The package by concern: fmu.py (the plant FMU and its build check), bridge.py (the frames and the
bus), timing.py (timer slack, the timing report), report.py (bus log, timing figure), ecu.py (the
emulated reference ECU), codec.py (the CAN encoder/decoder with its end-to-end protection; the
mapping, the DBC and the documentation's table come from vehicle4wd_build/can_mapping.py, so that
the build writes dist/Vehicle4WD.dbc without importing the harness).
"""
import json
import time
from pathlib import Path

import numpy as np

from .. import sil
from . import ecu as hil_ecu
from .bridge import Bridge, open_bus
from .ecu import _controller_values, _legs, ecu_calibration
from .fmu import DEFAULT_FMU, HilError, ensure_native_fmu  # noqa: F401
from .report import write_bus_log, write_timing_figure
from .timing import FRAME, timing_report, timing_text


def run_ecu(name, interface="socketcan", channel="vcan0", duration=None, after_done=1.0):
    """`python -m test_harness hil-ecu NAME`: the emulated reference ECU alone, in this process,
    for a bridge (or a rig) started with --ecu none elsewhere on the bus. It waits for the
    plant's frames and ends `after_done` s after its law reports done (or after `duration`)."""
    manoeuvre = sil.load_manoeuvre(name)
    vehicle = dict(manoeuvre.values.get(sil.PLANT, {}))
    ecu = hil_ecu.ReferenceEcu(lambda: open_bus(interface, channel), _controller_values(manoeuvre),
                               ecu_calibration(vehicle), manoeuvre.step_size, offset=0.0)
    duration = manoeuvre.stop_time if duration is None else float(duration)
    if not duration > 0.0 or duration == float("inf"):
        raise HilError(f"duration {duration!r} s must be finite and > 0")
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
    from ..sil import figures as sil_figures

    manoeuvre = sil.load_manoeuvre(name)
    vehicle = dict(manoeuvre.values.get(sil.PLANT, {}))
    controller = _controller_values(manoeuvre)
    duration = manoeuvre.stop_time if duration is None else float(duration)
    if not duration > 0.0 or duration == float("inf"):
        raise HilError(f"duration {duration!r} s must be finite and > 0")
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
            col = hil_ecu.TRACE.index
            references = {"time": trace[:, col("time")], "speed_reference": trace[:, col("speed_reference")],
                          "position_target": trace[:, col("position_target")]}
            written += sil_figures.write(result, m, manoeuvre.name, out, references)   # NAME_hil_motion.png, ...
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
