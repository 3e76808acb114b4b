"""Differential test of the two plants (issue 19): seeded random FMI call sequences, the same on the
pythonfmu FMU (through its loader) and on the native FMU, must give the same status, the same
messages and the same values, call by call.

A sequence is a fresh instance of each FMU and SEQUENCE_CALLS calls drawn from the whole API a
co-simulation master can use: the life cycle in and out of order, setters with valid, out-of-range,
non-finite, wrong-type and unknown value references, getters of every kind, steps of good and bad
sizes and times, FMU states (get, set, serialize, deserialize, corrupted bytes), status queries,
debug logging with an unknown category, reset. They run in a subprocess (this file as a script),
so a crash fails the test with the seed and call it happened in instead of taking pytest down.

The same sequences run on the controller (the interface rules) and on the native plant's FMI 3.0
edition (the rules, and call by call the FMI 2.0 edition's statuses, values and messages, the API's
names mapped; FMI 2.0's status queries and its separate fmi2SetupExperiment have no FMI 3.0
counterpart, and FMI 3.0 refuses String access with a message of its own).

Compared exactly: statuses, messages (text), values (floats bit for bit, NaN equal to NaN). The
differences that remain by design (docs/reliability.md) are normalised, each named here:
- DIFFERENT_SIZES: the serialized state sizes (the native state is a fixed C struct, the pythonfmu
  one JSON in the loader's envelope), so a "needs a state and N bytes" message has other numbers.
"""
import ctypes
import json
import math
import random
import re
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
SEQUENCES, SEQUENCE_CALLS, CHUNKS = 160, 30, 2
CONTROLLER_SEQUENCES = 80
FMI3_SEQUENCES = 80
FMI3_RENAMES = {"fmi2": "fmi3", "Real": "Float64", "Integer": "Int32", "FMUstate": "FMUState",
                "DeSerialize": "Deserialize"}
FMI3_NAMES = re.compile("|".join(FMI3_RENAMES))
SEED = 20261215
TIME_BOX = 120
DIFFERENT_SIZES = re.compile(r"needs a state and \d+ bytes")


# ---- the sequences (run in the subprocess) -----------------------------------------------------
class Plant:
    """One instance and its log, through fmpy's raw ctypes functions (status and values both)."""

    def __init__(self, unzipdir, name):
        sys.path.insert(0, str(HERE))
        from fmi_host import Host

        self.host = Host(unzipdir, name=name)
        self.fmu, self.log = self.host.fmu, self.host.messages
        self.state = None

    def call(self, name, *args):
        """The status of fmi2<name>(component, *args), straight from the binary (fmpy's wrappers
        raise above fmi2Warning; argument types as fmpy declares them)."""
        return getattr(self.fmu.dll, f"fmi2{name}")(self.fmu.component, *args)


STATE_OPS = ("getstate", "freestate", "setstate", "roundtrip", "corrupt")
STATE_API = {2: ("GetFMUstate", "SetFMUstate", "FreeFMUstate", "SerializedFMUstateSize", "SerializeFMUstate",
                 "DeSerializeFMUstate"),
             3: ("GetFMUState", "SetFMUState", "FreeFMUState", "SerializedFMUStateSize", "SerializeFMUState",
                 "DeserializeFMUState")}


def apply_state(plant, call, version, state_type, byte_type):
    """The FMU-state calls of apply() in FMI `version` (2 or 3)."""
    get, set_, free, size_of, serialize, deserialize = STATE_API[version]
    op = call[0]
    if op == "getstate":
        state = state_type()
        status = plant.call(get, ctypes.byref(state))
        if status == 0:
            if plant.state is not None:
                plant.call(free, ctypes.byref(plant.state))
            plant.state = state
        return status, None
    if op == "freestate":
        if plant.state is None:
            return plant.call(free, None), None
        status = plant.call(free, ctypes.byref(plant.state))
        plant.state = None
        return status, None
    if plant.state is None:
        return "no state", None
    if op == "setstate":
        return plant.call(set_, plant.state), None
    size = ctypes.c_size_t()
    status = plant.call(size_of, plant.state, ctypes.byref(size))
    data = (byte_type * size.value)()
    status = max(status, plant.call(serialize, plant.state, data, size))
    raw = bytearray(bytes(data))
    if op == "corrupt":          # one bit flipped in the payload (past both headers)
        _, offset, bit = call
        raw[offset % (len(raw) - 24) + 24] ^= 1 << bit
    state = state_type()
    buffer = (byte_type * len(raw)).from_buffer(raw)
    status = max(status, plant.call(deserialize, buffer, len(raw), ctypes.byref(state)))
    if status == 0:
        status = plant.call(set_, state)
        plant.call(free, ctypes.byref(state))
    return status, None


