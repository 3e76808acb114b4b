"""The figure of what an ECU sees and drives (docs/model.md, "Sensors, actuators, parking brake
and faults"): pulse travel against the true position, measured against true wheel surface speed
with the sensor's dead band, the accelerometer against the acceleration, the brake and parking
brake as requested and as applied, and the gear requested and engaged."""
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from vehicle4wd.parameters import DEFAULTS  # noqa: E402

from .figures import finish, legend_outside  # noqa: E402

ECU_INPUTS = ("parking_brake", "fault_wheel_sensor", "fault_brake_efficiency", "fault_engine_torque")
ECU_PARAMETERS = ("wheel_pulses_per_revolution", "wheel_speed_sensor_min_speed", "accelerometer_bias",
                  "engine_time_constant", "brake_time_constant", "gear_shift_time", "parking_brake_max_torque",
                  "parking_brake_apply_time")
GEAR_TICKS = ([-1, 0, 1], ["R", "N", "D"])


def applies(sc):
    """Whether a scenario uses the ECU signals' inputs or parameters (or is named ecu_*)."""
    return sc.name.startswith("ecu_") or bool(set(ECU_INPUTS) & set(sc.inputs)
                                              or set(ECU_PARAMETERS) & set(sc.start_values))


def write(result, inputs, sc, out_dir):
    """Write NAME_ecu.png; returns its path."""
    value = {**DEFAULTS, **sc.start_values}.get
    r, z, v_min = value("wheel_radius"), value("wheel_pulses_per_revolution"), value("wheel_speed_sensor_min_speed")
    t = result["time"]
    fig, axes = plt.subplots(5, 1, figsize=(9.5, 11), sharex=True)
    ax = axes[0]
    ax.plot(t, result["position"], lw=1.5, label="true position")
    ax.step(t, result["wheel_pulse_count"] * 2 * math.pi * r / z, where="post", lw=1, label=f"pulses × 2πr/{z}")
    ax.set_ylabel("travel [m]")
    legend_outside(ax)
    ax = axes[1]
    ax.plot(t, result["wheel_speed"] * r, lw=1.5, label="wheel surface speed r·ω")
    ax.plot(t, result["wheel_speed_measured"] * r, lw=1, ls="--", label="measured r·ω")
    for y in (v_min, -v_min):
        ax.axhline(y, color="grey", lw=0.8, ls=":")
    ax.set_ylabel("speed [m/s]")
    legend_outside(ax, title=f"dead band ±{v_min:g} m/s", title_fontsize=8)
    ax = axes[2]
    ax.plot(t, result["acceleration"], lw=1.5, label="dV/dt")
    ax.plot(t, result["acceleration_measured"], lw=1, label="accelerometer")
    ax.set_ylabel("acceleration [m/s²]")
    legend_outside(ax)
    ax = axes[3]
    ax.step(inputs["time"], inputs["brake"], where="post", lw=1, label="brake request")
    ax.plot(t, result["brake_applied"], lw=1.5, label="brake applied")
    ax.step(inputs["time"], inputs["parking_brake"].astype(float), where="post", lw=1, ls="--",
            label="parking brake request")
    ax.step(t, result["parking_brake_engaged"].astype(float), where="post", lw=1.5, label="parking brake engaged")
    ax.set_ylabel("brake [1]")
    legend_outside(ax)
    ax = axes[4]
    ax.step(inputs["time"], inputs["gear"], where="post", lw=1, label="requested")
    ax.step(t, result["gear_engaged"], where="post", lw=1.5, ls="--", label="engaged")
    ax.set_yticks(*GEAR_TICKS)
    ax.set_ylabel("gear (R/N/D)")
    legend_outside(ax)
    for ax in axes:
        ax.grid(True, alpha=0.4)
    axes[-1].set_xlabel("time [s]")
    return finish(fig, Path(out_dir) / f"{sc.name}_ecu.png", f"{sc.name}: what the ECU sees and drives\n{sc.description}")
