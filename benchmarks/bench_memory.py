"""Peak memory of ``hexbug track`` on a long 1080p H.264 video and of ``hexbug fit`` on a long recording.

Run:  python benchmarks/bench_memory.py [--quick] [--outdir DIR]
(writes DIR/memory.csv; default DIR = benchmarks/results)

Each command runs in its own Python process, through ``modelfit.cli.main`` exactly as the ``hexbug``
command would; when it is done that process reports its peak resident set (``VmHWM`` of
``/proc/self/status``; ``getrusage``'s ``ru_maxrss`` would carry over the high-water mark of this
script, the forked parent) and whether it started processes of its own (none does), and this script
records it with the wall and CPU time.
The inputs:

- ``track``: a 1920x1080 H.264 video of a W = 2 x L = 12 ladder, 3000 frames (quick: 60), drawn by
  the scene renderer (blur, illumination gradient, sensor noise, as in ``bench_track.py``). To keep
  this script's own memory small, 75 distinct frames (quick: 16) are rendered and played forwards
  and backwards (the motion stays continuous) into the encoder, which reads them one at a time;
- ``fit``: a simulated tracks table of 100 000 frames x 24 nodes (quick: 5 000) of the paper's
  ladder (Pi / omega_1^2 = 4.17, D = 1e-2, 10 steps of dt = 0.01 per frame), fitted at the default
  budget.

The issue's ceilings are 1 GB for ``track`` and 2 GB for ``fit``; the table says whether each held.
Resident memory is the machine's own measure: the shared libraries a process maps (numpy, OpenCV,
FFmpeg, numba's LLVM) count in it, about 250 MB for an empty ``hexbug`` process (row ``baseline``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))
#: The issue's ceilings, bytes.
LIMITS = {"track": 1e9, "fit": 2e9, "baseline": np.nan}

#: Run ``modelfit.cli.main(argv)`` in this process, then print its peak memory as one JSON line.
_MEASURE = """
import json, resource, sys, time
t0, c0 = time.perf_counter(), time.process_time()
if sys.argv[1:]:
    from modelfit.cli import main
    rc = main(sys.argv[1:])
else:  # the baseline: what loading the libraries of a command costs
    import cv2, numba, numpy, pandas, scipy.linalg, modelfit.cli, hexbug_tracking.track, modelfit.fit.pipeline
    rc = 0
