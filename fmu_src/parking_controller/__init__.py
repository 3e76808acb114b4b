"""Reference parking controller for the Vehicle4WD plant (standard library only).

`variables` is the one table of its FMU interface; `law` is the control law; the pythonfmu adapter
is fmu_src/parking_controller_slave.py.
"""
