"""The optional compiled kernel (kernel.c) behind the same interface as model.Simulator.

`make_simulator(model, compiled=True)` returns a `CompiledSimulator` when the shared library for
this platform sits next to this file (build_fmu.py compiles it with the system's C compiler and
ships it in the FMU), and the pure-Python `Simulator` otherwise. Both integrate the same
equations with the same algorithm; the kernel mirrors the Python code operation by operation.
"""
import ctypes
import platform
import subprocess
from pathlib import Path

from .model import STATE_NOMINAL, PhysicsError, Simulator
from .parameters import OUTPUTS

HERE = Path(__file__).resolve().parent
SOURCE = HERE / "kernel.c"
LIBRARY = HERE / f"_kernel.{platform.system()}-{platform.machine()}.so"
NS, NTC, NOUT = 6, 16, len(OUTPUTS)
_D = ctypes.c_double


class V4Params(ctypes.Structure):
    _fields_ = [(n, _D) for n in (
        "mass", "cg_a", "cg_b", "h", "n", "gravity", "drag_gain", "load_divisor",
        "radius", "stiffness", "damping", "crr", "vrr", "B", "C", "D", "E", "per_load",
        "w0", "torque_scale", "fade_low", "fade_high", "fade_band", "stall_speed", "engine_inertia",
        "total_ratio", "equivalent_inertia")] + [
        ("phi", _D * NTC), ("tr", _D * NTC), ("k", _D * NTC), ("npts", ctypes.c_int),
        ("c_last", _D), ("rtol", _D), ("nominal", _D * NS)]


class V4Diag(ctypes.Structure):
    _fields_ = [(n, _D) for n in ("accel", "fz_f", "fz_r", "lift_off", "tau_e", "tau_i", "tau_t", "phi")] + [
        ("front", _D * 3), ("rear", _D * 3), ("drag", _D)]


class V4Sim(ctypes.Structure):
    _fields_ = [(n, _D) for n in ("slope_deg", "wind_speed", "throttle", "weight_along", "weight_normal",
                                  "time")] + [
        ("state", _D * NS), ("inputs_held", ctypes.c_int), ("h", _D), ("steps", _D), ("rejected", _D),
        ("has_step", ctypes.c_int), ("t0", _D), ("y0", _D * NS), ("stages", (_D * NS) * 7), ("t1", _D),
        ("y1", _D * NS), ("k1", _D * NS), ("end_diag", V4Diag), ("outputs", _D * NOUT)]


def compile_kernel(dest=LIBRARY, compiler="gcc"):
    """Compile kernel.c into `dest`; returns dest, or None (with the reason) if it cannot."""
    cmd = [compiler, "-O2", "-fPIC", "-shared", "-ffp-contract=off", "-o", str(dest), str(SOURCE), "-lm"]
    try:
        subprocess.run(cmd, check=True, capture_output=True, text=True)
    except (OSError, subprocess.CalledProcessError) as e:
        return None, f"{' '.join(cmd)}: {getattr(e, 'stderr', '') or e}"
    return Path(dest), None


def _load():
    if not LIBRARY.exists():
        return None
    try:
        lib = ctypes.CDLL(str(LIBRARY))
    except OSError:
        return None
    P, S = ctypes.POINTER(V4Params), ctypes.POINTER(V4Sim)
    buf = ctypes.c_char_p
    lib.v4_init.argtypes = [P, S, _D * NS, _D, _D, _D, buf, ctypes.c_int]
    lib.v4_set_inputs.argtypes = [P, S, _D, _D, _D, buf, ctypes.c_int]
    lib.v4_advance_to.argtypes = [P, S, _D, buf, ctypes.c_int]
    lib.v4_evaluate.argtypes = [P, S, _D * NS, _D, _D * NS, _D * NOUT]
    sizes = (ctypes.c_int(), ctypes.c_int())
    lib.v4_sizes(ctypes.byref(sizes[0]), ctypes.byref(sizes[1]))
    if (sizes[0].value, sizes[1].value) != (ctypes.sizeof(V4Params), ctypes.sizeof(V4Sim)):
        return None        # a library built from another version of kernel.c
    return lib


_LIB = None
_TRIED = False


