"""Fixed points of the noise-free N-body ladder (``eq:N_harmonic_approx`` at D = 0) and their stability.

Without noise every polarity field ``{n_i}`` is a fixed point, with the displacements that balance
the active forces, ``u* = Pi M^-1 n``. Linearizing the angle form of the dynamics,
``du/dt = Pi n - M u``, ``dtheta_i/dt = n_perp_i . du_i/dt``, around it gives the (3N, 3N) Jacobian
(:func:`jacobian`)::

    d(du)/dt     = -M du + Pi Nperp dtheta
    d(dtheta)/dt = -Nperp^T M du + Pi dtheta

with ``Nperp`` the (2N, N) matrix that holds ``n_perp_i`` in the rows of node i. In the variables
``w = du - Pi M^-1 Nperp dtheta`` (the distance to the manifold of fixed points) the system is block
triangular: ``dw/dt = -(M - Pi M^-1 P M) w``, ``d(dtheta)/dt = -Nperp^T M w``, with the projector
``P = Nperp Nperp^T`` (``n_perp_i n_perp_i^T`` on the diagonal blocks). The spectrum is therefore N
zero eigenvalues (the manifold: the fixed points are marginal for every Pi, as the paper says) and
the 2N eigenvalues of ``-(M - Pi P)`` (a similar matrix). The fixed point is stable while
``M - Pi P`` is positive definite, and its destabilization threshold is

    Pi_c(theta) = min_z (z^T M z) / (z^T P z) = 1 / mu_max,   P z = mu M z

(:func:`stability_threshold`). Since ``z^T P z <= z^T z``, ``Pi_c >= omega_min^2``, with equality
exactly when the lowest mode ``phi_1`` satisfies ``P phi_1 = phi_1``, i.e. when every active force
points orthogonally to ``phi_1`` at its node: the paper's ``2^N`` polarized states with
``Pi_c^min = omega_min^2`` (:func:`orthogonal_states`). For the ladder, ``phi_1`` is transverse, so
these are the states with every Hexbug along ``+-e_par``.

Units: stiffness in units of k, Pi dimensionless (``l_e / l_a``), eigenvalues in units of k/gamma.
"""

from __future__ import annotations

from itertools import product

import numpy as np
import scipy.linalg as sla

from hexbug_tracking.errors import ParameterError
from hexbug_tracking.lattice import ZERO_MODE_TOL, SpringNetwork, dynamical_matrix, normal_modes

__all__ = ["jacobian", "stability_threshold", "max_threshold", "orthogonal_states", "FixedPointSurvey",
           "survey_fixed_points"]


def _dense_matrix(network: SpringNetwork) -> np.ndarray:
    matrix = dynamical_matrix(network).toarray()
    if sla.eigvalsh(matrix, subset_by_index=[0, 0])[0] < ZERO_MODE_TOL:
        raise ParameterError("the dynamical matrix has zero (floppy) modes: the fixed points u = Pi M^-1 n are not "
                             "unique; use prestretch > 1")
    return matrix


def _theta(network: SpringNetwork, theta) -> np.ndarray:
    theta = np.asarray(theta, dtype=float)
    if theta.shape[-1] != network.n_nodes or not np.all(np.isfinite(theta)):
        raise ParameterError(f"theta must be finite with N = {network.n_nodes} angles on its last axis, "
                             f"got shape {theta.shape}")
    return theta


def _perp_matrix(theta: np.ndarray) -> np.ndarray:
    """``Nperp`` (2N, N): ``n_perp_i = (-sin theta_i, cos theta_i)`` in the rows of node i."""
    n = len(theta)
    out = np.zeros((2 * n, n))
    out[2 * np.arange(n), np.arange(n)] = -np.sin(theta)
    out[2 * np.arange(n) + 1, np.arange(n)] = np.cos(theta)
    return out


