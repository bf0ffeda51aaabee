"""Synthetic recordings: a scene's motion (simulated or from any tracks table) rendered to frames.

:func:`simulate_scene` runs the simulator for a scene (burn-in, then the recorded part, asking for
sub-frame samples only when ``motion_blur`` is named); :class:`SceneVideo` is a frame source (length,
frame shape, ``get_frame(i)``, iteration, ``close()``) whose ground truth is exact;
:func:`make_scene` writes the video, ``truth.parquet``, ``scene_resolved.toml`` and
``trajectory.npz``; :func:`render_tracks` re-renders any tracks table with a scene's camera.
H.264 files are written by :mod:`modelfit.scenes.h264`.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from hexbug_tracking.arrays import tracks_to_arrays
from hexbug_tracking.camera import write_camera
from hexbug_tracking.errors import SceneError, VideoError
from hexbug_tracking.floor import apply_homography
from hexbug_tracking.io.files import atomic_write
from hexbug_tracking.io.metadata import Camera, Metadata, Structure
from hexbug_tracking.io.tracks import tracks_from_arrays, wrap_angle, write_tracks
from hexbug_tracking.progress import progress as progress_bar

from ..model.exposure import exposure_sampling, exposure_windows
from ..model.simulate import simulate_ladder
from .camera import lattice_to_flat, scene_camera
from .effects import MIN_EDGE_VISIBLE, ImagingChain, edge_visibility, visibility
from .h264 import h264_crf, write_h264
from .render import render_frame
from .scene import Scene, camera_mapping, load_scene, render_style, resolve, scene_network, write_resolved

__all__ = ["SceneMotion", "simulate_scene", "SceneVideo", "make_scene", "render_tracks", "write_video",
           "annotate"]


@dataclass(frozen=True)
class SceneMotion:
    """The motion of a scene at the frame times (and inside each exposure when motion blur is on).

    Attributes
    ----------
    t : (T,) float array
        Model time of each frame (gamma/k units, burn-in included).
    u : (T, N, 2) float array
        Displacements in l_a at the frame times.
    theta : (T, N) float array
        Polarity angles in the model frame (radians).
    sub_u, sub_theta : (T, S, N, 2), (T, S, N) float arrays or None
        Positions inside each frame's exposure (motion blur only); ``None`` otherwise.
    """

    t: np.ndarray
    u: np.ndarray
    theta: np.ndarray
    sub_u: np.ndarray | None = None
    sub_theta: np.ndarray | None = None


def _derived_seed(seed: int, tag: int) -> int:
    return int(np.random.SeedSequence([int(seed), tag]).generate_state(1, np.uint32)[0])


def simulate_scene(scene: Scene, *, frames: int | None = None) -> SceneMotion:
    """Run the simulator for a scene.

    The burn-in is one run (its last state only); the recorded part is a second run from that state
    with a seed derived from ``[dynamics] seed``, saved once per frame, or every ``h`` steps when
    motion blur is named (``h`` divides the steps per frame, so the frames are the same states, and
    the simulator draws one normal per node and step whatever it saves, so the motion is the same).
    The exposure window is centred on the frame time; the run is extended by half a window after
    the last frame, and frame 0's window starts at frame 0 (the burn-in keeps only its last state).

    Parameters
    ----------
    scene : Scene
    frames : int, optional
        Only the first ``frames`` frames (a quick preview; the same states as the full run).

    Returns
    -------
    SceneMotion
    """
    st, dyn = scene.structure, scene.dynamics
    # lengths in l_a: the spacing matters only to the geometric (nonlinear) springs
    spacing_la = scene.camera["lattice_spacing_cm"] / st["self_alignment_length_cm"]
    network = scene_network(scene, spacing=spacing_la)
    if frames is not None and frames < 1:
        raise SceneError(f"{scene.source}: the number of frames (--frames) must be >= 1, got {frames}")
    n_frames = scene.n_frames if frames is None else min(int(frames), scene.n_frames)
    spf, dt = scene.steps_per_frame, dyn["dt"]
    burn = int(round(dyn["burn_in"] / dt))
    extra = dict(dyn.get("extra") or {})
    common = dict(pi=dyn["Pi"], noise=dyn["D"], dt=dt, integrator=dyn["integrator"], **extra)

    def run(**kw):
        try:
            return simulate_ladder(network, **common, **kw)
        except TypeError as exc:
            raise SceneError(f"{scene.source}: the simulator rejected [dynamics] extra {sorted(extra)} ({exc})") from None

    theta0 = u0 = None
    if burn > 0:
        pre = run(n_steps=burn, save_every=burn, seed=_derived_seed(dyn["seed"], 0))
        theta0, u0 = np.array(pre.theta[-1]), np.array(pre.u[-1])
    blur = [e for e in scene.effects if e["type"] == "motion_blur"]
    if blur:
        h, half = exposure_sampling(spf, blur[0]["exposure"], blur[0]["samples"])
    else:
        h, half = spf, 0
    n_steps = (n_frames - 1) * spf + half
    seed = _derived_seed(dyn["seed"], 1)
    if n_steps == 0:  # a single frame and no blur: the initial state
        traj = run(n_steps=spf, save_every=spf, seed=seed, theta0=theta0, u0=u0)
    else:
        traj = run(n_steps=n_steps, save_every=h, seed=seed, theta0=theta0, u0=u0)
    t, u, th = np.asarray(traj.t, float), np.asarray(traj.u, float), np.asarray(traj.theta, float)
    step_t = h * dt
    index = np.rint(t / step_t).astype(int)  # saved-sample number (steps / h) of each state
    lookup = {int(k): j for j, k in enumerate(index)}
    frame_idx = []
    for k in range(n_frames):
        j = lookup.get(k * spf // h)
        if j is None:
            raise RuntimeError(f"the simulator did not save the state at step {k * spf}; saved times {t[:3]}...")
        frame_idx.append(j)
    frame_idx = np.array(frame_idx)
    sub_u = sub_th = None
    if blur:
        win = exposure_windows(frame_idx, h, half, len(t))
        sub_u, sub_th = u[win], th[win]
    return SceneMotion(t=dyn["burn_in"] + t[frame_idx], u=u[frame_idx], theta=th[frame_idx],
                       sub_u=sub_u, sub_theta=sub_th)


class SceneVideo:
    """Frames of a scene, rendered on demand, with their exact ground truth.

    A frame source (docs/architecture.md): ``len(video)``, ``video.frame_shape``,
    ``video.get_frame(i)`` (uint8 BGR, (H, W, 3)), iteration, ``close()`` and context manager.

    Parameters
    ----------
    scene : Scene
    positions : (T, N, 2) float array, pixels
        Ring centres at the frame times (steady camera frame); NaN for a node not drawn.
    theta : (T, N) float array, radians
        Tail-to-head angle in the image.
    sub_positions, sub_theta : (T, S, N, 2), (T, S, N) float arrays, optional
        Positions inside each exposure, averaged when ``motion_blur`` is named.
    engine : {"auto", "numba", "numpy"}
    """

    def __init__(self, scene: Scene, positions, theta, *, sub_positions=None, sub_theta=None, engine="auto"):
        self.scene = scene
        self.positions = np.asarray(positions, float)
        self.theta = np.asarray(theta, float)
        self.sub_positions = sub_positions
        self.sub_theta = sub_theta
        self.engine = engine
        cam = scene.camera
        self.mapping = camera_mapping(scene)
        self.style = render_style(scene)
        self.view = scene_camera(cam, source=scene.source)  # None: the flat camera straight above
        w, h = cam["resolution"]
        self.frame_shape = (h, w, 3)
        self.chain = ImagingChain(scene.effects, shape=(h, w), fps=cam["fps"], n_frames=len(self.positions),
                                  seed=cam["seed"], ring_outer_px=self.style.ring_outer_px)
        self.background = self.chain.floor(self.style.floor)
        frames = np.arange(len(self.positions))
        drawn_effects = [e for e in scene.effects if e["type"] == "missing_node"]
        self.drawn = visibility(drawn_effects, self.positions, frames, ring_outer_px=self.style.ring_outer_px)
        self.edge_visible = edge_visibility(scene.effects, self.positions, frames,
                                            ring_outer_px=self.style.ring_outer_px)
        self.visible = self.edge_visible >= MIN_EDGE_VISIBLE
        st = scene.structure
        self.bonds = scene_network(scene).bonds
        self._canvas = np.empty((h, w, 3), np.float32)
        self._acc = None

    def __len__(self) -> int:
        return len(self.positions)

    def __iter__(self):
        for i in range(len(self)):
            yield self.get_frame(i)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        """Release the frame buffers."""
        self._canvas = self._acc = None

    def _draw(self, positions, theta, drawn):
        h, w = self.frame_shape[:2]
        if self._canvas is None:
            self._canvas = np.empty((h, w, 3), np.float32)
        return render_frame(positions, theta, self.style, shape=(h, w), anchors=self.mapping.anchors_px,
                            bonds=self.bonds, bars=self.mapping.bars_px, visible=drawn,
                            background=self.background, out=self._canvas, engine=self.engine)

    def _draw_blurred(self, sub_p, sub_t, drawn):
        """Mean of the renders at the sub-frame positions; only the ladder's bounding box is redrawn."""
        h, w = self.frame_shape[:2]
        st, m = self.style, self.mapping
        pts = np.vstack([sub_p.reshape(-1, 2), m.anchors_px, m.bars_px.reshape(-1, 2)])
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        pad = max(st.ring_outer_px, st.bar_width_px / 2,
                  st.body_length_px / 2 + abs(st.body_offset_px) + st.marker_radius_px + abs(st.marker_offset_px)) + 3
        x0, y0 = (max(int(np.floor(v)), 0) for v in pts.min(axis=0) - pad)
        x1 = min(int(np.ceil(pts[:, 0].max() + pad)) + 1, w)
        y1 = min(int(np.ceil(pts[:, 1].max() + pad)) + 1, h)
        image = render_frame(np.zeros((0, 2)), np.zeros(0), st, shape=(h, w), background=self.background)
        if x0 >= x1 or y0 >= y1:
            return image
        off = np.array([x0, y0], float)
        bg = None if self.background is None else self.background[y0:y1, x0:x1]
        acc = np.zeros((y1 - y0, x1 - x0, 3), np.float32)
        crop = np.empty_like(acc)
        for s in range(len(sub_p)):
            ok = drawn & np.all(np.isfinite(sub_p[s]), axis=1)
            acc += render_frame(sub_p[s] - off, sub_t[s], st, shape=acc.shape[:2], anchors=m.anchors_px - off,
                                bonds=self.bonds, bars=m.bars_px - off, visible=ok, background=bg, out=crop,
                                engine=self.engine)
        image[y0:y1, x0:x1] = acc / np.float32(len(sub_p))
        return image

    def get_float_frame(self, i: int) -> np.ndarray:
        """Frame ``i`` before quantization: (H, W, 3) float32 grey levels (a fresh array)."""
        return self._float_frame(i).copy()

    def _float_frame(self, i: int) -> np.ndarray:
        """Frame ``i`` before quantization, possibly in the reused internal buffer."""
        i = int(i)
        if not 0 <= i < len(self):
            raise VideoError(f"frame {i} is out of range; the scene has {len(self)} frames")
        drawn = self.drawn[i]
        if self.sub_positions is not None:
            image = self._draw_blurred(self.sub_positions[i], self.sub_theta[i], drawn)
        else:
            image = self._draw(self.positions[i], self.theta[i], drawn)
        self.chain.occlude(image, i, self.positions[i])
        if self.view is not None:
            image = self.view.warp(image)
        return self.chain.optics(image, i)

    def get_frame(self, i: int) -> np.ndarray:
        """Frame ``i``: (H, W, 3) uint8 BGR."""
        return self.chain.finish(self._float_frame(i))

    def truth(self) -> pd.DataFrame:
        """The ground truth as a tracks table (plus ``visible``, ``edge_visible``; ``shake_dx``, ``shake_dy``
        with camera shake).

        ``x``, ``y`` are the ring centres in pixels in the steady camera frame (with camera shake the
        image shows them at ``x + shake_dx``, ``y + shake_dy``); ``theta`` is the Hexbug's
        tail-to-head angle; ``edge_visible`` is the fraction of the ring's outer edge in view and
        ``visible`` is False for a missing node or a ring hidden beyond half its edge, whose ``x``,
        ``y``, ``theta`` are still the true ones. The states are the instants at the middle of each
        exposure, so the table's exposure is 0 whatever the camera's (``motion_blur`` in the scene file):
        a fit of the truth is a fit without a camera.

        With a tilted or distorting camera (:mod:`modelfit.scenes.camera`) ``x``, ``y`` and
        ``theta`` are the true centres and headings as the camera's frames show them (the flat ones
        mapped through it), and the table gains their floor coordinates ``x_floor``, ``y_floor``
        (lattice spacings of the rest lattice) and ``theta_floor``; ``reference_positions`` are the
        rest positions in the frames, and ``camera.calibration`` holds the camera and the floor map.
        """
        t_ = len(self.positions)
        cam = self.scene.camera
        columns = {"visible": self.visible, "edge_visible": self.edge_visible}
        if self.chain.shake is not None:
            columns.update(shake_dx=self.chain.shake[:t_, 0], shake_dy=self.chain.shake[:t_, 1])
        positions, theta, reference, calibration = self.positions, self.theta, self.mapping.reference_px, None
        if self.view is not None:
            floor = self.view.floor_map(self.mapping)
            q = apply_homography(np.linalg.inv(lattice_to_flat(self.mapping)), self.positions)
            columns.update(x_floor=q[..., 0], y_floor=q[..., 1], theta_floor=wrap_angle(self.theta - self.mapping.rotation))
            positions, theta = self.view.project(self.positions), self.view.project_angles(self.positions, self.theta)
            reference = self.view.project(reference)
            calibration = {"camera": self.view.camera.to_dict(), "floor": floor.to_dict()}
        meta = Metadata(structure=Structure.from_network(scene_network(self.scene)), fps=cam["fps"], units="px",
                        time_unit="s", source=f"hexbug scene {self.scene.source}", producer="hexbug scene",
                        camera=Camera(exposure=0.0, px_per_la=self.mapping.px_per_la, calibration=calibration),
                        reference_positions=reference, parameters=resolve(self.scene))
        return tracks_from_arrays(positions, theta, meta, columns=columns)


