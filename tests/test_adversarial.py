"""Adversarial calls a master can make (issue 12), each group in its own time-boxed process.

The FMU runs inside the process that loads it, so a case that crashed it would take pytest down
with it: every group of cases runs in a subprocess (this file run as a script) that prints one
JSON line per case; the test asserts the process ended normally within its time box and checks
every case's outcome: no fmi2Fatal, every refusal carries an error message, no fmi2OK with a
non-finite output, and the instance still works afterwards. A crash names the case it happened
in (each case announces itself before it runs).
"""
import json
import math
import random
import subprocess
import sys
from pathlib import Path

import pytest

from fmi_host import DISCARD, ERROR, FATAL, OK, Host, exit_without_pythonfmu_exit_bug, extract
from vehicle4wd.parameters import INPUTS, PARAMETERS, tc_names

FMU_KINDS = ("pythonfmu",)
HERE = Path(__file__).resolve().parent
TIME_BOX = 240            # s, per group process
OUTPUTS = ("vehicle_speed", "engine_speed", "acceleration", "NF", "NR", "position", "wheel_speed",
           "engine_torque", "brake_torque", "throttle_effective")
FUZZ_SEED, FUZZ_DRAWS, FUZZ_CHUNKS = 20261214, 240, 2
FUZZ_STEPS, FUZZ_PYTHON_EVERY = 50, 12          # 0.5 s per draw; every 12th draw on the Python backend
LEAK_CYCLES, LEAK_LIMIT_KB = 300, 10.0


# ---- the cases (run in the subprocess) -----------------------------------------------------
def finite_outputs(host):
    return all(math.isfinite(x) for x in host.fmu.getReal(host.vr(OUTPUTS)))


def recovers(host):
    """After a refusal: the next step may report the refused call once (fmi2Discard); then the
    instance steps normally from where it was."""
    status = host.step()
    if status == DISCARD:
        status = host.step()
    return status == OK and finite_outputs(host)


def outcome(host, statuses, **extra):
    return dict(statuses=statuses, errors=host.errors()[-3:], fatal=FATAL in statuses, **extra)


def step_cases():
    inf, nan = math.inf, math.nan
    for compiled in (True, False):
        for t_shift, h in ((0.0, inf), (0.0, -inf), (0.0, nan), (0.0, 0.0), (0.0, -0.01), (0.0, 1e9),
                           (0.0, 1000.5), (0.0, 5e-324), (nan, 0.01), (inf, 0.01), (-inf, 0.01)):
            if not compiled and (t_shift or h in (-inf, 0.0, -0.01, 5e-324)):
                continue           # the Python backend sees the same refusals; keep the costly ones
            def case(host, t_shift=t_shift, h=h, compiled=compiled):
                host.initialize(use_compiled_kernel=compiled)
                host.step(), host.step()
                n = len(host.errors())
                status, _ = host.call("doStep", currentCommunicationPoint=host.time + t_shift,
                                      communicationStepSize=h)
                return outcome(host, [status], refused=status != OK, message=len(host.errors()) > n,
                               recovered=recovers(host))
            yield f"doStep(t{'+' + repr(t_shift) if t_shift else ''}, {h!r}) compiled={compiled}", case

    def below_resolution(host):
        host.initialize(start_time=1e9)
        status, _ = host.call("doStep", currentCommunicationPoint=1e9, communicationStepSize=1e-9)
        return outcome(host, [status], refused=status != OK, message=bool(host.errors()), recovered=recovers(host))
    yield "doStep below the time resolution (t = 1e9, h = 1e-9)", below_resolution


def start_time_cases():
    def start_5(host):
        host.initialize(start_time=5.0)
        first = host.step()
        n = len(host.errors())
        wrong, _ = host.call("doStep", currentCommunicationPoint=0.0, communicationStepSize=0.01)
        return outcome(host, [first, wrong], refused=wrong != OK, message=len(host.errors()) > n,
                       recovered=first == OK and finite_outputs(host) and recovers(host))
    yield "setupExperiment(startTime=5): steps from 5, not from 0", start_5

    def refused_start(host, start_time):
        """fmi2SetupExperiment refuses the start time with fmi2Error (through the loader), the
        FMU initializes at 0"""
        status, _ = host.call("setupExperiment", startTime=start_time)
        host.fmu.enterInitializationMode()
        host.fmu.exitInitializationMode()
        return status

    def start_nan(host):
        status = refused_start(host, math.nan)
        host.time = 0.0
        return outcome(host, [status], refused=True, message=any("start time" in m for m in host.errors()),
                       recovered=status == ERROR and recovers(host))
    yield "setupExperiment(startTime=nan): refused, the FMU starts at 0", start_nan

    def start_huge(host):
        refused_start(host, 1e17)
        status, _ = host.call("doStep", currentCommunicationPoint=1e17, communicationStepSize=0.01)
        host.time = 0.0
        return outcome(host, [status], refused=status != OK,
                       message=any("start time" in m for m in host.errors()), recovered=recovers(host))
    yield "setupExperiment(startTime=1e17): refused (no time resolution), the FMU starts at 0", start_huge


