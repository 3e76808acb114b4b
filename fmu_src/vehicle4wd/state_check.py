"""Checks of a simulator state restored from an FMU state, shared by both backends
(model.Simulator.restore, kernel.CompiledSimulator.restore).

A restored state is validated like a set value: the inputs by parameters.check_value, every
number finite, the integrator's proposed step size > 0 (a zero step would never end an
advance), counters >= 0 and the times ordered as the integrator leaves them. A violation raises
InvalidState (a ValueError) naming it.
"""
import math

from .parameters import INPUTS, OUTPUTS, check_value
from .steering import QUEUE_CAPACITY, STUCK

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
    """The held inputs, each of its variable's type (a Boolean may be held as 0/1, as the compiled
    kernel holds it) and checked by parameters.check_value."""
    if not (isinstance(values, (list, tuple)) and len(values) == len(INPUTS)):
        raise InvalidState(f"inputs is not a list of {len(INPUTS)} values")
    typed = []
    for var, x in zip(INPUTS, values):
        if var.type == "Boolean":
            if not (isinstance(x, bool) or x in (0.0, 1.0)):
                raise InvalidState(f"held input {var.name} = {x!r} is not a Boolean")
            x = bool(x)
        else:
            x = number(f"inputs[{var.name}]", x)
            x = int(x) if var.type == "Integer" and x == int(x) else x
        problem = check_value(var.name, x)
        if problem:
            raise InvalidState(f"held input {problem}")
        typed.append(x)
    return typed


def discrete(model, time, state, shift_end, parking_brake_kink, sensor_hold):
    """The simulator's discrete state (both backends): a pending gear engagement and parking-brake
    kink lie within one shift / apply time of `time`, the engagement e is in [0, 1] and at its
    bound when it has no kink, and the held sensor values are a count and a finite speed."""
    slack = TIME_SLACK * (1.0 + abs(time))
    if shift_end is not None and not (model.gear_shift_time > 0.0
                                      and time - slack <= number("shift end", shift_end)
                                      <= time + model.gear_shift_time + slack):
        raise InvalidState(f"gear engagement at t = {shift_end!r} is not within one shift time of t = {time!r}")
    e = state[model.i_parking_brake]
    if not -1e-9 <= e <= 1.0 + 1e-9:
        raise InvalidState(f"parking-brake engagement {e!r} is outside [0, 1]")
    if parking_brake_kink is None:
        if e != (1.0 if model.parking_brake_request else 0.0):
            raise InvalidState(f"parking-brake engagement {e!r} at rest away from its request")
    elif not time - slack <= number("parking-brake kink", parking_brake_kink) <= (
            time + model.parking_brake.apply_time + slack):
        raise InvalidState(f"parking-brake kink at t = {parking_brake_kink!r} is not within one apply time "
                           f"of t = {time!r}")
    if not (isinstance(sensor_hold, (list, tuple)) and len(sensor_hold) == 5):
        raise InvalidState("the held wheel-sensor values are not five (count, speed) pairs")
    held = []
    for pair in sensor_hold:
        if not (isinstance(pair, (list, tuple)) and len(pair) == 2
                and number("held pulse count", pair[0]) == int(pair[0]) and -2 ** 31 <= pair[0] < 2 ** 31):
            raise InvalidState("the held wheel-sensor values are not a count and a speed")
        held.append((int(pair[0]), number("held wheel speed", pair[1])))
    return tuple(held)


def steering(model, time, state, command, rate, kink, queue):
    """The steering's discrete state (both backends): the command in effect within +-delta_max, the
    rate limit's rate 0 or +-rho and its kink (pending only with a rate, the pure rate limit and no
    fault) within one full sweep of `time`, the angle at the command when the rate limit is at rest,
    and the dead-time queue: at most QUEUE_CAPACITY requests (none without a dead time), each a
    steering_angle in range due within one dead time of `time`, in order. Returns them typed."""
    act, slack = model.steering, TIME_SLACK * (1.0 + abs(time))
    command, rate = number("steering command", command), number("steering rate", rate)
    if not abs(command) <= act.max_angle:
        raise InvalidState(f"steering command {command!r} rad is outside +-max_steering_angle")
    free = act.time_constant == 0.0 and model.fault_steering != STUCK
    if kink is None:
        if rate != 0.0 or (free and state[model.i_steering] != command):
            raise InvalidState("the steering rate limit is at rest away from its command")
    elif not (free and rate in (act.rate, -act.rate)
              and time - slack <= number("steering kink", kink) <= time + 2.0 * act.max_angle / act.rate + slack):
        raise InvalidState(f"steering kink at t = {kink!r} with rate {rate!r} does not match the actuator at t = {time!r}")
    if not (isinstance(queue, (list, tuple)) and len(queue) <= (QUEUE_CAPACITY if act.dead_time > 0.0 else 0)):
        raise InvalidState(f"the steering dead-time queue is not a list of at most {QUEUE_CAPACITY} requests "
                           "(none without a dead time)")
    typed, last = [], time - slack
    for entry in queue:
        if not (isinstance(entry, (list, tuple)) and len(entry) == 2):
            raise InvalidState("a steering dead-time request is not a (due time, angle) pair")
        due, angle = number("steering request due time", entry[0]), number("steering request", entry[1])
        if not last <= due <= time + act.dead_time + slack or check_value("steering_angle", angle):
            raise InvalidState(f"steering dead-time request ({due!r}, {angle!r}) is out of order, not within one dead "
                               f"time of t = {time!r} or outside the steering_angle range")
        typed.append([due, angle])
        last = due
    return command, rate, (None if kink is None else float(kink)), typed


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
