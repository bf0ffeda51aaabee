"""``hexbug fit``: fit Pi and D to a tracks table, with 95 % intervals, into FIT.json
(:func:`modelfit.fit.pipeline.fit_tracks`)."""

from __future__ import annotations

from pathlib import Path

NAME = "fit"
HELP = "fit the model's Pi and D (with 95 %% intervals) to a tracks table"
DESCRIPTION = ("Fit the elasto-active coupling Pi and the angular noise D of eq:N_harmonic_approx to a tracks table "
               "(pixels and seconds from a video, or model units from a simulation; a plain CSV with only the tracks "
               "columns works, the sampling interval comes from 'time'). The structure fitted is the ideal network of "
               "the file's metadata (default), the structure measured from the same recording (--structure measured, "
               "as 'hexbug structure'), or a network file. Step 1: direct estimate from the equations of motion (v0, kappa, l_a, D_r with "
               "units). Step 2: --budget replicas simulated like the recording refine it, give bootstrap intervals "
               "and a goodness of fit. A parameter the data cannot determine is reported as not identifiable (null "
               "value, unbounded interval, the reason).")


def add_arguments(p) -> None:
    add_fit_arguments(p, output_help="FIT.json to write",
                      budget_help="simulated replicas for step 2 (default 16; 0 = direct estimate only)")
    p.add_argument("--figures", type=Path, default=None, help="folder for the experiment-vs-model figures")


def add_fit_arguments(p, *, output_help: str, budget_help: str) -> None:
    """The options that ``hexbug fit`` and ``hexbug compare`` share."""
    p.add_argument("tracks", type=Path, help="tracks table (.parquet or .csv)")
    p.add_argument("--width", type=int, default=None, help="number of rows W (default: from the file)")
    p.add_argument("--length", type=int, default=None, help="number of free columns L (default: from the file)")
    p.add_argument("--prestretch", type=float, default=None,
                   help="alpha of the ideal ladder (default: from the file's metadata; the ideal ladder only)")
    p.add_argument("--structure", default="ideal", metavar="ideal|measured|FILE",
                   help="the structure fitted: ideal = the metadata's network without bending terms (default), "
                        "measured = measured from this recording first (FIT.json reports its omega1_squared in units "
                        "of the longitudinal spring constant), or a network file (.toml/.json); the replicas are "
                        "simulated with it")
    p.add_argument("-o", "--output", type=Path, required=True, help=output_help)
    p.add_argument("--budget", type=int, default=16, help=budget_help)
    p.add_argument("--seed", type=int, default=0, help="seed of the replicas (default 0)")
    p.add_argument("--separate-stiffness", action="store_true",
                   help="fit separate longitudinal and transverse stiffness rates (a one-factor correction of the "
                        "ideal structure only; it over-corrects real springs: prefer --structure measured)")
    p.add_argument("--noise-correction", choices=("auto", "on", "off"), default="auto",
                   help="estimator of the angular noise: on = covariance-based (unbiased under motion blur and "
                        "localization noise), off = plain variance (naive), auto = covariance-based unless the "
                        "record is exact (default)")
    p.add_argument("--exposure", type=float, default=None, metavar="F",
                   help="camera exposure as a fraction of the frame interval, 0..1 (default: from the file's "
                        "metadata; unknown: assumed 0 and said so)")


def run_fit(args):
    """Read the tracks named on the command line and fit them; returns the FitResult."""
    from hexbug_tracking.io.tracks import read_tracks

    from ..fit.pipeline import fit_tracks

    if args.prestretch is not None and args.structure != "ideal":
        from hexbug_tracking.errors import ParameterError

        raise ParameterError(f"--prestretch sets the ideal ladder's prestretch; --structure {args.structure} fits "
                             "another structure: drop --prestretch")
    table = read_tracks(args.tracks, width=args.width, length=args.length, prestretch=args.prestretch)
    return fit_tracks(table, budget=args.budget, seed=args.seed, separate_stiffness=args.separate_stiffness,
                      noise_correction=args.noise_correction, exposure=args.exposure, structure=args.structure)


def main(args) -> None:
    from ..fit.compare import compare_figures
    from ..fit.pipeline import format_fit, write_fit_json

    result = run_fit(args)
    write_fit_json(result, args.output)
    print(format_fit(result))
    print(f"wrote {args.output}")
    if args.figures is not None:
        paths = compare_figures(result, args.figures, seed=args.seed + 1)
        if "skipped" in paths:
            print(f"figures skipped: {paths['skipped']}")
        else:
            print(f"wrote figures into {args.figures}: " + ", ".join(Path(p).name for p in paths.values()))
