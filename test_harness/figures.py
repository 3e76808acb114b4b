"""Figures equivalent to the paper's: inputs (Fig. 3); vehicle speed, engine speed and
acceleration (Figs. 5 and 7); normal forces NF and NR (Figs. 6 and 8)."""
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def _panels(result, series, title, path):
    fig, axes = plt.subplots(len(series), 1, figsize=(7, 2.2 * len(series)), sharex=True)
    for ax, (name, label) in zip(axes, series):
        ax.plot(result["time"], result[name], lw=1.5)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.4)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_figures(result, inputs, name, out_dir):
    """Write NAME_inputs.png, NAME_outputs.png and NAME_normal_forces.png; return their paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    return [
        _panels(inputs, [("slope", "slope [deg]"), ("wind_speed", "wind [m/s]"),
                         ("throttle", "throttle [-]")],
                f"{name}: input signals (paper Fig. 3)", out_dir / f"{name}_inputs.png"),
        _panels(result, [("vehicle_speed_kmh", "vehicle speed [km/h]"),
                         ("engine_speed", "engine speed [rpm]"),
                         ("acceleration", "acceleration [m/s²]")],
                f"{name}: vehicle speed, engine speed, acceleration (paper Figs. 5/7)",
                out_dir / f"{name}_outputs.png"),
        _panels(result, [("NF", "NF, each front wheel [N]"), ("NR", "NR, each rear wheel [N]")],
                f"{name}: normal forces (paper Figs. 6/8)", out_dir / f"{name}_normal_forces.png"),
    ]
