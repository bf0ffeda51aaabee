"""Floor coordinates from a tilted, distorting camera: ring centres on the floor plane.

Positions in pixels of a distorted, tilted image are not floor positions: the lens bends straight
lines, and a camera that is not perpendicular to the floor sees it through a projective map (the
far side smaller), which the lattice frame's similarity (rotation, scale, shift) cannot absorb.
The model (docs/architecture.md, "Camera geometry")::

    floor point q --G (homography)--> undistorted pixel --lens (CameraModel)--> measured pixel p

The lens comes from ``hexbug calibrate`` (:mod:`hexbug_tracking.calibration`); ``G`` from the rest
lattice itself (:func:`fit_floor_map`): the homography that takes the known rest positions of the
network (:func:`rest_positions`, in lattice spacings) to the measured ring centres after
undistortion, fitted to the per-node median positions of the recording, or to one reference frame
the user names (when the ladder is bent or frozen on average, filmed at rest in that frame). Floor
coordinates are in lattice spacings (``x_floor`` along the rest lattice's columns, ``y_floor`` along
its rows, node ``(row, col)`` at rest at ``(col, row)``), or in cm with a known spacing. A
homography needs four nodes not on one line: a 1 x L chain does not fix the floor plane.

**The ring centre is not the centre of the ring's image.** A circle seen at a tilt is an ellipse
(through a lens, not even that) whose centre is not the image of the circle's centre: the near side
is magnified more than the far side. The tracker fits two concentric circles to edge points found on
rays (:mod:`hexbug_tracking.detect.rings`), so what it measures is the centre of that fit to the
ring's image, offset from the image of the ring's centre by ``b`` (about ``r^2 tan(tilt) / f``:
0.03-0.1 px at 15 px radius and 10 deg, 4 times more at 30 px; barrel distortion adds as much).
:func:`ring_centre_bias` computes ``b`` from the model: the floor circles of the ring's radii around
a floor centre, mapped through ``G`` and the lens, intersected with the tracker's rays (same number,
same angles, cast from the centre), fitted by the tracker's least-squares concentric-circle fit.
The floor centre is then the point whose ring the tracker would have measured where it did:
``q = G^-1 undistort(p - b(q))``, a fixed point reached in two passes, since ``b`` changes over a
lattice spacing by a fraction of itself. ``b`` is smooth on the scale of the lattice, so it is
computed once, on a grid of floor points a quarter spacing apart, and interpolated (bilinear: the
exact fixed point to 3e-6 px); the homography is refitted to the corrected reference positions.
The whole step costs 0.15 ms per frame of a 2 x 12 ladder, 0.9 ms of a 6 x 30 one.

What the correction changes, and what it cannot. The homography is fitted to the same rings, so a
bias that varies smoothly across the frame is mostly absorbed by it: on a scene tilted by 10 deg with
barrel distortion the floor positions move by less than 0.001 px with or without the correction. The
fitted floor map, though, is the camera's own only with it (0.005-0.012 px from the scene's, against
0.055-0.059 px without): that matters for what uses the map itself (its pixels per floor unit, the
polarity's floor angle, a floor measured some other way). The model cannot know which rays the
tracker dropped (a spring, the Hexbug's body near the wall, an occluder): on an elliptical ring image
a one-sided loss of rays moves the fitted centre, 0.05-0.06 px rms at 28 px outer radius and 10 deg,
0.025 px at 15-21 px (where the tracker's own noise dominates). Only a ring fit in floor coordinates
(the edge points mapped to the floor before the concentric-circle fit) would be free of it.

Real rings have a height: the homography is then that of the plane of the ring tops, which is
where the ring centres are measured, and floor coordinates are positions in that plane.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
import pandas as pd

from .camera import CameraModel, distort_points, undistort_points
from .errors import CameraError, ParameterError

__all__ = ["FloorMap", "fit_floor_map", "apply_homography", "rest_positions", "ring_centre_bias", "floor_positions",
           "floor_angles", "floor_coordinates", "FLOOR_UNITS", "BIAS_GRID_STEP"]

#: Units of floor coordinates: lattice spacings, or cm (given the spacing in cm).
FLOOR_UNITS = ("lattice", "cm")
#: Step of the grid of floor points where the ring-centre bias is computed (lattice spacings).
BIAS_GRID_STEP = 0.25
#: Passes of the fixed point ``q = G^-1 undistort(p - b(q))``, and of refitting the homography.
_PASSES = 2


def rest_positions(structure) -> np.ndarray:
    """Rest positions of the nodes of a structure, lattice spacings: the one source of the floor frame.

    Parameters
    ----------
    structure : hexbug_tracking.io.metadata.Structure
        What was filmed (its :meth:`~hexbug_tracking.io.metadata.Structure.network`, positions over
        its lattice spacing).

    Returns
    -------
    (N, 2) float array
        Node ``row * L + col`` of a ladder at ``(col, row)``.

    Examples
    --------
    >>> from hexbug_tracking.io.metadata import Structure
    >>> rest_positions(Structure(2, 3))[[0, 4]].tolist()
    [[0.0, 0.0], [1.0, 1.0]]
    """
    net = structure.network()
    return np.asarray(net.positions, dtype=float) / float(getattr(net, "spacing", None) or 1.0)


@dataclass(frozen=True, eq=False)
class FloorMap:
    """Floor coordinates <-> measured pixels of one camera (module docstring).

    Parameters
    ----------
    homography : (3, 3) float array
        ``G``: floor coordinates (``units``) -> undistorted pixels (homogeneous).
    camera : CameraModel or None
        The lens; None for a distortion-free one.
    units : {"lattice", "cm"}
        Floor units: lattice spacings, or cm.
    spacing : float
        One lattice spacing in floor units (1 for ``"lattice"``).
    reference : str
        What the homography was fitted to (``"median positions"``, ``"frame N"``).
    residual_px : float
        Rms distance of the reference positions from the fitted rest lattice, pixels.
    n_fitted : int
        Nodes in the fit.
    centre_px : (2,) float array, optional
        The pixel where :meth:`px_per_unit` is taken by default (the frame's centre); default the
        camera's image centre, else the image of the floor origin.

    Examples
    --------
    >>> import numpy as np
    >>> rest = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [2.0, 0.0], [2.0, 1.0]])
    >>> fmap = fit_floor_map(100.0 * rest + [50.0, 40.0], rest)   # a camera straight above
    >>> fmap.to_floor([[150.0, 140.0]]).round(9).tolist(), round(fmap.px_per_unit(), 6)
    ([[1.0, 1.0]], 100.0)
    """

    homography: np.ndarray
    camera: CameraModel | None = None
    units: str = "lattice"
    spacing: float = 1.0
    reference: str = "median positions"
    residual_px: float = 0.0
    n_fitted: int = 0
    centre_px: tuple | None = None
    _inverse: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        g = np.array(self.homography, dtype=float)
        if g.shape != (3, 3) or not np.all(np.isfinite(g)) or abs(np.linalg.det(g)) < 1e-300:
            raise CameraError("the floor homography must be an invertible 3 x 3 matrix")
        g = g / g[2, 2]
        g.setflags(write=False)
        object.__setattr__(self, "homography", g)
        object.__setattr__(self, "_inverse", np.linalg.inv(g))
        if self.units not in FLOOR_UNITS:
            raise ParameterError(f"floor units must be one of {', '.join(FLOOR_UNITS)}, got {self.units!r}")
        if self.centre_px is None:
            if self.camera is not None:
                w, h = self.camera.image_size
                centre = ((w - 1) / 2, (h - 1) / 2)
            else:
                centre = tuple(apply_homography(g, np.zeros(2)))
            object.__setattr__(self, "centre_px", tuple(float(v) for v in centre))

    def to_image(self, points) -> np.ndarray:
        """Floor coordinates (..., 2) -> measured pixels (..., 2)."""
        p = apply_homography(self.homography, np.asarray(points, dtype=float))
        return p if self.camera is None else distort_points(self.camera, p)

    def to_floor(self, points) -> np.ndarray:
        """Measured pixels (..., 2) -> floor coordinates (..., 2) (of the points themselves, no ring model)."""
        p = np.asarray(points, dtype=float)
        return apply_homography(self._inverse, p if self.camera is None else undistort_points(self.camera, p))

    def jacobian(self, points, *, step: float = 1e-4) -> np.ndarray:
        """``d pixel / d floor`` at floor points (..., 2): (..., 2, 2) (central differences, ``step`` spacings)."""
        q = np.asarray(points, dtype=float)
        h = step * self.spacing
        cols = [(self.to_image(q + h * e) - self.to_image(q - h * e)) / (2 * h) for e in np.eye(2)]
        return np.stack(cols, axis=-1)

    def px_per_unit(self, image_point=None) -> float:
        """Pixels per floor unit at a pixel (default :attr:`centre_px`, the frame's centre):
        ``sqrt(|det J|)``, the scale that turns floor errors into pixels."""
        q = self.to_floor(np.asarray(self.centre_px if image_point is None else image_point, dtype=float))
        return float(math.sqrt(abs(np.linalg.det(self.jacobian(q)))))

    def to_dict(self) -> dict:
        """Plain JSON data (what the tracks metadata stores under ``camera.calibration["floor"]``)."""
        return {"homography": self.homography.tolist(), "units": self.units, "spacing": self.spacing,
                "reference": self.reference, "residual_px": self.residual_px, "n_fitted": self.n_fitted,
                "centre_px": list(self.centre_px), "px_per_unit": self.px_per_unit(),
                "note": "homography: floor coordinates (units) -> undistorted pixels; floor node (row, col) at "
                        "rest at (col, row) x spacing"}


def apply_homography(h, points) -> np.ndarray:
    """A (3, 3) homography applied to (..., 2) points (homogeneous division; NaN stays NaN).

    Examples
    --------
    >>> apply_homography([[2.0, 0, 1], [0, 2.0, 0], [0, 0, 1]], [[1.0, 1.0]]).tolist()
    [[3.0, 2.0]]
    """
    h = np.asarray(h, dtype=float)
    points = np.asarray(points, dtype=float)
    w = points[..., 0] * h[2, 0] + points[..., 1] * h[2, 1] + h[2, 2]
    x = (points[..., 0] * h[0, 0] + points[..., 1] * h[0, 1] + h[0, 2]) / w
    y = (points[..., 0] * h[1, 0] + points[..., 1] * h[1, 1] + h[1, 2]) / w
    return np.stack([x, y], axis=-1)


def fit_floor_map(positions, rest, *, camera: CameraModel | None = None, units: str = "lattice",
                  spacing: float = 1.0, reference: str = "median positions", centre_px=None) -> FloorMap:
    """The homography taking the rest lattice to measured ring centres (after undistortion).

    Parameters
    ----------
    positions : (N, 2) float array, pixels
        Measured centres of the nodes in the reference (median positions or one frame); NaN rows
        are left out.
    rest : (N, 2) float array, floor units
        Their rest positions (:func:`rest_positions` times ``spacing``).
    camera : CameraModel, optional
        The lens (None: distortion-free).
    units, spacing, reference, centre_px
        Stored in the :class:`FloorMap` (``centre_px`` default: the camera's image centre, else the
        centroid of ``positions``).

    Returns
    -------
    FloorMap

    Raises
    ------
    CameraError
        Fewer than four nodes, or nodes on one line (a homography is not fixed by them).

    Examples
    --------
    >>> import numpy as np
    >>> rest = np.array([[c, r] for r in range(2) for c in range(3)], float)
    >>> seen = np.array([[100.0 + 80 * c - 4 * r * c, 50.0 + 70 * r] for c, r in rest])  # a tilted view
    >>> fmap = fit_floor_map(seen, rest)
    >>> bool(np.abs(fmap.to_floor(seen) - rest).max() < 1e-9), fmap.n_fitted
    (True, 6)
    """
    import cv2

    p = np.asarray(positions, dtype=float).reshape(-1, 2)
    q = np.asarray(rest, dtype=float).reshape(-1, 2)
    ok = np.isfinite(p).all(axis=1) & np.isfinite(q).all(axis=1)
    if ok.sum() < 4:
        raise CameraError(f"only {int(ok.sum())} nodes seen in the {reference}: the floor homography needs at least 4 "
                          "(name another --reference-frame)")
    qc = q[ok] - q[ok].mean(axis=0)
    sv = np.linalg.svd(qc, compute_uv=False)
    if sv[1] < 1e-6 * sv[0]:
        raise CameraError("the nodes' rest positions lie on one line (a 1 x L chain): the floor plane cannot be "
                          "recovered from them; track without --camera, or film a lattice with W >= 2")
    und = p[ok] if camera is None else undistort_points(camera, p[ok])
    g, _ = cv2.findHomography(q[ok], und, 0)
    if g is None:
        raise CameraError(f"no floor homography fits the {reference}; check --width/--length")
    if centre_px is None and camera is None:
        centre_px = tuple(p[ok].mean(axis=0))
    fmap = FloorMap(g, camera, units, float(spacing), reference, 0.0, int(ok.sum()), centre_px)
    resid = float(np.sqrt(np.mean(np.sum((fmap.to_image(q[ok]) - p[ok]) ** 2, axis=1))))
    return replace(fmap, residual_px=resid)


def ring_centre_bias(floor_map: FloorMap, centres, radii, *, n_angles: int) -> np.ndarray:
    """Where the tracker measures a ring minus the image of its centre, pixels (the ellipse-centre bias).

    Parameters
    ----------
    floor_map : FloorMap
    centres : (M, 2) float array
        Ring centres on the floor, floor units.
    radii : (2,) float array
        ``(r_in, r_out)`` of the ring wall's edges on the floor, floor units.
    n_angles : int
        Rays per ring (the tracker's ``--rays``).

    Returns
    -------
    (M, 2) float array, pixels
        The centre of the tracker's concentric-circle fit to the ring's image (edge points where its
        rays, cast at angles ``2 pi k / n_angles`` from the centre's image, cross the images of the
        two edge circles) minus the image of the centre.

    Examples
    --------
    >>> import numpy as np
    >>> from hexbug_tracking.camera import CameraModel
    >>> rest = np.array([[c, r] for r in range(2) for c in range(3)], float)
    >>> flat = fit_floor_map(100.0 * rest, rest)               # straight above: no bias
    >>> bool(np.abs(ring_centre_bias(flat, rest, (0.25, 0.28), n_angles=96)).max() < 1e-9)
    True
    >>> seen = np.array([[100.0 + 80 * c - 6 * r * c, 50.0 + 70 * r] for c, r in rest])  # tilted
    >>> b = ring_centre_bias(fit_floor_map(seen, rest), rest, (0.25, 0.28), n_angles=96)
    >>> bool(0.005 < np.abs(b).max() < 0.5)
    True
    """
    c = np.asarray(centres, dtype=float).reshape(-1, 2)
    r_in, r_out = (float(v) for v in radii)
    origin = floor_map.to_image(c)  # rays cast from the centre's image
    jac = floor_map.jacobian(c)
    a = 2 * np.pi * np.arange(int(n_angles)) / int(n_angles)
    u = np.stack([np.cos(a), np.sin(a)], axis=-1)  # (n, 2)
    # first guess: the floor direction of each ray through the local affine map
    d = np.linalg.inv(jac)[:, None] @ u[None, :, :, None]  # (M, n, 2, 1)
    psi0 = np.arctan2(d[..., 1, 0], d[..., 0, 0])
    points = []
    for r in (r_out, r_in):
        psi = psi0.copy()
        for _ in range(6):  # Newton on the ray's angle, derivative from the centre's Jacobian
            e = np.stack([np.cos(psi), np.sin(psi)], axis=-1)
            p = floor_map.to_image(c[:, None, :] + r * e) - origin[:, None, :]
            g = p[..., 0] * u[:, 1] - p[..., 1] * u[:, 0]
            dpx = r * (jac[:, None, 0, 1] * e[..., 0] - jac[:, None, 0, 0] * e[..., 1])  # d p / d psi
            dpy = r * (jac[:, None, 1, 1] * e[..., 0] - jac[:, None, 1, 0] * e[..., 1])
            psi = psi - g / (dpx * u[:, 1] - dpy * u[:, 0])
        e = np.stack([np.cos(psi), np.sin(psi)], axis=-1)
        points.append(floor_map.to_image(c[:, None, :] + r * e))
    return _concentric_fit(points[0], points[1], origin) - origin


def _concentric_fit(outer, inner, start) -> np.ndarray:
    """Centres (M, 2) of least-squares concentric-circle fits (radii free) to (M, n, 2) outer and
    inner edge points: the tracker's fit (:func:`hexbug_tracking.detect.rings._fit_concentric`)
    without its outlier rejection (the model has no outliers), batched over rings."""
    pts = np.concatenate([outer, inner], axis=1)
    n = outer.shape[1]
    is_out = np.r_[np.ones(n), np.zeros(inner.shape[1])]
    c = np.array(start, dtype=float)
    radius = np.stack([np.hypot(*(outer - c[:, None]).transpose(2, 0, 1)).mean(axis=1),
                       np.hypot(*(inner - c[:, None]).transpose(2, 0, 1)).mean(axis=1)], axis=1)
    for _ in range(8):
        dx = pts - c[:, None, :]
        rho = np.hypot(dx[..., 0], dx[..., 1])
        res = rho - np.where(is_out > 0, radius[:, :1], radius[:, 1:])
        jac = np.concatenate([-dx / rho[..., None], -np.broadcast_to(np.stack([is_out, 1 - is_out], axis=-1),
                                                                     dx.shape)], axis=-1)
        jt = jac.transpose(0, 2, 1)
        step = np.linalg.solve(jt @ jac, -(jt @ res[..., None]))
        c = c + step[:, :2, 0]
        radius = radius + step[:, 2:, 0]
        if np.abs(step[:, :2]).max() < 1e-10:
            break
    return c


class _BiasGrid:
    """:func:`ring_centre_bias` on a grid of floor points, interpolated (bilinear) anywhere."""

    def __init__(self, floor_map: FloorMap, radii, n_angles: int, lo, hi):
        from scipy.interpolate import RegularGridInterpolator

        step = BIAS_GRID_STEP * floor_map.spacing
        xs = np.arange(lo[0], hi[0] + step / 2, step)
        ys = np.arange(lo[1], hi[1] + step / 2, step)
        grid = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1)
        bias = ring_centre_bias(floor_map, grid.reshape(-1, 2), radii, n_angles=n_angles).reshape(grid.shape)
        self._interp = RegularGridInterpolator((xs, ys), bias, bounds_error=False, fill_value=None)
        self._lo, self._hi = np.array([xs[0], ys[0]]), np.array([xs[-1], ys[-1]])

    def __call__(self, q: np.ndarray) -> np.ndarray:
        out = np.full(q.shape, np.nan)
        ok = np.isfinite(q).all(axis=-1)
        out[ok] = self._interp(np.clip(q[ok], self._lo, self._hi))
        return out


def floor_positions(floor_map: FloorMap, centres, *, radii=None, n_angles: int = 96, bounds=None) -> np.ndarray:
    """Floor positions of the ring centres the tracker measured at ``centres``.

    Parameters
    ----------
    floor_map : FloorMap
    centres : (..., 2) float array, pixels
        Measured ring centres; NaN stays NaN.
    radii : (2,) float array, floor units, optional
        ``(r_in, r_out)`` of the rings on the floor: with them each centre is corrected for the
        ellipse-centre bias (module docstring); without them it is mapped as a point.
    n_angles : int
        The tracker's rays per ring.
    bounds : ((2,), (2,)) floor units, optional
        Corners of the floor region of the bias grid (default: the centres' own range and a grid step).

    Returns
    -------
    (..., 2) float array, floor units

    Examples
    --------
    >>> import numpy as np
    >>> rest = np.array([[c, r] for r in range(2) for c in range(3)], float)
    >>> seen = np.array([[100.0 + 80 * c - 6 * r * c, 50.0 + 70 * r] for c, r in rest])
    >>> fmap = fit_floor_map(seen, rest)
    >>> measured = fmap.to_image(rest) + ring_centre_bias(fmap, rest, (0.25, 0.28), n_angles=96)
    >>> bool(np.abs(floor_positions(fmap, measured, radii=(0.25, 0.28)) - rest).max() < 1e-6)
    True
    """
    m = np.asarray(centres, dtype=float)
    if radii is None:
        return floor_map.to_floor(m)
    if bounds is None:
        q = floor_map.to_floor(m)
        finite = q[np.isfinite(q).all(axis=-1)]
        if not len(finite):
            return q
        pad = BIAS_GRID_STEP * floor_map.spacing
        bounds = finite.min(axis=0) - pad, finite.max(axis=0) + pad
    return _corrected(floor_map, m, _BiasGrid(floor_map, radii, n_angles, *bounds))


def _corrected(floor_map: FloorMap, m: np.ndarray, bias: _BiasGrid) -> np.ndarray:
    """The fixed point ``q = G^-1 undistort(m - b(q))``: floor centres of rings measured at ``m``."""
    q = floor_map.to_floor(m)
    for _ in range(_PASSES):
        q = floor_map.to_floor(m - bias(q))
    return q


def _floor_radii(floor_map: FloorMap, ref_px: np.ndarray, ring: dict) -> tuple[float, float]:
    """The ring model's radii (pixels, median of the first frame's rings) on the floor: divided by
    the median scale (pixels per floor unit) at the reference's rings."""
    seen = np.isfinite(ref_px).all(axis=1)
    scale = float(np.median(np.sqrt(np.abs(np.linalg.det(floor_map.jacobian(floor_map.to_floor(ref_px[seen])))))))
    return float(ring["r_in"]) / scale, float(ring["r_out"]) / scale


def floor_angles(floor_map: FloorMap, centres, theta) -> np.ndarray:
    """Polarity angles on the floor of Hexbugs at floor points ``centres`` (..., 2) whose image
    angles (radians, ``atan2(dy, dx)`` in the image) are ``theta`` (...): the direction of the
    floor step that the image step along ``theta`` comes from; wrapped to (-pi, pi], NaN stays NaN.

    Examples
    --------
    >>> import numpy as np
    >>> rest = np.array([[c, r] for r in range(2) for c in range(3)], float)
    >>> squeezed = fit_floor_map(rest * [100.0, 50.0], rest)      # the floor seen at half height
    >>> np.degrees(floor_angles(squeezed, [[1.0, 1.0]], [np.radians(45.0)])).round(6).tolist()
    [63.434949]
    """
    from .io.tracks import wrap_angle

    q = np.asarray(centres, dtype=float)
    theta = np.asarray(theta, dtype=float)
    jac = floor_map.jacobian(q)
    a, b, c, d = jac[..., 0, 0], jac[..., 0, 1], jac[..., 1, 0], jac[..., 1, 1]
    ux, uy = np.cos(theta), np.sin(theta)
    sign = np.sign(a * d - b * c)  # the inverse Jacobian's direction: adjugate times the determinant's sign
    return wrap_angle(np.arctan2(sign * (a * uy - c * ux), sign * (d * ux - b * uy)))


def _check_options(reference_frame, spacing_cm, frames):
    if spacing_cm is not None and not (isinstance(spacing_cm, (int, float)) and math.isfinite(spacing_cm)
                                       and spacing_cm > 0):
        raise ParameterError(f"--spacing-cm must be the lattice spacing in cm (> 0), got {spacing_cm!r}")
    if reference_frame is not None:
        if not isinstance(reference_frame, (int, np.integer)) or int(reference_frame) not in frames:
            raise ParameterError(f"--reference-frame {reference_frame!r} is not a frame of the tracks "
                                 f"(frames {frames.min()}..{frames.max()})")


def floor_coordinates(table: pd.DataFrame, camera: CameraModel | None = None, *, reference_frame: int | None = None,
                      spacing_cm: float | None = None, image_size=None, correct_centres: bool = True) -> pd.DataFrame:
    """The tracks table with the ring centres on the floor: new columns ``x_floor``, ``y_floor``.

    Parameters
    ----------
    table : DataFrame
        A tracks table of ``hexbug track`` (pixels): ``x``, ``y`` are the measured ring centres; its
        metadata gives the structure, the rays and the ring radii (``parameters["ring_model"]``).
    camera : CameraModel, optional
        The lens (``hexbug calibrate``); None: a distortion-free lens (the homography alone).
    reference_frame : int, optional
        Fit the floor homography to this frame's positions (the ladder filmed at rest there) instead
        of the per-node medians (right when the ladder swings about its rest shape).
    spacing_cm : float, optional
        The rest lattice spacing in cm: floor coordinates in cm instead of lattice spacings.
    image_size : (int, int), optional
        ``(width, height)`` of the video (pixels): checked against the camera's, and its centre is
        where the floor map's pixels per floor unit are taken (default: the camera's image centre,
        or without a camera the reference positions' centroid).
    correct_centres : bool
        Correct each centre for the ellipse-centre bias (module docstring); False maps the measured
        centres as points (what a plain homography gives).

    Returns
    -------
    DataFrame
        The table with ``x_floor``, ``y_floor`` (floor units; NaN where ``x`` is NaN) and
        ``theta_floor`` (the polarity on the floor, :func:`floor_angles`, radians); its metadata's
        ``camera.calibration`` holds ``camera`` (the lens) and ``floor`` (:meth:`FloorMap.to_dict`,
        ``units``, the radii used); :func:`~hexbug_tracking.arrays.tracks_to_arrays` then uses them.

    Raises
    ------
    ParameterError
        A ``spacing_cm`` that is not a length, a ``reference_frame`` not in the table, a table not
        in pixels.
    CameraError
        A camera calibrated for another image size; too few nodes in the reference.

    Examples
    --------
    >>> from hexbug_tracking import read_tracks, sample_data_dir, tracks_metadata
    >>> tracks = read_tracks(sample_data_dir() / "sample_tracks.parquet")
    >>> floor = floor_coordinates(tracks, spacing_cm=8.5)
    >>> rest = floor.groupby("node")[["x_floor", "y_floor"]].median() / 8.5  # lattice spacings
    >>> rest.loc[[0, 23]].round(2).to_numpy().tolist()
    [[0.0, 0.0], [11.0, 1.0]]
    >>> tracks_metadata(floor).camera.calibration["floor"]["units"]
    'cm'
    """
    from .io.tracks import as_tracks, tracks_metadata

    table = as_tracks(table)
    meta = tracks_metadata(table)
    if meta.units != "px":
        raise ParameterError(f"floor coordinates are computed from pixel positions; this table is in {meta.units!r}")
    frame_col = table["frame"].to_numpy()
    frames = np.unique(frame_col)
    _check_options(reference_frame, spacing_cm, frames)
    if camera is not None and image_size is not None and tuple(int(v) for v in image_size) != camera.image_size:
        raise CameraError(f"the camera was calibrated for {camera.image_size[0]} x {camera.image_size[1]} images, "
                          f"the video is {int(image_size[0])} x {int(image_size[1])}; calibrate at the video's "
                          "resolution")
    n = meta.structure.n_nodes
    units, spacing = ("lattice", 1.0) if spacing_cm is None else ("cm", float(spacing_cm))
    rest = rest_positions(meta.structure) * spacing
    xy = table[["x", "y"]].to_numpy(float)
    node = table["node"].to_numpy()
    ref_px = np.full((n, 2), np.nan)
    if reference_frame is None:
        med = table[["node", "x", "y"]].groupby("node").median()
        ref_px[med.index.to_numpy()] = med.to_numpy(float)
        reference = "median positions"
    else:
        sel = frame_col == int(reference_frame)
        ref_px[node[sel]] = xy[sel]
        reference = f"frame {int(reference_frame)}"
    centre = None if image_size is None else ((image_size[0] - 1) / 2, (image_size[1] - 1) / 2)
    fmap = fit_floor_map(ref_px, rest, camera=camera, units=units, spacing=spacing, reference=reference,
                         centre_px=centre)
    ring = (meta.parameters or {}).get("ring_model") or {}
    n_angles = int((meta.parameters or {}).get("n_angles") or 96)
    radii = None
    if correct_centres and ring.get("r_in") and ring.get("r_out"):
        # the bias from the first homography: refitting moves it by a fraction of the bias itself,
        # which changes the bias by ~1e-4 of itself
        radii = _floor_radii(fmap, ref_px, ring)
        bias = _BiasGrid(fmap, radii, n_angles, rest.min(axis=0) - spacing, rest.max(axis=0) + spacing)
        for _ in range(_PASSES):  # the homography of the reference rings' floor centres, not of their images
            fmap = fit_floor_map(ref_px - bias(_corrected(fmap, ref_px, bias)), rest, camera=camera, units=units,
                                 spacing=spacing, reference=reference, centre_px=fmap.centre_px)
        q = _corrected(fmap, xy, bias)
    else:
        q = fmap.to_floor(xy)
    out = table.copy()
    out["x_floor"], out["y_floor"] = q[:, 0], q[:, 1]
    out["theta_floor"] = floor_angles(fmap, q, table["theta"].to_numpy(float))
    floor = {**fmap.to_dict(), "correct_centres": radii is not None,
             "ring_radii_floor": None if radii is None else list(radii)}
    calibration = {"camera": None if camera is None else camera.to_dict(), "floor": floor}
    out.attrs = {**table.attrs, "metadata": meta.replace(camera=replace(meta.camera, calibration=calibration))}
    return out
