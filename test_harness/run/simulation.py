"""Running the FMU through fmpy: the harness is a thin fmpy client."""
import shutil
from pathlib import Path

import fmpy
from fmpy.model_description import read_model_description

from vehicle4wd.parameters import INPUT_NAMES, OUTPUTS
from vehicle4wd_build import paths
from vehicle4wd_build.paths import DIST

DEFAULT_FMU = DIST / "Vehicle4WD.fmu"
# recorded at every communication point: the inputs as the FMU received them, then the outputs
RECORDED = [*INPUT_NAMES, *(v.name for v in OUTPUTS)]


def ensure_fmu(path=DEFAULT_FMU):
    """The FMU to run; the default one is (re)built when missing or older than any of its sources
    (vehicle4wd_build.paths.source_files: Python and C sources, headers, slave scripts, tables,
    the build itself)."""
    from vehicle4wd_build import fmus

    return ensure_built(path, DEFAULT_FMU, lambda p: fmus.build(p))


def ensure_built(path, default, build):
    """`path`; when it is the `default` artefact, first built by build(path) if missing or older
    than any source (the build's rebuild check)."""
    path = Path(path)
    if path == default and (not path.exists() or path.stat().st_mtime < paths.newest_source_time()):
        build(path)
        print(f"built {path}")
    if not path.exists():
        raise FileNotFoundError(f"FMU {path} not found")
    return path


class SimulationError(RuntimeError):
    """The FMU refused a value or a step; the message carries the FMU's log."""


def _run(scenario, filename, output_interval, messages, **kwargs):
    """fmpy.simulate_fmu with logging on (pythonfmu forwards no message otherwise) and a short
    run (fmpy stops quietly on fmi2Discard) turned into SimulationError with the FMU's messages."""
    kwargs.setdefault("output", RECORDED)
    try:
        result = fmpy.simulate_fmu(str(filename), start_time=0.0, stop_time=scenario.stop_time,
                                   output_interval=output_interval or scenario.output_interval,
                                   start_values=scenario.start_values, input=scenario.input_signals(),
                                   **kwargs)
    except Exception as e:   # fmpy raises for fmi2Error/fmi2Fatal and for unknown start values
        raise SimulationError("; ".join(messages + [str(e)])) from e
    if result["time"][-1] < scenario.stop_time - 1e-9:
        raise SimulationError(f"{scenario.name}: the FMU stopped at t = {result['time'][-1]:g} s: "
                              + "; ".join(messages))
    return result


def _collector(messages):
    def logger(_component, _instance, _status, _category, message):
        messages.append(message.decode(errors="replace"))
    return logger


def simulate(scenario, fmu=DEFAULT_FMU, output_interval=None, **kwargs):
    """Simulate `scenario` with fmpy.simulate_fmu; returns fmpy's structured result array.

    The communication step is `output_interval` (fmpy ignores step_size in co-simulation).
    """
    messages = []
    return _run(scenario, fmu, output_interval, messages, debug_logging=True,
                logger=_collector(messages), **kwargs)


class ReusableFMU:
    """One extracted FMU and one instance, reset between runs (fmpy's efficient-loop pattern):
    for many runs in one process without unzipping and instantiating each time."""

    def __init__(self, fmu):
        self.unzipdir = fmpy.extract(str(fmu))
        self.model_description = read_model_description(self.unzipdir)
        self.messages = []
        self.instance = fmpy.instantiate_fmu(self.unzipdir, self.model_description, "CoSimulation",
                                             debug_logging=True, logger=_collector(self.messages))
        self._used = False

    def simulate(self, scenario, output_interval=None):
        if self._used:
            self.instance.reset()
        self._used = True
        self.messages.clear()
        return _run(scenario, self.unzipdir, output_interval, self.messages, validate=False,
                    model_description=self.model_description, fmu_instance=self.instance)

    def close(self):
        self.instance.freeInstance()
        shutil.rmtree(self.unzipdir, ignore_errors=True)

