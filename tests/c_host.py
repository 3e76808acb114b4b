"""The C master of tests/c_master as a test helper: compiled once per test session with gcc against
fmpy's FMI 2.0 headers, run in its own process with a clean environment (no LD_PRELOAD, no
PYTHONHOME, PATH=/usr/bin:/bin) the way a C host started from a desktop or a CI runner runs."""
import shutil
import subprocess
from pathlib import Path

import numpy as np

from vehicle4wd_build import fmus as build_fmu

SOURCE = Path(__file__).resolve().parent / "c_master" / "master.c"
RIG = build_fmu.NATIVE.parent / "rig"           # fmi_md.h, the modelDescription scanning it shares
COSIM_SOURCE = SOURCE.parent / "cosim_host.c"
CLEAN_ENV = {"PATH": "/usr/bin:/bin"}
# calibration 1's inputs (test_harness/run/scenarios/calibration1.toml), constant over the run
CALIBRATION1_INPUTS = ("slope=15", "throttle=0.4", "wind_speed=0")


# How the master is built for each platform of the native FMU (build_fmu.PLATFORMS: the same
# compilers) and how it is run here: Wine for win64, qemu-user for aarch64-linux (Debian packages
# wine64, qemu-user and libc6-dev-arm64-cross for its C library)
MASTER_LIBS = {"linux64": ["-ldl", "-lpthread"], "win64": ["-static", "-lpthread"],
               "aarch64-linux": ["-ldl", "-lpthread"]}
WINE = "/usr/lib/wine/wine64"
AARCH64_ROOT = "/usr/aarch64-linux-gnu"
RUNNERS = {"linux64": ([], {}),
           "win64": ([WINE], {"WINEDEBUG": "-all"}),
           "aarch64-linux": (["qemu-aarch64"], {"QEMU_LD_PREFIX": AARCH64_ROOT})}


def platform_tools_missing(platform):
    """None if this machine can build and run the master for `platform`, else what is missing."""
    cc = build_fmu.PLATFORMS[platform]["cc"]
    missing = [cc] if shutil.which(cc) is None else []
    if platform == "win64" and not Path(WINE).is_file():
        missing.append(f"{WINE} (Debian package wine64)")
    if platform == "aarch64-linux":
        if shutil.which("qemu-aarch64") is None:
            missing.append("qemu-aarch64 (Debian package qemu-user)")
        if not Path(AARCH64_ROOT, "lib").is_dir():
            missing.append(f"{AARCH64_ROOT} (Debian package libc6-dev-arm64-cross)")
    return ", ".join(missing) or None


def compile_master(dest_dir, source=SOURCE, platform="linux64", fmi3=False):
    """Path of the compiled master (or another host of tests/c_master) for `platform` (with fmi3:
    the master's FMI 3.0 build, -DFMI3), or None without its compiler."""
    cc = build_fmu.PLATFORMS[platform]["cc"]
    if shutil.which(cc) is None:
        return None
    suffix = ("_fmi3" if fmi3 else "") + ("" if platform == "linux64" else f"_{platform}")
    exe = Path(dest_dir) / (Path(source).stem + suffix + (".exe" if platform == "win64" else ""))
    include = build_fmu.fmi_headers()
    subprocess.run([cc, "-O2", "-Wall", "-Werror", *(["-DFMI3"] if fmi3 else []), f"-I{include}", f"-I{RIG}",
                    "-o", str(exe),
                    str(source), *MASTER_LIBS[platform]], check=True)
    return exe


def platform_env(platform, wine_prefix=None):
    """(command prefix, environment) that runs a program built for `platform` here, in a clean
    environment (plus WINEPREFIX for Wine)."""
    prefix, extra = RUNNERS[platform]
    env = {**CLEAN_ENV, **extra}
    if platform == "win64" and wine_prefix is not None:
        env["WINEPREFIX"] = str(wine_prefix)
    return prefix, env


def compile_cosim_host(dest_dir):
    """Path of the compiled libcosim C host (tests/c_master/cosim_host.c, linked against the
    libcosimc of the libcosimpy wheel), or None without gcc or libcosimpy."""
    try:
        import libcosimpy
    except ImportError:
        return None
    lib_dir = Path(libcosimpy.__file__).parent / "libcosimc"
    if shutil.which("gcc") is None or not (lib_dir / "libcosimc.so").is_file():
        return None
    exe = Path(dest_dir) / "cosim_host"
    subprocess.run(["gcc", "-O2", "-Wall", "-Werror", "-o", str(exe), str(COSIM_SOURCE), f"-L{lib_dir}",
                    "-lcosimc", f"-Wl,-rpath,{lib_dir}"], check=True)
    return exe


def run_master(exe, unzipdir, step, stop, out, names, *start, threads=0, env=None, timeout=300, prefix=()):
    """CompletedProcess of one master run (text output); `prefix` runs it (e.g. under Wine)."""
    args = [*prefix, str(exe)] + (["-t", str(threads)] if threads else [])
    args += [str(unzipdir), str(step), str(stop), str(out), ",".join(names), *start]
    return subprocess.run(args, env=CLEAN_ENV if env is None else env, capture_output=True, text=True,
                          timeout=timeout)


def read_csv(path):
    """The numbers of a host's CSV (master.c writes a header row of names, cosim_host.c none)."""
    with open(path) as f:
        header = f.readline()[:1].isalpha()
    return np.loadtxt(path, delimiter=",", ndmin=2, skiprows=1 if header else 0)


def per_step_us(stdout):
    """The master's own timing line: microseconds per step of its step loop."""
    line = next(line for line in stdout.splitlines() if line.startswith("timing:"))
    return float(line.split(",")[-1].split()[0])
