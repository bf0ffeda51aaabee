"""``hexbug report``: run the bundled paper sweeps and write the paper report
(:func:`modelfit.sweeps.report.write_report`)."""

from __future__ import annotations

from pathlib import Path

from .cluster import add_cluster_options, cluster_kwargs

NAME = "report"
HELP = "run the bundled paper sweeps and write reports/paper/REPORT.md with figures"
DESCRIPTION = ("Run the bundled sweeps (sweeps/*.toml; default size about 18 CPU-minutes, i.e. ~10 minutes on 2 "
               "free cores) and write OUTDIR/REPORT.md with figures and measured numbers beside the paper's (Figs. "
               "2-6), each with its parameters, replicas and cost. Sweep results are kept under OUTDIR/runs/, so a "
               "rerun only draws the figures and an interrupted report resumes.")


def add_arguments(p) -> None:
    p.add_argument("-o", "--output", type=Path, default=Path("reports/paper"), metavar="OUTDIR",
                   help="report folder (default reports/paper)")
    p.add_argument("--full", action="store_true",
                   help="the paper's statistics: 5x longer runs, 4x the replicas (~6 CPU-hours; use a cluster)")
    p.add_argument("--scale", type=float, default=None,
                   help="multiply every run duration by this factor, on top of --full (default 1)")
    p.add_argument("--only", nargs="+", default=None, metavar="FIG", help="only these figures (fig2 fig3 fig4_5 fig6)")
    add_cluster_options(p)


def main(args) -> int:
    from ..sweeps.report import write_report

    path = write_report(args.output, full=args.full, scale=args.scale, only=args.only, **cluster_kwargs(args))
    print(f"wrote {path}")
    return 0
