"""Video -> tracks table: ring centres (node positions) and Hexbug polarities for every frame.

:func:`track_video` finds the rings on the first usable frame (ring size, contrast and marker
colour automatic unless given), checks that there are W x L of them, assigns lattice sites
(:func:`~hexbug_tracking.link.assign_lattice`), then follows each site frame by frame
(:class:`~hexbug_tracking.link.SiteTracker`). Frames are decoded in a background thread while the
previous one is measured. Work is done in chunks of ``chunk`` frames; with ``resume_dir`` each
finished chunk (its rows and the tracker state after it) is written there atomically, so a run that
is interrupted continues where it stopped, without redoing finished chunks.
"""

from __future__ import annotations

import json
import queue
import shutil
import threading
import time
import warnings
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pandas as pd

from .detect.appearance import Markers, learn_markers, parse_color
from .detect.first_frame import find_rings
from .detect.measure import measure_rings
from .detect.rings import N_ANGLES, RingModel, is_black, to_gray
from .engine import resolve_engine
from .errors import LatticeError, ParameterError, VideoError
from .io.files import atomic_write
from .io.metadata import Camera, Metadata, Structure, check_exposure
from .io.tracks import tracks_from_arrays
from .io.video import FrameSource, PlanarFrame, TruncatedVideoError, VideoFile, open_source
from .lattice import DEFAULT_PRESTRETCH
from .heading import LOW_CONFIDENCE, resolve_headings
from .link import SiteTracker, assign_lattice
from .sites import assign_sites
from .progress import progress as progress_bar

__all__ = ["track_video", "summarize", "DEFAULT_CHUNK"]

#: Frames per chunk (the unit of work a resumed run keeps).
DEFAULT_CHUNK = 500
#: Memory the decoded frames waiting to be measured may take (bytes): enough frames (up to 64) for
#: decoding to run on while the first frame's ring search takes its fraction of a second.
PREFETCH_BYTES = 256 * 2 ** 20
_MANIFEST = "manifest.json"


