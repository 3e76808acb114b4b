"""A pythonfmu FMU built in a process that ran one before: the FMU it ran imported `pythonfmu`
from its own resources/ (a copy without the binaries, left on sys.path after the FMU was freed);
the build must still use the installed pythonfmu and write the binaries and the loader (it wrote
an FMU without any binary: 'Cannot find shared library', then in C hosts nothing at all). In a
fresh interpreter, as a user's process would be."""
import subprocess
import sys
import zipfile


def test_controller_built_after_running_fmus_in_process_has_its_binaries(pythonfmu_fmu, tmp_path):
    code = f"""
import sys
import fmpy
from vehicle4wd_build import fmus
fmpy.simulate_fmu({str(pythonfmu_fmu)!r}, stop_time=0.1, output_interval=0.05)
assert "pythonfmu" in sys.modules and "resources" in sys.modules["pythonfmu"].__file__   # the FMU's copy
first = fmus.build_controller({str(tmp_path / "ParkingController.fmu")!r})
fmpy.simulate_fmu(str(first), stop_time=0.1, output_interval=0.05)     # the same build, run in process
print(fmus.build_controller({str(tmp_path / "again" / "ParkingController.fmu")!r}))
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "no loader" not in proc.stderr, proc.stderr
    for fmu in (tmp_path / "ParkingController.fmu", tmp_path / "again" / "ParkingController.fmu"):
        names = zipfile.ZipFile(fmu).namelist()
        assert {"binaries/linux64/ParkingController.so", "binaries/linux64/pythonfmu/ParkingController.so"} <= set(names)
