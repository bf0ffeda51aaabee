"""Frame sources: video files (anything OpenCV's FFmpeg reads) and folders of images, one interface.

A source has ``len(source)`` (frames, as announced by the container or the folder), ``shape``
(height, width), ``fps``, ``get_frame(i)``, iteration from any start frame (``source.frames(first,
last)``), ``close()`` and context-manager use (pims-like). Frames are (H, W, 3) uint8 arrays in
OpenCV's BGR channel order.

Errors are :class:`~hexbug_tracking.errors.VideoError` with one-line messages: missing file, not
a video, zero frames, a truncated file (``VideoError.frames_read`` says how many frames could be
read). Frames that are all black are caught by the tracker, which reads them anyway.
"""

from __future__ import annotations

import os
from pathlib import Path

# FFmpeg's and OpenCV's own log lines ("moov atom not found", "[ WARN:0] ... can't be used to capture")
# go to the process's stderr and would come before the one-line error this module raises: FFmpeg is
# made quiet (its level is read when OpenCV first opens a file through it) and OpenCV's warnings are
# dropped, unless the user set these variables (e.g. OPENCV_FFMPEG_LOGLEVEL=32 to see FFmpeg's messages).
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")  # AV_LOG_QUIET
os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")

import cv2  # noqa: E402
import numpy as np  # noqa: E402

if os.environ["OPENCV_LOG_LEVEL"] == "ERROR":  # cv2 may have been imported before the variable was set
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)

from ..errors import VideoError

__all__ = ["FrameSource", "VideoFile", "ImageFolder", "ArraySource", "open_source", "TruncatedVideoError",
           "PlanarFrame", "IMAGE_EXTENSIONS", "DEFAULT_FOLDER_FPS"]

#: Image files an :class:`ImageFolder` reads, by extension.
IMAGE_EXTENSIONS = (".png", ".tif", ".tiff", ".jpg", ".jpeg", ".bmp")
#: Frame rate assumed for an image folder when none is given (frames per second).
DEFAULT_FOLDER_FPS = 30.0
#: FFmpeg's ``skip_loop_filter`` for the tracker's decoding (:meth:`VideoFile.planes`): "noref" skips
#: the deblocking filter on the frames no other frame is predicted from (in H.264 with B-frames, about
#: half of them), so the skipped smoothing reaches no other frame. It spares 11 % of the decoding's CPU
#: (7.9 -> 7.1 ms per 1080p frame on one thread) and moves those frames' pixels by at most 0.5 grey levels rms;
#: the tracker's errors on bench_track's recording are unchanged (0.01828 px and 0.1373 deg with it,
#: 0.01828 px and 0.1374 deg without). Camera streams without B-frames decode as before.
SKIP_LOOP_FILTER = "noref"
#: FFmpeg decoding threads: two more than the cores (OpenCV's default is one per core), so that a
#: core the tracker's own thread gives back finds decoding work queued (benchmarks/bench_track.py:
#: +10 % frames per second on 2 cores, and as much for decoding alone).
DECODE_THREADS = min(16, 2 + (len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1))


class PlanarFrame:
    """A decoded video frame as its planes: luma ``y`` (H, W) and chroma ``u``, ``v`` (H/2, W/2), uint8.

    What an H.264 decoder produces (4:2:0), before any conversion to BGR: the tracker measures rings
    on the luma and colours on all three planes (:func:`hexbug_tracking.detect.measure.measure_rings`),
    which spares the conversion of every pixel. ``limited`` is True for video-range levels (luma 16-235).

    Examples
    --------
    >>> f = PlanarFrame(np.full((4, 6), 81, np.uint8), np.full((2, 3), 90, np.uint8),
    ...                 np.full((2, 3), 240, np.uint8))
    >>> f.shape, f.to_bgr()[0, 0].tolist()
    ((4, 6), [0, 0, 254])
    """

    def __init__(self, y, u, v, *, limited: bool = True):
        self.y, self.u, self.v, self.limited = y, u, v, bool(limited)

    @property
    def shape(self) -> tuple[int, int]:
        return self.y.shape

    def to_bgr(self) -> np.ndarray:
        """(H, W, 3) uint8 BGR (OpenCV's BT.601 conversion)."""
        w = self.y.shape[1]
        i420 = np.concatenate([self.y] + [np.ascontiguousarray(c).reshape(-1, w) for c in (self.u, self.v)])
        return cv2.cvtColor(i420, cv2.COLOR_YUV2BGR_I420)

    def colour(self, bgr) -> tuple[float, float, float]:
        """The (Y, U, V) of a (B, G, R) colour in this frame's levels (BT.601, video or full range)."""
        b, g, r = (float(c) for c in bgr)
        y = 0.299 * r + 0.587 * g + 0.114 * b
        u, v = 0.564 * (b - y), 0.713 * (r - y)
        if self.limited:
            return 16 + y * 219 / 255, 128 + u * 224 / 255, 128 + v * 224 / 255
        return y, 128 + u, 128 + v


