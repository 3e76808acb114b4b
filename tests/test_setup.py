"""The README's set-up: exactly two commands (install + the main job; the tests), and one line
naming the Debian/Ubuntu packages the full test suite needs with their install command (the
packages .ci/run installs); a test whose system package is missing skips with that one line."""
import re
from pathlib import Path

import pytest

import system_packages
from system_packages import INSTALL, PACKAGES, import_ecospy

ROOT = Path(__file__).resolve().parent.parent


def setup_section():
    text = (ROOT / "README.md").read_text()
    return text.split("## Set-up", 1)[1].split("\n## ", 1)[0]


def test_setup_has_two_commands_and_names_the_system_packages_in_one_line():
    section = setup_section()
    commands = re.findall(r"```sh\n(.*?)```", section, flags=re.S)
    assert [c.strip() for c in commands[:2]] == ['pip install -e . && python -m test_harness run calibration1',
                                               'pip install -e ".[test]" && python -m pytest']
    lines = [line for line in section.splitlines() if INSTALL in line]
    assert len(lines) == 1, f"the set-up names the packages in one line: `{INSTALL}`"


def test_ci_installs_the_packages_the_readme_names():
    ci = (ROOT / ".ci" / "run").read_text()
    installed = set(re.findall(r":([a-z0-9][a-z0-9.+-]*)\b", ci)) | set(re.findall(r"install -y -qq (\S+) ", ci))
    assert set(PACKAGES) - {"gcc"} == installed & set(PACKAGES), installed     # gcc: the base of the set-up
    assert installed & set(PACKAGES) >= {"libtbb12", "wine64", "qemu-user"}


def test_a_missing_system_library_skips_with_one_line(monkeypatch):
    """ecospy's native library missing raises OSError (libtbb.so.12), which importorskip lets
    through: the helper skips with one line naming the package and its install command."""
    def no_library(name):
        raise OSError("libtbb.so.12: cannot open shared object file: No such file or directory")

    monkeypatch.delenv("CI", raising=False)
    monkeypatch.setattr(system_packages.importlib, "import_module", no_library)
    with pytest.raises(pytest.skip.Exception) as skipped:
        import_ecospy("ecospy.EcosSimulation")
    message = str(skipped.value)
    assert "\n" not in message and "libtbb12" in message and "sudo apt-get install libtbb12" in message
    monkeypatch.setenv("CI", "1")
    with pytest.raises(pytest.fail.Exception, match="libtbb12"):       # CI installs it: a failure there
        import_ecospy("ecospy.EcosSimulation")
