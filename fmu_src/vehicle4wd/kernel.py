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

from . import state_check
from .model import PhysicsError, Simulator
from .parameters import INPUTS, OUTPUTS, PARAMETERS
from .steering import QUEUE_CAPACITY

HERE = Path(__file__).resolve().parent
SOURCE = HERE / "kernel.c"
LIBRARY = HERE / f"_kernel.{platform.system()}-{platform.machine()}.so"
NS, NIN, NOUT = 16, len(INPUTS), len(OUTPUTS)    # NS: kernel.c's largest state vector
QUEUE = QUEUE_CAPACITY      # kernel.c's STEER_QUEUE
_D = ctypes.c_double


class V4Diag(ctypes.Structure):
    _fields_ = [(n, _D) for n in ("accel", "fz_f", "fz_r", "lift_off", "tau_e", "tau_i", "tau_t", "phi")] + [
        ("front", _D * 3), ("rear", _D * 3)] + [(n, _D) for n in ("drag", "tau_b", "locked", "throttle",
                                                                   "applied", "engagement", "steer_rate",
                                                                   "kappa", "tan_d", "sec_d", "cos_p", "sin_p")]


class V4Sim(ctypes.Structure):
    """Mirror of kernel.c's V4Sim (the kernel's whole mutable state; V4Params stays opaque)."""
    _fields_ = [("inputs", _D * NIN)] + [(n, _D) for n in (
        "weight_along", "weight_normal", "gravity_along", "ratio", "gear_engaged", "epb_rate", "has_shift",
        "shift_end", "has_kink", "epb_kink", "hold_count", "hold_speed", "evaluations", "time")] + [
        ("state", _D * NS), ("inputs_held", ctypes.c_int), ("h", _D), ("steps", _D), ("rejected", _D),
        ("has_step", ctypes.c_int), ("t0", _D), ("y0", _D * NS), ("stages", (_D * NS) * 7), ("t1", _D),
        ("y1", _D * NS), ("k1", _D * NS), ("end_diag", V4Diag), ("outputs", _D * NOUT), ("sin_slope", _D),
        ("hold_wheel", (_D * 2) * 4)] + [(n, _D) for n in (
        "steer_cmd", "steer_rate", "has_steer_kink", "steer_kink", "queue_head", "queue_count")] + [
        ("queue_time", _D * QUEUE), ("queue_value", _D * QUEUE)]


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
    S, buf, vec = ctypes.POINTER(V4Sim), ctypes.c_char_p, ctypes.POINTER(_D)
    lib.v4_setup.argtypes = [buf, vec, buf, ctypes.c_int]
    lib.v4_init.argtypes = [buf, S, vec, _D, buf, ctypes.c_int]
    lib.v4_set_inputs.argtypes = [buf, S, vec, buf, ctypes.c_int]
    lib.v4_advance_to.argtypes = [buf, S, _D, buf, ctypes.c_int]
    lib.v4_evaluate.argtypes = [buf, S, vec, _D, vec, vec]
    lib.v4_check_sim.argtypes = [buf, S, buf, ctypes.c_int]
    lib.v4_layout.argtypes = [buf, ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_int)]
    sizes = (ctypes.c_int(), ctypes.c_int())
    lib.v4_sizes(ctypes.byref(sizes[0]), ctypes.byref(sizes[1]))
    if sizes[1].value != ctypes.sizeof(V4Sim):
        return None        # a library built from another version of kernel.c
    lib.params_size = sizes[0].value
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


def make_simulator(model, compiled=True, start_time=0.0):
    backend = CompiledSimulator if compiled and available() else Simulator
    return backend(model, start_time)


_TYPED = {"Real": float, "Integer": int, "Boolean": bool}


def _vector(values):
    return (_D * len(values))(*(float(x) for x in values))


