"""The scenarios of docs/steering.md, run as `python -m test_harness run NAME` runs them (the
command line, the pythonfmu FMU built from this checkout), and what their results and figures
must show: physical facts of the kinematic single track on the sloped plane (docs/model.md,
"Planar motion"), checked against the geometry, not against recorded numbers."""
import math

import matplotlib.image
import numpy as np
import pytest

from test_harness import cli
from test_harness.run import planar_figures, results, scenario, top_view
from vehicle4wd.parameters import DEFAULTS

G = 9.81
L = DEFAULTS["cg_to_front_axle"] + DEFAULTS["cg_to_rear_axle"]
FIGURES = {"turn_full_lock_flat": ("top_view", "planar"), "tight_corner_braking": ("top_view", "planar", "cornering"),
           "park_across_slope": ("top_view", "planar"), "s_turn_on_slope": ("top_view", "planar")}


@pytest.fixture(scope="module")
def runs(pythonfmu_fmu, tmp_path_factory):
    """Every scenario of docs/steering.md through the command line: {name: (columns, out dir, printed)}."""
    out = tmp_path_factory.mktemp("steering")
    done = {}
    for name in FIGURES:
        import contextlib
        import io

        text = io.StringIO()
        with contextlib.redirect_stdout(text):
            assert cli.main(["run", name, "--fmu", str(pythonfmu_fmu), "--out", str(out)]) == 0
        done[name] = (results.read_csv(out / f"{name}.csv")[0], out, text.getvalue())
    return done


@pytest.mark.parametrize("name", FIGURES)
def test_run_writes_the_planar_figures_and_summary(runs, name):
    columns, out, printed = runs[name]
    assert planar_figures.applies(scenario.load(name))
    for kind in FIGURES[name]:
        image = matplotlib.image.imread(out / f"{name}_{kind}.png")
        assert image.shape[0] > 500 and image.shape[1] > 700 and np.ptp(image) > 0.5, kind
    assert not (out / f"{name}_cornering.png").exists() or "cornering" in FIGURES[name]
    assert "pose at the end" in printed and f"wrote {out / f'{name}_top_view.png'}" in printed
    assert not columns["kinematic_limit"].any()                 # every scenario inside the model's validity


def _circle_fit(x, y):
    """Centre and radius of the least-squares circle through the points (Kasa's algebraic fit)."""
    a = np.column_stack([x, y, np.ones_like(x)])
    (cx, cy, c), *_ = np.linalg.lstsq(a, x * x + y * y, rcond=None)
    cx, cy = cx / 2.0, cy / 2.0
    return cx, cy, math.sqrt(c + cx * cx + cy * cy)


def test_full_lock_circle_has_the_kinematic_radius_and_closes(runs):
    """At full lock the rear-axle centre runs on R = L / tan(35 deg) = 4.28 m about (0, R); after
    each full turn it is back where it started; the car creeps at walking pace."""
    c, _, _ = runs["turn_full_lock_flat"]
    R = L / math.tan(math.radians(DEFAULTS["max_steering_angle"]))
    assert R == pytest.approx(4.28, abs=0.005)
    cx, cy, radius = _circle_fit(c["x_position"], c["y_position"])
    assert radius == pytest.approx(R, abs=1e-3) and abs(cx) < 1e-3 and cy == pytest.approx(R, abs=1e-3)
    distance = np.hypot(c["x_position"], c["y_position"] - R)
    assert np.max(np.abs(distance - R)) < 1e-3
    assert c["yaw"][-1] > 360.0                                  # more than one turn, to the left
    turn = np.argmax(c["yaw"] >= 360.0)
    assert math.hypot(c["x_position"][turn], c["y_position"][turn]) < 0.01
    moving = c["vehicle_speed_kmh"][(c["time"] > 5.0) & (c["time"] < 35.0)]
    assert 1.0 < moving.min() and moving.max() < 7.0            # walking pace
    # the outer front wheel of the top view runs on sqrt((R + t/2)^2 + L^2) = 5.90 m
    tracks = top_view.wheel_centres(c["x_position"], c["y_position"], c["yaw"], top_view.dimensions())
    outer = np.hypot(tracks["FR"][:, 0], tracks["FR"][:, 1] - R)
    assert np.max(np.abs(outer - math.hypot(R + DEFAULTS["track_width"] / 2.0, L))) < 1e-3
    assert math.hypot(R + DEFAULTS["track_width"] / 2.0, L) == pytest.approx(5.90, abs=0.005)


