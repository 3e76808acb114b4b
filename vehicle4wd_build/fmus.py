"""Build the FMUs: Vehicle4WD.fmu with pythonfmu (its modelDescription.xml completed), the
native Vehicle4WD_native.fmu (FMI 2.0, and its FMI 3.0 edition Vehicle4WD_native_fmi3.fmu) for every
platform this machine has a compiler for, ParkingController.fmu and the parking SSPs, into the
artefact folder (paths.py: dist/ in a clone); with them the DBC and the rig runner vehicle4wd-rt
(rig.py).

pythonfmu 0.7.0 writes no units, ranges or <InitialUnknowns>; this script adds them from the
parameter table (fmu_src/vehicle4wd/parameters.py) so that `fmpy validate` accepts the FMU:
<UnitDefinitions> with SI base units (so importers can convert rpm, deg and km/h), a unit on every
Real, min/max on every parameter and input, and a ModelStructure with every output's dependencies
(Outputs and InitialUnknowns, from the table's STEP_DEPENDENCIES and INITIAL_DEPENDENCIES).

Usage: python -m vehicle4wd_build [--dest PATH]   (or: vehicle4wd build)
"""
import argparse
import contextlib
import hashlib
import re
import shutil
import sys
import tempfile
import zipfile
from pathlib import Path
from xml.dom.minidom import parseString
from xml.etree import ElementTree as ET

from . import controller
from .paths import (CLONE, CONTROLLER_PACKAGE, CONTROLLER_SLAVE, DIST, FMI_ACCESS, NATIVE, PACKAGE, SLAVE,
                    write_if_changed)

DEFAULT_DEST = DIST / "Vehicle4WD.fmu"
# FMI 2.0 order of the children of <fmiModelDescription>
ELEMENT_ORDER = ["ModelExchange", "CoSimulation", "UnitDefinitions", "TypeDefinitions",
                 "LogCategories", "DefaultExperiment", "VendorAnnotations", "ModelVariables",
                 "ModelStructure"]
CAPABILITIES = {"canHandleVariableCommunicationStepSize": "true", "canInterpolateInputs": "false",
                "canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true"}

from vehicle4wd import parameters as PLANT_TABLE  # noqa: E402
from vehicle4wd.parameters import VARIABLES  # noqa: E402
from vehicle4wd.units import UNITS  # noqa: E402
from vehicle4wd_loader.install import fmi_headers  # noqa: E402  (fmpy's FMI 2.0 headers)


class BuildError(RuntimeError):
    """An artefact could not be built (e.g. no C compiler for the native FMU)."""


def _number(x):
    return repr(float(x)) if isinstance(x, float) else str(x)


def model_structure(variables, table):
    """{output name: (Outputs dependencies, InitialUnknowns dependencies, InitialUnknowns kinds)}, the
    dependencies as variable names in table order, from a variable table's module (`table`: its
    STEP_DEPENDENCIES, INITIAL_DEPENDENCIES and CONSTANT_FACTOR, see vehicle4wd/parameters.py)."""
    order = [v.name for v in variables]
    structure = {}
    for v in variables:
        if v.causality != "output":
            continue
        step = sorted(table.STEP_DEPENDENCIES.get(v.name, ()), key=order.index)
        initial = sorted(set(table.INITIAL_DEPENDENCIES[v.name]), key=order.index)
        kinds = ["constant" if (v.name, k) in table.CONSTANT_FACTOR else "dependent" for k in initial]
        structure[v.name] = (step, initial, kinds)
    return structure


