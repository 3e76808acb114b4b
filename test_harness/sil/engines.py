"""The closed-loop engines by name: this package's fmpy master and libcosim."""
from .libcosim import run_libcosim
from .master import run_fmpy

ENGINES = {"fmpy": run_fmpy, "libcosim": run_libcosim}
