"""The camera: its intrinsics and lens distortion (OpenCV's model), and the file that holds them.

A :class:`CameraModel` is what ``hexbug calibrate`` measures (:mod:`hexbug_tracking.calibration`)
and ``hexbug track --camera camera.json`` uses (:mod:`hexbug_tracking.floor`): the camera matrix
``K = [[fx, s, cx], [0, fy, cy], [0, 0, 1]]`` (pixels), OpenCV's distortion coefficients
``(k1, k2, p1, p2, k3)`` (dimensionless, acting on the normalized coordinates ``K^-1 (u, v, 1)``),
the image size it was calibrated for (pixels) and the calibration's RMS reprojection error (pixels).
The lens model (OpenCV's "plumb bob"): a point at normalized position ``(x, y)``,
``r^2 = x^2 + y^2``, is seen at::

    x_d = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2)
    y_d = y (1 + k1 r^2 + k2 r^4 + k3 r^6) + p1 (r^2 + 2 y^2) + 2 p2 x y

then ``(u, v) = K (x_d, y_d, 1)``. Barrel distortion is ``k1 < 0``.

:func:`undistort_points` takes measured (distorted) pixel positions to the positions an ideal
pinhole camera with the same ``K`` would have seen, still in pixels; :func:`distort_points` is its
inverse. Only points are mapped, never whole frames (the tracker measures points; undistorting a
frame costs a full-frame resampling and blurs it). Pixel convention as everywhere in the suite (and
in OpenCV): the origin is the centre of the top-left pixel.

``camera.json`` (:func:`read_camera`, :func:`write_camera`)::

    {"kind": "hexbug camera", "schema_version": 1, "image_size": [1280, 720],
     "camera_matrix": [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], "distortion": [k1, k2, p1, p2, k3],
     "rms_px": 0.05, "units": "...", "calibration": {...}}

Lengths in pixels; ``calibration`` (optional) says how it was measured (board, images used).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import CameraError

__all__ = ["CameraModel", "read_camera", "write_camera", "undistort_points", "distort_points", "CAMERA_SCHEMA_VERSION",
           "CAMERA_KIND"]

#: Version of the camera-file schema written by this software.
CAMERA_SCHEMA_VERSION = 1
#: The ``kind`` of a camera file.
CAMERA_KIND = "hexbug camera"
#: Iterations of OpenCV's undistortion (its default, 5, leaves ~3e-3 px at the corners of a lens with
#: k1 = -0.25; 20 reach 1e-12 px): the fixed point converges geometrically.
UNDISTORT_ITERATIONS = 30
_REQUIRED = ("kind", "schema_version", "image_size", "camera_matrix", "distortion")
_OPTIONAL = ("rms_px", "units", "calibration", "software_version")
_UNITS_NOTE = ("image_size, camera_matrix and rms_px in pixels (origin at the centre of the top-left pixel); "
               "distortion (k1, k2, p1, p2, k3) dimensionless, on normalized coordinates K^-1 (u, v, 1)")


@dataclass(frozen=True, eq=False)
class CameraModel:
    """A calibrated camera: intrinsics, lens distortion, image size, calibration error.

    Parameters
    ----------
    matrix : (3, 3) float array
        ``K = [[fx, s, cx], [0, fy, cy], [0, 0, 1]]``, pixels (focal lengths, skew, principal point).
    distortion : (5,) float array
        OpenCV's ``(k1, k2, p1, p2, k3)`` (dimensionless; module docstring).
    image_size : (int, int)
        ``(width, height)`` of the images it was calibrated for, pixels.
    rms_px : float, optional
        RMS reprojection error of the calibration, pixels (None for a model written by hand).
    calibration : dict, optional
        How it was measured (board, pattern, images used), plain JSON data.

    Raises
    ------
    CameraError
        A matrix that is not a camera matrix, non-finite or missing coefficients, a lens model that
        folds over inside the image (not invertible there).

    Examples
    --------
    >>> cam = CameraModel([[1000.0, 0, 639.5], [0, 1000.0, 359.5], [0, 0, 1]], [-0.1, 0, 0, 0, 0], (1280, 720))
    >>> cam.focal_px, cam.principal_point
    (1000.0, (639.5, 359.5))
    >>> CameraModel.from_dict(cam.to_dict()).distortion.tolist()
    [-0.1, 0.0, 0.0, 0.0, 0.0]
    """

    matrix: np.ndarray
    distortion: np.ndarray
    image_size: tuple
    rms_px: float | None = None
    calibration: dict = field(default_factory=dict)

    def __post_init__(self):
        k = _array(self.matrix, (3, 3), "camera_matrix", "a 3 x 3 matrix [[fx, s, cx], [0, fy, cy], [0, 0, 1]]")
        if not (k[0, 0] > 0 and k[1, 1] > 0 and k[1, 0] == 0 and np.array_equal(k[2], [0.0, 0.0, 1.0])):
            raise CameraError(f"camera_matrix {k.tolist()} is not a camera matrix: it must be [[fx, s, cx], "
                              "[0, fy, cy], [0, 0, 1]] with fx, fy > 0 (pixels)")
        d = _array(self.distortion, None, "distortion", "a list of the five numbers [k1, k2, p1, p2, k3]")
        if d.shape == (4,):
            d = np.append(d, 0.0)  # OpenCV also writes (k1, k2, p1, p2)
        if d.shape != (5,):
            raise CameraError(f"distortion must be the five numbers [k1, k2, p1, p2, k3], got {d.size}")
        size = tuple(self.image_size) if isinstance(self.image_size, (list, tuple, np.ndarray)) else ()
        if len(size) != 2 or not all(float(v).is_integer() and v > 0 for v in size):
            raise CameraError(f"image_size must be [width, height] in whole pixels, got {self.image_size!r}")
        if self.rms_px is not None and not (math.isfinite(self.rms_px) and self.rms_px >= 0):
            raise CameraError(f"rms_px must be a reprojection error >= 0 (pixels), got {self.rms_px!r}")
        for arr in (k, d):
            arr.setflags(write=False)
        object.__setattr__(self, "matrix", k)
        object.__setattr__(self, "distortion", d)
        object.__setattr__(self, "image_size", (int(size[0]), int(size[1])))
        object.__setattr__(self, "rms_px", None if self.rms_px is None else float(self.rms_px))
        object.__setattr__(self, "calibration", dict(self.calibration or {}))
        self._check_invertible()

    @classmethod
    def ideal(cls, width: int, height: int, *, focal_px: float | None = None) -> "CameraModel":
        """A distortion-free camera with its principal point at the image centre (``focal_px``
        default: the image width, a 53 degree horizontal field of view)."""
        f = float(width if focal_px is None else focal_px)
        return cls([[f, 0.0, (width - 1) / 2], [0.0, f, (height - 1) / 2], [0.0, 0.0, 1.0]], np.zeros(5),
                   (width, height))

    @property
    def focal_px(self) -> float:
        """Mean focal length ``(fx + fy) / 2``, pixels."""
        return float(self.matrix[0, 0] + self.matrix[1, 1]) / 2

    @property
    def principal_point(self) -> tuple[float, float]:
        """``(cx, cy)``, pixels."""
        return float(self.matrix[0, 2]), float(self.matrix[1, 2])

    @property
    def is_distortion_free(self) -> bool:
        return not np.any(self.distortion)

    def _check_invertible(self):
        """The radial model must keep growing out to the image corners (else it folds: two scene
        points in one pixel, and no undistortion)."""
        k1, k2, _, _, k3 = self.distortion
        if not (k1 or k2 or k3):
            return
        w, h = self.image_size
        corners = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [-0.5, h - 0.5], [w - 0.5, h - 0.5]])
        kinv = np.linalg.inv(self.matrix)
        rd_max = float(np.max(np.hypot(*(kinv[:2, :2] @ corners.T + kinv[:2, 2:]))))
        r = np.linspace(0.0, 4.0 * rd_max, 4001)
        r2 = r * r
        grows = 1 + 3 * k1 * r2 + 5 * k2 * r2 ** 2 + 7 * k3 * r2 ** 3 > 0  # d/dr of r (1 + k1 r^2 + ...)
        stop = int(np.argmin(grows)) if not grows.all() else len(r) - 1
        reach = float(r[stop] * (1 + k1 * r2[stop] + k2 * r2[stop] ** 2 + k3 * r2[stop] ** 3))
        if reach < rd_max:
            raise CameraError(f"distortion (k1, k2, k3) = ({k1:g}, {k2:g}, {k3:g}) folds the image before its corners "
                              f"(the lens model reaches normalized radius {reach:.3f} < {rd_max:.3f}): not a lens "
                              "model of this image; recalibrate with board views that cover the corners")

    def to_dict(self) -> dict:
        """Plain JSON data, as ``camera.json`` holds it."""
        from .io.files import to_json

        return to_json({"kind": CAMERA_KIND, "schema_version": CAMERA_SCHEMA_VERSION,
                        "image_size": list(self.image_size), "camera_matrix": self.matrix,
                        "distortion": self.distortion, "rms_px": self.rms_px, "units": _UNITS_NOTE,
                        "calibration": self.calibration})

    @classmethod
    def from_dict(cls, data, *, source: str = "camera") -> "CameraModel":
        """A camera from ``camera.json``'s data.

        Raises
        ------
        CameraError
            One line naming the missing, unknown or bad key.
        """
        if not isinstance(data, dict):
            raise CameraError(f"{source}: a camera file holds a JSON object, got {type(data).__name__}")
        for key in _REQUIRED:
            if key not in data:
                raise CameraError(f"{source}: no key {key!r}; a camera file needs {', '.join(_REQUIRED)} "
                                  "(write it with hexbug calibrate)")
        unknown = [k for k in data if k not in _REQUIRED + _OPTIONAL]
        if unknown:
            raise CameraError(f"{source}: unknown key {unknown[0]!r}; allowed keys: {', '.join(_REQUIRED + _OPTIONAL)}")
        if data["kind"] != CAMERA_KIND:
            raise CameraError(f"{source}: key 'kind' is {data['kind']!r}, not {CAMERA_KIND!r}: not a camera file")
        version = data["schema_version"]
        if not isinstance(version, int) or isinstance(version, bool) or version < 1:
            raise CameraError(f"{source}: key 'schema_version' must be a positive integer, got {version!r}")
        if version > CAMERA_SCHEMA_VERSION:
            raise CameraError(f"{source}: camera schema version {version} is newer than this software's "
                              f"({CAMERA_SCHEMA_VERSION}); update the suite")
        rms = data.get("rms_px")
        if rms is not None and not _is_number(rms):
            raise CameraError(f"{source}: key 'rms_px' must be a number (pixels) or null, got {rms!r}")
        calibration = data.get("calibration") or {}
        if not isinstance(calibration, dict):
            raise CameraError(f"{source}: key 'calibration' must be an object, got {type(calibration).__name__}")
        try:
            return cls(data["camera_matrix"], data["distortion"], data["image_size"], rms, calibration)
        except CameraError as exc:
            raise CameraError(f"{source}: {exc}") from None


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _array(value, shape, key, what) -> np.ndarray:
    """``value`` as a finite float array (of ``shape``), else a CameraError naming ``key``."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        arr = None
    if arr is None or (shape is not None and arr.shape != shape) or (shape is None and arr.ndim != 1) \
            or not np.all(np.isfinite(arr)):
        raise CameraError(f"{key} must be {what} (finite numbers), got {value!r}")
    return arr


