"""fmpy master of the Vehicle4WD FMU: scenarios, runs, figures."""
