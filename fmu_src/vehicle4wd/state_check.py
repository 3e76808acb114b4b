"""Checks of a simulator state restored from an FMU state, shared by both backends
(model.Simulator.restore, kernel.CompiledSimulator.restore).

A restored state is validated like a set value: the inputs by parameters.check_value, every
number finite, the integrator's proposed step size > 0 (a zero step would never end an
advance), counters >= 0 and the times ordered as the integrator leaves them. A violation raises
InvalidState (a ValueError) naming it.
"""
import math

from .parameters import INPUTS, OUTPUTS, check_value

# slack on time comparisons: the integrator lands on a communication point up to this relative
# rounding (integrator.advance accepts t1 within 1e-13 of the target)
TIME_SLACK = 1e-9


class InvalidState(ValueError):
    pass


def _finite(x):
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def number(name, x):
    if not _finite(x):
        raise InvalidState(f"{name} = {x!r} is not a finite number")
    return float(x)


def vector(name, v, n):
    if not (isinstance(v, (list, tuple)) and len(v) == n):
        raise InvalidState(f"{name} is not a list of {n} numbers")
    return [number(f"{name}[{i}]", x) for i, x in enumerate(v)]


def inputs(values):
    values = vector("inputs", values, len(INPUTS))
    for var, x in zip(INPUTS, values):
        problem = check_value(var.name, int(x) if var.type == "Integer" and x == int(x) else x)
        if problem:
            raise InvalidState(f"held input {problem}")
    return values


def outputs(values):
    """Finite numbers, one per output (a Boolean output may be a bool, as the Python backend keeps it)."""
    if not (isinstance(values, (list, tuple)) and len(values) == len(OUTPUTS)):
        raise InvalidState(f"outputs is not a list of {len(OUTPUTS)} values")
    return [x if isinstance(x, bool) and var.type == "Boolean" else number(f"output {var.name}", x)
            for var, x in zip(OUTPUTS, values)]


def integrator(time, h, steps, rejected, t1, t0=None):
    """time: the simulator's; h: proposed step; t1 end of the last step; t0 its start (None
    when the integrator has (re)started at t1)."""
    time, h, t1 = number("time", time), number("step size h", h), number("t1", t1)
    if not h > 0.0:
        raise InvalidState(f"integrator step size h = {h!r} must be > 0")
    for name, count in (("steps", steps), ("rejected", rejected)):
        if not (number(name, count) >= 0 and count == int(count)):
            raise InvalidState(f"integrator counter {name} = {count!r} is not a count")
    slack = TIME_SLACK * (1.0 + abs(time))
    if t0 is None:
        if abs(t1 - time) > slack:
            raise InvalidState(f"restarted integrator at t1 = {t1!r}, simulator at t = {time!r}")
    elif not (number("t0", t0) < t1 and t0 - slack <= time <= t1 + slack):
        raise InvalidState(f"the last step [{t0!r}, {t1!r}] does not contain the simulator's time {time!r}")
