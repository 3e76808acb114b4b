"""The native FMU's sources/ as a rig tool's target compiler builds them (dSPACE, Speedgoat, ETAS
and NI build FMUs from source): C99, `-std=c99 -pedantic -Wall -Wextra -Werror` under gcc and
clang, no header beyond the C library's (and <math.h>), one translation unit named by the FMI 2.0
<SourceFiles> and the FMI 3.0 buildDescription.xml. The binary built that way, put in place of the
shipped one, runs calibration 1 in the C host (tests/c_master/master.c) to the shipped binary's
numbers."""
import re
import shutil
import subprocess
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest

import system_packages
from c_host import CALIBRATION1_INPUTS, compile_master, read_csv, run_master
from vehicle4wd_build import fmus as build_fmu

STRICT = ["-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror"]
# the C99 standard library's headers
C_LIBRARY = {"assert.h", "complex.h", "ctype.h", "errno.h", "fenv.h", "float.h", "inttypes.h", "iso646.h",
             "limits.h", "locale.h", "math.h", "setjmp.h", "signal.h", "stdarg.h", "stdbool.h", "stddef.h",
             "stdint.h", "stdio.h", "stdlib.h", "string.h", "tgmath.h", "time.h", "wchar.h", "wctype.h"}
OUTPUTS = ("vehicle_speed", "engine_speed", "position")
EDITIONS = {"fmi2": ("linux64", build_fmu.NATIVE_MAIN), "fmi3": ("x86_64-linux", build_fmu.FMI3_MAIN)}


@pytest.fixture(scope="module")
def editions(native_fmu, tmp_path_factory):
    """{edition: unzipped FMU folder} of the FMI 2.0 and FMI 3.0 native FMUs."""
    tmp = tmp_path_factory.mktemp("source_build")
    fmu3 = build_fmu.build_native_fmi3(tmp / "Vehicle4WD_native_fmi3.fmu")
    out = {}
    for edition, fmu in (("fmi2", native_fmu), ("fmi3", fmu3)):
        with zipfile.ZipFile(fmu) as z:
            z.extractall(tmp / edition)
        out[edition] = tmp / edition
    return out


def test_sources_include_only_the_c_library_and_their_own_files(editions):
    for folder in editions.values():
        sources = folder / "sources"
        own = {p.name for p in sources.iterdir()}
        for f in sources.glob("*.[ch]"):
            for system in re.findall(r'^\s*#\s*include\s*<([^>]+)>', f.read_text(), re.M):
                assert system in C_LIBRARY, f"{f.name} includes <{system}>"
            for local in re.findall(r'^\s*#\s*include\s*"([^"]+)"', f.read_text(), re.M):
                assert local in own, f"{f.name} includes \"{local}\", not in sources/"


def test_the_single_translation_unit_is_named(editions):
    md2 = ET.parse(editions["fmi2"] / "modelDescription.xml").getroot()
    assert [f.get("name") for f in md2.find("CoSimulation/SourceFiles")] == [build_fmu.NATIVE_MAIN]
    bd = ET.parse(editions["fmi3"] / "sources" / "buildDescription.xml").getroot()
    files = [f.get("name") for f in bd.iter("SourceFile")]
    assert files == [build_fmu.FMI3_MAIN] and bd.find("BuildConfiguration/SourceFileSet").get("language") == "C99"
    md3 = ET.parse(editions["fmi3"] / "modelDescription.xml").getroot()
    assert bd.find("BuildConfiguration").get("modelIdentifier") == md3.find("CoSimulation").get("modelIdentifier")


@pytest.mark.parametrize("edition", sorted(EDITIONS))
@pytest.mark.parametrize("compiler", ["gcc", "clang"])
def test_strict_build_runs_in_the_c_host(editions, edition, compiler, tmp_path):
    if shutil.which(compiler) is None:
        system_packages.skip_or_fail(compiler)
    folder = editions[edition]
    platform, main = EDITIONS[edition]
    identifier = next(p.stem for p in (folder / "binaries" / platform).iterdir())
    built = tmp_path / f"{identifier}.so"
    done = subprocess.run([compiler, *STRICT, "-O2", "-ffp-contract=off", "-fPIC", "-shared",
                           f"-I{folder / 'sources'}", "-o", str(built), str(folder / "sources" / main), "-lm"],
                          capture_output=True, text=True)
    assert done.returncode == 0 and not done.stderr, done.stderr
    master = compile_master(tmp_path, fmi3=edition == "fmi3")
    copy = tmp_path / "fmu"
    shutil.copytree(folder, copy)
    shutil.copyfile(built, copy / "binaries" / platform / f"{identifier}.so")
    results = {}
    for name, unzipdir in (("shipped", folder), ("strict", copy)):
        run = run_master(master, unzipdir, 0.01, 2.0, tmp_path / f"{name}.csv", OUTPUTS, *CALIBRATION1_INPUTS)
        assert run.returncode == 0, run.stderr
        results[name] = read_csv(tmp_path / f"{name}.csv")
    assert results["strict"].shape == results["shipped"].shape == (201, 1 + len(OUTPUTS))
    assert results["strict"][-1, 1] > 1.0            # calibration 1 drives off
    if compiler == "gcc":
        assert np.array_equal(results["strict"], results["shipped"])      # the same compiler: the same numbers
    else:
        np.testing.assert_allclose(results["strict"], results["shipped"], rtol=1e-9, atol=1e-12)