def jacobian(network: SpringNetwork, theta, *, pi: float) -> np.ndarray:
    """Jacobian of the noise-free dynamics at the fixed point with orientations ``theta``.

    Parameters
    ----------
    network : SpringNetwork
    theta : (N,) float array, radians
        Orientations of the fixed point (its displacements are ``Pi M^-1 n``).
    pi : float
        Activity Pi.

    Returns
    -------
    (3N, 3N) float array
        Variables ``(du_x0, du_y0, ..., dtheta_0, ...)``: the 2N displacements node by node, then
        the N angles. Its eigenvalues are N zeros and those of ``-(M - Pi P)``.

    Examples
    --------
    >>> import numpy as np
    >>> from hexbug_tracking import Ladder
    >>> jac = jacobian(Ladder(1, 4), np.zeros(4), pi=0.1)
    >>> jac.shape, int(np.sum(np.abs(np.linalg.eigvals(jac)) < 1e-12))
    ((12, 12), 4)
    """
    theta = _theta(network, theta)
    matrix = _dense_matrix(network)
    perp = _perp_matrix(theta)
    n = network.n_nodes
    return np.block([[-matrix, float(pi) * perp], [-perp.T @ matrix, float(pi) * np.eye(n)]])


def stability_threshold(network: SpringNetwork, theta) -> np.ndarray | float:
    """Destabilization threshold ``Pi_c(theta)`` of the fixed point(s) with orientations ``theta``.

    Parameters
    ----------
    network : SpringNetwork
    theta : (N,) or (S, N) float array, radians
        One state or S states.

    Returns
    -------
    float or (S,) float array
        The smallest Pi at which ``M - Pi P(theta)`` stops being positive definite (see the module
        docstring); always ``>= omega_min^2``.

    Examples
    --------
    >>> import numpy as np
    >>> from hexbug_tracking import Ladder, normal_modes
    >>> ladder = Ladder(2, 6)
    >>> w1 = float(normal_modes(ladder).omega2[0])
    >>> bool(np.isclose(stability_threshold(ladder, np.zeros(12)), w1, rtol=1e-12))  # all along e_par
    True
    """
    theta = _theta(network, theta)
    inverse = np.linalg.inv(_dense_matrix(network))
    out = np.array([_threshold(inverse, th) for th in np.atleast_2d(theta)])
    return float(out[0]) if theta.ndim == 1 else out


def _threshold(inverse: np.ndarray, theta: np.ndarray) -> float:
    """``Pi_c`` from ``M^-1``: ``P z = mu M z`` on the range of Nperp (``z = M^-1 Nperp c``) is the N x N
    symmetric problem ``Nperp^T M^-1 Nperp c = mu c``, and ``Pi_c = 1 / mu_max``."""
    perp = _perp_matrix(theta)
    reduced = perp.T @ inverse @ perp
    return float(1.0 / sla.eigvalsh(reduced, subset_by_index=[len(theta) - 1, len(theta) - 1])[0])


def max_threshold(network: SpringNetwork, starts) -> tuple[float, np.ndarray]:
    """The largest ``Pi_c(theta)`` found by local maximization (L-BFGS-B) from each start.

    An upper bound of the thresholds exists for the N-body problem: above it every fixed point is
    unstable. The maximum is sought locally, so the value is a lower bound of that bound.

    Parameters
    ----------
    network : SpringNetwork
    starts : (S, N) float array, radians

    Returns
    -------
    float
        The largest threshold found.
    (N,) float array
        The orientations that reach it.

    Examples
    --------
    >>> import numpy as np
    >>> from hexbug_tracking import Ladder
    >>> ladder = Ladder(1, 4)
    >>> best, theta = max_threshold(ladder, np.random.default_rng(0).uniform(-np.pi, np.pi, (2, 4)))
    >>> bool(best >= stability_threshold(ladder, np.full(4, np.pi / 2)) - 1e-9)
    True
    """
    from scipy.optimize import minimize

    inverse = np.linalg.inv(_dense_matrix(network))
    best, arg = -np.inf, None
    for x0 in _theta(network, np.atleast_2d(starts)):
        res = minimize(lambda th: -_threshold(inverse, th), x0, method="L-BFGS-B")
        if -res.fun > best:
            best, arg = float(-res.fun), res.x
    return best, np.angle(np.exp(1j * arg))


