"""The §10.5 parking scenarios (test_harness/run/scenarios/park_*.toml) stepped in process, 10 ms
communication steps, one backend at a time; every output of the extension's table at every 10th
point, written with repr. `python tests/reference/parking_traces.py DIR` wrote
parking_{backend}.csv with main at commit bae88f0 (before the ECU signals of docs/model.md);
tests/test_reference.py replays them against the current code, which must give the same bits.

Only APIs that both versions have are used (Vehicle4WDModel, Simulator, kernel.CompiledSimulator,
set_inputs with the five inputs of the parking extension, advance_to, outputs), and the scenario
files are read here, not through the harness."""
import math
import sys
import tomllib
from pathlib import Path

SCENARIOS = Path(__file__).resolve().parents[2] / "test_harness" / "run" / "scenarios"
CASES = ("park_hold_15deg", "park_downhill_stop", "park_gear_change", "park_hill_start_12deg",
         "park_neutral_rollback", "park_reverse_flat")
INPUTS = ("slope", "wind_speed", "throttle", "brake", "gear")
DEFAULT_INPUTS = {"slope": 15.0, "wind_speed": 0.0, "throttle": 0.4, "brake": 0.0, "gear": 1}
# the outputs of the parking extension (the table before the ECU signals)
COLUMNS = ("vehicle_speed", "vehicle_speed_kmh", "engine_speed", "acceleration", "NF", "NR", "position",
           "wheel_speed", "turbine_speed", "engine_torque", "impeller_torque", "turbine_torque", "speed_ratio",
           "slip_front", "slip_rear", "tire_force_front", "tire_force_rear", "drag_force", "engine_stalled",
           "wheel_lift_off", "brake_torque", "brake_locked", "throttle_effective")
STEP, EVERY = 0.01, 10


def profile_value(times, values, t, held):
    """A profile's value from t on: the last point at or before t, linear towards the next one
    (held: that point's value)."""
    i = max(j for j, x in enumerate(times) if x <= t + 1e-12) if times[0] <= t + 1e-12 else 0
    if held or i == len(times) - 1 or times[0] > t:
        return values[i]
    return values[i] + (values[i + 1] - values[i]) * (t - times[i]) / (times[i + 1] - times[i])


def rows(name, make_simulator):
    """[time, outputs...] rows of one scenario (repr strings)."""
    from vehicle4wd import Vehicle4WDModel
    data = tomllib.loads((SCENARIOS / f"{name}.toml").read_text())
    profiles = data.get("inputs", {})

    def inputs_at(t):
        return tuple((int if n == "gear" else float)(profile_value(profiles[n]["time"], profiles[n]["value"], t,
                                                                   n == "gear"))
                     if n in profiles else DEFAULT_INPUTS[n] for n in INPUTS)
    model = Vehicle4WDModel(**data.get("start_values", {}))
    model.set_inputs(*inputs_at(0.0))
    sim = make_simulator(model)
    out = []
    for k in range(int(round(data["stop_time"] / STEP))):
        sim.set_inputs(*inputs_at(k * STEP))
        sim.advance_to((k + 1) * STEP)
        if (k + 1) % EVERY == 0:
            o = sim.outputs
            out.append([repr(sim.time)] + [repr(float(o[c])) for c in COLUMNS])
    return out


def simulators():
    from vehicle4wd import Simulator, kernel
    return {"python": Simulator, "compiled": kernel.CompiledSimulator}


def write(folder):
    import csv
    for backend, make in simulators().items():
        with open(Path(folder) / f"parking_{backend}.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["scenario", "time", *COLUMNS])
            for name in CASES:
                for r in rows(name, make):
                    w.writerow([name, *r])


if __name__ == "__main__":
    write(sys.argv[1])
