"""Frame sources: videos (mp4, avi, mkv) and image folders behind one interface, and their errors
(one line on stderr, FFmpeg's and OpenCV's own log lines included)."""

import os
import subprocess
import sys

import cv2
import numpy as np
import pytest
from _scenes import ladder_video, write_folder, write_h264, write_video

from hexbug_tracking.errors import VideoError
from hexbug_tracking.io.video import ArraySource, ImageFolder, TruncatedVideoError, VideoFile, open_source


@pytest.fixture(scope="module")
def frames():
    return ladder_video(n_frames=12, width=2, length=4, resolution=(640, 360))[0]


@pytest.mark.parametrize("ext", ["png", "tif"])
def test_image_folder_lossless(tmp_path, frames, ext):
    folder = write_folder(frames, tmp_path / "f", ext=ext)
    with open_source(folder) as src:
        assert isinstance(src, ImageFolder)
        assert len(src) == len(frames) and src.shape == (360, 640) and src.fps == 30.0
        got = np.array([f for f in src])
        np.testing.assert_array_equal(got, frames)
        np.testing.assert_array_equal(src.get_frame(7), frames[7])


def test_ffv1_mkv_lossless_and_random_access(tmp_path, frames):
    path = write_video(frames, tmp_path / "v.mkv", codec="FFV1", fps=25.0)
    with open_source(path) as src:
        assert isinstance(src, VideoFile)
        assert len(src) == 12 and src.shape == (360, 640) and src.fps == pytest.approx(25.0)
        np.testing.assert_array_equal(src.get_frame(5), frames[5])
        np.testing.assert_array_equal(src.get_frame(2), frames[2])  # backwards: re-read from the start
        got = [i for i, _ in src.frames(3, 6)]
        assert got == [3, 4, 5, 6]


@pytest.mark.parametrize("name,codec", [("v.mp4", "mp4v"), ("v.avi", "MJPG")])
def test_lossy_videos_decode_close(tmp_path, frames, name, codec):
    path = write_video(frames, tmp_path / name, codec=codec)
    with open_source(path) as src:
        got = np.array([f for f in src]).astype(float)
    assert got.shape == frames.shape
    # lossy, but the mean error is a few grey levels
    assert np.mean(np.abs(got - frames)) < 4.0


def test_planes_skip_the_deblocking_of_unreferenced_frames_only(tmp_path):
    """The tracker's reader (VideoFile.planes) decodes H.264 without the deblocking filter on the frames
    no other frame is predicted from: the I- and P-frames come out bit-identical to a full decoding, so
    nothing propagates; the B-frames that differ (the hard case: the skip did apply) differ by less
    than a grey level."""
    import av

    from hexbug_tracking.io.video import _plane

    moving = ladder_video(n_frames=40, width=2, length=4, resolution=(640, 360), amplitude_px=6.0,
                          effects=[{"type": "sensor_noise", "sigma": 3.0}])[0]
    path = write_h264(moving, tmp_path / "v.mp4", crf=23)
    with av.open(str(path)) as container:
        full = [({1: "I", 2: "P", 3: "B"}.get(int(f.pict_type), "other"), _plane(f.planes[0]).copy())
                for f in container.decode(video=0)]
    with VideoFile(path) as video:
        tracked = [np.array(frame.y) for _, frame in video.planes()]
    assert len(tracked) == len(full) == 40
    kinds = [kind for kind, _ in full]
    differ = {i: np.sqrt(np.mean((a.astype(float) - b) ** 2)) for i, (a, (_, b)) in enumerate(zip(tracked, full))
              if not np.array_equal(a, b)}
    assert differ and all(kinds[i] == "B" for i in differ), (kinds, sorted(differ))
    assert kinds.count("I") + kinds.count("P") >= 2
    assert max(differ.values()) < 1.0


def test_array_source():
    src = ArraySource(np.zeros((3, 8, 9, 3), np.uint8), fps=10)
    assert len(src) == 3 and src.shape == (8, 9) and src.fps == 10
    with pytest.raises(IndexError):
        src.get_frame(3)


