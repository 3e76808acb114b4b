"""The top-view figure (test_harness/run/top_view.py) on synthetic kinematic paths, independent of the
plant: the wheels' tracks where the geometry puts them, outlines that never overlap, and a figure
that reads at a glance (equal axes in metres, labelled, its title inside the canvas, the legend
beside the drawing, not over it)."""
import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from test_harness.run import top_view  # noqa: E402

CAR = {"cg_to_front_axle": 1.4, "cg_to_rear_axle": 1.6, "track_width": 1.6, "wheel_radius": 0.4064}


def kinematic(delta_deg, speed=0.9, stop_time=30.0, n=1501, yaw0=0.0, L=3.0):
    """The rear-axle centre of a kinematic single track: dX = V cos psi, dY = V sin psi,
    dpsi = V tan(delta) / L, integrated in closed form for a steering profile delta(t)."""
    t = np.linspace(0.0, stop_time, n)
    delta = np.broadcast_to(np.asarray(delta_deg(t) if callable(delta_deg) else delta_deg, float), t.shape)
    rate = speed * np.tan(np.radians(delta)) / L
    psi = math.radians(yaw0) + np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(t))])
    # position by the trapezoidal rule on a fine grid (the test's own integration)
    x = np.concatenate([[0.0], np.cumsum(0.5 * speed * (np.cos(psi[1:]) + np.cos(psi[:-1])) * np.diff(t))])
    y = np.concatenate([[0.0], np.cumsum(0.5 * speed * (np.sin(psi[1:]) + np.sin(psi[:-1])) * np.diff(t))])
    return {"time": t, "x_position": x, "y_position": y, "yaw": np.degrees(psi),
            "steering_angle_measured": np.array(delta), "slope": np.full(n, 15.0)}


def test_dimensions_follow_the_vehicle():
    d = top_view.dimensions(CAR)
    assert d["wheelbase"] == pytest.approx(3.0) and d["track"] == 1.6
    assert d["length"] == pytest.approx(3.0 + 4 * 0.4064) and d["width"] == pytest.approx(1.6 + 0.75 * 0.4064)
    longer = top_view.dimensions({**CAR, "cg_to_front_axle": 2.0})
    assert longer["length"] - d["length"] == pytest.approx(0.6)


def test_wheel_tracks_of_a_circle_lie_on_the_geometric_radii():
    """Full lock: the rear-axle centre on R = L / tan(delta); the rear wheels on R -+ t/2, the
    front ones on sqrt((R -+ t/2)^2 + L^2), all about the same centre (0, R)."""
    run = kinematic(35.0)
    R = 3.0 / math.tan(math.radians(35.0))
    tracks = top_view.wheel_centres(run["x_position"], run["y_position"], run["yaw"], top_view.dimensions(CAR))
    expected = {"RL": R - 0.8, "RR": R + 0.8, "FL": math.hypot(R - 0.8, 3.0), "FR": math.hypot(R + 0.8, 3.0)}
    for key, radius in expected.items():
        distance = np.hypot(tracks[key][:, 0], tracks[key][:, 1] - R)
        assert np.max(np.abs(distance - radius)) < 1e-4, key
    assert expected["FR"] == pytest.approx(5.90, abs=0.01)          # the outer front wheel's turning radius


def test_outline_is_the_cars_footprint_at_its_pose():
    d = top_view.dimensions(CAR)
    corners = top_view.outline(2.0, 1.0, 90.0, d)                  # facing +Y from the rear-axle centre (2, 1)
    assert corners[:, 1].min() == pytest.approx(1.0 - d["rear_overhang"])
    assert corners[:, 1].max() == pytest.approx(1.0 + d["length"] - d["rear_overhang"])
    assert np.ptp(corners[:, 0]) == pytest.approx(d["width"])
    # the chamfered corners are at the front: the outline is narrower at its front end
    front = corners[corners[:, 1] > corners[:, 1].max() - 1e-9]
    assert np.ptp(front[:, 0]) < d["width"]


@pytest.mark.parametrize("case", ["circle", "s_turn", "straight", "at_rest"])
def test_instants_never_overlap(case):
    d = top_view.dimensions(CAR)
    runs = {"circle": kinematic(35.0, stop_time=3.0 * 2 * math.pi * 4.28 / 0.9 / 3.0),
            "s_turn": kinematic(lambda t: 30.0 * np.sin(2 * math.pi * t / 20.0), stop_time=20.0),
            "straight": kinematic(0.0, stop_time=12.0),
            "at_rest": kinematic(0.0, speed=0.0, yaw0=90.0)}
    run = runs[case]
    shown = top_view.instants(run["x_position"], run["y_position"], run["yaw"], d)
    shapes = [top_view.outline(run["x_position"][j], run["y_position"][j], run["yaw"][j], d) for j in shown]
    for i in range(len(shapes)):
        for j in range(i):
            assert not top_view._overlap(shapes[i], shapes[j]), (case, shown)
    assert 1 <= len(shown) <= top_view.MAX_OUTLINES
    assert shown[0] == 0
    if case == "at_rest":
        assert shown == [0]
    else:
        assert len(shown) >= 2


