"""``hexbug compare``: experiment against the fitted model, side by side (figures + FIT.json;
:func:`modelfit.fit.compare.compare_figures`)."""

from __future__ import annotations

from pathlib import Path

from .fit import add_fit_arguments, run_fit

NAME = "compare"
HELP = "figures of a recording against the fitted model (spectra, modes, histogram, Pi curve)"
DESCRIPTION = ("Fit the model to a tracks table (as 'hexbug fit') and write, into OUTDIR, FIT.json and the figures of "
               "experiment against model: the M_perp spectrum of the data over the model's spread over replicas, the "
               "polarity mode spectra, the M_perp histograms, and the data point on the model's "
               "sqrt(<M_perp^2>)-vs-Pi curve with Pi_c = 2(omega_1^2 + D).")


def add_arguments(p) -> None:
    add_fit_arguments(p, output_help="output folder", budget_help="simulated replicas (default 16, at least 3)")
    p.add_argument("--curve-points", type=int, default=7, help="Pi values of the model curve (default 7)")


def main(args) -> None:
    from ..fit.compare import compare_figures
    from ..fit.pipeline import format_fit, write_fit_json

    result = run_fit(args)
    args.output.mkdir(parents=True, exist_ok=True)
    write_fit_json(result, args.output / "FIT.json")
    print(format_fit(result))
    paths = compare_figures(result, args.output, curve_points=args.curve_points, seed=args.seed + 1)
    if "skipped" in paths:
        print(f"figures skipped: {paths['skipped']}")
    else:
        print(f"wrote {args.output / 'FIT.json'} and " + ", ".join(Path(p).name for p in paths.values()))