class TruncatedVideoError(VideoError):
    """The source stopped before the frame count it announced; ``frames_read`` frames were good.

    A subclass of :class:`VideoError` kept in this module (the tracker uses it to keep the
    readable frames); ``partial`` may carry what was done with them.
    """

    def __init__(self, message: str, *, frames_read: int):
        super().__init__(message)
        self.frames_read = int(frames_read)
        self.partial = None


class FrameSource:
    """Base of every frame source (see the module docstring)."""

    path: str = ""
    fps: float = DEFAULT_FOLDER_FPS

    def __len__(self) -> int:
        raise NotImplementedError

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width) of a frame in pixels."""
        raise NotImplementedError

    def get_frame(self, i: int) -> np.ndarray:
        """Frame ``i`` (0-based) as (H, W, 3) uint8 BGR."""
        raise NotImplementedError

    def frames(self, first: int = 0, last: int | None = None):
        """Yield ``(i, frame)`` for ``first <= i <= last`` (default: to the end), in order."""
        last = len(self) - 1 if last is None else min(int(last), len(self) - 1)
        for i in range(int(first), last + 1):
            yield i, self.get_frame(i)

    def frame_time(self, i: int) -> float:
        """Time of frame ``i`` in seconds: ``i / fps`` here; a video file's own time stamp once decoded."""
        return int(i) / self.fps

    def __iter__(self):
        for _, frame in self.frames():
            yield frame

    def close(self) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def _check_index(self, i):
        if not 0 <= i < len(self):
            raise IndexError(f"{self.path}: frame {i} out of range 0..{len(self) - 1}")


def _plane(plane) -> np.ndarray:
    """A PyAV frame plane as a (height, width) uint8 view (its rows may be padded to ``line_size``)."""
    return np.frombuffer(plane, np.uint8).reshape(plane.height, plane.line_size)[:, :plane.width]


def _as_bgr(image):
    if image.ndim == 2:
        return cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    if image.shape[2] == 4:
        return cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
    return image