def test_overlap_test_against_known_cases():
    square = np.array([(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)])
    assert top_view._overlap(square, square + 0.5)
    assert not top_view._overlap(square, square + (1.5, 0.0))
    diamond = np.array([(0.0, -1.0), (1.0, 0.0), (0.0, 1.0), (-1.0, 0.0)]) + (2.05, 0.5)   # apart along a diagonal
    assert not top_view._overlap(square, diamond)
    assert top_view._overlap(square, diamond - (0.2, 0.0))


def test_figure_reads_at_a_glance(tmp_path):
    run = kinematic(lambda t: 30.0 * np.sin(2 * math.pi * t / 20.0), stop_time=20.0)
    path = top_view.write(run, "s_turn", tmp_path, values=CAR, description="a steering profile on 15 deg " * 5)
    assert path.name == "s_turn_top_view.png" and path.stat().st_size > 20000
    # the same figure, inspected through its artists
    fig = top_view.figure(run, "s_turn", values=CAR, description="a steering profile on 15 deg " * 5)
    (ax,) = fig.axes
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    assert ax.get_aspect() == 1.0                                        # equal axes
    assert "[m]" in ax.get_xlabel() and "[m]" in ax.get_ylabel()
    assert ax.get_title().startswith("s_turn: top view") and "slope 15°" in ax.get_title()
    labels = [line.get_label() for line in ax.get_lines()]
    assert sum("wheel track" in label for label in labels) == 4 and any("rear-axle" in label for label in labels)
    shown = top_view.instants(run["x_position"], run["y_position"], run["yaw"], top_view.dimensions(CAR))
    bodies = [p for p in ax.patches if p.get_facecolor()[:3] != (0.0, 0.0, 0.0)]      # wheels are black
    assert len(bodies) == len(shown) >= 2 and len(ax.patches) == 5 * len(shown)
    assert len([t for t in ax.texts if t.get_text().endswith(" s")]) == len(shown)
    (legend,) = fig.legends
    assert "uphill" in legend.get_title().get_text()
    # every piece of text inside the canvas (title, labels, ticks, legend), the legend beside the drawing
    canvas = fig.bbox
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    ticks = [t for t in ax.get_xticklabels() if x0 <= t.get_position()[0] <= x1] + \
            [t for t in ax.get_yticklabels() if y0 <= t.get_position()[1] <= y1]                 # the drawn ones
    assert len(ticks) >= 6
    texts = [ax.title, ax.xaxis.label, ax.yaxis.label, *ticks]
    for artist in [*texts, legend]:
        box = artist.get_window_extent(renderer)
        if box.width > 0:
            assert canvas.x0 - 0.5 <= box.x0 and box.x1 <= canvas.x1 + 0.5, artist
            assert canvas.y0 - 0.5 <= box.y0 and box.y1 <= canvas.y1 + 0.5, artist
    assert not legend.get_window_extent(renderer).overlaps(ax.get_window_extent(renderer))
    assert not ax.title.get_window_extent(renderer).overlaps(ax.get_window_extent(renderer))
    # everything drawn lies inside the axes' limits
    for p in ax.patches:
        xy = p.get_xy()
        assert xy[:, 0].min() >= x0 and xy[:, 0].max() <= x1 and xy[:, 1].min() >= y0 and xy[:, 1].max() <= y1
    plt.close(fig)


def test_has_pose():
    assert top_view.has_pose(kinematic(0.0, n=11))
    assert not top_view.has_pose({"time": np.zeros(3), "position": np.zeros(3)})
    assert top_view.turns(kinematic(35.0, n=11)) and not top_view.turns(kinematic(0.0, n=11))


def test_plot_command_draws_the_top_view_of_a_csv_with_the_pose(tmp_path, capsys):
    from test_harness import cli
    from test_harness.run import results

    run = kinematic(35.0, n=301)
    csv = results.write_csv({k: v for k, v in run.items()}, tmp_path / "circle.csv")
    straight = results.write_csv({"time": run["time"], "vehicle_speed": np.zeros(301)}, tmp_path / "line.csv")
    assert cli.main(["plot", str(csv), "--vars", "yaw", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "circle_top_view.png").stat().st_size > 20000
    assert f"wrote {tmp_path / 'circle_top_view.png'}" in capsys.readouterr().out
    assert cli.main(["plot", str(straight), "--out", str(tmp_path)]) == 0
    assert not (tmp_path / "line_top_view.png").exists()
    assert cli.main(["plot", str(csv), "--scenario", "no_such_scenario", "--out", str(tmp_path)]) == 2
