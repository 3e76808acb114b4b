"""The sweeps' figures: the open-loop feasibility and roll-back maps, the closed-loop success and
safety maps."""
import math
from pathlib import Path

import numpy as np

from ..run.figures import finish, legend_outside

ROLLBACK_FLOOR_M = 1e-3   # roll-back map: log colour scale from 1 mm
MAP_AXES = ("slope", "mass")
FACET_TITLES = {"engine_idle_speed": lambda v: "idle governor off (engine stalls)" if v == 0
                else f"idle governor {v:g} rpm"}


def swept(rows):
    """The names a sweep's rows vary besides the map's axes (slope, mass): the point's values are
    the keys of a row between its index and its metrics."""
    keys = list(rows[0])
    point = keys[1:keys.index("status")] if "status" in keys else []
    return [k for k in point if k not in MAP_AXES and len({r[k] for r in rows}) > 1]


def facets(rows):
    """[(title, rows)]: one facet per combination of the other swept values (no two points of a
    facet at the same slope and mass), one untitled facet when nothing else is swept."""
    names = swept(rows)
    if not names:
        return [("", rows)]
    out = []
    for combo in sorted({tuple(r[k] for k in names) for r in rows}):
        title = ", ".join(FACET_TITLES[k](v) if k in FACET_TITLES else f"{k} {v:g}" for k, v in zip(names, combo))
        out.append((title, [r for r in rows if tuple(r[k] for k in names) == combo]))
    return out


def _throttle_panels(rows, max_levels=6, bins=4):
    """[(title, rows)]: one panel per throttle level of a grid; a sample's continuous throttle is
    binned into `bins` equal intervals; one panel when throttle is not swept."""
    if "throttle" not in rows[0]:
        return [("", rows)]
    levels = sorted({r["throttle"] for r in rows})
    if len(levels) <= max_levels:
        return [(f"throttle {x:g}", [r for r in rows if r["throttle"] == x]) for x in levels]
    edges = np.linspace(levels[0], levels[-1], bins + 1)
    panels = []
    for i, (lo, hi) in enumerate(zip(edges, edges[1:])):
        sel = [r for r in rows if lo <= r["throttle"] < hi or (i == bins - 1 and r["throttle"] == hi)]
        if sel:
            panels.append((f"throttle {lo:.2f}-{hi:.2f}", sel))
    return panels


