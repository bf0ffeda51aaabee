"""The main job on the bundled sample recording (``hexbug demo``).

The whole chain on ``sample_data/sample_scene/video.mp4`` (made by ``hexbug scene`` from
``sample_data/sample_scene.toml``, so its truth is known exactly): track the video, analyse the
tracks, fit Pi and D through the simulator, and draw the experiment-vs-model comparison. Every
output goes into one folder.
"""

from __future__ import annotations

import time
from pathlib import Path

from hexbug_tracking.analysis import analyze_tracks, write_analysis
from hexbug_tracking.errors import VideoError
from hexbug_tracking.io.bundled import sample_data_dir
from hexbug_tracking.io.tracks import read_tracks, tracks_metadata, write_tracks
from hexbug_tracking.track import track_video

from .fit.compare import compare_figures
from .fit.pipeline import fit_tracks, write_fit_json

__all__ = ["run_demo", "sample_scene_dir", "sample_truth", "SAMPLE_SCENE", "DEMO_BUDGET"]

#: Folder of the bundled recording inside ``sample_data/``.
SAMPLE_SCENE = "sample_scene"
#: Simulated replicas of the fit's step 2 in the demo.
DEMO_BUDGET = 8


def sample_scene_dir() -> Path:
    """The bundled recording's folder (``video.mp4``, ``truth.parquet``, ...).

    Raises
    ------
    VideoError
        When the recording is absent.

    Examples
    --------
    >>> (sample_scene_dir() / "truth.parquet").is_file()
    True
    """
    folder = sample_data_dir() / SAMPLE_SCENE
    if not (folder / "video.mp4").is_file():
        raise VideoError(f"bundled sample recording not found at {folder / 'video.mp4'}; regenerate it with "
                         "'hexbug scene sample_data/sample_scene.toml -o sample_data/sample_scene'")
    return folder


def sample_truth() -> dict:
    """Pi, D and the ladder of the bundled recording, from its ground truth's metadata.

    Examples
    --------
    >>> truth = sample_truth()
    >>> truth["D"], truth["width"], truth["length"]
    (0.01, 2, 12)
    """
    meta = tracks_metadata(read_tracks(sample_scene_dir() / "truth.parquet"))
    dynamics = meta.parameters["dynamics"]
    return {"Pi": float(dynamics["Pi"]), "D": float(dynamics["D"]), "width": meta.structure.width,
            "length": meta.structure.length}


def run_demo(output: str | Path = "demo_output", *, budget: int = DEMO_BUDGET, progress: bool = True) -> dict:
    """Track, analyse, fit and compare the bundled recording; write everything into ``output``.

    Returns
    -------
    dict
        ``tracks`` (DataFrame), ``analysis`` (Analysis), ``fit`` (FitResult), ``truth`` (dict),
        ``files`` (list of Path), ``seconds`` (dict: time of each step), ``compare_skipped``.

    Examples
    --------
    >>> out = run_demo("demo_output", budget=0, progress=False)
    >>> out["fit"].indirect.n_simulations, round(out["fit"].Pi.value / out["truth"]["Pi"], 1), out["compare_skipped"][:12]
    (0, 1.0, 'no replicas ')
    """
    output = Path(output)
    video = sample_scene_dir() / "video.mp4"
    truth = sample_truth()
    seconds = {}
    t0 = time.perf_counter()
    tracks = track_video(video, width=truth["width"], length=truth["length"], progress=progress)
    files = [write_tracks(tracks, output / "tracks.parquet")]
    seconds["track"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    analysis = analyze_tracks(tracks)
    files += write_analysis(analysis, output / "analysis")
    seconds["analyze"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    result = fit_tracks(tracks, budget=budget, seed=0)
    write_fit_json(result, output / "FIT.json")
    files.append(output / "FIT.json")
    seconds["fit"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    figures = compare_figures(result, output / "compare", curve_points=5, seed=1)
    files += [Path(p) for k, p in figures.items() if k != "skipped"]
    seconds["compare"] = time.perf_counter() - t0
    return {"tracks": tracks, "analysis": analysis, "fit": result, "truth": truth, "files": files,
            "seconds": seconds, "compare_skipped": figures.get("skipped"), "video": video}
