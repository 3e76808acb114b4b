"""Issue 19: every forbidden argument answered, FMU states that always restore and never lie, and
the plants (and the controller) answering alike. The `fmu` fixture runs the plant cases against
both plants; the crash-prone NULL-argument cases run in a subprocess (this file as a script) for
each of the three FMUs."""
import ctypes
import json
import math
import random
import subprocess
import sys
from pathlib import Path

import pytest

from fmi_host import DISCARD, ERROR, OK, Host, extract
from test_conformance import host, unzipdir  # noqa: F401  (fixtures: one instance of each plant)

HERE = Path(__file__).resolve().parent


def raw(host, name, *args):
    """The status of fmi2<name>(component, *args) straight from the binary."""
    return getattr(host.fmu.dll, f"fmi2{name}")(host.fmu.component, *args)


def vrs(*values):
    return (ctypes.c_uint * len(values))(*values)


# ---- findings 1 and 2: NULL arguments, GUID, interface type (subprocess per FMU) ---------------------
def null_cases(unzipdir):
    """(case, status or result) of every NULL-argument call on a live instance, then whether the
    instance still steps; and the refused instantiations with their messages."""
    from fmpy.fmi2 import fmi2FMUstate

    out = {}
    host = Host(unzipdir, name="nulls")
    host.fmu.setupExperiment(startTime=0.0)
    host.fmu.enterInitializationMode()
    host.fmu.exitInitializationMode()
    real_vr = host.md.modelVariables[0].valueReference
    cases = {
        "GetReal(NULL values)": lambda: raw(host, "GetReal", vrs(real_vr), 1, None),
        "GetReal(NULL refs)": lambda: raw(host, "GetReal", None, 1, (ctypes.c_double * 1)()),
        "SetReal(NULL values)": lambda: raw(host, "SetReal", vrs(real_vr), 1, None),
        "GetInteger(NULL values)": lambda: raw(host, "GetInteger", vrs(real_vr), 1, None),
        "SetBoolean(NULL values)": lambda: raw(host, "SetBoolean", vrs(real_vr), 1, None),
        "SetString(NULL string)": lambda: raw(host, "SetString", vrs(99999), 1, (ctypes.c_char_p * 1)(None)),
        "GetFMUstate(NULL)": lambda: raw(host, "GetFMUstate", None),
        "SetFMUstate(NULL)": lambda: raw(host, "SetFMUstate", None),
        "FreeFMUstate(NULL)": lambda: raw(host, "FreeFMUstate", None),
        "FreeFMUstate(&NULL)": lambda: raw(host, "FreeFMUstate", ctypes.byref(fmi2FMUstate())),
        "SerializedFMUstateSize(NULL)": lambda: raw(host, "SerializedFMUstateSize", None, None),
        "DeSerializeFMUstate(NULL)": lambda: raw(host, "DeSerializeFMUstate", None, 0, None),
        "SetDebugLogging(3 categories, NULL)": lambda: raw(host, "SetDebugLogging", 1, 3, None),
        "GetRealStatus(NULL)": lambda: raw(host, "GetRealStatus", 2, None),
        "GetBooleanStatus(NULL)": lambda: raw(host, "GetBooleanStatus", 3, None),
    }
    for name, case in cases.items():
        print(json.dumps({"start": name}), flush=True)
        n = len(host.messages)
        status = case()
        out[name] = [status, [m for _, m in host.messages[n:]]]
    host.fmu.dll.fmi2DoStep(host.fmu.component, 0.0, 0.01, 1)        # may report the refusals once
    out["steps afterwards"] = host.fmu.dll.fmi2DoStep(host.fmu.component, 0.0, 0.01, 1)    # still at t = 0

    messages = []                       # (while the library is loaded: fmpy unloads it at free)
    callbacks = host.callbacks
    host.messages = messages
    instantiate = host.fmu.dll.fmi2Instantiate
    resources = Path(unzipdir, "resources").as_uri().encode()
    guid = host.md.guid.encode()
    for name, args in {"NULL instanceName": (None, 1, guid, resources), "NULL resource location": (b"x", 1, guid, None),
                       "NULL GUID": (b"x", 1, None, resources), "wrong GUID": (b"x", 1, b"{0000}", resources),
                       "ModelExchange": (b"x", 0, guid, resources), "interface type 7": (b"x", 7, guid, resources)}.items():
        print(json.dumps({"start": name}), flush=True)
        n = len(messages)
        component = instantiate(*args, ctypes.byref(callbacks), 0, 0)
        out[name] = [component is None, [m for _, m in messages[n:]]]
    host.free()
    print(json.dumps(out), flush=True)


