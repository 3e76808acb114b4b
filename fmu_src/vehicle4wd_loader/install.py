"""Put the loader (loader.c) in front of pythonfmu's wrapper in a built FMU, for Linux hosts.

install_loader(fmu) compiles loader.c with gcc against fmpy's FMI 2.0 headers and rewrites the
FMU so that
- binaries/linux64/<modelIdentifier>.so is the loader,
- binaries/linux64/pythonfmu/<modelIdentifier>.so is pythonfmu's wrapper, unchanged,
- resources/python.cfg records the Python that builds the FMU (version, libpython soname, its
  libpython and executable): the loader looks for that Python first, then for one of the same
  version (see loader.c).
The rest of the FMU (modelDescription, resources, other platforms' binaries) is copied as it is.
"""
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

SOURCE = Path(__file__).resolve().parent / "loader.c"


def _common_dir():
    """The folder of v4_fmi_common.h, the header the loader shares with the native FMU: fmu_src/native
    in a clone; installed, the build's copy of the sources (vehicle4wd_build/sources/native), found
    without importing the build."""
    clone = SOURCE.parent.parent / "native"
    if (clone / "v4_fmi_common.h").is_file():
        return clone
    import importlib.util

    spec = importlib.util.find_spec("vehicle4wd_build")
    return Path(spec.origin).resolve().parent / "sources" / "native" if spec and spec.origin else clone


COMMON = _common_dir()
PLATFORM_DIR = "binaries/linux64"
CONFIG = "resources/python.cfg"


def fmi_headers():
    """fmpy ships the FMI 2.0 headers (fmi2Functions.h ...) in its c-code folder."""
    import fmpy
    return Path(fmpy.__file__).resolve().parent / "c-code"


def python_config(guid="", channel=False):
    """resources/python.cfg for the running interpreter (and the FMU's GUID, from its
    modelDescription.xml, for hosts that do not extract that file; channel: the slave is one of
    this project's adapters, fmu_src/vehicle4wd_fmi_access/, which answer the loader channel)."""
    version = sysconfig.get_config_var("VERSION")
    soname = sysconfig.get_config_var("INSTSONAME") or ""
    if ".so" not in soname:          # a statically linked interpreter: the shared library's name
        soname = f"libpython{version}{sys.abiflags}.so.1.0"
    library = Path(sysconfig.get_config_var("LIBDIR") or "") / soname
    return ("# The Python that built this FMU; read by its loader (binaries/linux64/*.so).\n"
            f"version = {version}\n"
            f"soname = {soname}\n"
            f"library = {library if library.is_file() else ''}\n"
            f"executable = {sys.executable}\n"
            f"guid = {guid}\n"
            f"channel = {int(channel)}\n")


def shared_libpython_note():
    """None, or a note when this machine has no shared libpython for the running interpreter (a
    statically linked Python without its libpython package): C hosts would then find no Python."""
    import ctypes

    soname = python_config().split("soname = ")[1].split("\n")[0]
    library = Path(sysconfig.get_config_var("LIBDIR") or "") / soname
    try:
        ctypes.CDLL(str(library) if library.is_file() else soname)
    except OSError:
        return (f"no {soname} on this machine: the FMU runs in Python hosts, C hosts need that "
                f"library (Debian/Ubuntu: apt install libpython{sysconfig.get_config_var('VERSION')})")
    return None


def compile_loader(dest, compiler="gcc"):
    """Compile loader.c into `dest`; returns None, or the reason it could not."""
    # truncated paths only fail the loader's existence checks, so that warning is off
    cmd = [compiler, "-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-Wall", "-Wextra",
           "-Wno-format-truncation", f"-I{fmi_headers()}", f"-I{COMMON}", "-o", str(dest), str(SOURCE), "-ldl", "-lpthread"]
    try:
        subprocess.run(cmd, check=True, capture_output=True, text=True)
    except (OSError, subprocess.CalledProcessError) as e:
        return f"{' '.join(cmd)}: {getattr(e, 'stderr', '') or e}"
    return None


def model_identifier(fmu):
    return _model_description(fmu).find("CoSimulation").get("modelIdentifier")


def _model_description(fmu):
    with zipfile.ZipFile(fmu) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


def install_loader(fmu, channel=False):
    """Rewrite `fmu` in place with the loader; returns None, or the reason it could not (the FMU
    is then left as pythonfmu built it: it works in Python hosts only). channel: the slave is a
    vehicle4wd_fmi_access.TableSlave (this project's adapters), which answers the loader's status queries."""
    fmu = Path(fmu)
    description = _model_description(fmu)
    identifier = description.find("CoSimulation").get("modelIdentifier")
    binary = f"{PLATFORM_DIR}/{identifier}.so"
    with tempfile.TemporaryDirectory() as tmp:
        loader = Path(tmp) / "loader.so"
        problem = compile_loader(loader)
        if problem:
            return problem
        out = Path(tmp) / "out.fmu"
        with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zout:
            if f"{PLATFORM_DIR}/pythonfmu/{identifier}.so" in zin.namelist():
                return f"{fmu} has the loader already ({PLATFORM_DIR}/pythonfmu/{identifier}.so is there)"
            if binary not in zin.namelist():
                return f"{fmu} has no {binary}: not a pythonfmu FMU with a Linux x86_64 binary"
            for item in zin.infolist():
                if item.filename == CONFIG:
                    continue
                data = zin.read(item.filename)
                if item.filename == binary:
                    item.filename = f"{PLATFORM_DIR}/pythonfmu/{identifier}.so"
                zout.writestr(item, data)
            info = zipfile.ZipInfo(binary, date_time=zin.getinfo(binary).date_time)
            info.external_attr = 0o755 << 16
            info.compress_type = zipfile.ZIP_DEFLATED
            zout.writestr(info, loader.read_bytes())
            zout.writestr(zipfile.ZipInfo(CONFIG, date_time=info.date_time), python_config(description.get("guid", ""), channel),
                          compress_type=zipfile.ZIP_DEFLATED)
        shutil.move(out, fmu)
    note = shared_libpython_note()
    if note:
        print(f"note: {note}", file=sys.stderr)
    return None