def _scene(scene) -> Scene:
    return scene if isinstance(scene, Scene) else load_scene(scene)


def scene_video(scene, *, frames: int | None = None, engine: str = "auto") -> tuple[SceneVideo, SceneMotion]:
    """Simulate a scene and return its frame source (and the model motion).

    Examples
    --------
    >>> from modelfit import parse_scene
    >>> scene = parse_scene({"structure": {"width": 2, "length": 3}, "dynamics": {"duration": 20.0, "burn_in": 0.0},
    ...                      "camera": {"resolution": [320, 160], "px_per_cm": 4.0, "lattice_spacing_cm": 12.0}})
    >>> video, motion = scene_video(scene)
    >>> len(video), video.get_frame(0).shape, motion.u.shape
    (5, (160, 320, 3), (5, 6, 2))
    """
    scene = _scene(scene)
    motion = simulate_scene(scene, frames=frames)
    m = camera_mapping(scene)
    sub_p = sub_t = None
    if motion.sub_u is not None:
        sub_p, sub_t = m.positions(motion.sub_u), m.angles(motion.sub_theta)
    video = SceneVideo(scene, m.positions(motion.u), m.angles(motion.theta), sub_positions=sub_p,
                       sub_theta=sub_t, engine=engine)
    return video, motion


def write_video(video: SceneVideo, path: str | os.PathLike, *, progress: bool = True) -> Path:
    """Write every frame of ``video`` (container, codec and quality from the scene), atomically.

    ``"h264"`` goes through ffmpeg (:func:`write_h264`), the other codecs through OpenCV's writer.
    The frames go to a temporary file next to ``path``, renamed to ``path`` once complete.

    Raises
    ------
    VideoError
        The codec cannot be written (no ffmpeg, ffmpeg failed, OpenCV cannot open the writer).
    """
    import cv2

    path = Path(path)
    cam = video.scene.camera
    h, w = video.frame_shape[:2]

    def frames():
        return progress_bar(video, total=len(video), desc="rendering", disable=None if progress else True)

    if cam["codec"] == "h264":
        return write_h264(frames(), path, size=(w, h), fps=cam["fps"], crf=h264_crf(cam["quality"]))
    tmp = path.with_name(f".{path.stem}.partial{path.suffix}")
    api = cv2.CAP_OPENCV_MJPEG if cam["codec"] == "MJPG" else cv2.CAP_FFMPEG
    writer = cv2.VideoWriter(str(tmp), api, cv2.VideoWriter_fourcc(*cam["codec"]), float(cam["fps"]), (w, h))
    if not writer.isOpened():
        raise VideoError(f"OpenCV cannot write {cam['codec']!r} into {path.name}; use container 'avi' with codec "
                         "'MJPG' or 'FFV1', or 'mp4' with 'h264' or 'mp4v'")
    if cam["codec"] == "MJPG":
        writer.set(cv2.VIDEOWRITER_PROP_QUALITY, float(cam["quality"]))
    try:
        for frame in frames():
            writer.write(frame)
        writer.release()
        os.replace(tmp, path)
    except BaseException:
        writer.release()
        if tmp.exists():
            tmp.unlink()
        raise
    return path


