"""Figures of a scenario run: the input profiles; vehicle speed, engine speed and acceleration; the
normal forces NF and NR; and for parking scenarios (docs/model.md, "Parking") speed, position,
engine speed, brake torque, gear and brake_locked. For the paper's calibrations the titles name
the paper's figures they reproduce and the outputs show the paper's values as markers.

Shared by every figure of the harness (results.py plots any CSV with them): labels come from the
variable table (`name [unit]`), an Integer variable whose description lists its codes
(`-1 = R, 0 = N, 1 = D`) is drawn as steps with those codes as tick labels, a Boolean as steps
0/1 with false/true. One convention for dimensionless quantities: `[1]` (the FMI unit "1", as in
the CSV headers). Legends sit outside the data (legend_outside); titles are wrapped to the
figure's width and kept inside the canvas (finish).
"""
from pathlib import Path
import re
import textwrap

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from vehicle4wd.parameters import BY_NAME, BOOLEAN, INTEGER  # noqa: E402

PANEL_HEIGHT = 2.1      # inches per panel: room for a two-line label and the ticks
LONG_RUN = 20.0         # s: a parking run longer than this gets a zoom on its first ZOOM seconds
ZOOM = 5.0


def codes(name):
    """{value: label} of an Integer variable whose description lists them ("-1 = R, 0 = N")."""
    var = BY_NAME.get(name)
    if var is None or var.type != INTEGER:
        return {}
    return {int(k): v for k, v in re.findall(r"(-?\d+) = ([A-Za-z][\w-]*)", var.description)}


def label_of(name, unit=None):
    """Axis label from the table: `name [unit]` (`[1]` for a dimensionless one); Integer codes listed."""
    var = BY_NAME.get(name)
    unit = unit if unit is not None else (var.unit if var else None)
    coded = codes(name)
    if coded:
        return f"{name} ({'/'.join(coded.values())})"
    if var is not None and var.type == BOOLEAN:
        return f"{name} (false/true)"
    if not unit and var is not None and var.type == INTEGER:
        unit = "1"                                  # a count or a code: dimensionless
    return f"{name} [{unit}]" if unit else name


def legend_outside(ax, where="right", **kw):
    """The axes' legend outside its data: right of the axes (default) or below it."""
    kw.setdefault("fontsize", 8)
    if where == "below":
        return ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.18), borderaxespad=0.0,
                         ncol=kw.pop("ncol", 3), **kw)
    return ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, **kw)


def wrapped(fig, text, fontsize=10):
    """`text` broken into lines that fit the figure's width at `fontsize`."""
    width = max(20, int(fig.get_figwidth() * 72 / (0.56 * fontsize)))
    return "\n".join(textwrap.fill(line, width) for line in str(text).split("\n"))


def finish(fig, path, title=None, dpi=110, fontsize=10):
    """Title the figure (wrapped to its width), lay it out with everything inside the canvas,
    save it to `path` and close it; returns the path."""
    if title:
        fig.suptitle(wrapped(fig, title, fontsize), fontsize=fontsize)
    if not fig.get_layout_engine():
        fig.set_layout_engine("constrained")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def new_figure(rows, cols=1):
    """(figure, axes[row][col]) with a common time axis per column."""
    fig, axes = plt.subplots(rows, cols, figsize=(7 if cols == 1 else 11, max(PANEL_HEIGHT * rows, 3.2)),
                             sharex="col", squeeze=False)
    return fig, axes


def draw(ax, time, values, name, **style):
    """One series: Integer and Boolean variables as steps (codes as ticks), Real as lines."""
    values = np.asarray(values)
    var = BY_NAME.get(name)
    discrete = values.dtype.kind in "bi" or (var is not None and var.type in (INTEGER, BOOLEAN))
    if not discrete:
        return ax.plot(time, values, lw=style.pop("lw", 1.5), **style)
    lines = ax.step(time, values.astype(int), where="post", lw=style.pop("lw", 1.5), **style)
    coded = codes(name)
    if coded:
        ax.set_yticks(sorted(coded), [coded[k] for k in sorted(coded)])
        ax.set_ylim(min(coded) - 0.3, max(coded) + 0.3)
    elif values.dtype.kind == "b" or (var is not None and var.type == BOOLEAN):
        ax.set_yticks([0, 1], ["false", "true"])
        ax.set_ylim(-0.15, 1.15)
    return lines