def test_tight_corner_braking_binds_the_driveline(runs):
    """At a held creep speed the steering sweeps to full lock: the front tires go from ~0 to being
    dragged, the rear ones push, and the binding takes over the brake's work. With the engine on its
    governor and the car at the same speed, the converter drives the wheels with the same torque
    throughout: what the brake absorbed straight ahead, the tires' wind-up absorbs at full lock
    (r n (F_xf + F_xr)), within the small difference of speed."""
    c, _, _ = runs["tight_corner_braking"]
    t = c["time"]
    straight, locked = (t > 4.0) & (t <= 5.0), t >= 40.1
    assert np.all(c["steering_angle_measured"][locked] == pytest.approx(35.0))
    sweep = t >= 1.0
    assert np.all(np.abs(c["vehicle_speed"][sweep] - 0.8) < 0.05)          # held at 0.8 m/s
    assert np.max(np.abs(c["tire_force_front"][straight])) < 100.0 and np.max(np.abs(c["tire_force_rear"][straight])) < 100.0
    front, rear = c["tire_force_front"][locked][-1], c["tire_force_rear"][locked][-1]
    assert front < -2000.0 and rear > 3000.0                                 # dragged, pushing
    assert np.all(np.diff(c["tire_force_rear"][(t > 5.5) & (t < 30.0)]) > 0.0)   # the bind grows with the angle
    brake_straight, brake_locked = c["brake_torque"][straight][-1], c["brake_torque"][locked][-1]
    assert brake_straight < -500.0 and brake_locked == 0.0
    r, n = DEFAULTS["wheel_radius"], DEFAULTS["wheels_per_axle"]
    bind = r * n * (front + rear) - r * n * (c["tire_force_front"][straight][-1] + c["tire_force_rear"][straight][-1])
    assert bind == pytest.approx(-brake_straight, rel=0.1)
    torque = c["engine_torque"][sweep]
    assert np.ptp(torque) < 0.01 * np.mean(torque)                           # the governor's engine, unchanged
    assert planar_figures.is_sweep(c["steering_angle_measured"])


def test_parked_across_the_slope_does_not_roll(runs):
    """Heading 90 deg on 15 deg, N, no brake: the grade along the car is 0, so it stays put; the
    accelerometers read the slope's two components in the car's axes: 0 and -g sin(15 deg)."""
    c, _, _ = runs["park_across_slope"]
    assert np.max(np.abs(c["pitch"])) < 1e-9
    assert np.max(np.abs(c["position"])) < 1e-6 and np.max(np.abs(c["vehicle_speed"])) < 1e-6
    assert np.all(c["yaw"] == 90.0) and np.max(np.hypot(c["x_position"], c["y_position"])) < 1e-6
    # (the body sits on the tire carcasses, still to the integrator's tolerance: micro-m/s2)
    assert np.max(np.abs(c["acceleration_measured"])) < 1e-4
    assert np.max(np.abs(c["lateral_acceleration_measured"] + G * math.sin(math.radians(15.0)))) < 1e-4


def test_s_turn_pitch_follows_the_heading(runs):
    """On the plane the grade along the car is asin(sin(beta) cos(psi)) at every instant; the
    S-turn takes the heading to both sides of the fall-line normal, so the car points downhill,
    then uphill (pitch of both signs). The longitudinal accelerometer reads that grade (with the
    CG's centripetal term -b psi'^2); holding the speed takes the brake where the car points
    downhill and more throttle where it climbs."""
    c, _, _ = runs["s_turn_on_slope"]
    beta = math.radians(15.0)
    expected = np.degrees(np.arcsin(math.sin(beta) * np.cos(np.radians(c["yaw"]))))
    assert np.max(np.abs(c["pitch"] - expected)) < 1e-9
    assert c["pitch"].min() < -5.0 and c["pitch"].max() > 5.0
    assert c["yaw"].max() > 120.0 and c["yaw"].min() < 60.0
    assert np.max(np.abs(c["y_position"])) > 15.0                # it travelled across the slope
    b = DEFAULTS["cg_to_rear_axle"]
    grade = c["acceleration"] - b * np.radians(c["yaw_rate"]) ** 2 + G * np.sin(np.radians(c["pitch"]))
    assert np.max(np.abs(c["acceleration_measured"] - grade)) < 1e-9
    down, up = np.argmin(c["pitch"]), np.argmax(c["pitch"])
    assert c["brake_torque"][down] < -100.0 and c["brake_torque"][up] == 0.0
    assert c["throttle_effective"][up] > c["throttle_effective"][down]
    moving = c["time"] > 1.5
    assert np.all(np.abs(c["vehicle_speed"][moving] - 1.0) < 0.15)         # about 1 m/s throughout


@pytest.fixture(scope="module")
def docs_out(tmp_path_factory):
    return tmp_path_factory.mktemp("steering_docs")       # one folder: both parts share the runs


@pytest.mark.parametrize("name", ["steering", "bind"])
def test_pages_state_the_numbers_of_the_runs(name, docs_out):
    """docs/steering.md's scenario part and docs/model.md's sentence on the bind are the text the
    runs give (test_harness/run/steering_docs.py), to the last digit."""
    from test_harness.run import steering_docs

    generated = steering_docs.steering(docs_out, figures=False) if name == "steering" else steering_docs.bind(docs_out)
    assert steering_docs.page_part(name).strip() == generated.strip(), \
        "run python -m test_harness.run.steering_docs and paste its text into the page"