def test_missing_file(tmp_path):
    with pytest.raises(VideoError, match="no such file"):
        open_source(tmp_path / "nope.mp4")


def test_not_a_video(tmp_path):
    p = tmp_path / "notes.mp4"
    p.write_text("this is not a video\n" * 100)
    with pytest.raises(VideoError, match="not a video"):
        open_source(p)


def test_zero_frames_video(tmp_path):
    p = tmp_path / "empty.avi"
    writer = cv2.VideoWriter(str(p), cv2.VideoWriter_fourcc(*"MJPG"), 30, (64, 64))
    writer.release()
    with pytest.raises(VideoError, match="zero"):
        open_source(p)


def test_zero_frames_empty_file_and_folder(tmp_path):
    (tmp_path / "e.mp4").write_bytes(b"")
    with pytest.raises(VideoError, match="zero frames"):
        open_source(tmp_path / "e.mp4")
    (tmp_path / "dir").mkdir()
    (tmp_path / "dir" / "readme.txt").write_text("x")
    with pytest.raises(VideoError, match="zero frames"):
        open_source(tmp_path / "dir")


@pytest.mark.parametrize("name,codec", [("v.mkv", "FFV1"), ("v.avi", "MJPG")])
def test_truncated_video_keeps_readable_frames(tmp_path, frames, name, codec):
    path = write_video(frames, tmp_path / name, codec=codec)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    src = open_source(path)
    seen = []
    with pytest.raises(TruncatedVideoError, match=r"truncated: stopped at frame \d+ of 12") as info:
        for i, f in src.frames():
            seen.append(i)
    assert 0 < info.value.frames_read < 12
    assert seen == list(range(info.value.frames_read))
    assert isinstance(info.value, VideoError)


def test_truncated_folder(tmp_path, frames):
    folder = write_folder(frames[:5], tmp_path / "f")
    (folder / "frame_00003.png").write_bytes(b"\x89PNG broken")
    src = open_source(folder)
    with pytest.raises(TruncatedVideoError, match="frame 3 of 5") as info:
        list(src)
    assert info.value.frames_read == 3


def test_folder_mixed_sizes(tmp_path, frames):
    folder = write_folder(frames[:2], tmp_path / "f")
    cv2.imwrite(str(folder / "frame_00002.png"), frames[0][:100, :100])
    with pytest.raises(VideoError, match="one size"):
        list(open_source(folder))


def _bad_inputs(tmp_path, frames):
    """Unreadable videos of every kind, by name; FFmpeg and OpenCV have something to say about each."""
    (tmp_path / "random.mp4").write_bytes(np.random.default_rng(0).bytes(100_000))
    (tmp_path / "text.avi").write_text("this is not a video\n" * 100)
    (tmp_path / "empty.mp4").write_bytes(b"")
    h264 = write_h264(frames, tmp_path / "full.mp4").read_bytes()
    (tmp_path / "cut_before_index.mp4").write_bytes(h264[: len(h264) * 2 // 3])
    mkv = write_video(frames, tmp_path / "full.mkv", codec="FFV1").read_bytes()
    (tmp_path / "truncated.mkv").write_bytes(mkv[: len(mkv) // 2])
    return ["random.mp4", "text.avi", "empty.mp4", "cut_before_index.mp4", "truncated.mkv", "missing.mp4"]


def test_bad_video_prints_exactly_one_line(tmp_path, frames):
    """Run in a subprocess: FFmpeg's and OpenCV's native log lines go to the process's stderr, which
    pytest's capture of Python's sys.stderr does not see."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("OPENCV_")}  # the defaults a user gets
    for name in _bad_inputs(tmp_path, frames):
        out = subprocess.run([sys.executable, "-c", "import sys; from modelfit.cli import main; sys.exit(main())",
                              "track", str(tmp_path / name), "--width", "2", "--length", "4", "-o",
                              str(tmp_path / "t.parquet"), "--quiet"],
                             capture_output=True, text=True, timeout=120, env=env)
        lines = out.stderr.splitlines()
        assert out.returncode == 2, (name, out.stderr)
        assert len(lines) == 1 and lines[0].startswith(f"hexbug track: error: {tmp_path / name}:"), (name, lines)