class Plant3(Plant):
    """The FMI 3.0 edition of the native plant, driven by the same calls (tests/fmi_host.py Host3):
    the start time of "setup" goes to fmi3EnterInitializationMode, the FMI 2.0 status queries have
    no FMI 3.0 counterpart (answered "n/a"), the types are Float64, Int32, Boolean and String."""

    def __init__(self, unzipdir, name):
        sys.path.insert(0, str(HERE))
        from fmi_host import Host3

        self.host = Host3(unzipdir, name=name)
        self.fmu, self.log = self.host.fmu, self.host.messages
        self.state = None
        self.start_time = 0.0

    def call(self, name, *args):
        return getattr(self.fmu.dll, f"fmi3{name}")(self.fmu.component, *args)


FMI3_TYPES = {"Real": ("Float64", ctypes.c_double), "Integer": ("Int32", ctypes.c_int32),
              "Boolean": ("Boolean", ctypes.c_bool), "String": ("String", ctypes.c_char_p)}


def apply3(plant, call, clock):
    """apply() for Plant3."""
    from fmpy.fmi3 import fmi3FMUState

    op = call[0]
    vr_array = (lambda vrs: (ctypes.c_uint * len(vrs))(*vrs))
    if op == "setup":
        plant.start_time = call[1]
        clock[1] = call[1]
        return 0, None
    if op == "enter":
        return plant.call("EnterInitializationMode", False, 0.0, plant.start_time, False, 0.0), None
    if op in ("exit", "terminate", "reset"):
        status = plant.call({"exit": "ExitInitializationMode", "terminate": "Terminate", "reset": "Reset"}[op])
        if op == "exit" and status == 0:
            clock[0] = clock[1]
        if op == "reset":
            clock[:] = [0.0, 0.0]
            plant.start_time = 0.0
        return status, None
    if op == "step":
        _, h, shift = call
        t = clock[0] + shift
        event, terminate, early, last = ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool(), ctypes.c_double()
        status = plant.call("DoStep", t, h, True, ctypes.byref(event), ctypes.byref(terminate), ctypes.byref(early),
                            ctypes.byref(last))
        if status == 0:
            clock[0] = t + h
        return status, None
    if op in ("set", "get"):
        kind, vrs = call[1], call[2]
        name, ctype = FMI3_TYPES[kind]
        if op == "set":
            values = [bool(v) if kind == "Boolean" else int(v) if kind == "Integer" else v for v in call[3]]
            return plant.call(f"Set{name}", vr_array(vrs), len(vrs), (ctype * len(values))(*values), len(values)), None
        out = (ctype * len(vrs))()
        status = plant.call(f"Get{name}", vr_array(vrs), len(vrs), out, len(vrs))
        return status, [_value(kind, x) for x in out]
    if op in STATE_OPS:
        return apply_state(plant, call, 3, fmi3FMUState, ctypes.c_uint8)
    if op in ("realstatus", "boolstatus", "status", "intstatus"):
        return "n/a", None
    if op == "logging":
        categories = (ctypes.c_char_p * 1)(call[1].encode())
        return plant.call("SetDebugLogging", True, 1, categories), None
    raise ValueError(op)