def complete_model_description(xml_text, variables=VARIABLES, units_table=UNITS, table=PLANT_TABLE):
    """Return modelDescription.xml text with units, ranges and the ModelStructure's dependencies
    added, from the variable table `variables` (default: the plant's), its module `table` and the
    unit table `units_table`."""
    by_name = {v.name: v for v in variables}
    root = ET.fromstring(xml_text)
    cs = root.find("CoSimulation")
    for key, value in CAPABILITIES.items():
        cs.set(key, value)

    used = sorted({v.unit for v in variables if v.unit})
    units = ET.Element("UnitDefinitions")
    for name in used:
        exponents, factor = units_table[name]
        unit = ET.SubElement(units, "Unit", name=name)
        if exponents is not None:
            base = ET.SubElement(unit, "BaseUnit", {k: str(e) for k, e in exponents.items()})
            if factor != 1.0:
                base.set("factor", repr(factor))
    root.append(units)

    scalars = root.find("ModelVariables").findall("ScalarVariable")
    output_indices = []
    for index, sv in enumerate(scalars, start=1):
        var = by_name[sv.get("name")]
        typed = sv[0]
        if var.unit and typed.tag == "Real":
            typed.set("unit", var.unit)
        if typed.get("start") is not None and isinstance(var.start, float):
            typed.set("start", repr(var.start))    # pythonfmu writes 16 digits: exactly the table's value
        if var.min is not None:
            typed.set("min", _number(var.min))
            typed.set("max", _number(var.max))
        if var.causality == "output":
            output_indices.append(index)

    # ModelStructure: every output with its dependencies in step mode and in Initialization Mode
    index_of = {sv.get("name"): str(i) for i, sv in enumerate(scalars, start=1)}
    dependencies = model_structure(variables, table)
    structure = root.find("ModelStructure")
    for old in list(structure):
        structure.remove(old)
    outputs = ET.SubElement(structure, "Outputs")
    initial = ET.SubElement(structure, "InitialUnknowns")
    for index in output_indices:
        step, known, kinds = dependencies[scalars[index - 1].get("name")]
        ET.SubElement(outputs, "Unknown", index=str(index), dependencies=" ".join(index_of[n] for n in step),
                      dependenciesKind=" ".join("dependent" for _ in step))
        ET.SubElement(initial, "Unknown", index=str(index), dependencies=" ".join(index_of[n] for n in known),
                      dependenciesKind=" ".join(kinds))

    children = sorted(list(root), key=lambda e: ELEMENT_ORDER.index(e.tag) if e.tag in ELEMENT_ORDER else 99)
    for child in list(root):
        root.remove(child)
    root.extend(children)
    return parseString(ET.tostring(root, encoding="UTF-8")).toprettyxml(indent="  ", encoding="UTF-8")


MODEL_DATA_HEADER = PACKAGE / "model_data.h"


def _c_number(x):
    return "0.0" if x is None else repr(float(x)).replace("inf", "HUGE_VAL")


def model_data_header():
    """Text of fmu_src/vehicle4wd/model_data.h: the parameter table for C (the compiled kernel and
    the native FMU's FMI layer), generated like modelDescription.xml from parameters.py."""
    from vehicle4wd.parameters import INPUTS, OUTPUTS, PARAMETERS

    def c_name(name):
        return name.upper()

    lines = ["/* Generated by vehicle4wd_build/fmus.py from fmu_src/vehicle4wd/parameters.py: do not edit. */",
             "#ifndef V4_MODEL_DATA_H", "#define V4_MODEL_DATA_H", "",
             f"#define V4_NPARAMS {len(PARAMETERS)}", f"#define V4_NINPUTS {len(INPUTS)}",
             f"#define V4_NOUTPUTS {len(OUTPUTS)}", f"#define V4_NVARIABLES {len(VARIABLES)}", "",
             "/* index of each parameter, input and output in its group (table order); the value",
             "   reference of a variable is its index in the whole table, as pythonfmu assigns it */"]
    for prefix, group in (("P", PARAMETERS), ("I", INPUTS), ("O", OUTPUTS)):
        lines += [f"#define V4_{prefix}_{c_name(v.name)} {i}" for i, v in enumerate(group)]
        lines.append("")
    lines += ["/* the ranges of the inputs (a restored state's held values are checked against them) */"]
    lines += [f"#define V4_I_{c_name(v.name)}_{end} {_c_number(x)}" for v in INPUTS if v.min is not None
              for end, x in (("MIN", v.min), ("MAX", v.max))]
    lines.append("")
    lines += ["#ifdef V4_VARIABLE_TABLE",
              "typedef struct {",
              "    const char* name;",
              "    char type;        /* 'R' Real, 'I' Integer, 'B' Boolean */",
              "    char causality;   /* 'p' parameter, 'i' input, 'o' output */",
              "    double start;     /* parameters and inputs */",
              "    int has_range;",
              "    double min, max;",
              "    const char* unit; /* \"\" when none */",
              "} V4Variable;", "",
              "static const V4Variable V4_VARIABLES[V4_NVARIABLES] = {"]
    for v in VARIABLES:
        start = float(v.start) if v.start is not None else None
        lines.append(f'    {{"{v.name}", \'{v.type[0]}\', \'{v.causality[0]}\', {_c_number(start)}, '
                     f'{0 if v.min is None else 1}, {_c_number(v.min)}, {_c_number(v.max)}, "{v.unit or ""}"}},')
    lines += ["};", "#endif /* V4_VARIABLE_TABLE */", "", "#endif /* V4_MODEL_DATA_H */", ""]
    return "\n".join(lines)


