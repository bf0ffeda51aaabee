"""Tracking speed and accuracy: the whole pipeline vs decoding alone vs a plain trackpy pipeline.

Run:  python benchmarks/bench_track.py [--quick]
(writes benchmarks/results/track_speed.csv, track_knobs.csv, track_knobs.png, track_ring_sizes.csv and
track_structures.csv)

The video is a camera-like 1920 x 1080 recording of a W = 2, L = 12 ladder (24 nodes) with ground
truth: drawn by the scene renderer (modelfit.scenes.render) with blur, an illumination gradient, sensor
noise and a 5 degree rotation, encoded as H.264 (libx264, crf 18) when imageio-ffmpeg is installed,
else as mp4v (MPEG-4 part 2; this OpenCV build has no H.264 encoder).

Side by side, in one run on the same file:

- ``decode``: ``cv2.VideoCapture.read`` alone, frames per second (best of the runs before the tracker
  and of one run right before each timed tracker run, so both see the same machine load);
- ``hexbug``: :func:`hexbug_tracking.track.track_video`, decoding included, frames per second
  (``fps_steady`` leaves out the one-off first-frame ring search), position and polarity RMSE;
- ``decode_long``, ``hexbug_long``: the same two on a recording of :data:`LONG_FRAMES` frames (the
  bench's frames played forwards and backwards in turn), where the one-off costs weigh what they do
  on a lab's recording of minutes;
- ``trackpy``: what a user would write around trackpy, reasonably tuned (:func:`trackpy_run`):
  each grey frame convolved with a ring template (ring radii known), ``trackpy.locate`` on the
  response (diameter 11 px, minmass from frame 0), ``trackpy.link`` (memory 3), tracks assigned to
  nodes by nearest first-frame position, and the body axis from ``cv2.moments`` of the thresholded
  body inside each ring; its polarity error is axial (modulo 180 degrees: the moments do not tell
  head from tail), ours is reported both ways.

Then the accuracy-vs-time curve of the tracker's own knobs on the decoded frames in memory:
rays per ring (``n_angles``), ray-casting passes (``iterations``), reach of the rays
(``search_px``, the window a ring is looked for in) and downscaling the frames before tracking.
The 1-minute load average is recorded with each row: on a shared machine times scale with it.

Last, accuracy against ring size (outer radius 8 to 60 px, clean and camera-like frames) and on
big ladders and frames (W = 6 x L = 30 at 1080p, a 4K frame), frames in memory.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from hexbug_tracking.detect.rings import N_ANGLES
from hexbug_tracking.io.video import DECODE_THREADS

HERE = Path(__file__).resolve().parent
#: Timings are the best of this many runs (the machine is shared; the best is the least disturbed).
REPEATS = 3
#: Frames of the long recording (``hexbug_long``): 100 s at 30 frames per second.
LONG_FRAMES = 3000
sys.path.insert(0, str(HERE.parent / "tests"))


def _video(n_frames, tmp, long_frames=None):
    """The bench's recording (path, codec, true positions, true angles) and, with ``long_frames``, a
    second one that long: the same frames played forwards and backwards in turn (the motion stays
    continuous; a lab's recording of minutes, which the one-off costs weigh less on), and its truth."""
    from _scenes import ladder_video

    from modelfit.scenes.h264 import write_h264

    eff = [{"type": "gaussian_blur", "sigma_px": 1.0}, {"type": "illumination_gradient", "strength": 0.3},
           {"type": "sensor_noise", "sigma": 3.0}]
    frames, pos, theta, vis = ladder_video(n_frames=n_frames, width=2, length=12, resolution=(1920, 1080),
                                           px_per_cm=15.0, rotation_deg=5.0, effects=eff, seed=1, amplitude_px=8.0)
    size = frames.shape[2:0:-1]
    short = (write_h264(frames, Path(tmp) / "bench.mp4", size=size, fps=30.0, crf=18), "h264", pos, theta)
    if long_frames is None:
        return short
    there_and_back = np.r_[np.arange(n_frames), np.arange(n_frames - 2, 0, -1)]
    order = np.resize(there_and_back, long_frames)
    path = write_h264((frames[k] for k in order), Path(tmp) / "bench_long.mp4", size=size, fps=30.0, crf=18)
    return short, (path, "h264", pos[order], theta[order])


def _errors(x, y, th, pos, theta, axial=False):
    err = np.hypot(x - pos[..., 0], y - pos[..., 1])
    k = 2.0 if axial else 1.0
    dth = np.angle(np.exp(1j * k * (th - theta))) / k
    ok = np.isfinite(err)
    return (float(np.sqrt(np.mean(err[ok] ** 2))), float(np.degrees(np.sqrt(np.nanmean(dth[ok] ** 2)))),
            float(ok.mean()))


def decode_fps(path, repeats=REPEATS, threads=None):
    """Frames per second of ``cv2.VideoCapture.read`` alone (best of ``repeats``), with OpenCV's default
    FFmpeg threads (one per core) or ``threads``; the frame count; CPU ms per frame of that run."""
    best, cpu = 0.0, np.nan
    for _ in range(repeats):
        params = [] if threads is None else [cv2.CAP_PROP_N_THREADS, threads]
        cap = cv2.VideoCapture(str(path), cv2.CAP_FFMPEG, params)
        t0, c0 = time.perf_counter(), time.process_time()
        n = 0
        while True:
            ok, _ = cap.read()
            if not ok:
                break
            n += 1
        cap.release()
        fps = n / (time.perf_counter() - t0)
        if fps > best:
            best, cpu = fps, 1e3 * (time.process_time() - c0) / max(n, 1)
    return best, n, cpu


def pyav_decode_fps(path, threads, repeats=REPEATS):
    """Frames per second and CPU ms per frame (best of ``repeats``) of the tracker's reader decoding to
    planes alone (:meth:`~hexbug_tracking.io.video.VideoFile.planes` with ``threads`` FFmpeg threads;
    1: no threading), the file opened before the clock starts."""
    from hexbug_tracking.io.video import VideoFile

    best, cpu = 0.0, np.nan
    for _ in range(repeats):
        with VideoFile(path) as video:
            t0, c0 = time.perf_counter(), time.process_time()
            n = sum(1 for _ in video.planes(threads=threads))
            fps = n / (time.perf_counter() - t0)
            if fps > best:
                best, cpu = fps, 1e3 * (time.process_time() - c0) / max(n, 1)
    return best, cpu


def hexbug_run(path, n, **kw):
    from hexbug_tracking.track import track_video

    track_video(path, width=2, length=12, last=0, progress=False, **kw)  # warm-up (compiled kernels)
    t_init = np.inf
    for _ in range(REPEATS):  # the one-off cost: open, first-frame ring search, lattice, one frame
        t0 = time.perf_counter()
        track_video(path, width=2, length=12, last=0, progress=False, **kw)
        t_init = min(t_init, time.perf_counter() - t0)
    t_all, cpu = np.inf, np.nan
    fps_dec = 0.0
    for _ in range(REPEATS):  # decode alone right before each run: both see the same machine load
        fps_dec = max(fps_dec, decode_fps(path, repeats=1)[0])
        t0, c0 = time.perf_counter(), time.process_time()
        table = track_video(path, width=2, length=12, progress=False, **kw)
        if time.perf_counter() - t0 < t_all:
            t_all, cpu = time.perf_counter() - t0, time.process_time() - c0
    t = table.sort_values(["frame", "node"])
    shape = (n, 24)
    return (t_all, t_init, t["x"].to_numpy().reshape(shape), t["y"].to_numpy().reshape(shape),
            t["theta"].to_numpy().reshape(shape), fps_dec, 1e3 * cpu / n)


def ring_filter(r_in, r_out):
    """Zero-mean annulus template (ring wall = +, the rest of its disc = -), |sum| = 1.

    Convolving a frame with it turns each ring into one sharp peak at its centre (the springs, the
    Hexbug and an illumination gradient give little response), which is what trackpy.locate needs.
    """
    h = int(np.ceil(r_out + 4))
    yy, xx = np.mgrid[-h:h + 1, -h:h + 1]
    rr = np.hypot(xx, yy)
    k = ((rr >= r_in) & (rr <= r_out)).astype(np.float32)
    disc = rr <= h
    k[disc] -= k[disc].mean()
    k[~disc] = 0.0
    return k / np.abs(k).sum()


#: trackpy baseline settings (see ``trackpy_run``).
TRACKPY = {"diameter": 11, "link_memory": 3, "minmass_fraction": 0.5}


def trackpy_run(path, pos0, r_in, r_out, sign=1):
    """What a user would write around trackpy, reasonably tuned (settings in ``TRACKPY``).

    Each grey frame (inverted for dark rings, ``sign = -1``) is convolved with the ring template of
    :func:`ring_filter` (ring radii as given to the user: those the tracker found on frame 0), and
    ``trackpy.locate`` finds the peaks (diameter 11 px: the peak's width, separation = r_out, no
    bandpass since the template already removes the background; minmass = half the mass of the
    24th strongest peak of frame 0). ``trackpy.link`` (search range r_in, memory 3) joins them;
    tracks are assigned to nodes by their nearest first-frame true position (so identities are
    as good as they can be), and the body axis comes from ``cv2.moments`` of the thresholded body
    inside each ring (axial: the moments do not tell head from tail). A locate straight on the raw
    grey frame with diameter = ring diameter puts the features on the ring walls, 20-30 px off.
    """
    import trackpy as tp

    tp.quiet()
    kernel = ring_filter(r_in, r_out)
    cap = cv2.VideoCapture(str(path))
    feats, grays = [], []
    t0 = time.perf_counter()
    i = 0
    minmass = None
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        gray = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
        img = gray.astype(np.float32) if sign > 0 else 255.0 - gray.astype(np.float32)
        resp = np.clip(cv2.filter2D(img, -1, kernel), 0, None)
        if minmass is None:
            f0 = tp.locate(resp, TRACKPY["diameter"], separation=int(r_out), preprocess=False, engine="numba")
            minmass = TRACKPY["minmass_fraction"] * np.sort(f0["mass"].to_numpy())[-24]
        f = tp.locate(resp, TRACKPY["diameter"], separation=int(r_out), minmass=minmass, preprocess=False,
                      engine="numba")
        f["frame"] = i
        feats.append(f)
        grays.append(gray)
        i += 1
    linked = tp.link(pd.concat(feats, ignore_index=True), search_range=r_in, memory=TRACKPY["link_memory"])
    n = i
    first = linked[linked.frame == 0]
    d = np.hypot(first.x.to_numpy()[:, None] - pos0[None, :, 0], first.y.to_numpy()[:, None] - pos0[None, :, 1])
    near = d.min(axis=1) < r_in
    node_of = dict(zip(first.particle.to_numpy()[near], d.argmin(axis=1)[near]))
    x = np.full((n, 24), np.nan)
    y = np.full((n, 24), np.nan)
    th = np.full((n, 24), np.nan)
    floor = float(np.median(grays[0]))
    for row in linked.itertuples():
        node = node_of.get(row.particle)
        if node is None:
            continue
        x[row.frame, node], y[row.frame, node] = row.x, row.y
        g = grays[row.frame]
        x0, y0 = int(row.x - r_in), int(row.y - r_in)
        patch = g[y0:y0 + int(2 * r_in) + 1, x0:x0 + int(2 * r_in) + 1].astype(np.float32)
        yy, xx = np.mgrid[:patch.shape[0], :patch.shape[1]]
        inside = np.hypot(xx + x0 - row.x, yy + y0 - row.y) < r_in - 2
        mask = ((np.abs(patch - floor) > 30) & inside).astype(np.uint8)
        m = cv2.moments(mask, binaryImage=True)
        if m["m00"] > 0:
            th[row.frame, node] = 0.5 * np.arctan2(2 * m["mu11"], m["mu20"] - m["mu02"])
    return time.perf_counter() - t0, n, x, y, th


def knobs(path, pos, theta, n_frames):
    """Accuracy vs time of the tracker's knobs, frames decoded once into memory."""
    from hexbug_tracking.detect.first_frame import find_rings
    from hexbug_tracking.detect.rings import to_gray
    from hexbug_tracking.link import SiteTracker, assign_lattice
    from hexbug_tracking.io.video import open_source

    with open_source(path) as src:
        frames = [f for _, f in src.frames(0, n_frames - 1)]
    rows = []

    def run(label, knob, value, frames_, scale=1.0, n_angles=N_ANGLES, iterations=1, search_px=0.0):
        found = find_rings(frames_[0], n_expected=24)
        model = replace(found.attrs["model"], search_px=search_px)
        fit = assign_lattice(found[["x", "y"]].to_numpy(), 2, 12)
        p0 = found[["x", "y"]].to_numpy()[fit.order]
        tr = SiteTracker(p0, model, fit.spacing, n_angles=n_angles, iterations=iterations)
        grays = [to_gray(f) for f in frames_]
        tr.step(frames_[0], grays[0])  # compile / warm up
        dt = np.inf
        for _ in range(REPEATS):  # best of a few: the machine is shared
            tr = SiteTracker(p0, model, fit.spacing, n_angles=n_angles, iterations=iterations)
            xs, ys, ts = [], [], []
            t0 = time.perf_counter()
            for f, g in zip(frames_, grays):
                r = tr.step(f, g)
                xs.append(r["x"])
                ys.append(r["y"])
                ts.append(r["phi"])
            dt = min(dt, (time.perf_counter() - t0) / len(frames_))
        # the knobs' accuracy is the body axis' (head and tail are decided over the whole recording)
        axis = np.array(ts)
        th = axis + np.pi * (np.cos(axis - theta[:len(frames_)]) < 0)
        x, y = np.array(xs) / scale, np.array(ys) / scale
        # scaling maps pixel centres: x_full = (x_small + 0.5) / s - 0.5
        if scale != 1.0:
            x = (np.array(xs) + 0.5) / scale - 0.5
            y = (np.array(ys) + 0.5) / scale - 0.5
        rmse, th_rmse, found_frac = _errors(x, y, th, pos[:len(frames_)], theta[:len(frames_)])
        rows.append({"knob": knob, "value": value, "label": label, "ms_per_frame": 1e3 * dt, "rmse_px": rmse,
                     "theta_rmse_deg": th_rmse, "found": found_frac, "load_avg_1min": os.getloadavg()[0]})
        print(f"  {label:>22}: {1e3 * dt:7.2f} ms/frame  rmse {rmse:.4f} px  theta {th_rmse:.3f} deg  "
              f"found {found_frac:.3f}", flush=True)

    for n_angles in (32, 64, 96, 128, 256):
        run(f"n_angles={n_angles}", "n_angles", n_angles, frames, n_angles=n_angles)
    for it in (1, 2, 3):
        run(f"iterations={it}", "iterations", it, frames, iterations=it)
    for sp in (0.0, 8.0, 16.0):
        run(f"search_px={sp:g}", "search_px", sp, frames, search_px=sp)
    for s in (0.75, 0.5):
        small = [cv2.resize(f, None, fx=s, fy=s, interpolation=cv2.INTER_AREA) for f in frames]
        run(f"downscale={s:g}", "downscale", s, small, scale=s)
    return pd.DataFrame(rows)


def main(quick: bool = False, outdir=None) -> dict:
    """Run the benchmark; write ``track_speed.csv``, ``track_knobs.csv`` and ``track_knobs.png``."""
    from hexbug_tracking.io.files import atomic_write

    outdir = Path(outdir) if outdir is not None else HERE / "results"
    outdir.mkdir(parents=True, exist_ok=True)
    n_frames, n_long = (20, 60) if quick else (300, LONG_FRAMES)
    with tempfile.TemporaryDirectory() as tmp:
        (path, codec, pos, theta), long = _video(n_frames, tmp, n_long)
        rows = []

        def decode_row(name, fps, cpu, n):  # a decoding-only pipeline: no accuracy columns
            return {"pipeline": name, "codec": codec, "frames": n, "fps": fps, "fps_steady": fps, "rmse_px": np.nan,
                    "theta_rmse_deg": np.nan, "theta_axial_rmse_deg": np.nan, "found": np.nan,
                    "cpu_ms_per_frame": cpu, "load_avg_1min": os.getloadavg()[0]}

        def decode_and_track(path_, pos_, theta_, suffix):
            """The decode-only row and the tracker's row of one file, side by side."""
            fps_dec, n, cpu_dec = decode_fps(path_)
            t_all, t_init, x, y, th, fps_dec_inter, cpu_hexbug = hexbug_run(path_, n)
            fps_dec = max(fps_dec, fps_dec_inter)
            rows.append(decode_row("decode" + suffix, fps_dec, cpu_dec, n))
            print(f"decode ({codec}, {n} frames 1920x1080): {fps_dec:.1f} frames/s", flush=True)
            rmse, th_rmse, found = _errors(x, y, th, pos_, theta_)
            th_ax = _errors(x, y, th, pos_, theta_, axial=True)[1]
            steady = (n - 1) / max(t_all - t_init, 1e-9)
            rows.append({"pipeline": "hexbug" + suffix, "codec": codec, "frames": n, "fps": n / t_all,
                         "fps_steady": steady, "rmse_px": rmse, "theta_rmse_deg": th_rmse,
                         "theta_axial_rmse_deg": th_ax, "found": found, "cpu_ms_per_frame": cpu_hexbug,
                         "load_avg_1min": os.getloadavg()[0]})
            print(f"hexbug track ({n} frames): {n / t_all:.1f} frames/s overall ({n / t_all / fps_dec:.2f} x decode), "
                  f"{steady:.1f} steady; rmse {rmse:.4f} px, theta {th_rmse:.3f} deg", flush=True)
            return n

        n = decode_and_track(path, pos, theta, "")
        # the tracker's reader asks FFmpeg for more threads than OpenCV's default: decoding alone with
        # that setting, for an honest second ratio
        fps_dec_t, _, cpu_dec_t = decode_fps(path, threads=DECODE_THREADS)
        rows.append(decode_row(f"decode_{DECODE_THREADS}_threads", fps_dec_t, cpu_dec_t, n))
        print(f"decode with the tracker's {DECODE_THREADS} FFmpeg threads: {fps_dec_t:.1f} frames/s", flush=True)
        # the floor under the tracker: PyAV decoding to planes alone, threaded as its reader does and on one thread
        for name, threads in (("decode_pyav", DECODE_THREADS), ("decode_pyav_1_thread", 1)):
            fps_av, cpu_av = pyav_decode_fps(path, threads)
            rows.append(decode_row(name, fps_av, cpu_av, n))
            print(f"{name}: {fps_av:.1f} frames/s, {cpu_av:.2f} ms CPU per frame", flush=True)
        decode_and_track(long[0], long[2], long[3], "_long")
        from hexbug_tracking.detect.first_frame import find_rings

        with _nullcap(path) as frame0:
            model = find_rings(frame0, n_expected=24).attrs["model"]
        t_tp, n_tp, xt, yt, tht = trackpy_run(path, pos[0], model.r_in, model.r_out, model.sign)
        rmse_t, _, found_t = _errors(xt, yt, tht, pos, theta)
        th_ax_t = _errors(xt, yt, tht, pos, theta, axial=True)[1]
        rows.append({"pipeline": "trackpy", "codec": codec, "frames": n_tp, "fps": n_tp / t_tp, "fps_steady": n_tp / t_tp,
                     "rmse_px": rmse_t, "theta_rmse_deg": np.nan, "theta_axial_rmse_deg": th_ax_t, "found": found_t,
                     "load_avg_1min": os.getloadavg()[0]})
        print(f"trackpy pipeline: {n_tp / t_tp:.1f} frames/s; rmse {rmse_t:.3f} px, axial theta {th_ax_t:.2f} deg, "
              f"found {found_t:.3f}", flush=True)
        speed = pd.DataFrame(rows)
        atomic_write(outdir / "track_speed.csv", lambda tmp_: speed.to_csv(tmp_, index=False, float_format="%.5g"))
        print("knobs:", flush=True)
        knob = knobs(path, pos, theta, min(n, 30 if quick else 100))
    atomic_write(outdir / "track_knobs.csv", lambda tmp_: knob.to_csv(tmp_, index=False, float_format="%.5g"))
    _plot(knob, speed, outdir / "track_knobs.png", quick)
    print("accuracy vs ring size:", flush=True)
    sizes = ring_sizes(quick)
    atomic_write(outdir / "track_ring_sizes.csv", lambda tmp_: sizes.to_csv(tmp_, index=False, float_format="%.5g"))
    print("big ladders and frames:", flush=True)
    big = structures(quick)
    atomic_write(outdir / "track_structures.csv", lambda tmp_: big.to_csv(tmp_, index=False, float_format="%.5g"))
    return {"speed": speed, "knobs": knob, "ring_sizes": sizes, "structures": big}


#: Outer ring radii (pixels) of the accuracy-vs-ring-size curve.
RING_RADII_PX = (8, 10, 12, 16, 20, 28, 40, 60)
#: Camera-like imaging of the ring-size and structure rows.
_CAMERA = [{"type": "gaussian_blur", "sigma_px": 0.8}, {"type": "sensor_noise", "sigma": 3.0}]


def _tracked_errors(n_frames, *, width, length, resolution, px_per_cm, effects, seed=5, appearance=None,
                    ring_radius_px=None):
    """Position and polarity RMSE, fraction found and frames per second (frames in memory) of one scene."""
    from _scenes import ladder_video

    from hexbug_tracking.track import track_video

    frames, pos, theta, vis = ladder_video(n_frames=n_frames, width=width, length=length, resolution=resolution,
                                           px_per_cm=px_per_cm, effects=effects, seed=seed, appearance=appearance)
    from hexbug_tracking.errors import HexbugError

    t0 = time.perf_counter()
    # the ring size found automatically, else given (--ring-radius): the rows say which
    for search, radius in (("automatic", None), ("given radius", ring_radius_px)):
        try:
            table = track_video(frames, width=width, length=length, ring_radius_px=radius, progress=False)
            break
        except HexbugError as exc:
            if radius is None and ring_radius_px is not None:
                continue
            return {"rmse_px": np.nan, "theta_rmse_deg": np.nan, "found": 0.0, "tracking_fps": np.nan,
                    "ring_search": f"failed: {type(exc).__name__}"}
    elapsed = time.perf_counter() - t0
    t = table.sort_values(["frame", "node"])
    shape = theta.shape
    x, y, th = (t[k].to_numpy().reshape(shape) for k in ("x", "y", "theta"))
    rmse, th_rmse, found = _errors(x, y, th, pos, theta)
    return {"rmse_px": rmse, "theta_rmse_deg": th_rmse, "found": found, "tracking_fps": n_frames / elapsed,
            "ring_search": search}


def ring_sizes(quick: bool) -> pd.DataFrame:
    """Accuracy against the rings' outer radius (8 to 60 px), clean and camera-like frames (a 2 x 4 ladder)."""
    rows = []
    for r_out in RING_RADII_PX:
        ppc = r_out / 2.8  # the scene's rings: 2.5 cm inner radius, 0.3 cm wall ...
        wall_cm = 0.3
        if wall_cm * ppc < 1.2:  # ... but a wall of at least 1.2 px (the renderer draws no thinner)
            ppc = (r_out - 1.2) / 2.5
            wall_cm = 1.2 / ppc
        span = (6 * 8.5 + 6) * ppc, (2 * 8.5 + 6) * ppc  # ladder plus bars and a margin, cm -> px
        resolution = [int(2 * np.ceil(max(v, 160) / 2)) for v in span]
        for name, effects in (("clean", []), ("camera-like", _CAMERA)):
            row = _tracked_errors(6 if quick else 20, width=2, length=4, resolution=resolution, px_per_cm=ppc,
                                  effects=effects, appearance={"ring_wall_cm": wall_cm}, ring_radius_px=r_out)
            rows.append({"r_out_px": r_out, "imaging": name, "resolution": f"{resolution[0]}x{resolution[1]}", **row,
                         "load_avg_1min": os.getloadavg()[0]})
            print(f"  r_out {r_out:3d} px {name:>11}: rmse {row['rmse_px']:.4f} px  theta {row['theta_rmse_deg']:.3f} "
                  f"deg  found {row['found']:.3f} (ring size {row['ring_search']})", flush=True)
    return pd.DataFrame(rows)


def structures(quick: bool) -> pd.DataFrame:
    """Accuracy and tracking speed of big ladders and big frames (camera-like imaging, frames in memory)."""
    cases = [("W2 x L12, 1920x1080", 2, 12, (1920, 1080), 15.0), ("W6 x L30, 1920x1080", 6, 30, (1920, 1080), 6.5),
             ("W2 x L12, 3840x2160", 2, 12, (3840, 2160), 30.0)]
    rows = []
    for name, width, length, resolution, ppc in cases:
        row = _tracked_errors(4 if quick else 20, width=width, length=length, resolution=resolution, px_per_cm=ppc,
                              effects=_CAMERA)
        rows.append({"structure": name, "nodes": width * length, "r_out_px": 2.8 * ppc, **row,
                     "load_avg_1min": os.getloadavg()[0]})
        print(f"  {name}: rmse {row['rmse_px']:.4f} px  theta {row['theta_rmse_deg']:.3f} deg  found "
              f"{row['found']:.3f}  {row['tracking_fps']:.1f} frames/s", flush=True)
    return pd.DataFrame(rows)


class _nullcap:
    """Context manager yielding the first frame of a video."""

    def __init__(self, path):
        self.path = path

    def __enter__(self):
        self.cap = cv2.VideoCapture(str(self.path))
        ok, frame = self.cap.read()
        return frame

    def __exit__(self, *exc):
        self.cap.release()
        return False


def _plot(knob, speed, path, quick):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hexbug_tracking.io.files import atomic_write

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    markers = {"n_angles": "o", "iterations": "s", "search_px": "^", "downscale": "D"}
    for name, sub in knob.groupby("knob", sort=False):
        for ax, col in zip(axes, ("rmse_px", "theta_rmse_deg")):
            ax.plot(sub["ms_per_frame"], sub[col], marker=markers.get(name, "o"), label=name)
            for _, r in sub.iterrows():
                ax.annotate(f"{r['value']:g}", (r["ms_per_frame"], r[col]), textcoords="offset points",
                            xytext=(4, 4), fontsize=7)
    dec = speed.loc[speed.pipeline == "decode", "fps"].iloc[0]
    for ax, col, name in zip(axes, ("rmse_px", "theta_rmse_deg"), ("position RMSE (px)", "polarity RMSE (deg)")):
        ax.axvline(1e3 / dec, color="grey", ls="--", lw=1, label="decode time per frame")
        ax.set_xlabel("tracking time per frame, 24 nodes, 1920x1080 (ms)")
        ax.set_ylabel(name)
        ax.set_yscale("log")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"hexbug track: accuracy vs time of its knobs (defaults: n_angles={N_ANGLES}, iterations=1, "
                 "search_px=0, no downscale)" + (" [quick]" if quick else ""), fontsize=9)
    fig.tight_layout()
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer frames")
    parser.add_argument("--outdir", default=None)
    a = parser.parse_args()
    main(quick=a.quick, outdir=a.outdir)
