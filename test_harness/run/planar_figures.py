"""The figures of a run that steers or turns (docs/model.md, "Planar motion"; docs/steering.md):

- NAME_top_view.png (top_view.py): the path in the road plane, the four wheel tracks, the outline;
- NAME_planar.png: over time, the steering angle requested and delivered, heading and pitch, yaw
  rate, the lateral accelerometer, and the speed;
- NAME_cornering.png, for a steering sweep (the delivered angle moves one way only, by more than
  SWEEP_MIN): the front and rear tire forces, the engine torque, the brake torque and the speed
  against the steering angle (tight-corner braking: the driveline without a centre differential
  binds).
"""
from pathlib import Path
import textwrap

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from . import top_view  # noqa: E402
from .figures import label_of  # noqa: E402

PLANAR_INPUTS = ("steering_angle", "fault_steering")
PLANAR_PARAMETERS = ("initial_yaw", "max_steering_angle", "steering_rate_max", "steering_time_constant",
                     "steering_dead_time")
SWEEP_MIN = 5.0          # deg


def applies(sc):
    """Whether a scenario steers or starts turned (a steering profile, a planar parameter)."""
    return bool(set(PLANAR_INPUTS) & set(sc.inputs) or set(PLANAR_PARAMETERS) & set(sc.start_values))


def is_sweep(delta):
    """Whether a delivered steering angle sweeps: monotonic, spanning more than SWEEP_MIN."""
    step = np.diff(np.asarray(delta, dtype=float))
    return bool(np.ptp(delta) > SWEEP_MIN and (np.all(step >= 0.0) or np.all(step <= 0.0)))


# the smallest span of each panel's y axis, in its unit: a quantity that does not move (parked across
# the slope) is drawn as the flat line it is, not magnified down to its rounding noise
MIN_SPAN = {"road-wheel angle": 2.0, "yaw": 2.0, "pitch": 2.0, "yaw_rate": 2.0, "acceleration": 1.0, "speed": 1.0,
            "force": 1000.0, "torque": 20.0}


def _span(ax, kind, *series):
    low = min(float(np.min(v)) for v in series)
    high = max(float(np.max(v)) for v in series)
    if high - low < MIN_SPAN[kind]:
        middle = 0.5 * (low + high)
        ax.set_ylim(middle - 0.6 * MIN_SPAN[kind], middle + 0.6 * MIN_SPAN[kind])


def _wrap(text, width=90):
    return textwrap.fill(text, width)


def _save(fig, path):
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _panel(ax, x, result, series, ylabel, span, color=None):
    """One panel against `x` (time, steering angle): `series` [(name, legend label or None, line
    width)], its y label, the kind of its minimum y span; `color` for a single series and its
    label (a twin axis)."""
    style = {"color": color} if color else {}
    for name, label, lw in series:
        ax.plot(x, result[name], lw=lw, label=label, **style)
    ax.set_ylabel(ylabel, **style)
    if any(label for _, label, _ in series):
        ax.legend(loc="best", fontsize=8)
    _span(ax, span, *(result[name] for name, _, _ in series))


def planar_figure(result, sc, out_dir):
    """NAME_planar.png: steering, heading, pitch, yaw rate, lateral accelerometer, speed over time."""
    t = result["time"]
    fig, axes = plt.subplots(5, 1, figsize=(7.5, 10.5), sharex=True)
    _panel(axes[0], t, result, [("steering_angle", "requested (steering_angle, as the FMU received it)", 1.0),
                                ("steering_angle_measured", "delivered (steering_angle_measured)", 1.5)],
           "road-wheel angle [deg]", "road-wheel angle")
    _panel(axes[1], t, result, [("yaw", None, 1.5)], label_of("yaw"), "yaw", color="C2")
    _panel(axes[1].twinx(), t, result, [("pitch", None, 1.2)], label_of("pitch"), "pitch", color="C4")
    _panel(axes[2], t, result, [("yaw_rate", None, 1.5)], label_of("yaw_rate"), "yaw_rate")
    _panel(axes[3], t, result, [("lateral_acceleration_measured", "lateral", 1.5),
                                ("acceleration_measured", "longitudinal", 1.0)], "accelerometers [m/s²]", "acceleration")
    _panel(axes[4], t, result, [("vehicle_speed_kmh", None, 1.5)], label_of("vehicle_speed_kmh"), "speed")
    for a in axes:
        a.grid(True, alpha=0.4)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(f"{sc.name}: steering, heading and pitch\n{_wrap(sc.description)}", fontsize=10)
    return _save(fig, Path(out_dir) / f"{sc.name}_planar.png")


def cornering_figure(result, sc, out_dir):
    """NAME_cornering.png: tire forces, engine and brake torque, speed against the steering angle."""
    moving = np.flatnonzero(result["steering_angle_measured"] != result["steering_angle_measured"][0])
    result = result[max(moving[0] - 1, 0):] if moving.size else result     # from the sweep's start on
    delta = result["steering_angle_measured"]
    fig, axes = plt.subplots(4, 1, figsize=(7.5, 10), sharex=True)
    _panel(axes[0], delta, result, [("tire_force_front", "each front tire", 1.5), ("tire_force_rear", "each rear tire", 1.5)],
           "longitudinal tire force [N]", "force")
    axes[0].axhline(0.0, color="k", lw=0.8)
    for ax, name, span in zip(axes[1:], ("engine_torque", "brake_torque", "vehicle_speed_kmh"),
                              ("torque", "torque", "speed")):
        _panel(ax, delta, result, [(name, None, 1.5)], label_of(name), span)
    for a in axes:
        a.grid(True, alpha=0.4)
    axes[-1].set_xlabel("steering angle delivered (steering_angle_measured) [deg]")
    fig.suptitle(f"{sc.name}: tire forces and torques against the steering angle\n{_wrap(sc.description)}",
                 fontsize=10)
    return _save(fig, Path(out_dir) / f"{sc.name}_cornering.png")


def write(result, sc, out_dir):
    """The figures of a planar scenario (see the module's docstring); returns their paths."""
    paths = [top_view.write(result, sc.name, out_dir, values=sc.start_values, description=sc.description),
             planar_figure(result, sc, out_dir)]
    if is_sweep(result["steering_angle_measured"]):
        paths.append(cornering_figure(result, sc, out_dir))
    return paths
