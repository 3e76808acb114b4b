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
MIN_SPAN = {"road-wheel angle": 2.0, "yaw": 2.0, "pitch": 2.0, "yaw_rate": 2.0, "acceleration": 1.0, "speed": 1.0}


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


def planar_figure(result, sc, out_dir):
    """NAME_planar.png: steering, heading, pitch, yaw rate, lateral accelerometer, speed over time."""
    t = result["time"]
    fig, axes = plt.subplots(5, 1, figsize=(7.5, 10.5), sharex=True)
    ax = axes[0]
    ax.plot(t, result["steering_angle"], lw=1.0, label="requested (steering_angle, as the FMU received it)")
    ax.plot(t, result["steering_angle_measured"], lw=1.5, label="delivered (steering_angle_measured)")
    ax.set_ylabel("road-wheel angle [deg]")
    ax.legend(loc="best", fontsize=8)
    _span(ax, "road-wheel angle", result["steering_angle"], result["steering_angle_measured"])
    ax = axes[1]
    ax.plot(t, result["yaw"], lw=1.5, color="C2")
    ax.set_ylabel(label_of("yaw"), color="C2")
    _span(ax, "yaw", result["yaw"])
    twin = ax.twinx()
    twin.plot(t, result["pitch"], lw=1.2, color="C4")
    twin.set_ylabel(label_of("pitch"), color="C4")
    _span(twin, "pitch", result["pitch"])
    ax = axes[2]
    ax.plot(t, result["yaw_rate"], lw=1.5)
    ax.set_ylabel(label_of("yaw_rate"))
    _span(ax, "yaw_rate", result["yaw_rate"])
    ax = axes[3]
    ax.plot(t, result["lateral_acceleration_measured"], lw=1.5, label="lateral")
    ax.plot(t, result["acceleration_measured"], lw=1.0, label="longitudinal")
    ax.set_ylabel("accelerometers [m/s²]")
    ax.legend(loc="best", fontsize=8)
    _span(ax, "acceleration", result["lateral_acceleration_measured"], result["acceleration_measured"])
    ax = axes[4]
    ax.plot(t, result["vehicle_speed_kmh"], lw=1.5)
    ax.set_ylabel(label_of("vehicle_speed_kmh"))
    _span(ax, "speed", result["vehicle_speed_kmh"])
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
    ax = axes[0]
    ax.plot(delta, result["tire_force_front"], lw=1.5, label="each front tire")
    ax.plot(delta, result["tire_force_rear"], lw=1.5, label="each rear tire")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_ylabel("longitudinal tire force [N]")
    ax.legend(loc="best", fontsize=8)
    ax = axes[1]
    ax.plot(delta, result["engine_torque"], lw=1.5)
    ax.set_ylabel(label_of("engine_torque"))
    ax = axes[2]
    ax.plot(delta, result["brake_torque"], lw=1.5)
    ax.set_ylabel(label_of("brake_torque"))
    ax = axes[3]
    ax.plot(delta, result["vehicle_speed_kmh"], lw=1.5)
    ax.set_ylabel(label_of("vehicle_speed_kmh"))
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
