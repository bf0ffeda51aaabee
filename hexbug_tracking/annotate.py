"""Draw the tracking over the video, so a person can check it by eye (like the paper's Fig. 1 b-d).

Each output frame shows the detected ring of every node (a circle at its tracked centre), its
polarity arrow (tail-to-head), and the trajectory of every node so far, coloured by time (viridis,
dark = start, yellow = end). Nodes not found in a frame are marked by a small red cross at their
last position.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from .errors import ParameterError
from .io.files import atomic_write
from .io.tracks import as_tracks, tracks_metadata
from .io.video import open_source
from .progress import progress as progress_bar

__all__ = ["annotate_video", "draw_annotations", "VIDEO_SUFFIXES"]

#: Output suffixes written as a video (anything else is a folder of PNG frames).
VIDEO_SUFFIXES = {".mp4": "mp4v", ".avi": "MJPG", ".mkv": "FFV1"}


def _colours(n):
    import matplotlib

    cmap = matplotlib.colormaps["viridis"]
    rgba = cmap(np.linspace(0, 1, max(n, 2)))[:n]
    return [(int(255 * b), int(255 * g), int(255 * r)) for r, g, b, _ in rgba]


def draw_annotations(frame, x, y, theta, *, radius, trail=None, trail_colours=None, scale=4):
    """Draw one frame's rings and arrows (and trajectory layer) on a copy of ``frame``.

    Parameters
    ----------
    frame : (H, W, 3) uint8 BGR array
    x, y, theta : (N,) float arrays
        Centres (pixels) and polarities (radians); NaN where a node was not found.
    radius : float
        Ring radius to draw (pixels).
    trail : (H, W, 3) uint8 array, optional
        Trajectory layer drawn under the rings (non-black pixels replace the frame's).
    scale : int
        Sub-pixel drawing precision (cv2 shift bits = log2(scale)).

    Returns
    -------
    (H, W, 3) uint8 array
    """
    out = frame.copy()
    if trail is not None:
        mask = trail.any(axis=2)
        out[mask] = trail[mask]
    shift = int(round(math.log2(scale)))
    f = 1 << shift
    for xi, yi, ti in zip(x, y, theta):
        if not (np.isfinite(xi) and np.isfinite(yi)):
            continue
        c = (int(round(xi * f)), int(round(yi * f)))
        cv2.circle(out, c, int(round(radius * f)), (0, 255, 255), 1, cv2.LINE_AA, shift)
        if np.isfinite(ti):
            tip = (int(round((xi + 0.8 * radius * math.cos(ti)) * f)), int(round((yi + 0.8 * radius * math.sin(ti)) * f)))
            cv2.arrowedLine(out, c, tip, (255, 0, 255), 2, cv2.LINE_AA, shift, tipLength=0.3)
    return out


def annotate_video(source, tracks: pd.DataFrame, out, *, progress: bool = True, fps: float | None = None) -> Path:
    """Write the annotated frames of ``source`` for the frames in ``tracks``.

    Parameters
    ----------
    source : path, array or FrameSource
        The video that was tracked.
    tracks : DataFrame
        Its tracks table (pixels).
    out : path
        ``.mp4`` / ``.avi`` / ``.mkv``: a video (written atomically); anything else: a folder of
        ``frame_NNNNN.png`` files.
    fps : float, optional
        Frame rate of the output video (default: the tracks' fps).

    Returns
    -------
    Path

    Examples
    --------
    >>> from hexbug_tracking import sample_data_dir, track_video
    >>> video = sample_data_dir() / "sample_scene" / "video.mp4"
    >>> tracks = track_video(video, width=2, length=12, last=4, progress=False)
    >>> annotate_video(video, tracks, "check", progress=False).name, len(list(Path("check").glob("*.png")))
    ('check', 5)
    """
    out = Path(out)
    tracks = as_tracks(tracks)
    src = open_source(source)
    frames = np.sort(tracks["frame"].unique())
    n = int(tracks["node"].max()) + 1
    table = tracks.set_index(["frame", "node"]).sort_index()
    xs = table["x"].unstack().reindex(columns=range(n)).to_numpy()
    ys = table["y"].unstack().reindex(columns=range(n)).to_numpy()
    ths = table["theta"].unstack().reindex(columns=range(n)).to_numpy()
    meta = tracks_metadata(tracks)
    radius = (meta.parameters.get("ring_model") or {}).get("r_out") or 20.0
    colours = _colours(len(frames))
    h, w = src.shape
    trail = np.zeros((h, w, 3), np.uint8)
    fps = fps or meta.fps
    suffix = out.suffix.lower()

    def frames_out():
        last = np.full((n, 2), np.nan)
        for k, (i, frame) in enumerate(progress_bar(src.frames(int(frames[0]), int(frames[-1])), total=len(frames),
                                                  desc="annotate", disable=None if progress else True)):
            if k >= len(frames) or i != frames[k]:
                break
            p = np.column_stack([xs[k], ys[k]])
            for j in range(n):
                if np.all(np.isfinite(p[j])) and np.all(np.isfinite(last[j])):
                    cv2.line(trail, (int(round(last[j, 0] * 4)), int(round(last[j, 1] * 4))),
                             (int(round(p[j, 0] * 4)), int(round(p[j, 1] * 4))), colours[k], 1, cv2.LINE_AA, 2)
            seen = np.isfinite(p).all(axis=1)
            last[seen] = p[seen]
            img = draw_annotations(frame, xs[k], ys[k], ths[k], radius=radius, trail=trail)
            for j in np.flatnonzero(~seen & np.isfinite(last).all(axis=1)):
                cv2.drawMarker(img, (int(last[j, 0]), int(last[j, 1])), (0, 0, 255), cv2.MARKER_TILTED_CROSS, 12, 2)
            yield k, img

    if suffix in VIDEO_SUFFIXES:
        def write(tmp):
            tmp_video = str(tmp) + suffix
            writer = cv2.VideoWriter(tmp_video, cv2.VideoWriter_fourcc(*VIDEO_SUFFIXES[suffix]), float(fps), (w, h))
            if not writer.isOpened():
                raise ParameterError(f"{out}: cannot write a {suffix} video with this OpenCV build; use a folder")
            try:
                for _, img in frames_out():
                    writer.write(img)
            finally:
                writer.release()
            Path(tmp_video).replace(tmp)

        atomic_write(out, write)
    else:
        out.mkdir(parents=True, exist_ok=True)
        for k, img in frames_out():
            atomic_write(out / f"frame_{int(frames[k]):05d}.png",
                         lambda tmp, img=img: cv2.imencode(".png", img)[1].tofile(tmp))
    if src is not source:
        src.close()
    return out
