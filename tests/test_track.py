"""track_video and ``hexbug track``: accuracy on rendered videos, identities, occlusion, resume, bad input.

Fast tests use a 2 x 4 ladder at 640 x 360 (same ring size in pixels as the paper-like 1280 x 720
scene); the slow ones run the issue's full scenes (2 x 12 ladder, 1280 x 720 clean, 1920 x 1080
camera-like H.264 rotated by 5 degrees, hard cases) and assert the issue's numbers.
"""

import numpy as np
import pandas as pd
import pytest
from _scenes import blur_difference, ladder_video, write_folder, write_h264, write_video

from hexbug_tracking.io.tracks import read_tracks, tracks_metadata
from hexbug_tracking.io.video import ArraySource, TruncatedVideoError
from hexbug_tracking.track import PREFETCH_BYTES, _prefetch_depth, track_video
from modelfit.cli import main as hexbug

SMALL = dict(width=2, length=4, resolution=(640, 360))


def _arrays(table, n_frames, n_nodes):
    assert len(table) == n_frames * n_nodes
    t = table.sort_values(["frame", "node"])
    return (t["x"].to_numpy().reshape(n_frames, n_nodes), t["y"].to_numpy().reshape(n_frames, n_nodes),
            t["theta"].to_numpy().reshape(n_frames, n_nodes))


def _scores(table, pos, theta, vis=None):
    T, N = theta.shape
    x, y, th = _arrays(table, T, N)
    vis = np.ones((T, N), bool) if vis is None else vis
    err = np.hypot(x - pos[..., 0], y - pos[..., 1])
    dth = np.angle(np.exp(1j * (th - theta)))
    # identity: every found node is nearer its own truth than any other node's
    d_all = np.hypot(x[..., None] - pos[:, None, :, 0], y[..., None] - pos[:, None, :, 1])
    found = np.isfinite(x)
    swaps = int(np.sum(found & (np.nanargmin(np.where(found[..., None], d_all, np.inf), axis=2) != np.arange(N))))
    return {"rmse": float(np.sqrt(np.mean(err[found] ** 2))), "theta_rmse_deg": float(np.degrees(np.sqrt(np.mean(dth[found] ** 2)))),
            "flips": int(np.sum(np.abs(dth[found]) > np.pi / 2)), "swaps": swaps,
            "missed": int(np.sum(vis & ~found)), "invented": int(np.sum(~vis & found))}


def test_clean_small_video_in_memory():
    frames, pos, theta, vis = ladder_video(n_frames=10, seed=11, **SMALL)
    table = track_video(ArraySource(frames, fps=25.0), width=2, length=4, progress=False)
    s = _scores(table, pos, theta)
    assert s["rmse"] < 0.02 and s["theta_rmse_deg"] < 0.5
    assert s["flips"] == 0 and s["swaps"] == 0 and s["missed"] == 0
    a = tracks_metadata(table)
    assert a.fps == 25.0 and (a.structure.width, a.structure.length) == (2, 4) and a.units == "px"
    assert a.producer == "hexbug track" and a.parameters["ring_model"]["r_out"] > 0
    assert a.summary["frames"] == 10 and a.summary["found_per_frame_min"] == 8 and a.summary["gaps"] == 0
    np.testing.assert_allclose(table["time"].to_numpy()[::8], np.arange(10) / 25.0)
    np.testing.assert_allclose(np.array(a.summary["first_frame_positions"]), pos[0], atol=0.05)
    assert list(table.columns[:8]) == ["frame", "time", "node", "row", "col", "x", "y", "theta"]


def test_prefetch_depth_bounds_the_memory_of_waiting_frames():
    assert _prefetch_depth((1080, 1920)) == PREFETCH_BYTES // (3 * 1080 * 1920) == 43
    assert _prefetch_depth((4320, 7680)) == 8  # 8K: never fewer than 8 frames
    assert _prefetch_depth((120, 160)) == 64  # tiny frames: never more than 64


def test_camera_like_rotated_mp4(tmp_path):
    eff = [{"type": "gaussian_blur", "sigma_px": 0.8}, {"type": "illumination_gradient", "strength": 0.3},
           {"type": "sensor_noise", "sigma": 3.0}]
    frames, pos, theta, vis = ladder_video(n_frames=10, seed=12, rotation_deg=5.0, effects=eff, **SMALL)
    path = write_video(frames, tmp_path / "v.avi", codec="FFV1")
    table = track_video(path, width=2, length=4, progress=False)
    s = _scores(table, pos, theta)
    assert s["rmse"] < 0.05 and s["theta_rmse_deg"] < 1.0 and s["flips"] == 0 and s["swaps"] == 0
    assert tracks_metadata(table).summary["lattice_angle_deg"] == pytest.approx(5.0, abs=1.0)