# VmHWM, not getrusage: Linux's ru_maxrss keeps the high-water mark of the forked parent across exec
hwm = [int(ln.split()[1]) * 1024 for ln in open("/proc/self/status") if ln.startswith("VmHWM:")][0]
kids = resource.getrusage(resource.RUSAGE_CHILDREN)
print("MEMORY " + json.dumps({"rc": rc, "peak_rss_bytes": hwm, "children": kids.ru_utime + kids.ru_stime > 0,
                              "wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0}))
"""


def measure(argv: list[str]) -> dict:
    """Peak resident memory (bytes), wall and CPU seconds of ``hexbug ARGV`` in a fresh process."""
    env = {**os.environ, "MPLBACKEND": "Agg"}
    proc = subprocess.run([sys.executable, "-c", _MEASURE, *argv], capture_output=True, text=True, env=env)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("MEMORY ")]
    if proc.returncode != 0 or not lines:
        raise RuntimeError(f"hexbug {' '.join(argv)} failed ({proc.returncode}): {proc.stderr.strip()[-500:]}")
    out = json.loads(lines[-1][len("MEMORY "):])
    if out["rc"] != 0:
        raise RuntimeError(f"hexbug {' '.join(argv)} exited with {out['rc']}: {proc.stderr.strip()[-500:]}")
    return out


def _video(path: Path, n_frames: int, distinct: int = 75) -> Path:
    from _scenes import ladder_video

    from modelfit.scenes.h264 import write_h264

    eff = [{"type": "gaussian_blur", "sigma_px": 1.0}, {"type": "illumination_gradient", "strength": 0.3},
           {"type": "sensor_noise", "sigma": 3.0}]
    frames, *_ = ladder_video(n_frames=distinct, width=2, length=12, resolution=(1920, 1080), px_per_cm=15.0,
                              rotation_deg=5.0, effects=eff, seed=1, amplitude_px=8.0)
    cycle = list(range(distinct)) + list(range(distinct - 2, 0, -1))  # forwards, then backwards
    out = write_h264((frames[cycle[i % len(cycle)]] for i in range(n_frames)), path, size=(1920, 1080), fps=30.0,
                     crf=18)
    del frames
    return out


def _tracks(path: Path, n_frames: int) -> Path:
    from hexbug_tracking.io.tracks import write_tracks
    from hexbug_tracking.lattice import Ladder, normal_modes
    from modelfit.model.simulate import DEFAULT_SPACING_LA, simulate_ladder, trajectory_to_tracks

    ladder = Ladder(2, 12, spacing=DEFAULT_SPACING_LA)
    w1 = float(normal_modes(ladder, k=1).omega2[0])
    traj = simulate_ladder(ladder, pi=4.17 * w1, noise=1e-2, n_steps=10 * (n_frames - 1), save_every=10, seed=3)
    write_tracks(trajectory_to_tracks(traj, ladder), path)
    return path


def memory(quick: bool = False) -> pd.DataFrame:
    """One row per command: input size, peak resident memory, its ceiling, wall and CPU seconds."""
    rows = []
    video_frames, fit_frames, distinct = (60, 5_000, 16) if quick else (3000, 100_000, 75)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        t0 = time.perf_counter()
        video = _video(tmp / "long.mp4", video_frames, distinct)
        tracks = _tracks(tmp / "long.parquet", fit_frames)
        print(f"inputs made in {time.perf_counter() - t0:.0f} s: {video_frames} frames 1080p H.264 "
              f"({video.stat().st_size / 1e6:.0f} MB), {fit_frames} frames x 24 nodes", flush=True)
        cases = [("baseline", "libraries of a hexbug command, no work", []),
                 ("track", f"{video_frames} frames 1920x1080 H.264",
                  ["track", str(video), "--width", "2", "--length", "12", "-o", str(tmp / "tracks.parquet")]),
                 ("fit", f"{fit_frames} frames x 24 nodes, default budget",
                  ["fit", str(tracks), "-o", str(tmp / "fit")])]
        for name, what, argv in cases:
            load = os.getloadavg()[0]
            r = measure(argv)
            peak = r["peak_rss_bytes"]
            limit = LIMITS[name]
            rows.append({"command": name, "input": what, "peak_rss_MB": peak / 1e6, "started_processes": r["children"],
                         "limit_MB": limit / 1e6, "within_limit": bool(peak < limit) if np.isfinite(limit) else True,
                         "wall_s": r["wall_s"], "cpu_s": r["cpu_s"], "load_avg_1min": load})
            print(f"{name:8s} {what:45s} peak {peak / 1e6:7.0f} MB  ({r['wall_s']:.0f} s wall)", flush=True)
    return pd.DataFrame(rows)


def main(quick: bool = False, outdir=None) -> pd.DataFrame:
    """Measure; write ``memory.csv`` in ``outdir``."""
    from hexbug_tracking.io.files import atomic_write

    outdir = Path(outdir) if outdir is not None else HERE / "results"
    outdir.mkdir(parents=True, exist_ok=True)
    table = memory(quick)
    atomic_write(outdir / "memory.csv", lambda tmp: table.to_csv(tmp, index=False, float_format="%.5g"))
    return table


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="60 video frames and 5 000 fit frames")
    parser.add_argument("--outdir", default=None, help="output folder (default benchmarks/results)")
    a = parser.parse_args()
    main(quick=a.quick, outdir=a.outdir)
