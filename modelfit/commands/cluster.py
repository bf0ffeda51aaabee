"""The options every command that runs on Dask shares (``sweep``, ``report``, ``track-batch``)."""

from __future__ import annotations

WORKERS_HELP = ("worker processes of the local Dask cluster, one thread each (default: this machine's cores); "
                "0 runs serially in this process")
SCHEDULER_HELP = "address of an existing Dask scheduler, e.g. tcp://host:8786 (workers need this package installed)"


def add_cluster_options(p) -> None:
    """``--workers``, ``--scheduler``, ``--serial``, ``--no-progress`` (checked by the library, once)."""
    p.add_argument("--workers", type=int, default=None, metavar="N", help=WORKERS_HELP)
    p.add_argument("--scheduler", default=None, metavar="ADDRESS", help=SCHEDULER_HELP)
    p.add_argument("--serial", action="store_true", help="run in this process (same as --workers 0)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def cluster_kwargs(args) -> dict:
    """The keyword arguments of the library's runners from the parsed options."""
    return {"scheduler": args.scheduler, "workers": args.workers, "serial": args.serial,
            "progress": False if args.no_progress else None}
