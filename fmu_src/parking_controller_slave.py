"""The pythonfmu slave script of the parking controller; the adapter is parking_controller/slave.py.

pythonfmu 0.7.0 executes this script's source again at every fmi2Instantiate and releases one
reference to its globals that it never took (see fmu_src/vehicle4wd_slave.py): so it defines no
class of its own and hands back that reference.
"""
from parking_controller import slave as _slave
from parking_controller.slave import ParkingController  # noqa: F401  (the class pythonfmu instantiates)

_slave.PYTHONFMU_GLOBALS_REFERENCES.append(globals())
