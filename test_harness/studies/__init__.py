"""Many runs: sweeps of parameters and inputs (sweep.py, sweeps/*.toml; their maps, maps.py) and
fault-injection campaigns (campaign.py, campaigns/*.toml), both on the Dask runner (runner.py)."""