def write_model_data_header(path=None):
    """(Re)write model_data.h when the table changed; returns its path. In a clone that is
    fmu_src/vehicle4wd/model_data.h (committed); installed, the header shipped in the package is
    never rewritten: the build uses a copy in the artefact folder."""
    return write_if_changed(path or (MODEL_DATA_HEADER if CLONE else DIST / "model_data.h"), model_data_header())


def _strip_blank_lines(xml_bytes):
    return b"\n".join(line for line in xml_bytes.splitlines() if line.strip()) + b"\n"


def namespaced_sources(dest_dir, slave=SLAVE, source_package=PACKAGE, shared=(FMI_ACCESS,)):
    """(script, [package, *shared packages]): copies of a slave script, its package and the
    packages it shares with the other FMU (`shared`: the FMI value access, vehicle4wd_fmi_access)
    for one FMU, named e.g. vehicle4wd_slave_<hash>, vehicle4wd_<hash> and
    vehicle4wd_fmi_access_<hash> (hash of the sources), the script importing that package (which
    imports itself relatively) and the package's imports of a shared package renamed to its copy.
    An FMU then runs its own code even in a process that imported the checkout's packages or
    another build (pythonfmu imports the script and the packages by name)."""
    digest = hashlib.sha256(slave.read_bytes())
    for root in (*shared, source_package):
        digest.update(root.name.encode() + b"\0")
        for f in sorted(root.rglob("*")):
            if f.is_file() and "__pycache__" not in f.parts:
                digest.update(f.relative_to(root).as_posix().encode() + b"\0" + f.read_bytes())
    build = digest.hexdigest()[:12]
    dest_dir.mkdir(parents=True)
    packages = []
    for root in (source_package, *shared):
        packages.append(dest_dir / f"{root.name}_{build}")
        shutil.copytree(root, packages[-1], ignore=shutil.ignore_patterns("__pycache__"))
    for f in packages[0].rglob("*.py"):
        text = f.read_text()
        for root in shared:
            text = re.sub(rf"^(\s*)(from|import) {root.name}\b", rf"\1\2 {root.name}_{build}", text, flags=re.M)
        f.write_text(text)
    script = dest_dir / f"{slave.stem}_{build}.py"
    script.write_text(re.sub(rf"^(from|import) {source_package.name}\b", rf"\1 {packages[0].name}", slave.read_text(),
                             flags=re.M))
    return script, packages


@contextlib.contextmanager
def _builder_imports(script, packages):
    """pythonfmu's builder imports the script by module name: make it import the copies, and forget
    them afterwards. The process keeps its own modules of those names, if any (`vehicle4wd_slave`,
    or an FMU of the same build it ran in process), set aside meanwhile."""
    names = {p.name for p in packages}

    def ours(m):
        return m == script.stem or m.split(".")[0] in names

    saved = {m: sys.modules.pop(m) for m in [m for m in sys.modules if ours(m)]}
    try:
        yield
    finally:
        for name in [m for m in sys.modules if ours(m)]:
            del sys.modules[name]
        sys.modules.update(saved)
        while str(script.parent) in sys.path:
            sys.path.remove(str(script.parent))