class VideoFile(FrameSource):
    """A video file read with ``cv2.VideoCapture`` (FFmpeg backend): mp4, avi, mkv, ...

    Parameters
    ----------
    path : path
        The video file.
    fps : float, optional
        Frame rate overriding the container's (the frames are then ``1 / fps`` apart, whatever their
        time stamps say).

    Raises
    ------
    VideoError
        Missing file, a file FFmpeg cannot open as a video, or one with zero frames.
    """

    def __init__(self, path, *, fps: float | None = None):
        self.path = str(path)
        p = Path(path)
        if not p.exists():
            raise VideoError(f"{path}: no such file")
        if p.is_dir():
            raise VideoError(f"{path}: is a folder with no images ({', '.join(IMAGE_EXTENSIONS)})")
        if p.stat().st_size == 0:
            raise VideoError(f"{path}: empty file (zero frames)")
        # probed on one thread (the tracker decodes with PyAV, :meth:`planes`: FFmpeg's frame threads
        # would cost their start-up and shut-down for one frame); BGR reads beyond frame 0 reopen threaded
        self._cap = cv2.VideoCapture(self.path, cv2.CAP_FFMPEG, [cv2.CAP_PROP_N_THREADS, 1])
        self._threaded = False
        if not self._cap.isOpened():
            self._cap.release()
            raise VideoError(f"{path}: not a video FFmpeg can read (another file type, or an mp4 cut before its index); "
                             "check the file, or give a folder of images")
        n = int(self._cap.get(cv2.CAP_PROP_FRAME_COUNT))
        w = int(self._cap.get(cv2.CAP_PROP_FRAME_WIDTH))
        h = int(self._cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        container_fps = float(self._cap.get(cv2.CAP_PROP_FPS))
        ok, first = self._cap.read()
        if not ok or first is None:
            self._cap.release()
            raise VideoError(f"{path}: the video has zero readable frames")
        self._first = first
        self._times = {0: self._cap.get(cv2.CAP_PROP_POS_MSEC) / 1000.0}  # time stamps of the decoded frames
        self._next = 1  # index of the frame the next read() returns
        self._n = max(n, 1)
        self._shape = (h, w) if h > 0 and w > 0 else first.shape[:2]
        self._fps_given = bool(fps)  # the user's frame rate wins over the container's, time stamps too
        self.fps = float(fps) if fps else (container_fps if container_fps > 0 else DEFAULT_FOLDER_FPS)

    def __len__(self) -> int:
        return self._n

    @property
    def shape(self):
        return self._shape

    def _truncated(self, i):
        return TruncatedVideoError(f"{self.path}: truncated: stopped at frame {i} of {self._n} announced "
                                   f"(frames 0..{i - 1} are readable)", frames_read=i)

    def _seek(self, i):
        if i == 0:
            return
        if i != self._next:
            self._cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
            self._next = 0
            while self._next < i:
                if not self._cap.grab():
                    raise self._truncated(self._next)
                self._next += 1

    def get_frame(self, i: int) -> np.ndarray:
        """Frame ``i``; sequential access is fast, random access re-reads from the start."""
        i = int(i)
        self._check_index(i)
        if i == 0:
            return self._first.copy()
        if not self._threaded:
            self._cap.release()
            self._cap = cv2.VideoCapture(self.path, cv2.CAP_FFMPEG, [cv2.CAP_PROP_N_THREADS, DECODE_THREADS])
            self._threaded, self._next = True, 0
        self._seek(i)
        ok, frame = self._cap.read()
        if not ok or frame is None:
            raise self._truncated(i)
        self._times[i] = self._cap.get(cv2.CAP_PROP_POS_MSEC) / 1000.0
        self._next = i + 1
        return _as_bgr(frame)

    def frame_time(self, i: int) -> float:
        """Time stamp of frame ``i`` (seconds) as the container gives it, once the frame was decoded
        (dropped frames show as gaps); ``i / fps`` when ``fps`` was given or the stamps are absent."""
        if self._fps_given or int(i) not in self._times:
            return int(i) / self.fps
        return self._times[int(i)]

    def frames(self, first: int = 0, last: int | None = None):
        last = self._n - 1 if last is None else min(int(last), self._n - 1)
        for i in range(int(first), last + 1):
            yield i, self.get_frame(i)

    def planes(self, first: int = 0, last: int | None = None, *, threads: int = DECODE_THREADS):
        """Yield ``(i, PlanarFrame)`` for ``first <= i <= last``, decoded by PyAV (FFmpeg) without
        conversion to BGR; frames counted from the first one decoded, time stamps kept.

        ``threads`` FFmpeg decoding threads (frame and slice threading; 1: none). The frames no other
        frame is predicted from are decoded without the deblocking filter (:data:`SKIP_LOOP_FILTER`).
        A stream that is not 4:2:0 8-bit (yuv420p/yuvj420p) is converted to it by FFmpeg. Raises
        :class:`TruncatedVideoError` where the stream stops before its announced frame count.
        """
        import av

        last = self._n - 1 if last is None else min(int(last), self._n - 1)
        i = -1
        try:
            with av.open(self.path) as container:
                stream = container.streams.video[0]
                if threads > 1:
                    stream.thread_type = "AUTO"
                stream.codec_context.thread_count = int(threads)
                stream.codec_context.options = {"skip_loop_filter": SKIP_LOOP_FILTER}
                t0 = None
                for frame in container.decode(stream):
                    i += 1
                    if frame.time is not None:
                        t0 = frame.time if t0 is None else t0
                        self._times.setdefault(i, frame.time - t0)
                    if i < first:
                        continue
                    if i > last:
                        return
                    if frame.format.name not in ("yuv420p", "yuvj420p"):
                        frame = frame.reformat(format="yuv420p")
                    yield i, PlanarFrame(*(_plane(p) for p in frame.planes[:3]),
                                         limited=frame.format.name == "yuv420p" and frame.color_range != 2)
        except av.error.FFmpegError:
            pass  # corrupt data: the frames before it were given
        if i < last:
            raise self._truncated(i + 1)

    def close(self) -> None:
        if getattr(self, "_cap", None) is not None:
            self._cap.release()
            self._cap = None


class ImageFolder(FrameSource):
    """A folder of images (PNG, TIFF, JPEG, BMP), frames in file-name order.

    Parameters
    ----------
    path : path
        The folder.
    fps : float
        Frame rate to report (frames per second; default 30).
    """

    def __init__(self, path, *, fps: float = DEFAULT_FOLDER_FPS):
        self.path = str(path)
        p = Path(path)
        if not p.exists():
            raise VideoError(f"{path}: no such folder")
        self._files = sorted(f for f in p.iterdir() if f.suffix.lower() in IMAGE_EXTENSIONS and f.is_file())
        if not self._files:
            raise VideoError(f"{path}: the folder holds zero frames (no {', '.join(IMAGE_EXTENSIONS)} files)")
        self.fps = float(fps)
        first = self._read(0)
        self._shape = first.shape[:2]

    def _read(self, i):
        image = cv2.imread(str(self._files[i]), cv2.IMREAD_UNCHANGED)
        if image is None:
            raise TruncatedVideoError(f"{self.path}: truncated: {self._files[i].name} (frame {i} of {len(self._files)}) "
                                      f"is not a readable image (frames 0..{i - 1} are readable)", frames_read=i)
        if image.dtype == np.uint16:
            image = (image >> 8).astype(np.uint8)
        elif image.dtype != np.uint8:
            image = np.clip(image, 0, 255).astype(np.uint8)
        return _as_bgr(image)

    def __len__(self) -> int:
        return len(self._files)

    @property
    def shape(self):
        return self._shape

    def get_frame(self, i: int) -> np.ndarray:
        i = int(i)
        self._check_index(i)
        frame = self._read(i)
        if frame.shape[:2] != self._shape:
            raise VideoError(f"{self._files[i]}: frame {i} is {frame.shape[1]} x {frame.shape[0]}, the first frame "
                             f"{self._shape[1]} x {self._shape[0]}; all images must have one size")
        return frame


class ArraySource(FrameSource):
    """Frames already in memory, (T, H, W, 3) uint8 BGR (for tests and synthetic scenes)."""

    def __init__(self, frames: np.ndarray, *, fps: float = DEFAULT_FOLDER_FPS, path: str = "<array>"):
        frames = np.asarray(frames)
        if frames.ndim == 3:
            frames = frames[..., None].repeat(3, axis=-1)
        if frames.ndim != 4 or len(frames) == 0:
            raise VideoError(f"{path}: need a (T, H, W, 3) array with T > 0 frames, got shape {frames.shape}")
        self._frames = frames
        self.fps = float(fps)
        self.path = path

    def __len__(self):
        return len(self._frames)

    @property
    def shape(self):
        return self._frames.shape[1:3]

    def get_frame(self, i):
        self._check_index(int(i))
        return self._frames[int(i)]


def open_source(source, *, fps: float | None = None) -> FrameSource:
    """A :class:`FrameSource` for a video path, an image folder, an array or an existing source.

    Examples
    --------
    >>> from hexbug_tracking.io.bundled import sample_data_dir
    >>> with open_source(sample_data_dir() / "sample_scene" / "video.mp4") as video:
    ...     len(video), video.shape, video.fps, video.get_frame(0).dtype.name
    (901, (540, 960), 30.0, 'uint8')
    """
    if isinstance(source, FrameSource):
        return source
    if isinstance(source, np.ndarray):
        return ArraySource(source, fps=fps or DEFAULT_FOLDER_FPS)
    if not isinstance(source, (str, os.PathLike)):
        raise VideoError(f"cannot read frames from a {type(source).__name__}; give a video file or image folder")
    p = Path(source)
    if p.is_dir():
        return ImageFolder(p, fps=fps or DEFAULT_FOLDER_FPS)
    return VideoFile(p, fps=fps)
