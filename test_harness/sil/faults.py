"""Fault injection on the signals between the controller and the plant, in the project's fmpy master.

A `SignalFault` corrupts one connected signal, named by the input that receives it
("vehicle.brake": the brake command as the plant gets it; "controller.wheel_pulse_count": the count
as the ECU gets it), from `time` on (for `duration` seconds, default to the end of the run):

| kind   | the input gets                                                                 | value        |
|--------|--------------------------------------------------------------------------------|--------------|
| stuck  | the value it had last before `time` (held)                                     | -            |
| zero   | 0 (false)                                                                      | -            |
| offset | the signal + value                                                             | the offset   |
| scale  | the signal * value                                                             | the factor   |
| delay  | the signal `value` seconds late (the value sent at or before t - value; as it sets in, the last value is held until the late stream passes it: no going back in time) | seconds |
| drop   | at each exchange, with probability `value`, nothing new: the last value it got | probability  |
| glitch | at each exchange, with probability `value`, the signal + `amplitude` (a Boolean toggled) | probability |
| set    | `value` (a Boolean: value != 0), whatever is sent (an override, e.g. of a reaction)          | the value   |

Random kinds draw from their own generator (`seed`), so a run is reproducible. What the input
gets stays a value its receiver accepts, as a bus and a receiver's validity check would make it:
an Integer is rounded and then, for a counter (declared range the whole int32, or none), wrapped
modulo 2^32 into int32 (a counter that overflows wraps), for any other Integer and for a Real
clamped to the receiver's declared range; a Boolean takes stuck, zero, delay, drop, glitch and set.

`Injector` applies a list of faults at the master's exchanges: `deliver(component, name, t,
value)` is what the input `component.name` gets at communication point t of the value sent.
"""
from collections import deque
from dataclasses import dataclass
import math
import random

KINDS = ("stuck", "zero", "offset", "scale", "delay", "drop", "glitch", "set")
NUMERIC_ONLY = ("offset", "scale")
INT32_MIN, INT32_MAX = -2 ** 31, 2 ** 31 - 1


def wrap_int32(n):
    """n modulo 2^32 as a signed 32-bit integer (a counter's wrap)."""
    return (int(n) - INT32_MIN) % 2 ** 32 + INT32_MIN


@dataclass(frozen=True)
class SignalFault:
    signal: str                   # "component.input" of a connection
    kind: str                     # one of KINDS
    time: float                   # s, from the first communication point at or after it
    value: float = 0.0            # see the table above
    duration: float = math.inf    # s
    amplitude: float = 0.0        # glitch: what a glitched sample adds
    seed: int = 0

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"fault on {self.signal}: unknown kind {self.kind!r} (known: {', '.join(KINDS)})")
        if "." not in self.signal:
            raise ValueError(f"fault signal {self.signal!r} must be COMPONENT.INPUT, e.g. vehicle.brake")
        for name in ("time", "value", "amplitude"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"fault on {self.signal}: {name} must be finite, got {getattr(self, name)!r}")
        if not self.duration > 0.0:
            raise ValueError(f"fault on {self.signal}: duration must be > 0 s, got {self.duration!r}")
        if self.kind == "delay" and not self.value > 0.0:
            raise ValueError(f"fault on {self.signal}: a delay must be > 0 s, got {self.value!r}")
        if self.kind in ("drop", "glitch") and not 0.0 <= self.value <= 1.0:
            raise ValueError(f"fault on {self.signal}: a {self.kind} probability must be in [0, 1], got {self.value!r}")

    @property
    def target(self):
        component, name = self.signal.split(".", 1)
        return component, name


