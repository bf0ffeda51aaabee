"""The fit on what a camera records: exposure averaging, localization noise, the tracker's own errors,
irregular clocks (modelfit.fit.noise, hexbug_tracking.arrays)."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from _fitdata import PX_PER_LA, camera_tracks, simulated_tracks

from hexbug_tracking.arrays import tracks_to_arrays
from hexbug_tracking.errors import TracksFileError
from hexbug_tracking.io.tracks import tracks_metadata, validate_tracks
from modelfit.fit.direct import fit_direct
from modelfit.fit.indirect import BELT, BOOTSTRAP, ITERATED, JACKKNIFE
from modelfit.fit.pipeline import fit_document, fit_tracks


def _bench_fit_video():
    """benchmarks/bench_fit_video.py, whose camera scenes and jobs these tests reuse."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import bench_fit_video

    return bench_fit_video


@pytest.mark.parametrize("exposure", [0.5, 1.0], ids=["half_frame_exposure", "full_frame_exposure"])
def test_exposure_averaging_biases_the_naive_d_not_the_covariance_estimate(exposure):
    """Frames averaged over the exposure shrink the angle increments (for diffusion, by 1 - exposure/3) and
    correlate neighbouring ones: the plain variance is biased low, the covariance-based estimate is not."""
    table = camera_tracks(0.05, 0.05, frames=4000, exposure=exposure, seed=2)
    exact = simulated_tracks(0.05, 0.05, frames=4000, save_every=20, seed=2, burn_frames=200)
    th, th_true = tracks_to_arrays(table).theta, tracks_to_arrays(exact).theta
    inc, inc_true = (np.angle(np.exp(1j * np.diff(a, axis=0))) for a in (th, th_true))
    # the hard case happened: increments shrunk and positively correlated
    assert np.var(inc) < (1 - 0.7 * exposure / 3) * np.var(inc_true)
    assert np.mean(inc[1:] * inc[:-1]) > 0.5 * (exposure / 6) * np.var(inc_true)
    naive, cov = fit_direct(table, noise_correction="off"), fit_direct(table)
    assert naive.D.value < (1 - 0.6 * exposure / 3) * 0.05          # biased by the blur
    assert cov.noise.estimator == "covariance" and cov.D.interval[0] <= 0.05 <= cov.D.interval[1]
    assert abs(cov.D.value / 0.05 - 1) < 0.03


def test_localization_noise_and_exposure_together():
    table = camera_tracks(0.3, 0.1, frames=3000, exposure=1.0, sigma_px=0.5, seed=4)
    cov = fit_direct(table)
    assert cov.D.interval[0] <= 0.1 <= cov.D.interval[1]
    assert cov.noise.sigma_xy == pytest.approx(0.5, rel=0.1)          # from the fastest modes' residuals
    assert cov.noise.exposure == 1.0 and "given" in cov.noise.exposure_source


def test_exposure_is_estimated_from_the_trackers_own_sigma_theta():
    """With the tracker's per-row sigma_theta in the table, the lag-1 autocovariance gives the exposure."""
    table = camera_tracks(0.05, 0.05, frames=6000, exposure=0.6, sigma_px=1.0, body_px=30.0, seed=6,
                          quality_columns=True)
    table.attrs["metadata"] = tracks_metadata(table).replace(camera=tracks_metadata(table).camera.__class__())
    fit = fit_direct(table)
    assert "tracker" in fit.noise.sigma_theta_source and "estimated" in fit.noise.exposure_source
    assert fit.noise.exposure == pytest.approx(0.6, abs=0.15)
    assert fit.noise.sigma_xy == pytest.approx(1.0) and fit.noise.sigma_theta == pytest.approx(np.sqrt(2) / 30)


def test_unknown_exposure_is_assumed_and_said_so(tmp_path):
    table = camera_tracks(0.3, 0.1, frames=2000, exposure=0.8, seed=8)
    table.attrs["metadata"] = tracks_metadata(table).replace(camera=tracks_metadata(table).camera.__class__())
    doc = fit_document(fit_tracks(table, budget=4, seed=1))
    noise = doc["noise_model"]
    assert noise["estimator"] == "covariance" and noise["exposure"] == 0.0
    assert noise["exposure_source"].startswith("assumed 0")
    assert any("more temporal smoothing than exposure 0 explains" in w for w in doc["diagnostics"]["warnings"])
    assert doc["D_interval"][0] <= 0.1 <= doc["D_interval"][1]
    assert doc["units"]["angular_diffusion"] == "rad^2/s" and doc["physical"]["D_r"]["unit"] == "rad^2/s"