def build(dest=DEFAULT_DEST):
    from vehicle4wd import kernel

    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        package = PACKAGE
        if not CLONE:       # installed: never write into site-packages, build from a copy
            package = Path(tmp) / PACKAGE.name
            shutil.copytree(PACKAGE, package, ignore=shutil.ignore_patterns("__pycache__", "_kernel.*"))
        # the optional compiled kernel, shipped in the FMU beside the Python package it speeds up
        write_model_data_header(package / "model_data.h")
        library, problem = kernel.compile_kernel(package / kernel.LIBRARY.name)
        if library is None:
            print(f"note: no compiled kernel ({problem}); the FMU runs the Python implementation "
                  "(install gcc for the compiled one)", file=sys.stderr)
        return _build_pythonfmu(SLAVE, package, dest, complete_model_description)


@contextlib.contextmanager
def installed_pythonfmu():
    """pythonfmu's builder as installed (with its binaries), even in a process that ran a
    pythonfmu FMU: such an FMU imports `pythonfmu` from its own resources/ (a copy without the
    binaries, its folder left on sys.path after the FMU is freed), and a builder of that copy writes
    an FMU without binaries. The process keeps its own modules afterwards."""
    from importlib.metadata import distribution

    root = Path(distribution("pythonfmu").locate_file("pythonfmu")).resolve()
    current = sys.modules.get("pythonfmu")
    if current is not None and Path(current.__file__).resolve().parent == root:
        yield
        return
    saved = {m: sys.modules.pop(m) for m in [m for m in sys.modules if m.split(".")[0] == "pythonfmu"]}
    sys.path.insert(0, str(root.parent))
    try:
        yield
    finally:
        sys.path.remove(str(root.parent))
        for m in [m for m in sys.modules if m.split(".")[0] == "pythonfmu"]:
            del sys.modules[m]
        sys.modules.update(saved)


def _build_pythonfmu(script, package, dest, complete):
    """A pythonfmu FMU of `script`, its `package` and the FMI value access (vehicle4wd_fmi_access),
    all named per build (namespaced_sources), its modelDescription passed through `complete`, the
    loader as its Linux binary."""
    with tempfile.TemporaryDirectory() as tmp, installed_pythonfmu():
        from pythonfmu import FmuBuilder

        slave, packages = namespaced_sources(Path(tmp) / "src", script, package)
        with _builder_imports(slave, packages):
            raw = FmuBuilder.build_FMU(slave, dest=tmp, project_files=packages)
        _write_completed(raw, dest, complete)
    _install_loader(dest, channel=True)       # both adapters are fmi_access.TableSlave
    return dest


def _install_loader(dest, channel=False):
    """Linux binary: the loader of fmu_src/vehicle4wd_loader in front of pythonfmu's wrapper (C hosts need
    no LD_PRELOAD; the FMU finds its Python itself)."""
    from vehicle4wd_loader import install_loader

    problem = install_loader(dest, channel)
    if problem:
        print(f"note: no loader ({problem}); C hosts need libpython preloaded", file=sys.stderr)


NATIVE_DEST = DIST / "Vehicle4WD_native.fmu"
NATIVE_IDENTIFIER = "Vehicle4WD_native"
NATIVE_MAIN = "fmi2_vehicle4wd.c"       # the one translation unit: it includes NATIVE_COMMON
NATIVE_COMMON = "fmi_common.c"          # the model side shared with the FMI 3.0 layer; includes kernel.c
FMI2_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")


def native_sources():
    """{name in the FMU's sources/: path}: the FMI layer, the model side it shares with the FMI 3.0
    layer, the header shared with the loader, the kernel, its table, fmpy's FMI 2.0 headers."""
    headers = fmi_headers()
    return {NATIVE_MAIN: NATIVE / NATIVE_MAIN, NATIVE_COMMON: NATIVE / NATIVE_COMMON,
            "v4_fmi_common.h": NATIVE / "v4_fmi_common.h",
            "kernel.c": PACKAGE / "kernel.c", "model_data.h": write_model_data_header(),
            **{h: headers / h for h in FMI2_HEADERS}}


