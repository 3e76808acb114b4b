"""docs/model.md, "Parking" and "Sensors, actuators, parking brake and faults": with the parking
inputs and parameters at their defaults, every run is the paper's model bit for bit, and with the ECU
signals' inputs and parameters at theirs every run is the parking model bit for bit: traces written
by main before each extension (tests/reference/) are reproduced exactly, through the FMU and in
both backends."""
import csv
import sys
from pathlib import Path

import pytest

from test_harness.run import scenario, simulation
from vehicle4wd import Simulator, Vehicle4WDModel, kernel

REFERENCE = Path(__file__).resolve().parent / "reference"


def read(name):
    with open(REFERENCE / name) as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


@pytest.mark.parametrize("name", ["calibration1", "calibration2"])
def test_calibrations_are_bit_identical_to_main_before_the_extension(fmu, name):
    columns, rows = read(f"{name}_10ms.csv")
    result = simulation.simulate(scenario.load(name), fmu, output_interval=0.01)
    assert len(result) == len(rows)
    for expected, got in zip(rows, result):
        assert [repr(float(got[c])) for c in columns] == expected, got["time"]


@pytest.mark.parametrize("backend", ["python", "compiled"])
def test_input_changes_are_bit_identical_to_main_before_the_extension(backend):
    if backend == "compiled" and not kernel.available():
        pytest.skip("no compiled kernel on this platform")
    columns, rows = read(f"input_changes_{backend}.csv")
    model = Vehicle4WDModel()
    sim = Simulator(model) if backend == "python" else kernel.CompiledSimulator(model)
    changes = {200: (15.0, 0.0, 0.1), 400: (-10.0, 5.0, 0.0)}      # step index -> inputs
    for i, expected in enumerate(rows):
        if i in changes:
            sim.set_inputs(*changes[i])
        sim.advance_to((i + 1) * 0.01)
        outputs = sim.outputs
        got = [sim.time] + [float(outputs[c]) for c in columns[1:]]
        assert [repr(x) for x in got] == expected, sim.time


@pytest.mark.parametrize("backend", ["python", "compiled"])
def test_parking_cases_are_bit_identical_to_main_before_the_ecu_signals(backend):
    if backend == "compiled" and not kernel.available():
        pytest.skip("no compiled kernel on this platform")
    sys.path.insert(0, str(REFERENCE))
    import parking_traces
    columns, rows = read(f"parking_{backend}.csv")
    make = parking_traces.simulators()[backend]
    got = [[name, *r] for name in parking_traces.CASES for r in parking_traces.rows(name, make)]
    assert columns == ["scenario", "time", *parking_traces.COLUMNS]
    assert len(got) == len(rows)
    for expected, ours in zip(rows, got):
        assert ours == expected, ours[:2]