def read_camera(path: str | os.PathLike) -> CameraModel:
    """Read ``camera.json`` (written by ``hexbug calibrate`` or :func:`write_camera`).

    Raises
    ------
    CameraError
        A missing or unreadable file, not JSON, or a missing, unknown or bad key (named).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> path = write_camera(CameraModel.ideal(640, 480), pathlib.Path(tempfile.mkdtemp()) / "camera.json")
    >>> read_camera(path).principal_point
    (319.5, 239.5)
    """
    path = Path(path)
    if not path.is_file():
        raise CameraError(f"{path}: no such camera file (make one with hexbug calibrate IMAGES... -o {path.name})")
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CameraError(f"{path}: not a readable JSON camera file ({type(exc).__name__}: {exc})") from None
    return CameraModel.from_dict(data, source=str(path))


def write_camera(camera: CameraModel, path: str | os.PathLike) -> Path:
    """Write ``camera`` to ``path`` (JSON, atomically); returns the path.

    Examples
    --------
    >>> import tempfile, pathlib, json
    >>> path = write_camera(CameraModel.ideal(640, 480), pathlib.Path(tempfile.mkdtemp()) / "camera.json")
    >>> json.loads(path.read_text())["image_size"]
    [640, 480]
    """
    from .io.files import write_json

    return write_json(path, camera.to_dict())


