"""Build dist/Vehicle4WD.fmu with pythonfmu and complete its modelDescription.xml.

pythonfmu 0.7.0 writes no units, ranges or <InitialUnknowns>; this script adds them from the
parameter table (fmu_src/vehicle4wd/parameters.py) so that `fmpy validate` accepts the FMU:
<UnitDefinitions> with SI base units (so importers can convert rpm, deg and km/h), a unit on every
Real, min/max on every parameter and input, and every output listed as an initial unknown.

Usage: python build_fmu.py [--dest dist/Vehicle4WD.fmu]
"""
import argparse
import shutil
import sys
import tempfile
import zipfile
from pathlib import Path
from xml.dom.minidom import parseString
from xml.etree import ElementTree as ET

ROOT = Path(__file__).resolve().parent
SRC = ROOT / "fmu_src"
SLAVE = SRC / "vehicle4wd_slave.py"
PACKAGE = SRC / "vehicle4wd"
DEFAULT_DEST = ROOT / "dist" / "Vehicle4WD.fmu"
# FMI 2.0 order of the children of <fmiModelDescription>
ELEMENT_ORDER = ["ModelExchange", "CoSimulation", "UnitDefinitions", "TypeDefinitions",
                 "LogCategories", "DefaultExperiment", "VendorAnnotations", "ModelVariables",
                 "ModelStructure"]
CAPABILITIES = {"canHandleVariableCommunicationStepSize": "true", "canInterpolateInputs": "false",
                "canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true"}

sys.path.insert(0, str(SRC))
from vehicle4wd.parameters import BY_NAME, VARIABLES  # noqa: E402
from vehicle4wd.units import UNITS  # noqa: E402


def _number(x):
    return repr(float(x)) if isinstance(x, float) else str(x)


def complete_model_description(xml_text):
    """Return modelDescription.xml text with units, ranges and initial unknowns added."""
    root = ET.fromstring(xml_text)
    cs = root.find("CoSimulation")
    for key, value in CAPABILITIES.items():
        cs.set(key, value)

    used = sorted({v.unit for v in VARIABLES if v.unit})
    units = ET.Element("UnitDefinitions")
    for name in used:
        exponents, factor = UNITS[name]
        unit = ET.SubElement(units, "Unit", name=name)
        if exponents is not None:
            base = ET.SubElement(unit, "BaseUnit", {k: str(e) for k, e in exponents.items()})
            if factor != 1.0:
                base.set("factor", repr(factor))
    root.append(units)

    scalars = root.find("ModelVariables").findall("ScalarVariable")
    output_indices = []
    for index, sv in enumerate(scalars, start=1):
        var = BY_NAME[sv.get("name")]
        typed = sv[0]
        if var.unit and typed.tag == "Real":
            typed.set("unit", var.unit)
        if var.min is not None:
            typed.set("min", _number(var.min))
            typed.set("max", _number(var.max))
        if var.causality == "output":
            output_indices.append(index)

    structure = root.find("ModelStructure")
    initial = ET.SubElement(structure, "InitialUnknowns")
    for index in output_indices:
        ET.SubElement(initial, "Unknown", index=str(index))

    children = sorted(list(root), key=lambda e: ELEMENT_ORDER.index(e.tag) if e.tag in ELEMENT_ORDER else 99)
    for child in list(root):
        root.remove(child)
    root.extend(children)
    return parseString(ET.tostring(root, encoding="UTF-8")).toprettyxml(indent="  ", encoding="UTF-8")


def _strip_blank_lines(xml_bytes):
    return b"\n".join(line for line in xml_bytes.splitlines() if line.strip()) + b"\n"


def build(dest=DEFAULT_DEST):
    from pythonfmu import FmuBuilder

    from vehicle4wd import kernel

    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    # the optional compiled kernel, shipped in the FMU beside the Python package it speeds up
    library, problem = kernel.compile_kernel()
    if library is None:
        print(f"note: no compiled kernel ({problem}); the FMU runs the Python implementation",
              file=sys.stderr)
    with tempfile.TemporaryDirectory() as tmp:
        raw = FmuBuilder.build_FMU(SLAVE, dest=tmp, project_files=[PACKAGE])
        with zipfile.ZipFile(raw) as zin, zipfile.ZipFile(Path(tmp) / "out.fmu", "w", zipfile.ZIP_DEFLATED) as zout:
            for item in zin.infolist():
                data = zin.read(item.filename)
                if item.filename == "modelDescription.xml":
                    data = _strip_blank_lines(complete_model_description(data))
                zout.writestr(item, data)
        shutil.move(Path(tmp) / "out.fmu", dest)
    return dest


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dest", default=DEFAULT_DEST, help="FMU file to write (default: %(default)s)")
    args = parser.parse_args(argv)
    print(f"wrote {build(args.dest)}")


if __name__ == "__main__":
    main()
