"""What physics allows when the service brake is lost going downhill: the stop is bounded by the
electric parking brake's apply time (and the brake actuator's lag, the mass, the grade, the
tires: the plant's own physics).

The bound of a run is computed by the plant itself: the same system is run again with the same
fault, and from the moment the loss can be known the commands the plant gets are overridden by
the best reaction there is with the service brake gone: the parking brake at once, throttle 0 and
gear N (no creep along the leg; `ideal_reaction`). The loss can be known at t_k, the first brake
request after it (before, the brake was not asked for), and a sampled controller in the system's
Jacobi scheme acts on it LATENCY_STEPS communication steps later at the earliest: the plant
reports the brake it delivered in step k at t_k + h, the controller's answer reaches the plant at
t_k + 2 h. The distance the car travels along the leg from t_k until it stops with the ideal
reaction from t_k + 2 h is the bound; a run's own distance from t_k is measured against it (the
campaign allows 20 % more: the ECU must also tell a lost brake from a lagging one).
"""
from .faults import SignalFault

LATENCY_STEPS = 2


def ideal_reaction(time):
    """Signal faults that override the controller's commands from `time` on with the reaction
    that stops a car whose service brake is lost soonest: parking brake, throttle 0, N."""
    return [SignalFault("vehicle.parking_brake", "set", time, 1.0),
            SignalFault("vehicle.throttle", "set", time, 0.0),
            SignalFault("vehicle.gear", "set", time, 0.0)]
