"""The HIL bridge's plant: the native FMU on fmpy's FMU2Slave, and its build check."""
from ctypes import byref
import shutil

from vehicle4wd_build import paths

DEFAULT_FMU = paths.DIST / "Vehicle4WD_native.fmu"      # the build's (vehicle4wd_build.fmus.NATIVE_DEST)


class HilError(RuntimeError):
    """The bridge could not run (FMU missing a variable, bus not available, FMU refused a step)."""


# -- the plant FMU ------------------------------------------------------------------------------
class PlantFmu:
    """The plant FMU on fmpy's FMU2Slave: typed access by name, messages kept for errors."""

    def __init__(self, path):
        import fmpy
        from fmpy import calloc, free
        from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
        from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE
        from fmpy.model_description import read_model_description

        self.messages = []

        def logger(_env, _instance, _status, _category, message):
            self.messages.append(message.decode(errors="replace"))

        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:                              # fmpy's C proxy formats printf-style messages
            from fmpy.logging import addLoggerProxy
            addLoggerProxy(byref(self._callbacks))
        except Exception:
            pass
        self.dir = fmpy.extract(str(path))
        self.md = read_model_description(self.dir)
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.slave = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir,
                               modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName="plant")
        self.slave.instantiate(callbacks=self._callbacks, loggingOn=True)

    def has(self, name):
        return name in self.vars

    def set(self, name, value):
        v = self.vars[name]
        if v.type == "Real":
            self.slave.setReal([v.valueReference], [float(value)])
        elif v.type == "Integer":
            self.slave.setInteger([v.valueReference], [int(value)])
        else:
            self.slave.setBoolean([v.valueReference], [bool(value)])

    def start(self, name):
        v = self.vars[name]
        return {"Real": float, "Integer": int, "Boolean": lambda s: str(s).lower() in ("true", "1")}[v.type](v.start)

    _CTYPES = {"Real": "fmi2Real", "Integer": "fmi2Integer", "Boolean": "fmi2Boolean"}

    def _arrays(self, names):
        """[(type, FMI function suffix, value references array, values array, positions)] of
        `names`, grouped by type: preallocated once, for the per-frame calls."""
        from fmpy import fmi2
        groups = {}
        for j, n in enumerate(names):
            v = self.vars[n]
            groups.setdefault(v.type, ([], []))
            groups[v.type][0].append(v.valueReference)
            groups[v.type][1].append(j)
        out = []
        for type_, (vrs, positions) in groups.items():
            ctype = getattr(fmi2, self._CTYPES[type_])
            out.append((type_, (fmi2.fmi2ValueReference * len(vrs))(*vrs), (ctype * len(vrs))(), positions))
        return out

    def reader(self, names):
        """read() -> [values of `names`]: one FMI call per type, into preallocated arrays."""
        s, n = self.slave, len(names)
        calls = [(getattr(s, f"fmi2Get{t}"), vrs, values, positions, t == "Boolean")
                 for t, vrs, values, positions in self._arrays(names)]

        def read():
            row = [0] * n
            for get, vrs, values, positions, boolean in calls:
                get(s.component, vrs, len(vrs), values)
                for j, value in zip(positions, values):
                    row[j] = bool(value) if boolean else value
            return row
        return read

    def writer(self, names):
        """write(values) sets `names` from the dict `values`: one FMI call per type."""
        s = self.slave
        casts = {"Real": float, "Integer": int, "Boolean": int}
        calls = [(getattr(s, f"fmi2Set{t}"), vrs, values, [names[j] for j in positions], casts[t])
                 for t, vrs, values, positions in self._arrays(names)]

        def write(new):
            for set_, vrs, values, keys, cast in calls:
                for i, key in enumerate(keys):
                    values[i] = cast(new[key])
                set_(s.component, vrs, len(vrs), values)
        return write

    def fail(self, what, e):
        return HilError(f"{what}: {e}; " + "; ".join(self.messages[-5:]))

    def close(self):
        try:
            self.slave.terminate()
        except Exception:
            pass
        try:
            self.slave.freeInstance()
        except Exception:
            pass
        shutil.rmtree(self.dir, ignore_errors=True)


def ensure_native_fmu(path=DEFAULT_FMU):
    """The native FMU; the default one is (re)built when missing or older than any of its sources
    (vehicle4wd_build.paths.source_files, as for the other FMUs)."""
    from vehicle4wd_build import fmus as build_fmu

    from ..run.simulation import ensure_built

    return ensure_built(path, DEFAULT_FMU, build_fmu.build_native)
