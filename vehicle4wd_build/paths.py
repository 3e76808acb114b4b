"""Where the build finds its sources and where it writes the FMUs and SSPs.

Sources. In a clone of the repository: `fmu_src/` (the slave scripts, `native/`,
`parking_controller/`, `rig/`, `vehicle4wd/`, `vehicle4wd_fmi_access/`, `vehicle4wd_loader/`). In an installed
wheel the same files are shipped as package data: `vehicle4wd`, `vehicle4wd_fmi_access` and
`vehicle4wd_loader` are packages of their own and the rest sits in `vehicle4wd_build/sources/`.

Artefacts (the built FMUs and SSPs), in this order:
1. the folder named by the environment variable VEHICLE4WD_BUILD_DIR (read at import), if set;
2. in a clone, `dist/` of the clone, as always;
3. installed, the user's cache folder: `$XDG_CACHE_HOME/vehicle4wd` or `~/.cache/vehicle4wd` on
   Linux, `~/Library/Caches/vehicle4wd` on macOS, `%LOCALAPPDATA%\\vehicle4wd\\Cache` on
   Windows, in a subfolder named by the package version and a hash of the sources and the Python
   version (`0.1.0-<12 hex digits>`): two installs never share artefacts built from other sources
   or by another Python. Nothing is ever written into site-packages.
"""
import hashlib
import os
import sys
from pathlib import Path

import vehicle4wd
import vehicle4wd_loader

ENV_BUILD_DIR = "VEHICLE4WD_BUILD_DIR"
HERE = Path(__file__).resolve().parent
_CLONE = HERE.parent
CLONE = _CLONE if (_CLONE / "fmu_src" / "vehicle4wd_slave.py").is_file() else None   # None: installed
SRC = CLONE / "fmu_src" if CLONE else HERE / "sources"
PACKAGE = Path(vehicle4wd.__file__).resolve().parent            # the plant's package (copied into the FMU)
LOADER = Path(vehicle4wd_loader.__file__).resolve().parent
SLAVE = SRC / "vehicle4wd_slave.py"
NATIVE = SRC / "native"
RIG = SRC / "rig"                  # the rig runner vehicle4wd-rt (C), rig.py builds it
CONTROLLER_SLAVE = SRC / "parking_controller_slave.py"
CONTROLLER_PACKAGE = SRC / "parking_controller"


def _installed_package(name):
    import importlib.util

    return Path(importlib.util.find_spec(name).origin).resolve().parent


# the FMI value access both pythonfmu FMUs ship (a package of its own, found without importing it)
FMI_ACCESS = SRC / "vehicle4wd_fmi_access" if CLONE else _installed_package("vehicle4wd_fmi_access")
# the manoeuvres (data files of the harness): the shipped SSP binds one of them
MANOEUVRE_DIR = (CLONE / "test_harness" / "sil" / "manoeuvres") if CLONE else _installed_package("test_harness") / "sil" / "manoeuvres"
_SKIP_SUFFIXES = {".pyc", ".so", ".dll", ".dylib", ".o"}


def source_files():
    """Every file the FMUs and SSPs are built from: Python and C sources, headers, slave
    scripts, the variable tables, the build itself, the manoeuvre files (sorted, no duplicates,
    no compiled files). The rebuild check compares their modification times with the artefacts'."""
    files = set()
    for folder in (SRC, PACKAGE, FMI_ACCESS, LOADER, HERE, MANOEUVRE_DIR):
        for f in folder.rglob("*"):
            if f.is_file() and "__pycache__" not in f.parts and f.suffix not in _SKIP_SUFFIXES:
                files.add(f.resolve())
    return sorted(files)


def newest_source_time():
    return max(f.stat().st_mtime for f in source_files())


def _user_cache_dir():
    if sys.platform == "win32":
        return Path(os.environ.get("LOCALAPPDATA") or Path.home() / "AppData" / "Local") / "vehicle4wd" / "Cache"
    if sys.platform == "darwin":
        return Path.home() / "Library" / "Caches" / "vehicle4wd"
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "vehicle4wd"


def _installed_build_dir():
    from importlib.metadata import PackageNotFoundError, version

    try:
        release = version("vehicle4wd")
    except PackageNotFoundError:
        release = "unknown"
    digest = hashlib.sha256(sys.version.encode())
    for f in source_files():
        digest.update(f.name.encode() + b"\0" + f.read_bytes())
    return _user_cache_dir() / f"{release}-{digest.hexdigest()[:12]}"


def build_dir():
    """The folder of the built artefacts (see the module's docstring)."""
    if os.environ.get(ENV_BUILD_DIR):
        return Path(os.environ[ENV_BUILD_DIR]).expanduser().resolve()
    return CLONE / "dist" if CLONE else _installed_build_dir()


DIST = build_dir()


def write_if_changed(path, text):
    """Write `text` to `path` (folders made) unless it holds that text already, so that a
    generated file's modification time tells when its table last changed; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists() or path.read_text() != text:
        path.write_text(text)
    return path