def test_replicas_are_recorded_like_the_camera():
    table = camera_tracks(0.3, 0.1, frames=1500, exposure=0.5, sigma_px=0.3, seed=10)
    result = fit_tracks(table, budget=4, seed=2)
    sim = result.indirect.simulation
    assert sim["exposure"] == 0.5 and sim["exposure_samples"] >= 5
    assert sim["sigma_pos"] == pytest.approx(0.3, rel=0.2)
    assert result.indirect.interval_method == BOOTSTRAP
    doc = fit_document(result)
    assert doc["interval_method"] == BOOTSTRAP and doc["noise_model"]["exposure_source"].startswith("given")


def test_replicas_do_not_depend_on_how_many_are_simulated_together(monkeypatch):
    """Replica r is seeded by stream r whether it is simulated alone or in a batch of the simulator's
    vectorised path (and the batches stream: one in memory at a time)."""
    import modelfit.fit.indirect as indirect
    from hexbug_tracking.lattice import Ladder

    table = camera_tracks(0.3, 0.1, frames=300, exposure=0.5, sigma_px=0.3, seed=10)
    arrays, direct = tracks_to_arrays(table), fit_direct(table)
    kw = dict(spacing=10.0, pi=0.3, noise=0.1, n_replicas=5, seed=7, network=Ladder(2, 12, 1.28),
              exact_reference=False)
    batched, info = indirect.simulate_like(arrays, direct, **kw)
    batched = list(batched)
    monkeypatch.setattr(indirect, "MAX_REPLICA_BATCH", 1)
    alone, info1 = indirect.simulate_like(arrays, direct, **kw)
    assert info["replicas_per_call"] == 5 and info1["replicas_per_call"] == 1
    for a, b in zip(batched, alone, strict=True):
        np.testing.assert_array_equal(a.positions, b.positions)
        np.testing.assert_array_equal(a.theta, b.theta)


def test_interval_method_names_what_was_done():
    table = simulated_tracks(0.3, 0.1, frames=1500, save_every=20, seed=3)
    assert fit_document(fit_tracks(table, budget=0))["interval_method"] == JACKKNIFE
    assert fit_document(fit_tracks(table, budget=3, seed=1))["interval_method"] == BOOTSTRAP


def test_below_threshold_the_simulator_gives_a_finite_interval():
    """Pi = 0.3 Pi_c: the direct estimate does not resolve Pi, the confidence belt does."""
    table = simulated_tracks(0.0136, 0.01, frames=5000, save_every=20, seed=5, burn_frames=1000)
    direct = fit_direct(table)
    assert not direct.Pi                                   # the hard case: not resolved directly
    result = fit_tracks(table, budget=8, seed=3)
    assert result.indirect.interval_method == BELT
    lo, hi = result.Pi.interval
    assert result.Pi and lo <= 0.0136 <= hi and np.isfinite(hi) and hi < 2 * 2 * (0.0127 + 0.01)
    assert result.D.interval[0] <= 0.01 <= result.D.interval[1]


def _noise_free_fast_rotation():
    """The noise-free rotation far above threshold (Pi = 100 omega_1^2, model units: v0 = Pi,
    beta = kappa = 1) sampled every dt = 2.5 after 100 frames: network, modes, Pi, dt, u, theta, q."""
    from _fitdata import network

    from hexbug_tracking.lattice import normal_modes
    from modelfit.model.simulate import simulate_ladder

    net = network()
    modes = normal_modes(net)
    pi, dt = 100 * 0.012713, 2.5
    traj = simulate_ladder(net, pi=pi, noise=0.0, dt=0.01, n_steps=250 * 300, save_every=250, seed=4)
    u, theta = np.asarray(traj.u)[100:], np.asarray(traj.theta)[100:]
    return net, modes, pi, dt, u, theta, u.reshape(len(u), -1) @ modes.vectors