def _normalized(camera: CameraModel, points: np.ndarray) -> np.ndarray:
    k = camera.matrix
    y = (points[..., 1] - k[1, 2]) / k[1, 1]
    x = (points[..., 0] - k[0, 2] - k[0, 1] * y) / k[0, 0]
    return np.stack([x, y], axis=-1)


def _pixels(camera: CameraModel, xy: np.ndarray) -> np.ndarray:
    k = camera.matrix
    return np.stack([k[0, 0] * xy[..., 0] + k[0, 1] * xy[..., 1] + k[0, 2], k[1, 1] * xy[..., 1] + k[1, 2]], axis=-1)


def distort_points(camera: CameraModel, points) -> np.ndarray:
    """Where the real (distorting) camera sees points that an ideal camera with the same ``K`` sees at ``points``.

    Parameters
    ----------
    camera : CameraModel
    points : (..., 2) float array
        Undistorted pixel positions (as :func:`undistort_points` gives them); NaN rows stay NaN.

    Returns
    -------
    (..., 2) float array
        Distorted (measured) pixel positions.

    Examples
    --------
    >>> cam = CameraModel([[1000.0, 0, 500], [0, 1000.0, 500], [0, 0, 1]], [-0.1, 0, 0, 0, 0], (1001, 1001))
    >>> distort_points(cam, [[500.0, 500.0], [1000.0, 500.0]]).round(3).tolist()  # barrel: pulled inwards
    [[500.0, 500.0], [987.5, 500.0]]
    """
    p = np.asarray(points, dtype=float)
    xy = _normalized(camera, p)
    x, y = xy[..., 0], xy[..., 1]
    k1, k2, p1, p2, k3 = camera.distortion
    r2 = x * x + y * y
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return _pixels(camera, np.stack([xd, yd], axis=-1))


