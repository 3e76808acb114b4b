"""The native FMU's binaries for Windows and 64-bit ARM Linux (issue 18), in both editions (FMI 2.0
and FMI 3.0).

The build (vehicle4wd_build/fmus.py) cross-compiles the FMU's own sources/ for win64 (MinGW-w64)
and aarch64-linux (GNU cross gcc) where those compilers are installed. Here the C master of tests/c_master/master.c is
built for each platform with the same compilers (for the FMI 3.0 edition: its -DFMI3 build) and
runs that platform's binary from the FMU: under Wine for win64, under qemu-user for aarch64-linux,
each in a clean environment. Both
calibrations and two parking scenarios (a hold on 15 deg, and D -> N -> R with throttle steps)
must match the linux64 binary run by the linux64 master:
- aarch64-linux (glibc, as linux64): every output at every communication point to 1e-12 of the
  output's largest magnitude over the run (it is in fact bit-identical);
- win64: the values a calibration is judged by, vehicle speed, engine speed and position at the end,
  to 1e-9 of their largest magnitude over the run; every output at every point to 1e-6 of its range. Windows' libm (the atan, tan
  and tanh of msvcrt.dll, the sin, cos and pow that MinGW links in) rounds differently from glibc in
  the last bit; the adaptive integrator's step-size choices then differ and the trajectories drift
  apart by up to its relative tolerance (solver_tolerance, 1e-6) in the fast transients
  (docs/platforms.md gives the numbers). In the fixed-step mode (calibration 2 with RK4 substeps of
  1 ms) nothing amplifies them: there win64 too is within 1e-12 of the range everywhere.

A platform whose tools are missing is skipped with the reason, except in CI (CI set), where every
platform must run: .ci/run installs the tools.
"""
import os
import zipfile
from pathlib import Path

import numpy as np
import pytest

from vehicle4wd_build import fmus as build_fmu
import c_host
from test_harness.run import scenario
from vehicle4wd.parameters import BY_NAME, INTEGER, OUTPUTS

FMU_KINDS = ("native",)
CROSS = ("win64", "aarch64-linux")
TRACE_TOLERANCE = {"aarch64-linux": 1e-12, "win64": 1e-6}     # of each output's range over the run
END_TOLERANCE = {"aarch64-linux": 1e-12, "win64": 1e-9}       # at the end of the run, of the range
END_VALUES = ("vehicle_speed", "engine_speed", "position")
CASES = ("calibration1", "calibration2", "park_hold_15deg", "park_gear_change", "calibration2:fixed")
# NAME:fixed is scenario NAME in the fixed-step mode (docs/model.md: solver = 1, RK4 substeps of 1 ms):
# no step-size control to amplify the last-bit differences, so every platform within 1e-12
FIXED_STEP = ("solver=1", "fixed_step=0.001")
NAMES = [v.name for v in OUTPUTS]


def master_args(name):
    """(step, stop, [NAME=VALUE, NAME@TIME=VALUE ...]) of a shipped scenario for the C master:
    its start values and its input profiles, which must be piecewise constant (steps)."""
    name, _, mode = name.partition(":")
    sc = scenario.load(name)
    args = [f"{k}={v}" for k, v in sc.start_values.items()] + (list(FIXED_STEP) if mode == "fixed" else [])
    for input_name, (times, values) in sc.inputs.items():
        text = (lambda x: str(int(x))) if BY_NAME[input_name].type == INTEGER else str
        args.append(f"{input_name}={text(values[0])}")
        for i in range(1, len(times)):
            if values[i] == values[i - 1]:
                continue
            if input_name != "gear" and times[i] != times[i - 1]:
                raise ValueError(f"{name}: {input_name} is not piecewise constant at t = {times[i]}")
            args.append(f"{input_name}@{times[i]}={text(values[i])}")
    return sc.output_interval, sc.stop_time, args


def test_master_args_replay_steps():
    step, stop, args = master_args("park_gear_change")
    assert (step, stop) == (0.01, 12.0)
    assert {"throttle=0.25", "throttle@3.0=0.0", "throttle@5.0=0.2", "gear=1", "gear@3.0=0", "gear@5.0=-1"} <= set(args)


EDITIONS = ("fmi2", "fmi3")


@pytest.fixture(scope="module")
def unzipped(native_fmu, tmp_path_factory):
    """edition -> the extracted native FMU of that edition."""
    fmi3 = build_fmu.build_native_fmi3(tmp_path_factory.mktemp("fmi3") / "Vehicle4WD_native_fmi3.fmu")
    folders = {}
    for edition, fmu in (("fmi2", native_fmu), ("fmi3", fmi3)):
        folders[edition] = tmp_path_factory.mktemp(f"{edition}_unzipped")
        with zipfile.ZipFile(fmu) as z:
            z.extractall(folders[edition])
    return folders