def value_cases(md_vars):
    vr = {v.name: v.valueReference for v in md_vars}
    calls = []
    for bad in (99999, 2 ** 32 - 1, len(md_vars)):
        calls += [(f"setReal([{bad}])", "setReal", [bad], [1.0]), (f"getReal([{bad}])", "getReal", [bad]),
                  (f"setInteger([{bad}])", "setInteger", [bad], [1]), (f"getInteger([{bad}])", "getInteger", [bad]),
                  (f"setBoolean([{bad}])", "setBoolean", [bad], [True]), (f"getBoolean([{bad}])", "getBoolean", [bad]),
                  (f"setString([{bad}])", "setString", [bad], ["x"]), (f"getString([{bad}])", "getString", [bad])]
    calls += [("getInteger(mass)", "getInteger", [vr["mass"]]), ("setInteger(mass)", "setInteger", [vr["mass"]], [2]),
              ("setBoolean(throttle)", "setBoolean", [vr["throttle"]], [True]),
              ("getReal(gear)", "getReal", [vr["gear"]]), ("setReal(gear)", "setReal", [vr["gear"]], [0.5]),
              ("getReal(use_compiled_kernel)", "getReal", [vr["use_compiled_kernel"]]),
              ("getBoolean(vehicle_speed)", "getBoolean", [vr["vehicle_speed"]]),
              ("setInteger(vehicle_speed)", "setInteger", [vr["vehicle_speed"]], [3]),
              ("getString(mass)", "getString", [vr["mass"]]), ("setString(throttle)", "setString", [vr["throttle"]], ["1"]),
              ("getReal(mass, 99999, throttle)", "getReal", [vr["mass"], 99999, vr["throttle"]])]
    for name, fn, *args in calls:
        def case(host, fn=fn, args=args):
            host.initialize()
            host.step()
            n = len(host.errors())
            status, result = raw_get(host, fn, args[0]) if fn.startswith("get") else host.call(fn, *args)
            if fn == "getString" and result is not None:
                result = [x.decode() if isinstance(x, bytes) else x for x in result]
            if fn == "getReal" and result is not None:
                result = [None if math.isnan(x) else x for x in result]
            return outcome(host, [status], refused=True, message=len(host.errors()) > n, result=result,
                           recovered=recovers(host))
        yield name, case


def raw_get(host, fn, vrs):
    """(status, values) of a getter straight from the binary (fmpy raises at fmi2Error, the
    status of a refused value reference, and loses the values)."""
    import ctypes

    kind = fn[3:]
    ctype = {"Real": ctypes.c_double, "Integer": ctypes.c_int, "Boolean": ctypes.c_int, "String": ctypes.c_char_p}[kind]
    values = (ctype * len(vrs))()
    status = getattr(host.fmu.dll, f"fmi2Get{kind}")(host.fmu.component, (ctypes.c_uint * len(vrs))(*vrs), len(vrs), values)
    return status, [bool(x) if kind == "Boolean" else x for x in values]


def _serialized(host):
    return host.fmu.serializeFMUstate(host.fmu.getFMUstate())


def _edit(data, edit):
    """The state `data` with its JSON edited, in a valid envelope (the adapter's checks behind it)."""
    from state_envelope import identity_of, unwrap, wrap

    state = json.loads(unwrap(data))
    edit(state)
    return wrap(json.dumps(state).encode(), identity_of(data))


def _edit_struct(field, value):
    """Edit one double of the compiled kernel's V4Sim inside a state's hex."""
    import ctypes
    from vehicle4wd import kernel

    def edit(state):
        raw = bytearray(bytes.fromhex(state["sim"]["sim"]))
        offset = getattr(kernel.V4Sim, field).offset
        raw[offset:offset + 8] = bytes(ctypes.c_double(value))
        state["sim"]["sim"] = raw.hex()
    return edit