def write_maps(rows, out_dir, name):
    """Feasibility map (end speed, climb boundary at 0 km/h) and roll-back distance map, slope x
    mass, one panel per throttle level."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in rows if r["status"] == "ok"]
    if not ok or not {"slope", "mass"} <= set(ok[0]):
        return []
    panels = _throttle_panels(ok)
    paths = []
    for key, label, cmap in (("end_speed_kmh", "speed at the end [km/h]", "RdYlGn"),
                             ("rollback_distance_m", "roll-back distance [m]", "viridis")):
        fig, axes = plt.subplots(1, len(panels), figsize=(3.6 * len(panels) + 1.2, 3.6),
                                 squeeze=False, sharey=True, constrained_layout=True)
        values = np.array([r[key] for r in ok])
        vmin, vmax = np.nanmin(values), np.nanmax(values)
        if key == "end_speed_kmh":           # diverging around 0: red rolls back, green climbs
            bound = max(abs(vmin), abs(vmax))
            vmin, vmax = -bound, bound
        norm = None
        if key == "rollback_distance_m":     # from mm (climbs away) to the whole run (rolls down)
            values = np.maximum(values, ROLLBACK_FLOOR_M)
            vmin, vmax = ROLLBACK_FLOOR_M, max(np.nanmax(values), 10 * ROLLBACK_FLOOR_M)
            levels = np.geomspace(vmin, vmax, 21)
            norm = matplotlib.colors.LogNorm(vmin, vmax)
        else:
            levels = np.linspace(vmin, vmax, 21) if vmax > vmin else 20
        mesh = None
        for ax, (title, sel) in zip(axes[0], panels):
            x = np.array([r["slope"] for r in sel])
            y = np.array([r["mass"] for r in sel])
            z = np.array([r[key] for r in sel])
            if norm is not None:
                z = np.maximum(z, ROLLBACK_FLOOR_M)
            try:                              # needs >= 3 points that are not on one line
                mesh = ax.tricontourf(x, y, z, levels=levels, cmap=cmap, norm=norm)
                climb = np.array([r["end_speed_kmh"] for r in sel])
                if climb.min() < 0 < climb.max():
                    cs = ax.tricontour(x, y, climb, levels=[0.0], colors="k", linewidths=2)
                    ax.clabel(cs, fmt={0.0: "climb / no climb"}, fontsize=7)
            except (ValueError, RuntimeError):
                pass                              # too few points for a surface: dots only
            ax.scatter(x, y, s=4, c="k", alpha=0.3)
            ax.set_title(title)
            ax.set_xlabel("slope [deg]")
        axes[0][0].set_ylabel("mass [kg]")
        if mesh is not None:
            ticks = (matplotlib.ticker.MaxNLocator(8) if norm is None
                     else [10.0 ** e for e in range(-3, 4) if vmin <= 10.0 ** e <= vmax])
            fig.colorbar(mesh, ax=axes[0].tolist(), label=label, ticks=ticks, format="%g")
        paths.append(finish(fig, Path(out_dir) / f"{name}_{key}.png", f"{name}: {label}", dpi=100))
    return paths


def colour_range(z):
    """(vmin, vmax) of a map's colour scale: the data's own range (finite values), widened a
    little when they are all equal, so that the cells differ in colour."""
    finite = z[np.isfinite(z)]
    if not finite.size:
        return 0.0, 1.0
    lo, hi = float(finite.min()), float(finite.max())
    pad = 0.05 * (hi - lo) if hi > lo else max(abs(hi) * 0.05, 1e-6)
    return lo - pad if hi == lo else lo, hi + pad if hi == lo else hi


def write_sil_maps(rows, out_dir, name):
    """Closed-loop map over slope x mass: largest final error of a leg, largest roll-back, and
    where the manoeuvre meets all its targets; one row of panels per facet (another swept value,
    e.g. the idle governor)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .. import sil

    if not rows or not set(MAP_AXES) <= set(rows[0]):
        return []
    groups = facets(rows)
    fig, grid = plt.subplots(len(groups), 3, figsize=(15, 4.4 * len(groups)), sharex=True, sharey=True,
                             squeeze=False, layout="constrained")
    z_all = {key: np.array([100 * r[key] if r["status"] == "ok" and np.isfinite(r[key]) else np.nan for r in rows])
             for key in ("max_abs_error_m", "max_rollback_m")}
    for axes, (facet, sel) in zip(grid, groups):
        x = np.array([r["slope"] for r in sel])
        y = np.array([r["mass"] for r in sel])
        for ax, key, label, limit in ((axes[0], "max_abs_error_m", "largest |final error| of a leg [cm]",
                                       sil.LEG_TOLERANCE_M),
                                      (axes[1], "max_rollback_m", "largest roll-back at a start [cm]",
                                       sil.ROLLBACK_LIMIT_M)):
            z = np.array([100 * r[key] if r["status"] == "ok" and np.isfinite(r[key]) else np.nan for r in sel])
            vmin, vmax = colour_range(z_all[key])
            dots = ax.scatter(x, y, c=z, cmap="viridis", vmin=vmin, vmax=vmax, s=160, marker="s")
            bad = ~np.isfinite(z)
            ax.scatter(x[bad], y[bad], marker="x", c="r", s=60, label="no result (leg not ended / failed)")
            bar = fig.colorbar(dots, ax=ax, label=f"{label}\n(target {100 * limit:g})")
            if vmin <= 100 * limit <= vmax:
                bar.ax.axhline(100 * limit, color="r", lw=1.5)        # the target on the scale
            ax.set_title(f"{facet}: {label}" if facet else label, fontsize=9)
            if bad.any():
                legend_outside(ax, where="below", ncol=1, fontsize=7)
        ok = np.array([bool(r["success"]) for r in sel])
        ax = axes[2]
        ax.scatter(x[ok], y[ok], c="tab:green", s=160, marker="s", label="all targets met")
        ax.scatter(x[~ok], y[~ok], c="tab:red", s=160, marker="s", label="a target missed")
        ax.set_title(f"{facet + ': ' if facet else ''}success: {ok.sum()} of {len(sel)} points", fontsize=9)
        legend_outside(ax)
        axes[0].set_ylabel("mass [kg]")
    for ax in grid[-1]:
        ax.set_xlabel("slope [deg] (car faces uphill when > 0)")
    return [finish(fig, Path(out_dir) / f"{name}_success.png",
                   f"{name}: closed-loop manoeuvre over slope and mass", dpi=100)]


OUTCOME_COLOURS = {"completed": "tab:green", "safe stop with fault": "tab:orange", "unsafe": "tab:red",
                   "failed": "black"}