def native_model_description(sources):
    """modelDescription.xml of the native FMU: the pythonfmu slave's own variable list (same names,
    value references, start values, default experiment), completed like the pythonfmu FMU's, with
    the native capabilities, <SourceFiles> and a GUID that is a hash of the interface and sources."""
    import uuid

    from pythonfmu.builder import get_model_class

    sys.path.insert(0, str(SLAVE.parent))     # pythonfmu imports the script by its module name
    try:
        slave = get_model_class(SLAVE)(instance_name="modelDescription")
    finally:
        sys.path.remove(str(SLAVE.parent))
    root = slave.to_xml()
    for key in ("generationDateAndTime", "guid"):
        root.attrib.pop(key, None)
    root.set("generationTool", "Vehicle4WD vehicle4wd_build (native FMI 2.0 layer)")
    cs = root.find("CoSimulation")
    cs.attrib.update(modelIdentifier=NATIVE_IDENTIFIER, needsExecutionTool="false",
                     canNotUseMemoryManagementFunctions="false", canBeInstantiatedOnlyOncePerProcess="false")
    files = ET.SubElement(cs, "SourceFiles")
    ET.SubElement(files, "File", name=NATIVE_MAIN)
    text = _strip_blank_lines(complete_model_description(ET.tostring(root, encoding="UTF-8")))
    digest = hashlib.sha256(text + b"".join(sources[n].read_bytes() for n in sorted(sources)))
    guid = str(uuid.uuid5(uuid.NAMESPACE_URL, f"vehicle4wd-native:{digest.hexdigest()}"))
    return guid, text.replace(b"<fmiModelDescription ", f'<fmiModelDescription guid="{{{guid}}}" '.encode(), 1)


# The native FMU's platforms: FMI 2.0 folder name (FMI 3.0 name), the C compiler that builds for it
# (Debian: gcc, gcc-mingw-w64-x86-64, gcc-aarch64-linux-gnu), the package that has it, the binary's
# suffix and the platform's own flags. linux64 is built by the host's gcc on Linux x86_64; the others
# by the cross compilers where they are installed.
PLATFORMS = {
    "linux64": dict(fmi3="x86_64-linux", cc="gcc", package="gcc", suffix=".so", flags=["-fPIC"]),
    "win64": dict(fmi3="x86_64-windows", cc="x86_64-w64-mingw32-gcc", package="gcc-mingw-w64-x86-64",
                  suffix=".dll", flags=["-static-libgcc"]),    # no libgcc DLL beside the FMU's
    "aarch64-linux": dict(fmi3="aarch64-linux", cc="aarch64-linux-gnu-gcc", package="gcc-aarch64-linux-gnu",
                          suffix=".so", flags=["-fPIC"]),
}
NATIVE_CFLAGS = ["-O2", "-ffp-contract=off", "-shared", "-fvisibility=hidden"]   # as kernel.py


def compile_native(sources_dir, dest, platform="linux64", main=NATIVE_MAIN, compiler=None):
    """Compile the native FMU's binary for `platform` (a key of PLATFORMS) from its sources/
    folder (as kernel.py compiles the kernel), with the platform's compiler or `compiler`."""
    import subprocess

    spec = PLATFORMS[platform]
    compiler = compiler or spec["cc"]
    cmd = [compiler, *NATIVE_CFLAGS, *spec["flags"], f"-I{sources_dir}", "-o", str(dest),
           str(Path(sources_dir) / main), "-lm"]
    try:
        subprocess.run(cmd, check=True, capture_output=True, text=True)
    except OSError as e:
        raise BuildError(f"the native FMU needs a C compiler: {compiler} not found ({e.strerror}); "
                         f"install {'gcc' if platform == 'linux64' else compiler} "
                         f"(Debian/Ubuntu: apt install {spec['package']})") from None
    except subprocess.CalledProcessError as e:
        raise BuildError(f"{' '.join(cmd)} failed:\n{e.stderr}") from None
    return dest


