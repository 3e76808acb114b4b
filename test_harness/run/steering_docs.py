"""The numbers and figures docs/steering.md and docs/model.md ("Planar motion") state about the
four planar scenarios, from the runs that produce them: `steering(out)` writes the text of
steering.md's part "The scenarios and what they show" (and copies its figures into docs/figures/),
`bind(out)` the sentence of model.md on the driveline's bind. `python -m test_harness.run.steering_docs`
prints both; tests/test_steering_scenarios.py checks that the pages state these numbers. (Shaped
as the generators of the docs script, `python -m test_harness docs`, to be registered there.)
"""
import shutil
import sys
import tempfile
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent.parent
MARKERS = {"steering": ("docs/steering.md", "## The scenarios and what they show\n\n", "\n## What the tests check"),
           "bind": ("docs/model.md", "model, not a bug: a car with a centre differential would not bind.\n\n",
                    "\n\n**Four wheel sensors.**")}


def _fill(text):
    return textwrap.fill(text, 100, break_on_hyphens=False)


def page_part(name):
    """The text of the page's part that generator `name` writes."""
    page, begin, end = MARKERS[name]
    text = (ROOT / page).read_text()
    return text.split(begin, 1)[1].split(end, 1)[0]


def _steering_runs(out):
    """The four scenarios of steering.md as `run` runs them (results and figures in `out`), and
    the full-lock scenario straight ahead without its brake (the creep a centre-differential-free
    driveline does not bind). Cached per output folder: two generators share them."""
    from dataclasses import replace

    from . import planar_figures, scenario, simulation

    key = str(out)
    if key not in _STEERING:
        fmu = simulation.ensure_fmu()
        runs = {}
        for name in ("turn_full_lock_flat", "tight_corner_braking", "park_across_slope", "s_turn_on_slope"):
            sc = scenario.load(name)
            runs[name] = simulation.simulate(sc, fmu)
            planar_figures.write(runs[name], sc, out)
        sc = scenario.load("turn_full_lock_flat")
        straight = dict(sc.inputs, steering_angle=([0.0], [0.0]), brake=([0.0], [0.0]))
        runs["straight"] = simulation.simulate(replace(sc, inputs=straight, stop_time=60.0), fmu)
        _STEERING[key] = runs
    return _STEERING[key]


_STEERING = {}


def _brake_time():
    """When turn_full_lock_flat applies its brake (its profile steps there)."""
    from . import scenario

    times, values = scenario.load("turn_full_lock_flat").inputs["brake"]
    return times[values.index(max(values))]


def _at(r, t):
    import numpy as np
    return r[min(int(np.searchsorted(r["time"], t - 1e-9)), len(r) - 1)]