class CompiledSimulator:
    """model.Simulator's interface over the compiled kernel (time, state, outputs, output_vector,
    set_inputs, advance_to, snapshot, restore)."""
    backend = "compiled"

    def __init__(self, model, start_time=0.0):
        self.model = model
        self._lib = _lib()
        self._msg = ctypes.create_string_buffer(512)
        self._p = ctypes.create_string_buffer(self._lib.params_size)
        self._check(self._lib.v4_setup(self._p, _vector([model.params[v.name] for v in PARAMETERS]),
                                       self._msg, 512), ValueError)
        ns, nnorm = ctypes.c_int(), ctypes.c_int()
        self._lib.v4_layout(self._p, ctypes.byref(ns), ctypes.byref(nnorm))
        self.ns = ns.value
        assert (self.ns, nnorm.value) == (len(model.state_names), len(model.nominal)), "kernel.c and model.py disagree"
        self._s = V4Sim()
        self._inputs = (_D * NIN)()
        self._check(self._lib.v4_init(self._p, self._s, _vector(model.inputs), start_time, self._msg, 512))
        self.output_vector = self._s.outputs

    def _check(self, status, error=PhysicsError):
        if status:
            raise error(self._msg.value.decode())

    @property
    def time(self):
        return self._s.time

    @property
    def evaluations(self):
        return int(self._s.evaluations)

    @property
    def state(self):
        return list(self._s.state)[:self.ns]

    @property
    def outputs(self):
        values = list(self._s.outputs)
        return {v.name: _TYPED[v.type](x) for v, x in zip(OUTPUTS, values)}

    def set_inputs(self, *inputs):
        """As Simulator.set_inputs (INPUTS order; trailing ones may be left out)."""
        buf = self._inputs                 # preallocated: this runs at every communication step
        if len(inputs) < NIN:
            buf[:] = self._s.inputs
        buf[:len(inputs)] = inputs
        self._check(self._lib.v4_set_inputs(self._p, self._s, buf, self._msg, 512), ValueError)

    def advance_to(self, t_end):
        self._check(self._lib.v4_advance_to(self._p, self._s, t_end, self._msg, 512))

    def evaluate(self, y, accel_guess=0.0):
        """(derivatives, output values) at state y under the held inputs (for tests)."""
        d, out = (_D * NS)(), (_D * NOUT)()
        if self._lib.v4_evaluate(self._p, self._s, _vector(list(y) + [0.0] * (NS - len(y))), accel_guess, d, out):
            raise PhysicsError("normal-load loop did not converge")
        return list(d)[:self.ns], list(out)

    def snapshot(self):
        """The kernel's whole state, bit for bit (hex of the V4Sim struct, JSON-able)."""
        return {"backend": self.backend,
                "sim": ctypes.string_at(ctypes.addressof(self._s), ctypes.sizeof(V4Sim)).hex()}

    @classmethod
    def restore(cls, model, snap):
        """A simulator of `model` in the state `snap` (from snapshot()). Every field is checked
        (state_check), and the quantities the kernel derives from the held inputs and the
        parameters must be those it derives itself; a malformed state raises
        state_check.InvalidState naming the problem."""
        if not (isinstance(snap, dict) and set(snap) == {"backend", "sim"} and isinstance(snap["sim"], str)):
            raise state_check.InvalidState("not a snapshot of the compiled kernel")
        try:
            raw = bytes.fromhex(snap["sim"])
        except ValueError:
            raise state_check.InvalidState("the compiled kernel's state is not hexadecimal") from None
        if len(raw) != ctypes.sizeof(V4Sim):
            raise state_check.InvalidState(f"compiled-kernel state of {len(raw)} bytes, this kernel's has "
                                           f"{ctypes.sizeof(V4Sim)} (another version of kernel.c)")
        s = V4Sim.from_buffer_copy(raw)
        if s.has_step not in (0, 1) or s.inputs_held not in (0, 1):
            raise state_check.InvalidState("the kernel's flags are not 0 or 1")
        held = state_check.inputs(list(s.inputs))
        state_check.integrator(s.time, s.h, s.steps, s.rejected, s.t1, s.t0 if s.has_step else None)
        for name in ("state", "y1", "k1") + (("y0",) if s.has_step else ()):
            state_check.vector(name, list(getattr(s, name)), NS)
        for i, stage in enumerate(s.stages if s.has_step else ()):
            state_check.vector(f"stage {i + 1}", list(stage), NS)
        state_check.outputs(list(s.outputs))
        diag = s.end_diag
        for name, ctype in V4Diag._fields_:
            value = getattr(diag, name)
            state_check.vector(f"end diagnostics {name}", list(value) if hasattr(value, "__len__") else [value],
                               len(value) if hasattr(value, "__len__") else 1)
        sim = cls(model)
        if sim._lib.v4_check_sim(sim._p, s, sim._msg, 512):
            raise state_check.InvalidState(sim._msg.value.decode())
        ctypes.memmove(ctypes.addressof(sim._s), raw, len(raw))
        return sim
