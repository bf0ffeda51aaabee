"""Rendering cost per frame at 1280x720 and 1920x1080, with no effects and with each effect alone.

Run:  python benchmarks/bench_render.py [--quick]   (writes benchmarks/results/render_cost.csv + .png)

The motion is hand-made (a swinging W = 2, L = 12 ladder, turning Hexbugs) so that only drawing and
imaging are timed, not the simulator. Each row is the median over repeats of the mean time per
frame of ``SceneVideo.get_frame`` (draw, effects, 8-bit quantization); the ``encode_mp4v`` row is the
extra cost of writing the clean frames with OpenCV's mp4v writer. The 1-minute load average of the
machine is recorded with each row: on a shared machine the times scale with it.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

RESOLUTIONS = {"1280x720": ([1280, 720], 10.0), "1920x1080": ([1920, 1080], 15.0)}
EFFECT_CASES = {
    "none": [],
    "floor_texture": [{"type": "floor_texture"}],
    "missing_node": [{"type": "missing_node", "node": 5}],
    "motion_blur": [{"type": "motion_blur", "exposure": 0.5, "samples": 7}],
    "occlusion": [{"type": "occlusion", "node": 5, "n_frames": 1000}],
    "camera_shake": [{"type": "camera_shake"}],
    "gaussian_blur": [{"type": "gaussian_blur", "sigma_px": 1.0}],
    "illumination_gradient": [{"type": "illumination_gradient"}],
    "vignette": [{"type": "vignette"}],
    "flicker": [{"type": "flicker", "jitter": 0.01}],
    "contrast": [{"type": "contrast"}],
    "sensor_noise": [{"type": "sensor_noise"}],
    "compression": [{"type": "compression", "quality": 40}],
}


def _video(resolution, px_per_cm, effects, n_frames, rng_seed=0):
    from modelfit.scenes.recording import SceneVideo
    from modelfit.scenes.scene import camera_mapping, parse_scene

    scene = parse_scene({"camera": {"resolution": resolution, "px_per_cm": px_per_cm}, "effects": effects},
                        source="bench")
    m = camera_mapping(scene)
    n = len(m.reference_px)
    t = np.arange(n_frames)[:, None]
    col = np.arange(n) % 12
    u = np.zeros((n_frames, n, 2))
    u[..., 1] = 3.0 * np.sin(np.pi * (col + 1) / 13) * np.sin(2 * np.pi * t / 90)
    rng = np.random.default_rng(rng_seed)
    theta = rng.uniform(-np.pi, np.pi, n) + 0.05 * t
    sub_p = sub_t = None
    if any(e["type"] == "motion_blur" for e in effects):
        s = 11   # what simulate_scene gives for exposure 0.5, samples 7 at 500 steps per frame
        off = np.linspace(-0.25, 0.25, s)
        tt = t[:, :, None] + off[None, None, :]                            # (T, 1, S)
        us = np.zeros((n_frames, s, n, 2))
        us[..., 1] = (3.0 * np.sin(np.pi * (col + 1) / 13)[None, None, :]
                      * np.sin(2 * np.pi * tt.transpose(0, 2, 1) / 90))
        sub_p = m.positions(us)
        sub_t = np.broadcast_to(theta[:, None, :], (n_frames, s, n)).copy()
    return SceneVideo(scene, m.positions(u), m.angles(theta), sub_positions=sub_p, sub_theta=sub_t)


def time_frames(video, n_frames, repeats):
    video.get_frame(0)  # compile / warm up
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for i in range(n_frames):
            video.get_frame(i)
        runs.append((time.perf_counter() - t0) / n_frames)
    return float(np.median(runs))


def time_encode(video, n_frames):
    import cv2

    frames = [video.get_frame(i) for i in range(n_frames)]
    h, w = frames[0].shape[:2]
    with tempfile.TemporaryDirectory() as tmp:
        writer = cv2.VideoWriter(os.path.join(tmp, "v.mp4"), cv2.CAP_FFMPEG, cv2.VideoWriter_fourcc(*"mp4v"),
                                 30.0, (w, h))
        t0 = time.perf_counter()
        for f in frames:
            writer.write(f)
        writer.release()
        return (time.perf_counter() - t0) / n_frames


def main(quick: bool = False, outdir: str | os.PathLike | None = None) -> pd.DataFrame:
    """Time every case; write ``render_cost.csv`` and ``render_cost.png`` in ``outdir``."""
    outdir = Path(outdir) if outdir is not None else Path(__file__).parent / "results"
    outdir.mkdir(parents=True, exist_ok=True)
    n_frames, repeats = (8, 2) if quick else (30, 3)
    rows = []
    for res_name, (res, ppc) in RESOLUTIONS.items():
        for case, effects in EFFECT_CASES.items():
            video = _video(res, ppc, effects, n_frames)
            ms = 1e3 * time_frames(video, n_frames, repeats)
            rows.append({"resolution": res_name, "effect": case, "ms_per_frame": ms, "fps": 1e3 / ms,
                         "load_avg_1min": os.getloadavg()[0]})
            print(f"{res_name:>10} {case:>22}: {ms:7.2f} ms/frame ({1e3 / ms:6.1f} frames/s)", flush=True)
        ms = 1e3 * time_encode(_video(res, ppc, [], n_frames), n_frames)
        rows.append({"resolution": res_name, "effect": "encode_mp4v", "ms_per_frame": ms, "fps": 1e3 / ms,
                     "load_avg_1min": os.getloadavg()[0]})
        print(f"{res_name:>10} {'encode_mp4v':>22}: {ms:7.2f} ms/frame", flush=True)
    table = pd.DataFrame(rows)
    from hexbug_tracking.io.files import atomic_write

    atomic_write(outdir / "render_cost.csv", lambda tmp: table.to_csv(tmp, index=False, float_format="%.3f"))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 4.5))
    cases = list(EFFECT_CASES) + ["encode_mp4v"]
    x = np.arange(len(cases))
    for k, res_name in enumerate(RESOLUTIONS):
        sub = table[table.resolution == res_name].set_index("effect").loc[cases]
        ax.bar(x + (k - 0.5) * 0.4, sub["ms_per_frame"], width=0.4, label=res_name)
    ax.set_xticks(x, cases, rotation=45, ha="right")
    ax.set_ylabel("time per frame (ms)")
    ax.set_title("Scene rendering cost: no effects, each effect alone (includes the base frame)"
                 + (" [quick]" if quick else ""))
    ax.legend()
    fig.tight_layout()
    atomic_write(outdir / "render_cost.png", lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)
    return table


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer frames and repeats")
    parser.add_argument("-o", "--outdir", default=None, help="output folder (default benchmarks/results)")
    a = parser.parse_args()
    main(a.quick, a.outdir)
    sys.exit(0)