def steering(out, figures=True):
    """steering.md: what the four planar scenarios show, their numbers (and, with `figures`, their
    figures copied into docs/figures/)."""
    import math

    import numpy as np

    from vehicle4wd.parameters import DEFAULTS

    runs = _steering_runs(out)
    L, t_w = DEFAULTS["cg_to_front_axle"] + DEFAULTS["cg_to_rear_axle"], DEFAULTS["track_width"]
    c = runs["turn_full_lock_flat"]
    a = np.column_stack([c["x_position"], c["y_position"], np.ones(len(c))])
    (cx, cy, k), *_ = np.linalg.lstsq(a, c["x_position"] ** 2 + c["y_position"] ** 2, rcond=None)
    radius, centre_y = math.sqrt(k + (cx / 2) ** 2 + (cy / 2) ** 2), cy / 2
    turn = int(np.argmax(c["yaw"] >= 360.0))
    closure = 1000 * math.hypot(c["x_position"][turn], c["y_position"][turn])
    outer = math.hypot(radius + t_w / 2, L)
    braked = _brake_time()
    before = _at(c, braked - 0.01)
    counts = {w: int(before[f"wheel_pulse_count_{w}"]) for w in ("fl", "fr", "rl", "rr")}
    straight_kmh = float(runs["straight"]["vehicle_speed_kmh"][-1])
    parts = [_fill(
        f"**`turn_full_lock_flat`**: full lock ({DEFAULTS['max_steering_angle']:g}°) from the start, flat ground, D, "
        f"throttle 0, the idle governor at 800 rpm; brake 0.5 at {braked:g} s. The rear-axle centre runs on a circle "
        f"of {radius:.3f} m about (0, {centre_y:.3f} m), L / tan 35° to the millimetre, and after one full turn (at "
        f"{c['time'][turn]:.1f} s) it is back within {closure:.0f} mm of where it started. The outer front wheel runs "
        f"on {outer:.2f} m: an {2 * outer:.1f} m turning circle, a mid-size SUV's. The car creeps up to "
        f"{before['vehicle_speed']:.2f} m/s ({before['vehicle_speed_kmh']:.1f} km/h) after {braked:g} s, against "
        f"{straight_kmh:.1f} km/h straight ahead on the same engine: the driveline binds (below). Its wheel-pulse "
        f"counts after {braked:g} s ({before['yaw']:.1f}° of heading): FL {counts['fl']}, FR {counts['fr']}, RL "
        f"{counts['rl']}, RR {counts['rr']}, each axle's mean {int(before['wheel_pulse_count'])} = "
        "`wheel_pulse_count`; the right wheels, outside, count more. When the brake stops the car the wind-up stays "
        f"in the tires: held, the front ones still pull back with {c['tire_force_front'][-1] / 1e3:.2f} kN, the rear "
        f"ones push with {c['tire_force_rear'][-1] / 1e3:+.2f} kN."),
        "![full lock on flat ground: top view](figures/turn_full_lock_flat_top_view.png)"]
    c = runs["tight_corner_braking"]
    held = c[c["time"] >= 1.0]
    straight, locked = _at(c, 4.99), c[-1]
    peak = int(np.argmin(c["tire_force_front"]))
    parts += [_fill(
        "**`tight_corner_braking`**: the driveline without a centre differential binds in a tight turn. Flat ground, "
        f"D, the governor at 800 rpm, the speed held at 0.8 m/s ({held['vehicle_speed'].min():.2f}–"
        f"{held['vehicle_speed'].max():.2f} m/s) while the steering sweeps from 0 to full lock at 1°/s. Creeping at "
        f"0.8 m/s takes a brake on this car (its idle creep straight ahead is {straight_kmh:.1f} km/h), so the "
        "scenario drags the brake as a parking controller would, with a profile chosen (by running the scenario) to "
        "hold the speed. Straight ahead the four tires carry almost nothing and the brake absorbs the "
        f"{-straight['brake_torque']:.0f} N·m the torque converter pushes into the wheels. As the angle grows the "
        f"front axle, on the larger circle, is dragged ({c['tire_force_front'][peak] / 1e3:.2f} kN per tire at its "
        f"peak near {c['steering_angle_measured'][peak]:.0f}°, {locked['tire_force_front'] / 1e3:.2f} kN at full "
        f"lock) and the rear one pushes (up to {c['tire_force_rear'].max() / 1e3:+.1f} kN): their difference does "
        "the brake's work, and at full lock the brake is released entirely. The engine on its governor delivers the "
        f"same torque throughout ({held['engine_torque'].mean():.1f} N·m at {held['engine_speed'].mean():.0f} rpm): "
        "at a held speed the converter drives the wheels with the same torque, whatever absorbs it. (Held at "
        "3 km/h by a throttle and brake law, the engine gives more torque at full lock than straight ahead: "
        "`tests/test_planar.py`.) This is the model, not a bug: a car with a centre differential would not bind "
        "([model.md](model.md#planar-motion-steering-pose-yaw-four-wheel-sensors))."),
        "![tight-corner braking: tire forces and torques against the steering angle]"
        "(figures/tight_corner_braking_cornering.png)"]
    c = runs["park_across_slope"]
    parts += [_fill(
        "**`park_across_slope`**: heading 90° on a 15° slope (facing across the fall line, uphill on the right), N, "
        "no brake, 10 s. The grade along the car is 0 (`pitch` 0), so nothing pushes it along its axis: it stays put "
        f"(|position| at most {1e9 * np.abs(c['position']).max():.0f} nm). Gravity acts across the car, where the "
        "tires hold it without slipping (the kinematic model has no lateral slip): the lateral accelerometer reads "
        f"−g·sin 15° = {c['lateral_acceleration_measured'][-1]:.3f} m/s², the longitudinal one 0. Facing downhill "
        "(`initial_yaw` 180°) the same car rolls forward; facing uphill (0°) it rolls back, as in the parking "
        "scenarios of [parking.md](parking.md)."),
        "![parked across a 15 degree slope](figures/park_across_slope_planar.png)"]
    c = runs["s_turn_on_slope"]
    moving = c[c["time"] > 1.5]
    down, up = c[int(np.argmin(c["pitch"]))], c[int(np.argmax(c["pitch"]))]
    lateral = np.max(np.abs(c["vehicle_speed"] * np.radians(c["yaw_rate"])))
    parts += [_fill(
        f"**`s_turn_on_slope`**: from heading 90° on 15°, D, about 1 m/s ({moving['vehicle_speed'].min():.2f}–"
        f"{moving['vehicle_speed'].max():.2f} m/s after the start), the steering goes +20° (left), then −20°, then "
        f"straight. The heading swings from 90° to {c['yaw'].max():.1f}° (the car turns towards downhill) and back "
        f"to {c['yaw'].min():.1f}° (towards uphill), and the pitch follows it, asin(sin 15°·cos ψ): from 0 to "
        f"{c['pitch'].min():.1f}° and up to {c['pitch'].max():+.1f}°. The pedals are a profile chosen to hold the "
        f"speed: pointing downhill the brake holds back the car ({-down['brake_torque']:.0f} N·m at the steepest), "
        f"pointing uphill the throttle opens ({up['throttle_effective']:.2f}). The longitudinal accelerometer reads "
        f"the grade along the car, g·sin(pitch) ({down['acceleration_measured']:.2f} and "
        f"{up['acceleration_measured']:+.2f} m/s² at the two extremes); the lateral one the cross-slope component "
        f"and the small centripetal part (V·dψ/dt ≤ {lateral:.2f} m/s², far inside the model's validity)."),
        "![S-turn on 15 degrees: top view](figures/s_turn_on_slope_top_view.png)\n"
        "![S-turn on 15 degrees: steering, heading and pitch](figures/s_turn_on_slope_planar.png)"]
    for name in ("turn_full_lock_flat_top_view", "tight_corner_braking_cornering", "park_across_slope_planar",
                 "s_turn_on_slope_top_view", "s_turn_on_slope_planar") if figures else ():
        shutil.copy(Path(out) / f"{name}.png", ROOT / "docs" / "figures" / f"{name}.png")
    intro = ("The numbers below come from the runs, with the defaults (`python -m test_harness.run.steering_docs` "
             "prints this text again).")
    return "\n\n".join([_fill(intro), *parts]) + "\n"