def draw_calls(rng, md_vars):
    """SEQUENCE_CALLS call descriptions (plain data, so both plants get the same)."""
    by_type = {t: [v.valueReference for v in md_vars if v.type == t] for t in ("Real", "Integer", "Boolean")}
    settable = [v for v in md_vars if v.causality in ("parameter", "input")]
    n = len(md_vars)
    unknown = [n, 99999, 2 ** 32 - 1]
    calls, have_state = [], False
    if rng.random() < 0.8:           # most sequences start with a sound initialization
        calls += [("setup", rng.choice([0.0, 0.0, 0.0, 5.0])), ("enter",), ("exit",)]
    while len(calls) < SEQUENCE_CALLS:
        r = rng.random()
        if r < 0.32:
            if rng.random() < 0.7:       # a good step (sizes as masters use them)
                calls.append(("step", rng.choice([0.01, 0.01, 0.001, 0.05]), 0.0))
            else:
                calls.append(("step", rng.choice([0.01, 1e-13, 0.0, -0.01, math.inf, math.nan, 1e9, 1000.5]),
                              rng.choice([0.0, 0.0, 0.5, -0.01, math.nan])))
        elif r < 0.42:
            kind = rng.choice(["Real", "Integer", "Boolean"])
            vr = rng.choice(by_type[kind] + unknown + [rng.randrange(n)])
            var = next((v for v in md_vars if v.valueReference == vr), None)
            if kind == "Real":
                lo = float(var.min) if var is not None and var.min is not None else -10.0
                hi = float(var.max) if var is not None and var.max is not None else 10.0
                value = rng.choice([rng.uniform(lo, hi)] * 5 + [hi + abs(hi) + 1.0, math.nan, -math.inf])
            elif kind == "Integer":
                value = rng.choice([-1, 0, 1, 2, 3])
            else:
                value = rng.random() < 0.5
            calls.append(("set", kind, [vr], [value]))
        elif r < 0.56:
            var = rng.choice(settable)
            kind = var.type
            lo, hi = (float(var.min), float(var.max)) if var.min is not None else (0.0, 1.0)
            value = {"Real": rng.uniform(lo, hi), "Integer": rng.randint(int(lo), int(hi)),
                     "Boolean": rng.random() < 0.5}[kind]
            calls.append(("set", kind, [var.valueReference], [value]))
        elif r < 0.66:
            kind = rng.choice(["Real", "Real", "Integer", "Boolean", "String"])
            pool = by_type.get(kind, []) + unknown + [rng.randrange(n)]
            calls.append(("get", kind, [rng.choice(pool) for _ in range(rng.randint(1, 4))]))
        elif r < 0.80:
            op = rng.choice(["setstate", "roundtrip", "corrupt", "freestate", "getstate"]) if have_state else "getstate"
            have_state = op != "freestate"
            calls.append((op, rng.randrange(24, 2000), rng.randrange(8)))
        elif r < 0.88:
            calls.append((rng.choice(["realstatus", "boolstatus", "status", "intstatus"]),))
        elif r < 0.94:
            calls.append((rng.choice(["setup", "enter", "exit", "terminate", "reset"]),
                          rng.choice([0.0, 0.0, 5.0, math.nan, 1e17])))
        else:
            calls.append(("logging", rng.choice(["logAll", "logStatusError", "noSuchCategory"])))
    return calls[:SEQUENCE_CALLS]


def _typed_array(kind, values):
    ctype = {"Real": ctypes.c_double, "Integer": ctypes.c_int, "Boolean": ctypes.c_int,
             "String": ctypes.c_char_p}[kind]
    return (ctype * len(values))(*values)


def _value(kind, x):
    if kind == "Real":
        return "nan" if math.isnan(x) else x.hex()
    if kind == "String":
        return x.decode() if x is not None else None
    return int(x)


def apply(plant, call, clock):
    """Make one call; returns (status, values) in plain data. clock: [the time the master
    believes the FMU is at, the start time it set]."""
    from fmpy.fmi2 import fmi2FMUstate

    op = call[0]
    vr_array = (lambda vrs: (ctypes.c_uint * len(vrs))(*vrs))
    if op == "setup":
        status = plant.call("SetupExperiment", 0, 0.0, call[1], 0, 0.0)
        if status == 0:
            clock[1] = call[1]
        return status, None
    if op in ("enter", "exit", "terminate", "reset"):
        name = {"enter": "EnterInitializationMode", "exit": "ExitInitializationMode", "terminate": "Terminate",
                "reset": "Reset"}[op]
        status = plant.call(name)
        if op == "exit" and status == 0:
            clock[0] = clock[1]
        if op == "reset":           # (a state taken before stays valid: it may be set afterwards)
            clock[:] = [0.0, 0.0]
        return status, None
    if op == "step":
        _, h, shift = call
        t = clock[0] + shift
        status = plant.call("DoStep", t, h, 1)
        if status == 0:
            clock[0] = t + h
        return status, None
    if op == "set":
        _, kind, vrs, values = call
        values = [int(v) if kind != "Real" else v for v in values]
        return plant.call(f"Set{kind}", vr_array(vrs), len(vrs), _typed_array(kind, values)), None
    if op == "get":
        _, kind, vrs = call
        out = _typed_array(kind, [None if kind == "String" else 0] * len(vrs))
        status = plant.call(f"Get{kind}", vr_array(vrs), len(vrs), out)
        return status, [_value(kind, x) for x in out]
    if op in STATE_OPS:
        return apply_state(plant, call, 2, fmi2FMUstate, ctypes.c_char)
    if op in ("realstatus", "boolstatus", "status", "intstatus"):
        kind = {"realstatus": (2, ctypes.c_double), "boolstatus": (3, ctypes.c_int), "status": (0, ctypes.c_int),
                "intstatus": (0, ctypes.c_int)}[op]
        value = kind[1]()
        name = {"realstatus": "GetRealStatus", "boolstatus": "GetBooleanStatus", "status": "GetStatus",
                "intstatus": "GetIntegerStatus"}[op]
        status = plant.call(name, kind[0], ctypes.byref(value))
        return status, (_value("Real", value.value) if op == "realstatus" else int(value.value)) if status == 0 else None
    if op == "logging":
        categories = (ctypes.c_char_p * 1)(call[1].encode())
        return plant.call("SetDebugLogging", 1, 1, categories), None
    raise ValueError(op)


