"""Scenario files: start values plus input profiles (TOML, human-editable).

    description = "..."
    stop_time = 10.0              # s, > 0 (required)
    output_interval = 0.01        # s, the communication step, > 0 (default 0.01)
    [start_values]                # any FMU parameter by name, in its FMU unit, of its type
    mass = 1500.0
    [inputs.throttle]             # any FMU input: time points [s] and values
    time = [0.0, 2.0, 2.0]
    value = [0.4, 0.4, 0.0]
    [paper]                       # optional: outputs the paper reports at the end of the run
    vehicle_speed_kmh = 16.0
    [paper_figures]               # optional: the paper's figures a run reproduces (figure titles)
    outputs = "Fig. 5"            # kinds: inputs, outputs, normal_forces

Every input of the variable table may have a profile; its type decides its shape: Real inputs are
piecewise linear (a time listed twice is a step), Integer and Boolean inputs piecewise constant
(each value holds from its time on; true/false for a Boolean). Every key and value is checked
(vehicle4wd_build.files): an unknown key or section is refused with the nearest valid name.
"""
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from vehicle4wd.parameters import BY_NAME, DEFAULTS, INPUT_NAMES, OUTPUTS, PARAMETERS, REAL
from vehicle4wd_build.files import FileError, check_keys, find_toml, nearest, number, text, typed_value  # noqa: F401

SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"
SCENARIO_KEYS = ("description", "stop_time", "output_interval", "start_values", "inputs", "paper", "paper_figures")
FIGURE_KINDS = ("inputs", "outputs", "normal_forces")
DEFAULT_OUTPUT_INTERVAL = 0.01
PARAMETER_NAMES = tuple(v.name for v in PARAMETERS)
OUTPUT_NAMES = tuple(v.name for v in OUTPUTS)


@dataclass
class Scenario:
    name: str
    description: str
    stop_time: float
    output_interval: float
    start_values: dict
    inputs: dict                       # name -> (times, values)
    paper: dict = field(default_factory=dict)            # output name -> the paper's value at the end
    paper_figures: dict = field(default_factory=dict)    # figure kind -> the paper's figure it reproduces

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
        """The scenario uses the parking extension (docs/model.md, "Parking"): brake or gear profiles."""
        return bool({"brake", "gear"} & set(self.inputs))

    def input_signals(self):
        """fmpy input: a structured array (time, one column per FMU input) on the union of the
        profiles' break points. An input without a profile is held at the FMU's start value.

        Real inputs are piecewise linear; a time listed twice in a profile is a step (its first
        value before, its last after). Integer and Boolean inputs are piecewise constant: a value
        holds from its time on. A step becomes two rows at the same time (left and right limits), which
        fmpy treats as an event: it applies the new value from that communication point on."""
        profiles = {n: [np.asarray(x, float) for x in self.inputs.get(n, ([0.0], [DEFAULTS[n]]))]
                    for n in INPUT_NAMES}
        times = np.unique(np.concatenate([t for t, _ in profiles.values()] + [np.array([0.0, self.stop_time])]))
        steps = {float(x) for n, (t, v) in profiles.items() for x in _step_times(t, v, BY_NAME[n].type == REAL)}
        rows = [r for x in times for r in ([(x, False), (x, True)] if float(x) in steps else [(x, True)])]
        dtype = [("time", float)] + [(n, _DTYPES[BY_NAME[n].type]) for n in INPUT_NAMES]
        signals = np.zeros(len(rows), dtype=dtype)
        signals["time"] = [x for x, _ in rows]
        for name, (t, v) in profiles.items():
            sample = _linear if BY_NAME[name].type == REAL else _held
            signals[name] = [sample(t, v, x, right) for x, right in rows]
        return signals


_DTYPES = {"Real": float, "Integer": np.int32, "Boolean": np.bool_}   # fmpy sets inputs by these dtypes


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
        raise ValueError(f"{where}: no FMU parameter or input named {', '.join(map(repr, unknown))}"
                         f"{nearest(unknown[0], DEFAULTS)}")


def _check_profile(path, name, profile):
    """(times, values) of the profile [inputs.NAME], every entry checked: times >= 0, increasing
    (a Real profile may list a time twice: a step), values of the input's type and in its range."""
    var = BY_NAME[name]
    where = f"inputs.{name}"
    check_keys(path, profile, ("time", "value"), where=f"{where}.", required=("time", "value"))
    t, v = profile["time"], profile["value"]
    for key, seq in (("time", t), ("value", v)):
        if not isinstance(seq, list) or not seq:
            raise FileError(path, f"{where}.{key}", f"must be a non-empty list, got {seq!r}")
    if len(t) != len(v):
        raise FileError(path, where, f"time and value must be equally long, got {len(t)} and {len(v)}")
    times = [number(path, f"{where}.time[{k}]", x, minimum=0.0) for k, x in enumerate(t)]
    values = [typed_value(path, f"{where}.value[{k}]", name, var.type, x, var.min, var.max)
              for k, x in enumerate(v)]
    for k in range(1, len(times)):
        linear = var.type == REAL
        repeated = times[k] == times[k - 1]
        if times[k] < times[k - 1] or (repeated and (not linear or (k > 1 and times[k - 2] == times[k]))):
            rule = ("increasing (a time listed twice is a step)" if linear else
                    "strictly increasing (each value holds from its time on)")
            raise FileError(path, f"{where}.time[{k}]", f"times must be {rule}, got {times[k - 1]:g} then {times[k]:g}")
    return times, [float(x) for x in values]


def load(name_or_path):
    """A scenario by name (test_harness/run/scenarios/NAME.toml) or by path, every key and value
    checked (see vehicle4wd_build.files for the error format)."""
    path, data = find_toml(name_or_path, SCENARIO_DIR, "scenario")
    check_keys(path, data, SCENARIO_KEYS, required=("stop_time",),
               sections=("start_values", "inputs", "paper", "paper_figures"))
    stop_time = number(path, "stop_time", data["stop_time"], minimum=0.0, strict_minimum=True)
    interval = number(path, "output_interval", data.get("output_interval", DEFAULT_OUTPUT_INTERVAL),
                      minimum=0.0, strict_minimum=True, maximum=stop_time)
    description = text(path, "description", data.get("description", ""))
    inputs = {}
    profiles = data.get("inputs", {})
    check_keys(path, profiles, INPUT_NAMES, where="inputs.", sections=INPUT_NAMES)
    for name, profile in profiles.items():
        inputs[name] = _check_profile(path, name, profile)
    start = data.get("start_values", {})
    check_keys(path, start, PARAMETER_NAMES + INPUT_NAMES, where="start_values.")
    for name in start:
        if name in INPUT_NAMES:
            raise FileError(path, f"start_values.{name}", f"{name} is an input: give it a profile "
                            f"[inputs.{name}] with time = [0.0] and value = [...]")
    values = {name: typed_value(path, f"start_values.{name}", name, BY_NAME[name].type, value,
                                BY_NAME[name].min, BY_NAME[name].max) for name, value in start.items()}
    paper = data.get("paper", {})
    check_keys(path, paper, OUTPUT_NAMES, where="paper.")
    paper = {name: number(path, f"paper.{name}", value) for name, value in paper.items()}
    figures = data.get("paper_figures", {})
    check_keys(path, figures, FIGURE_KINDS, where="paper_figures.")
    figures = {kind: text(path, f"paper_figures.{kind}", value) for kind, value in figures.items()}
    return Scenario(name=path.stem, description=description, stop_time=stop_time, output_interval=interval,
                    start_values=values, inputs=inputs, paper=paper, paper_figures=figures)
