"""``hexbug analyze``: observables of a tracks table (polarizations, mode spectra, power spectrum,
regime) as CSV/JSON files and figures (:func:`hexbug_tracking.analysis.write_analysis`)."""

from __future__ import annotations

from pathlib import Path

NAME = "analyze"
HELP = "observables of a tracks table: M_par, M_perp, mode projections, spectrum, regime"
DESCRIPTION = ("Compute the observables of a tracks table (video or simulation): the lattice frame, M_par(t) and "
               "M_perp(t), the mean squared projections of the polarity field and of the displacements on the "
               "normal modes, the Welch power spectrum of M_perp with its peak, and the regime (disordered / "
               "frozen-polarized / stochastic-reversals / oscillating, or undetermined when the record is too short "
               "to tell). Writes observables.csv, modes.csv, psd.csv, summary.json and PNG "
               "figures to OUTDIR.")


def add_arguments(p) -> None:
    from ..observables import MAX_GAP_FRAMES, MIN_SEEN_FRACTION

    p.add_argument("tracks", type=Path, metavar="TRACKS", help="tracks table (.parquet or .csv)")
    p.add_argument("--width", type=int, default=None, help="number of rows W (default: from the file's metadata)")
    p.add_argument("--length", type=int, default=None,
                   help="number of free columns L (default: from the file's metadata)")
    p.add_argument("--prestretch", type=float, default=None,
                   help="alpha of the ladder whose normal modes are used (default: from the file's metadata)")
    p.add_argument("--nperseg", type=int, default=None,
                   help="Welch segment length in frames (default: a quarter of the series, i.e. seven "
                        "half-overlapping segments, unless the reversals of M_perp need a longer one)")
    p.add_argument("--skip", type=float, default=0.0, metavar="T",
                   help="drop the first T units of time (seconds of video, model time for a simulation): a "
                        "start-up transient (default 0)")
    p.add_argument("--max-gap", type=int, default=MAX_GAP_FRAMES,
                   help=f"longest run of dropped frames interpolated before the spectrum (default {MAX_GAP_FRAMES})")
    p.add_argument("--min-seen", type=float, default=MIN_SEEN_FRACTION,
                   help="drop frames where fewer than this fraction of the nodes are seen "
                        f"(default {MIN_SEEN_FRACTION})")
    p.add_argument("-o", "--output", type=Path, default=None,
                   help="output folder (default: <TRACKS name>_analysis next to the tracks file)")


def main(args) -> None:
    from ..analysis import analyze_tracks, format_analysis, write_analysis
    from ..io.tracks import read_tracks

    table = read_tracks(args.tracks, width=args.width, length=args.length, prestretch=args.prestretch)
    analysis = analyze_tracks(table, nperseg=args.nperseg, max_gap=args.max_gap, min_seen_fraction=args.min_seen,
                              skip=args.skip)
    outdir = args.output if args.output is not None else args.tracks.with_name(args.tracks.stem + "_analysis")
    write_analysis(analysis, outdir)
    print(format_analysis(analysis))
    print(f"outputs in {outdir}/")