def write_safety_map(rows, out_dir, name):
    """Closed-loop safety map over slope x mass, one panel per facet (another swept value, e.g. the
    idle-governor level): each point's outcome (completed / safe stop with fault / unsafe),
    labelled with its largest travel against a leg's direction [cm] and, for a safe stop, the
    ECU's fault code."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .. import sil

    if not rows or not {*MAP_AXES, "outcome"} <= set(rows[0]):
        return []
    groups = facets(rows)
    fig, axes = plt.subplots(1, len(groups), figsize=(6.4 * len(groups), 5.2), sharey=True, squeeze=False,
                             layout="constrained")
    for ax, (title, sel) in zip(axes[0], groups):
        for outcome, colour in OUTCOME_COLOURS.items():
            pts = [r for r in sel if r["outcome"] == outcome]
            if pts:
                ax.scatter([r["slope"] for r in pts], [r["mass"] for r in pts], c=colour, s=420, marker="s",
                           label=f"{outcome} ({len(pts)})")
        for r in sel:
            against = r.get("max_against_m", math.nan)
            label = f"{100 * against:.1f}" if isinstance(against, float) and math.isfinite(against) else "?"
            if r["outcome"] == sil.SAFE_STOP:
                label += f"\nF{int(r['fault'])}"
            ax.annotate(label, (r["slope"], r["mass"]), ha="center", va="center", fontsize=6.5)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("slope [deg] (car faces uphill when > 0)")
        legend_outside(ax, where="below", ncol=2, fontsize=7)
    axes[0][0].set_ylabel("mass [kg]")
    return [finish(fig, Path(out_dir) / f"{name}_safety.png",
                   f"{name}: outcome per point; labels: largest travel against a leg [cm] "
                   f"(limit {100 * sil.AGAINST_LIMIT_M:g}), F = fault code", dpi=100)]


def write_slot_map(rows, out_dir, name):
    """Map of a slot sweep: slope x mass in each panel, one panel per slot length (columns) and
    idle-governor level (rows); each point coloured by its outcome and labelled with its moves
    (completed) or its fault code / reason (safe stop, unsafe)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not rows or not {"slot.slope", "mass", "outcome"} <= set(rows[0]):
        return []
    lengths = sorted({r["slot.length"] for r in rows}) if "slot.length" in rows[0] else [None]
    governors = sorted({r["engine_idle_speed"] for r in rows}) if "engine_idle_speed" in rows[0] else [None]
    fig, axes = plt.subplots(len(governors), len(lengths), figsize=(3.6 * len(lengths) + 0.8, 3.2 * len(governors) + 1.0),
                             sharex=True, sharey=True, squeeze=False, constrained_layout=True)
    seen = set()
    for i, gov in enumerate(governors):
        for j, length in enumerate(lengths):
            ax = axes[i][j]
            sel = [r for r in rows if (gov is None or r["engine_idle_speed"] == gov)
                   and (length is None or r["slot.length"] == length)]
            for outcome, colour in OUTCOME_COLOURS.items():
                pts = [r for r in sel if r["outcome"] == outcome]
                if pts:
                    ax.scatter([r["slot.slope"] for r in pts], [r["mass"] for r in pts], c=colour, s=260, marker="s",
                               label=outcome if outcome not in seen else None)
                    seen.add(outcome)
            for r in sel:
                if r["outcome"] == "completed":
                    label = f"{int(r['moves'])}"
                elif r.get("reason", "").startswith("no path"):
                    label = "no\npath"
                elif r["outcome"] == "unsafe":
                    label = "\n".join(str(r.get("reason") or "?").split()[:2])   # "not held", "contact", ...
                else:
                    label = f"F{int(r['fault'])}" if isinstance(r.get("fault"), (int, float)) and r["fault"] == r["fault"] \
                        and r["fault"] else "?"
                ax.annotate(label, (r["slot.slope"], r["mass"]), ha="center", va="center", fontsize=6.5)
            head = "" if length is None else f"slot {length:.2f} m"
            gov_text = "" if gov is None else ("governor off" if gov == 0 else f"governor {gov:g} rpm")
            ax.set_title(", ".join(t for t in (head, gov_text) if t), fontsize=9)
            if i == len(governors) - 1:
                ax.set_xlabel("street slope [deg]")
            if j == 0:
                ax.set_ylabel("mass [kg]")
            ax.margins(0.15)
    fig.legend(loc="outside lower center", ncol=4, fontsize=8)
    return [finish(fig, Path(out_dir) / f"{name}_map.png",
                   f"{name}: outcome per point; labels: moves (completed), F = fault code (safe stop), the reason "
                   "(unsafe)", dpi=100)]