def state_cases():
    def set_key(path, value):
        def edit(state):
            d = state
            for k in path[:-1]:
                d = d[k]
            d[path[-1]] = value
        return edit

    def drop_key(*path):
        def edit(state):
            d = state
            for k in path[:-1]:
                d = d[k]
            del d[path[-1]]
        return edit

    compiled_edits = {
        "b'{}'": b"{}", "empty bytes": b"", "not UTF-8": b"\xff\xfe\x00" * 5, "a JSON list": b"[1, 2]",
        "truncated": lambda data: data[:len(data) // 2],
        "one bit flipped": lambda data: data[:100] + bytes([data[100] ^ 4]) + data[101:],
        "8 spaces appended": lambda data: data + b" " * 8,
        "envelope of another version": lambda data: data[:4] + b"\x09" + data[5:],
        "format of another version": lambda d: _edit(d, set_key(["format"], 99)),
        "another build": lambda d: _edit(d, set_key(["build"], "vehicle4wd_000000000000")),
        "mass = -1500": lambda d: _edit(d, set_key(["values", "mass"], -1500.0)),
        "mass a string": lambda d: _edit(d, set_key(["values", "mass"], "heavy")),
        "gear 0.5": lambda d: _edit(d, set_key(["values", "gear"], 0.5)),
        "a value missing": lambda d: _edit(d, drop_key("values", "throttle")),
        "unknown mode": lambda d: _edit(d, set_key(["mode"], "flying")),
        "outputs NaN": lambda d: _edit(d, lambda s: s["outputs"].__setitem__(0, math.nan)),
        "unknown backend": lambda d: _edit(d, set_key(["sim", "backend"], "quantum")),
        "kernel struct truncated": lambda d: _edit(d, lambda s: s["sim"].__setitem__("sim", s["sim"]["sim"][:-16])),
        "kernel struct not hex": lambda d: _edit(d, lambda s: s["sim"].__setitem__("sim", "zz" * 100)),
        "kernel time NaN": lambda d: _edit(d, _edit_struct("time", math.nan)),
        "kernel step size 0": lambda d: _edit(d, _edit_struct("h", 0.0)),
        "kernel held throttle 7": lambda d: _edit(d, lambda s: _edit_inputs(s, 2, 7.0)),
        "kernel weight of another mass": lambda d: _edit(d, _edit_struct("weight_normal", 1.0)),
        "sim missing": lambda d: _edit(d, set_key(["sim"], None)),
    }
    python_edits = {
        "python step size 0": lambda d: _edit(d, set_key(["sim", "h"], 0.0)),
        "python time inf": lambda d: _edit(d, set_key(["sim", "time"], "Infinity")),
        "python state NaN": lambda d: _edit(d, set_key(["sim", "state"], [math.nan] * 6)),
        "python negative step count": lambda d: _edit(d, set_key(["sim", "steps"], -1)),
        "python 3 stages": lambda d: _edit(d, lambda s: s["sim"].__setitem__("stages", (s["sim"]["stages"] or [[0.0] * 6] * 7)[:3])),
        "python diagnostics garbage": lambda d: _edit(d, set_key(["sim", "end_diagnostics"], "x")),
        "python t1 before time": lambda d: _edit(d, lambda s: s["sim"].__setitem__("t1", s["sim"]["time"] - 1.0)),
    }
    for compiled, edits in ((True, compiled_edits), (False, python_edits)):
        for name, edit in edits.items():
            def case(host, edit=edit, compiled=compiled):
                host.initialize(use_compiled_kernel=compiled)
                for _ in range(5):
                    host.step()
                good = _serialized(host)
                bad = edit(good) if callable(edit) else edit
                if name == "python time inf":
                    from state_envelope import identity_of, unwrap, wrap
                    bad = wrap(unwrap(bad).replace(b'"Infinity"', b"Infinity"), identity_of(bad))
                host.step()
                n = len(host.errors())
                s1, handle = host.call("deSerializeFMUstate", bad)
                s2 = host.call("setFMUstate", handle)[0] if handle is not None else OK
                return outcome(host, [s1, s2], refused=True,
                               message=any(m.startswith(("fmi2SetFMUstate refused", "fmi2DeSerializeFMUstate refused"))
                                           for m in host.errors()[n:]),
                               error=ERROR in (s1, s2), recovered=recovers(host))
            yield f"state: {name}", case

    def control(host, compiled):
        host.initialize(use_compiled_kernel=compiled)
        for _ in range(5):
            host.step()
        data, t = _serialized(host), host.time
        reference = [host.step() for _ in range(3)] and host.outputs()
        s1, handle = host.call("deSerializeFMUstate", data)
        s2, _ = host.call("setFMUstate", handle)
        host.time = t
        again = [host.step() for _ in range(3)] and host.outputs()
        return outcome(host, [s1, s2], refused=False, message=True, recovered=again == reference)
    yield "state: a good one restores (control, compiled)", lambda host: control(host, True)
    yield "state: a good one restores (control, Python)", lambda host: control(host, False)


def _edit_inputs(state, index, value):
    import ctypes
    from vehicle4wd import kernel

    raw = bytearray(bytes.fromhex(state["sim"]["sim"]))
    offset = kernel.V4Sim.inputs.offset + 8 * index
    raw[offset:offset + 8] = bytes(ctypes.c_double(value))
    state["sim"]["sim"] = raw.hex()


def mode_cases():
    def step_before_init(host):
        status, _ = host.call("doStep", currentCommunicationPoint=0.0, communicationStepSize=0.01)
        return outcome(host, [status], refused=status == ERROR, message=bool(host.errors()),
                       recovered=_initialized_recovers(host))

    def step_in_init_mode(host):
        host.fmu.setupExperiment(startTime=0.0)
        host.fmu.enterInitializationMode()
        status, _ = host.call("doStep", currentCommunicationPoint=0.0, communicationStepSize=0.01)
        host.fmu.exitInitializationMode()
        return outcome(host, [status], refused=status == ERROR, message=bool(host.errors()), recovered=recovers(host))

    def exit_without_enter(host):
        host.fmu.setupExperiment(startTime=0.0)
        s1, _ = host.call("exitInitializationMode")
        s2, _ = host.call("doStep", currentCommunicationPoint=0.0, communicationStepSize=0.01)
        return outcome(host, [s1, s2], refused=s2 != OK, message=bool(host.errors()),
                       recovered=_after_reset_recovers(host))

    def setup_and_enter_after_init(host):
        host.initialize()
        host.step()
        s1, _ = host.call("setupExperiment", startTime=3.0)
        s2, _ = host.call("enterInitializationMode")
        return outcome(host, [s1, s2], refused=True, message=len(host.errors()) >= 2, recovered=recovers(host))

    def step_after_terminate(host):
        host.initialize()
        host.step()
        host.fmu.terminate()
        status, _ = host.call("doStep", currentCommunicationPoint=host.time, communicationStepSize=0.01)
        return outcome(host, [status], refused=status == ERROR, message=bool(host.errors()),
                       recovered=_after_reset_recovers(host))

    def set_after_terminate(host):
        host.initialize()
        host.step()
        host.fmu.terminate()
        s1, _ = host.call("setReal", host.vr(["throttle"]), [0.5])
        s2, _ = host.call("terminate")
        return outcome(host, [s1, s2], refused=True, message=len(host.errors()) >= 2,
                       recovered=_after_reset_recovers(host))

    def parameter_after_init(host):
        host.initialize()
        status, _ = host.call("setReal", host.vr(["mass"]), [2000.0])
        refused = host.step() == DISCARD
        return outcome(host, [status], refused=refused, message=any("fixed parameter" in m for m in host.errors()),
                       recovered=_after_reset_recovers(host))

    yield "doStep before initialization", step_before_init
    yield "doStep in initialization mode", step_in_init_mode
    yield "exitInitializationMode without enter", exit_without_enter
    yield "setupExperiment/enterInitializationMode after initialization", setup_and_enter_after_init
    yield "doStep after terminate", step_after_terminate
    yield "setReal and terminate after terminate", set_after_terminate
    yield "fixed parameter set after initialization", parameter_after_init


def _initialized_recovers(host):
    host.fmu.setupExperiment(startTime=0.0)
    host.fmu.enterInitializationMode()
    host.fmu.exitInitializationMode()
    host.time = 0.0
    return recovers(host)


def _after_reset_recovers(host):
    host.fmu.reset()
    host.initialize()
    return host.step() == OK and finite_outputs(host)


# ---- the in-range fuzz ------------------------------------------------------------------------
def _draw_value(rng, var):
    if var.type == "Boolean":
        return rng.random() < 0.5
    if var.type == "Integer":
        return rng.randint(int(var.min), int(var.max))
    if var.min > 0:
        return math.exp(rng.uniform(math.log(var.min), math.log(var.max)))
    return rng.uniform(var.min, var.max)


CALIBRATION_INPUTS = {"slope": 15.0, "wind_speed": 0.0, "throttle": 0.4, "brake": 0.0, "gear": 1,
                      "parking_brake": False, "fault_wheel_sensor": 0, "fault_brake_efficiency": 1.0,
                      "fault_engine_torque": 1.0}


def fuzz_draw(i):
    """Draw i: every parameter log-uniform in its range (uniform where the range reaches 0 or
    below); the torque-converter tables of the default on even draws, else drawn with sorted
    speed ratios (random tables are mostly refused at initialization); inputs of calibration 1
    or drawn in their ranges (draws 1, 2 mod 4), changed half-way through the run."""
    rng = random.Random(FUZZ_SEED * 1009 + i)
    params = {v.name: _draw_value(rng, v) for v in PARAMETERS if v.type != "Boolean"}
    tables = [n for kind in ("speed_ratio", "torque_ratio", "capacity_factor") for n in tc_names(kind)]
    if i % 2 == 0:
        params.update({v.name: v.start for v in PARAMETERS if v.name in tables})
    else:
        ratios = sorted(rng.uniform(0.0, 0.999) for _ in tc_names("speed_ratio"))
        params.update(zip(tc_names("speed_ratio"), ratios))
    params["use_compiled_kernel"] = i % FUZZ_PYTHON_EVERY != 0
    random_inputs = i % 4 in (1, 2)
    first = {v.name: _draw_value(rng, v) for v in INPUTS} if random_inputs else dict(CALIBRATION_INPUTS)
    second = {v.name: _draw_value(rng, v) for v in INPUTS}
    return params, first, second


def fuzz_case(i):
    def case(host):
        params, first, second = fuzz_draw(i)
        host.initialize(**params, **first)
        statuses = []
        for k in range(FUZZ_STEPS):
            if k == FUZZ_STEPS // 2:
                host.set(**second)
            statuses.append(host.step())
            if statuses[-1] != OK:
                break
            if not finite_outputs(host):
                return outcome(host, statuses, result="non-finite output after fmi2OK")
        init_refused = statuses == [DISCARD] and any("invalid parameters" in m for m in host.errors())
        result = "ok" if statuses[-1] == OK else "refused at initialization" if init_refused else "failed"
        if result == "failed" and params["solver"] == 1 and statuses[-1] == DISCARD and any(
                "failed in the physics" in m for m in host.errors()):
            # RK4 with fixed substeps (up to 0.1 s here) is unstable for stiff draws: the step is
            # refused with the physics' message, and the instance works again after a reset
            result = "fixed step unstable, refused" if _after_reset_recovers(host) else "failed"
        return outcome(host, statuses, result=result)
    return case


def fuzz_cases(chunk):
    for i in range(chunk, FUZZ_DRAWS, FUZZ_CHUNKS):
        yield f"fuzz draw {i}", fuzz_case(i)


# ---- per-build namespace -------------------------------------------------------------------
def namespace_cases(unzipdir):
    def dev_package_imported_first(_host):
        import vehicle4wd.slave as dev   # the checkout's package, as the harness has it
        host = Host(unzipdir, "after_dev")
        host.initialize()
        ok = host.step() == OK
        mods = [m for m in sys.modules if m.startswith("vehicle4wd_") and m.endswith(".slave")]
        own = [sys.modules[m] for m in mods if Path(sys.modules[m].__file__).resolve().is_relative_to(Path(unzipdir).resolve())]
        host.free()
        return dict(statuses=[], errors=[], fatal=False, refused=False, message=True,
                    recovered=ok and len(own) == 1 and own[0] is not dev)
    yield "the FMU runs its own package after the checkout's was imported", dev_package_imported_first

    def two_builds(_host):
        """A second build (another package name, here with a 5 ms step limit) in the same process:
        each FMU keeps running its own code."""
        import re
        import shutil

        other = Path(unzipdir).parent / "other_build"
        if not other.exists():
            shutil.copytree(unzipdir, other)
            res = other / "resources"
            own = next(p.name for p in res.iterdir() if re.fullmatch(r"vehicle4wd_[0-9a-f]{12}", p.name))
            (res / own).rename(res / "vehicle4wd_0123456789ab")
            access = own.replace("vehicle4wd_", "vehicle4wd_fmi_access_")      # the FMI value access of this build
            (res / access).rename(res / "vehicle4wd_fmi_access_0123456789ab")
            slave = res / "vehicle4wd_0123456789ab" / "slave.py"
            slave.write_text(slave.read_text().replace(access, "vehicle4wd_fmi_access_0123456789ab"))
            script = res / f"{(res / 'slavemodule.txt').read_text().strip()}.py"
            (res / "vehicle4wd_slave_0123456789ab.py").write_text(script.read_text().replace(own, "vehicle4wd_0123456789ab"))
            script.unlink()
            (res / "slavemodule.txt").write_text("vehicle4wd_slave_0123456789ab")
            adapter = res / "vehicle4wd_fmi_access_0123456789ab" / "__init__.py"
            adapter.write_text(re.sub(r"(?m)^MAX_COMMUNICATION_STEP = .*$", "MAX_COMMUNICATION_STEP = 0.005",
                                      adapter.read_text()))
        a, b = Host(unzipdir, "build_a"), Host(str(other), "build_b")
        a.initialize()
        b.initialize()
        statuses = [a.step(0.01), b.step(0.01), a.step(0.01), b.step(0.005)]
        a.free()
        b.free()
        return dict(statuses=statuses, errors=[], fatal=FATAL in statuses, refused=False, message=True,
                    recovered=statuses == [OK, DISCARD, OK, OK])
    yield "two builds in one process each run their own code", two_builds


# ---- subprocess driver ----------------------------------------------------------------------
def groups(unzipdir, md_vars):
    return {"steps": step_cases, "start_time": start_time_cases, "values": lambda: value_cases(md_vars),
            "states": state_cases, "modes": mode_cases, "namespace": lambda: namespace_cases(unzipdir),
            **{f"fuzz{c}": (lambda c=c: fuzz_cases(c)) for c in range(FUZZ_CHUNKS)}}


def run_group(unzipdir, group):
    from fmpy.model_description import read_model_description

    md_vars = read_model_description(unzipdir).modelVariables
    for name, case in groups(unzipdir, md_vars)[group]():
        print(json.dumps({"start": name}), flush=True)
        host = Host(unzipdir, name="adversary")
        try:
            result = case(host)
        finally:
            host.free()
        print(json.dumps({"case": name, **result}), flush=True)


def run_leak(unzipdir):
    """KB per instantiate/initialize/step/free cycle over LEAK_CYCLES: RSS, then Python's
    allocations (tracemalloc, which also sees what pythonfmu's binary allocates through Python)."""
    import gc
    import tracemalloc

    def rss_kb():
        with open("/proc/self/status") as f:
            return next(int(line.split()[1]) for line in f if line.startswith("VmRSS"))

    from fmpy.fmi2 import FMU2Slave
    from fmpy.model_description import read_model_description

    md = read_model_description(unzipdir)

    def cycle(i):
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                        instanceName=f"leak{i}")
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.01)
        fmu.terminate()
        fmu.freeInstance()

    for i in range(20):
        cycle(i)
    gc.collect()
    rss0 = rss_kb()                 # RSS first: tracemalloc's own bookkeeping would count in it
    for i in range(LEAK_CYCLES):
        cycle(i)
    gc.collect()
    rss = (rss_kb() - rss0) / LEAK_CYCLES
    tracemalloc.start()
    before = tracemalloc.get_traced_memory()[0]
    for i in range(LEAK_CYCLES):
        cycle(i)
    gc.collect()
    traced = (tracemalloc.get_traced_memory()[0] - before) / 1024 / LEAK_CYCLES
    print(json.dumps({"traced_kb": traced, "rss_kb": rss}), flush=True)