def run_sequences(dirs, chunk, sequences):
    """Print the trace of every sequence of this chunk on every FMU of `dirs` ({kind: unzipdir},
    the same calls for all, drawn from the first one's variables)."""
    from fmpy.model_description import read_model_description

    md_vars = read_model_description(next(iter(dirs.values()))).modelVariables
    for seq in range(chunk, sequences, CHUNKS):
        rng = random.Random(SEED * 7919 + seq)
        calls = draw_calls(rng, md_vars)
        print(json.dumps({"start": seq}), flush=True)
        trace = {}
        for kind, unzipdir in dirs.items():
            fmi3 = kind == "fmi3"
            plant, clock, rows = (Plant3 if fmi3 else Plant)(unzipdir, name="diff"), [0.0, 0.0], []
            plant.call("SetDebugLogging", 1, 0, None)                       # every message
            for call in calls:
                before = len(plant.log)
                status, values = (apply3 if fmi3 else apply)(plant, call, clock)
                messages = [DIFFERENT_SIZES.sub("needs a state and N bytes", m) for _, m in plant.log[before:]]
                rows.append([status, values, messages, [s for s, _ in plant.log[before:]]])
            if plant.state is not None:
                plant.call("FreeFMUState" if fmi3 else "FreeFMUstate", ctypes.byref(plant.state))
            plant.call("FreeInstance")
            trace[kind] = rows
        print(json.dumps({"sequence": seq, "calls": [list(map(_plain, c)) for c in calls], **trace}), flush=True)


def check_rules(kind, seq, calls, rows):
    """The interface rules every FMU keeps at every call, whatever came before."""
    for i, (call, (status, _, messages, _)) in enumerate(zip(calls, rows)):
        where = f"{kind}, sequence {seq}, call {i} {call}: {status} {messages}"
        assert status != 4, where                                     # never fmi2Fatal
        if status in (2, 3) and call[0] != "intstatus":
            assert messages, where                                    # never refused without a message
        if call[0] in ("setstate", "roundtrip"):
            assert status in (0, "no state"), where                   # every state it produced restores
        if call[0] == "corrupt":
            assert status in (3, "no state"), where                   # a corrupted one never


def _plain(x):
    return repr(x) if isinstance(x, float) else x


# ---- the test ---------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def dirs(pythonfmu_fmu, native_fmu, tmp_path_factory):
    from fmi_host import extract

    return (extract(pythonfmu_fmu, tmp_path_factory.mktemp("diff_py")),
            extract(native_fmu, tmp_path_factory.mktemp("diff_native")))


def _run_chunks(dirs, sequences):
    """The traces of `sequences` sequences on the FMUs `dirs`, CHUNKS subprocesses at once; fails
    naming the sequence a subprocess crashed in."""
    from concurrent.futures import ThreadPoolExecutor

    def run(chunk):
        return subprocess.run([sys.executable, str(Path(__file__).resolve()), json.dumps({k: str(d) for k, d in dirs.items()}),
                               str(chunk), str(sequences)], capture_output=True, text=True, timeout=TIME_BOX, cwd=HERE)
    with ThreadPoolExecutor(max_workers=CHUNKS) as pool:
        procs = list(pool.map(run, range(CHUNKS)))
    done = []
    for proc in procs:
        lines = [json.loads(line) for line in proc.stdout.splitlines() if line.startswith("{")]
        started = [x["start"] for x in lines if "start" in x]
        done += [x for x in lines if "sequence" in x]
        assert proc.returncode == 0 and len(started) == len([x for x in lines if "sequence" in x]), (
            f"ended with {proc.returncode} in sequence {started[-1] if started else None}: {proc.stderr[-3000:]}")
    assert len(done) == sequences
    return done


