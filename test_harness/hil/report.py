"""The HIL run's files besides the CSVs: the bus log and the timing figure."""
from pathlib import Path

import can
import numpy as np

from vehicle4wd_build import can_mapping as mapping

from .ecu import TRACE
from .timing import FRAME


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


def write_timing_figure(record, trace, stem, out):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..run.figures import finish, legend_outside

    fig, axes = plt.subplots(2, 2, figsize=(13, 8))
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
    ax.set_ylabel("frames")
    legend_outside(ax, where="below", ncol=1)
    ax.set_title("plant frame: start lateness and compute time")
    ax = axes[0][1]
    if len(record["latencies"]):
        ax.hist(record["latencies"] * 1e3, bins=60, histtype="step", lw=1.4)
    ax.set_xlabel("request bus timestamp -> applied [ms]")
    ax.set_ylabel("request frames")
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
        twin.legend(loc="upper right", bbox_to_anchor=(1.0, -0.25), borderaxespad=0.0, fontsize=8)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("position [m]")
    ax.legend(loc="upper left", bbox_to_anchor=(0.0, -0.25), borderaxespad=0.0, fontsize=8)
    ax.set_title("position: plant, and the ECU's odometry error")
    ax = axes[1][1]
    for f in mapping.ECU_FRAMES:
        ax.step(cols["time"], cols[f"{f.name}_timed_out"], where="post", lw=1.2, label=f"{f.name} timed out")
    ax.set_xlabel("time [s]")
    ax.set_ylim(-0.1, 1.1)
    ax.set_yticks([0, 1], ["false", "true"])
    ax.set_ylabel("timed out (false/true)")
    legend_outside(ax, where="below", ncol=2)
    ax.set_title("request timeouts (plant side)")
    for a in axes.flat:
        a.grid(True, alpha=0.4)
    return finish(fig, Path(out) / f"{stem}_timing.png", f"{stem}: real-time bridge timing")