@pytest.fixture(scope="module")
def masters(tmp_path_factory):
    """(platform, edition) -> (master executable, command prefix, environment), for the platforms
    whose tools are here; -> the reason for the others."""
    folder = tmp_path_factory.mktemp("platform_masters")
    found = {}
    for platform in ("linux64", *CROSS):
        missing = c_host.platform_tools_missing(platform)
        for edition in EDITIONS:
            if missing:
                found[platform, edition] = f"{platform}: no {missing}"
                continue
            prefix, env = c_host.platform_env(platform, wine_prefix=folder / "wineprefix")
            exe = c_host.compile_master(folder, platform=platform, fmi3=edition == "fmi3")
            found[platform, edition] = (exe, prefix, env)
    return found


def _runner(masters, platform, edition):
    entry = masters[platform, edition]
    if isinstance(entry, str):
        if os.environ.get("CI"):
            pytest.fail(f"CI must test every platform: {entry} (.ci/run installs it)")
        pytest.skip(entry)
    return entry


@pytest.fixture(scope="module")
def run_platform(masters, unzipped, tmp_path_factory):
    """run_platform(platform, case, edition) -> array (time + every output) of the C master for that
    platform running the FMU's binary for it (cached)."""
    folder = tmp_path_factory.mktemp("platform_runs")
    cache = {}

    def run(platform, case, edition="fmi2"):
        key = platform, case, edition
        if key not in cache:
            exe, prefix, env = _runner(masters, platform, edition)
            step, stop, args = master_args(case)
            out = folder / f"{platform}_{case.replace(':', '_')}_{edition}.csv"
            result = c_host.run_master(exe, unzipped[edition], step, stop, out, NAMES, *args, env=env,
                                       prefix=prefix, timeout=600)
            assert result.returncode == 0, f"{key}: exit {result.returncode}\n{result.stderr[-2000:]}"
            cache[key] = c_host.read_csv(out)
        return cache[key]
    return run


@pytest.mark.parametrize("platform", CROSS)
def test_fmu_ships_the_platform_binary(native_fmu, unzipped, platform):
    spec = build_fmu.PLATFORMS[platform]
    if c_host.platform_tools_missing(platform) and not os.environ.get("CI"):
        pytest.skip(f"no {spec['cc']}: the build makes no {platform} binary here")
    with zipfile.ZipFile(native_fmu) as z:
        assert f"binaries/{platform}/{build_fmu.NATIVE_IDENTIFIER}{spec['suffix']}" in z.namelist()
    fmi3 = Path(unzipped["fmi3"]) / "binaries" / spec["fmi3"] / f"{build_fmu.FMI3_IDENTIFIER}{spec['suffix']}"
    assert fmi3.is_file()


@pytest.mark.parametrize("case", CASES)
def test_fmi3_edition_equals_the_fmi2_fmu_on_linux64(run_platform, case):
    assert np.array_equal(run_platform("linux64", case, "fmi3"), run_platform("linux64", case, "fmi2"))


@pytest.mark.parametrize("edition", EDITIONS)
@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("platform", CROSS)
def test_platform_binary_matches_linux64(run_platform, platform, case, edition):
    reference = run_platform("linux64", case, edition)
    result = run_platform(platform, case, edition)
    assert result.shape == reference.shape
    np.testing.assert_array_equal(result[:, 0], reference[:, 0])
    scale = np.maximum(np.max(np.abs(reference[:, 1:]), axis=0), 1e-300)
    worst = np.max(np.abs(result[:, 1:] - reference[:, 1:]), axis=0) / scale
    tolerance = 1e-12 if case.endswith(":fixed") else TRACE_TOLERANCE[platform]
    bad = {NAMES[i]: float(worst[i]) for i in np.flatnonzero(~(worst <= tolerance))}
    assert not bad, f"{platform} {case}: outputs off by more than {tolerance} of their range: {bad}"
    end = {n: abs(result[-1, 1 + NAMES.index(n)] - reference[-1, 1 + NAMES.index(n)]) / scale[NAMES.index(n)]
           for n in END_VALUES}
    assert max(end.values()) <= END_TOLERANCE[platform], f"{platform} {case}: end values differ by {end}"
    if case == "park_gear_change":      # the steps were replayed: the car ends up reversing
        assert reference[-1, 1 + NAMES.index("vehicle_speed")] < -1.0
    print(f"{platform} {edition} {case}: largest difference {np.max(worst):.3g} of an output's range "
          f"({NAMES[int(np.argmax(worst))]}); at the end {', '.join(f'{n} {e:.2g}' for n, e in end.items())}")


