"""What a user looks at after a slot manoeuvre: the top view of the run (NAME_ENGINE_top_view.png:
the slot, the neighbours and the curb, the rear axle's path, the car's outline at each move's
end, the point of the smallest clearance) and its animation (NAME_ENGINE_animation.gif,
matplotlib's PillowWriter), both in the slot file's start frame."""
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Polygon, Rectangle  # noqa: E402
import numpy as np  # noqa: E402

from vehicle4wd_build import controller  # noqa: E402

from . import slot_metrics  # noqa: E402

FRAME_STEP = 0.5      # s of the run between two frames of the animation
FPS = 10


def _scene(ax, slot):
    x0, y0, x1, y1 = slot.rect()
    ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, ls="--", ec="0.4", lw=1, label="slot"))
    for i, (a, b, c, d) in enumerate(slot.neighbours):
        ax.add_patch(Rectangle((a, b), c - a, d - b, fc="0.75", ec="0.3", label="neighbours" if i == 0 else None))
    curb = slot.curb_rect()
    if curb is not None:
        a, b, c, d = curb
        ax.add_patch(Rectangle((a, b), c - a, d - b, fc="tan", ec="none", alpha=0.6, label="curb"))
    ax.set_aspect("equal")
    ax.set_xlabel("x along the street [m]")
    ax.set_ylabel("y [m]")


def _car(pose, slot):
    geometry = controller.module("geometry")
    return geometry.outline(pose, slot.car["length"], slot.car["width"], slot.car["rear_overhang"])


def _limits(ax, slot, x, y, psi):
    corners = np.array([c for k in range(0, len(x), max(1, len(x) // 200))
                        for c in _car((x[k], y[k], psi[k]), slot)])
    x0, y0, x1, y1 = slot.rect()
    xs = np.concatenate([corners[:, 0], [x0 - 1.0, x1 + 1.0]])
    ys = np.concatenate([corners[:, 1], [y0 - 0.8, y1 + 0.8]])
    ax.set_xlim(xs.min() - 0.5, xs.max() + 0.5)
    ax.set_ylim(ys.min() - 0.5, ys.max() + 0.5)


def write_top_view(result, slot, m, name, out_dir):
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    x, y, psi = slot_metrics.street_pose(result, slot)
    fig, ax = plt.subplots(figsize=(9, 7))
    _scene(ax, slot)
    ax.plot(x, y, "C0", lw=1.4, label="rear-axle centre")
    ends = slot_metrics.move_ends(result)
    for j, k in enumerate(ends):
        last = j == len(ends) - 1
        ax.add_patch(Polygon(_car((x[k], y[k], psi[k]), slot), closed=True, fill=last, alpha=0.35 if last else 1.0,
                             fc="C0", ec="C0" if last else "C1", lw=1.2,
                             label="end of each move" if j == 0 else ("final pose" if last else None)))
        front = slot.car["length"] - slot.car["rear_overhang"] - 0.3      # the number inside the outline's nose
        ax.annotate(str(j + 1), (x[k] + front * np.cos(psi[k]), y[k] + front * np.sin(psi[k])), fontsize=8,
                    color="C1", ha="center", va="center")
    clear = slot_metrics.clearances(result, slot)
    kind, (c, t) = min(clear.items(), key=lambda kv: kv[1][0])
    if np.isfinite(c):
        k = int(np.searchsorted(result["time"], t))
        ax.add_patch(Polygon(_car((x[k], y[k], psi[k]), slot), closed=True, fill=False, ec="C3", ls=":", lw=1.2,
                             label=f"closest: {100 * c:.0f} cm to the {kind} at {t:.0f} s"))
    _limits(ax, slot, x, y, psi)
    ax.set_title(f"{name}: {m['moves']} moves, heading {m['heading_error_deg']:+.2f} deg, "
                 f"lateral {100 * m['lateral_error_m']:+.1f} cm, clearance {100 * m['clearance_m']:.0f} cm", fontsize=10)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.12), fontsize=8, ncol=4)
    ax.grid(alpha=0.3)
    path = out_dir / f"{name}_top_view.png"
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_animation(result, slot, name, out_dir, frame_step=FRAME_STEP, fps=FPS):
    from matplotlib.animation import FuncAnimation, PillowWriter

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    x, y, psi = slot_metrics.street_pose(result, slot)
    t = result["time"]
    stride = max(1, int(round(frame_step / result.step_size)))
    frames = list(range(0, len(t), stride)) + [len(t) - 1]
    fig, ax = plt.subplots(figsize=(7, 4.5))
    _scene(ax, slot)
    _limits(ax, slot, x, y, psi)
    line, = ax.plot([], [], "C0", lw=1.2)
    car = Polygon(_car((x[0], y[0], psi[0]), slot), closed=True, fc="C0", alpha=0.5, ec="C0")
    ax.add_patch(car)
    label = ax.text(0.01, 0.98, "", transform=ax.transAxes, va="top", fontsize=9)
    speed = result["vehicle_speed"]
    steer = result["steering_angle_measured"] if "steering_angle_measured" in result.columns else np.zeros(len(t))

    def draw(k):
        line.set_data(x[:k + 1], y[:k + 1])
        car.set_xy(_car((x[k], y[k], psi[k]), slot))
        label.set_text(f"t = {t[k]:5.1f} s   v = {3.6 * speed[k]:+.1f} km/h   steering {steer[k]:+.0f} deg")
        return line, car, label

    anim = FuncAnimation(fig, draw, frames=frames, blit=False)
    path = out_dir / f"{name}_animation.gif"
    anim.save(path, writer=PillowWriter(fps=fps), dpi=70)
    plt.close(fig)
    return path
