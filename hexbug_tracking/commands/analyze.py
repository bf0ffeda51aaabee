"""``hexbug analyze``: observables of a tracks table (polarizations, mode spectra, power spectrum,
regime) as CSV/JSON files and figures."""

from __future__ import annotations

import json
from pathlib import Path

from ..errors import ParameterError
from ..observables import MAX_GAP_FRAMES, MIN_SEEN_FRACTION, Analysis, analyze_tracks
from ..tracks import atomic_write, read_tracks

__all__ = ["register", "main", "write_analysis", "OUTPUT_FILES"]

#: Files written by :func:`write_analysis`, in order.
OUTPUT_FILES = ("observables.csv", "modes.csv", "psd.csv", "summary.json", "polarizations.png",
                "mode_projections.png", "psd.png", "analysis.png")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "analyze", help="observables of a tracks table: M_par, M_perp, mode projections, spectrum, regime",
        description="Compute the observables of a tracks table (video or simulation): the lattice frame, "
                    "M_par(t) and M_perp(t), the mean squared projections of the polarity field and of the "
                    "displacements on the normal modes, the Welch power spectrum of M_perp with its peak, "
                    "and the regime (disordered / frozen-polarized / oscillating). Writes observables.csv, "
                    "modes.csv, psd.csv, summary.json and PNG figures to OUTDIR.")
    p.add_argument("tracks", type=Path, metavar="TRACKS", help="tracks table (.parquet or .csv)")
    p.add_argument("--width", type=int, default=None, help="number of rows W (default: from the file's metadata)")
    p.add_argument("--length", type=int, default=None,
                   help="number of free columns L (default: from the file's metadata)")
    p.add_argument("--prestretch", type=float, default=None,
                   help="alpha of the ladder whose normal modes are used (default: the file's "
                        "parameters.prestretch, else 1.28)")
    p.add_argument("--nperseg", type=int, default=None,
                   help="Welch segment length in frames (default: a quarter of the series, i.e. seven half-overlapping segments)")
    p.add_argument("--max-gap", type=int, default=MAX_GAP_FRAMES,
                   help=f"longest run of dropped frames interpolated before the spectrum (default {MAX_GAP_FRAMES})")
    p.add_argument("--min-seen", type=float, default=MIN_SEEN_FRACTION,
                   help="drop frames where fewer than this fraction of the nodes are seen "
                        f"(default {MIN_SEEN_FRACTION})")
    p.add_argument("-o", "--output", type=Path, default=None,
                   help="output folder (default: <TRACKS name>_analysis next to the tracks file)")
    p.set_defaults(func=main)


def _json_default(obj):
    import numpy as np

    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"not JSON serializable: {type(obj).__name__}")


def write_analysis(analysis: Analysis, outdir: str | Path, *, figures: bool = True) -> list[Path]:
    """Write the files of :data:`OUTPUT_FILES` for an analysis, each atomically.

    Parameters
    ----------
    analysis : Analysis
    outdir : path
        Created if needed.
    figures : bool
        Also write the PNG figures.

    Returns
    -------
    list of Path
        The files written.
    """
    from .. import plots

    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    written = []

    def put(name, write):
        atomic_write(outdir / name, write)
        written.append(outdir / name)

    obs = analysis.observables
    put("observables.csv", lambda tmp: obs.to_csv(tmp, index=False, float_format="%.10g"))
    put("modes.csv", lambda tmp: analysis.mode_table.to_csv(tmp, index=False, float_format="%.10g"))
    put("psd.csv", lambda tmp: analysis.psd.to_csv(tmp, index=False, float_format="%.10g"))
    text = json.dumps(analysis.summary, indent=1, default=_json_default, allow_nan=False)
    put("summary.json", lambda tmp: Path(tmp).write_text(text + "\n"))
    if figures:
        s = analysis.summary
        unit = s["frequency_unit"].replace("cycles per s", "Hz")
        ax = plots.plot_polarizations(analysis.time, analysis.M_par, analysis.M_perp, n_nodes=s["n_nodes"],
                                      time_unit=s["time_unit"])
        ax.set_title(f"regime: {s['regime']}", fontsize="medium", loc="right")
        figs = {"polarizations.png": ax.figure}
        ax = plots.plot_mode_projections(analysis.mode_table["polarity_ms"].to_numpy(),
                                         analysis.mode_table["kind"].to_numpy(), n_nodes=s["n_nodes"])
        figs["mode_projections.png"] = ax.figure
        figs["psd.png"] = plots.plot_psd(analysis.psd["frequency"], analysis.psd["psd"], peak=analysis.peak,
                                         frequency_unit=unit).figure
        figs["analysis.png"] = plots.plot_analysis(analysis)
        for name, fig in figs.items():
            put(name, lambda tmp, fig=fig: fig.savefig(tmp, dpi=120, format="png"))
    return written


def main(args) -> None:
    table = read_tracks(args.tracks, width=args.width, length=args.length)
    prestretch = args.prestretch
    if prestretch is None:
        prestretch = float((table.attrs.get("parameters") or {}).get("prestretch", 1.28))
    if not 0 <= args.min_seen <= 1:
        raise ParameterError(f"--min-seen must lie in [0, 1], got {args.min_seen}")
    analysis = analyze_tracks(table, prestretch=prestretch, nperseg=args.nperseg, max_gap=args.max_gap,
                              min_seen_fraction=args.min_seen)
    outdir = args.output if args.output is not None else args.tracks.with_name(args.tracks.stem + "_analysis")
    write_analysis(analysis, outdir)
    print_summary(analysis, outdir)


def print_summary(analysis: Analysis, outdir: Path) -> None:
    """Print the key numbers of an analysis and where its files are."""
    s = analysis.summary
    unit = s["frequency_unit"]
    peak = ("no peak" if s["peak_frequency"] is None else
            f"{s['peak_frequency']:.4g} {unit} (omega = {s['peak_angular_frequency']:.4g} "
            f"{s['angular_frequency_unit']})")
    print(f"{s['width']} x {s['length']} ladder, {s['segment_n_frames']} frames analysed "
          f"({s['n_frames_dropped']} dropped, {s['n_frames_interpolated']} interpolated)")
    print(f"rms M_perp = {s['rms_M_perp']:.4f}, rms M_par = {s['rms_M_par']:.4f}, "
          f"random level 1/sqrt(2N) = {s['random_level']:.4f}")
    print(f"peak of the M_perp spectrum: {peak}")
    print(f"regime: {s['regime']} ({s['regime_reason']})")
    print(f"outputs in {outdir}/")