def test_the_turn_integrated_over_a_frame_predicts_the_fast_rotation():
    """Noise-free rotation far above threshold (41 degrees per frame rms): from the exact state at t
    and the true parameters, the turn integrated in 8 substeps (exponential midpoint) misses the
    simulated one by < 1 %; the held-polarity prediction (one step) by 20 %. Its derivative in beta
    is the finite difference's."""
    from modelfit.fit._kernels import turn_prediction

    net, modes, pi, dt, u, theta, q = _noise_free_fast_rotation()
    turn = np.angle(np.exp(1j * np.diff(theta, axis=0)))
    rms = np.sqrt(np.mean(turn ** 2))
    assert np.degrees(rms) > 30                              # the hard case: a good part of a turn per frame
    miss = {}
    for steps in (1, 8):
        pred, slope, _ = turn_prediction(q[:-1], theta[:-1], modes.vectors, modes.omega2, pi, 1.0, dt, steps)
        miss[steps] = np.sqrt(np.mean((turn - pred) ** 2)) / rms
    assert miss[8] < 0.01 < 0.1 < miss[1], miss
    shifted, _, _ = turn_prediction(q[:-1], theta[:-1], modes.vectors, modes.omega2, pi, 1.0 + 1e-6, dt, 8)
    np.testing.assert_allclose((shifted - pred) / 1e-6, slope, atol=1e-4)


def test_the_predicted_spread_of_a_frames_noise_follows_the_simulated_one():
    """Far above threshold the noise of one frame interval spreads very unequally by the frame's end (a
    polarity pushing against its spring turns away from it, one pulled along it is held): from 10 states
    of the fast rotation, 200 noisy runs of one frame each (D = 1e-5, linear response) give each node's
    variance of the end angle. The predicted spread (own-node propagation, the displacement's feedback
    left out: about twice the simulated variance) ranges over a factor > 5 as the simulated one does, follows
    it (log correlation > 0.85), and weighting by it removes most of the inefficiency of the plain
    variance (mean v^2 / mean(v)^2: 1.27 -> 1.06 when measured)."""
    from modelfit.fit._kernels import turn_prediction
    from modelfit.model.simulate import simulate_ladder

    net, modes, pi, dt, u, theta, q = _noise_free_fast_rotation()
    noise, runs = 1e-5, 200
    pick = np.arange(0, 150, 15)
    _, _, spread = turn_prediction(q[pick], theta[pick], modes.vectors, modes.omega2, pi, 1.0, dt, 16)
    simulated = []
    for s in pick:
        run = simulate_ladder(net, pi=pi, noise=noise, dt=0.01, n_steps=250, save_every=250, seed=int(s),
                              theta0=np.tile(theta[s], (runs, 1)), u0=np.tile(u[s], (runs, 1, 1)), replicas=runs)
        end = np.asarray(run.theta)[:, -1]
        simulated.append(np.angle(np.exp(1j * (end - theta[s + 1]))).var(axis=0) / (2 * noise * dt))
    v, g = np.ravel(simulated), spread.ravel()
    assert v.max() / v.min() > 5 and g.max() / g.min() > 5           # the hard case: very unequal spreads
    assert np.corrcoef(np.log(v), np.log(g))[0, 1] > 0.85
    assert 0.3 < np.median(v / g) < 0.8
    plain, weighted = np.mean(v ** 2) / np.mean(v) ** 2, np.mean((v / g) ** 2) / np.mean(v / g) ** 2
    assert weighted < 1.12 and plain > 1.18, (plain, weighted)


def test_weighting_by_the_spread_makes_the_fast_rotations_noise_estimate_precise():
    """12 exact records of the fast rotation (Pi = 100 omega_1^2, 1500 frames): the direct D's scatter
    over the seeds with the residuals weighted by their predicted spread is below 0.8x that of the
    plain residual variance (the same fit told the record is exposure-averaged, which turns the weights
    off; on an exact record it changes nothing else): 2.3 % -> 0.7 % here (the floor of a variance from
    36 000 increments: 0.75 %); on bench_fit_video's exact rotation scenes 3.3 % -> 2.3 % (20 seeds)."""
    pi, noise = 100 * 0.012713, 0.01
    weighted, plain = [], []
    for seed in range(12):
        table = simulated_tracks(pi, noise, frames=1500, save_every=250, seed=seed, burn_frames=20)
        fit_w, fit_p = fit_direct(table), fit_direct(table, exposure=0.5)
        assert fit_w.diagnostics["angle_substeps"] > 4            # the hard case: the turn integrated
        assert fit_w.diagnostics["angle_noise_weighted"] and not fit_p.diagnostics["angle_noise_weighted"]
        assert fit_w.Pi.value == pytest.approx(fit_p.Pi.value, rel=1e-12)   # 1/l_a: the plain regression
        weighted.append(fit_w.D.value)
        plain.append(fit_p.D.value)
    scatter = {name: np.std(v) / np.mean(v) for name, v in (("weighted", weighted), ("plain", plain))}
    assert scatter["weighted"] < 0.8 * scatter["plain"], scatter


