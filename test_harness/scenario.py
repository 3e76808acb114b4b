"""Scenario files: start values plus piecewise-linear input profiles (TOML, human-editable)."""
from dataclasses import dataclass, field, replace
from pathlib import Path
import tomllib

import numpy as np

from vehicle4wd.parameters import DEFAULTS

SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"
INPUT_NAMES = ("slope", "wind_speed", "throttle")


@dataclass
class Scenario:
    name: str
    description: str
    stop_time: float
    output_interval: float
    start_values: dict
    inputs: dict                       # name -> (times, values)
    paper: dict = field(default_factory=dict)

    def with_values(self, **values):
        """A copy with start values changed; a value for an input replaces its profile by a constant."""
        check_names(values, f"scenario {self.name}")
        inputs, start = dict(self.inputs), dict(self.start_values)
        for name, value in values.items():
            if name in INPUT_NAMES:
                inputs[name] = ([0.0, self.stop_time], [value, value])
            else:
                start[name] = value
        return replace(self, start_values=start, inputs=inputs)

    def input_signals(self):
        """fmpy input: a structured array (time, slope, wind_speed, throttle) on the union of the
        profiles' break points; fmpy interpolates linearly between rows. An input without a
        profile is held at the FMU's start value."""
        profiles = {n: self.inputs.get(n, ([0.0], [DEFAULTS[n]])) for n in INPUT_NAMES}
        times = np.unique(np.concatenate([np.asarray(t, float) for t, _ in profiles.values()]
                                         + [np.array([0.0, self.stop_time])]))
        signals = np.zeros(len(times), dtype=[("time", float)] + [(n, float) for n in INPUT_NAMES])
        signals["time"] = times
        for name, (t, v) in profiles.items():
            signals[name] = np.interp(times, t, v)
        return signals


def check_names(values, where):
    """fmpy ignores unknown start values when it does not validate: refuse them here."""
    unknown = sorted(set(values) - set(DEFAULTS))
    if unknown:
        raise ValueError(f"{where}: no FMU parameter or input named {', '.join(map(repr, unknown))}")


def load(name_or_path):
    """A scenario by name (test_harness/scenarios/NAME.toml) or by path."""
    path = Path(name_or_path)
    if not path.suffix:
        path = SCENARIO_DIR / f"{name_or_path}.toml"
    if not path.exists():
        known = ", ".join(sorted(p.stem for p in SCENARIO_DIR.glob("*.toml")))
        raise FileNotFoundError(f"no scenario {name_or_path!r} (known: {known})")
    data = tomllib.loads(path.read_text())
    inputs = {}
    for name, profile in data.get("inputs", {}).items():
        if name not in INPUT_NAMES:
            raise ValueError(f"{path}: unknown input {name!r}; inputs are {INPUT_NAMES}")
        t, v = list(map(float, profile["time"])), list(map(float, profile["value"]))
        if len(t) != len(v) or not t or any(b < a for a, b in zip(t, t[1:])):
            raise ValueError(f"{path}: input {name!r} needs equally long, non-decreasing time/value lists")
        inputs[name] = (t, v)
    check_names(data.get("start_values", {}), str(path))
    return Scenario(name=path.stem, description=data.get("description", ""),
                    stop_time=float(data["stop_time"]), output_interval=float(data["output_interval"]),
                    start_values=dict(data.get("start_values", {})), inputs=inputs,
                    paper=dict(data.get("paper", {})))
