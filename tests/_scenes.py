"""Test frames with exact ground truth, drawn by the scene renderer (modelfit.scenes.render).

Only the tests import modelfit; the tracker itself never does. ``ladder_video`` draws a W x L ladder
whose nodes wander smoothly (a few pixels) and whose Hexbugs turn, through the scene's camera mapping,
appearance and imaging effects, and returns the uint8 BGR frames with the exact ring centres and
polarities.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from hexbug_tracking.lattice import Ladder
from modelfit.scenes.effects import ImagingChain, visibility
from modelfit.scenes.render import render_frame
from modelfit.scenes.scene import camera_mapping, parse_scene, render_style


def ladder_video(*, width=2, length=12, n_frames=8, resolution=(1280, 720), px_per_cm=10.0, rotation_deg=0.0,
                 contrast="light_on_dark", effects=(), seed=0, amplitude_px=4.0, turn_rate=0.15,
                 appearance=None, offset_px=(0.0, 0.0), spacing_cm=8.5):
    """Frames (T, H, W, 3) uint8, true centres (T, N, 2) px, true theta (T, N) rad, visible (T, N) bool."""
    raw = {"structure": {"width": width, "length": length},
           "camera": {"resolution": list(resolution), "px_per_cm": px_per_cm, "rotation_deg": rotation_deg,
                      "offset_px": list(offset_px), "seed": seed, "lattice_spacing_cm": spacing_cm},
           "appearance": {"contrast": contrast, **(appearance or {})},
           "effects": [dict(e) for e in effects]}
    scene = parse_scene(raw, source="test")
    cam = camera_mapping(scene)
    style = render_style(scene)
    ladder = Ladder(width, length)
    n = width * length
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames)
    freq = rng.uniform(0.01, 0.06, (n, 2))  # cycles per frame: periods of 0.5-3 s at 30 frames/s
    phase = rng.uniform(0, 2 * np.pi, (n, 2))
    u = amplitude_px * np.sin(2 * np.pi * freq[None] * t[:, None, None] + phase[None])
    pos = cam.reference_px[None] + u
    theta0 = rng.uniform(-np.pi, np.pi, n)
    omega = rng.normal(0, turn_rate, n)
    theta = np.angle(np.exp(1j * (theta0[None] + omega[None] * t[:, None])))
    h, w = resolution[1], resolution[0]
    chain = ImagingChain(scene.effects, shape=(h, w), fps=30.0, n_frames=n_frames, seed=seed,
                         ring_outer_px=style.ring_outer_px)
    vis = visibility(scene.effects, pos, t, ring_outer_px=style.ring_outer_px)
    missing = np.ones((n_frames, n), bool)
    for e in scene.effects:
        if e["type"] == "missing_node":
            missing = visibility([e], pos, t, ring_outer_px=style.ring_outer_px)
    frames = np.empty((n_frames, h, w, 3), np.uint8)
    for k in range(n_frames):
        img = render_frame(pos[k], theta[k], style, shape=(h, w), anchors=cam.anchors_px, bonds=ladder.bonds,
                           bars=cam.bars_px, visible=missing[k], background=chain.floor(style.floor))
        chain.occlude(img, k, pos[k])
        img = chain.optics(img, k)
        frames[k] = chain.finish(img)
    return frames, pos, theta, vis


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
