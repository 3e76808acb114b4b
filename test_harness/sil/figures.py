"""Figures of a closed-loop parking run: motion (position and speed against their targets),
actuation (throttle, brake, gear, engine speed) and the real-time compute-time histograms."""
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..run.figures import finish, legend_outside  # noqa: E402


def _target_position(result, m):
    """Target position over time: the controller's own target where it gives one, else the
    target of the leg the metrics find the vehicle in."""
    if "position_target" in result.columns:
        return result["position_target"]
    t = result["time"]
    target = np.full(len(t), np.nan)
    start = t[0]
    for leg in m["legs"]:
        end = leg["end_time_s"] if np.isfinite(leg["end_time_s"]) else t[-1]
        target[(t >= start) & (t <= end)] = leg["target_m"]
        start = end
    return target


def write(result, m, name, out_dir, references=None, label=None):
    """NAME_ENGINE_motion.png and NAME_ENGINE_actuation.png (one pair per engine: runs of the same
    manoeuvre with fmpy and libcosim do not overwrite each other's). `references`: {"time",
    "speed_reference", "position_target"} of a controller that is not in the result (the HIL's
    emulated ECU), drawn as the result's own would be. `label`: the files' label (default: the
    engine; sil.run_label)."""
    label = label or result.engine
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    t = result["time"]
    cruise = m["cruise_speed_kmh"]
    fig, axes = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    ax = axes[0]
    ax.plot(t, result["position"], lw=1.6, label="position")
    if references is not None:
        ax.plot(references["time"], references["position_target"], "k--", lw=1, label="target of the leg (ECU)")
    else:
        ax.plot(t, _target_position(result, m), "k--", lw=1, label="target of the leg")
    for leg in m["legs"]:
        if np.isfinite(leg["end_time_s"]):
            ax.annotate(f"{100 * leg['final_error_m']:+.1f} cm", (leg["end_time_s"], leg["target_m"]),
                        textcoords="offset points", xytext=(4, 6), fontsize=8)
    ax.set_ylabel("position [m]")
    legend_outside(ax)
    ax = axes[1]
    ax.plot(t, result["vehicle_speed"] * 3.6, lw=1.6, label="speed")
    if "speed_reference" in result.columns:
        ax.plot(t, result["speed_reference"] * 3.6, "k--", lw=1, label="speed reference")
    elif references is not None:
        ax.plot(references["time"], references["speed_reference"] * 3.6, "k--", lw=1, label="speed reference (ECU)")
    for sign in (1, -1):
        ax.axhline(sign * (cruise + 1.0), color="r", lw=0.8, ls=":",
                   label="cruise + 1 km/h" if sign > 0 else None)
    ax.set_ylabel("speed [km/h]")
    ax.set_xlabel("time [s]")
    legend_outside(ax)
    for ax in axes:
        ax.grid(True, alpha=0.4)
    motion = finish(fig, out_dir / f"{name}_{label}_motion.png",
                    f"{name} ({result.engine}): position and speed against their targets")

    fig, axes = plt.subplots(3, 1, figsize=(10, 7), sharex=True)
    ax = axes[0]
    ax.plot(t, result["throttle"], lw=1.4, label="throttle (command)")
    if "throttle_effective" in result.columns:
        ax.plot(t, result["throttle_effective"], lw=0.9, alpha=0.8, label="throttle after idle governor")
    ax.plot(t, result["brake"], lw=1.4, label="brake")
    if "brake_locked" in result.columns:
        ax.fill_between(t, 0, 1, where=result["brake_locked"] > 0.5, color="0.85", step="post",
                        label="brake holds the wheels")
    ax.set_ylabel("pedal [1]")
    ax.set_ylim(-0.02, 1.05)
    legend_outside(ax)
    axes[1].step(t, result["gear"], where="post", lw=1.4)
    axes[1].set_yticks([-1, 0, 1], ["R", "N", "D"])
    axes[1].set_ylabel("gear (R/N/D)")
    axes[2].plot(t, result["engine_speed"], lw=1.4)
    axes[2].set_ylabel("engine speed [rpm]")
    axes[2].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.4)
    actuation = finish(fig, out_dir / f"{name}_{label}_actuation.png",
                       f"{name} ({result.engine}): throttle, brake, gear, engine speed")
    return [motion, actuation]


def timing_bins(parts, budget_us):
    """Logarithmic histogram bins [us] from the fastest step of any part to past the slowest (or
    the budget): every step, overruns included, falls in a bin."""
    low = max(min(np.min(s) for s in parts.values()) * 1e6, 1e-3)
    high = max(max(np.max(s) for s in parts.values()) * 1e6, budget_us) * 1.05
    return np.geomspace(low, high, 80)


def write_timing(reports, name, out_dir, label=None):
    """One panel per step size: histogram of the compute time per step of each part, every step
    drawn (logarithmic bins from the fastest to the slowest step: nothing is clipped, the overruns
    appear right of the budget line and are counted in the legend)."""
    fig, axes = plt.subplots(1, len(reports), figsize=(6 * len(reports), 4.6), squeeze=False)
    for ax, r in zip(axes[0], reports):
        parts = r["result"].timing
        budget = r["step"] * 1e6
        bins = timing_bins(parts, budget)
        low = bins[0]
        for part, seconds in parts.items():
            us = np.maximum(seconds * 1e6, low)
            over = int(np.sum(us > budget))
            ax.hist(us, bins=bins, histtype="step", lw=1.4,
                    label=f"{part}: median {np.median(us):.0f} us, max {np.max(us):.0f} us, {over} over")
        ax.axvline(budget, color="r", ls="--", lw=1, label=f"step budget {budget:.0f} us")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("compute time per step [us]")
        ax.set_title(f"{r['engine']}, step {r['step'] * 1e3:g} ms (budget {r['step'] * 1e6:.0f} us)", fontsize=9)
        legend_outside(ax, where="below", ncol=1, fontsize=7)
        ax.set_ylabel("steps")
    return finish(fig, Path(out_dir) / f"{name}_{label or reports[0]['engine']}_realtime.png",
                  f"{name}: real-time run, compute time per step")