def test_fast_rotation_bias_of_the_direct_estimate_is_removed_by_step_2():
    """Far above threshold (Pi = 100 omega_1^2) filmed so that the polarities turn ~0.09 of a turn
    between frames: the direct fit integrates the turn in substeps, which leaves D damped (the noise
    of an interval is partly turned back within it) and v0 a few per cent high; the iterated
    correction removes both (it moves the stiffness rate and the speed with Pi and D)."""
    pi, noise = 100 * 0.012713, 0.01
    table = simulated_tracks(pi, noise, frames=2000, save_every=250, seed=2, burn_frames=20)
    theta = table.pivot(index="frame", columns="node", values="theta").to_numpy()
    turns = np.abs(np.angle(np.exp(1j * np.diff(theta, axis=0)))).mean() / (2 * np.pi)
    assert turns > 0.08                                     # the hard case: fast rotation between frames
    result = fit_tracks(table, budget=12, seed=1)
    assert result.direct.diagnostics["angle_substeps"] > 4
    assert 0.5 * noise < result.direct.D.value < 0.85 * noise  # ... and the direct estimate biased
    assert result.direct.physical["v0"].value > 1.015 * pi  # (model units: v0 = Pi, kappa = 1)
    assert result.indirect.interval_method == ITERATED
    for est, truth in ((result.Pi, pi), (result.D, noise)):
        assert est.interval[0] <= truth <= est.interval[1], (est, truth)
        assert abs(est.value / truth - 1) < 0.1
    nuisance = result.indirect.bias
    assert nuisance["v0"]["value"] == pytest.approx(pi, rel=0.005)
    assert nuisance["kappa"]["value"] == pytest.approx(1.0, rel=0.01)


def test_fast_rotation_averaged_over_the_exposure_is_fitted():
    """The rotation of bench_fit_video (36 degrees per frame) recorded as an ideal camera would, each
    frame the average of the motion over an exposure of half the frame interval (positions, and the
    circular mean of the polarities), with no tracking error: the fit covers Pi and D. The
    held-polarity angle regression missed here (D -53 % in the median of 20 seeds, intervals up to
    250x wide); the turn integrated over the frame recovers it."""
    from modelfit.scenes.recording import scene_video
    from modelfit.scenes.scene import parse_scene

    scene = parse_scene(_bench_fit_video().scene_of("rotation", 0.5, 3, 1500), source="rotation e=0.5")
    video, motion = scene_video(scene)
    truth = video.truth().sort_values(["frame", "node"]).reset_index(drop=True)
    mean_theta = np.angle(np.exp(1j * motion.sub_theta).mean(axis=1))
    blur = np.angle(np.exp(1j * (mean_theta - motion.theta)))
    assert np.degrees(np.sqrt(np.mean(blur ** 2))) > 2.0     # the hard case: the exposure moves the angles
    turns = np.degrees(np.abs(np.angle(np.exp(1j * np.diff(motion.theta, axis=0)))))
    assert np.median(turns) > 25.0                           # ... of polarities turning fast
    # the scene's camera is not rotated: the model's axes are the image's, 1 l_a = px_per_la pixels
    px_per_la = scene.camera["px_per_cm"] * scene.structure["self_alignment_length_cm"]
    shift = (motion.sub_u.mean(axis=1) - motion.u) * px_per_la
    table = truth[["frame", "node", "time", "x", "y", "theta"]].copy()
    table["x"] = truth["x"].to_numpy() + shift[..., 0].ravel()
    table["y"] = truth["y"].to_numpy() + shift[..., 1].ravel()
    table["theta"] = np.angle(np.exp(1j * (truth["theta"].to_numpy() + blur.ravel())))
    meta = tracks_metadata(truth)
    table.attrs = {"metadata": meta.replace(camera=dataclasses.replace(meta.camera, exposure=0.5))}
    result = fit_tracks(table, budget=8, seed=3)
    assert result.direct.noise.exposure == 0.5
    for est, truth_value in ((result.Pi, scene.dynamics["Pi"]), (result.D, scene.dynamics["D"])):
        assert est.interval[0] <= truth_value <= est.interval[1], (est, truth_value)
        assert abs(est.value / truth_value - 1) < 0.15


