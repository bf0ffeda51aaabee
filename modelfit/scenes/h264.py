"""H.264 video files: libx264 through the ffmpeg binary of imageio-ffmpeg, fed raw BGR frames.

The opencv-python-headless wheel has no H.264 encoder, so :func:`write_h264` runs ffmpeg (shipped,
statically built with libx264, by the ``imageio-ffmpeg`` package) as a subprocess and writes the
frames to its stdin. OpenCV's ``VideoCapture`` reads the files back (frame count and fps kept).

Choices (see also :mod:`modelfit.scenes.scene`, which maps a scene's ``[camera] quality`` to ``crf``):

- colour: BGR -> BT.601 limited-range YUV 4:2:0 with exact rounding (ffmpeg's default fast path
  darkens greys by 2-5 levels), and the stream tagged BT.601 so decoders invert the same matrix;
  at crf 0 a grey pixel 4 px or more from colour comes back within 1 level (limited-range 8-bit
  quantization: the default dark floor 32 reads 31);
- preset :data:`H264_PRESET` = ``veryfast``: at 1920 x 1080 with one thread it takes 50-120 ms a
  frame (measured on 2 busy cores), about what rendering a frame with a few effects costs, where
  ``medium`` takes 2-4 times longer for files at most ~20 % smaller (none at crf >= 30);
- determinism: one encoder thread and one filter thread (x264's output depends on its thread
  count, i.e. on the machine), bit-exact scaling and muxing (no library version in the
  container): the same frames give the same bytes for one ffmpeg build (x264 still writes its
  version in a SEI message, so another imageio-ffmpeg release may give other bytes).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from hexbug_tracking.errors import VideoError

__all__ = ["H264_PRESET", "h264_crf", "ffmpeg_exe", "h264_command", "write_h264"]

#: x264 preset of the ``"h264"`` codec (see the module docstring for the choice).
H264_PRESET = "veryfast"

_CRF_ANCHORS = ((1.0, 95.0, 100.0), (51.0, 18.0, 0.0))   # quality -> crf, piecewise linear


def h264_crf(quality: int) -> int:
    """x264 constant rate factor for a scene's ``[camera] quality``.

    Piecewise linear through (quality 1, crf 51), (95, 18) and (100, 0), rounded to an integer:
    quality 95 (the default) -> 18, 81 -> 23, 50 -> 34, 15 -> 46.

    Parameters
    ----------
    quality : int
        1..100, higher is better.

    Returns
    -------
    int
        crf in 0..51 (0 is lossless in YUV 4:2:0, 51 the strongest compression).
    """
    q, crf = _CRF_ANCHORS
    return int(round(float(np.interp(float(quality), q, crf))))


def ffmpeg_exe() -> str:
    """Path of the ffmpeg binary shipped by ``imageio-ffmpeg`` (or named by ``IMAGEIO_FFMPEG_EXE``).

    Raises
    ------
    VideoError
        imageio-ffmpeg is not installed or finds no binary.
    """
    try:
        import imageio_ffmpeg

        return imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError) as exc:
        raise VideoError(f"codec 'h264' needs the ffmpeg binary of imageio-ffmpeg ({exc}); pip install "
                         "imageio-ffmpeg, or set [camera] codec = 'mp4v'") from None


# BGR -> BT.601 limited-range YUV 4:2:0 with exact rounding (the default fast path darkens greys by
# 2-5 levels), tagged as such so decoders invert the same matrix; bit-exact for repeatable bytes.
_H264_FILTER = ("scale=out_color_matrix=bt601:out_range=tv:flags=accurate_rnd+full_chroma_int+bitexact,"
                "format=yuv420p,setparams=colorspace=smpte170m:color_primaries=smpte170m:"
                "color_trc=smpte170m:range=tv")


def h264_command(exe: str, path, *, size: tuple[int, int], fps: float, crf: int,
                 preset: str | None = None) -> list[str]:
    """The ffmpeg command line that encodes raw BGR frames from stdin to an H.264 mp4 at ``path``.

    libx264 with ``-crf crf``, ``-preset preset`` (default :data:`H264_PRESET`),
    ``yuv420p``, one encoder and filter thread (x264's output depends on its thread count) and
    bit-exact muxing (no library version in the container), so the same frames give the same bytes.
    """
    w, h = size
    return [exe, "-hide_banner", "-nostats", "-loglevel", "error", "-y", "-filter_threads", "1",
            "-f", "rawvideo", "-pix_fmt", "bgr24", "-s", f"{int(w)}x{int(h)}", "-r", repr(float(fps)),
            "-i", "pipe:0", "-an", "-vf", _H264_FILTER, "-c:v", "libx264",
            "-preset", H264_PRESET if preset is None else preset, "-crf", str(int(crf)), "-pix_fmt", "yuv420p",
            "-threads", "1", "-fflags", "+bitexact", "-f", "mp4", str(path)]


_NOISE = re.compile(r"Task finished with error code|Terminating thread with return code")


def _one_line(text: str, limit: int = 300) -> str:
    """ffmpeg's message in one line: the first lines (the cause comes first), without the thread noise."""
    lines = []
    for ln in text.splitlines():
        ln = re.sub(r" @ 0x[0-9a-f]+", "", ln).strip()
        if ln and not _NOISE.search(ln) and ln not in lines:
            lines.append(ln)
    out = " / ".join(lines)
    return out if len(out) <= limit else out[:limit].rstrip() + " ..."


def write_h264(frames, path: str | os.PathLike, *, size: tuple[int, int], fps: float, crf: int,
               preset: str | None = None) -> Path:
    """Encode frames as H.264 (libx264, yuv420p) in an mp4 with the ffmpeg of imageio-ffmpeg, atomically.

    Parameters
    ----------
    frames : iterable of (H, W, 3) uint8 arrays
        BGR frames, all of ``size``.
    path : path
        The mp4 to write; the frames go to a temporary file next to it, renamed when complete.
    size : (int, int)
        ``(W, H)`` in pixels, both even.
    fps : float
        Frame rate stored in the file (frames per second).
    crf : int
        x264 constant rate factor 0..51 (see :func:`h264_crf`).
    preset : str, optional
        x264 preset; default :data:`H264_PRESET`.

    Returns
    -------
    Path

    Raises
    ------
    VideoError
        No ffmpeg binary, a frame of the wrong shape, or ffmpeg failed (with what it printed, in one line).
    """
    import subprocess
    import tempfile

    path = Path(path)
    w, h = (int(v) for v in size)
    if w % 2 or h % 2:
        raise VideoError(f"H.264 (4:2:0) needs an even frame size, got {w} x {h}; crop or pad the frames")
    exe = ffmpeg_exe()
    tmp = path.with_name(f".{path.stem}.partial{path.suffix}")
    cmd = h264_command(exe, tmp, size=(w, h), fps=fps, crf=crf, preset=preset)
    with tempfile.TemporaryFile() as log:
        proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=log)
        try:
            try:
                for i, frame in enumerate(frames):
                    frame = np.asarray(frame)
                    if frame.shape != (h, w, 3) or frame.dtype != np.uint8:
                        raise VideoError(f"frame {i} is {frame.dtype} {frame.shape}; write_h264 needs uint8 "
                                         f"({h}, {w}, 3) BGR frames")
                    proc.stdin.write(np.ascontiguousarray(frame).data)
            except BrokenPipeError:
                pass          # ffmpeg stopped reading: its exit code and message say why
            finally:
                try:
                    proc.stdin.close()
                except BrokenPipeError:
                    pass
            code = proc.wait()
            if code != 0:
                log.seek(0)
                said = _one_line(log.read().decode("utf-8", "replace")) or "no message"
                raise VideoError(f"ffmpeg could not encode {path.name} as H.264 (exit code {code}): {said}")
            os.replace(tmp, path)
        except BaseException:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            if tmp.exists():
                tmp.unlink()
            raise
    return path
