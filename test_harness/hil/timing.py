"""The HIL bridge's timing: the frame, the timer slack, the timing report and its text."""
import math

import numpy as np

FRAME = 0.001                   # s, the plant's frame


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


def _stats(seconds, scale=1e6):
    s = np.asarray(seconds, dtype=float)
    if s.size == 0:
        return {"median": math.nan, "p99": math.nan, "max": math.nan, "n": 0}
    return {"median": float(np.median(s) * scale), "p99": float(np.percentile(s, 99) * scale),
            "max": float(np.max(s) * scale), "n": int(s.size)}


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
