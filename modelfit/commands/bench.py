"""``hexbug bench``: run every accuracy-vs-time benchmark and write ``OUTDIR/REPORT.md``
(:func:`modelfit.bench.run.run_bench`)."""

from __future__ import annotations

from pathlib import Path

NAME = "bench"
HELP = "measure what accuracy costs in time across the suite; write OUTDIR/REPORT.md"
DESCRIPTION = ("Run every benchmark script of benchmarks/ against exact ground truth, each in its own process, and "
               "write OUTDIR/REPORT.md with tables and PNG plots: error vs time of each knob, its Pareto front and "
               "the default's place on it, stamped with the machine, versions, date and load average. A missing or "
               "failing benchmark is reported and the others go on. --quick takes a few minutes, the default run "
               "under an hour on 2 cores; --full adds the end-to-end coverage of the fit on tracked video (hours).")


def add_arguments(p) -> None:
    from ..bench.run import BENCHMARKS

    names = ", ".join(b.name for b in BENCHMARKS)
    p.add_argument("--quick", action="store_true", help="small settings of every benchmark (a few minutes; CI)")
    p.add_argument("--full", action="store_true",
                   help="also the end-to-end benchmarks that take hours of CPU (fit_video), at their full size")
    p.add_argument("-o", "--output", type=Path, default=Path("benchmarks"), metavar="OUTDIR",
                   help="report folder (default benchmarks): REPORT.md, report/ with figures and each "
                        "benchmark's CSV files")
    p.add_argument("--only", nargs="+", default=None, metavar="NAME", help=f"only these benchmarks ({names})")
    p.add_argument("--scripts", type=Path, default=None, metavar="DIR",
                   help="folder of the benchmark scripts (default: benchmarks/ of the source tree)")
    p.add_argument("--timeout", type=float, default=None, metavar="S",
                   help="seconds allowed to each benchmark (default 900 with --quick, 2400 otherwise)")
    p.add_argument("--report-only", action="store_true",
                   help="run nothing: redraw OUTDIR/REPORT.md from the results of the last run in OUTDIR")


def main(args) -> int:
    from ..bench.run import run_bench

    path = run_bench(args.output, quick=args.quick, only=args.only, scripts_dir=args.scripts, timeout=args.timeout,
                     report_only=args.report_only, full=args.full)
    print(f"wrote {path}")
    return 0