def test_occluded_node_nan_then_reacquired():
    eff = [{"type": "occlusion", "node": 5, "start_frame": 4, "n_frames": 12}]
    frames, pos, theta, vis = ladder_video(n_frames=22, seed=13, amplitude_px=3.0, effects=eff, **SMALL)
    table = track_video(frames, width=2, length=4, progress=False)
    s = _scores(table, pos, theta, vis)
    assert s["invented"] == 0 and s["missed"] == 0 and s["swaps"] == 0 and s["flips"] == 0
    x, y, th = _arrays(table, 22, 8)
    assert np.isnan(x[4:16, 5]).all() and np.isfinite(x[16:, 5]).all()
    assert s["rmse"] < 0.05
    summary = tracks_metadata(table).summary
    assert summary["gaps"] == 1 and summary["longest_gap"] == 12


def test_missing_marker_continuity():
    # no marker drawn at all: head/tail from the body offset on frame 0, then continuity
    frames, pos, theta, vis = ladder_video(n_frames=8, seed=14, appearance={"marker_radius_cm": 0.0}, **SMALL)
    table = track_video(frames, width=2, length=4, progress=False)
    s = _scores(table, pos, theta)
    assert s["flips"] == 0 and s["theta_rmse_deg"] < 1.0


def test_resume_does_not_redo_finished_chunks(tmp_path):
    frames, pos, theta, vis = ladder_video(n_frames=14, seed=15, **SMALL)
    full = track_video(frames, width=2, length=4, progress=False)

    class Interrupt(ArraySource):
        calls: list = []

        def __init__(self, frames, stop_at=None):
            super().__init__(frames)
            self.stop_at = stop_at

        def get_frame(self, i):
            if self.stop_at is not None and i == self.stop_at:
                raise KeyboardInterrupt
            Interrupt.calls.append(i)
            return super().get_frame(i)

    resume = tmp_path / "out.partial"
    with pytest.raises(KeyboardInterrupt):
        track_video(Interrupt(frames, stop_at=11), width=2, length=4, chunk=5, resume_dir=resume, progress=False)
    assert sorted(p.name for p in resume.glob("chunk_*.parquet")) == ["chunk_000000000.parquet",
                                                                       "chunk_000000005.parquet"]
    Interrupt.calls = []
    again = track_video(Interrupt(frames), width=2, length=4, chunk=5, resume_dir=resume, progress=False)
    assert min(Interrupt.calls) == 10  # frames 0..9 were not read (nor tracked) again
    pd.testing.assert_frame_equal(again.reset_index(drop=True), full.reset_index(drop=True), check_exact=False,
                                  atol=1e-9)
    assert not resume.exists()


def test_resume_refuses_other_options(tmp_path):
    frames, pos, theta, vis = ladder_video(n_frames=6, seed=15, **SMALL)

    class Stop(ArraySource):
        def get_frame(self, i):
            if i == 5:
                raise KeyboardInterrupt
            return super().get_frame(i)

    with pytest.raises(KeyboardInterrupt):
        track_video(Stop(frames), width=2, length=4, chunk=2, resume_dir=tmp_path / "p", progress=False)
    with pytest.raises(Exception, match="other options"):
        track_video(frames, width=2, length=4, chunk=3, resume_dir=tmp_path / "p", progress=False)


def test_first_last_and_black_start():
    frames, pos, theta, vis = ladder_video(n_frames=8, seed=16, **SMALL)
    frames[:2] = 0
    table = track_video(frames, width=2, length=4, progress=False, first=1, last=6)
    assert sorted(table["frame"].unique()) == [1, 2, 3, 4, 5, 6]
    x, y, th = _arrays(table, 6, 8)
    assert np.isnan(x[0]).all() and np.isfinite(x[1:]).all()


# ----------------------------------------------------------------------------- the command

def _run(capsys, *argv):
    code = hexbug(["track", *map(str, argv)])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def small_video(tmp_path_factory):
    frames, pos, theta, vis = ladder_video(n_frames=6, seed=17, **SMALL)
    d = tmp_path_factory.mktemp("v")
    return write_video(frames, d / "v.mkv", codec="FFV1"), frames, pos, theta


