"""FMI unit definitions used by the Vehicle4WD variables.

Each unit maps to its SI base-unit exponents and the factor that converts a value in this unit to
the base unit (value_SI = factor * value), exactly as FMI 2.0 `<BaseUnit>` expects, so that an
importer can convert rpm to rad/s or deg to rad on its own.

The torque-converter capacity factor K, in (rad/s)/sqrt(N.m), has half-integer exponents of kg and
m, which `<BaseUnit>` cannot express; it is declared without a base unit.
"""
import math

# name -> (exponents {base: power}, factor). Bases: kg m s A K mol cd rad.
UNITS = {
    "1": ({}, 1.0),
    "s": ({"s": 1}, 1.0),
    "m": ({"m": 1}, 1.0),
    "m2": ({"m": 2}, 1.0),
    "kg": ({"kg": 1}, 1.0),
    "kg/m3": ({"kg": 1, "m": -3}, 1.0),
    "kg.m2": ({"kg": 1, "m": 2}, 1.0),
    "m/s": ({"m": 1, "s": -1}, 1.0),
    "km/h": ({"m": 1, "s": -1}, 1.0 / 3.6),
    "m/s2": ({"m": 1, "s": -2}, 1.0),
    "N": ({"kg": 1, "m": 1, "s": -2}, 1.0),
    "N.m": ({"kg": 1, "m": 2, "s": -2}, 1.0),
    "N/m": ({"kg": 1, "s": -2}, 1.0),
    "N.s/m": ({"kg": 1, "s": -1}, 1.0),
    "W": ({"kg": 1, "m": 2, "s": -3}, 1.0),
    "rad": ({"rad": 1}, 1.0),
    "deg": ({"rad": 1}, math.pi / 180.0),
    "rad/s": ({"rad": 1, "s": -1}, 1.0),
    "rpm": ({"rad": 1, "s": -1}, math.pi / 30.0),
    "deg/s": ({"rad": 1, "s": -1}, math.pi / 180.0),
    "1/m": ({"m": -1}, 1.0),
    "(rad/s)/(N.m)0.5": (None, 1.0),
}