def _lib():
    """The kernel library, loaded on first use (None where there is none)."""
    global _LIB, _TRIED
    if not _TRIED:
        _LIB, _TRIED = _load(), True
    return _LIB


def available():
    return _lib() is not None


def make_simulator(model, compiled=True):
    return CompiledSimulator(model) if compiled and available() else Simulator(model)


def _params(model):
    p = V4Params()
    b, t, e, d, tc = model.body, model.tire, model.engine, model.driveline, model.torque_converter
    for name, value in (("mass", b.mass), ("cg_a", b.a), ("cg_b", b.b), ("h", b.h), ("n", b.n),
                        ("gravity", b.gravity), ("drag_gain", b._drag_gain), ("load_divisor", b._load_divisor),
                        ("radius", t.radius), ("stiffness", t.stiffness), ("damping", t.damping),
                        ("crr", t.rolling_resistance), ("vrr", t.rolling_resistance_speed), ("B", t.B),
                        ("C", t.C), ("D", t.D), ("E", t.E), ("per_load", t.slip_stiffness_per_load),
                        ("w0", e.speed_at_max_power), ("torque_scale", e._torque_scale),
                        ("fade_low", e.fade_low), ("fade_high", e.fade_high), ("fade_band", e.fade_band),
                        ("stall_speed", e.stall_speed), ("engine_inertia", e.inertia),
                        ("total_ratio", d.total_ratio), ("equivalent_inertia", d.equivalent_inertia),
                        ("c_last", tc.c_last), ("rtol", model.params["solver_tolerance"])):
        setattr(p, name, value)
    if len(tc.phi) > NTC:
        raise ValueError(f"the compiled kernel takes at most {NTC} torque-converter points")
    p.npts = len(tc.phi)
    for i, (x, r, k) in enumerate(zip(tc.phi, tc.tr, tc.k)):
        p.phi[i], p.tr[i], p.k[i] = x, r, k
    p.nominal[:] = STATE_NOMINAL
    return p


class CompiledSimulator:
    """model.Simulator's interface over the compiled kernel (time, state, outputs, output_vector,
    set_inputs, advance_to, snapshot, restore)."""
    backend = "compiled"

    def __init__(self, model):
        self.model = model
        self._lib = _lib()
        self._p = _params(model)
        self._s = V4Sim()
        self._msg = ctypes.create_string_buffer(512)
        y0 = (_D * NS)(*model.initial_state())
        self._check(self._lib.v4_init(self._p, self._s, y0, model.slope_deg, model.wind_speed, model.throttle,
                                 self._msg, 512))
        self.output_vector = self._s.outputs

    def _check(self, status):
        if status:
            raise PhysicsError(self._msg.value.decode())

    @property
    def time(self):
        return self._s.time

    @property
    def state(self):
        return list(self._s.state)

    @property
    def outputs(self):
        values = list(self._s.outputs)
        return {v.name: (bool(x) if v.type == "Boolean" else x) for v, x in zip(OUTPUTS, values)}

    def set_inputs(self, slope_deg, wind_speed, throttle):
        self._check(self._lib.v4_set_inputs(self._p, self._s, slope_deg, wind_speed, throttle, self._msg, 512))

    def advance_to(self, t_end):
        self._check(self._lib.v4_advance_to(self._p, self._s, t_end, self._msg, 512))

    def evaluate(self, y, accel_guess=0.0):
        """(derivatives, output values) at state y under the held inputs (for tests)."""
        d, out = (_D * NS)(), (_D * NOUT)()
        if self._lib.v4_evaluate(self._p, self._s, (_D * NS)(*y), accel_guess, d, out):
            raise PhysicsError("normal-load loop did not converge")
        return list(d), list(out)

    def snapshot(self):
        """The kernel's whole state, bit for bit (hex of the V4Sim struct, JSON-able)."""
        return {"backend": self.backend,
                "sim": ctypes.string_at(ctypes.addressof(self._s), ctypes.sizeof(V4Sim)).hex()}

    @classmethod
    def restore(cls, model, snap):
        sim = cls(model)
        raw = bytes.fromhex(snap["sim"])
        if len(raw) != ctypes.sizeof(V4Sim):
            raise ValueError("FMU state from another version of the compiled kernel")
        ctypes.memmove(ctypes.addressof(sim._s), raw, len(raw))
        return sim
