"""The studies' runner: many points on a Dask cluster (a LocalCluster of processes or any
`distributed` scheduler), a progress line, the table of rows, and the closed-loop system each worker
keeps for its points (shared by closed-loop sweeps and fault campaigns)."""
import csv
import hashlib
import sys
import tempfile
import time
from pathlib import Path

_WORKER_SYSTEMS = {}   # (SSP digest, manoeuvre, stop time, step) -> (ssd, FmpyMaster), per worker process


def _worker_system(ssp_bytes, manoeuvre):
    from .. import sil

    key = (hashlib.sha256(ssp_bytes).hexdigest(), manoeuvre.name, manoeuvre.stop_time, manoeuvre.step_size)
    if key not in _WORKER_SYSTEMS:
        folder = Path(tempfile.mkdtemp(prefix="vehicle4wd_sil_sweep_"))
        (folder / "system.ssp").write_bytes(ssp_bytes)
        ssd = sil.prepare(folder / "system.ssp", folder / "system", manoeuvre)
        _WORKER_SYSTEMS[key] = (ssd, sil.FmpyMaster(ssd))
    return key, _WORKER_SYSTEMS[key]


# -- the whole sweep on Dask -------------------------------------------------------------------
def _progress(done, total, started, stream=sys.stderr):
    """A progress bar on a terminal; a line every 10 % otherwise (logs, CI)."""
    tty = stream.isatty()
    if not tty and done != total and done % max(1, total // 10):
        return
    width = 40
    filled = int(width * done / total) if total else width
    rate = done / max(time.perf_counter() - started, 1e-9)
    stream.write(f"{chr(13) if tty else ''}[{'#' * filled}{'.' * (width - filled)}] "
                 f"{done}/{total} points, {rate:.1f}/s" + ("\n" if done == total or not tty else ""))
    stream.flush()


def run_dask(sweep, data_file, task, failed, workers=2, scheduler=None, progress=True, on_row=None):
    """Rows of all points of `sweep` (its .points and .base), in point order, computed on a Dask
    cluster: task(index, point, base, data) per point, `data` the bytes of `data_file` (the FMU or
    the SSP, scattered to every worker once); a point whose worker died gets failed(row, error).
    `on_row(row)` is called with each row as it arrives (e.g. to keep what a long run has done)."""
    from dask.distributed import Client, LocalCluster, as_completed

    if not scheduler and not (isinstance(workers, int) and workers >= 1):
        raise ValueError(f"workers {workers!r}: a LocalCluster needs an integer >= 1 of worker processes")

    cluster = None
    if scheduler:
        client = Client(scheduler)
    else:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
    try:
        fmu_data = client.scatter(Path(data_file).read_bytes(), broadcast=True)
        futures = {client.submit(task, i, p, sweep.base, fmu_data, pure=False): i
                   for i, p in enumerate(sweep.points)}
        rows, started = {}, time.perf_counter()
        for future in as_completed(futures):
            i = futures[future]
            try:
                rows[i] = future.result()
            except Exception as e:           # the worker itself died: keep the point as failed
                rows[i] = failed({"index": i, **sweep.points[i]}, e)
            if on_row is not None:
                on_row(rows[i])
            if progress:
                _progress(len(rows), len(futures), started)
        return [rows[i] for i in range(len(sweep.points))]
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def write_table(rows, path):
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(dict.fromkeys(k for r in rows for k in r)), restval="")
        writer.writeheader()
        writer.writerows(rows)
    return path