def test_cli_writes_tracks_and_annotation(tmp_path, capsys, small_video):
    path, frames, pos, theta = small_video
    out = tmp_path / "t.csv"
    code, stdout, err = _run(capsys, path, "--width", 2, "--length", 4, "-o", out, "--annotate", tmp_path / "ann")
    assert code == 0, err
    assert "tracked 6 frames x 8 nodes" in stdout
    table = read_tracks(out)
    assert _scores(table, pos, theta)["rmse"] < 0.02
    assert tracks_metadata(table).structure.width == 2 and tracks_metadata(table).source == str(path)
    assert len(list((tmp_path / "ann").glob("frame_*.png"))) == 6
    code, _, err = _run(capsys, path, "--width", 2, "--length", 4, "-o", tmp_path / "t.parquet", "--annotate",
                        tmp_path / "ann.mp4", "--quiet")
    assert code == 0 and (tmp_path / "ann.mp4").stat().st_size > 0


def _assert_bad(capsys, tmp_path, argv, pattern):
    out = tmp_path / "out.parquet"
    code, stdout, err = _run(capsys, *argv, "-o", out)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hexbug track: error:"), err
    import re

    assert re.search(pattern, lines[0]), lines[0]
    assert not out.exists() and not (tmp_path / "out.parquet.partial").exists()
    return lines[0]


def test_cli_missing_file(tmp_path, capsys):
    _assert_bad(capsys, tmp_path, [tmp_path / "none.mp4", "--width", 2, "--length", 4], "no such file")


def test_cli_not_a_video(tmp_path, capsys):
    p = tmp_path / "x.mp4"
    p.write_text("hello")
    _assert_bad(capsys, tmp_path, [p, "--width", 2, "--length", 4], "not a video")