def run_subprocess(unzipdir, *args):
    proc = subprocess.run([sys.executable, str(Path(__file__).resolve()), str(unzipdir), *args],
                          capture_output=True, text=True, timeout=TIME_BOX, cwd=HERE)
    lines = [json.loads(line) for line in proc.stdout.splitlines() if line.startswith("{")]
    return proc, lines


# ---- the tests --------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def unzipdir(pythonfmu_fmu, tmp_path_factory):
    return extract(pythonfmu_fmu, tmp_path_factory.mktemp("adversarial"))


@pytest.fixture(scope="module")
def results(unzipdir):
    """{group: (process, case results)}: the groups run two at a time (the machine has 2 cores)."""
    from concurrent.futures import ThreadPoolExecutor

    names = list(groups(unzipdir, []))
    with ThreadPoolExecutor(max_workers=2) as pool:
        done = dict(zip(names, pool.map(lambda g: run_subprocess(unzipdir, g), names)))
    return done


def _check_group(results, group):
    proc, lines = results[group]
    started = [x["start"] for x in lines if "start" in x]
    cases = [x for x in lines if "case" in x]
    assert proc.returncode == 0 and len(cases) == len(started), (
        f"{group}: process ended with {proc.returncode} in case {started[-1] if started else None!r}:\n"
        f"{proc.stderr[-3000:]}")
    return cases


