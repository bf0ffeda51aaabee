"""Camera calibration from images of a checkerboard or a ChArUco board (OpenCV's calibration).

:func:`calibrate_camera` finds the board's corners in each image (:func:`find_board`: a
checkerboard's inner corners, which must all be in view; or the corners between a ChArUco board's
squares, ``cv2.aruco.CharucoDetector``, which this opencv-python-headless 5.1 build has, so partly
hidden boards count too), then fits the pinhole model
with OpenCV's distortion ``(k1, k2, p1, p2, k3)`` to all views (``cv2.calibrateCamera``) and
returns a :class:`~hexbug_tracking.camera.CameraModel` with the RMS reprojection error. The board
is described by its squares: ``pattern = (columns, rows)`` of squares as counted on the printed board
(a 10 x 7 checkerboard has 9 x 6 inner corners). The square size only sets the unit of the board
poses; the intrinsics and the distortion do not depend on it.

Good calibration images: 10 to 20 views of the flat board, tilted by 20-45 degrees in different
directions, at several distances, covering the whole frame (the corners most of all: that is where
the distortion is), in focus and without motion blur, at the resolution the experiment is filmed.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .camera import CameraModel
from .errors import CameraError, ParameterError

__all__ = ["calibrate_camera", "find_board", "parse_pattern", "BOARDS", "MIN_IMAGES", "ARUCO_DICTIONARY"]

#: Boards :func:`calibrate_camera` knows.
BOARDS = ("checkerboard", "charuco")
#: Fewest usable views: each gives 6 pose parameters, the camera has 9 (fx, fy, cx, cy, 5 distortion).
MIN_IMAGES = 3
#: The ``cv2.aruco`` dictionary of a ChArUco board by default (OpenCV's tutorials' boards).
ARUCO_DICTIONARY = "DICT_4X4_50"
#: Fewest ChArUco corners for a view to count.
_MIN_CHARUCO_CORNERS = 6
#: Sub-pixel refinement of the corners: until they move by less than 1e-4 px, at most 50 steps.
_SUBPIX_CRITERIA = (3, 50, 1e-4)  # cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT


def parse_pattern(pattern) -> tuple[int, int]:
    """``(columns, rows)`` of squares from ``"COLSxROWS"`` text or a pair (both at least 3).

    Examples
    --------
    >>> parse_pattern("10x7"), parse_pattern((8, 6))
    ((10, 7), (8, 6))
    """
    try:
        cols, rows = (int(v) for v in (pattern.lower().split("x") if isinstance(pattern, str) else pattern))
    except (TypeError, ValueError):
        cols = rows = 0
    if cols < 3 or rows < 3:
        raise ParameterError(f"--pattern must be COLSxROWS squares of the board, both >= 3 (e.g. 10x7 for a "
                             f"checkerboard with 9 x 6 inner corners), got {pattern!r}")
    return cols, rows


def _charuco_board(pattern, marker_fraction, dictionary):
    import cv2

    aruco = cv2.aruco
    if not hasattr(aruco, dictionary) or not dictionary.startswith("DICT_"):
        raise ParameterError(f"unknown ArUco dictionary {dictionary!r}; use one of cv2.aruco's DICT_* names, "
                             f"e.g. {ARUCO_DICTIONARY}")
    if not 0 < marker_fraction < 1:
        raise ParameterError(f"the marker side is a fraction of the square side in (0, 1), got {marker_fraction}")
    return aruco.CharucoBoard(pattern, 1.0, float(marker_fraction), aruco.getPredefinedDictionary(getattr(aruco,
                                                                                                        dictionary)))


def find_board(image, *, board: str = "checkerboard", pattern=(10, 7), marker_fraction: float = 0.7,
               dictionary: str = ARUCO_DICTIONARY):
    """The board's corners in one image: image points (K, 2) px and board points (K, 3) in squares, or None.

    A checkerboard's inner corners come from ``cv2.findChessboardCorners`` refined by
    ``cv2.cornerSubPix`` (0.015 px rms on views blurred like by a lens, against 0.045 px for
    ``cv2.findChessboardCornersSB``, which is the fallback when the classic detector fails); a
    ChArUco board's from ``cv2.aruco.CharucoDetector``.

    Parameters
    ----------
    image : (H, W) or (H, W, 3) uint8 array
    board : {"checkerboard", "charuco"}
    pattern : (int, int)
        Squares across and down.
    marker_fraction, dictionary
        A ChArUco board's marker side (fraction of the square) and ``cv2.aruco`` dictionary.

    Returns
    -------
    (image_points, board_points) or None
        None when the board is not found (a checkerboard must be seen whole).

    Examples
    --------
    >>> import numpy as np
    >>> square = 30
    >>> yy, xx = np.mgrid[0:9 * square, 0:12 * square] // square
    >>> img = np.where((yy >= 1) & (yy <= 7) & (xx >= 1) & (xx <= 10) & ((xx + yy) % 2 == 0), 0, 255).astype(np.uint8)
    >>> pts, obj = find_board(img, pattern=(10, 7))
    >>> pts.shape, obj.shape
    ((54, 2), (54, 3))
    """
    import cv2

    gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    cols, rows = pattern
    if board == "checkerboard":
        inner = (cols - 1, rows - 1)
        found, corners = cv2.findChessboardCorners(gray, inner, flags=cv2.CALIB_CB_ADAPTIVE_THRESH
                                                   | cv2.CALIB_CB_NORMALIZE_IMAGE)
        if found:  # refined on the grey levels: window a quarter of a square, at most 21 x 21 pixels
            c = corners.reshape(rows - 1, cols - 1, 2)
            spacing = float(np.median(np.hypot(*(c[:, 1:] - c[:, :-1]).reshape(-1, 2).T)))
            half = int(np.clip(round(spacing / 4), 2, 10))
            corners = cv2.cornerSubPix(gray, corners, (half, half), (-1, -1), _SUBPIX_CRITERIA)
        else:  # OpenCV's sector-based detector finds boards the classic one misses (less accurate here)
            found, corners = cv2.findChessboardCornersSB(gray, inner, flags=cv2.CALIB_CB_EXHAUSTIVE
                                                         | cv2.CALIB_CB_ACCURACY)
        if not found:
            return None
        grid = np.mgrid[1:cols, 1:rows].T.reshape(-1, 2).astype(float)  # inner corner (i, j) at (i, j) squares
        return corners.reshape(-1, 2).astype(float), np.column_stack([grid, np.zeros(len(grid))])
    if board == "charuco":
        b = _charuco_board(pattern, marker_fraction, dictionary)
        corners, ids, _, _ = cv2.aruco.CharucoDetector(b).detectBoard(gray)
        if ids is None or len(ids) < _MIN_CHARUCO_CORNERS:
            return None
        obj, img = b.matchImagePoints(corners, ids)
        return img.reshape(-1, 2).astype(float), obj.reshape(-1, 3).astype(float)
    raise ParameterError(f"--board must be one of {', '.join(BOARDS)}, got {board!r}")


#: Image files a folder of calibration views may hold.
_IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp")


def _expand(item) -> list:
    """An image, or a folder's image files (sorted by name)."""
    if isinstance(item, (str, os.PathLike)) and Path(item).is_dir():
        files = sorted(f for f in Path(item).iterdir() if f.suffix.lower() in _IMAGE_SUFFIXES)
        if not files:
            raise CameraError(f"{item}: the folder holds no images ({', '.join(_IMAGE_SUFFIXES)})")
        return files
    return [item]