def native_platforms():
    """The PLATFORMS this machine can build binaries for, and a note on those it cannot. linux64 is
    always listed on Linux x86_64: without gcc its build is the clear BuildError of compile_native."""
    import platform

    found, missing = [], []
    for name, spec in PLATFORMS.items():
        if name == "linux64":
            if platform.system() == "Linux" and platform.machine() == "x86_64":
                found.append(name)
            else:
                missing.append(f"{name} (built on Linux x86_64 only)")
        elif shutil.which(spec["cc"]) is None:
            missing.append(f"{name} (no {spec['cc']}; Debian/Ubuntu: apt install {spec['package']})")
        else:
            found.append(name)
    note = None
    if missing:
        note = (f"the native FMU has no binary for {', '.join(missing)}"
                + ("" if found else "; it ships sources only (compile with fmpy.build.build_platform_binary)"))
    return found, note


def native_binaries(staged, tmp, identifier, main=NATIVE_MAIN, folder=lambda platform: platform):
    """{path in the FMU: bytes} of the binaries compiled from `staged` sources for every platform
    this machine can build (a note on stderr for the others); `folder` maps a PLATFORMS key to the
    FMU's binaries/ folder name."""
    platforms, note = native_platforms()
    if note:
        print(f"note: {note}", file=sys.stderr)
    files = {}
    for platform in platforms:
        suffix = PLATFORMS[platform]["suffix"]
        try:
            binary = compile_native(staged, Path(tmp) / f"{platform}{suffix}", platform, main)
        except BuildError as e:
            if platform == "linux64":
                raise
            # e.g. a cross compiler without its C library: that platform is left out
            lines = str(e).splitlines()
            first = next((line for line in lines[1:] if line.strip()), lines[0])
            print(f"note: no {platform} binary: {PLATFORMS[platform]['cc']} failed ({first.strip()})",
                  file=sys.stderr)
            continue
        files[f"binaries/{folder(platform)}/{identifier}{suffix}"] = binary.read_bytes()
    return files


def build_native(dest=NATIVE_DEST):
    """Write the native FMU: modelDescription.xml, sources/ (C, compilable elsewhere, e.g. by
    fmpy.build.build_platform_binary) and binaries/<platform>/<modelIdentifier>.so|.dll for every
    platform of PLATFORMS this machine has a compiler for."""
    sources = native_sources()
    guid, description = native_model_description(sources)
    return _write_native(dest, sources, f'#define V4_GUID "{{{guid}}}"\n#define V4_MODEL_IDENTIFIER "{NATIVE_IDENTIFIER}"\n', {"modelDescription.xml": description},
                         NATIVE_IDENTIFIER, NATIVE_MAIN, lambda platform: platform)


def _write_native(dest, sources, guid_header, extra, identifier, main, folder):
    """A native FMU at `dest`: `extra` files (modelDescription.xml ...), sources/ (`sources` and
    fmu_guid.h with `guid_header`) and the binaries compiled from them (native_binaries)."""
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        staged = Path(tmp) / "sources"
        staged.mkdir()
        for name, path in sources.items():
            shutil.copyfile(path, staged / name)
        (staged / "fmu_guid.h").write_text("/* Generated by vehicle4wd_build/fmus.py */\n" + guid_header)
        files = {**extra, **{f"sources/{p.name}": p.read_bytes() for p in sorted(staged.iterdir())},
                 **native_binaries(staged, tmp, identifier, main, folder)}
        with zipfile.ZipFile(Path(tmp) / "out.fmu", "w", zipfile.ZIP_DEFLATED) as zout:
            for name, data in files.items():
                zout.writestr(name, data)
        shutil.move(Path(tmp) / "out.fmu", dest)
    return dest


# ---- the FMI 3.0 edition of the native FMU ----------------------------------------------------------
FMI3_DEST = DIST / "Vehicle4WD_native_fmi3.fmu"
FMI3_IDENTIFIER = "Vehicle4WD_native_fmi3"
FMI3_MAIN = "fmi3_vehicle4wd.c"          # includes NATIVE_COMMON, as the FMI 2.0 layer does
FMI3_HEADERS = ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")   # fmpy ships them too
FMI3_TIME_VR = 1000000      # value reference of the independent variable `time`, outside the table's
FMI3_TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}
FMI3_CAPABILITIES = dict(needsExecutionTool="false", canBeInstantiatedOnlyOncePerProcess="false",
                         canGetAndSetFMUState="true", canSerializeFMUState="true",
                         canHandleVariableCommunicationStepSize="true", hasEventMode="false",
                         providesIntermediateUpdate="false", canReturnEarlyAfterIntermediateUpdate="false")
