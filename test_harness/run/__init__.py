"""Open-loop runs of the plant FMU: scenario files (scenario.py, scenarios/*.toml), the fmpy run
(simulation.py), results as CSV, plot and compare (results.py) and their figures (figures.py,
ecu_figures.py for the ECU-signal scenarios)."""
