"""The ladder's geometry in the coordinates of a tracks table: its lattice frame, and quantities measured in it.

:func:`lattice_frame` fits the ideal W x L square lattice to node positions (a similarity
transform: rotation, spacing, shift; 2D Procrustes, closed form): to the exact reference positions
when the table carries them (simulations, scene truth), else to the per-node median positions of
the recording. Its :class:`LatticeFrame` gives ``e_par`` (along the ladder's long axis) and
``e_perp`` (across it): for a video they are estimated from the tracked lattice, never assumed to be
the image axes. The analysis (:mod:`hexbug_tracking.analysis`) and the fit (:mod:`modelfit.fit`)
both use this one fit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import LatticeError
from .trig import sin_cos

__all__ = ["LatticeFrame", "lattice_frame", "displacements", "polarity_components", "MAX_LATTICE_RESIDUAL"]

#: Largest rms distance (in lattice spacings) of the time-averaged positions from the fitted ideal
#: lattice before the data are declared not to be a W x L lattice.
MAX_LATTICE_RESIDUAL = 0.35


@dataclass(frozen=True, eq=False)
class LatticeFrame:
    """The ladder's frame in the image (or simulation) coordinates.

    Attributes
    ----------
    origin : (2,) float array
        Fitted position of node (row 0, col 0), units of x, y.
    e_par : (2,) float array
        Unit vector along the ladder, from column 0 to column L-1.
    e_perp : (2,) float array
        ``e_par`` rotated by +90 degrees in image coordinates (x right, y down): from row 0 to
        row W-1 for an unrotated ladder.
    spacing : float
        Fitted lattice spacing, units of x, y.
    rotation : float
        Angle of ``e_par`` from the x axis, radians, in (-pi, pi].
    rotation_deg : float
        The same in degrees.
    reference : (N, 2) float array
        Reference positions of the nodes (the fitted ideal lattice, or the exact ones when given).
    residual_rms : float
        Rms distance of the fitted positions from the ideal lattice, in lattice spacings.
    n_fitted : int
        Number of nodes that took part in the fit.

    Examples
    --------
    >>> frame = lattice_frame([[0.0, 0.0], [0.0, 2.0]], (1, 2))
    >>> frame.rotation_deg, frame.spacing, frame.rotate([0.0, 2.0]).round(12).tolist()
    (90.0, 2.0, [2.0, 0.0])
    """

    origin: np.ndarray
    e_par: np.ndarray
    e_perp: np.ndarray
    spacing: float
    rotation: float
    rotation_deg: float
    reference: np.ndarray
    residual_rms: float = 0.0
    n_fitted: int = 0

    @property
    def basis(self) -> np.ndarray:
        """(2, 2) rows ``e_par``, ``e_perp``: ``basis @ v`` gives the lattice components of ``v``."""
        return np.vstack([self.e_par, self.e_perp])

    def rotate(self, points) -> np.ndarray:
        """Components of points (..., 2) along (``e_par``, ``e_perp``), in their own length unit."""
        return np.asarray(points, dtype=float) @ self.basis.T

    def angles(self, theta) -> np.ndarray:
        """Polarity angles (radians) measured from ``e_par`` instead of the x axis, wrapped to [-pi, pi)."""
        turned = np.asarray(theta, dtype=float) - self.rotation
        return turned - (2 * np.pi) * np.floor((turned + np.pi) / (2 * np.pi))  # = mod(turned + pi, 2 pi) - pi


def _ideal_lattice(shape) -> np.ndarray:
    width, length = int(shape[0]), int(shape[1])
    rows, cols = np.divmod(np.arange(width * length), length)
    return np.column_stack([cols, rows]).astype(float)


def lattice_frame(positions, shape, *, reference=None, sites=None) -> LatticeFrame:
    """Least-squares fit of the ideal W x L square lattice (or of a network's rest sites) to node positions.

    The fit is a similarity transform (rotation, translation, spacing; no reflection) of the ideal
    lattice ``(col, row)``, or of ``sites``, onto the positions, in closed form (2D Procrustes).

    Parameters
    ----------
    positions : (N, 2) or (T, N, 2) float array
        Node positions, any length unit (pixels for a video). A (T, N, 2) array is reduced to its
        per-node median over time, ignoring NaN; nodes never seen are left out of the fit.
    shape : (int, int)
        ``(W, L)``; node order row-major (``node = row * L + col``). W = 1 works.
    reference : (N, 2) float array, optional
        Exact reference positions (e.g. from a simulation); the frame is fitted to them and they
        are returned as ``reference`` unchanged.
    sites : (N, 2) float array, optional
        The rest positions of a network that is not the W x L grid, in lattice spacings (its ``x``
        axis becomes ``e_par``; :meth:`hexbug_tracking.io.metadata.Structure.sites`); default the
        grid ``(col, row)``.

    Returns
    -------
    LatticeFrame

    Raises
    ------
    LatticeError
        Wrong number of nodes, fewer than two nodes seen, or positions that are not a W x L lattice.

    Examples
    --------
    >>> import numpy as np
    >>> sites = np.array([[10.0 * c, 10.0 * r] for r in range(2) for c in range(3)]) + [5.0, 7.0]
    >>> frame = lattice_frame(sites, (2, 3))
    >>> frame.spacing, frame.origin.tolist(), frame.rotation_deg
    (10.0, [5.0, 7.0], 0.0)
    """
    width, length = int(shape[0]), int(shape[1])
    n = width * length
    pos = np.asarray(positions if reference is None else reference, dtype=float)
    if pos.ndim == 3:
        pos = np.where(np.isfinite(pos).all(axis=2, keepdims=True), pos, np.nan)
        seen = np.isfinite(pos[..., 0]).any(axis=0)
        med = np.full((pos.shape[1], 2), np.nan)
        if seen.any():
            med[seen] = np.nanmedian(pos[:, seen, :], axis=0)
        pos = med
    if pos.shape != (n, 2):
        raise LatticeError(f"expected positions for {n} = {width} x {length} nodes, got shape {pos.shape}; "
                           "check --width/--length")
    ideal = _ideal_lattice((width, length)) if sites is None else np.asarray(sites, dtype=float).reshape(n, 2)
    ok = np.isfinite(pos).all(axis=1)
    if ok.sum() < 2 or (width > 1 and length > 1 and ok.sum() < 3):
        raise LatticeError(f"only {int(ok.sum())} of {n} nodes were ever seen: cannot fit the lattice frame")
    p, q = pos[ok], ideal[ok]
    pc, qc = p.mean(axis=0), q.mean(axis=0)
    zp = (p - pc) @ np.array([1.0, 1j])  # positions and ideal sites as complex numbers, centred
    zq = (q - qc) @ np.array([1.0, 1j])
    var_q = float(np.vdot(zq, zq).real)
    if var_q == 0:
        raise LatticeError("the nodes seen all sit on one lattice site: cannot fit the lattice frame")
    similarity = np.vdot(zq, zp) / var_q  # spacing * exp(i phi): the least-squares rotation and scale
    phi, spacing = float(np.angle(similarity)), float(abs(similarity))
    if not spacing > 0:
        raise LatticeError("the fitted lattice spacing is zero: all nodes sit at the same place")
    e_par = np.array([np.cos(phi), np.sin(phi)])
    e_perp = np.array([-np.sin(phi), np.cos(phi)])
    rot = np.column_stack([e_par, e_perp])
    origin = pc - spacing * rot @ qc
    fitted = origin + spacing * ideal @ rot.T
    residual = float(np.sqrt(np.mean(np.sum((fitted[ok] - p) ** 2, axis=1)))) / spacing
    if residual > MAX_LATTICE_RESIDUAL:
        raise LatticeError(f"the node positions are {residual:.2f} spacings (rms) away from the best-fitting "
                           f"{width} x {length} lattice: the tracks do not match this lattice; check --width/--length")
    ref = fitted if reference is None else np.asarray(reference, dtype=float).copy()
    for arr in (origin, e_par, e_perp, ref):
        arr.setflags(write=False)
    return LatticeFrame(origin=origin, e_par=e_par, e_perp=e_perp, spacing=spacing, rotation=phi,
                        rotation_deg=float(np.degrees(phi)), reference=ref, residual_rms=residual,
                        n_fitted=int(ok.sum()))


def displacements(positions, frame: LatticeFrame) -> np.ndarray:
    """Displacements from the reference in lattice units, in the frame (e_par, e_perp).

    Parameters
    ----------
    positions : (T, N, 2) float array
        Node positions in the units of ``frame`` (NaN where not seen).
    frame : LatticeFrame

    Returns
    -------
    (T, N, 2) float array
        ``[..., 0]`` along ``e_par``, ``[..., 1]`` along ``e_perp``, in lattice spacings; NaN
        where the node was not seen.
    """
    pos = np.asarray(positions, dtype=float)
    return (pos - frame.reference) @ frame.basis.T / frame.spacing


def polarity_components(theta, e_par, e_perp) -> np.ndarray:
    """Polarity unit vectors in the lattice frame.

    Parameters
    ----------
    theta : (T, N) float array
        Polarity angles ``atan2(dy, dx)`` in the image frame, radians (NaN where not seen).
    e_par, e_perp : (2,) float arrays
        Lattice frame unit vectors in the same frame.

    Returns
    -------
    (T, N, 2) float array
        ``n_i . e_par`` and ``n_i . e_perp``; NaN where not seen.
    """
    theta = np.asarray(theta, dtype=float)
    sin, cos = sin_cos(theta)
    out = np.empty(theta.shape + (2,))
    out[..., 0] = cos * e_par[0] + sin * e_par[1]
    out[..., 1] = cos * e_perp[0] + sin * e_perp[1]
    return out