FMI3_BUILD_DESCRIPTION = f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiBuildDescription fmiVersion="3.0">
  <BuildConfiguration modelIdentifier="{FMI3_IDENTIFIER}">
    <SourceFileSet language="C99">
      <SourceFile name="{FMI3_MAIN}"/>
    </SourceFileSet>
  </BuildConfiguration>
</fmiBuildDescription>
"""


def fmi3_sources():
    """{name in sources/: path} of the FMI 3.0 edition: its layer, the shared model side, the kernel
    and its table, fmpy's FMI 3.0 headers."""
    headers = fmi_headers()
    shared = {k: v for k, v in native_sources().items() if k not in (NATIVE_MAIN, *FMI2_HEADERS)}
    return {FMI3_MAIN: NATIVE / FMI3_MAIN, **shared, **{h: headers / h for h in FMI3_HEADERS}}


def fmi3_model_description(fmi2_description, sources):
    """(instantiation token, modelDescription.xml) of the FMI 3.0 edition, translated from the FMI
    2.0 native FMU's: the same variables (names, value references, start values, ranges, units,
    descriptions) in FMI 3.0 types, the independent variable `time` (FMI3_TIME_VR), the same
    ModelStructure with value references in place of indices; the token a hash of it and the sources."""
    import uuid

    md2 = ET.fromstring(fmi2_description)
    root = ET.Element("fmiModelDescription", fmiVersion="3.0")
    for key in ("modelName", "description", "author", "license", "version", "variableNamingConvention"):
        if md2.get(key) is not None:
            root.set(key, md2.get(key))
    root.set("generationTool", "Vehicle4WD vehicle4wd_build (native FMI 3.0 layer)")
    ET.SubElement(root, "CoSimulation", modelIdentifier=FMI3_IDENTIFIER, **FMI3_CAPABILITIES)
    root.append(md2.find("UnitDefinitions"))
    categories = ET.SubElement(root, "LogCategories")
    for category in md2.find("LogCategories"):
        ET.SubElement(categories, "Category", name=category.get("name"),
                      description=category.get("description", "").replace("fmi2", "fmi3"))
    root.append(md2.find("DefaultExperiment"))
    variables = ET.SubElement(root, "ModelVariables")
    ET.SubElement(variables, "Float64", name="time", valueReference=str(FMI3_TIME_VR), causality="independent",
                  variability="continuous", description="Simulation time")
    scalars = md2.find("ModelVariables").findall("ScalarVariable")
    for sv in scalars:
        typed = sv[0]
        attributes = {k: sv.get(k) for k in ("name", "valueReference", "description", "causality", "variability",
                                             "initial") if sv.get(k) is not None}
        ET.SubElement(variables, FMI3_TYPES[typed.tag], {**attributes, **typed.attrib})
    structure = ET.SubElement(root, "ModelStructure")
    vr_of = {str(i): sv.get("valueReference") for i, sv in enumerate(scalars, start=1)}
    for group, tag in (("Outputs", "Output"), ("InitialUnknowns", "InitialUnknown")):
        for unknown in md2.find("ModelStructure").find(group) or []:
            element = ET.SubElement(structure, tag, valueReference=vr_of[unknown.get("index")])
            if unknown.get("dependencies") is not None:
                element.set("dependencies", " ".join(vr_of[i] for i in unknown.get("dependencies").split()))
            if unknown.get("dependenciesKind") is not None:
                element.set("dependenciesKind", unknown.get("dependenciesKind"))
    text = _strip_blank_lines(parseString(ET.tostring(root, encoding="UTF-8")).toprettyxml(indent="  ", encoding="UTF-8"))
    digest = hashlib.sha256(text + b"".join(sources[n].read_bytes() for n in sorted(sources)))
    token = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"vehicle4wd-native-fmi3:{digest.hexdigest()}")) + "}"
    return token, text.replace(b"<fmiModelDescription ", f'<fmiModelDescription instantiationToken="{token}" '.encode(), 1)