@pytest.fixture(scope="module")
def null_results(pythonfmu_fmu, native_fmu, tmp_path_factory):
    from vehicle4wd_build import fmus as build_fmu

    controller = build_fmu.build_controller(tmp_path_factory.mktemp("ctl") / "ParkingController.fmu")
    results = {}
    for kind, fmu in (("pythonfmu", pythonfmu_fmu), ("native", native_fmu), ("controller", controller)):
        d = extract(fmu, tmp_path_factory.mktemp(f"null_{kind}"))
        proc = subprocess.run([sys.executable, str(Path(__file__).resolve()), str(d)], capture_output=True,
                              text=True, timeout=120, cwd=HERE)
        lines = [json.loads(line) for line in proc.stdout.splitlines() if line.startswith("{")]
        assert proc.returncode == 0 and "steps afterwards" in lines[-1], (
            kind, proc.returncode, lines[-1:] if lines else None, proc.stderr[-2000:])
        results[kind] = lines[-1]
    return results


@pytest.mark.parametrize("kind", ["pythonfmu", "native", "controller"])
def test_null_arguments_are_answered_with_fmi2error(null_results, kind):
    r = null_results[kind]
    for name, result in r.items():
        if "(" not in name or name.startswith("FreeFMUstate"):
            continue
        status, messages = result
        if name == "SetString(NULL string)":
            assert status == ERROR and messages and "unknown value reference 99999" in messages[0], (name, messages)
        else:
            assert status == ERROR and messages and ("NULL" in messages[0] or "(null)" in messages[0]), (
                name, status, messages)
    assert r["FreeFMUstate(NULL)"][0] == OK and r["FreeFMUstate(&NULL)"][0] == OK
    assert r["steps afterwards"] == OK


@pytest.mark.parametrize("kind", ["pythonfmu", "native", "controller"])
def test_bad_instantiations_are_refused_with_a_message(null_results, kind):
    r = null_results[kind]
    for name in ("NULL instanceName", "NULL GUID", "wrong GUID", "ModelExchange", "interface type 7"):
        refused, messages = r[name]
        assert refused and messages, (name, r[name])
    assert "does not match this FMU's" in r["wrong GUID"][1][0] and "(null)" in r["NULL GUID"][1][0]
    assert "co-simulation only" in r["ModelExchange"][1][0]
    if kind != "native":           # the native FMU needs no resources
        assert r["NULL resource location"][0] and "fmuResourceLocation" in r["NULL resource location"][1][0]


# ---- findings 3, 4, 6: states that restore, refusals reported once ------------------------------------
def test_state_after_a_refused_write_restores(host):
    host.initialize()
    host.step()
    host.call("setReal", host.vr(["vehicle_speed"]), [3.0])           # an output: refused
    host.call("setReal", host.vr(["mass"]), [2000.0])                 # a fixed parameter: refused
    state = host.fmu.getFMUstate()
    n = len(host.errors())
    assert host.call("setFMUstate", state)[0] == OK and len(host.errors()) == n, host.errors()[n:]
    assert host.step() == DISCARD                                      # the refusals, reported once
    assert host.step() == OK and host.step() == OK                    # then the steps go on
    host.fmu.freeFMUstate(state)


def test_a_refused_write_is_reported_by_the_next_step_only(host):
    host.initialize()
    host.call("setReal", host.vr(["vehicle_speed"]), [3.0])
    assert host.step() == DISCARD and "vehicle_speed is an output" in host.errors()[-1]
    assert [host.step() for _ in range(3)] == [OK] * 3


@pytest.mark.parametrize("h", [1e-13, 1e-14, 5e-324])
def test_state_after_a_tiny_first_step_restores(host, h):
    host.initialize()
    assert host.step(h) == OK
    state = host.fmu.getFMUstate()
    assert host.call("setFMUstate", state)[0] == OK, host.errors()
    assert host.step(0.01) == OK
    host.fmu.freeFMUstate(state)


def test_a_state_given_back_is_updated(host):
    """fmi2GetFMUstate with a state of an earlier call updates it (FMI 2.0 allows reuse)."""
    from fmpy.fmi2 import fmi2FMUstate

    host.initialize()
    state = fmi2FMUstate()
    assert raw(host, "GetFMUstate", ctypes.byref(state)) == OK
    reference = [host.step() for _ in range(5)] and host.outputs()
    assert raw(host, "GetFMUstate", ctypes.byref(state)) == OK        # now the state after 5 steps
    t = host.time
    host.step()
    assert raw(host, "SetFMUstate", state) == OK
    host.time = t
    assert host.outputs() == reference
    assert raw(host, "FreeFMUstate", ctypes.byref(state)) == OK


