"""A scene's camera geometry: lens distortion and tilt, applied to frames rendered flat.

The renderer draws what an ideal camera straight above the floor sees (orthographic, today's
frames: the "flat" image, pixels of ``px_per_cm``). A scene's ``[camera]`` may name a real camera
instead (:data:`CAMERA_KEYS`):

- ``tilt_deg``: angle between the optical axis and the floor's normal (0: straight above);
- ``tilt_axis_deg``: direction, in the flat image, of the floor line about which the camera is
  tilted (0: the image x axis, so the top of the frame is the far side and looks smaller, as from a
  camera on a tripod leaning forward; 90: the right side is the far side);
- ``focal_px``: focal length in pixels (OpenCV's ``fx = fy``; default the frame width, a 53 deg
  horizontal field of view);
- ``distortion = [k1, k2, p1, p2, k3]``: OpenCV's lens model (:mod:`hexbug_tracking.camera`; barrel
  is ``k1 < 0``).

The camera is a pinhole with its principal point at the frame centre, looking at the floor point
under the flat image's centre from a distance ``focal_px`` along its axis: the flat image's centre
stays at the frame centre with the flat image's scale along the tilt axis (``cos(tilt)`` across it).
A flat point ``X`` is seen at ``lens(G X)``, ``G`` the plane's homography
(:attr:`SceneCamera.homography`). The frame is the flat image resampled there (``cv2.remap``,
bilinear, maps computed once per scene; beyond the flat image the floor is continued, edge pixels
repeated), after the scene's occluders are drawn and before the optics (camera shake, blur, noise).
Resampling the flat image at its own resolution measures like a supersampled one (0.008 px rms on
28 px rings, as unwarped frames), so the flat image is drawn at the frame's resolution. The
defaults (no tilt, no distortion) skip all of this: the frames are today's, bit for bit. The truth is
exact: ``x``, ``y`` are the flat ring centres mapped by the same formulas (closed form), and
``x_floor``, ``y_floor`` the flat positions in lattice spacings of the rest lattice (node
``(row, col)`` at rest at ``(col, row)``), the tracker's floor coordinates
(:func:`hexbug_tracking.floor.floor_coordinates`). :func:`~modelfit.scenes.recording.render_tracks`
draws a table's ``x``, ``y`` as flat positions, seen through the camera.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from hexbug_tracking.camera import CameraModel, distort_points, undistort_points
from hexbug_tracking.errors import CameraError, SceneError
from hexbug_tracking.floor import FloorMap, apply_homography
from hexbug_tracking.io.schema import Key

__all__ = ["CAMERA_KEYS", "SceneCamera", "scene_camera", "tilt_homography", "lattice_to_flat", "board_image"]

#: Keys of a scene's ``[camera]`` table that describe its geometry (merged into the scene schema).
CAMERA_KEYS = {
    "tilt_deg": Key(float, 0.0, 0, 60, doc="angle of the optical axis from the floor's normal (degrees)"),
    "tilt_axis_deg": Key(float, 0.0, -180, 180, doc="direction of the tilt axis in the flat image (degrees)"),
    "focal_px": Key(float, None, 0, 1e6, lo_open=True, doc="focal length (pixels); default the frame width"),
    "distortion": Key(list, [0.0, 0.0, 0.0, 0.0, 0.0], doc="OpenCV's [k1, k2, p1, p2, k3]"),
}


@functools.lru_cache(maxsize=2)
def _undistorted_grid(camera: CameraModel, supersample: int) -> np.ndarray:
    """The undistorted positions (N, 2) of the centres of a (supersampled) frame's pixels (row by
    row): what every view through one lens shares (the board views of a calibration)."""
    s = supersample
    w, h = camera.image_size
    ys, xs = np.mgrid[0:h * s, 0:w * s].astype(float)
    return undistort_points(camera, np.stack([(xs + 0.5) / s - 0.5, (ys + 0.5) / s - 0.5], axis=-1).reshape(-1, 2))


def tilt_homography(size, *, tilt_deg: float, tilt_axis_deg: float, focal_px: float) -> np.ndarray:
    """The homography of the floor seen by a tilted pinhole camera (module docstring).

    Parameters
    ----------
    size : (int, int)
        ``(width, height)`` of the frame, pixels; the flat and the camera image share its centre.
    tilt_deg, tilt_axis_deg : float
        Tilt of the optical axis and the direction of its axis in the flat image (degrees).
    focal_px : float
        Focal length (pixels); also the camera's distance to the floor, in flat pixels.

    Returns
    -------
    (3, 3) float array
        Flat pixels -> undistorted camera pixels (homogeneous, ``[2, 2] = 1``).

    Examples
    --------
    >>> g = tilt_homography((1280, 720), tilt_deg=10.0, tilt_axis_deg=0.0, focal_px=1280.0)
    >>> centre = g @ [639.5, 359.5, 1.0]
    >>> (centre[:2] / centre[2]).round(9).tolist()
    [639.5, 359.5]
    """
    w, h = size
    centre = np.array([(w - 1) / 2, (h - 1) / 2, 0.0])
    a = math.radians(tilt_axis_deg)
    axis = np.array([math.cos(a), math.sin(a), 0.0])
    t = -math.radians(tilt_deg)  # the sign that makes the top of the frame the far side for axis 0
    cross = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    rot = np.eye(3) + math.sin(t) * cross + (1 - math.cos(t)) * cross @ cross
    k = np.array([[focal_px, 0.0, centre[0]], [0.0, focal_px, centre[1]], [0.0, 0.0, 1.0]])
    # camera coordinates of a floor point X: rot (X - centre) + focal e_z
    g = k @ np.column_stack([rot[:, 0], rot[:, 1], focal_px * np.array([0.0, 0.0, 1.0]) - rot @ centre])
    return g / g[2, 2]


class SceneCamera:
    """The camera of a scene: the lens (a :class:`~hexbug_tracking.camera.CameraModel`), the floor's
    homography, and the remap that turns a flat image into the camera's frame.

    Parameters
    ----------
    camera : CameraModel
        Intrinsics and distortion (principal point at the frame centre).
    homography : (3, 3) float array
        Flat pixels -> undistorted camera pixels.
    supersample : int
        The flat image's resolution factor.
    """

    def __init__(self, camera: CameraModel, homography, *, supersample: int = 1):
        self.camera = camera
        self.homography = np.asarray(homography, float)
        self.supersample = int(supersample)
        self._maps = None

    @property
    def size(self) -> tuple[int, int]:
        """``(width, height)`` of the frames, pixels."""
        return self.camera.image_size

    def project(self, points) -> np.ndarray:
        """Flat pixels (..., 2) -> pixels of the camera's frame (..., 2); NaN stays NaN."""
        return distort_points(self.camera, apply_homography(self.homography, points))

    def project_angles(self, points, theta) -> np.ndarray:
        """Headings ``theta`` (radians, flat image) at flat ``points`` (..., 2) -> headings in the
        camera's frame: the direction of the image of a short step along each heading."""
        p = np.asarray(points, float)
        step = 1e-3 * np.stack([np.cos(theta), np.sin(theta)], axis=-1)
        d = self.project(p + step) - self.project(p - step)
        return np.arctan2(d[..., 1], d[..., 0])

    def floor_map(self, mapping) -> FloorMap:
        """The :class:`~hexbug_tracking.floor.FloorMap` of this camera for a scene's
        :class:`~modelfit.scenes.scene.CameraMapping`: floor coordinates in lattice spacings of the
        rest lattice (node ``(row, col)`` at rest at ``(col, row)``) -> the camera's pixels."""
        return FloorMap(self.homography @ lattice_to_flat(mapping), self.camera, reference="exact (scene)")

    def maps(self) -> tuple[np.ndarray, np.ndarray]:
        """For each pixel of the (supersampled) frame, where it lies in the (supersampled) flat image:
        ``(map_x, map_y)``, (s H, s W) float32 each, as ``cv2.remap`` takes them. Computed once."""
        if self._maps is None:
            s = self.supersample
            w, h = self.size
            flat = apply_homography(np.linalg.inv(self.homography), _undistorted_grid(self.camera, s))
            flat = ((flat + 0.5) * s - 0.5).reshape(h * s, w * s, 2).astype(np.float32)
            self._maps = (np.ascontiguousarray(flat[..., 0]), np.ascontiguousarray(flat[..., 1]))
        return self._maps

    def warp(self, flat: np.ndarray) -> np.ndarray:
        """The camera's frame (H, W, C) float32 of a flat image (s H, s W, C) float32."""
        import cv2

        mx, my = self.maps()
        out = cv2.remap(flat, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        if self.supersample > 1:
            out = cv2.resize(out, self.size, interpolation=cv2.INTER_AREA)
        return out


def lattice_to_flat(mapping) -> np.ndarray:
    """(3, 3) homogeneous map of rest-lattice coordinates (lattice spacings, node ``(row, col)`` at
    ``(col, row)``) to a scene's flat pixels (its :class:`~modelfit.scenes.scene.CameraMapping`:
    rotation, spacing, node 0 at ``reference_px[0]``)."""
    c, s = math.cos(mapping.rotation), math.sin(mapping.rotation)
    sp = mapping.spacing_px
    x0, y0 = mapping.reference_px[0]
    return np.array([[sp * c, -sp * s, x0], [sp * s, sp * c, y0], [0.0, 0.0, 1.0]])


def scene_camera(camera: dict, *, source: str = "scene") -> SceneCamera | None:
    """The :class:`SceneCamera` of a resolved ``[camera]`` table, or None for the flat default.

    Raises
    ------
    SceneError
        A distortion that is not five numbers, or that folds the frame.

    Examples
    --------
    >>> cam = scene_camera({"resolution": [1280, 720], "tilt_deg": 10.0, "tilt_axis_deg": 0.0, "focal_px": 1280.0,
    ...                     "distortion": [-0.1, 0.0, 0.0, 0.0, 0.0]})
    >>> top, bottom = cam.project([[639.5, 100.0], [639.5, 619.5]])
    >>> bool(359.5 - top[1] < bottom[1] - 359.5)  # the top is the far side: smaller
    True
    >>> scene_camera({"resolution": [1280, 720], "tilt_deg": 0.0, "tilt_axis_deg": 0.0, "focal_px": 1280.0,
    ...               "distortion": [0.0] * 5}) is None
    True
    """
    w, h = (int(v) for v in camera["resolution"])
    dist = [float(v) for v in camera["distortion"]]
    if len(dist) != 5:
        raise SceneError(f"{source}: [camera] distortion must be the five numbers [k1, k2, p1, p2, k3], got {dist}")
    if camera["tilt_deg"] == 0 and not any(dist):
        return None
    f = float(camera["focal_px"])
    try:
        model = CameraModel([[f, 0.0, (w - 1) / 2], [0.0, f, (h - 1) / 2], [0.0, 0.0, 1.0]], dist, (w, h))
    except CameraError as exc:
        raise SceneError(f"{source}: [camera] {exc}") from None
    g = tilt_homography((w, h), tilt_deg=camera["tilt_deg"], tilt_axis_deg=camera["tilt_axis_deg"], focal_px=f)
    return SceneCamera(model, g)


def board_image(camera: CameraModel, pose, *, pattern=(10, 7), square_px: float = 40.0, board: str = "checkerboard",
                dictionary: str = "DICT_4X4_50", marker_fraction: float = 0.7, blur_px: float = 0.7,
                supersample: int = 2) -> np.ndarray:
    """A calibration board seen by ``camera``: a grey (H, W) uint8 image with exact geometry.

    The board (``pattern`` = squares across and down; black and white squares, or a ChArUco board
    with ``cv2.aruco`` markers in the white squares) is drawn flat, ``square_px`` pixels per square,
    with a one-square white margin, blurred like by optics, and mapped through the pose and the lens
    like a scene's floor (:class:`SceneCamera`): a board point ``(X, Y, 0)`` in squares is at
    ``lens(K [R | t] (X, Y, 0, 1))``.

    Parameters
    ----------
    camera : CameraModel
    pose : (rvec, tvec)
        The board's rotation vector (radians) and translation (in squares) in the camera frame, as
        ``cv2.solvePnP`` gives them: the board's corner square's outer corner at ``tvec``.
    pattern : (int, int)
        Squares across and down.
    square_px : float
        Resolution of the flat drawing (pixels per square).
    board : {"checkerboard", "charuco"}
    dictionary : str
        The ``cv2.aruco`` dictionary of a ChArUco board.
    marker_fraction : float
        Marker side over square side (ChArUco).
    blur_px : float
        Standard deviation of the optics' blur (Gaussian, camera pixels at the board's centre): a
        real lens never draws a step edge, and corner detectors expect some blur.
    supersample : int
        Each pixel averages ``supersample**2`` samples (it integrates its footprint).

    Returns
    -------
    (H, W) uint8 array
        Floor grey (128) where the board is not.

    Examples
    --------
    >>> cam = CameraModel.ideal(640, 480, focal_px=600.0)
    >>> img = board_image(cam, ([0.2, -0.1, 0.0], [-5.0, -3.5, 14.0]), pattern=(10, 7))
    >>> img.shape, int(img.min()) < 40, int(img.max()) > 220
    ((480, 640), True, True)
    """
    import cv2

    cols, rows = (int(v) for v in pattern)
    s = float(square_px)
    flat_w, flat_h = int(round((cols + 2) * s)), int(round((rows + 2) * s))
    if board == "checkerboard":
        yy, xx = np.mgrid[0:flat_h, 0:flat_w]
        i, j = np.floor((xx + 0.5) / s).astype(int) - 1, np.floor((yy + 0.5) / s).astype(int) - 1
        inside = (i >= 0) & (i < cols) & (j >= 0) & (j < rows)
        flat = np.where(inside & ((i + j) % 2 == 0), 0, 255).astype(np.uint8)
    else:
        aruco = cv2.aruco
        b = aruco.CharucoBoard((cols, rows), 1.0, float(marker_fraction),
                               aruco.getPredefinedDictionary(getattr(aruco, dictionary)))
        inner = b.generateImage((int(round(cols * s)), int(round(rows * s))), marginSize=0, borderBits=1)
        flat = np.full((flat_h, flat_w), 255, np.uint8)
        flat[int(round(s)):int(round(s)) + inner.shape[0], int(round(s)):int(round(s)) + inner.shape[1]] = inner
    rot, _ = cv2.Rodrigues(np.asarray(pose[0], float))
    t = np.asarray(pose[1], float).reshape(3)
    # flat pixel (u, v) -> board point (X, Y) in squares: X = (u + 0.5) / s - 1
    to_board = np.array([[1 / s, 0.0, 0.5 / s - 1.0], [0.0, 1 / s, 0.5 / s - 1.0], [0.0, 0.0, 1.0]])
    g = camera.matrix @ np.column_stack([rot[:, 0], rot[:, 1], t]) @ to_board
    view = SceneCamera(camera, g / g[2, 2], supersample=supersample)
    mx, my = view.maps()
    # the flat drawing at the supersampled scale the maps expect, then the frame, box-averaged
    big = cv2.resize(flat.astype(np.float32), (flat_w * supersample, flat_h * supersample),
                     interpolation=cv2.INTER_NEAREST)
    if blur_px > 0:  # the optics' blur, in pixels of the drawing at the board's centre
        centre = np.array([(cols / 2 + 1) * s - 0.5, (rows / 2 + 1) * s - 0.5])
        step = view.project(centre + [[0.5, 0.0], [-0.5, 0.0]])
        big = cv2.GaussianBlur(big, (0, 0), blur_px * supersample / float(np.hypot(*(step[0] - step[1]))))
    out = cv2.remap(big, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=128.0)
    if supersample > 1:
        out = cv2.resize(out, camera.image_size, interpolation=cv2.INTER_AREA)
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)