def build_native_fmi3(dest=FMI3_DEST):
    """Write the FMI 3.0 edition of the native FMU: modelDescription.xml, sources/ with
    buildDescription.xml, binaries/<FMI 3.0 platform tuple>/ for every platform this machine builds."""
    sources = fmi3_sources()
    _, fmi2_description = native_model_description(native_sources())
    token, description = fmi3_model_description(fmi2_description, sources)
    with tempfile.TemporaryDirectory() as tmp:
        build_description = Path(tmp) / "buildDescription.xml"
        build_description.write_text(FMI3_BUILD_DESCRIPTION)
        return _write_native(dest, {**sources, "buildDescription.xml": build_description},
                             f'#define V4_GUID "{token}"\n#define V4_TIME_VR {FMI3_TIME_VR}u\n'
                             f'#define V4_MODEL_IDENTIFIER "{FMI3_IDENTIFIER}"\n',
                             {"modelDescription.xml": description}, FMI3_IDENTIFIER, FMI3_MAIN,
                             lambda platform: PLATFORMS[platform]["fmi3"])

CONTROLLER_DEST = DIST / "ParkingController.fmu"
SSP_DEST = DIST / "ParkingManoeuvre.ssp"
NATIVE_SSP_DEST = DIST / "ParkingManoeuvre_native.ssp"   # the same system, native plant (HIL)


def _write_completed(raw, dest, complete):
    """Copy the FMU `raw` to `dest` with its modelDescription.xml passed through `complete`."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out.fmu"
        with zipfile.ZipFile(raw) as zin, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zout:
            for item in zin.infolist():
                data = zin.read(item.filename)
                if item.filename == "modelDescription.xml":
                    data = _strip_blank_lines(complete(data))
                zout.writestr(item, data)
        shutil.move(out, dest)


def build_controller(dest=CONTROLLER_DEST):
    """dist/ParkingController.fmu: the reference parking controller (pythonfmu), its
    modelDescription completed from its own table (fmu_src/parking_controller/variables.py)."""
    table = controller_variables()

    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    return _build_pythonfmu(CONTROLLER_SLAVE, CONTROLLER_PACKAGE, dest, lambda xml: complete_model_description(
        xml, table.VARIABLES, {**UNITS, **table.EXTRA_UNITS}, table))


def controller_variables():
    """The controller's variable table (controller.module)."""
    return controller.module("variables")


def build_parking_ssp(dest=SSP_DEST, plant=DEFAULT_DEST, controller=CONTROLLER_DEST):
    """dist/ParkingManoeuvre.ssp: plant and controller FMUs wired as an SSP 1.0 system with the
    shipped manoeuvre's values (system.py)."""
    from . import system

    return system.build_ssp(dest, plant, controller)


DBC_DEST = DIST / "Vehicle4WD.dbc"


def build_dbc(dest=DBC_DEST):
    """dist/Vehicle4WD.dbc: the plant's CAN interface for a HIL rig, written from the CAN mapping
    table (can_mapping.py, itself drawn from the plant's and the controller's variable tables)."""
    from .dbc import write_dbc

    return write_dbc(dest)


def main(argv=None, prog=None):
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    parser.add_argument("--dest", default=DEFAULT_DEST, help="FMU file to write (default: %(default)s)")
    args = parser.parse_args(argv)
    print(f"wrote {build(args.dest)}")
    print(f"wrote {build_controller()}")
    print(f"wrote {build_parking_ssp(plant=args.dest)}")
    try:
        native = build_native()
    except BuildError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"wrote {native}")
    print(f"wrote {build_native_fmi3()}")
    print(f"wrote {build_parking_ssp(NATIVE_SSP_DEST, plant=native)}")
    print(f"wrote {build_dbc()}")
    from . import rig
    try:
        print(f"wrote {rig.build_rt()}")
    except rig.RigBuildError as e:       # e.g. not Linux: the FMUs are built all the same
        print(f"note: no rig runner ({e})", file=sys.stderr)
    return 0


if __name__ == "__main__":
    main()