class _Active:
    """One fault's state in a run."""

    def __init__(self, fault, var_type, lo, hi):
        self.fault, self.type, self.lo, self.hi = fault, var_type, lo, hi
        self.rng = random.Random(fault.seed)
        self.history = deque()     # (t, value sent) for a delay
        self.held = None           # what the input got last (stuck, drop)
        self.delivered_at = None   # delay: when what the input got was sent

    def active(self, t):
        f = self.fault
        return f.time - 1e-12 <= t < f.time + f.duration - 1e-12

    def deliver(self, t, sent, previous):
        f = self.fault
        if f.kind == "delay":
            self.history.append((t, sent))
        if not self.active(t):
            if f.kind == "delay":
                self.delivered_at = t
            return sent
        if f.kind == "stuck":
            if self.held is None:
                self.held = previous if previous is not None else sent
            return self.held
        if f.kind == "zero":
            return 0
        if f.kind == "set":
            return bool(f.value) if self.type == "Boolean" else self._valid(f.value)
        if f.kind == "offset":
            return self._valid(sent + f.value)
        if f.kind == "scale":
            return self._valid(sent * f.value)
        if f.kind == "delay":
            while len(self.history) > 1 and self.history[1][0] <= t - f.value + 1e-12:
                self.history.popleft()
            # a latency that sets in does not go back in time: until the delayed stream passes
            # what the input got last, the input keeps that (a late frame is no older frame)
            sent_at, value = self.history[0]
            if self.delivered_at is not None and sent_at < self.delivered_at:
                return previous
            self.delivered_at = sent_at
            return value
        if f.kind == "drop":
            keep = previous is not None and self.rng.random() < f.value
            return previous if keep else sent
        # glitch
        if self.rng.random() < f.value:
            return (not sent) if self.type == "Boolean" else self._valid(sent + f.amplitude)
        return sent

    def _valid(self, x):
        if self.type == "Integer":
            n = int(round(x))
            if self.lo is None and self.hi is None or (self.lo, self.hi) in ((INT32_MIN, INT32_MAX),
                                                                            (INT32_MIN + 1, INT32_MAX)):
                return wrap_int32(n)
            return int(min(max(n, self.lo if self.lo is not None else INT32_MIN),
                           self.hi if self.hi is not None else INT32_MAX))
        lo = -math.inf if self.lo is None else self.lo
        hi = math.inf if self.hi is None else self.hi
        return min(max(float(x), lo), hi)


def _bound(x):
    try:
        return None if x is None else float(x)
    except ValueError:
        return None


class Injector:
    """The faults of one run on a system's connections; `variables` {component: {name:
    fmpy ModelVariable}} gives each input's type and declared range."""

    def __init__(self, faults, connections, variables):
        inputs = {(c, d) for _, _, c, d in connections}
        self._by_input = {}
        for f in faults:
            target = f.target
            if target not in inputs:
                known = ", ".join(sorted(f"{c}.{d}" for c, d in inputs))
                raise ValueError(f"fault on {f.signal}: not a connected input of the system (connected: {known})")
            var = variables[target[0]][target[1]]
            if var.type == "Boolean" and f.kind in NUMERIC_ONLY:
                raise ValueError(f"fault on {f.signal}: {f.kind} does not apply to a Boolean signal "
                                 f"(Boolean signals take {', '.join(k for k in KINDS if k not in NUMERIC_ONLY)})")
            lo, hi = _bound(var.min), _bound(var.max)
            if var.type == "Integer":
                lo, hi = (None if lo is None else int(lo)), (None if hi is None else int(hi))
            self._by_input.setdefault(target, []).append(_Active(f, var.type, lo, hi))
        self._last = {}

    def __bool__(self):
        return bool(self._by_input)

    def deliver(self, component, name, t, value):
        """What input `component.name` gets at communication point t of the `value` sent."""
        chain = self._by_input.get((component, name))
        if not chain:
            return value
        previous = self._last.get((component, name))
        for active in chain:                 # several faults on one input: applied in order
            value = active.deliver(t, value, previous)
        if chain[0].type == "Boolean":
            value = bool(value)
        elif chain[0].type == "Integer":
            value = int(value)
        self._last[(component, name)] = value
        return value
