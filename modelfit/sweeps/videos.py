"""Batches of videos on the sweep engine: one Dask task per video (``hexbug track-batch``).

:func:`track_batch` runs :func:`hexbug_tracking.track.track_video` on a worker for each video
(:func:`track_task`) and writes its tracks table; a rerun skips the videos already tracked, a video
that fails is reported as a failed row while the others go on. It lives on the model side only
because the engine does: the measurement package never imports :mod:`modelfit`.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np

from hexbug_tracking.errors import ParameterError
from hexbug_tracking.io.tracks import tracks_metadata, write_tracks
from hexbug_tracking.track import track_video

from .batch import SweepResult, Task, client_for, digest, run_tasks, serial_execution

__all__ = ["track_batch", "track_task"]


def track_task(point: dict, *, seed: int, options: dict) -> dict:
    """Track one video (:func:`hexbug_tracking.track.track_video`) and write its tracks table.

    The worker reads ``point["video"]`` and writes ``point["output"]`` itself (atomically, via
    :func:`hexbug_tracking.io.tracks.write_tracks`; finished chunks go to ``<output>.partial/`` so an
    interrupted video resumes), so both paths must be visible to the workers. Returns the tracking
    summary (frames, nodes found per frame, gaps, frames per second) as observables. ``seed`` is unused.
    """
    output = Path(point["output"])
    partial = output.with_name(output.name + ".partial")
    table = track_video(point["video"], width=int(point["width"]), length=int(point["length"]), progress=False,
                        resume_dir=partial, **options)
    write_tracks(table, output)
    shutil.rmtree(partial, ignore_errors=True)
    summary = tracks_metadata(table).summary
    observables = {k: v for k, v in summary.items() if isinstance(v, (int, float, str, bool))}
    observables.setdefault("lattice_angle_deg", np.nan)
    return {"observables": observables, "curves": {}}


def track_batch(videos, outdir: str | os.PathLike, *, width: int, length: int, client=None,
                scheduler: str | None = None, workers: int | None = None, serial: bool = False, retries: int = 1,
                progress: bool | None = None, **options) -> SweepResult:
    """Track many videos through the sweep engine: one Dask task per video.

    Each task runs :func:`hexbug_tracking.track.track_video` on a worker and writes
    ``OUTDIR/tracks/<video stem>.parquet``; the merged ``OUTDIR/results.parquet`` has one row per
    video (path, W, L, status, error, tracking summary, cost). A rerun skips the videos already
    tracked with the same options; a video that fails (unreadable, wrong lattice, ...) is retried
    and then reported as a failed row while the others go on. The videos and OUTDIR must be
    visible to the workers (a shared filesystem on a cluster).

    Parameters
    ----------
    videos : sequence of path
    outdir : path
    width, length : int
        W and L of the ladder in every video.
    client, scheduler, workers, serial, progress
        As for :func:`run_sweep`.
    retries : int
    **options
        Passed on to :func:`~hexbug_tracking.track.track_video` (``ring_radius_px``, ``contrast``,
        ``roi``, ``marker_color``, ``first``, ``last``, ``fps``, ``chunk``, ...).

    Returns
    -------
    SweepResult

    Examples
    --------
    >>> from hexbug_tracking import read_tracks, sample_data_dir
    >>> video = sample_data_dir() / "sample_scene" / "video.mp4"
    >>> result = track_batch([video], "batch", width=2, length=12, serial=True, progress=False, last=9)
    >>> result.n_failed, len(read_tracks("batch/tracks/video.parquet"))
    (0, 240)
    """
    outdir = Path(outdir).resolve()
    videos = [Path(v).resolve() for v in videos]
    if not videos:
        raise ParameterError("no video given: name one or more video files or image folders")
    stems = [v.stem for v in videos]
    duplicated = sorted({s for s in stems if stems.count(s) > 1})
    if duplicated:
        raise ParameterError(f"two videos share the name {duplicated[0]!r}: their tracks would overwrite each "
                             "other in OUTDIR/tracks/; rename one")
    tasks = []
    for index, video in enumerate(videos):
        size = video.stat().st_size if video.is_file() else None
        params = {"video": str(video), "width": int(width), "length": int(length),
                  "output": str(outdir / "tracks" / f"{video.stem}.parquet")}
        task_id = digest({**params, "size": size, "options": options})[:16]
        tasks.append(Task(task_id=task_id, index=index, params=params, seed=0, func=track_task,
                          kwargs={"options": dict(options)}))
    serial = serial_execution(workers=workers, scheduler=scheduler, serial=serial)
    with client_for(client=client, scheduler=scheduler, workers=workers, serial=serial) as c:
        return run_tasks(tasks, outdir, client=c, serial=serial, retries=retries, progress=progress, desc="videos")