def orthogonal_states(network: SpringNetwork, *, max_nodes: int = 16) -> np.ndarray:
    """All ``2^N`` polarized states orthogonal to the lowest mode: ``n_i = +-(phi_1,i rotated by 90 deg)``.

    Parameters
    ----------
    network : SpringNetwork
        With at most ``max_nodes`` nodes (``2^N`` states are enumerated).
    max_nodes : int

    Returns
    -------
    (2^N, N) float array, radians
        ``theta_i = angle(phi_1,i) +- pi/2``, every sign combination. For the ladder, whose lowest
        mode is transverse, every Hexbug along ``+-e_par``.

    Examples
    --------
    >>> from hexbug_tracking import Ladder
    >>> states = orthogonal_states(Ladder(1, 3))
    >>> states.shape, sorted({round(abs(float(v)), 6) for v in states.ravel()})
    ((8, 3), [0.0, 3.141593])
    """
    n = network.n_nodes
    if n > max_nodes:
        raise ParameterError(f"2^N = 2^{n} states are too many to enumerate (max_nodes = {max_nodes}); sample them")
    phi = normal_modes(network, k=1).vectors[:, 0].reshape(n, 2)
    base = np.arctan2(phi[:, 1], phi[:, 0]) + np.pi / 2
    signs = np.array(list(product((0.0, np.pi), repeat=n)))
    return np.angle(np.exp(1j * (base[None, :] + signs)))


class FixedPointSurvey(dict):
    """The numbers of :func:`survey_fixed_points` (a dict with attribute access)."""

    __getattr__ = dict.__getitem__


def survey_fixed_points(network: SpringNetwork, *, n_random: int = 2000, seed: int = 0,
                        max_enumerated: int = 12) -> FixedPointSurvey:
    """Stability thresholds of the noise-free fixed points of a network, against ``Pi_c^min = omega_min^2``.

    Parameters
    ----------
    network : SpringNetwork
    n_random : int
        Uniformly random orientation fields sampled.
    seed : int
    max_enumerated : int
        The ``2^N`` orthogonal states are enumerated when ``N <= max_enumerated``; otherwise
        ``min(2^N, 4096)`` random sign choices of them are sampled.

    Returns
    -------
    FixedPointSurvey
        ``omega_min2``; ``orthogonal_thresholds`` ((S,) Pi_c of the orthogonal states, S = 2^N or
        the sample) and ``orthogonal_enumerated`` (bool); ``random_thresholds`` ((n_random,));
        ``parallel_threshold`` (every force along ``phi_1``); ``max_threshold`` (:func:`max_threshold`
        from the three random states with the largest thresholds); ``n_states`` (S).

    Examples
    --------
    >>> from hexbug_tracking import Ladder
    >>> s = survey_fixed_points(Ladder(1, 4), n_random=50)
    >>> bool(abs(s.orthogonal_thresholds / s.omega_min2 - 1).max() < 1e-10), bool(s.random_thresholds.min() > s.omega_min2)
    (True, True)
    """
    n = network.n_nodes
    rng = np.random.default_rng(seed)
    modes = normal_modes(network, k=1)
    phi = modes.vectors[:, 0].reshape(n, 2)
    base = np.arctan2(phi[:, 1], phi[:, 0])
    if n <= max_enumerated:
        orth = orthogonal_states(network, max_nodes=max_enumerated)
    else:
        orth = base[None, :] + np.pi / 2 + np.pi * rng.integers(0, 2, size=(min(2 ** n, 4096), n))
    random = rng.uniform(-np.pi, np.pi, size=(int(n_random), n))
    random_thresholds = stability_threshold(network, random)
    return FixedPointSurvey(
        omega_min2=float(modes.omega2[0]), n_states=len(orth), orthogonal_enumerated=n <= max_enumerated,
        orthogonal_thresholds=stability_threshold(network, orth), random_thresholds=random_thresholds,
        parallel_threshold=float(stability_threshold(network, base)),
        max_threshold=max_threshold(network, random[np.argsort(random_thresholds)[-3:]])[0])