@pytest.mark.parametrize("group", ["steps", "start_time", "values", "states", "modes", "namespace"])
def test_adversarial_calls_are_refused_with_a_message(results, group):
    cases = _check_group(results, group)
    assert cases
    for c in cases:
        assert not c["fatal"], c
        assert c["message"], ("refused without an error message", c)
        assert c["recovered"], ("the instance does not work after the refusal", c)
        if c["refused"] and c["statuses"] and c["case"].startswith(("doStep", "setupExperiment(startTime=5")):
            assert c["statuses"][-1] != OK, ("a refused step returned fmi2OK", c)
        if group == "states" and c["refused"]:
            assert c["error"], ("a refused state without fmi2Error (from the loader)", c)


def test_getters_answer_refused_value_references_with_sentinels(results):
    cases = {c["case"]: c for c in _check_group(results, "values")}
    for name in ("getReal([99999])", "getInteger([99999])", "getBoolean([99999])", "getString([99999])", "getReal(gear)"):
        assert cases[name]["statuses"] == [ERROR], cases[name]        # fmi2Error (the loader's)
    assert cases["getReal([99999])"]["result"] == [None]            # NaN
    assert cases["getInteger([99999])"]["result"] == [0]
    assert cases["getBoolean([99999])"]["result"] == [False]
    mass_nan_throttle = cases["getReal(mass, 99999, throttle)"]["result"]
    assert mass_nan_throttle[1] is None and mass_nan_throttle[0] == 1500.0 and mass_nan_throttle[2] == 0.4