def _panels(series, title, path, paper=None, zoom=None):
    """One panel per (name, data[, label]) over time. `paper`: {name: (time, value, text)} markers;
    `zoom`: an inset on the first `zoom` seconds of each Real panel."""
    fig, axes = new_figure(len(series))
    for ax, (name, data, *label) in zip(axes[:, 0], series):
        draw(ax, data["time"], data[name], name)
        ax.set_ylabel(label[0] if label else label_of(name), fontsize=9)
        ax.grid(True, alpha=0.4)
        if paper and name in paper:
            t, value, text = paper[name]
            ax.plot([t], [value], "o", ms=7, mfc="none", mec="C3", mew=1.8, label=text)
            ax.plot([t], [data[name][-1]], "x", ms=6, color="k", label=f"ours: {data[name][-1]:.4g}")
            legend_outside(ax)
        if zoom and data[name].dtype.kind == "f":
            _zoom(ax, data["time"], data[name], zoom)
    axes[-1, 0].set_xlabel("time [s]")
    fig.align_ylabels(axes[:, 0])
    return finish(fig, path, title)


def _zoom(ax, t, y, seconds):
    """An inset magnifying the first `seconds` (e.g. the tire carcass ringing of a 60 s hold)."""
    keep = t <= t[0] + seconds
    inset = ax.inset_axes([0.56, 0.5, 0.42, 0.45])
    inset.plot(t[keep], y[keep], lw=1.0)
    inset.set_title(f"first {seconds:g} s", fontsize=7, pad=2)
    inset.tick_params(labelsize=6)
    inset.grid(True, alpha=0.4)


def write_figures(result, inputs, name, out_dir, parking=False, paper=None, paper_figures=None,
                  shown_inputs=None):
    """Write NAME_inputs.png, NAME_outputs.png and NAME_normal_forces.png, and NAME_parking.png
    for a parking scenario; return their paths. `paper`: the paper's values at the end of the run
    (markers); `paper_figures`: {kind: "Fig. N"} for the titles; `shown_inputs`: the inputs to
    draw (default: slope, wind, throttle, and brake and gear for parking)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    figs = paper_figures or {}

    def title(kind, text):
        return f"{name}: {text}" + (f" (paper {figs[kind]})" if kind in figs else "")

    end = float(result["time"][-1])
    markers = {n: (end, v, f"paper: ≈ {v:g} at {end:g} s") for n, v in (paper or {}).items()}
    shown = shown_inputs or (["slope", "wind_speed", "throttle"] + (["brake", "gear"] if parking else []))
    extra = [_parking_figure(result, inputs, name, out_dir)] if parking else []
    return [
        _panels([(n, inputs) for n in shown], title("inputs", "input signals"), out_dir / f"{name}_inputs.png"),
        _panels([("vehicle_speed_kmh", result), ("engine_speed", result), ("acceleration", result)],
                title("outputs", "vehicle speed, engine speed, acceleration"), out_dir / f"{name}_outputs.png",
                paper=markers),
        _panels([("NF", result, "NF [N]\neach front wheel"), ("NR", result, "NR [N]\neach rear wheel")],
                title("normal_forces", "normal forces"), out_dir / f"{name}_normal_forces.png", paper=markers),
    ] + extra


def _parking_figure(result, inputs, name, out_dir):
    long_run = result["time"][-1] - result["time"][0] > LONG_RUN
    return _panels([("vehicle_speed_kmh", result), ("position", result), ("engine_speed", result),
                    ("brake_torque", result), ("gear", inputs), ("brake_locked", result)],
                   f"{name}: parking", out_dir / f"{name}_parking.png", zoom=ZOOM if long_run else None)