# ---- finding 5: serialized states with a version and a checksum ----------------------------------------
def test_every_corrupted_serialized_state_is_refused(host):
    host.initialize()
    for _ in range(10):
        host.step()
    data = bytes(host.fmu.serializeFMUstate(host.fmu.getFMUstate()))
    rng = random.Random(20261215)
    bad = {f"bit {k} flipped": bytearray(data) for k in range(20)}
    for k, b in enumerate(bad.values()):
        i = rng.randrange(len(b) * 8)
        b[i // 8] ^= 1 << (i % 8)
    bad.update({"8 spaces appended": data + b" " * 8, "truncated": data[:-1], "empty": b"",
                "another version": data[:4] + bytes([data[4] ^ 0x80]) + data[5:]})
    for name, b in bad.items():
        n = len(host.errors())
        status, handle = host.call("deSerializeFMUstate", bytes(b))
        if status == OK:                        # refused at fmi2SetFMUstate at the latest
            status, _ = host.call("setFMUstate", handle)
        assert status == ERROR and any("refused" in m for m in host.errors()[n:]), (name, host.errors()[n:])
    assert host.step() == DISCARD and host.step() == OK                  # reported once, goes on
    s1, handle = host.call("deSerializeFMUstate", data)                  # the good one restores
    assert s1 == OK and host.call("setFMUstate", handle)[0] == OK


# ---- finding 7: statuses and messages alike -----------------------------------------------------------
def test_status_functions(host):
    from fmpy.fmi2 import fmi2LastSuccessfulTime, fmi2Terminated

    value = ctypes.c_double()
    assert raw(host, "GetRealStatus", fmi2LastSuccessfulTime, ctypes.byref(value)) == ERROR   # instantiated
    host.reset()                                                          # (drops that refusal)
    host.initialize(start_time=2.0)
    assert host.fmu.getRealStatus(fmi2LastSuccessfulTime) == 2.0           # before the first step
    assert host.step(0.01) == OK and host.fmu.getRealStatus(fmi2LastSuccessfulTime) == 2.01
    assert host.call("doStep", currentCommunicationPoint=5.0, communicationStepSize=0.01)[0] == DISCARD
    assert host.fmu.getBooleanStatus(fmi2Terminated)                      # after a discarded step ...
    assert host.step(0.01) == OK and not host.fmu.getBooleanStatus(fmi2Terminated)   # ... until one succeeds
    host.fmu.terminate()
    host.reset()
    host.initialize()
    assert not host.fmu.getBooleanStatus(fmi2Terminated)
    n = len(host.errors())
    assert raw(host, "SetDebugLogging", 1, 1, (ctypes.c_char_p * 1)(b"logNoSuchThing")) == ERROR
    assert "unknown log category logNoSuchThing" in host.errors()[n]
    assert host.call("getReal", [2 ** 32 - 1])[0] == ERROR and "value reference 4294967295" in host.errors()[-1]


def test_long_combined_messages_are_not_cut(host):
    host.initialize()
    for _ in range(12):
        host.call("getReal", [2 ** 32 - 1])
    assert host.step() == DISCARD
    combined = host.errors()[-1]
    assert len(combined) > 900 and combined.count("4294967295") == 12, len(combined)


# ---- finding 8: warnings and errors reach the host's logger with logging off -------------------------
def test_fmpy_cli_prints_the_refusal_without_debug_logging(pythonfmu_fmu, tmp_path):
    inputs = tmp_path / "in.csv"
    inputs.write_text('"time","gear"\n0,1\n0.5,1\n0.5,3\n1,3\n')
    fmpy = [str(Path(sys.executable).parent / "fmpy"), "simulate", str(pythonfmu_fmu), "--output-interval", "0.01",
            "--stop-time", "1", "--output-file", str(tmp_path / "out.csv")]
    for args, message in ((["--start-values", "mass", "50"], "mass = 50.0 is outside the allowed range [100.0, 20000.0] kg"),
                          (["--input-file", str(inputs)], "gear = 3 is outside the allowed range [-1, 1]")):
        proc = subprocess.run(fmpy + args, capture_output=True, text=True, timeout=120)
        assert message in proc.stdout + proc.stderr, proc


# ---- finding 9: the controller's steps ----------------------------------------------------------------
@pytest.fixture(scope="module")
def controller_dir(tmp_path_factory):
    from vehicle4wd_build import fmus as build_fmu

    fmu = build_fmu.build_controller(tmp_path_factory.mktemp("ctl9") / "ParkingController.fmu")
    return extract(fmu, tmp_path_factory.mktemp("ctl9x"))


@pytest.mark.parametrize("shift,h", [(0, math.inf), (0, 1e9), (0, 1000.5), (0, 1e-300), (0, 0.0), (0, -0.01),
                                     (math.nan, 0.01), (0.5, 0.01), (-0.02, 0.01)])
def test_controller_refuses_bad_steps(controller_dir, shift, h):
    c = Host(controller_dir, name="ctl")
    try:
        c.initialize()
        c.step(), c.step()
        before = c.fmu.getReal(c.vr(["throttle", "brake"]))
        n = len(c.errors())
        status, _ = c.call("doStep", currentCommunicationPoint=c.time + shift, communicationStepSize=h)
        assert status == DISCARD and len(c.errors()) > n, (status, c.errors()[n:])
        assert c.fmu.getReal(c.vr(["throttle", "brake"])) == before          # nothing moved
        assert c.step() == OK
    finally:
        c.free()


def test_controller_after_terminate_and_unknown_references(controller_dir):
    c = Host(controller_dir, name="ctl")
    try:
        c.initialize()
        assert c.step() == OK
        value = (ctypes.c_double * 1)()
        assert raw(c, "GetReal", vrs(99999), 1, value) == ERROR and math.isnan(value[0])   # NaN, as the plant
        assert c.step() == DISCARD and c.step() == OK                       # reported once
        c.call("setReal", c.vr(["throttle"]), [0.5])                       # an output: reported once
        c.call("setReal", c.vr(["cruise_speed"]), [3.0])                   # fixed after initialization
        assert c.step() == DISCARD and "throttle is an output" in c.errors()[-1]
        assert "cruise_speed is a fixed parameter" in c.errors()[-1]
        assert c.step() == OK and c.step() == OK
        c.fmu.terminate()
        assert c.call("doStep", currentCommunicationPoint=c.time, communicationStepSize=0.01)[0] == ERROR
        assert "after fmi2Terminate" in c.errors()[-1]
    finally:
        c.fmu.freeInstance()


# ---- the loader in front of another pythonfmu slave -----------------------------------------------
def test_loader_in_front_of_another_pythonfmu_slave(tmp_path):
    """A slave that is not one of this project's adapters (no loader channel): the loader's
    generic answers (NULL arguments, state envelope, messages whatever the logging flag) and
    pythonfmu's own status functions; nothing asks that slave for what it does not have."""
    import fmpy

    from vehicle4wd_build.fmus import installed_pythonfmu

    sys.path.insert(0, str(HERE.parent / "fmu_src"))
    from vehicle4wd_loader import install_loader

    script = HERE / "sil_slaves" / "trivial_parking_controller.py"
    # pythonfmu's builder imports the script by its name: a module of that name imported earlier in
    # this process (another test built this slave under a copy of pythonfmu) would be reused, its
    # class a child of that copy's Fmi2Slave, not of the installed one
    sys.modules.pop(script.stem, None)
    with installed_pythonfmu():       # not the copy of an FMU run earlier in this process
        from pythonfmu import FmuBuilder
        fmu = Path(FmuBuilder.build_FMU(script, dest=tmp_path))
    assert install_loader(fmu) is None
    d = extract(fmu, tmp_path / "x")
    h = Host(d, name="other")
    try:
        h.initialize()
        assert [h.step() for _ in range(3)] == [OK] * 3
        assert raw(h, "GetReal", vrs(0), 1, None) == ERROR and "NULL" in h.errors()[-1]
        data = bytes(h.fmu.serializeFMUstate(h.fmu.getFMUstate()))
        assert h.call("deSerializeFMUstate", data[:-1])[0] == ERROR and "truncated" in h.errors()[-1]
        h.fmu.setFMUstate(h.fmu.deSerializeFMUstate(data))
        assert h.step() == OK
    finally:
        h.free()
    assert len(fmpy.simulate_fmu(str(fmu), stop_time=0.1, output_interval=0.01, output=["brake"])) == 11


if __name__ == "__main__":
    sys.path.insert(0, str(HERE))
    from fmi_host import exit_without_pythonfmu_exit_bug

    null_cases(sys.argv[1])
    exit_without_pythonfmu_exit_bug()
