"""Issue 28: no FMI-conforming master can crash an FMU, one behaviour on every platform. The fuzz's
reproducers, run through a C host (tests/c_master/state_host.c: dlopen, no Python in the process)
and through fmpy, for every FMU they touch: the pythonfmu plant and controller (the loader in front
of pythonfmu's wrapper), the native plant in both editions (FMI 2.0 and FMI 3.0).

- FMU state handles: get into NULL makes a state, get (and deserialize) into an existing state
  updates that one, free sets the pointer to NULL, freeing it again is harmless; the loader
  refuses a pointer that is no live state (a stale copy after free, garbage) with a message;
- resource locations that are no usable local file URI of this FMU's resources: refused with a
  message, no crash;
- 100,000 refused calls with logging on grow the host's memory by less than 1 MB; instantiate
  cycles do not leak;
- the wheel-pulse count wraps modulo 2^32 on every platform (crossing 2^31), the controller takes
  all of int32 and unwraps the count across the wrap;
- restored states: the controller refuses NaN/inf, every FMU refuses another FMU's state and the
  other edition's by name, and a start time outside [-1e9, 1e9] s.
"""
import ctypes
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import c_host
from fmi_host import ERROR, Host, Host3, extract
from test_platforms import _runner, masters, unzipped  # noqa: F401  (fixtures: the C masters of every platform)
from vehicle4wd_build import fmus as build_fmu

HERE = Path(__file__).resolve().parent
STATE_HOST = HERE / "c_master" / "state_host.c"
KINDS = ("plant", "controller", "native", "fmi3")
LOG_CALLS = 100_000
LOG_GROWTH_KB = 1024           # the bound for 100,000 logged refusals
# resident memory per instantiate cycle: pythonfmu's wrapper keeps about 1 KB per instance of its
# own (docs/reliability.md); the native FMU allocates nothing that outlives an instance
CYCLE_KB = {"plant": 10.0, "controller": 10.0, "native": 1.0, "fmi3": 1.0}
CYCLES = {"plant": 300, "controller": 300, "native": 3000, "fmi3": 3000}

FMU_KINDS = ("native",)        # the `fmu` fixture is not used here: one test per FMU kind below


