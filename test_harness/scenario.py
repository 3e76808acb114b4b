"""Scenario files: start values plus piecewise-linear input profiles (TOML, human-editable)."""
from dataclasses import dataclass, field, replace
from pathlib import Path
import tomllib

import numpy as np

from vehicle4wd.parameters import BY_NAME, DEFAULTS, INPUT_NAMES, REAL

SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"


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

    @property
    def parking(self):
        """The scenario uses the parking extension (MODEL_SPEC §10): brake or gear profiles."""
        return bool({"brake", "gear"} & set(self.inputs))

    def input_signals(self):
        """fmpy input: a structured array (time, one column per FMU input) on the union of the
        profiles' break points. An input without a profile is held at the FMU's start value.

        Real inputs are piecewise linear; a time listed twice in a profile is a step (its first
        value before, its last after). Integer inputs (gear) are piecewise constant: a value holds
        from its time on. A step becomes two rows at the same time (left and right limits), which
        fmpy treats as an event: it applies the new value from that communication point on."""
        profiles = {n: [np.asarray(x, float) for x in self.inputs.get(n, ([0.0], [DEFAULTS[n]]))]
                    for n in INPUT_NAMES}
        times = np.unique(np.concatenate([t for t, _ in profiles.values()] + [np.array([0.0, self.stop_time])]))
        steps = {float(x) for n, (t, v) in profiles.items() for x in _step_times(t, v, BY_NAME[n].type == REAL)}
        rows = [r for x in times for r in ([(x, False), (x, True)] if float(x) in steps else [(x, True)])]
        dtype = [("time", float)] + [(n, float if BY_NAME[n].type == REAL else np.int32) for n in INPUT_NAMES]
        signals = np.zeros(len(rows), dtype=dtype)
        signals["time"] = [x for x, _ in rows]
        for name, (t, v) in profiles.items():
            sample = _linear if BY_NAME[name].type == REAL else _held
            signals[name] = [sample(t, v, x, right) for x, right in rows]
        return signals


def _step_times(t, v, linear):
    """Times where a profile jumps: repeated times (linear) or value changes (held)."""
    if linear:
        return [a for a, b, va, vb in zip(t, t[1:], v, v[1:]) if a == b and va != vb]
    return [b for b, va, vb in zip(t[1:], v, v[1:]) if va != vb]


def _linear(t, v, x, right):
    """Piecewise-linear profile at x, its right (after a step) or left limit."""
    j = int(np.searchsorted(t, x, side="right" if right else "left"))
    if j == 0 or j == len(t):
        return v[0] if j == 0 else v[-1]
    return v[j - 1] + (v[j] - v[j - 1]) * (x - t[j - 1]) / (t[j] - t[j - 1])


def _held(t, v, x, right):
    """Piecewise-constant profile at x (each value holds from its time on), right or left limit."""
    j = int(np.searchsorted(t, x, side="right" if right else "left"))
    return v[max(j - 1, 0)]


def check_names(values, where):
    """fmpy ignores unknown start values when it does not validate: refuse them here."""
    unknown = sorted(set(values) - set(DEFAULTS))
    if unknown:
        raise ValueError(f"{where}: no FMU parameter or input named {', '.join(map(repr, unknown))}")


def find_toml(name_or_path, folder, what):
    """(path, data) of a TOML file given by name (FOLDER/NAME.toml) or by path; a missing one is
    a FileNotFoundError naming the known ones."""
    path = Path(name_or_path)
    if not path.suffix:
        path = folder / f"{name_or_path}.toml"
    if not path.exists():
        known = ", ".join(sorted(p.stem for p in folder.glob("*.toml")))
        raise FileNotFoundError(f"no {what} {name_or_path!r} (known: {known})")
    return path, tomllib.loads(path.read_text())


def load(name_or_path):
    """A scenario by name (test_harness/scenarios/NAME.toml) or by path."""
    path, data = find_toml(name_or_path, SCENARIO_DIR, "scenario")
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