# ----------------------------------------------------------------------------- real clocks

def _regular(frames=1200):
    return simulated_tracks(0.3, 0.1, frames=frames, save_every=20, seed=11, px_per_la=PX_PER_LA)


def test_dropped_frames_are_gaps_not_a_regular_interval():
    table = _regular()
    meta = tracks_metadata(table)
    dropped = table[~table["frame"].isin([300, 301, 302, 700])].copy()
    dropped["frame"] = dropped.groupby("frame", sort=True).ngroup()        # the decoder numbers frames as it reads
    dropped = validate_tracks(dropped, metadata=meta)
    arrays = tracks_to_arrays(dropped)
    assert arrays.clock["dropped"] == 4 and not arrays.clock["regular"] and len(arrays.frames) == 1200
    assert not arrays.present[[300, 301, 302, 700]].any() and arrays.present[[299, 303, 699, 701]].all()
    fit = fit_direct(dropped)
    assert any("irregular clock: 4 dropped" in w for w in fit.diagnostics["warnings"])
    ref = fit_direct(table)
    assert fit.D.value == pytest.approx(ref.D.value, rel=0.02)            # the interval is not stretched
    # treated as a regular interval, the frames after a drop would be a frame late: a different D
    naive = validate_tracks(dropped.assign(time=dropped["frame"] / meta.fps), metadata=meta)
    assert tracks_to_arrays(naive).clock["regular"]


def test_repeated_time_stamps_and_duplicated_images_are_kept_once():
    table = _regular(400)
    meta = tracks_metadata(table)
    later = table.assign(frame=table["frame"] + (table["frame"] > 100))
    rows = table[table["frame"] == 100].assign(frame=101)                 # frame 101 has frame 100's time
    again = validate_tracks(pd.concat([later, rows]), metadata=meta)
    arrays = tracks_to_arrays(again)
    assert arrays.clock["repeated_time"] == 1 and len(arrays.frames) == 400 and arrays.clock["dropped"] == 0
    dup = table.copy()
    for c in ("x", "y", "theta"):                                          # frame 201 repeats frame 200
        dup.loc[dup["frame"] == 201, c] = dup.loc[dup["frame"] == 200, c].to_numpy()
    dup.attrs["metadata"] = meta.replace(producer="hexbug track")
    arrays = tracks_to_arrays(dup)
    assert arrays.clock["duplicated_image"] == 1 and not arrays.present[201]
    dup.attrs["metadata"] = meta                                           # the simulator's: an exact record
    assert "duplicated_image" not in tracks_to_arrays(dup).clock          # may stand still


def test_time_stamps_off_the_clock_are_a_one_line_error(tmp_path):
    table = _regular(200)
    table.loc[table["frame"] == 50, "time"] += 0.4 / tracks_metadata(table).fps
    with pytest.raises(TracksFileError, match="off the clock"):
        tracks_to_arrays(validate_tracks(table, metadata=tracks_metadata(table)))
    path = tmp_path / "t.csv"
    table.to_csv(path, index=False)
    out = subprocess.run([sys.executable, "-m", "modelfit.cli", "fit", str(path), "-o", str(tmp_path / "f.json")],
                         capture_output=True, text=True)
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1


def test_a_video_that_drops_frames_is_tracked_on_its_own_clock(tmp_path):
    """FFmpeg drops two frames; the tracker keeps the container's time stamps and the gap is seen."""
    import imageio_ffmpeg

    from _scenes import ladder_video
    from hexbug_tracking.track import track_video

    frames, pos, theta, vis = ladder_video(n_frames=20, width=2, length=4, resolution=(480, 200), px_per_cm=4.0,
                                           seed=3)
    path = tmp_path / "drop.mp4"
    cmd = [imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "bgr24",
           "-s", "480x200", "-r", "30", "-i", "-", "-vf", "select='not(eq(n\\,7)+eq(n\\,8))'", "-fps_mode", "vfr",
           "-c:v", "libx264", "-crf", "12", "-pix_fmt", "yuv420p", str(path)]
    subprocess.run(cmd, input=b"".join(f.tobytes() for f in frames), check=True)
    table = track_video(path, width=2, length=4, progress=False)
    assert tracks_metadata(table).fps == pytest.approx(30.0, rel=1e-3)
    arrays = tracks_to_arrays(table)
    assert arrays.clock["dropped"] == 2 and len(arrays.frames) == 20 and not arrays.present[[7, 8]].any()
    err = np.hypot(arrays.positions[..., 0] - pos[..., 0], arrays.positions[..., 1] - pos[..., 1])
    assert np.nanmax(err) < 0.5                                           # every frame where it belongs