def _prefetch_depth(shape) -> int:
    """Frames the decoding thread may run ahead: PREFETCH_BYTES of BGR frames, 8 to 64."""
    frame_bytes = 3 * int(np.prod(shape[:2]))
    return int(np.clip(PREFETCH_BYTES // max(frame_bytes, 1), 8, 64))


def _prefetch(source: FrameSource, first: int, last: int, depth: int, gray: bool = True):
    """Yield (i, frame, gray) from a background thread that decodes (and converts to grey levels).

    A video file's frames come as :class:`~hexbug_tracking.io.video.PlanarFrame` (PyAV, no conversion
    to BGR; grey levels are their luma). With ``gray=False`` the grey item is None for uint8 BGR
    frames: the compiled ring kernel reads grey levels from the few colour pixels it samples, so the
    whole-frame conversion is skipped. The reader's error (e.g. a truncated file) is re-raised in
    order, after the frames before it.
    """
    q: queue.Queue = queue.Queue(maxsize=depth)
    stop = threading.Event()

    def work():
        try:
            frames = source.planes(first, last) if isinstance(source, VideoFile) else source.frames(first, last)
            for i, frame in frames:
                if isinstance(frame, PlanarFrame):
                    g = frame.y
                else:
                    g = to_gray(frame) if gray or not (frame.ndim == 3 and frame.dtype == np.uint8) else None
                item = (i, frame, g)
                while not stop.is_set():
                    try:
                        q.put(item, timeout=0.1)
                        break
                    except queue.Full:
                        continue
                if stop.is_set():
                    return
            q.put(None)
        except BaseException as exc:  # handed to the consumer, which re-raises it
            q.put(exc)

    t = threading.Thread(target=work, daemon=True)
    t.start()
    try:
        while True:
            item = q.get()
            if item is None:
                return
            if isinstance(item, BaseException):
                raise item
            yield item
    finally:
        stop.set()
        t.join()


def _parse_roi(roi):
    """(x, y, w, h) from a sequence or the text ``"x,y,w,h"`` (pixels), or None."""
    if roi is None:
        return None
    try:
        vals = [int(float(v)) for v in (roi.split(",") if isinstance(roi, str) else roi)]
    except (TypeError, ValueError):
        vals = []
    if len(vals) != 4:
        raise ParameterError(f"--roi needs x,y,w,h (four integers, pixels), got {roi!r}")
    return vals


def _check_options(source, width, length, network, first, last, chunk, contrast, n_angles):
    if n_angles < 16:
        raise ParameterError(f"--rays must be at least 16 (rays cast per ring), got {n_angles}")
    if network is not None and (width is not None or length is not None):
        raise ParameterError("give either --width and --length (a W x L ladder) or --network, not both")
    for name, v in (("width", width), ("length", length)) if network is None else ():
        if not isinstance(v, (int, np.integer)) or v < 1:
            raise ParameterError(f"--{name} must be a positive integer (or give --network), got {v!r}")
    if contrast not in ("auto", "dark", "light"):
        raise ParameterError(f"--contrast must be auto, dark or light, got {contrast!r}")
    n = len(source)
    if first < 0 or first >= n:
        raise ParameterError(f"--first {first} is outside the video's frames 0..{n - 1}")
    if last is not None and last < first:
        raise ParameterError(f"--last {last} is before --first {first}")
    if chunk < 1:
        raise ParameterError(f"chunk must be >= 1 frame, got {chunk}")


#: What is kept of each frame, node by node (measure_rings's names): positions, body axis, the head/tail
#: evidence (body and marker centroids, marker weight) and the quality columns.
_MEASURED = ("x", "y", "phi", "bx", "by", "mx", "my", "marker_weight", "sigma_xy", "sigma_theta", "edge_fraction")
#: The markers are learned from the first frames tracked (at most one chunk).
LEARN_FRAMES = 5


def _record(frame_idx, time_s, res):
    """One frame's measurements: its number, its time stamp (s) and the (N,) arrays of :data:`_MEASURED`."""
    return (int(frame_idx), float(time_s), *(np.asarray(res[k], float) for k in _MEASURED))


def _nan_record(frame_idx, time_s, n):
    nan = np.full(n, np.nan)
    return _record(frame_idx, time_s, dict.fromkeys(_MEASURED, nan))


def _chunk_frame(records) -> pd.DataFrame:
    """Records as a long table (frame, time, node, and the columns of _MEASURED): what a chunk file of a
    resumable run holds."""
    n = len(records[0][2])
    return pd.DataFrame({"frame": np.repeat([r[0] for r in records], n), "time": np.repeat([r[1] for r in records], n),
                         "node": np.tile(np.arange(n), len(records)),
                         **{k: np.concatenate([r[2 + j] for r in records]) for j, k in enumerate(_MEASURED)}})


def _chunk_records(df: pd.DataFrame, n: int) -> list:
    frames, times = df["frame"].to_numpy()[::n], df["time"].to_numpy(float)[::n]
    values = [df[k].to_numpy(float).reshape(len(frames), n) for k in _MEASURED]
    return [(int(f), float(t), *(v[i] for v in values)) for i, (f, t) in enumerate(zip(frames, times))]


def _fingerprint(source, opts):
    p = Path(source.path)
    st = p.stat() if p.exists() and p.is_file() else None
    return {"source": str(source.path), "size": st.st_size if st else None, "mtime": st.st_mtime if st else None,
            **opts}


def summarize(table: pd.DataFrame, *, elapsed: float | None = None) -> dict:
    """Frames, nodes found per frame, gaps and time of a tracks table.

    Returns
    -------
    dict
        ``frames``, ``nodes``, ``found_per_frame_mean``, ``found_per_frame_min``, ``missing`` (rows
        with NaN x), ``gaps`` (runs of consecutive missing frames, over all nodes), ``longest_gap``
        (frames), ``elapsed_s`` and ``frames_per_s`` when ``elapsed`` is given.
    """
    frames = table["frame"].nunique()
    found = table.assign(ok=np.isfinite(table["x"])).groupby("frame")["ok"].sum()
    gaps, longest = 0, 0
    for _, g in table.sort_values("frame").groupby("node"):
        miss = ~np.isfinite(g["x"].to_numpy())
        if miss.any():
            edges = np.diff(np.r_[0, miss.astype(int), 0])
            starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
            gaps += len(starts)
            longest = max(longest, int((ends - starts).max()))
    out = {"frames": int(frames), "nodes": int(table["node"].nunique()),
           "found_per_frame_mean": float(found.mean()) if len(found) else 0.0,
           "found_per_frame_min": int(found.min()) if len(found) else 0,
           "missing": int((~np.isfinite(table["x"])).sum()), "gaps": gaps, "longest_gap": longest}
    if elapsed is not None:
        out["elapsed_s"] = float(elapsed)
        out["frames_per_s"] = float(frames / elapsed) if elapsed > 0 else float("inf")
    return out


def track_video(source, *, width: int | None = None, length: int | None = None, network=None,
                ring_radius_px: float | None = None, contrast: str = "auto",
                roi=None, marker_color=None, first: int = 0, last: int | None = None, chunk: int = DEFAULT_CHUNK,
                resume_dir=None, progress: bool = True, fps: float | None = None, n_angles: int = N_ANGLES,
                iterations: int = 1, prestretch: float = DEFAULT_PRESTRETCH, exposure: float | None = None,
                engine: str = "auto") -> pd.DataFrame:
    """Track the rings and Hexbugs of a video of a W x L active ladder.

    Parameters
    ----------
    source : path, (T, H, W, 3) uint8 array or FrameSource
        A video file (anything OpenCV's FFmpeg reads) or a folder of images.
    width, length : int
        W rows and L columns of free nodes of the filmed ladder ...
    network : SpringNetwork, optional
        ... or the filmed network (e.g. :func:`~hexbug_tracking.io.network.read_network` of a
        network file, a triangular patch): its rings are assigned to its sites by
        :func:`~hexbug_tracking.sites.assign_sites`, and the metadata names it.
    ring_radius_px : float, optional
        Outer ring radius (pixels) if known; found automatically otherwise.
    contrast : {"auto", "dark", "light"}
        Dark rings on a light floor, light rings on a dark floor, or automatic.
    roi : (x, y, w, h) or str "x,y,w,h", optional
        Region where the rings are on the first frame (pixels).
    marker_color : str or (R, G, B), optional
        Head-marker colour; by default each node's marker is learned from the first frames
        (:mod:`hexbug_tracking.detect.appearance`: the part of the body whose colour stands apart,
        at one end), or there is none.
    first, last : int
        Frame range (inclusive, 0-based); ``last=None`` goes to the end.
    chunk : int
        Frames per chunk of work (what an interrupted run keeps).
    resume_dir : path, optional
        Folder for finished chunks; an existing one made with the same source and options is resumed.
    progress : bool
        Show a progress bar (on a terminal).
    fps : float, optional
        Frame rate (frames per second) overriding the container's (an image folder says 30).
    n_angles, iterations : int
        Rays per ring and most ray-casting passes per frame (accuracy vs time, see
        ``benchmarks/REPORT.md``: a second pass did not change the accuracy there, the first frame
        always gets several).
    prestretch : float
        Prestretch of the filmed ladder, stored in the metadata (the video cannot tell it).
    exposure : float, optional
        The camera's shutter time as a fraction of the frame interval, stored in the metadata for
        the fit (None: not known).
    engine : {"auto", "numpy", "numba"}

    Returns
    -------
    DataFrame
        The tracks table (docs/architecture.md), one row per (frame, node), NaN where a node was not
        seen, with the quality columns ``sigma_xy`` (px), ``sigma_theta`` (rad) and
        ``edge_fraction``. Its metadata: producer ``"hexbug track"``, units px and s, the structure,
        the options, the ring model and the markers (``parameters``), and a ``summary``
        (:func:`summarize`, plus ``first_frame_positions``, the node centres on the first frame,
        ``spacing_px``, ``lattice_angle_deg``, and the head/tail decision of
        :func:`~hexbug_tracking.heading.resolve_headings`: ``sign_confidence`` per node,
        ``uncertain_heading_nodes``, ``heading_evidence_z``, ``marker_at_tail``).

    Warns
    -----
    UserWarning
        When the head/tail of a node is uncertain (sign_confidence below 0.9) or the markers sit
        at the tails.

    Raises
    ------
    VideoError
        Missing file, not a video, zero frames, frames all black; a truncated file raises
        :class:`~hexbug_tracking.io.video.TruncatedVideoError` whose ``partial`` holds the tracks of
        the frames that could be read.
    LatticeError
        The number of rings found is not W x L (the message lists where they are).
    ParameterError
        Bad options.

    Examples
    --------
    >>> from hexbug_tracking import sample_data_dir, tracks_metadata
    >>> tracks = track_video(sample_data_dir() / "sample_scene" / "video.mp4", width=2, length=12, last=29,
    ...                      progress=False)
    >>> len(tracks), tracks_metadata(tracks).summary["found_per_frame_min"]
    (720, 24)
    """
    t_start = time.perf_counter()
    src = open_source(source, fps=fps)
    try:
        _check_options(src, width, length, network, first, last, chunk, contrast, n_angles)
        structure = (Structure(int(width), int(length), float(prestretch)) if network is None
                     else Structure.from_network(network))
        roi = _parse_roi(roi)
        marker_bgr = parse_color(marker_color)
        fps_ = float(src.fps)
        n = structure.n_nodes
        last_ = len(src) - 1 if last is None else min(int(last), len(src) - 1)
        opts = {"width": structure.width, "length": structure.length, "network": structure.name,
                "ring_radius_px": ring_radius_px, "contrast": contrast,
                "roi": roi, "marker_color": marker_bgr, "first": int(first), "last": last_, "chunk": int(chunk),
                "n_angles": int(n_angles), "iterations": int(iterations)}
        resume = Path(resume_dir) if resume_dir is not None else None
        done: list[tuple] = []
        tracker = None
        model = lattice_info = None
        start = int(first)
        if resume is not None and (resume / _MANIFEST).exists():
            manifest = json.loads((resume / _MANIFEST).read_text())
            if manifest.get("fingerprint") != json.loads(json.dumps(_fingerprint(src, opts))):
                raise ParameterError(f"{resume}: holds a run of another video or other options; delete it or run "
                                     "without --resume")
            chunks = sorted(resume.glob("chunk_*.parquet"))
            for c in chunks:
                done.extend(_chunk_records(pd.read_parquet(c), n))
            model = RingModel(**manifest["model"])
            lattice_info = manifest["lattice"]
            tracker = SiteTracker(lattice_info["first_frame_positions"], model, lattice_info["spacing_px"],
                                  n_angles=n_angles, iterations=iterations, engine=engine)
            if chunks:
                last_chunk = chunks[-1]
                state = json.loads(last_chunk.with_name(last_chunk.stem + ".state.json").read_text())
                tracker.restore(state["tracker"])
                start = int(state["next_frame"])
            else:
                start = int(manifest["start_frame"])
        frames_iter = _prefetch(src, start, last_, depth=_prefetch_depth(src.shape),
                                gray=resolve_engine(engine) != "numba")
        records: list[tuple] = []
        n_total = last_ - int(first) + 1
        bar = progress_bar(total=n_total, desc="hexbug track", disable=None if progress else True)
        bar.update(start - int(first))
        next_frame = start
        finish = dict(src=src, fps=fps_, structure=structure, opts=opts,
                      t_start=t_start, exposure=check_exposure(exposure))
        learning = [] if tracker is None else None  # (record, frame) of the first frames, to learn markers on
        try:
            for i, frame, gray in frames_iter:
                if tracker is None:
                    if is_black(frame):
                        records.append(_nan_record(i, src.frame_time(i), n))
                    else:
                        tracker, model, lattice_info = _initialise(frame, src, structure, network is not None,
                                                                   ring_radius_px, contrast, roi, n_angles, iterations,
                                                                   engine)
                        if resume is not None:
                            _write_manifest(resume, src, opts, model, lattice_info, start_frame=int(first))
                if tracker is not None:
                    records.append(_record(i, src.frame_time(i), tracker.step(frame, gray)))
                    if learning is not None:
                        learning.append((len(records) - 1, frame))
                        if len(learning) == min(LEARN_FRAMES, chunk):
                            _learn_markers(tracker, learning, records, marker_bgr)
                            learning = None
                next_frame = i + 1
                bar.update(1)
                if resume is not None and tracker is not None and (next_frame - int(first)) % chunk == 0:
                    _write_chunk(resume, records, tracker, next_frame)
                    done.extend(records)
                    records = []
        except TruncatedVideoError as exc:
            if tracker is None:
                raise VideoError(f"{exc}; no ring could be tracked before it stopped") from None
            if learning:
                _learn_markers(tracker, learning, records, marker_bgr)
            done.extend(records)
            exc.partial = _finish(done, model=model, lattice_info=lattice_info, markers=tracker.markers,
                                  truncated_at=exc.frames_read, **finish)
            raise
        finally:
            bar.close()
        if tracker is None:
            raise VideoError(f"{src.path}: frames are all black (frames {first}..{last_}, every pixel below 8 grey "
                             "levels); check the exposure or the file")
        if learning:
            _learn_markers(tracker, learning, records, marker_bgr)
        done.extend(records)
        table = _finish(done, model=model, lattice_info=lattice_info, markers=tracker.markers, **finish)
        if resume is not None and resume.exists():
            shutil.rmtree(resume, ignore_errors=True)
        return table
    finally:
        if not isinstance(source, FrameSource):
            src.close()


def _initialise(frame, src, structure, by_sites, ring_radius_px, contrast, roi, n_angles, iterations, engine):
    found = find_rings(frame, n_expected=structure.n_nodes, ring_radius_px=ring_radius_px, contrast=contrast,
                       roi=roi, source=str(src.path))
    model = found.attrs["model"]
    centres = found[["x", "y"]].to_numpy(float)
    if by_sites:  # any network: its rest sites fitted to the rings
        if len(centres) != structure.n_nodes:
            raise LatticeError(f"{src.path}: found {len(centres)} rings, expected the {structure.n_nodes} nodes of "
                               f"the {structure.name}; check --network, --roi or --ring-radius")
        fit = assign_sites(centres, structure.network())
        order, spacing, angle = fit.order, fit.spacing, fit.rotation_deg
    else:
        fit = assign_lattice(centres, structure.width, structure.length, source=str(src.path))
        order, spacing, angle = fit.order, fit.spacing, float(np.degrees(fit.angle))
    pos = centres[order]
    radii = found[["r_in", "r_out"]].to_numpy(float)[order]
    tracker = SiteTracker(pos, model, spacing, radii=radii, n_angles=n_angles, iterations=iterations, engine=engine)
    info = {"first_frame_positions": pos.tolist(), "spacing_px": spacing, "lattice_angle_deg": angle}
    return tracker, model, info


def _learn_markers(tracker, learning, records, marker_bgr):
    """Learn each node's marker on the first frames tracked, measure it there, and give it to the tracker.

    ``learning`` holds (index into ``records``, frame) pairs; their records get the marker
    measurements, and each marker's ``area`` is the median of its weights there (a marker never seen
    with at least one pixel's weight is dropped)."""
    col = {k: 2 + j for j, k in enumerate(_MEASURED)}
    centres = np.array([np.column_stack([records[r][col["x"]], records[r][col["y"]]]) for r, _ in learning])
    axes = np.array([records[r][col["phi"]] for r, _ in learning])
    planar = isinstance(learning[0][1], PlanarFrame)  # then markers are learned (and given) in Y, U, V
    colour = learning[0][1].colour(marker_bgr) if planar and marker_bgr is not None else marker_bgr
    markers = learn_markers([f for _, f in learning], centres, tracker.radii, axes, colour=colour)
    weights = []
    for (r, frame), c in zip(learning, centres):
        res = measure_rings(frame, None, c, tracker.model, radii=tracker.radii, markers=markers,
                            n_angles=tracker.n_angles, iterations=1, engine=tracker.engine)
        rec = list(records[r])
        for k in ("mx", "my", "marker_weight"):
            rec[col[k]] = np.where(np.isfinite(rec[col["x"]]), res[k], rec[col[k]])
        records[r] = tuple(rec)
        weights.append(np.where(res["marker_weight"] > 0, res["marker_weight"], np.nan))
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a node never seen with its marker: all NaN
        area = np.nan_to_num(np.nanmedian(np.array(weights), axis=0))
    keep = area >= 1.0
    tracker.markers = Markers(np.where(keep[:, None], markers.colour, np.nan), np.where(keep, markers.tolerance, 0.0),
                              np.where(keep, area, 0.0))


def _write_manifest(resume, src, opts, model, lattice_info, *, start_frame):
    resume.mkdir(parents=True, exist_ok=True)
    data = {"fingerprint": json.loads(json.dumps(_fingerprint(src, opts))), "model": asdict(model),
            "lattice": lattice_info, "start_frame": start_frame}
    atomic_write(resume / _MANIFEST, lambda tmp: Path(tmp).write_text(json.dumps(data)))


def _write_chunk(resume, records, tracker, next_frame):
    df = _chunk_frame(records)
    name = f"chunk_{records[0][0]:09d}"
    state = {"next_frame": int(next_frame), "tracker": tracker.state()}
    atomic_write(resume / f"{name}.state.json", lambda tmp: Path(tmp).write_text(json.dumps(state)))
    atomic_write(resume / f"{name}.parquet", lambda tmp: df.to_parquet(tmp, index=False))


def _finish(records, *, src, fps, structure, opts, model, lattice_info, markers, t_start, exposure,
            truncated_at=None):
    """The tracks table of the records (one per frame), with the tracker's metadata.

    ``time`` holds the frames' own time stamps (a video file's: dropped frames show as gaps, which
    :func:`~hexbug_tracking.arrays.tracks_to_arrays` finds); the frame rate is the container's, or
    the time stamps' when the two disagree. The headings are decided here, over the whole recording
    (:func:`~hexbug_tracking.heading.resolve_headings`); the summary gets each node's
    ``sign_confidence``.
    """
    records = sorted(records, key=lambda r: r[0])
    frames = np.array([r[0] for r in records], dtype=np.int64)
    time_s = np.array([r[1] for r in records])
    m = {k: np.array([r[2 + j] for r in records], float).reshape(len(records), structure.n_nodes)
         for j, k in enumerate(_MEASURED)}
    positions = np.stack([m["x"], m["y"]], axis=-1)
    headings = resolve_headings(m["phi"], positions, body=np.stack([m["bx"], m["by"]], axis=-1),
                                marker=np.stack([m["mx"], m["my"]], axis=-1), marker_weight=m["marker_weight"],
                                marker_area=markers.area, sigma_axis=m["sigma_theta"])
    summary = headings.summary()
    if summary["uncertain_heading_nodes"]:
        warnings.warn(f"{src.path}: head and tail uncertain for nodes {summary['uncertain_heading_nodes']} "
                      f"(sign_confidence below {LOW_CONFIDENCE}: no marker seen, little body offset or motion); "
                      "their polarity may be reversed over part of the recording", stacklevel=3)
    if headings.marker_at_tail:
        warnings.warn(f"{src.path}: the markers sit at the Hexbugs' tails (the body offsets and the motion say so); "
                      "headings follow the motion", stacklevel=3)
    if len(frames) > 1:
        step = float(np.median(np.diff(time_s) / np.diff(frames)))
        if step > 0 and abs(step * fps - 1.0) > 0.01:
            summary["container_fps"], fps = fps, 1.0 / step
    meta = Metadata(structure=structure, fps=fps, units="px", time_unit="s", source=str(src.path),
                    producer="hexbug track", camera=Camera(exposure=exposure),
                    parameters={**opts, "ring_model": asdict(model) if model is not None else None,
                                "markers": markers.to_dict()})
    table = tracks_from_arrays(positions, headings.theta, meta, frames=frames, time=time_s,
                               columns={k: m[k] for k in ("sigma_xy", "sigma_theta", "edge_fraction")})
    summary = {**summarize(table, elapsed=time.perf_counter() - t_start), **(lattice_info or {}), **summary}
    if truncated_at is not None:
        summary["truncated_at"] = int(truncated_at)
    table.attrs["metadata"] = meta.replace(summary=summary)
    return table
