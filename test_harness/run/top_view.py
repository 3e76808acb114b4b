"""The top view of a run in the road plane (docs/model.md, "Planar motion"): the path of the
rear-axle centre, the four wheels' tracks, and the car's outline at a few instants.

Coordinates are the plant's: X along the road plane up the fall line, Y to the left of it, both
lengths in the plane, heading ψ (`yaw`) from X. The reference point (`x_position`, `y_position`)
is the rear-axle centre; the wheel centres are at 0 and L = a + b ahead of it along the heading,
± t/2 across it.

The outline is drawn from the vehicle's dimensions (a drawing, not physics: the model has no body
shape): overall length L + 4·r (one wheel diameter of overhang ahead of the front and behind the
rear axle), overall width t + 0.75·r (the track plus a tire's width), with r the wheel radius;
with the defaults 4.63 m × 1.90 m, a mid-size SUV. The front corners are chamfered so that the
heading reads at a glance; the wheels are drawn 2r long and 0.6·r wide, the front ones turned by
the delivered steering angle.

The instants: the run's path is cut into k equal lengths (k = 1 ... MAX_OUTLINES), an outline is
kept at each cut unless it would overlap one kept before (a closed circle ends where it began),
and the k that keeps most outlines wins; a car that does not move gets one outline.
"""
import math
import textwrap
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Polygon  # noqa: E402

from vehicle4wd.parameters import DEFAULTS  # noqa: E402

POSE = ("x_position", "y_position", "yaw")
DIMENSIONS = ("cg_to_front_axle", "cg_to_rear_axle", "track_width", "wheel_radius")
MAX_OUTLINES = 5
DPI = 110
MIN_ASPECT = 0.6        # the short side of the drawn area is at least this fraction of the long one
WHEELS = (("FL", "front left"), ("FR", "front right"), ("RL", "rear left"), ("RR", "rear right"))
COLOURS = {"FL": "C0", "FR": "C1", "RL": "C2", "RR": "C3"}


def has_pose(columns):
    """Whether a result (fmpy array or {name: array}) carries the planar pose."""
    names = columns.dtype.names if hasattr(columns, "dtype") else columns
    return all(n in names for n in POSE)


def turns(columns):
    """Whether a result carries the planar pose and leaves the straight line of its start: its
    heading changes or it moves sideways (every plant run records the pose; a straight one, such
    as a calibration, has no top view worth drawing)."""
    return has_pose(columns) and (bool(np.ptp(columns["yaw"]) > 0.0) or bool(np.any(columns["y_position"] != 0.0)))


def dimensions(values=None):
    """{wheelbase, track, length, width, wheel_radius, rear_overhang} [m] from the vehicle's
    parameters (`values` over the plant's defaults)."""
    v = {**DEFAULTS, **(values or {})}
    wheelbase = float(v["cg_to_front_axle"]) + float(v["cg_to_rear_axle"])
    track, r = float(v["track_width"]), float(v["wheel_radius"])
    return {"wheelbase": wheelbase, "track": track, "wheel_radius": r, "length": wheelbase + 4.0 * r,
            "width": track + 0.75 * r, "rear_overhang": 2.0 * r}


def _frame(x, y, yaw_deg):
    psi = math.radians(yaw_deg)
    return np.array([x, y]), np.array([math.cos(psi), math.sin(psi)]), np.array([-math.sin(psi), math.cos(psi)])


def outline(x, y, yaw_deg, dims):
    """Corners (n × 2) of the car's outline at pose (x, y, yaw), front corners chamfered."""
    origin, ahead, left = _frame(x, y, yaw_deg)
    rear, front = -dims["rear_overhang"], dims["length"] - dims["rear_overhang"]
    half, chamfer = dims["width"] / 2.0, min(0.35 * dims["width"], 0.15 * dims["length"])
    body = [(rear, -half), (front - chamfer, -half), (front, -half + chamfer), (front, half - chamfer),
            (front - chamfer, half), (rear, half)]
    return np.array([origin + u * ahead + w * left for u, w in body])


def wheel_centres(x, y, yaw_deg, dims):
    """{FL, FR, RL, RR: (n × 2) array} of the wheel centres along a path (arrays x, y, yaw)."""
    psi = np.radians(np.asarray(yaw_deg, dtype=float))
    ahead = np.column_stack([np.cos(psi), np.sin(psi)])
    left = np.column_stack([-np.sin(psi), np.cos(psi)])
    ref = np.column_stack([np.asarray(x, dtype=float), np.asarray(y, dtype=float)])
    half, base = dims["track"] / 2.0, dims["wheelbase"]
    return {"FL": ref + base * ahead + half * left, "FR": ref + base * ahead - half * left,
            "RL": ref + half * left, "RR": ref - half * left}


def _wheel(centre, heading_deg, dims):
    psi = math.radians(heading_deg)
    ahead, left = np.array([math.cos(psi), math.sin(psi)]), np.array([-math.sin(psi), math.cos(psi)])
    r, w = dims["wheel_radius"], 0.3 * dims["wheel_radius"]
    return np.array([centre + u * ahead + s * left for u, s in ((-r, -w), (r, -w), (r, w), (-r, w))])


def _overlap(p, q):
    """Whether two convex polygons overlap (separating-axis test; touching counts as apart)."""
    for poly in (p, q):
        edges = np.roll(poly, -1, axis=0) - poly
        for nx, ny in np.column_stack([-edges[:, 1], edges[:, 0]]):
            a, b = p @ (nx, ny), q @ (nx, ny)
            if a.max() <= b.min() or b.max() <= a.min():
                return False
    return True