def test_cli_zero_frames(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    _assert_bad(capsys, tmp_path, [tmp_path / "empty", "--width", 2, "--length", 4], "zero frames")


def test_cli_wrong_ring_count_says_where(tmp_path, capsys, small_video):
    path = small_video[0]
    line = _assert_bad(capsys, tmp_path, [path, "--width", 2, "--length", 5],
                       r"found 8 rings, expected W x L = 2 x 5 = 10; rings at \(\d+, \d+\)")
    assert "--width/--length" in line


def test_cli_all_black(tmp_path, capsys):
    folder = write_folder(np.zeros((4, 120, 160, 3), np.uint8), tmp_path / "black")
    _assert_bad(capsys, tmp_path, [folder, "--width", 2, "--length", 4], "all black")


def test_cli_bad_options(tmp_path, capsys, small_video):
    path = small_video[0]
    _assert_bad(capsys, tmp_path, [path, "--width", 0, "--length", 4], "--width must be a positive")
    _assert_bad(capsys, tmp_path, [path, "--width", 2, "--length", 4, "--roi", "1,2,3"], "--roi")
    _assert_bad(capsys, tmp_path, [path, "--width", 2, "--length", 4, "--first", 99], "--first 99")
    _assert_bad(capsys, tmp_path, [path, "--width", 2, "--length", 4, "--marker-color", "plaid"], "marker colour")
    _assert_bad(capsys, tmp_path, [path, "--width", 2, "--length", 4, "--rays", 8], "--rays must be at least 16")


def test_cli_truncated_keeps_readable_frames(tmp_path, capsys):
    frames, pos, theta, vis = ladder_video(n_frames=12, seed=18, **SMALL)
    path = write_video(frames, tmp_path / "v.mkv", codec="FFV1")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    out = tmp_path / "t.parquet"
    code, stdout, err = _run(capsys, path, "--width", 2, "--length", 4, "-o", out)
    assert code == 2
    line = err.strip()
    assert "\n" not in line and "truncated: stopped at frame" in line and "readable frames were written" in line
    table = read_tracks(out)
    k = int(line.split("stopped at frame ")[1].split()[0])
    assert sorted(table["frame"].unique()) == list(range(k))
    assert _scores(table, pos[:k], theta[:k])["rmse"] < 0.02


def test_truncated_raises_with_partial(tmp_path):
    frames, pos, theta, vis = ladder_video(n_frames=12, seed=18, **SMALL)
    path = write_video(frames, tmp_path / "v.mkv", codec="FFV1")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(TruncatedVideoError) as info:
        track_video(path, width=2, length=4, progress=False)
    assert info.value.partial["frame"].nunique() == info.value.frames_read


# ----------------------------------------------------------------------------- the scenes (slow)

FULL = dict(width=2, length=12)


@pytest.mark.slow
@pytest.mark.parametrize("seed,contrast,px_per_cm,res", [(0, "light_on_dark", 10.0, (1280, 720)),
                                                         (1, "dark_on_light", 10.0, (1280, 720)),
                                                         (2, "light_on_dark", 9.0, (1280, 720))])
def test_clean_1280x720(seed, contrast, px_per_cm, res):
    frames, pos, theta, vis = ladder_video(n_frames=40, seed=seed, contrast=contrast, px_per_cm=px_per_cm,
                                           resolution=res, amplitude_px=6.0, **FULL)
    table = track_video(frames, width=2, length=12, progress=False)
    s = _scores(table, pos, theta)
    assert s["rmse"] <= 0.02 and s["theta_rmse_deg"] <= 0.5
    assert s["missed"] == 0 and s["swaps"] == 0 and s["flips"] == 0


@pytest.mark.slow
@pytest.mark.parametrize("seed", [3, 4])
def test_camera_like_1920x1080_h264(tmp_path, seed):
    eff = [{"type": "gaussian_blur", "sigma_px": 1.0}, {"type": "illumination_gradient", "strength": 0.3},
           {"type": "sensor_noise", "sigma": 3.0}]
    frames, pos, theta, vis = ladder_video(n_frames=40, seed=seed, rotation_deg=5.0, px_per_cm=15.0,
                                           resolution=(1920, 1080), effects=eff, **FULL)
    path = write_h264(frames, tmp_path / "v.mp4", crf=18)
    table = track_video(path, width=2, length=12, progress=False)
    s = _scores(table, pos, theta)
    assert s["rmse"] <= 0.05 and s["theta_rmse_deg"] <= 1.0 and s["swaps"] == 0 and s["flips"] == 0


HARD = {
    "inverted_low_contrast": dict(contrast="dark_on_light", effects=[{"type": "contrast", "gain": 0.35},
                                                                     {"type": "sensor_noise", "sigma": 3.0}]),
    "motion_blur": dict(effects=[{"type": "motion_blur", "exposure": 0.6}, {"type": "sensor_noise", "sigma": 3.0}]),
    "heavy_compression": dict(effects=[{"type": "sensor_noise", "sigma": 3.0}, {"type": "compression", "quality": 25}]),
    "occluded_dozen_frames": dict(effects=[{"type": "occlusion", "node": 7, "start_frame": 10, "n_frames": 12},
                                           {"type": "sensor_noise", "sigma": 3.0}]),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", list(HARD))
def test_hard_1280x720(case):
    kw = dict(seed=21, amplitude_px=6.0, **FULL, **HARD[case])
    frames, pos, theta, vis = ladder_video(n_frames=40, **kw)
    if case == "motion_blur":
        assert blur_difference(frames, **kw) > 20  # the frames are blurred (0 without the effect)
    table = track_video(frames, width=2, length=12, progress=False)
    s = _scores(table, pos, theta, vis)
    assert s["missed"] == 0 and s["invented"] == 0 and s["swaps"] == 0
    assert s["flips"] <= 0.001 * vis.sum()
    assert s["rmse"] <= 0.15 and s["theta_rmse_deg"] <= 3.0


def test_cli_resume_after_interruption(tmp_path, capsys):
    from hexbug_tracking.io.video import VideoFile

    frames, pos, theta, vis = ladder_video(n_frames=12, seed=19, **SMALL)
    path = write_video(frames, tmp_path / "v.mkv", codec="FFV1")
    out = tmp_path / "t.parquet"

    class Stop(VideoFile):
        def planes(self, first=0, last=None):
            for i, frame in super().planes(first, last):
                if i == 8:
                    raise KeyboardInterrupt
                yield i, frame

    with pytest.raises(KeyboardInterrupt):
        track_video(Stop(path), width=2, length=4, chunk=3, resume_dir=tmp_path / "t.parquet.partial",
                    progress=False)
    assert len(list((tmp_path / "t.parquet.partial").glob("chunk_*.parquet"))) == 2
    code, stdout, err = _run(capsys, path, "--width", 2, "--length", 4, "-o", out, "--chunk", 3, "--resume")
    assert code == 0, err
    table = read_tracks(out)
    assert sorted(table["frame"].unique()) == list(range(12))
    assert _scores(table, pos, theta)["rmse"] < 0.02
    assert not (tmp_path / "t.parquet.partial").exists()
