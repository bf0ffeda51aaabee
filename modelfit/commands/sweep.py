"""``hexbug sweep``: run a sweep file on Dask (:func:`modelfit.sweeps.sweep.run_sweep`)."""

from __future__ import annotations

from pathlib import Path

from .cluster import add_cluster_options, cluster_kwargs

NAME = "sweep"
HELP = "run a parameter sweep (TOML) on Dask: one task per grid point and replica"
DESCRIPTION = ("Run every (grid point, replica) of SWEEP.toml as a Dask task that simulates and reduces to "
               "observables. Results: OUTDIR/results.parquet (one row per task: parameters, seed, observables, "
               "status, cost) and one Parquet per curve family (spectrum.parquet, ...). Finished tasks are written "
               "to OUTDIR/tasks/ as they finish; a rerun skips them, a failed task is retried and then reported with "
               "its error. The same sweep seed gives the same table serially, on a local cluster or on an existing "
               "cluster.")


def add_arguments(p) -> None:
    p.add_argument("sweep", type=Path, metavar="SWEEP.toml", help="the sweep file")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="OUTDIR", help="output folder")
    add_cluster_options(p)


def main(args) -> int:
    from ..sweeps.sweep import run_sweep

    result = run_sweep(args.sweep, args.output, **cluster_kwargs(args))
    print(f"{result.n_tasks} tasks: {result.n_skipped} already finished, {result.n_run} run now, "
          f"{result.n_failed} failed")
    if result.n_failed:
        failed = result.table[result.table["status"] != "ok"]
        for _, row in failed.head(5).iterrows():
            print(f"  failed {row['task_id']} after {row['attempts']} attempts: {row['error']}")
        if len(failed) > 5:
            print(f"  ... and {len(failed) - 5} more (column 'error' of results.parquet)")
    print(f"wrote {result.outdir / 'results.parquet'}" +
          "".join(f", {result.outdir / (name + '.parquet')}" for name in result.curves))
    return 1 if result.n_failed else 0