def test_in_range_fuzz_completes_or_is_refused_at_initialization(results):
    cases = [c for g in range(FUZZ_CHUNKS) for c in _check_group(results, f"fuzz{g}")]
    assert len(cases) == FUZZ_DRAWS
    outcomes = {}
    for c in cases:
        assert not c["fatal"] and c["result"] in ("ok", "refused at initialization", "fixed step unstable, refused"), c
        outcomes[c["result"]] = outcomes.get(c["result"], 0) + 1
    assert outcomes.get("ok", 0) >= FUZZ_DRAWS // 4, outcomes     # the fuzz exercises the physics


def test_per_instance_leak_is_below_10_kb(unzipdir):
    proc, lines = run_subprocess(unzipdir, "--leak")
    assert proc.returncode == 0 and lines, proc.stderr[-3000:]
    leak = lines[-1]
    assert leak["traced_kb"] <= LEAK_LIMIT_KB and leak["rss_kb"] <= LEAK_LIMIT_KB, leak


def test_start_time_gives_the_full_run(pythonfmu_fmu):
    import fmpy

    result = fmpy.simulate_fmu(str(pythonfmu_fmu), start_time=2.0, stop_time=2.5, output_interval=0.01,
                               output=["vehicle_speed"])
    assert len(result) == 51 and result["time"][0] == 2.0 and abs(result["time"][-1] - 2.5) < 1e-9
    shifted = fmpy.simulate_fmu(str(pythonfmu_fmu), start_time=0.0, stop_time=0.5, output_interval=0.01,
                                output=["vehicle_speed"])
    assert result["vehicle_speed"][-1] == pytest.approx(shifted["vehicle_speed"][-1], rel=1e-6, abs=1e-9)


if __name__ == "__main__":
    sys.path.insert(0, str(HERE))
    if sys.argv[2] == "--leak":
        run_leak(sys.argv[1])
    else:
        run_group(sys.argv[1], sys.argv[2])
    exit_without_pythonfmu_exit_bug()