def annotate(frame: np.ndarray, truth_frame: pd.DataFrame, *, arrow_px: float = 30.0) -> np.ndarray:
    """A copy of ``frame`` with the true ring centres (crosses) and polarities (arrows) drawn on it."""
    import cv2

    out = frame.copy()
    for r in truth_frame.itertuples():
        if not np.isfinite(r.x):
            continue
        colour = (0, 255, 255) if getattr(r, "visible", True) else (0, 0, 255)
        x, y = r.x + getattr(r, "shake_dx", 0.0), r.y + getattr(r, "shake_dy", 0.0)
        p = (int(round(x * 16)), int(round(y * 16)))
        cv2.drawMarker(out, (int(round(x)), int(round(y))), colour, cv2.MARKER_CROSS, 10, 1, cv2.LINE_AA)
        q = (int(round((x + arrow_px * math.cos(r.theta)) * 16)), int(round((y + arrow_px * math.sin(r.theta)) * 16)))
        cv2.arrowedLine(out, p, q, colour, 1, cv2.LINE_AA, shift=4, tipLength=0.25)
        cv2.putText(out, str(r.node), (int(x) + 6, int(y) - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.35, colour, 1, cv2.LINE_AA)
    return out


def _write_outputs(video: SceneVideo, outdir: Path, *, preview, progress, motion: SceneMotion | None):
    import cv2

    outdir.mkdir(parents=True, exist_ok=True)
    truth = video.truth()
    paths = {}
    paths["truth"] = write_tracks(truth, outdir / "truth.parquet")
    paths["scene"] = write_resolved(video.scene, outdir / "scene_resolved.toml")
    if video.view is not None:  # the exact lens, for hexbug track --camera
        paths["camera"] = write_camera(video.view.camera, outdir / "camera.json")
    if motion is not None:
        def save(tmp):
            with open(tmp, "wb") as fh:
                arrays = dict(t=motion.t, u=motion.u, theta=motion.theta)
                if motion.sub_u is not None:
                    arrays.update(sub_u=motion.sub_u, sub_theta=motion.sub_theta)
                np.savez_compressed(fh, **arrays)

        atomic_write(outdir / "trajectory.npz", save)
        paths["trajectory"] = outdir / "trajectory.npz"
    if preview is not None:
        preview = Path(preview)
        i = len(video) // 2
        image = annotate(video.get_frame(i), truth[truth["frame"] == i])
        ok, buf = cv2.imencode(preview.suffix or ".png", image)
        if not ok:
            raise VideoError(f"cannot encode the preview as {preview.suffix!r}; use a .png file name")
        atomic_write(preview, lambda tmp: Path(tmp).write_bytes(buf.tobytes()))
        paths["preview"] = preview
    paths["video"] = write_video(video, outdir / f"video.{video.scene.camera['container']}", progress=progress)
    return paths


def make_scene(scene, outdir, *, frames: int | None = None, preview=None, engine: str = "auto",
               progress: bool = True) -> dict:
    """Simulate a scene and write its recording to ``outdir``.

    Parameters
    ----------
    scene : Scene or path
        A resolved scene or a scene file.
    outdir : path
        Gets ``video.mp4`` (or ``.avi``), ``truth.parquet``, ``scene_resolved.toml`` and
        ``trajectory.npz`` (model units: ``t`` (T,), ``u`` (T, N, 2), ``theta`` (T, N) at the frame
        times, plus the sub-frame samples with motion blur); with a tilted or distorting camera also
        ``camera.json``, its exact lens (for ``hexbug track --camera``).
    frames : int, optional
        Only the first ``frames`` frames (quick preview; the same frames as the full video).
    preview : path, optional
        A PNG of the middle frame with the true ring centres and polarity arrows drawn.
    engine : {"auto", "numba", "numpy"}
    progress : bool
        Show a progress bar (on a terminal).

    Returns
    -------
    dict
        Paths written: ``video``, ``truth``, ``scene``, ``trajectory``, ``preview`` (and ``camera``).

    Examples
    --------
    >>> from modelfit import parse_scene
    >>> scene = parse_scene({"structure": {"width": 2, "length": 3}, "dynamics": {"duration": 20.0, "burn_in": 0.0},
    ...                      "camera": {"resolution": [320, 160], "px_per_cm": 4.0, "lattice_spacing_cm": 12.0}})
    >>> paths = make_scene(scene, "scene", progress=False)
    >>> sorted(paths), paths["video"].name
    (['scene', 'trajectory', 'truth', 'video'], 'video.mp4')
    """
    video, motion = scene_video(scene, frames=frames, engine=engine)
    with video:
        return _write_outputs(video, Path(outdir), preview=preview, progress=progress, motion=motion)


def render_tracks(table: pd.DataFrame, scene, outdir=None, *, preview=None, engine: str = "auto",
                  progress: bool = True):
    """Render any tracks table (e.g. a recorded experiment's) with a scene's camera and appearance.

    The table's ``x``, ``y`` (pixels) and ``theta`` (image angle) are drawn as they are; nodes with NaN
    are not drawn. A table in model units (metadata ``units == "model"``, e.g. from
    :func:`modelfit.model.simulate.trajectory_to_tracks`) is put through the scene's camera mapping:
    its displacements from the metadata's ``reference_positions`` are scaled by ``px_per_la`` and
    rotated. With ``motion_blur``, positions inside the exposure are interpolated linearly between
    frames (angles along the shorter arc). The scene's dynamics are not used; its frame
    size, appearance, springs, bars and imaging effects are.

    Parameters
    ----------
    table : DataFrame
        Tracks table with a row per (frame, node) for frames 0..T-1 of a W x L ladder matching the scene.
    scene : Scene or path
    outdir : path, optional
        When given, the video, ``truth.parquet`` and ``scene_resolved.toml`` are written there.
    preview, engine, progress
        As in :func:`make_scene`.

    Returns
    -------
    SceneVideo or dict
        The frame source when ``outdir`` is None, else the paths written.

    Examples
    --------
    >>> from modelfit import parse_scene
    >>> scene = parse_scene({"structure": {"width": 2, "length": 3}, "dynamics": {"duration": 20.0, "burn_in": 0.0},
    ...                      "camera": {"resolution": [320, 160], "px_per_cm": 4.0, "lattice_spacing_cm": 12.0}})
    >>> video, _ = scene_video(scene)
    >>> again = render_tracks(video.truth(), scene)  # any tracks table, drawn with this camera
    >>> bool((again.get_frame(2) == video.get_frame(2)).all())
    True
    """
    scene = _scene(scene)
    st = scene.structure
    arrays = tracks_to_arrays(table)
    meta = arrays.metadata
    if (meta.structure.width, meta.structure.length) != (st["width"], st["length"]):
        raise SceneError(f"the tracks are of a {meta.structure.width} x {meta.structure.length} ladder, the scene "
                         f"draws a {st['width']} x {st['length']} one")
    lead = int(arrays.frames[0])  # frames 0 .. first - 1 are not drawn
    n = meta.structure.n_nodes
    pos = np.concatenate([np.full((lead, n, 2), np.nan), arrays.positions])
    th = np.concatenate([np.full((lead, n), np.nan), arrays.theta])
    t_ = len(th)
    if meta.units == "model":  # a simulation's table: displacements through the scene's camera
        if meta.reference_positions is None:
            raise SceneError("a tracks table in model units needs its (N, 2) reference_positions metadata to be "
                             "rendered; write it with modelfit.model.simulate.trajectory_to_tracks")
        m = camera_mapping(scene)
        pos, th = m.positions(pos - meta.reference_positions), m.angles(th)
    sub_p = sub_t = None
    blur = [e for e in scene.effects if e["type"] == "motion_blur"]
    if blur:
        s = max(blur[0]["samples"], 2)
        offs = (np.arange(s) - (s - 1) / 2) / (s - 1) * blur[0]["exposure"]   # in frames
        nxt = np.minimum(np.arange(t_) + 1, t_ - 1)
        prv = np.maximum(np.arange(t_) - 1, 0)
        sub_p = np.empty((t_, s, n, 2))
        sub_t = np.empty((t_, s, n))
        dth_next = np.angle(np.exp(1j * (th[nxt] - th)))
        dth_prev = np.angle(np.exp(1j * (th - th[prv])))
        for j, o in enumerate(offs):
            if o >= 0:
                sub_p[:, j] = pos + o * (pos[nxt] - pos)
                sub_t[:, j] = th + o * dth_next
            else:
                sub_p[:, j] = pos + o * (pos - pos[prv])
                sub_t[:, j] = th + o * dth_prev
    video = SceneVideo(scene, pos, th, sub_positions=sub_p, sub_theta=sub_t, engine=engine)
    if outdir is None:
        return video
    with video:
        return _write_outputs(video, Path(outdir), preview=preview, progress=progress, motion=None)
