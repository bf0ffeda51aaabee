"""``hexbug demo``: the main job on the bundled data.

For now it analyses the bundled sample tracks (``sample_data/sample_tracks.parquet``, made by
``sample_data/make_sample_tracks.py`` with a known truth) and writes the observables and figures
of ``hexbug analyze``; later issues extend it to video -> tracks -> fit -> comparison.
"""

from __future__ import annotations

from pathlib import Path

from hexbug_tracking.commands.analyze import print_summary, write_analysis
from hexbug_tracking.errors import TracksFileError
from hexbug_tracking.observables import Analysis, analyze_tracks
from hexbug_tracking.tracks import read_tracks

__all__ = ["register", "main", "run_demo", "sample_data_dir", "SAMPLE_TRACKS"]

#: File name of the bundled sample tracks inside ``sample_data/``.
SAMPLE_TRACKS = "sample_tracks.parquet"


def sample_data_dir() -> Path:
    """The repository's ``sample_data/`` folder (the suite is installed editable from the repository).

    Raises
    ------
    TracksFileError
        When the folder or the sample tracks are absent.
    """
    folder = Path(__file__).resolve().parents[2] / "sample_data"
    if not (folder / SAMPLE_TRACKS).is_file():
        raise TracksFileError(f"bundled sample data not found at {folder / SAMPLE_TRACKS}; install the suite from "
                              "its repository with 'pip install -e .' (or run sample_data/make_sample_tracks.py)")
    return folder


def run_demo(output: str | Path = "demo_output", *, figures: bool = True) -> tuple[Analysis, list[Path]]:
    """Analyse the bundled sample tracks and write the outputs of ``hexbug analyze`` to ``output``.

    Returns
    -------
    analysis : Analysis
    written : list of Path
    """
    table = read_tracks(sample_data_dir() / SAMPLE_TRACKS)
    prestretch = float((table.attrs.get("parameters") or {}).get("prestretch", 1.28))
    analysis = analyze_tracks(table, prestretch=prestretch)
    return analysis, write_analysis(analysis, output, figures=figures)


def register(subparsers) -> None:
    p = subparsers.add_parser("demo", help="run the main job on the bundled sample data",
                              description="Analyse the bundled sample tracks (a synthetic 2 x 12 ladder oscillating "
                                          "along its first transverse mode, with a known truth) and write the "
                                          "observables, mode spectra, power spectrum, regime and figures.")
    p.add_argument("-o", "--output", type=Path, default=Path("demo_output"),
                   help="output folder (default: demo_output/)")
    p.set_defaults(func=main)


def main(args) -> None:
    analysis, written = run_demo(args.output)
    s = analysis.summary
    truth = analysis_truth()
    print(f"hexbug demo: analysed {sample_data_dir() / SAMPLE_TRACKS}")
    print_summary(analysis, args.output)
    if truth:
        print(f"truth of the sample: oscillation at {truth.get('f_osc_hz')} Hz along mode "
              f"{truth.get('oscillating_mode')}, lattice rotated by {truth.get('rotation_deg')} deg "
              f"(measured: {s['lattice_rotation_deg']:.3f} deg, dominant polarity mode {s['dominant_polarity_mode']})")
    print("files: " + ", ".join(p.name for p in written))


def analysis_truth() -> dict:
    """The truth stored with the sample tracks (``attrs["parameters"]``)."""
    table = read_tracks(sample_data_dir() / SAMPLE_TRACKS)
    return dict(table.attrs.get("parameters") or {})