@pytest.fixture(scope="module")
def traces(dirs):
    return _run_chunks({"pythonfmu": dirs[0], "native": dirs[1]}, SEQUENCES)


def test_every_call_keeps_the_interface_rules(traces):
    for seq in traces:
        for kind in ("pythonfmu", "native"):
            check_rules(kind, seq["sequence"], seq["calls"], seq[kind])


def test_the_controller_keeps_the_interface_rules(tmp_path_factory):
    """The same kind of sequences on the parking controller FMU (it has no twin to compare with)."""
    from vehicle4wd_build import fmus as build_fmu
    from fmi_host import extract

    fmu = build_fmu.build_controller(tmp_path_factory.mktemp("diff_ctl") / "ParkingController.fmu")
    done = _run_chunks({"controller": extract(fmu, tmp_path_factory.mktemp("diff_ctl_x"))}, CONTROLLER_SEQUENCES)
    for seq in done:
        check_rules("controller", seq["sequence"], seq["calls"], seq["controller"])


def test_the_fmi3_edition_keeps_the_interface_rules(native_fmu, tmp_path_factory):
    """The same sequences on the FMI 3.0 edition of the native plant (its calls mapped to FMI 3.0),
    and where a call means the same in both editions the same status and values as the FMI 2.0
    edition; messages alike but for the API's names (fmi3 for fmi2, Float64 for Real, Int32 for
    Integer)."""
    from vehicle4wd_build import fmus as build_fmu
    from fmi_host import extract

    fmu = build_fmu.build_native_fmi3(tmp_path_factory.mktemp("diff_fmi3") / "Vehicle4WD_native_fmi3.fmu")
    dirs = {"native": extract(native_fmu, tmp_path_factory.mktemp("diff_fmi3_n")),
            "fmi3": extract(fmu, tmp_path_factory.mktemp("diff_fmi3_x"))}
    done = _run_chunks(dirs, FMI3_SEQUENCES)
    compared = 0
    for seq in done:
        check_rules("fmi3", seq["sequence"], seq["calls"], seq["fmi3"])
        for i, (call, a, b) in enumerate(zip(seq["calls"], seq["native"], seq["fmi3"])):
            if call[0] == "setup" and a[0] != 0:
                break           # refused by FMI 2.0 at once, by FMI 3.0 at its enter: the editions part here
            if call[0] == "setup" or b[0] == "n/a" or call[0] in ("get", "set") and call[1] == "String":
                continue        # FMI 3.0 has no such call (the start time goes with enter); its String
                                # access has a message of its own (the FMU has no String variable)
            a_messages = [FMI3_NAMES.sub(lambda m: FMI3_RENAMES[m.group(0)], m) for m in a[2]]
            if any("String" in m for m in a_messages + b[2]):       # (reported again by a step)
                a_messages = b[2] = None
            assert (a[0], a[1], a_messages) == (b[0], b[1], b[2]), (
                f"sequence {seq['sequence']}, call {i} {call}:\n fmi2 {a}\n fmi3 {b}")
            compared += 1
    calls = sum(len(seq["calls"]) for seq in done)
    print(f"FMI 3.0 edition: {len(done)} sequences, {calls} calls, {compared} compared with the FMI 2.0 edition")
    assert len(done) == FMI3_SEQUENCES and compared >= calls // 2, (compared, calls)


def test_both_plants_answer_every_call_alike(traces):
    sequences, calls = 0, 0
    for seq in traces:
        for i, (call, a, b) in enumerate(zip(seq["calls"], seq["pythonfmu"], seq["native"])):
            assert a == b, (f"sequence {seq['sequence']}, call {i} {call}:\n pythonfmu {a}\n native    {b}\n"
                            f"calls before: {seq['calls'][:i]}")
        sequences += 1
        calls += len(seq["calls"])
    assert sequences == SEQUENCES and calls >= 3000, (sequences, calls)


if __name__ == "__main__":
    sys.path.insert(0, str(HERE))
    from fmi_host import exit_without_pythonfmu_exit_bug

    run_sequences(json.loads(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]))
    exit_without_pythonfmu_exit_bug()
