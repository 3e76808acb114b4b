"""Result CSV files: written by `run` and `sil`, read back by `plot` and `compare`.

Format (this project's choice): comma-separated, one header row, one row per communication point.
Each header entry is the variable's name followed by its unit in brackets, `vehicle_speed [m/s]`,
`time [s]`; a variable without a unit (Integer and Boolean ones: gear, brake_locked) is its bare
name. Values are written with 17 significant digits (a Boolean as 0 or 1), so a file read back
holds the same numbers. A run's CSV has the FMU's inputs (as the FMU received them) and outputs.
Any such file, or a CSV with a plain `name,name,...` header (fmpy's own, the C master's), can be
plotted and compared.
"""
import csv
from pathlib import Path

import numpy as np

from vehicle4wd.parameters import BY_NAME


def _controller_units():
    from vehicle4wd_build.fmus import controller_variables

    return {v.name: v.unit for v in controller_variables().VARIABLES}


def units_of(names, extra=None):
    """{name: unit or None}: the plant's table, then `extra` (e.g. the controller's), 's' for time."""
    table = {n: v.unit for n, v in BY_NAME.items()}
    table.update(extra or {})
    table["time"] = "s"
    return {n: table.get(n) for n in names}


def header_entry(name, unit):
    return f"{name} [{unit}]" if unit else name


def parse_header_entry(entry):
    """(name, unit or None) of `vehicle_speed [m/s]` or `gear`."""
    entry = entry.strip().strip('"')
    if entry.endswith("]") and " [" in entry:
        name, unit = entry[:-1].split(" [", 1)
        return name, unit
    return entry, None


def write_csv(columns, path, units=None):
    """Write `columns` (a structured array, e.g. fmpy's result, or {name: array}) to `path`, with
    units from `units` ({name: unit}; default: the plant's table)."""
    names = list(columns.dtype.names if hasattr(columns, "dtype") else columns)
    units = units if units is not None else units_of(names)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = np.column_stack([np.asarray(columns[n], dtype=float) for n in names])
    header = ",".join(header_entry(n, units.get(n)) for n in names)
    np.savetxt(path, data, delimiter=",", header=header, comments="", fmt="%.17g")
    return path


def read_csv(path):
    """({name: array}, {name: unit or None}) of a result CSV (see the module's docstring)."""
    path = Path(path)
    with path.open(newline="") as f:
        header = next(csv.reader(f), None)
    if not header:
        raise ValueError(f"{path}: empty file, no header row")
    parsed = [parse_header_entry(e) for e in header]
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except ValueError as e:
        raise ValueError(f"{path}: not a numeric CSV with one header row ({e})") from None
    if data.shape[1] != len(parsed):
        raise ValueError(f"{path}: {len(parsed)} header entries but {data.shape[1]} columns")
    return {n: data[:, j] for j, (n, _) in enumerate(parsed)}, {n: u for n, u in parsed}


# the default of `plot` and of compare's figure: a handful of key outputs, those the file has
KEY = ("vehicle_speed_kmh", "position", "engine_speed", "acceleration", "throttle", "brake", "gear")
MAX_KEY = 6
ALL = "all"


def choose(columns, names, path):
    """The variables to show: `names` (checked against the file's columns); ["all"]: every column
    but time; none: the key outputs the file has (KEY, at most MAX_KEY; else its first columns)."""
    if names == [ALL]:
        return [n for n in columns if n != "time"]
    if not names:
        key = [n for n in KEY if n in columns][:MAX_KEY]
        return key or [n for n in columns if n != "time"][:MAX_KEY]
    from vehicle4wd_build.files import nearest

    for n in names:
        if n not in columns:
            raise ValueError(f"{path}: no column {n!r}{nearest(n, columns)} (columns: {', '.join(columns)})")
    return list(names)


def common_span(a, b):
    """The times of `a` inside the time span of `b` (mask)."""
    ta, tb = a["time"], b["time"]
    return (ta >= tb[0] - 1e-12) & (ta <= tb[-1] + 1e-12)


def differences(a, b, names):
    """[(name, largest |b - a|, that relative to max |a|)] with b interpolated linearly on a's
    times inside the common time span."""
    ta, tb = a["time"], b["time"]
    inside = common_span(a, b)
    rows = []
    for n in names:
        diff = np.abs(np.interp(ta[inside], tb, b[n]) - a[n][inside])
        worst = float(np.max(diff)) if diff.size else float("nan")
        scale = float(np.max(np.abs(a[n]))) or 1.0
        rows.append((n, worst, worst / scale))
    return rows


ROWS_PER_COLUMN = 8     # `plot --vars all`: panels in columns of this many, the figure stays on a screen
PLOT_PANEL_HEIGHT = 1.6     # inches


def plot(runs, names, dest, title=None, difference=False):
    """One panel per variable of `names`, every run of `runs` ([(label, columns, units)])
    overlaid; with `difference`, each panel's run 2 - run 1 beside it (on run 1's times inside the
    common time span, in the variable's unit). Many variables go into columns of ROWS_PER_COLUMN."""
    from .figures import draw, finish, label_of, legend_outside, new_figure

    pairs = difference and len(runs) == 2
    blocks = -(-len(names) // ROWS_PER_COLUMN)
    nrows = -(-len(names) // blocks)
    fig, axes = new_figure(nrows, blocks * (2 if pairs else 1))
    fig.set_figheight(max(PLOT_PANEL_HEIGHT * nrows + 0.8, 3.2))
    if blocks * (2 if pairs else 1) > 1:
        fig.set_figwidth(min(5.5 * blocks * (2 if pairs else 1), 24))
    used = set()
    for i, n in enumerate(names):
        row, col = i % nrows, (i // nrows) * (2 if pairs else 1)
        ax = axes[row][col]
        used.add((row, col))
        unit = next((u.get(n) for _, cols, u in runs if n in cols and u.get(n)), None)
        for label, cols, _ in runs:
            if n in cols:
                draw(ax, cols["time"], cols[n], n, label=label, lw=1.0)
        ax.set_ylabel(label_of(n, unit), fontsize=8)
        ax.grid(True, alpha=0.3)
        if i == 0 and len(runs) > 1 and not pairs:
            legend_outside(ax)
        if pairs:
            (la, a, _), (lb, b, _) = runs
            inside = common_span(a, b)
            ax2 = axes[row][col + 1]
            used.add((row, col + 1))
            ax2.plot(a["time"][inside], np.interp(a["time"][inside], b["time"], b[n]) - a[n][inside],
                     lw=1.0, color="C3")
            ax2.set_ylabel(f"Δ{n} [{unit or '1'}]", fontsize=8)
            ax2.grid(True, alpha=0.3)
            if i == 0:
                ax.set_title("runs", fontsize=9)
                ax2.set_title(f"difference {lb} - {la} (common time span)", fontsize=9)
                handles, labels = ax.get_legend_handles_labels()
                ax2.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0,
                           fontsize=8)
    for r in range(nrows):
        for c in range(axes.shape[1]):
            if (r, c) not in used:
                axes[r][c].set_visible(False)
    for c in range(axes.shape[1]):
        bottom = max((r for r in range(nrows) if (r, c) in used), default=nrows - 1)
        axes[bottom][c].set_xlabel("time [s]")
        axes[bottom][c].xaxis.set_tick_params(labelbottom=True)
    return finish(fig, dest, title or " vs ".join(label for label, _, _ in runs))
