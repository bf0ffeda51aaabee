"""Test frames with exact ground truth, drawn by the scene renderer (modelfit.scenes).

Only the tests import modelfit; the tracker itself never does. ``ladder_video`` draws a W x L ladder
whose nodes wander smoothly (a few pixels) and whose Hexbugs turn, through a scene's camera mapping,
appearance and imaging effects (the scene's own :class:`~modelfit.scenes.recording.SceneVideo`: a
``motion_blur`` effect averages renders inside the exposure, sampled as the scene renderer samples
it), and returns the uint8 BGR frames with the exact ring centres and polarities at the frame times.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from modelfit.model.exposure import exposure_sampling
from modelfit.scenes.recording import SceneVideo
from modelfit.scenes.scene import camera_mapping, parse_scene

#: Sub-frame resolution of the analytic motion when it is blurred (the scene renderer's exposure
#: sampling picks states on this grid).
_STEPS_PER_FRAME = 120


def ladder_video(*, width=2, length=12, n_frames=8, resolution=(1280, 720), px_per_cm=10.0, rotation_deg=0.0,
                 contrast="light_on_dark", effects=(), seed=0, amplitude_px=4.0, turn_rate=0.15,
                 appearance=None, offset_px=(0.0, 0.0), spacing_cm=8.5, return_video=False, structure=None):
    """Frames (T, H, W, 3) uint8, true centres (T, N, 2) px, true theta (T, N) rad, visible (T, N) bool.

    The motion is analytic: node ``i`` at ``reference + amplitude_px * sin(2 pi f t + phase)`` (t in
    frames, f of 0.01-0.06 cycles per frame) and heading ``theta0 + omega t`` (omega ~ N(0,
    turn_rate) rad per frame). With ``return_video`` the SceneVideo comes fifth (its ``truth()``
    has ``edge_visible``). ``structure`` replaces the scene's ``[structure]`` table (e.g.
    ``{"network": "triangular", "side": 3}``; ``width`` and ``length`` are then not used).
    """
    raw = {"structure": {"width": width, "length": length} if structure is None else dict(structure),
           "camera": {"resolution": list(resolution), "px_per_cm": px_per_cm, "rotation_deg": rotation_deg,
                      "offset_px": list(offset_px), "seed": seed, "lattice_spacing_cm": spacing_cm},
           "appearance": {"contrast": contrast, **(appearance or {})},
           "effects": [dict(e) for e in effects]}
    scene = parse_scene(raw, source="test")
    cam = camera_mapping(scene)
    n = len(cam.reference_px)
    rng = np.random.default_rng(seed)
    freq = rng.uniform(0.01, 0.06, (n, 2))  # cycles per frame: periods of 0.5-3 s at 30 frames/s
    phase = rng.uniform(0, 2 * np.pi, (n, 2))
    theta0 = rng.uniform(-np.pi, np.pi, n)
    omega = rng.normal(0, turn_rate, n)

    def motion(t):
        t = np.asarray(t, float)[..., None]
        u = amplitude_px * np.sin(2 * np.pi * freq * t[..., None] + phase)
        return cam.reference_px + u, np.angle(np.exp(1j * (theta0 + omega * t)))

    t = np.arange(n_frames)
    pos, theta = motion(t)
    sub_p = sub_t = None
    blur = [e for e in scene.effects if e["type"] == "motion_blur"]
    if blur:
        step, half = exposure_sampling(_STEPS_PER_FRAME, blur[0]["exposure"], blur[0]["samples"])
        offsets = np.arange(-half, half + 1, step) / _STEPS_PER_FRAME
        sub_p, sub_t = motion(t[:, None] + offsets[None, :])
    video = SceneVideo(scene, pos, theta, sub_positions=sub_p, sub_theta=sub_t)
    frames = np.stack([video.get_frame(k) for k in range(n_frames)])
    if return_video:
        return frames, pos, theta, video.visible, video
    return frames, pos, theta, video.visible


def blur_difference(frames, **kw):
    """Largest grey-level change motion blur made to ``frames`` (drawn by ``ladder_video(**kw)``): the
    frames drawn again with every other effect but not ``motion_blur`` (sensor noise and the other
    effects draw the same random numbers)."""
    effects = [e for e in kw.pop("effects", ()) if e["type"] != "motion_blur"]
    sharp = ladder_video(effects=effects, n_frames=len(frames), **kw)[0]
    return int(np.abs(frames.astype(int) - sharp).max())


def write_video(frames, path, *, fps=30.0, codec="mp4v"):
    path = Path(path)
    h, w = frames.shape[1:3]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*codec), fps, (w, h))
    assert writer.isOpened()
    for f in frames:
        writer.write(f)
    writer.release()
    return path


def write_folder(frames, folder, *, ext="png"):
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    for i, f in enumerate(frames):
        cv2.imwrite(str(folder / f"frame_{i:05d}.{ext}"), f)
    return folder


def write_h264(frames, path, *, fps=30.0, crf=18):
    """Encode (T, H, W, 3) uint8 BGR frames as H.264 with the suite's own writer (:mod:`modelfit.scenes.h264`)."""
    from modelfit.scenes.h264 import write_h264 as _write_h264

    h, w = frames.shape[1:3]
    return _write_h264(list(frames), path, size=(w, h), fps=fps, crf=crf)