def undistort_points(camera: CameraModel, points) -> np.ndarray:
    """Measured (distorted) pixel positions -> where an ideal pinhole camera with the same ``K`` sees them.

    OpenCV's ``undistortPoints`` iterated :data:`UNDISTORT_ITERATIONS` times (to ~1e-12 px;
    :func:`distort_points` is the exact inverse), on normalized coordinates taken to pixels by ``K``
    here: the same as ``P = K``, but OpenCV drops the skew ``K[0, 1]`` (0.08 px at 0.3 px of skew).

    Parameters
    ----------
    camera : CameraModel
    points : (..., 2) float array
        Pixel positions in the camera's images; NaN rows stay NaN.

    Returns
    -------
    (..., 2) float array
        Undistorted pixel positions.

    Examples
    --------
    >>> cam = CameraModel([[1000.0, 0, 500], [0, 1000.0, 500], [0, 0, 1]], [-0.1, 0, 0, 0, 0], (1001, 1001))
    >>> undistort_points(cam, [[987.5, 500.0]]).round(6).tolist()
    [[1000.0, 500.0]]
    """
    import cv2

    p = np.asarray(points, dtype=float)
    out = np.full(p.shape, np.nan)
    flat, res = p.reshape(-1, 2), out.reshape(-1, 2)
    ok = np.isfinite(flat).all(axis=1)
    if camera.is_distortion_free:
        res[ok] = flat[ok]
    elif ok.any():
        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, UNDISTORT_ITERATIONS, 1e-15)
        xy = cv2.undistortPoints(_normalized(camera, flat[ok]).reshape(-1, 1, 2), np.eye(3), camera.distortion,
                                 criteria=criteria)
        res[ok] = _pixels(camera, xy.reshape(-1, 2))
    return out
