"""Which ring is which node: detected ring centres assigned to a network's sites.

:func:`assign_sites` is a pure function for the tracker (``hexbug track --network FILE``): given the
M ring centres found on a frame and any :class:`~hexbug_tracking.lattice.SpringNetwork`, it finds
the similarity transform (rotation, scale, shift; no reflection) of the network's rest positions
onto the centres and the optimal one-to-one assignment between them (the Hungarian algorithm on
squared distances), alternating the two from a grid of rotations (an iterative closest point with
an optimal assignment), and returns the node of every ring. A network with symmetries (a ladder's
half turn, a hexagonal patch's sixth of a turn) has several equally good assignments: the one whose
network ``x`` axis lies closest to the image ``x`` axis is taken (for an unrotated ladder: row 0 /
column 0 top left, as :mod:`hexbug_tracking.link` names them). Centres that do not match the sites
(another count, another shape, an rms misfit above :data:`MAX_SITE_RESIDUAL` spacings) raise a
one-line :class:`~hexbug_tracking.errors.LatticeError`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from .errors import LatticeError
from .lattice import SpringNetwork

__all__ = ["SiteAssignment", "assign_sites", "MAX_SITE_RESIDUAL"]

#: Largest rms distance (lattice spacings) between the centres and the fitted sites.
MAX_SITE_RESIDUAL = 0.35
#: Two assignments whose rms misfits differ by less than this (spacings) are symmetry-equivalent.
_TIE = 0.05
#: Rotations of the coarse grid refined by alternating assignment and similarity fit.
_REFINED = 12


@dataclass(frozen=True)
class SiteAssignment:
    """Result of :func:`assign_sites`.

    Attributes
    ----------
    order : (N,) int array
        ``centres[order[node]]`` is the ring of each node.
    rotation_deg : float
        Angle of the network's ``x`` axis in the image (degrees, (-180, 180]).
    spacing : float
        Lattice spacing in the centres' unit (pixels).
    offset : (2,) float array
        Image position of the network's origin.
    residual_rms : float
        Rms distance between the centres and the fitted sites, lattice spacings.
    fitted : (N, 2) float array
        The fitted sites in the image, node by node.
    """

    order: np.ndarray
    rotation_deg: float
    spacing: float
    offset: np.ndarray
    residual_rms: float
    fitted: np.ndarray


def _similarity(src, dst):
    """Least-squares z -> a z + b from src to dst (complex numbers), no reflection."""
    zs, zd = src @ np.array([1.0, 1j]), dst @ np.array([1.0, 1j])
    ms, md = zs.mean(), zd.mean()
    a = np.vdot(zs - ms, zd - md) / np.vdot(zs - ms, zs - ms).real
    return a, md - a * ms


def _apply(a, b, pts):
    z = a * (pts @ np.array([1.0, 1j])) + b
    return np.column_stack([z.real, z.imag])


def assign_sites(centres, network: SpringNetwork) -> SiteAssignment:
    """Assign ring centres (M, 2) to the sites of ``network`` (see the module docstring).

    Parameters
    ----------
    centres : (M, 2) float array
        Ring centres on one frame (pixels, image convention), in any order.
    network : SpringNetwork
        The filmed network; its rest positions are the sites.

    Returns
    -------
    SiteAssignment

    Raises
    ------
    LatticeError
        M differs from the network's node count, or no similarity brings the sites within
        :data:`MAX_SITE_RESIDUAL` spacings (rms) of the centres.

    Examples
    --------
    >>> from hexbug_tracking.networks import TriangularLattice
    >>> patch = TriangularLattice(3)
    >>> phi = np.radians(20.0)
    >>> rot = np.array([[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]])
    >>> seen = 50.0 * patch.positions @ rot.T + [320.0, 240.0]
    >>> shuffle = np.random.default_rng(0).permutation(19)
    >>> fit = assign_sites(seen[shuffle], patch)
    >>> bool(np.all(shuffle[fit.order] == np.arange(19))), round(fit.spacing, 6), round(fit.rotation_deg, 6)
    (True, 50.0, 20.0)
    """
    centres = np.asarray(centres, dtype=float).reshape(-1, 2)
    sites = np.asarray(network.positions, dtype=float) / network.spacing
    n = len(sites)
    if len(centres) != n or not np.all(np.isfinite(centres)):
        raise LatticeError(f"{len(centres)} ring centres for the {n} nodes of {network.name or 'the network'}: the "
                           "video does not show this network (check --network, or the ring detection)")
    c0, s0 = centres.mean(axis=0), sites.mean(axis=0)
    rc = math.sqrt(np.mean(np.sum((centres - c0) ** 2, axis=1)))
    rs = math.sqrt(np.mean(np.sum((sites - s0) ** 2, axis=1)))
    if n > 1 and not (rc > 0 and rs > 0):
        raise LatticeError("the ring centres (or the network's sites) all sit at one point: cannot assign sites")
    scale = rc / rs if n > 1 else 1.0
    extent = max(float(np.max(np.linalg.norm(sites - s0, axis=1))), 1.0)
    step = min(math.radians(2.0), 0.3 / extent)
    def misfit(a, b, order):
        fitted = _apply(a, b, sites)
        return math.sqrt(np.mean(np.sum((fitted - centres[order]) ** 2, axis=1))) / abs(a)

    def assign(a, b):
        fitted = _apply(a, b, sites)
        return linear_sum_assignment(np.sum((fitted[:, None, :] - centres[None, :, :]) ** 2, axis=2))[1]

    coarse = []  # one optimal assignment per rotation of a fine grid, then the best few refined
    for phi in np.arange(-math.pi, math.pi, step):
        a = scale * complex(math.cos(phi), math.sin(phi))
        b = complex(*c0) - a * complex(*s0)
        order = assign(a, b)
        coarse.append((misfit(a, b, order), a, b, order))
    candidates = []
    for _, a, b, order in sorted(coarse, key=lambda c: c[0])[:_REFINED]:
        for _ in range(30):  # alternate: the best similarity for the assignment, then the optimal assignment
            if n > 1:
                a, b = _similarity(sites, centres[order])
            new = assign(a, b)
            if np.array_equal(new, order):
                break
            order = new
        candidates.append((misfit(a, b, order), order, a, b))
    best = min(c[0] for c in candidates)
    if best > MAX_SITE_RESIDUAL:
        raise LatticeError(f"the {n} ring centres do not match the sites of {network.name or 'the network'}: "
                           f"{best:.2f} lattice spacings rms after the best rotation, scale and shift (more than "
                           f"{MAX_SITE_RESIDUAL}); check --network")
    equivalent = [c for c in candidates if c[0] <= best + _TIE]
    rms, order, a, b = min(equivalent, key=lambda c: (round(abs(math.degrees(np.angle(c[2]))), 3), c[0]))
    angle = float(math.degrees(np.angle(a)))
    if angle <= -180.0:
        angle += 360.0
    fitted = _apply(a, b, sites)
    order = np.asarray(order, dtype=np.int64)
    for arr in (order, fitted):
        arr.setflags(write=False)
    offset = np.array([b.real, b.imag])
    return SiteAssignment(order=order, rotation_deg=angle, spacing=float(abs(a)), offset=offset,
                          residual_rms=float(rms), fitted=fitted)