# ---- random parameter sets (issue 28) -------------------------------------------------------------
# The fixed scenarios above cover a few parameter sets only; the fuzz of issue 28 found win64's
# acceleration 1.3e-6 of its range off linux64's over random ones. Here RANDOM_SETS seeded sets:
# every Real model parameter (not the integrator's, not the torque-converter table) its default
# times a factor drawn log-uniformly in [1/1.5, 1.5], kept in its range, with calibration 1's inputs
# over 10 s, on every platform and edition. aarch64 must be identical to the bit. win64's result is
# another solution of the same equations within the integrator's tolerance (above), so it must be as
# close to linux64's as linux64's own solution with a tenth of the tolerance is, output by output
# (at least 1e-9 of the range): the bound is the integrator's error for that set, measured, not a
# number chosen here (docs/platforms.md gives the figures).
RANDOM_SETS, RANDOM_SEED, RANDOM_FACTOR = 8, 28, 1.5
TIGHTER = "solver_tolerance=1e-07"      # a tenth of the default tolerance (not drawn)
RANDOM_STEP, RANDOM_STOP = 0.01, 10.0
NOT_DRAWN = ("solver", "solver_tolerance", "fixed_step", "gear_shift_time")


def random_parameter_sets():
    import random

    from vehicle4wd.parameters import PARAMETERS, REAL

    rng = random.Random(RANDOM_SEED)
    drawn = [p for p in PARAMETERS if p.type == REAL and p.name not in NOT_DRAWN and not p.name.startswith("tc_")
             and p.start]
    sets = []
    for _ in range(RANDOM_SETS):
        values = {p.name: min(max(p.start * RANDOM_FACTOR ** rng.uniform(-1.0, 1.0), p.min), p.max) for p in drawn}
        sets.append([f"{k}={v!r}" for k, v in values.items()] + list(c_host.CALIBRATION1_INPUTS))
    return sets


@pytest.fixture(scope="module")
def run_random(masters, unzipped, tmp_path_factory):
    folder = tmp_path_factory.mktemp("random_runs")
    sets, cache = random_parameter_sets(), {}

    def run(platform, index, edition="fmi2"):
        key = platform, index, edition
        if key not in cache:
            exe, prefix, env = _runner(masters, platform, edition)
            out = folder / f"{platform}_{index}_{edition}.csv"
            result = c_host.run_master(exe, unzipped[edition], RANDOM_STEP, RANDOM_STOP, out, NAMES, *sets[index],
                                       env=env, prefix=prefix, timeout=600)
            cache[key] = c_host.read_csv(out) if result.returncode == 0 else result.stderr[-1000:]
        return cache[key]

    def tighter(index, edition):
        key = "tighter", index, edition
        if key not in cache:
            exe, prefix, env = _runner(masters, "linux64", edition)
            out = folder / f"tighter_{index}_{edition}.csv"
            result = c_host.run_master(exe, unzipped[edition], RANDOM_STEP, RANDOM_STOP, out, NAMES, *sets[index],
                                       TIGHTER, env=env, prefix=prefix, timeout=600)
            assert result.returncode == 0, result.stderr[-1000:]
            cache[key] = c_host.read_csv(out)
        return cache[key]
    run.tighter = tighter
    return run


@pytest.mark.parametrize("edition", EDITIONS)
@pytest.mark.parametrize("platform", CROSS)
def test_random_parameter_sets_match_linux64(run_random, platform, edition):
    worst_of_all = (0.0, None, None)
    for index in range(RANDOM_SETS):
        reference, result = run_random("linux64", index, edition), run_random(platform, index, edition)
        if isinstance(reference, str):          # refused at initialization (a parameter combination)
            assert isinstance(result, str) and result.splitlines()[-1:] == reference.splitlines()[-1:]
            continue
        assert not isinstance(result, str), result
        np.testing.assert_array_equal(result[:, 0], reference[:, 0])
        scale = np.maximum(np.max(np.abs(reference[:, 1:]), axis=0), 1e-300)
        worst = np.max(np.abs(result[:, 1:] - reference[:, 1:]), axis=0) / scale
        if platform == "win64":             # the integrator's own error for this set, output by output
            own = np.max(np.abs(run_random.tighter(index, edition)[:, 1:] - reference[:, 1:]), axis=0) / scale
            tolerance = np.maximum(own, 1e-9)
        else:
            tolerance = np.full(len(NAMES), 1e-12)
        bad = {NAMES[i]: (float(worst[i]), float(tolerance[i])) for i in np.flatnonzero(~(worst <= tolerance))}
        assert not bad, f"{platform} {edition} set {index}: outputs off by more than allowed (of their range): {bad}"
        if np.max(worst) > worst_of_all[0]:
            k = int(np.argmax(worst))
            worst_of_all = (float(worst[k]), index, f"{NAMES[k]}; the tighter solution's {tolerance[k]:.3g}")
    ran = sum(not isinstance(run_random("linux64", i, edition), str) for i in range(RANDOM_SETS))
    assert ran >= RANDOM_SETS // 2, f"only {ran} of {RANDOM_SETS} random sets initialize"
    print(f"{platform} {edition}: {ran} random sets, largest difference {worst_of_all[0]:.3g} of an output's "
          f"range (set {worst_of_all[1]}, {worst_of_all[2]})")
