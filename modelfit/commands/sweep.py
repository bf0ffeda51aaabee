"""``hexbug sweep`` (run a sweep file on Dask), ``hexbug report`` (reproduce the paper's figures) and
``hexbug track-batch`` (track many videos through the same engine)."""

from __future__ import annotations

from pathlib import Path

from hexbug_tracking.errors import ParameterError

_WORKERS_HELP = ("worker processes of the local Dask cluster, one thread each (default: this machine's cores); "
                 "0 runs serially in this process")
_SCHEDULER_HELP = "address of an existing Dask scheduler, e.g. tcp://host:8786 (workers need this package installed)"


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "sweep", help="run a parameter sweep (TOML) on Dask: one task per grid point and replica",
        description="Run every (grid point, replica) of SWEEP.toml as a Dask task that simulates and reduces to "
                    "observables. Results: OUTDIR/results.parquet (one row per task: parameters, seed, observables, "
                    "status, cost) and one Parquet per curve family (spectrum.parquet, ...). Finished tasks are "
                    "written to OUTDIR/tasks/ as they finish; a rerun skips them, a failed task is retried and "
                    "then reported with its error. The same sweep seed gives the same table serially, on a local "
                    "cluster or on an existing cluster.")
    p.add_argument("sweep", type=Path, metavar="SWEEP.toml", help="the sweep file")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="OUTDIR", help="output folder")
    _cluster_options(p)
    p.set_defaults(func=main)

    r = subparsers.add_parser(
        "report", help="run the bundled paper sweeps and write reports/paper/REPORT.md with figures",
        description="Run the bundled sweeps (sweeps/*.toml; default size about 18 CPU-minutes, i.e. ~10 minutes "
                    "on 2 free cores) and write OUTDIR/REPORT.md with figures and measured numbers beside the "
                    "paper's (Figs. 2-6), each with its parameters, replicas and cost. Sweep results are kept "
                    "under OUTDIR/runs/, so a rerun only draws the figures and an interrupted report resumes.")
    r.add_argument("-o", "--output", type=Path, default=Path("reports/paper"), metavar="OUTDIR",
                   help="report folder (default reports/paper)")
    r.add_argument("--full", action="store_true",
                   help="the paper's statistics: 5x longer runs, 4x the replicas (~6 CPU-hours; use a cluster)")
    r.add_argument("--scale", type=float, default=None,
                   help="multiply every run duration by this factor, on top of --full (default 1)")
    r.add_argument("--only", nargs="+", default=None, metavar="FIG", help="only these figures (fig2 fig3 fig4_5 fig6)")
    _cluster_options(r)
    r.set_defaults(func=report_main)
    _register_track_batch(subparsers)


def _register_track_batch(subparsers) -> None:
    t = subparsers.add_parser(
        "track-batch", help="track many videos through the sweep engine (one Dask task per video)",
        description="Track every VIDEO (file or image folder) of a W x L ladder as one Dask task: the worker "
                    "writes OUTDIR/tracks/<name>.parquet; OUTDIR/results.parquet has one row per video with its "
                    "status, error and tracking summary. A rerun skips the videos already tracked; a failing video "
                    "is retried, then reported, and the others go on. On a cluster the videos and OUTDIR must be "
                    "on a filesystem the workers see.")
    t.add_argument("videos", type=Path, nargs="+", metavar="VIDEO", help="video files or folders of images")
    t.add_argument("--width", type=int, required=True, help="number of rows W of the ladder")
    t.add_argument("--length", type=int, required=True, help="number of free columns L")
    t.add_argument("-o", "--output", type=Path, required=True, metavar="OUTDIR", help="output folder")
    t.add_argument("--ring-radius", type=float, default=None, metavar="PX", help="outer ring radius in pixels")
    t.add_argument("--contrast", choices=("auto", "dark", "light"), default="auto", help="ring contrast")
    t.add_argument("--fps", type=float, default=None, help="frame rate, overriding the files'")
    _cluster_options(t)
    t.set_defaults(func=track_batch_main)


def track_batch_main(args) -> int:
    from ..sweep import track_batch

    _check_cluster_args(args)
    options = {"ring_radius_px": args.ring_radius, "contrast": args.contrast, "fps": args.fps}
    result = track_batch(args.videos, args.output, width=args.width, length=args.length, scheduler=args.scheduler,
                         workers=args.workers, serial=args.serial, progress=False if args.no_progress else None,
                         **options)
    print(f"{result.n_tasks} videos: {result.n_skipped} already tracked, {result.n_run - result.n_failed} tracked now, "
          f"{result.n_failed} failed")
    for _, row in result.table[result.table["status"] != "ok"].iterrows():
        print(f"  failed {row['video']}: {row['error']}")
    print(f"wrote {result.outdir / 'results.parquet'} and {result.outdir / 'tracks'}/")
    return 1 if result.n_failed else 0


def _cluster_options(p) -> None:
    p.add_argument("--workers", type=int, default=None, metavar="N", help=_WORKERS_HELP)
    p.add_argument("--scheduler", default=None, metavar="ADDRESS", help=_SCHEDULER_HELP)
    p.add_argument("--serial", action="store_true", help="run in this process (same as --workers 0)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _check_cluster_args(args) -> None:
    if args.workers is not None and args.workers < 0:
        raise ParameterError(f"--workers must be >= 0 (0 = serial), got {args.workers}")
    if args.scheduler is not None and (args.serial or args.workers == 0):
        raise ParameterError("--scheduler runs on a cluster; drop --serial / --workers 0")


def main(args) -> int:
    from ..sweep import run_sweep

    _check_cluster_args(args)
    result = run_sweep(args.sweep, args.output, scheduler=args.scheduler, workers=args.workers, serial=args.serial,
                       progress=False if args.no_progress else None)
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


def report_main(args) -> int:
    from ..report import write_report

    _check_cluster_args(args)
    path = write_report(args.output, full=args.full, scale=args.scale, only=args.only, scheduler=args.scheduler,
                        workers=args.workers, serial=args.serial, progress=False if args.no_progress else None)
    print(f"wrote {path}")
    return 0
