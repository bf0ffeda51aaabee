"""``hexbug report``: run the bundled paper sweeps and write the paper report
(:func:`modelfit.sweeps.report.write_report`)."""

from __future__ import annotations

from pathlib import Path

from .cluster import add_cluster_options, cluster_kwargs

NAME = "report"
HELP = "run the bundled paper sweeps and write reports/paper/REPORT.md with figures"
DESCRIPTION = ("Run the bundled sweeps (sweeps/*.toml; the default size, about half a CPU-hour, is stated in the "
               "report) and write OUTDIR/REPORT.md: a summary table of every figure of the paper (paper, measured, "
               "sampling error, verdict), then the figures with their parameters, replicas and cost, the phase "
               "diagram, the noise-free fixed points and the hysteresis test. The report names its commit and "
               "scale; the committed report (reports/paper) is refused from a dirty tree unless --allow-dirty. "
               "Sweep results are kept under OUTDIR/runs/, so a rerun only draws the figures and an interrupted "
               "report resumes.")


def add_arguments(p) -> None:
    p.add_argument("-o", "--output", type=Path, default=None, metavar="OUTDIR",
                   help="report folder (default: reports/paper of the source tree, the committed report)")
    p.add_argument("--full", action="store_true",
                   help="the paper's statistics: 5x longer runs, 4x the replicas (~20x the default cost; use a cluster)")
    p.add_argument("--scale", type=float, default=None,
                   help="multiply every run duration by this factor, on top of --full (default 1)")
    p.add_argument("--only", nargs="+", default=None, metavar="FIG",
                   help="only these sections (fig1 fig2 fig3 fig4 fig5 fig6 phase fixed_points hysteresis)")
    p.add_argument("--allow-dirty", action="store_true",
                   help="write the committed report although files outside reports/ differ from the commit (the "
                        "report then says so in its first line)")
    add_cluster_options(p)


def main(args) -> int:
    from ..sweeps.report import write_report

    kwargs = {} if args.output is None else {"outdir": args.output}
    path = write_report(full=args.full, scale=args.scale, only=args.only, allow_dirty=args.allow_dirty,
                        **kwargs, **cluster_kwargs(args))
    print(f"wrote {path}")
    return 0