def bind(out):
    """model.md: the numbers of the driveline's bind at full lock (turn_full_lock_flat, tight_corner_braking)."""
    runs = _steering_runs(out)
    c = runs["turn_full_lock_flat"]
    before = _at(c, _brake_time() - 0.01)
    brake = -_at(runs["tight_corner_braking"], 4.99)["brake_torque"]
    return _fill(
        "With the defaults, at full lock and creeping on the idle governor (800 rpm) on flat ground, the front tires "
        f"are dragged at {before['tire_force_front'] / 1e3:.2f} kN each, the rear ones push at "
        f"{before['tire_force_rear'] / 1e3:+.2f} kN, and the car creeps at {before['vehicle_speed']:.2f} m/s; "
        f"straight ahead the same engine creeps it to {runs['straight']['vehicle_speed_kmh'][-1]:.1f} km/h. Held at "
        f"0.8 m/s, the binding at full lock absorbs what a {brake:.0f} N·m brake absorbs straight ahead (scenarios "
        "`turn_full_lock_flat` and `tight_corner_braking`, [steering.md](steering.md)).") + "\n"


def main(out=None):
    with tempfile.TemporaryDirectory(prefix="vehicle4wd_steering_docs_") as tmp:
        for name, generate in (("steering", steering), ("bind", bind)):
            print(f"--- {MARKERS[name][0]} [{name}]\n{generate(out or tmp)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