def test_exposure_options_are_checked_once_and_stored(tmp_path):
    from _scenes import ladder_video
    from hexbug_tracking.io.tracks import write_tracks
    from hexbug_tracking.io.video import ArraySource
    from hexbug_tracking.track import track_video

    frames = ladder_video(n_frames=4, width=2, length=4, resolution=(480, 200), px_per_cm=4.0, seed=1)[0]
    tracked = track_video(ArraySource(frames), width=2, length=4, exposure=0.4, progress=False)
    assert tracks_metadata(tracked).camera.exposure == 0.4
    table = simulated_tracks(0.3, 0.1, frames=300, save_every=20, seed=1)
    path = tmp_path / "t.parquet"
    write_tracks(table, path)
    out = subprocess.run([sys.executable, "-m", "modelfit.cli", "fit", str(path), "--exposure", "2", "-o",
                          str(tmp_path / "f.json")], capture_output=True, text=True)
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1 and "exposure" in out.stderr
    assert not (tmp_path / "f.json").exists()
    assert json.loads(json.dumps(fit_document(fit_tracks(table, budget=0, exposure=0.5))["noise_model"]))[
        "exposure"] == 0.5


def _tracked_scene(regime, exposure, seed, frames):
    """One of bench_fit_video's camera scenes rendered and tracked with ``hexbug track``: (tracks, truth).
    A node or two may be warned of as uncertain head/tail, rightly; the warning is not the test's."""
    scene_of = _bench_fit_video().scene_of

    from hexbug_tracking.io.tracks import read_tracks
    from hexbug_tracking.track import track_video
    from modelfit.scenes.recording import make_scene
    from modelfit.scenes.scene import parse_scene

    with tempfile.TemporaryDirectory() as tmp:
        scene = parse_scene(scene_of(regime, exposure, seed, frames), source="test")
        paths = make_scene(scene, tmp, progress=False)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            tracks = track_video(paths["video"], width=2, length=12, exposure=exposure, progress=False)
        return tracks, read_tracks(paths["truth"])


def _increment_covariances(n, d_dt, sigma2, exposure, error_lags):
    """Covariance (n, n) of n angle increments of a diffusing angle filmed with blur and white noise
    (the module docstring of modelfit.fit.noise), and its derivatives in D_r dt and in the error's
    autocovariances c_0 .. c_K (the increments are the differences of n + 1 errors)."""
    from modelfit.fit.noise import blur_coefficient

    r = blur_coefficient(exposure)
    dd = 2 * (1 - 2 * r) * np.eye(n) + 2 * r * (np.eye(n, k=1) + np.eye(n, k=-1))
    diff = np.eye(n, n + 1, k=1) - np.eye(n, n + 1)
    lag = [np.eye(n + 1)] + [np.eye(n + 1, k=k) + np.eye(n + 1, k=-k) for k in range(1, error_lags + 1)]
    return d_dt * dd + sigma2 * diff @ diff.T, [dd] + [diff @ e @ diff.T for e in lag]


@pytest.mark.parametrize("noise_ratio, exposure, error_lags", [(0.3, 0.0, 0), (2.6, 0.0, 0), (2.6, 0.5, 0),
                                                               (10.0, 1.0, 0), (0.0, 0.0, 3), (0.01, 0.5, 3)])
def test_the_noise_bound_is_the_fisher_information_of_the_increments(noise_ratio, exposure, error_lags):
    """The Whittle bound against the exact Gaussian Fisher matrix of 800 increments (dense covariance,
    the error's variance and autocovariances to ``error_lags`` free, or the noise known), the plain
    reference; and the closed form sqrt(3 + 2 K) of the long-run variance without noise."""
    from modelfit.fit.noise import noise_precision_bound

    n, d_dt = 800, 1.0
    cov, derivatives = _increment_covariances(n, d_dt, noise_ratio * d_dt, exposure, error_lags)
    scores = [np.linalg.solve(cov, d) for d in derivatives]
    fisher = 0.5 * np.array([[np.sum(a * b.T) for b in scores] for a in scores])
    exact = n / (2 * d_dt ** 2)  # the exact records' information: the variance of n independent increments
    unknown = np.sqrt(exact * np.linalg.inv(fisher)[0, 0])
    assert noise_precision_bound(noise_ratio, exposure, error_lags=error_lags) == pytest.approx(unknown, rel=5e-3)
    if error_lags == 0:
        known = np.sqrt(exact / fisher[0, 0])
        assert noise_precision_bound(noise_ratio, exposure, sigma_known=True) == pytest.approx(known, rel=5e-3)
        assert unknown > known > 1.05
    else:
        assert unknown > 2.9  # issue 13's goal, 1.2x the exact records' error, is out of reach
    if noise_ratio == 0 and exposure == 0:
        assert unknown == pytest.approx(np.sqrt(3 + 2 * error_lags), rel=5e-3)