def _read(path) -> np.ndarray:
    import cv2

    from .io import video  # noqa: F401  (silences OpenCV's own log lines: the error below is the one line)

    path = Path(path)
    if not path.is_file():
        raise CameraError(f"{path}: no such image")
    image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise CameraError(f"{path}: cannot be read as an image (PNG, JPEG, TIFF, BMP, ...)")
    return image


def calibrate_camera(images, *, board: str = "checkerboard", pattern=(10, 7), square_mm: float | None = None,
                     marker_fraction: float = 0.7, dictionary: str = ARUCO_DICTIONARY, progress: bool = False):
    """Intrinsics and lens distortion from views of a calibration board (module docstring).

    Parameters
    ----------
    images : sequence of paths or (H, W[, 3]) uint8 arrays
        Views of the board, all of one size (the video's resolution); a folder stands for its images.
    board : {"checkerboard", "charuco"}
    pattern : (int, int) or str
        Squares across and down (``"10x7"``).
    square_mm : float, optional
        Side of a square (mm); only the unit of the board poses in the report (default: squares).
    marker_fraction, dictionary
        A ChArUco board's marker side (fraction of the square) and ``cv2.aruco`` dictionary.
    progress : bool
        Show a progress bar over the images.

    Returns
    -------
    camera : CameraModel
        With ``rms_px`` and ``calibration`` (board, pattern, images used and each one's RMS error).
    report : dict
        ``images`` (given), ``used``, ``rejected`` (names of the views without the board),
        ``rms_px``, ``per_image_rms_px``.

    Raises
    ------
    CameraError
        An unreadable image, images of different sizes, fewer than :data:`MIN_IMAGES` views with the
        board (none: the pattern or the board type is probably wrong), a calibration that fails.
    ParameterError
        A bad pattern, board type, square size or ChArUco option.

    Examples
    --------
    >>> import cv2, numpy as np
    >>> k = np.array([[700.0, 0, 319.5], [0, 700.0, 239.5], [0, 0, 1]])  # a distortion-free camera
    >>> board = np.pad(np.kron(np.indices((7, 10)).sum(0) % 2 * 255, np.ones((40, 40))), 40, constant_values=255)
    >>> def view(rx, ry):  # the 10 x 7 board (40 px per square) tilted by (rx, ry) rad, 17 squares away
    ...     r = cv2.Rodrigues(np.array([rx, ry, 0.0]))[0]
    ...     h = k @ np.column_stack([r[:, 0], r[:, 1], [-5.0, -3.5, 17.0]]) @ [[1 / 40, 0, -1], [0, 1 / 40, -1], [0, 0, 1]]
    ...     return cv2.warpPerspective(board.astype(np.uint8), h, (640, 480), borderValue=128)
    >>> views = [view(a, b) for a, b in [(0.4, 0), (-0.4, 0), (0, 0.4), (0, -0.4), (0.3, 0.3)]]
    >>> camera, report = calibrate_camera(views, pattern=(10, 7))
    >>> len(report["used"]), bool(abs(camera.focal_px / 700 - 1) < 0.01), bool(report["rms_px"] < 0.1)
    (5, True, True)
    """
    import cv2

    from .progress import progress as progress_bar

    if board not in BOARDS:
        raise ParameterError(f"--board must be one of {', '.join(BOARDS)}, got {board!r}")
    pattern = parse_pattern(pattern)
    if square_mm is not None and not (isinstance(square_mm, (int, float)) and np.isfinite(square_mm) and square_mm > 0):
        raise ParameterError(f"--square-mm must be the side of a square in mm (> 0), got {square_mm!r}")
    if board == "charuco":
        _charuco_board(pattern, marker_fraction, dictionary)  # checks the options before any image is read
    images = [f for im in images for f in _expand(im)]
    if not images:
        raise CameraError("no calibration images given")
    names = [str(im) if isinstance(im, (str, os.PathLike)) else f"image {k}" for k, im in enumerate(images)]
    size = None
    obj_points, img_points, used, rejected = [], [], [], []
    for name, im in progress_bar(list(zip(names, images)), desc="finding the board", disable=None if progress else True):
        image = _read(im) if isinstance(im, (str, os.PathLike)) else np.asarray(im)
        if image.dtype != np.uint8 or image.ndim not in (2, 3):
            raise CameraError(f"{name}: expected an 8-bit grey or colour image, got {image.dtype} {image.shape}")
        shape = (image.shape[1], image.shape[0])
        if size is None:
            size = shape
        elif shape != size:
            raise CameraError(f"{name} is {shape[0]} x {shape[1]}, the first image {size[0]} x {size[1]}: calibrate "
                              "with images of one size (the video's)")
        found = find_board(image, board=board, pattern=pattern, marker_fraction=marker_fraction, dictionary=dictionary)
        if found is None:
            rejected.append(name)
            continue
        img_points.append(found[0].astype(np.float32))
        obj_points.append((found[1] * (square_mm or 1.0)).astype(np.float32))
        used.append(name)
    what = (f"a {pattern[0]} x {pattern[1]}-square {board}" + (f" ({pattern[0] - 1} x {pattern[1] - 1} inner corners)"
                                                              if board == "checkerboard" else ""))
    if not used:
        raise CameraError(f"none of the {len(images)} images shows {what}: check --pattern (squares across x down, "
                          "as counted on the board) and --board")
    if len(used) < MIN_IMAGES:
        raise CameraError(f"only {len(used)} of the {len(images)} images show {what}; need at least {MIN_IMAGES} "
                          "views (better 10-20, tilted different ways, covering the frame's corners)")
    try:
        rms, k, dist, rvecs, tvecs = cv2.calibrateCamera(obj_points, img_points, size, None, None)
    except cv2.error as exc:
        raise CameraError(f"OpenCV's calibration failed on the {len(used)} views ({str(exc).strip().splitlines()[-1]})")\
            from None
    per_image = []
    for obj, img, r, t in zip(obj_points, img_points, rvecs, tvecs):
        proj, _ = cv2.projectPoints(obj, r, t, k, dist)
        per_image.append(float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - img) ** 2, axis=1)))))
    info = {"board": board, "pattern_squares": list(pattern), "square_mm": square_mm, "images_used": len(used),
            "images_given": len(images), "used": used, "rejected": rejected, "per_image_rms_px": per_image}
    camera = CameraModel(k, np.asarray(dist, float).reshape(-1)[:5], size, float(rms), info)
    report = {"images": len(images), "used": used, "rejected": rejected, "rms_px": float(rms),
              "per_image_rms_px": per_image}
    return camera, report
