"""Combinations of in-range parameters the model cannot run, refused at initialization.

Each parameter's range (parameters.py) is checked on its own when it is set; some combinations
of valid values still leave the model's domain. `check_parameters` names the first such
combination (the FMU refuses it at fmi2ExitInitializationMode with this message), or returns None.
The limits come from a seeded in-range fuzz (tests/test_adversarial.py), see the README's
reliability section.
"""
from .parameters import BY_NAME, tc_names
from .torque_converter import MIN_SPEED_RATIO

# Largest friction coefficient peak_force / rated_load (dry asphalt ~1.0-1.2, racing slicks
# ~1.7). Beyond it the tire forces can carry more load transfer than the vehicle's weight holds
# on an axle, and the normal-load loop (load transfer <-> tire force) has no solution (the model
# has no pitch motion): in the fuzz, draws with ratios of 5 to 50 ended mid-run that way.
MAX_FRICTION_RATIO = 2.0


def _table_problems(p):
    """The torque-converter tables are extrapolated from their first segment down to speed ratio
    MIN_SPEED_RATIO (a turbine turning backwards): K and TR must stay inside their ranges there."""
    phi = [p[n] for n in tc_names("speed_ratio")]
    for kind in ("capacity_factor", "torque_ratio"):
        names = tc_names(kind)
        v0, v1 = p[names[0]], p[names[1]]
        extrapolated = v0 + (v1 - v0) * (MIN_SPEED_RATIO - phi[0]) / (phi[1] - phi[0]) if phi[1] > phi[0] else v0
        var = BY_NAME[names[0]]
        if not var.min <= extrapolated <= var.max:
            yield (f"{names[0]} = {v0!r}, {names[1]} = {v1!r} with tc_speed_ratio_1 = {phi[0]!r}, "
                   f"tc_speed_ratio_2 = {phi[1]!r} extrapolate to {extrapolated:.6g} at speed ratio "
                   f"{MIN_SPEED_RATIO} (allowed [{var.min}, {var.max}]): make the first table segment "
                   "less steep")


def check_parameters(p):
    """None if the parameter values `p` (name -> value, every parameter) can run, else a message
    naming the parameters of the first combination that cannot."""
    ratio = p["peak_force"] / p["rated_load"]
    if ratio > MAX_FRICTION_RATIO:
        return (f"friction ratio peak_force / rated_load = {p['peak_force']!r} / {p['rated_load']!r} = "
                f"{ratio:.6g} exceeds {MAX_FRICTION_RATIO}")
    return next(_table_problems(p), None)