@pytest.fixture(scope="module")
def fmus(pythonfmu_fmu, native_fmu, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("rules")
    built = {"plant": pythonfmu_fmu, "native": native_fmu,
             "controller": build_fmu.build_controller(tmp / "ParkingController.fmu"),
             "fmi3": build_fmu.build_native_fmi3(tmp / "Vehicle4WD_fmi3.fmu")}
    return {kind: extract(fmu, tmp_path_factory.mktemp(kind)) for kind, fmu in built.items()}


@pytest.fixture(scope="module")
def hosts(tmp_path_factory):
    dest = tmp_path_factory.mktemp("state_host")
    exe = {fmi3: c_host.compile_master(dest, source=STATE_HOST, fmi3=fmi3) for fmi3 in (False, True)}
    if exe[False] is None:
        pytest.skip("gcc not available")
    return exe


def describe(unzipdir):
    """(binary, GUID or instantiation token, resource URI, value reference of an output)."""
    from fmpy.model_description import read_model_description

    md = read_model_description(unzipdir)
    folder = "x86_64-linux" if md.fmiVersion.startswith("3") else "linux64"
    binary = Path(unzipdir, "binaries", folder, md.coSimulation.modelIdentifier + ".so")
    output = next(v for v in md.modelVariables if v.causality == "output" and v.type in ("Real", "Float64"))
    return binary, md.guid, Path(unzipdir, "resources").as_uri(), output.valueReference


def run_host(hosts, fmus, kind, mode, n=0, resources=None, timeout=300):
    binary, token, uri, vr = describe(fmus[kind])
    proc = subprocess.run([str(hosts[kind == "fmi3"]), str(binary), token, uri if resources is None else resources,
                           mode, str(n), str(vr)], capture_output=True, text=True, timeout=timeout,
                          env=c_host.CLEAN_ENV)
    assert proc.returncode in (0, 1) and proc.stdout.rstrip().endswith("end"), (
        kind, mode, proc.returncode, proc.stdout[-2000:], proc.stderr[-2000:])
    return proc


# ---- finding 1: FMU state handles ----------------------------------------------------------------
@pytest.mark.parametrize("kind", KINDS)
def test_state_handle_rules_in_a_c_host(hosts, fmus, kind):
    proc = run_host(hosts, fmus, kind, "states")
    failed = [line for line in proc.stdout.splitlines() if line.startswith("FAIL")]
    assert not failed and proc.returncode == 0, failed
    assert sum(line.startswith("ok ") for line in proc.stdout.splitlines()) == 18


@pytest.mark.parametrize("kind", ["plant", "controller"])
def test_a_freed_state_used_through_a_copy_is_refused(hosts, fmus, kind):
    """Undefined behaviour in FMI (a double free through a stale copy): the loader looks every
    state pointer up among its live states, so each use is refused with a message, none crashes."""
    proc = run_host(hosts, fmus, kind, "stale")
    failed = [line for line in proc.stdout.splitlines() if line.startswith("FAIL")]
    assert not failed and proc.returncode == 0, failed
    assert "is not a live FMU state of this FMU" in proc.stdout


@pytest.mark.parametrize("kind", ["plant", "controller"])
def test_state_handle_rules_through_fmpy(fmus, kind):
    """The same rules through fmpy's ctypes bindings of the binary."""
    from fmpy.fmi2 import fmi2FMUstate

    host = Host(fmus[kind], name="fmpy_states")
    try:
        host.initialize()
        dll, comp = host.fmu.dll, host.fmu.component
        state = fmi2FMUstate()
        assert dll.fmi2GetFMUstate(comp, ctypes.byref(state)) == 0 and state.value
        first = state.value
        host.step()
        assert dll.fmi2GetFMUstate(comp, ctypes.byref(state)) == 0 and state.value == first
        assert dll.fmi2FreeFMUstate(comp, ctypes.byref(state)) == 0 and not state.value
        assert dll.fmi2FreeFMUstate(comp, ctypes.byref(state)) == 0 and not state.value
        assert host.step() == 0
    finally:
        host.free()


# ---- finding 2: resource locations ---------------------------------------------------------------
def bad_locations(fmus, kind, tmp_path):
    """(name, fmuResourceLocation) of every location the FMU must refuse."""
    other = fmus["controller" if kind == "plant" else "plant"]
    own = Path(fmus[kind], "resources")
    cfg_only = tmp_path / "cfg_only"
    cfg_only.mkdir()
    shutil.copy(own / "python.cfg", cfg_only)
    return [("empty", ""), ("not a URI", "not-a-uri"), ("http", "http://example.com/resources"),
            ("file:", "file:"), ("file://", "file://"), ("another host", f"file://otherhost{own}"),
            ("a file", (own / "python.cfg").as_uri()), ("missing folder", (tmp_path / "none").as_uri()),
            ("python.cfg but no slave", cfg_only.as_uri()),
            ("another FMU's resources", Path(other, "resources").as_uri())]


@pytest.mark.parametrize("kind", ["plant", "controller"])
def test_unusable_resource_locations_are_refused_with_a_message(hosts, fmus, kind, tmp_path):
    for name, uri in bad_locations(fmus, kind, tmp_path):
        proc = run_host(hosts, fmus, kind, "instantiate", resources=uri)
        messages = [line for line in proc.stdout.splitlines() if line.startswith("message 3:")]
        assert "instance NULL" in proc.stdout and messages, (name, proc.stdout)
        assert "fmuResourceLocation" in messages[0], (name, messages)
    own = Path(fmus[kind], "resources")
    spaced = tmp_path / "a folder with spaces %"
    shutil.copytree(own, spaced)                       # as_uri() %-escapes: 'a%20folder%20with%20spaces%20%25'
    for uri in (own.as_uri(), f"file://localhost{own}", f"file:{own}", own.as_uri() + "/", spaced.as_uri()):
        proc = run_host(hosts, fmus, kind, "instantiate", resources=uri)
        assert "instance made" in proc.stdout and "steps 0" in proc.stdout, (uri, proc.stdout)


FMPY_LOCATIONS = """
import ctypes, json, sys
sys.path.insert(0, sys.argv[1])
from fmi_host import Host, exit_without_pythonfmu_exit_bug
host = Host(sys.argv[2], name="fmpy")             # a good instance first: Python is set up
results = []
for uri in json.loads(sys.argv[3]):
    n = len(host.messages)
    component = host.fmu.dll.fmi2Instantiate(b"x", 1, host.md.guid.encode(), uri.encode(),
                                             ctypes.byref(host.callbacks), 0, 0)
    results.append([component is None, [m for _, m in host.messages[n:]]])
    print(json.dumps(results[-1]), flush=True)
host.initialize()
results.append(host.step())
print(json.dumps(results), flush=True)
exit_without_pythonfmu_exit_bug()
"""


@pytest.mark.parametrize("kind", ["plant", "controller"])
def test_unusable_resource_locations_are_refused_through_fmpy(fmus, kind, tmp_path):
    """The same locations given to fmi2Instantiate through fmpy (in a subprocess: before issue 28
    each one segfaulted the host)."""
    uris = [uri for _, uri in bad_locations(fmus, kind, tmp_path)]
    proc = subprocess.run([sys.executable, "-c", FMPY_LOCATIONS, str(HERE), str(fmus[kind]), json.dumps(uris)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    results = json.loads(proc.stdout.splitlines()[-1])
    assert results[-1] == 0                            # the good instance steps on
    for uri, (refused, messages) in zip(uris, results[:-1]):
        assert refused and messages and "fmuResourceLocation" in messages[0], (uri, messages)


def test_another_fmus_resources_named_in_the_message(hosts, fmus):
    proc = run_host(hosts, fmus, "plant", "instantiate", resources=Path(fmus["controller"], "resources").as_uri())
    assert "holds the resources of another FMU" in proc.stdout


# ---- finding 3: memory of logged messages, instantiate cycles ------------------------------------
@pytest.mark.parametrize("kind", KINDS)
def test_logged_refusals_use_bounded_memory(hosts, fmus, kind):
    proc = run_host(hosts, fmus, kind, "logmem", LOG_CALLS)
    words = proc.stdout.split("growth_kb ")[1].split()
    growth, messages, step_message = int(words[0]), int(words[2]), int(words[4])
    assert messages == LOG_CALLS + 2000               # every refusal logged
    assert growth < LOG_GROWTH_KB, growth
    assert step_message <= 4096 + 100                 # the refusals reported once, cut as in every FMU


FMPY_LOGMEM = """
import ctypes, json, sys
sys.path.insert(0, sys.argv[1])
from fmi_host import Host, exit_without_pythonfmu_exit_bug, logging_callbacks
count = [0]
host = Host(sys.argv[2], name="fmpy_logmem")
host.callbacks = logging_callbacks(lambda status, text: count.__setitem__(0, count[0] + 1))  # counts only
host.initialize()
vr, value = (ctypes.c_uint * 1)(999999), (ctypes.c_double * 1)()
def rss_kb():
    return int(open("/proc/self/statm").read().split()[1]) * 4
for n in (2000, int(sys.argv[3])):
    start = rss_kb()
    for _ in range(n):
        host.fmu.dll.fmi2GetReal(host.fmu.component, vr, 1, value)
print(json.dumps({"growth_kb": rss_kb() - start, "messages": count[0]}), flush=True)
exit_without_pythonfmu_exit_bug()
"""


@pytest.mark.parametrize("kind", ["plant", "controller", "native"])
def test_logged_refusals_use_bounded_memory_through_fmpy(fmus, kind):
    proc = subprocess.run([sys.executable, "-c", FMPY_LOGMEM, str(HERE), str(fmus[kind]), str(LOG_CALLS)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads(proc.stdout.splitlines()[-1])
    assert result["messages"] >= LOG_CALLS and result["growth_kb"] < LOG_GROWTH_KB, result


@pytest.mark.parametrize("kind", KINDS)
def test_instantiate_cycles_do_not_leak(hosts, fmus, kind):
    proc = run_host(hosts, fmus, kind, "cycles", CYCLES[kind], timeout=600)
    per_cycle = float(proc.stdout.split("per_cycle_kb ")[1].split()[0])
    assert per_cycle < CYCLE_KB[kind], per_cycle


# ---- finding 4: the pulse count wraps modulo 2^32 ---------------------------------------------------
# Downhill in neutral (in-range parameters): about 210 m/s on r = 0.1 m with 1000 pulses per
# revolution, 3.3e5 pulses/s: the count passes 2^31 at about 6,400 s
CROSSING = ("slope=-45", "gravity=30", "initial_speed=60", "gear=0", "throttle=0", "wheel_radius=0.1",
            "wheel_pulses_per_revolution=1000")
CROSSING_STEP, CROSSING_STOP = 100.0, 8000.0
WIN64_RELATIVE = 1e-6          # the adaptive integrator's drift on win64 (tests/test_platforms.py)


def count_difference(new, old):
    return (np.asarray(new, dtype=np.int64) - old + 2 ** 31) % 2 ** 32 - 2 ** 31


def unwrapped(counts):
    counts = np.asarray(counts, dtype=np.int64)
    return counts[0] + np.concatenate([[0], np.cumsum(count_difference(counts[1:], counts[:-1]))])


def check_wraps(counts, speeds):
    """The count of a wheel turning forward all the time: in the int32 range, every step a
    forward difference modulo 2^32 of the pulses the wheel turned, through 2^31 (a wrap)."""
    counts = np.asarray(counts, dtype=np.int64)
    assert counts.min() >= -2 ** 31 and counts.max() < 2 ** 31
    steps = count_difference(counts[1:], counts[:-1])
    # the pulses turned over a step: the mean of the wheel speeds at its ends (trapezoid: to 10 % in the
    # first steps, where the car still speeds up) * step * pulses per radian
    expected = (speeds[1:] + speeds[:-1]) / 2 * CROSSING_STEP * 1000 / (2 * math.pi)
    assert np.all(steps > 0) and np.allclose(steps, expected, rtol=0.1), (steps[:5], expected[:5])
    assert unwrapped(counts)[-1] > 2 ** 31 and counts[-1] < 0        # crossed 2^31: wrapped, not saturated


@pytest.fixture(scope="module")
def crossing(masters, unzipped, tmp_path_factory):
    """crossing(platform, edition) -> (counts, wheel speeds) of the native FMU across 2^31, by the
    C master of that platform (tests/test_platforms.py: Wine, qemu-user), cached."""
    folder = tmp_path_factory.mktemp("crossing")
    cache = {}

    def run(platform, edition="fmi2"):
        if (platform, edition) not in cache:
            exe, prefix, env = _runner(masters, platform, edition)
            out = folder / f"{platform}_{edition}.csv"
            proc = c_host.run_master(exe, unzipped[edition], CROSSING_STEP, CROSSING_STOP, out,
                                     ["wheel_pulse_count", "wheel_speed"], *CROSSING, env=env, prefix=prefix,
                                     timeout=600)
            assert proc.returncode == 0, (platform, edition, proc.stderr[-2000:])
            data = c_host.read_csv(out)
            cache[platform, edition] = data[:, 1], data[:, 2]
        return cache[platform, edition]
    return run


@pytest.mark.parametrize("edition", ["fmi2", "fmi3"])
@pytest.mark.parametrize("platform", ["linux64", "win64", "aarch64-linux"])
def test_pulse_count_wraps_past_2_to_31_on_every_platform(crossing, platform, edition):
    """Every platform and edition: the count wraps (before issue 28: stuck at -2147483648 on
    linux64 and win64, at 2147483647 on aarch64); the unwrapped count is linux64's, exactly (to
    the integrator's drift on win64)."""
    counts, speeds = crossing(platform, edition)
    check_wraps(counts, speeds)
    reference = unwrapped(crossing("linux64", "fmi2")[0])
    tolerance = WIN64_RELATIVE * reference[-1] if platform == "win64" else 0
    assert np.all(np.abs(unwrapped(counts) - reference) <= tolerance)


def test_pulse_count_wraps_in_the_pythonfmu_plant(fmus, crossing):
    """The pythonfmu plant (fmpy) gives the native FMU's counts exactly: one kernel, one helper."""
    import fmpy

    start = {k: float(v) for k, v in (a.split("=") for a in CROSSING)}
    result = fmpy.simulate_fmu(fmus["plant"], start_values=start, stop_time=CROSSING_STOP,
                               output_interval=CROSSING_STEP, output=["wheel_pulse_count"],
                               fmi_type="CoSimulation")
    assert np.array_equal(result["wheel_pulse_count"], crossing("linux64", "fmi2")[0])


def test_pulse_count_helper_of_the_python_model_wraps():
    from vehicle4wd.sensors import WheelSpeedSensor

    sensor = WheelSpeedSensor(1000, 0.1, 0.1)
    pulse = 2 * math.pi / 1000
    for count, expected in ((5, 5), (2 ** 31 - 1, 2 ** 31 - 1), (2 ** 31, -2 ** 31), (2 ** 32 + 7, 7),
                            (-2 ** 31, -2 ** 31), (-2 ** 31 - 1, 2 ** 31 - 1), (-1, -1)):
        assert sensor.pulse_count((count + 0.5) * pulse) == expected, count


def test_python_model_outputs_the_wrapped_count():
    """The Python model (the backend without the compiled kernel) past 2^31 pulses: wrapped."""
    from vehicle4wd.model import Vehicle4WDModel

    model = Vehicle4WDModel(wheel_pulses_per_revolution=1000, wheel_radius=0.1)
    y = list(model.initial_state())
    for count, expected in ((2 ** 31 + 3, -2 ** 31 + 3), (2 ** 32 + 3, 3), (-2 ** 31 - 2, 2 ** 31 - 2)):
        y[model.i_wheel_angle] = (count + 0.5) * 2 * math.pi / 1000
        assert model.outputs(y)["wheel_pulse_count"] == expected, count


def test_controller_takes_all_of_int32_and_unwraps_the_count(fmus):
    """The reference ECU's odometry across the wrap equals its odometry of the unwrapped count."""
    from parking_controller.estimator import MotionEstimator, count_difference as difference

    assert difference(-2 ** 31, 2 ** 31 - 1) == 1 and difference(2 ** 31 - 1, -2 ** 31) == -1
    assert difference(5, 3) == 2 and difference(3, 5) == -2
    args = (0.1, 1000, 0.1, 27.0)
    wrapped, plain = MotionEstimator(*args), MotionEstimator(*args)
    for k in range(200):
        true = 2 ** 31 - 1000 + 10 * k
        x1, v1 = wrapped.update((true + 2 ** 31) % 2 ** 32 - 2 ** 31, 10.0, 0.0, False, 0.01)
        x2, v2 = plain.update(true, 10.0, 0.0, False, 0.01)
        assert (x1, v1) == (x2, v2)
    host = Host(fmus["controller"], name="int32")
    try:
        vr = host.vars["wheel_pulse_count"].valueReference
        assert host.vars["wheel_pulse_count"].min == "-2147483648" or float(host.vars["wheel_pulse_count"].min) == -2 ** 31
        host.initialize()
        for count in (2 ** 31 - 1, -2 ** 31, -2 ** 31 + 1):
            host.fmu.setInteger([vr], [count])
            assert host.step() == 0 and not host.errors(), host.errors()
        assert host.fmu.getInteger([host.vars["fault"].valueReference])[0] == 0
    finally:
        host.free()


# ---- findings 5 and 6: restored states --------------------------------------------------------------
def serialized(host):
    return bytes(host.fmu.serializeFMUstate(host.fmu.getFMUstate()))


def restore(host, data):
    """(status, messages) of deserializing and setting `data`."""
    n = len(host.messages)
    status, state = host.call("deSerializeFMUstate", data)
    if status == 0:
        status, _ = host.call("setFMUstate", state)
    return status, [m for _, m in host.messages[n:]]


def test_controller_refuses_a_state_holding_nan_or_inf(fmus):
    from state_envelope import identity_of, unwrap, wrap

    host = Host(fmus["controller"], name="nan")
    try:
        host.initialize()
        for _ in range(5):
            assert host.step() == 0
        good = serialized(host)
        state = json.loads(unwrap(good))
        for path, value in ((("law", "estimator", "x"), math.nan), (("law", "x"), math.inf),
                            (("law", "law", "integral"), -math.inf), (("outputs", "throttle"), math.nan)):
            bad = json.loads(json.dumps(state))
            part = bad
            for key in path[:-1]:
                part = part[key]
            assert path[-1] in part, path
            part[path[-1]] = value
            status, messages = restore(host, wrap(json.dumps(bad).encode(), identity_of(good)))
            assert status == ERROR and any("is not a finite number" in m and ".".join(path) in m
                                           for m in messages), (path, messages)
        assert restore(host, good)[0] == 0
        host.step()                        # reports the refusals once
        assert host.step() == 0
    finally:
        host.free()


def fmu_host(fmus, kind, name):
    return (Host3 if kind == "fmi3" else Host)(fmus[kind], name=name)


def state_bytes(fmus, kind):
    host = fmu_host(fmus, kind, "donor")
    try:
        host.initialize()
        host.step()
        if kind == "fmi3":
            return bytes(host.fmu.serializeFMUState(host.fmu.getFMUState()))
        return serialized(host)
    finally:
        host.free()


@pytest.mark.parametrize("kind", KINDS)
def test_another_fmus_state_is_refused_by_name(fmus, kind):
    """The plant's state in the controller and back, the FMI 2.0 edition's in the FMI 3.0 edition
    and back: refused at deserialization with a message naming both FMUs."""
    donor = {"plant": "controller", "controller": "plant", "native": "fmi3", "fmi3": "native"}[kind]
    data = state_bytes(fmus, donor)
    host = fmu_host(fmus, kind, "receiver")
    try:
        host.initialize()
        n = len(host.messages)
        name = "deserializeFMUState" if kind == "fmi3" else "deSerializeFMUstate"
        try:
            getattr(host.fmu, name)(data)
            status = 0
        except Exception as e:
            status = int(str(e).split("status ")[1].split(" ")[0])
        messages = [m for _, m in host.messages[n:]]
        if {kind, donor} == {"native", "fmi3"}:
            assert any("a state of another FMU" in m and ("FMI 2.0" in m and "FMI 3.0" in m) for m in messages), messages
        else:
            assert any("a state of another FMU" in m for m in messages), messages
        assert status == ERROR
    finally:
        host.free()


@pytest.mark.parametrize("kind", ["plant", "native"])
def test_a_restored_start_time_out_of_range_is_refused(fmus, kind):
    """A crafted state with start time 1e300 (its checksum made to match): refused with the message
    of a set start time."""
    import struct
    import zlib

    from state_envelope import identity_of, unwrap, wrap

    host = Host(fmus[kind], name="time")
    try:
        host.initialize()
        good = serialized(host)
        if kind == "plant":
            state = json.loads(unwrap(good))
            state["start_time"] = 1e300
            bad = wrap(json.dumps(state).encode(), identity_of(good))
        else:
            # native: the header (16 bytes), the identity (128), then the State: 7 int32, then start_time
            offset = 16 + 128 + 7 * 4 + 4               # aligned to 8
            raw = bytearray(good)
            assert struct.unpack_from("<d", raw, offset)[0] == 0.0
            struct.pack_into("<d", raw, offset, 1e300)
            struct.pack_into("<I", raw, 12, zlib.crc32(bytes(raw[16:])))     # of the identity and the state
            bad = bytes(raw)
        status, messages = restore(host, bad)
        assert status == ERROR and any("start time 1e+300 is not a number in [-1e+09, 1e+09] s" in m
                                       for m in messages), messages
        assert host.step() != 0 and host.step() == 0          # reported once, the instance steps on
    finally:
        host.free()


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-q"]))


@pytest.mark.parametrize("kind", ["plant", "controller", "native"])
def test_set_boolean_with_2_is_a_refused_value_in_every_fmu(fmus, kind):
    """fmi2SetBoolean with 2 (neither fmi2False nor fmi2True): fmi2OK and one message naming the
    variable, as every bad value (docs/reliability.md); the steps are discarded until a valid value."""
    host = Host(fmus[kind], name="boolean")
    try:
        host.initialize()
        var = next(v for v in host.md.modelVariables if v.causality == "input" and v.type == "Boolean")
        n = len(host.messages)
        status = host.fmu.dll.fmi2SetBoolean(host.fmu.component, (ctypes.c_uint * 1)(var.valueReference), 1,
                                             (ctypes.c_int * 1)(2))
        messages = [m for _, m in host.messages[n:]]
        assert status == 0 and len(messages) == 1 and var.name in messages[0], (status, messages)
        assert host.step() == 2 and host.step() == 2
        host.fmu.setBoolean([var.valueReference], [False])
        assert host.step() == 0
    finally:
        host.free()


def test_docs_give_the_native_state_size(fmus):
    """docs/reliability.md's size of a native serialized state is the FMU's (both editions)."""
    import re

    text = (HERE.parent / "docs" / "reliability.md").read_text()
    documented = int(re.search(r"serialized sizes differ \(([\d ]+) bytes native", text).group(1).replace(" ", ""))
    assert len(state_bytes(fmus, "native")) == documented == len(state_bytes(fmus, "fmi3"))


@pytest.mark.parametrize("kind", ["plant", "controller"])
def test_every_bit_of_the_envelope_header_is_checked(fmus, kind):
    """A single-bit flip anywhere in the 24-byte envelope header (bytes 20-23, the identity's length,
    were never read before issue 28: 36 of 36 flips accepted) is refused with a message."""
    host = Host(fmus[kind], name="flips")
    try:
        host.initialize()
        good = serialized(host)
        for byte in range(24):
            for bit in range(8):
                bad = bytearray(good)
                bad[byte] ^= 1 << bit
                status, messages = restore(host, bytes(bad))
                assert status == ERROR and any("refused" in m for m in messages), (byte, bit, messages)
        assert restore(host, good)[0] == 0
    finally:
        host.free()


@pytest.mark.parametrize("kind", ["plant", "controller", "native"])
def test_model_description_starts_are_the_values_the_fmu_uses(fmus, kind):
    """Every start of modelDescription.xml is its variable table's value to the bit (the controller's
    tire_slip_stiffness was one ulp off: pythonfmu writes 16 digits) and what the FMU returns."""
    from fmpy.model_description import read_model_description

    from parking_controller.variables import VARIABLES as CONTROLLER
    from vehicle4wd.parameters import VARIABLES as PLANT

    table = {v.name: v for v in (CONTROLLER if kind == "controller" else PLANT)}
    host = Host(fmus[kind], name="starts")
    try:
        for v in read_model_description(fmus[kind]).modelVariables:
            if v.type == "Real" and v.start is not None and v.causality in ("parameter", "input"):
                assert float(v.start) == table[v.name].start, v.name
                assert host.fmu.getReal([v.valueReference])[0] == table[v.name].start, v.name
    finally:
        host.free()