def instants(x, y, yaw_deg, dims, max_outlines=MAX_OUTLINES):
    """Indices of the samples to draw the outline at (see the module's docstring)."""
    x, y, yaw_deg = (np.asarray(v, dtype=float) for v in (x, y, yaw_deg))
    s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(x), np.diff(y)))])
    if s[-1] < 1e-9:
        return [0]
    best = [0]
    for k in range(1, max_outlines + 1):
        kept, shapes = [], []
        for target in np.linspace(0.0, s[-1], k + 1):
            j = min(int(np.searchsorted(s, target)), len(s) - 1)
            shape = outline(x[j], y[j], yaw_deg[j], dims)
            if j not in kept and not any(_overlap(shape, other) for other in shapes):
                kept.append(j)
                shapes.append(shape)
        if len(kept) > len(best):
            best = kept
    return best[:max_outlines]


def draw(ax, columns, dims, max_outlines=MAX_OUTLINES):
    """Draw a run's top view on `ax` (equal axes, metres); returns the indices of the outlines."""
    t = np.asarray(columns["time"], dtype=float)
    x, y, yaw = (np.asarray(columns[n], dtype=float) for n in POSE)
    names = columns.dtype.names if hasattr(columns, "dtype") else columns
    delta = np.asarray(columns["steering_angle_measured"], dtype=float) if "steering_angle_measured" in names \
        else np.zeros_like(t)
    tracks = wheel_centres(x, y, yaw, dims)
    if max(np.ptp(x), np.ptp(y)) > 1e-3:             # a car that does not move (1 mm) has no tracks to draw
        for key, label in WHEELS:
            ax.plot(tracks[key][:, 0], tracks[key][:, 1], lw=1.2, color=COLOURS[key], label=f"{label} wheel track")
        ax.plot(x, y, lw=0.9, ls="--", color="0.35", label="rear-axle centre (x_position, y_position)")
    shown = instants(x, y, yaw, dims, max_outlines)
    for n, j in enumerate(shown):
        ax.add_patch(Polygon(outline(x[j], y[j], yaw[j], dims), closed=True, facecolor="0.85", alpha=0.55,
                             edgecolor="k", lw=1.1, zorder=3, label="car outline" if n == 0 else None))
        for key, _ in WHEELS:
            heading = yaw[j] + (delta[j] if key[0] == "F" else 0.0)
            ax.add_patch(Polygon(_wheel(tracks[key][j], heading, dims), closed=True, facecolor="k", lw=0,
                                 zorder=4))
        centre = np.array([x[j], y[j]]) + (dims["wheelbase"] / 2.0) * np.array(
            [math.cos(math.radians(yaw[j])), math.sin(math.radians(yaw[j]))])
        ax.annotate(f"{t[j]:.1f} s", centre, ha="center", va="center", fontsize=7, zorder=5,
                    bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.8))
    corners = np.vstack([outline(x[j], y[j], yaw[j], dims) for j in shown] + list(tracks.values()))
    low, high = corners.min(axis=0) - 0.5, corners.max(axis=0) + 0.5        # 0.5 m margin
    span = high - low
    span = np.maximum(span, MIN_ASPECT * span.max())
    middle = (low + high) / 2.0
    ax.set_xlim(middle[0] - span[0] / 2.0, middle[0] + span[0] / 2.0)
    ax.set_ylim(middle[1] - span[1] / 2.0, middle[1] + span[1] / 2.0)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("X, in the road plane up the fall line [m]")
    ax.set_ylabel("Y, in the road plane, left of X [m]")
    ax.grid(True, alpha=0.4)
    return shown


def figure(columns, name, values=None, description=""):
    """The top-view figure of a run (see write), not saved: title over the drawing, legend beside it
    (constrained layout keeps both inside the canvas)."""
    dims = dimensions(values)
    fig, ax = plt.subplots(figsize=(10, 6.5), dpi=DPI, layout="constrained")
    draw(ax, columns, dims)
    names = columns.dtype.names if hasattr(columns, "dtype") else columns
    slope = ""
    notes = [f"car {dims['length']:.2f} m × {dims['width']:.2f} m", f"wheelbase {dims['wheelbase']:.2f} m, "
             f"track {dims['track']:.2f} m"]
    if "slope" in names:
        lo, hi = float(np.min(columns["slope"])), float(np.max(columns["slope"]))
        slope = f", slope {lo:g}°" if f"{lo:g}" == f"{hi:g}" else f", slope {lo:g}° to {hi:g}°"
        if lo != 0.0 or hi != 0.0:
            notes.append("uphill: towards +X" if min(lo, hi) >= 0.0 else "+X: uphill for a positive slope")
    title = f"{name}: top view in the road plane{slope}"
    if description:
        title += "\n" + textwrap.fill(description, 90)
    ax.set_title(title, fontsize=10)
    fig.legend(*ax.get_legend_handles_labels(), loc="outside right upper", fontsize=8,
               title="\n".join(notes), title_fontsize=8)
    fig.draw_without_rendering()          # the equal-aspect layout settles in a second pass: run the first
    return fig


def write(columns, name, out_dir, values=None, description=""):
    """Write NAME_top_view.png: the top view of a run (`values`: the vehicle's parameters, over
    the plant's defaults; the slope, if recorded, goes into the title). Returns its path."""
    fig = figure(columns, name, values, description)
    path = Path(out_dir) / f"{name}_top_view.png"
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path