def test_a_maximum_likelihood_estimate_reaches_the_noise_bound():
    """Over 300 seeds of 2000 increments (diffusion, blur 0.5, white noise of 2.6 frames' diffusion),
    the Whittle maximum-likelihood D with the noise free scatters as the bound says, and more than
    1.2x the exact records' variance estimate of the same seeds: the bound is reached, not only a
    floor."""
    from scipy.optimize import minimize

    from modelfit.fit.noise import blur_coefficient, noise_precision_bound

    rng = np.random.default_rng(3)
    n, d_dt, ratio, exposure = 2000, 1.0, 2.6, 0.5
    r = blur_coefficient(exposure)
    w = 2 * np.pi * np.arange(1, n // 2) / n
    exact_d, camera_d = [], []
    for _ in range(300):
        # the angle on a fine clock, averaged over the central half of each frame interval, plus noise
        sub = 20
        fine = np.cumsum(rng.normal(0, np.sqrt(2 * d_dt / sub), (n + 2) * sub))
        instants = fine[sub // 2::sub][:n + 1]
        k0 = sub // 2 - int(exposure * sub) // 2
        frames = fine[:(n + 1) * sub].reshape(n + 1, sub)[:, k0:k0 + int(exposure * sub)].mean(axis=1)
        frames = frames + rng.normal(0, np.sqrt(ratio * d_dt), n + 1)
        exact_d.append(np.mean(np.diff(instants) ** 2) / 2)
        periodogram = np.abs(np.fft.fft(np.diff(frames))[1:n // 2]) ** 2 / n

        def whittle(p):
            s = 2 * np.exp(p[0]) * (1 - 2 * r + 2 * r * np.cos(w)) + 2 * np.exp(p[1]) * (1 - np.cos(w))
            return np.sum(np.log(s) + periodogram / s)

        camera_d.append(np.exp(minimize(whittle, [0.0, np.log(ratio)], method="Nelder-Mead").x[0]))
    exact_sd, camera_sd = np.std(exact_d), np.std(camera_d)
    assert exact_sd == pytest.approx(np.sqrt(2 / n), rel=0.15)
    assert abs(np.mean(camera_d) - d_dt) < 3 * camera_sd / np.sqrt(300)
    bound = noise_precision_bound(ratio, exposure)
    assert camera_sd / exact_sd == pytest.approx(bound, rel=0.15)
    assert camera_sd / exact_sd > 1.2


def test_the_codecs_lag_of_tracked_angles_does_not_bias_d():
    """H.264's inter-frame prediction makes tracked angles lag the truth and their errors correlate over
    several frames (bench_fit_video's camera scene, exposure 0): the increments shrink by ~5 %, which a
    lag-1 noise correction leaves as a -3 % bias of D; the long-run variance of the residuals (lags up
    to ANGLE_LAGS) is unbiased for any such stationary error, and its interval covers the truth."""
    for seed in (0, 1):
        tracks, truth = _tracked_scene("nica", 0.0, seed, 1500)
        th, th_true = tracks_to_arrays(tracks).theta, tracks_to_arrays(truth).theta
        inc, inc_true = (np.angle(np.exp(1j * np.diff(a, axis=0))) for a in (th, th_true))
        assert np.sum(inc * inc_true) / np.sum(inc_true ** 2) < 0.97     # the hard case: the codec's lag
        fit = fit_direct(tracks)
        assert fit.noise.estimator == "covariance"
        assert fit.D.interval[0] <= 0.01 <= fit.D.interval[1] and abs(fit.D.value / 0.01 - 1) < 0.04


@pytest.mark.slow
def test_the_samples_bias_comes_from_the_codec_not_the_tracker():
    """The bundled sample's tracked angle increments were 0.985 x the true ones: the H.264 codec's
    inter-frame prediction pulls a frame's angles towards its neighbours' (the angle error anticorrelates
    with the increment into the frame); the same frames uncompressed track with a slope of 1."""
    from hexbug_tracking.io.bundled import sample_data_dir
    from hexbug_tracking.io.video import ArraySource
    from hexbug_tracking.track import track_video
    from modelfit.scenes.h264 import h264_crf, write_h264
    from modelfit.scenes.recording import scene_video
    from modelfit.scenes.scene import load_scene

    scene = load_scene(sample_data_dir() / "sample_scene.toml")
    video, _ = scene_video(scene, frames=300)
    frames = np.stack([video.get_frame(i) for i in range(len(video))])
    truth = tracks_to_arrays(video.truth()).theta

    def statistics(source):
        th = tracks_to_arrays(track_video(source, width=2, length=12, progress=False)).theta
        err = np.angle(np.exp(1j * (th - truth)))
        inc, inc_true = (np.angle(np.exp(1j * np.diff(a, axis=0))) for a in (th, truth))
        slope = float(np.sum(inc * inc_true) / np.sum(inc_true ** 2))
        return slope, float(np.corrcoef(err[1:].ravel(), inc_true.ravel())[0, 1])

    slope, corr = statistics(ArraySource(frames, fps=30.0))
    assert slope == pytest.approx(1.0, abs=2e-3) and abs(corr) < 0.05
    path = write_h264(list(frames), Path(tempfile.mkdtemp()) / "v.mp4", size=(960, 540), fps=30.0,
                      crf=h264_crf(scene.camera["quality"]))
    slope, corr = statistics(path)
    assert slope < 0.992 and corr < -0.15


@pytest.mark.slow
def test_fit_on_tracked_video_with_full_exposure_motion_blur():
    """End to end (bench_fit_video's own scene, render -> hexbug track -> hexbug fit), the noise-induced
    oscillation filmed with the shutter open the whole frame interval: the naive fit's D is biased by
    about -45 %, the camera fit's D is within 5 % and its interval covers the truth, the same seeds'
    truth tables fit D within 3 % (Pi, whose sampling error at 1500 frames is ~4 %, within 12 % for
    both)."""
    one_seed = _bench_fit_video().one_seed

    rows = [r for seed in (200, 201) for r in one_seed(("nica", 1.0, seed, 1500, 8))]
    by_fit = {name: [r for r in rows if r["fit"] == name] for name in ("camera", "naive", "truth")}
    err = {name: np.array([r["D"] / r["D_true"] - 1 for r in group]) for name, group in by_fit.items()}
    assert np.all(err["naive"] < -0.3)                     # the hard case: exposure averaging happened
    assert np.all(np.abs(err["camera"]) < 0.05) and np.all(np.abs(err["camera"]) < np.abs(err["naive"]) / 3)
    assert all(r["D_lo"] <= r["D_true"] <= r["D_hi"] for r in by_fit["camera"])
    assert np.all(np.abs(err["truth"]) < 0.03)
    for name in ("camera", "truth"):
        assert all(abs(r["Pi"] / r["Pi_true"] - 1) < 0.12 for r in by_fit[name]), [r["Pi"] for r in by_fit[name]]
    assert all(r["track_found"] > 0.99 for r in rows)


@pytest.mark.slow
def test_fast_turns_under_motion_blur_keep_their_heads():
    """bench_fit_video's collective rotation (turns of ~36 degrees per frame) filmed at exposure 0.5:
    the bodies are blurred by the turn during the shutter, and the head/tail chain, which predicts each
    turn from the ring's motion, flips under 0.15 % of the rows (0.23 % when the turns were centred on 0)."""
    tracks, truth = _tracked_scene("rotation", 0.5, 100, 1500)
    th, th_true = tracks_to_arrays(tracks).theta, tracks_to_arrays(truth).theta
    turn = np.abs(np.angle(np.exp(1j * np.diff(th_true, axis=0))))
    assert np.degrees(np.median(turn)) > 30  # the hard case: fast turns, each blurred over half of it
    assert tracks.attrs["metadata"].camera.exposure == 0.5
    err = np.abs(np.angle(np.exp(1j * (th - th_true))))
    assert np.mean(err > np.pi / 2) < 0.0015
    assert np.degrees(np.sqrt(np.mean(err[err < np.pi / 2] ** 2))) > 2.0  # the blur's axis error is there
