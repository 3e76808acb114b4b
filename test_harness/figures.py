"""Figures equivalent to the paper's: inputs (Fig. 3); vehicle speed, engine speed and
acceleration (Figs. 5 and 7); normal forces NF and NR (Figs. 6 and 8); and for parking scenarios
(MODEL_SPEC §10) speed, position, engine speed, brake torque, gear and brake_locked."""
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def _panels(result, series, title, path):
    """One panel per (name, label[, data]) over time; Integer and Boolean series as steps."""
    fig, axes = plt.subplots(len(series), 1, figsize=(7, 2.0 * len(series)), sharex=True)
    for ax, (name, label, *data) in zip(axes, series):
        data = data[0] if data else result
        values = data[name]
        if values.dtype.kind in "bi":
            ax.step(data["time"], values.astype(int), where="post", lw=1.5)
            ax.set_yticks(sorted({int(v) for v in values} | ({0, 1} if values.dtype.kind == "b" else set())))
        else:
            ax.plot(data["time"], values, lw=1.5)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.4)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_figures(result, inputs, name, out_dir, parking=False):
    """Write NAME_inputs.png, NAME_outputs.png and NAME_normal_forces.png, and NAME_parking.png
    for a parking scenario; return their paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    input_series = [("slope", "slope [deg]"), ("wind_speed", "wind [m/s]"), ("throttle", "throttle [-]")]
    if parking:
        input_series += [("brake", "brake [-]"), ("gear", "gear (R -1, N 0, D 1)")]
    extra = [_parking_figure(result, inputs, name, out_dir)] if parking else []
    return [
        _panels(inputs, input_series, f"{name}: input signals (paper Fig. 3)", out_dir / f"{name}_inputs.png"),
        _panels(result, [("vehicle_speed_kmh", "vehicle speed [km/h]"),
                         ("engine_speed", "engine speed [rpm]"),
                         ("acceleration", "acceleration [m/s²]")],
                f"{name}: vehicle speed, engine speed, acceleration (paper Figs. 5/7)",
                out_dir / f"{name}_outputs.png"),
        _panels(result, [("NF", "NF, each front wheel [N]"), ("NR", "NR, each rear wheel [N]")],
                f"{name}: normal forces (paper Figs. 6/8)", out_dir / f"{name}_normal_forces.png"),
    ] + extra


def _parking_figure(result, inputs, name, out_dir):
    return _panels(result, [("vehicle_speed_kmh", "speed [km/h]"), ("position", "position [m]"),
                            ("engine_speed", "engine [rpm]"), ("brake_torque", "brake torque [N·m]"),
                            ("gear", "gear", inputs), ("brake_locked", "brake locked")],
                   f"{name}: parking (MODEL_SPEC §10)", out_dir / f"{name}_parking.png")
