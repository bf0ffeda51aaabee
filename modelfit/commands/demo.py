"""``hexbug demo``: the main job on the bundled sample recording.

The whole chain on ``sample_data/sample_scene/video.mp4`` (made by ``hexbug scene`` from
``sample_data/sample_scene.toml``, so its truth is known exactly): track the video, analyse the
tracks, fit Pi and D through the simulator, and draw the experiment-vs-model comparison. Every
output goes into one folder; the fitted values are printed beside the sample's truth.
"""

from __future__ import annotations

import time
from pathlib import Path

from hexbug_tracking.commands.analyze import print_summary, write_analysis
from hexbug_tracking.errors import VideoError
from hexbug_tracking.observables import analyze_tracks
from hexbug_tracking.track import track_video
from hexbug_tracking.tracks import read_tracks, write_tracks

__all__ = ["register", "main", "run_demo", "sample_scene_dir", "SAMPLE_SCENE", "DEMO_BUDGET"]

#: Folder of the bundled recording inside ``sample_data/``.
SAMPLE_SCENE = "sample_scene"
#: Simulated replicas of the fit's step 2 in the demo (a few minutes on 2 cores in all).
DEMO_BUDGET = 8


def sample_scene_dir() -> Path:
    """The bundled recording's folder (the suite is installed editable from its repository).

    Raises
    ------
    VideoError
        When the recording is absent.
    """
    folder = Path(__file__).resolve().parents[2] / "sample_data" / SAMPLE_SCENE
    if not (folder / "video.mp4").is_file():
        raise VideoError(f"bundled sample recording not found at {folder / 'video.mp4'}; install the suite from its "
                         "repository with 'pip install -e .' (or regenerate it: hexbug scene "
                         "sample_data/sample_scene.toml -o sample_data/sample_scene)")
    return folder


def sample_truth() -> dict:
    """Pi, D and the ladder of the bundled recording, from its ground truth's metadata."""
    attrs = read_tracks(sample_scene_dir() / "truth.parquet").attrs
    dynamics = attrs["parameters"]["dynamics"]
    return {"Pi": float(dynamics["Pi"]), "D": float(dynamics["D"]), "width": int(attrs["width"]),
            "length": int(attrs["length"])}


def run_demo(output: str | Path = "demo_output", *, budget: int = DEMO_BUDGET, progress: bool = True) -> dict:
    """Track, analyse, fit and compare the bundled recording; write everything into ``output``.

    Returns
    -------
    dict
        ``tracks`` (DataFrame), ``analysis`` (Analysis), ``fit`` (FitResult), ``truth`` (dict),
        ``files`` (list of Path), ``seconds`` (dict: time of each step).
    """
    from ..compare import compare_figures
    from ..fit import fit_tracks, write_fit_json

    output = Path(output)
    scene_dir = sample_scene_dir()
    truth = sample_truth()
    width, length = truth["width"], truth["length"]
    seconds = {}
    t0 = time.perf_counter()
    tracks = track_video(scene_dir / "video.mp4", width=width, length=length, progress=progress)
    files = [write_tracks(tracks, output / "tracks.parquet")]
    seconds["track"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    analysis = analyze_tracks(tracks, width=width, length=length)
    files += write_analysis(analysis, output / "analysis")
    seconds["analyze"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    result = fit_tracks(tracks, width=width, length=length, budget=budget, seed=0)
    write_fit_json(result, output / "FIT.json")
    files.append(output / "FIT.json")
    seconds["fit"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    figures = compare_figures(result, output / "compare", curve_points=5, seed=1)
    files += [Path(p) for k, p in figures.items() if k != "skipped"]
    seconds["compare"] = time.perf_counter() - t0
    return {"tracks": tracks, "analysis": analysis, "fit": result, "truth": truth, "files": files,
            "seconds": seconds, "compare_skipped": figures.get("skipped")}


def register(subparsers) -> None:
    p = subparsers.add_parser("demo", help="run the main job on the bundled sample recording",
                              description="Track the bundled sample video (a synthetic 2 x 12 ladder in the "
                                          "oscillating regime with exact ground truth), analyse the tracks, fit Pi "
                                          "and D through the simulator and draw the experiment-vs-model figures; "
                                          "print the fitted values beside the truth.")
    p.add_argument("-o", "--output", type=Path, default=Path("demo_output"),
                   help="output folder (default: demo_output/)")
    p.add_argument("--budget", type=int, default=DEMO_BUDGET,
                   help=f"simulated replicas of the fit (default {DEMO_BUDGET})")
    p.set_defaults(func=main)


def main(args) -> None:
    from ..fit import format_fit

    out = run_demo(args.output, budget=args.budget)
    tracks, truth, fit = out["tracks"], out["truth"], out["fit"]
    summary = tracks.attrs.get("summary", {})
    print(f"hexbug demo: tracked {sample_scene_dir() / 'video.mp4'} "
          f"({summary.get('frames', tracks['frame'].nunique())} frames) in {out['seconds']['track']:.1f} s")
    print_summary(out["analysis"], Path(args.output) / "analysis")
    print(format_fit(fit))
    ind = fit.indirect
    for name in ("Pi", "D"):
        est = getattr(ind, name)
        value = f"{est.value:.4g}" if est else "not identifiable"
        error = f" ({100 * (est.value / truth[name] - 1):+.1f} %)" if est else ""
        print(f"fitted {name} = {value}{error}, truth {truth[name]:.4g}")
    if out["compare_skipped"]:
        print(f"comparison figures skipped: {out['compare_skipped']}")
    cost = ", ".join(f"{k} {v:.1f} s" for k, v in out["seconds"].items())
    print(f"cost: {cost}")
    print(f"outputs in {Path(args.output)}/: " + ", ".join(str(Path(p).relative_to(args.output)) for p in out["files"]))
