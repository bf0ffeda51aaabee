"""Sweep engine throughput: tasks per second serially and on 1, 2 and 3 local Dask workers.

Run:  python benchmarks/bench_sweep.py [--quick] [--outdir DIR]
(writes DIR/sweep_speed.csv, drawn by the ``hexbug bench`` report; default DIR = benchmarks/results)

The sweep is ``sweeps/smoke.toml`` (W = 2, L = 12 ladder, three activities, D = 6e-3) with more
replicas and a longer run in the full benchmark, so that a task costs about a second rather than a
few milliseconds. Measured side by side in one run, each on a fresh output folder:

- ``serial``: :func:`modelfit.sweeps.sweep.run_sweep` with ``serial=True`` in this process (the baseline);
- ``local-1``, ``local-2``, ``local-3``: a :class:`~dask.distributed.LocalCluster` of 1, 2 and 3
  single-threaded worker processes from :func:`modelfit.sweeps.batch.open_client`, passed to
  ``run_sweep(client=...)`` with the default batching (about four batches of tasks per worker); on
  2 cores, 3 workers show where the curve flattens;
- ``local-2 unbatched``: 2 workers, one task per submission (``batch_size=1``): what batching buys.

One core per process everywhere: Dask's workers run single-threaded BLAS, and so does this process
(set here before numpy is imported); a serial run with a 2-thread BLAS would use a second core for
the mode projections of each task and would not be a one-core baseline. Each mode first runs a
small warm-up sweep (other seed, so other task ids) on the same client, so numba compilation and
imports in fresh workers are counted in ``warmup_s`` and not in the timed run; the start-up of the
cluster is ``cluster_start_s``. ``tasks_per_s`` = tasks / wall time of the timed ``run_sweep``
(merging and writing the Parquet files included); ``ratio_to_serial`` divides it by the serial rate
of the same run, ``efficiency`` by the number of workers as well. ``task_cpu_s`` is the mean CPU time
of one task on its worker. The 1-minute load average is recorded with each row: on a shared machine
the rates scale with it.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

HERE = Path(__file__).resolve().parent
SWEEP_FILE = HERE.parent / "sweeps" / "smoke.toml"

__all__ = ["main", "throughput"]


def _sweeps(quick: bool):
    from modelfit.sweeps.sweep import load_sweep

    base = load_sweep(SWEEP_FILE)
    replicas, duration = (2, 1000.0) if quick else (8, 10_000.0)
    timed = dataclasses.replace(base, replicas=replicas, run={**base.run, "duration": duration})
    warm = dataclasses.replace(base, seed=base.seed + 1, replicas=1, run={**base.run, "duration": 200.0})
    return timed, warm


def _timed_run(sweep, outdir, client=None, serial=False, batch_size=None):
    from modelfit.sweeps.sweep import run_sweep

    t0 = time.perf_counter()
    result = run_sweep(sweep, outdir, client=client, serial=serial, progress=False, batch_size=batch_size)
    wall = time.perf_counter() - t0
    if result.n_failed:
        bad = result.table[result.table["status"] != "ok"]
        raise RuntimeError(f"{result.n_failed} sweep tasks failed: {bad['error'].iloc[0]}")
    return wall, result


def throughput(quick: bool = False) -> pd.DataFrame:
    """Tasks per second of the sweep engine serially and on 1, 2 and 3 local workers.

    Returns
    -------
    DataFrame
        One row per mode: mode, workers, batch_size, n_tasks, wall_s, tasks_per_s, ratio_to_serial,
        efficiency, cluster_start_s, warmup_s, task_cpu_s, task_wall_s, node_steps_per_task,
        load_avg_1min.
    """
    from modelfit.sweeps.batch import open_client

    timed, warm = _sweeps(quick)
    n_steps = int(round(timed.run["duration"] / timed.run["dt"]))
    node_steps = n_steps * timed.structure["width"] * timed.structure["length"]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        modes = [("serial", 0, None), ("local-1", 1, None), ("local-2", 2, None)]
        if not quick:  # where the curve flattens on 2 cores, and what batching buys
            modes += [("local-3", 3, None), ("local-2 unbatched", 2, 1)]
        for mode, workers, batch in modes:
            client, start = None, 0.0
            if workers:
                t0 = time.perf_counter()
                client = open_client(workers=workers)
                client.wait_for_workers(workers)
                start = time.perf_counter() - t0
            try:
                t0 = time.perf_counter()
                _timed_run(warm, Path(tmp) / f"warm-{mode}", client=client, serial=not workers)
                warmup = time.perf_counter() - t0
                wall, result = _timed_run(timed, Path(tmp) / mode, client=client, serial=not workers, batch_size=batch)
            finally:
                if client is not None:
                    cluster = client.cluster
                    client.close()
                    cluster.close()
            table = result.table
            rows.append({"mode": mode, "workers": workers or 1,
                         "batch_size": 0 if not workers else batch or max(1, result.n_tasks // (4 * workers)),
                         "n_tasks": result.n_tasks, "wall_s": wall,
                         "tasks_per_s": result.n_tasks / wall, "cluster_start_s": start, "warmup_s": warmup,
                         "task_cpu_s": float(np.mean(table["cpu_s"])), "task_wall_s": float(np.mean(table["wall_s"])),
                         "node_steps_per_task": node_steps, "load_avg_1min": os.getloadavg()[0]})
            print(f"{mode:>8}: {result.n_tasks} tasks in {wall:6.2f} s = {result.n_tasks / wall:6.2f} tasks/s "
                  f"(cluster start {start:.1f} s, warm-up {warmup:.1f} s, task CPU {rows[-1]['task_cpu_s']:.2f} s)",
                  flush=True)
    out = pd.DataFrame(rows)
    out["ratio_to_serial"] = out["tasks_per_s"] / out.loc[out["mode"] == "serial", "tasks_per_s"].iloc[0]
    out["efficiency"] = out["ratio_to_serial"] / out["workers"]
    return out


def main(quick: bool = False, outdir=None) -> pd.DataFrame:
    """Measure the throughput; write ``sweep_speed.csv`` in ``outdir``."""
    from hexbug_tracking.io.files import atomic_write

    outdir = Path(outdir) if outdir is not None else HERE / "results"
    outdir.mkdir(parents=True, exist_ok=True)
    table = throughput(quick)
    atomic_write(outdir / "sweep_speed.csv", lambda tmp: table.to_csv(tmp, index=False, float_format="%.5g"))
    return table


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="6 short tasks instead of 24 longer ones")
    parser.add_argument("--outdir", default=None, help="output folder (default benchmarks/results)")
    a = parser.parse_args()
    main(quick=a.quick, outdir=a.outdir)
