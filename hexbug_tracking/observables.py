"""Observables of the polarity and displacement fields (ndarray core of :mod:`hexbug_tracking.analysis`).

- :func:`polarizations`: ``M_par`` and ``M_perp``, the mean polarity along and across the ladder,
  over the nodes seen in each frame (frames with too few nodes seen are NaN, to be dropped);
- :func:`mode_projections`: ``a_k(t) = <phi_k | f(t)> / sqrt(N)`` of a field on the normal modes
  (equipartition ``<a_k^2> = 1/(2N)`` for random polarities);
- :func:`fill_short_gaps`, :func:`longest_finite_run`: the gap-free series a spectrum needs.

Experiment and simulation go through these same functions (the simulator's lattice frame is the
x, y axes). Missing detections are handled as :mod:`hexbug_tracking.analysis` describes.
"""

from __future__ import annotations

import numpy as np

from .errors import LatticeError
from .geometry import polarity_components

__all__ = ["polarizations", "mode_projections", "mode_vector_field", "fill_short_gaps", "longest_finite_run",
           "MIN_SEEN_FRACTION", "MAX_GAP_FRAMES"]

#: A frame where fewer than this fraction of the N nodes are seen is dropped from M_par, M_perp.
MIN_SEEN_FRACTION = 0.5
#: Longest run of dropped frames (in frames) filled by linear interpolation before the spectrum.
MAX_GAP_FRAMES = 5


def polarizations(theta, e_par=(1.0, 0.0), e_perp=(0.0, 1.0), *, min_seen_fraction: float = MIN_SEEN_FRACTION,
                  components=None):
    """Polarizations ``M = (1/N) sum_i n_i . e`` along and across the ladder.

    Parameters
    ----------
    theta : (..., N) float array
        Polarity angles, radians; NaN where the node was not seen.
    e_par, e_perp : (2,) float arrays
        The lattice frame in the coordinates of ``theta`` (default the x and y axes: a simulation).
    min_seen_fraction : float
        Frames where fewer than ``min_seen_fraction * N`` nodes are seen get NaN (to be dropped).
    components : (..., N, 2) float array, optional
        ``polarity_components(theta, e_par, e_perp)`` when the caller has it already.

    Returns
    -------
    M_par, M_perp : (...) float arrays
        Mean over the nodes seen in each frame; NaN for frames with too few nodes.

    Examples
    --------
    >>> import numpy as np
    >>> m_par, m_perp = polarizations(np.array([[0.0, np.pi / 2], [np.pi / 2, np.nan]]))
    >>> m_par.round(12).tolist(), m_perp.tolist()
    ([0.5, 0.0], [0.5, 1.0])
    """
    comp = polarity_components(theta, np.asarray(e_par, float), np.asarray(e_perp, float)) if components is None \
        else components
    if np.isfinite(comp).all():  # every node seen in every frame (a simulation, a replica): a plain mean
        n = comp.shape[-2]
        m = comp.reshape(*comp.shape[:-2], 2 * n) @ np.tile(np.eye(2), (n, 1)) / n  # one BLAS pass
        return m[..., 0], m[..., 1]
    seen = np.isfinite(comp).all(axis=-1)
    n_seen = seen.sum(axis=-1)
    total = np.where(seen[..., None], comp, 0.0).sum(axis=-2)
    keep = n_seen >= max(1, min_seen_fraction * seen.shape[-1])
    m = np.where(keep[..., None], total / np.maximum(n_seen, 1)[..., None], np.nan)
    return m[..., 0], m[..., 1]


def mode_vector_field(field_) -> np.ndarray:
    """(T, N, 2) lattice-frame field -> (T, 2N) node-by-node vectors (par at 2i, perp at 2i+1)."""
    field_ = np.asarray(field_, dtype=float)
    return field_.reshape(field_.shape[0], -1)


def mode_projections(field_, vectors) -> np.ndarray:
    """Projections ``a_k(t) = <phi_k | f(t)> / sqrt(N)`` of a field on the normal modes.

    Parameters
    ----------
    field_ : (T, N, 2) float array
        Polarity (unit vectors) or displacement field in the lattice frame (par, perp), no NaN.
    vectors : (2N, K) float array
        Normal-mode eigenvectors (columns), node-by-node layout (x = par, y = perp).

    Returns
    -------
    (T, K) float array
        For unit polarities and all K = 2N modes, ``sum_k a_k^2 = 1`` (Parseval); for random
        independent polarities ``<a_k^2> = 1/(2N)`` (equipartition).

    Examples
    --------
    >>> import numpy as np
    >>> from hexbug_tracking import Ladder, normal_modes
    >>> modes = normal_modes(Ladder(2, 12))
    >>> field = np.zeros((1, 24, 2))
    >>> field[0, :, 1] = 1.0  # every polarity across the ladder
    >>> a = mode_projections(field, modes.vectors)
    >>> round(float((a ** 2).sum()), 12), int(np.argmax(a[0] ** 2)) + 1  # Parseval; mostly mode 1
    (1.0, 1)
    """
    flat = mode_vector_field(field_)
    n = flat.shape[1] // 2
    if vectors.shape[0] != flat.shape[1]:
        raise LatticeError(f"the modes are for {vectors.shape[0] // 2} nodes, the field has {n}")
    return flat @ vectors / np.sqrt(n)


def fill_short_gaps(values, *, max_gap: int = MAX_GAP_FRAMES):
    """Fill interior NaN runs of at most ``max_gap`` samples by linear interpolation.

    Parameters
    ----------
    values : (T,) float array
    max_gap : int

    Returns
    -------
    filled : (T,) float array
        NaN runs longer than ``max_gap`` (and NaN at either end) stay NaN.
    n_filled : int
        Number of samples filled.
    """
    values = np.asarray(values, dtype=float).copy()
    bad = ~np.isfinite(values)
    if not bad.any() or bad.all():
        return values, 0
    good = np.flatnonzero(~bad)
    edges = np.diff(np.concatenate([[0], bad.view(np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    n_filled = 0
    for a, b in zip(starts, stops):
        if a == 0 or b == len(values) or b - a > max_gap:
            continue
        values[a:b] = np.interp(np.arange(a, b), good, values[good])
        n_filled += b - a
    return values, n_filled


def longest_finite_run(values) -> tuple[int, int]:
    """(start, stop) of the longest run of finite values of a (T,) array ((0, 0) when there is none)."""
    ok = np.isfinite(values)
    edges = np.diff(np.concatenate([[0], ok.view(np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    if len(starts) == 0:
        return 0, 0
    i = int(np.argmax(stops - starts))
    return int(starts[i]), int(stops[i])
