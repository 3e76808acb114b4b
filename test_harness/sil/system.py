"""The parking system as the harness runs it: the default SSP (built when missing or older than
any of its sources) and `prepare`, which writes the SystemStructure.ssd both engines run. The
system itself (its FMUs, the interface contract, the manoeuvre files) is defined on the build
side, vehicle4wd_build.system; its names are re-exported here."""
from pathlib import Path

from vehicle4wd_build import ssp
from vehicle4wd_build import paths
from vehicle4wd_build.paths import DIST, MANOEUVRE_DIR  # noqa: F401
from vehicle4wd_build.system import (CONNECTIONS, CONTROLLER, CONTROLLER_SOURCE, PLANT, PLANT_SOURCE,  # noqa: F401
                                     SSP_MANOEUVRE, V1_CONNECTIONS, Manoeuvre, build_ssp, load_manoeuvre,
                                     parking_system)

DEFAULT_SSP = DIST / "ParkingManoeuvre.ssp"
DEFAULT_NATIVE_SSP = DIST / "ParkingManoeuvre_native.ssp"   # the same system, the native plant
DEFAULT_CONTROLLER = DIST / "ParkingController.fmu"


def ensure_ssp(path=DEFAULT_SSP):
    """The SSP to run; the default ones (DEFAULT_SSP with the pythonfmu plant, DEFAULT_NATIVE_SSP
    with the native plant) and their FMUs are (re)built when missing or stale."""
    from vehicle4wd_build import fmus

    from ..run import simulation

    path = Path(path)
    if path in (DEFAULT_SSP, DEFAULT_NATIVE_SSP):
        newest = paths.newest_source_time()
        if path == DEFAULT_SSP:
            plant = simulation.ensure_fmu()
        else:
            plant = fmus.NATIVE_DEST
            if not plant.exists() or plant.stat().st_mtime < newest:
                fmus.build_native(plant)
                print(f"built {plant}")
        if not path.exists() or path.stat().st_mtime < newest:
            if not DEFAULT_CONTROLLER.exists() or DEFAULT_CONTROLLER.stat().st_mtime < newest:
                fmus.build_controller(DEFAULT_CONTROLLER)
            build_ssp(path, plant, DEFAULT_CONTROLLER)
            print(f"built {path}")
    if not path.exists():
        raise FileNotFoundError(f"SSP {path} not found")
    return path


def prepare(ssp_file, workdir, manoeuvre=None, step_size=None, values=None):
    """Extract `ssp_file` into `workdir`, apply the manoeuvre (and `values`: component ->
    {name: value}; `step_size`) to its system, write the resulting SystemStructure.ssd there;
    returns its path."""
    ssd = ssp.extract(ssp_file, workdir)
    system = ssp.read_ssd(ssd)
    fmus = {c.name: ssd.parent / c.source for c in system.components}
    if manoeuvre is not None:
        manoeuvre.apply(system, fmus)
    if values:
        Manoeuvre("override", "", system.stop_time, system.step_size, values).apply(system, fmus)
    if step_size is not None:
        system.step_size = float(step_size)
    return ssp.write_system(system, ssd.parent)
