"""The structure measured from a recording: ``kappa M`` by regression of the equations of motion.

In physical units the position equation of ``eq:N_harmonic_approx`` reads ``du/dt = v0 n - kappa M u``
(``kappa = k / gamma``). Given the measured polarities it has no noise: :func:`infer_structure`
regresses it, as an output-error fit, on the tracked displacements and polarities, with the
stiffness matrix restricted to the network's own terms::

    kappa M = sum_j theta_j B_j

one term per class of bonds for their stiffness (``e e^T``) and their tension (``I - e e^T``), one per
class of bending terms (:func:`hexbug_tracking.lattice.dynamical_matrix_terms`; a network without
bending terms gets the candidate terms of springs between point rings,
:func:`hexbug_tracking.lattice.with_bending`, starting at zero). Stochastic force inference
(Frishman & Ronceray 2020) is the general method for such drift fields; here the drift is linear and
its regressors (the polarities) are measured, so least squares on the exact response is enough.

* **Criterion.** For given ``theta`` the eigenpairs of ``kappa M`` diagonalize the position equation:
  the output-error criterion of the direct fit (:class:`modelfit.fit._kernels.OutputError`: the
  exact response of each mode to the measured polarities, first-order hold between frames, the
  reference and the initial transient as nuisances, ``v0`` profiled) is evaluated in that basis. It
  is the residual sum of squares of the positions, whatever the basis. Minimized over ``theta``
  (from the better of two starts, the ideal network at its own kappa and an equation-error least-squares
  fit, by damped Newton steps on a finite-difference Hessian), bending coefficients
  ``>= 0``, ``kappa M`` positive definite.
* **Units.** Only ``kappa M`` is identified. ``kappa`` is the stiffness coefficient of the reference
  class (the longitudinal springs, ``"row"``, of a ladder; the first class otherwise) divided by its
  spring constant in the network: ``M = kappa M / kappa`` is in units of the longitudinal spring
  constant, so the ideal W = 2, L = 12 ladder has ``omega_1^2 = 0.0127``; ``kappa`` is in 1/s for a
  video (``k / gamma`` in model units).
* **Intervals.** Delete-a-block jackknife over ``n_blocks`` contiguous time blocks (as the direct
  fit): every evaluation of the criterion gives the Grams of each block, so the minimum of each
  deletion comes from the same finite-difference stencil (a Newton step on its own gradient and
  Hessian, the bounds kept).
* **Resolution.** A mode whose ``omega_k^2`` has a relative standard error above
  :data:`RESOLVED_RTOL` is reported as not resolved by the data; a class coefficient likewise (an
  upper bound when it is compatible with zero).
* **The ideal network** (the metadata's network without bending terms, with its own best ``kappa``)
  is compared mode by mode (``z = (omega_meas^2 - omega_ideal^2) / se`` over the resolved modes among
  the lowest :data:`COMPARED_MODES`) and class by class.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy import linalg as sla

from hexbug_tracking.arrays import TrackArrays, tracks_to_arrays
from hexbug_tracking.engine import resolve_engine
from hexbug_tracking.errors import ParameterError, TracksFileError
from hexbug_tracking.io.files import to_json
from hexbug_tracking.progress import progress as progress_bar
from hexbug_tracking.lattice import SpringNetwork, dynamical_matrix_terms, normal_modes, with_bending

from ._kernels import OutputError, minimize_log_kappa
from .direct import MAX_GAP, MIN_FRAMES
from .estimate import Z95, Estimate
from .gaps import complete_positions

__all__ = ["StructureFit", "infer_structure", "measured_network", "RESOLVED_RTOL", "COMPARED_MODES",
           "MISFIT_Z"]

#: A mode (or class coefficient) is resolved when its relative standard error is below this.
RESOLVED_RTOL = 0.25
#: The ideal network is compared with the measurement on the lowest this-many modes.
COMPARED_MODES = 6
#: A resolved mode whose measured omega^2 lies more than this many standard errors from the ideal
#: network's says that the ideal network does not describe the recording.
MISFIT_Z = 4.0
#: Relative step of the finite-difference stencil (of each coefficient's scale).
_STEP = 2e-4
#: Newton steps at most; they stop when a step is below this fraction of every coefficient's
#: jackknife error, or the criterion decreases by less than NEWTON_RTOL.
MAX_NEWTON = 12
NEWTON_SE = 0.1
NEWTON_RTOL = 1e-12


@dataclass
class StructureFit:
    """Result of :func:`infer_structure`.

    Attributes
    ----------
    network : SpringNetwork
        The network whose terms were fitted (the metadata's, or with candidate bending terms).
    coefficients : dict of str -> Estimate
        Each term's coefficient in units of the reference spring constant (``theta_j / kappa``).
    kappa : Estimate
        ``k / gamma`` of the reference class, 1/s (or k/gamma in model units).
    v0 : Estimate
        Active velocity, length unit of the tracks per time unit.
    omega2 : (2N,) float array
        Eigenvalues of the measured ``M`` (units of the reference spring constant), ascending.
    omega2_se : (2N,) float array
        Their jackknife standard errors.
    modes, ideal_modes : NormalModes
        Of the measured network and of the ideal one.
    table : DataFrame
        Mode by mode: measured and ideal omega^2, their ratio, z, overlap with the ideal mode, kind,
        resolved (see :meth:`mode_table`).
    verdict : dict
        ``ideal_describes_data`` (bool or None), ``text``, ``max_abs_z``, ``unresolved_modes``.
    diagnostics : dict
    seconds : float
    """

    network: SpringNetwork
    coefficients: dict
    kappa: Estimate
    v0: Estimate
    omega2: np.ndarray
    omega2_se: np.ndarray
    modes: object
    ideal_modes: object
    table: pd.DataFrame
    verdict: dict
    diagnostics: dict = field(default_factory=dict)
    seconds: float = 0.0
    replicas: dict = field(default_factory=dict)  # jackknife values, for tests

    @property
    def omega1_squared(self) -> Estimate:
        """The lowest eigenvalue of the measured ``M`` (units of the reference spring constant)."""
        w, se = float(self.omega2[0]), float(self.omega2_se[0])
        return Estimate(w, (w - Z95 * se, w + Z95 * se), se, bool(np.isfinite(se)), "", "k_ref")

    def to_dict(self) -> dict:
        """JSON-ready (no NaN)."""
        return to_json({"network": self.network.name, "kappa": self.kappa.to_dict(), "v0": self.v0.to_dict(),
                        "omega1_squared": self.omega1_squared.to_dict(),
                        "coefficients": {k: v.to_dict() for k, v in self.coefficients.items()},
                        "modes": self.table.to_dict(orient="records"), "verdict": self.verdict,
                        "diagnostics": self.diagnostics, "seconds": self.seconds})


def _prepare(arrays: TrackArrays, network: SpringNetwork):
    """Lattice-frame displacements, polarities and complete frames of a recording (as the direct fit)."""
    meta = arrays.metadata
    frame = arrays.lattice_frame()
    positions = frame.rotate(arrays.positions)
    theta = frame.angles(arrays.theta)
    ref = None if meta.reference_positions is None else frame.rotate(meta.reference_positions)
    t_len, n = theta.shape
    if n != network.n_nodes:
        raise ParameterError(f"the network has {network.n_nodes} nodes, the tracks {n}")
    pos, th, _ = complete_positions(positions, theta, network, MAX_GAP)
    u = pos.reshape(t_len, 2 * n)
    pol = np.stack([np.cos(th), np.sin(th)], axis=-1).reshape(t_len, 2 * n)
    complete = np.all(np.isfinite(u), axis=1) & np.all(np.isfinite(pol), axis=1)
    pol = pd.DataFrame(pol).ffill().bfill().to_numpy()
    if ref is not None:
        u = u - ref.reshape(-1)
    u = np.where(complete[:, None], u, 0.0)
    return u, pol, complete, ref is not None


class _Criterion:
    """The output-error criterion of ``kappa M = sum_j theta_j B_j``, per time block."""

    def __init__(self, u, pol, complete, ref_known, dt, blocks, matrices, engine):
        self.u, self.pol, self.complete, self.ref_known, self.dt = u, pol, complete, ref_known, dt
        self.starts, self.matrices, self.engine = blocks, matrices, engine
        self.calls = 0

    def matrix(self, theta):
        return np.tensordot(theta, self.matrices, axes=1)

    def grams(self, theta):
        """Per-block Grams (B, K, 4, 4), the OutputError and the eigenvalues; None when kappa M is not positive definite."""
        self.calls += 1
        lam, phi = sla.eigh(self.matrix(theta))
        if lam[0] <= 1e-9 * max(lam[-1], 1e-300):
            return None
        oe = OutputError(self.u @ phi, self.complete, self.pol @ phi, lam, np.zeros(len(lam), bool), self.dt,
                         self.ref_known, self.starts, engine=self.engine)
        return oe.block_grams(lam), oe, lam

    def sse(self, theta):
        out = self.grams(theta)
        if out is None:
            return math.inf
        g, oe, _ = out
        return oe.solve_sums(g.sum(0))[1]

    @staticmethod
    def all_deletions(g, oe):
        """(B + 1,) criterion of the full data (first) and of each block deletion, from the block Grams."""
        total = g.sum(0)
        stack = np.concatenate([total[None], total[None] - g])            # (B + 1, K, 4, 4)
        sqq, sqf, sff = (x.reshape(len(stack), -1) for x in oe.profile(stack.reshape(-1, 4, 4)))
        den = sff.sum(axis=1)
        v0 = np.where(den > 0, sqf.sum(axis=1) / np.where(den > 0, den, 1.0), 0.0)
        return np.maximum((sqq - 2 * v0[:, None] * sqf + v0[:, None] ** 2 * sff).sum(axis=1), 0.0)

    def v0(self, theta) -> float:
        """The profiled gain ``v0`` of the position equation at ``theta``."""
        g, oe, _ = self.grams(theta)
        return oe.solve_sums(g.sum(0))[0]

    def stencil(self, theta, steps):
        """SSE of the full data and of every deletion at the points of a central-difference stencil.

        Returns gradient (B + 1, P) and Hessian (B + 1, P, P) of the criterion, row 0 the full data,
        row ``b + 1`` the deletion of block ``b``; None when a point leaves the positive-definite set.
        """
        p = len(theta)
        n_b = len(self.starts)

        def values(x):
            out = self.grams(x)
            return None if out is None else self.all_deletions(out[0], out[1])

        f0 = values(theta)
        if f0 is None:
            return None
        grad = np.zeros((n_b + 1, p))
        hess = np.zeros((n_b + 1, p, p))
        plus, minus = [], []
        for i in range(p):
            e = np.zeros(p)
            e[i] = steps[i]
            fp, fm = values(theta + e), values(theta - e)
            if fp is None or fm is None:
                return None
            plus.append(fp), minus.append(fm)
            grad[:, i] = (fp - fm) / (2 * steps[i])
            hess[:, i, i] = (fp - 2 * f0 + fm) / steps[i] ** 2
        for i in range(p):
            for j in range(i + 1, p):
                e_i, e_j = np.zeros(p), np.zeros(p)
                e_i[i], e_j[j] = steps[i], steps[j]
                fpp, fmm = values(theta + e_i + e_j), values(theta - e_i - e_j)
                if fpp is None or fmm is None:
                    return None
                # f(x + a + b) + f(x - a - b) = 2 f0 + H_aa + H_bb + 2 H_ab (to third order)
                hess[:, i, j] = hess[:, j, i] = ((fpp + fmm - 2 * f0) / (steps[i] * steps[j])
                                                 - hess[:, i, i] * steps[i] / steps[j]
                                                 - hess[:, j, j] * steps[j] / steps[i]) / 2
        return grad, hess


def _equation_error(u, pol, complete, dt, matrices, lower):
    """Least-squares start: ``du = dt (v0 n_mid - sum_j theta_j B_j u_mid) + c`` on consecutive frames.

    The trapezoidal rule biases the fast modes when ``kappa omega^2 dt`` is not small; it is only a
    start for the output-error fit. Returns theta (P,), or None when the regression is singular or
    its ``kappa M`` is not positive definite.
    """
    pair = complete[:-1] & complete[1:]
    if pair.sum() < 10:
        return None
    du = (u[1:] - u[:-1])[pair]
    um = 0.5 * (u[1:] + u[:-1])[pair]
    nm = 0.5 * (pol[1:] + pol[:-1])[pair]
    centred = [x - x.mean(axis=0) for x in (du, nm, um)]
    du, nm, um = centred
    columns = [dt * nm] + [-dt * um @ b.T for b in matrices]
    x = np.stack([c.ravel() for c in columns], axis=1)
    try:
        coef = np.linalg.lstsq(x, du.ravel(), rcond=None)[0]
    except np.linalg.LinAlgError:
        return None
    theta = np.maximum(coef[1:], np.where(np.isfinite(lower), lower, -np.inf))
    if sla.eigvalsh(np.tensordot(theta, matrices, axes=1))[0] <= 0:
        return None
    return theta


def _jackknife_se(theta, stencil, lower):
    """Delete-a-block jackknife errors of the coefficients from the deletions' Newton steps at ``theta``."""
    grad, hess = stencil
    jack = np.array([_bounded_newton(theta, grad[b], hess[b], lower) for b in range(1, len(grad))])
    nb = len(jack)
    return np.sqrt((nb - 1) / nb * np.sum((jack - jack.mean(axis=0)) ** 2, axis=0))


def _jackknife_step(crit, theta, grad, hess, lower):
    """A deletion's Newton step from ``theta``, halved until its ``kappa M`` is positive definite."""
    d = _bounded_newton(theta, grad, hess, lower)
    for _ in range(20):
        if sla.eigvalsh(crit.matrix(theta + d))[0] > 0:
            return d
        d = d / 2
    return np.zeros_like(d)


def _bounded_newton(theta, grad, hess, lower):
    """The minimum of the quadratic model ``g^T d + d^T H d / 2`` with ``theta + d >= lower`` (active set)."""
    p = len(theta)
    active = np.zeros(p, bool)
    for _ in range(p + 1):
        free = ~active
        d = np.zeros(p)
        d[active] = lower[active] - theta[active]
        rhs = -(grad[free] + hess[np.ix_(free, active)] @ d[active])
        try:
            d[free] = np.linalg.solve(hess[np.ix_(free, free)], rhs)
        except np.linalg.LinAlgError:
            d[free] = np.linalg.lstsq(hess[np.ix_(free, free)], rhs, rcond=None)[0]
        bad = free & (theta + d < lower)
        if not bad.any():
            return d
        active |= bad
    return d


def infer_structure(tracks, *, network: SpringNetwork | None = None, n_blocks: int = 20, engine: str = "auto",
                    progress: bool = False) -> StructureFit:
    """Measure the structure's linear response ``kappa M`` from a recording (see the module docstring).

    Parameters
    ----------
    tracks : DataFrame or TrackArrays
        The recording (pixels and seconds, or model units); its metadata names the network (or give
        ``network``) and, for simulations and scene truth, the exact reference positions.
    network : SpringNetwork, optional
        The network whose bonds (and bending terms) span the fitted ``M``; default the metadata's.
        Without bending terms, the candidate terms of springs between point rings are added.
    n_blocks : int
        Time blocks of the jackknife.
    engine : {"auto", "numba", "numpy"}
        Kernel of the Gram sums.
    progress : bool
        Show a progress bar (Newton steps; each costs ``P^2 + P + 1`` evaluations of the criterion).

    Returns
    -------
    StructureFit

    Raises
    ------
    TracksFileError
        Too few complete frames.

    Examples
    --------
    >>> from hexbug_tracking import Ladder
    >>> from modelfit import simulate_ladder, trajectory_to_tracks
    >>> real = Ladder(2, 12, spacing=10.0, bending=0.01, ring_radius=0.33)  # omega_1^2 = 0.0219
    >>> traj = simulate_ladder(real, pi=0.1, noise=0.01, n_steps=40_000, save_every=20, seed=1)
    >>> fit = infer_structure(trajectory_to_tracks(traj, real))
    >>> w1 = fit.omega1_squared
    >>> bool(abs(w1.value / 0.0219 - 1) < 0.05), round(float(fit.ideal_modes.omega2[0]), 4)
    (True, 0.0127)
    >>> fit.verdict["ideal_describes_data"]
    False
    """
    t0 = _time.perf_counter()
    engine = resolve_engine(engine)
    arrays = tracks if isinstance(tracks, TrackArrays) else tracks_to_arrays(tracks)
    base = network if network is not None else arrays.metadata.structure.network()
    base = base.scaled(1.0)
    candidate = not base.has_bending
    fitted_net = with_bending(base, 1.0) if candidate else base
    terms = dynamical_matrix_terms(fitted_net)
    names = [t[0] for t in terms]
    matrices = np.array([t[1].toarray() for t in terms])
    start = np.array([0.0 if (candidate and i >= 2 * len(dict.fromkeys(base.bond_class))) else t[2]
                      for i, t in enumerate(terms)])
    is_bending = np.arange(len(terms)) >= 2 * len(dict.fromkeys(base.bond_class))
    ref_class = "row" if "row" in base.bond_class else base.bond_class[0]
    ref_index = names.index(f"{ref_class} stiffness")
    k_ref = terms[ref_index][2]

    u, pol, complete, ref_known = _prepare(arrays, base)
    n_obs = int(complete.sum())
    if n_obs < MIN_FRAMES:
        raise TracksFileError(f"only {n_obs} complete frames (need >= {MIN_FRAMES}): too few to measure the structure")
    # frozen: no node moves by more than rounding (1e-9 lattice spacings) over the record
    frozen = np.ptp(u[complete], axis=0).max() <= 1e-9 * arrays.lattice_frame().spacing
    t_len = len(complete)
    n_blocks = int(max(2, min(n_blocks, n_obs // 10)))
    blocks = (np.arange(n_blocks) * t_len) // n_blocks
    dt = arrays.dt
    crit = _Criterion(u, pol, complete, ref_known, dt, blocks, matrices, engine)
    diag = {"frames": int(t_len), "complete_frames": n_obs, "jackknife_blocks": n_blocks, "terms": names,
            "candidate_bending_terms": candidate, "reference_class": ref_class, "warnings": []}

    # the ideal network with its own best kappa (the scale the search starts from)
    ideal = base.ideal()
    ideal_modes = normal_modes(ideal)
    if ideal_modes.is_floppy:
        raise ParameterError("the ideal network has zero (floppy) modes: its stiffness cannot be fitted")
    oe_ideal = OutputError(u @ ideal_modes.vectors, complete, pol @ ideal_modes.vectors, ideal_modes.omega2,
                           np.zeros(len(ideal_modes), bool), dt, ref_known, blocks, engine=engine)
    lo = math.log(1e-4 / (dt * ideal_modes.omega2.max()))
    hi = math.log(50.0 / (dt * ideal_modes.omega2.min()))
    lk, _ = minimize_log_kappa(oe_ideal.sse, lo, hi, False)
    kappa_ideal = float(math.exp(lk[0]))
    sse_ideal = oe_ideal.sse(lk)
    ideal_terms = {name: coef for name, _, coef in dynamical_matrix_terms(ideal)}

    # the full fit: from the better of two starts (the ideal network at its kappa, the equation-error
    # regression), damped Newton steps on the finite-difference stencil, in units of each term's scale
    scale = kappa_ideal * np.where(is_bending, 0.01, np.maximum(np.abs(start), 0.05))
    lower = np.where(is_bending, 0.0, -np.inf) * scale
    starts = [start * kappa_ideal, _equation_error(u, pol, complete, dt, matrices, lower)]
    values = [crit.sse(x) if x is not None else math.inf for x in starts]
    theta = starts[int(np.argmin(values))]
    sse = min(values)
    if frozen or not (np.isfinite(sse) and sse > 0):
        raise TracksFileError("the displacements do not respond to the polarities (a frozen or empty record): "
                              "the structure cannot be measured")
    steps = _STEP * scale
    bar = progress_bar(total=MAX_NEWTON, desc="structure", unit="step", disable=None if progress else True)
    stencil, damping = None, 1e-3
    try:
        for it in range(MAX_NEWTON):
            stencil = crit.stencil(theta, steps)
            bar.update(1)
            if stencil is None:
                break
            g, h = stencil[0][0], stencil[1][0]
            d = _bounded_newton(theta, g, h, lower)
            if np.all(np.abs(d) <= NEWTON_SE * _jackknife_se(theta, stencil, lower) + 1e-9 * scale):
                break  # converged: the step is far below the statistical error
            improved = False
            for _ in range(8):  # Levenberg-Marquardt damping of the Newton step
                d = _bounded_newton(theta, g, h + damping * np.diag(np.abs(np.diag(h))), lower)
                trial = crit.sse(theta + d)
                if trial < sse:
                    improved, damping = True, max(damping / 10, 1e-9)
                    break
                damping *= 10
            if not improved:
                break
            theta, gain, sse = theta + d, (sse - trial) / sse, trial
            stencil = None
            if gain < NEWTON_RTOL:
                break
        diag["newton_steps"] = it + 1
    finally:
        bar.close()
    if stencil is None:
        stencil = crit.stencil(theta, steps)
    if stencil is None:
        raise TracksFileError("the structure fit ended next to the edge of the positive-definite set (an unstable "
                              "measured M): the structure cannot be measured from this record")
    grad, hess = stencil
    jack = np.array([theta + _jackknife_step(crit, theta, grad[b + 1], hess[b + 1], lower) for b in range(n_blocks)])
    g_best, oe_best, _ = crit.grams(theta)
    v0, sse_best, _, sff = oe_best.solve_sums(g_best.sum(0))
    diag.update({"criterion_evaluations": crit.calls, "sse_measured": sse_best, "sse_ideal": sse_ideal,
                 "residual_ratio_ideal_to_measured": sse_ideal / sse_best if sse_best > 0 else None,
                 "kappa_ideal": kappa_ideal, "start": ["ideal", "equation error"][int(np.argmin(values))]})

    kappa = theta[ref_index] / k_ref
    kappa_jk = jack[:, ref_index] / k_ref
    nb = n_blocks

    def jk_se(values):
        values = np.asarray(values, float)
        return float(math.sqrt((nb - 1) / nb * np.sum((values - values.mean(axis=0)) ** 2, axis=0)))

    meta = arrays.metadata
    unit_rate = "1/s" if meta.time_unit == "s" else "k/gamma"
    unit_v = f"{'px' if meta.units == 'px' else 'l_a'}{'/s' if meta.time_unit == 's' else ' k/gamma'}"
    kappa_e = _estimate(kappa, jk_se(kappa_jk), unit_rate, "kappa")
    v0_e = _estimate(v0, jk_se([crit.v0(th) for th in jack]), unit_v, "v0")
    coefficients = {}
    for i, name in enumerate(names):
        value = float(theta[i] / kappa)
        se = jk_se(jack[:, i] / kappa_jk)
        coefficients[name] = _coefficient(value, se, bool(is_bending[i]), name)
    m_hat = crit.matrix(theta) / kappa
    omega2 = sla.eigvalsh(m_hat)
    omega2_jk = np.array([sla.eigvalsh(crit.matrix(th) / (th[ref_index] / k_ref)) for th in jack])
    omega2_se = np.sqrt((nb - 1) / nb * np.sum((omega2_jk - omega2_jk.mean(0)) ** 2, axis=0))
    measured = _network_from(fitted_net, terms, theta / kappa)
    modes = normal_modes(measured) if measured is not None else None
    table = _mode_table(omega2, omega2_se, modes, ideal_modes)
    verdict = _verdict(table, coefficients, ideal_terms, kappa_e, kappa_ideal, diag, sff)
    diag["coefficients_ideal"] = ideal_terms
    diag["measured_network_representable"] = measured is not None
    return StructureFit(fitted_net, coefficients, kappa_e, v0_e, omega2, omega2_se, modes, ideal_modes, table,
                        verdict, diag, _time.perf_counter() - t0,
                        {"theta": jack, "kappa": kappa_jk, "omega2": omega2_jk})


def _estimate(value, se, unit, name) -> Estimate:
    if not (np.isfinite(value) and np.isfinite(se)) or value <= 0:
        return Estimate(None, (0.0, math.inf), math.inf, False, f"{name} could not be measured", unit)
    return Estimate(float(value), (float(value - Z95 * se), float(value + Z95 * se)), float(se), True, "", unit)


def _coefficient(value, se, bounded, name) -> Estimate:
    lo, hi = value - Z95 * se, value + Z95 * se
    if lo <= 0 <= hi:
        return Estimate(value, (max(lo, 0.0) if bounded else lo, hi), se, True, "compatible with zero", "k_ref")
    if se > RESOLVED_RTOL * abs(value):
        return Estimate(value, (lo, hi), se, True, f"{name} is not resolved by the data (relative error "
                        f"{se / abs(value):.2g})", "k_ref")
    return Estimate(value, (lo, hi), se, True, "", "k_ref")


def _network_from(network: SpringNetwork, terms, coefficients) -> SpringNetwork | None:
    """The network whose dynamical matrix is ``sum coefficient_j B_j`` (None when no spring network has it)."""
    values = dict(zip([t[0] for t in terms], coefficients))
    base = dict((t[0], t[2]) for t in terms)
    classes = np.array(network.bond_class)
    stiffness = network.stiffness.copy()
    rest = network.rest_lengths.copy()
    lengths = network.bond_lengths
    tension = network.stiffness * (1 - network.rest_lengths / network.bond_lengths)
    for name in dict.fromkeys(network.bond_class):
        m = classes == name
        k_c = base[f"{name} stiffness"]
        t_c = base[f"{name} tension"]
        new_k = stiffness[m] / k_c * values[f"{name} stiffness"]
        w_t = tension[m] / t_c if t_c != 0 else network.stiffness[m] / k_c
        new_t = w_t * values[f"{name} tension"]
        if np.any(new_k <= 0) or np.any(new_t >= new_k):
            return None
        stiffness[m] = new_k
        rest[m] = lengths[m] * (1 - new_t / new_k)
    angle = network.angle_stiffness.copy()
    angle_classes = np.array(network.angle_class)
    for name in dict.fromkeys(network.angle_class):
        m = angle_classes == name
        c_cls = base[name]
        angle[m] = (angle[m] / c_cls if c_cls > 0 else 1.0) * max(values[name], 0.0)
    name = (network.ideal().name or "network") + ", measured"
    return network.replace(stiffness=stiffness, rest_lengths=rest, angle_stiffness=angle, name=name,
                           linear_response=True)


def measured_network(fit: StructureFit) -> SpringNetwork:
    """The measured structure as a spring network (spacing 1): its dynamical matrix is the measured ``M``.

    Raises
    ------
    ParameterError
        When no spring network has that matrix (a class whose measured tension exceeds its stiffness,
        or a stiffness <= 0).
    """
    terms = dynamical_matrix_terms(fit.network)
    values = [fit.coefficients[t[0]].value for t in terms]
    net = _network_from(fit.network, terms, values)
    if net is None:
        raise ParameterError("the measured stiffness matrix is not that of a spring network (a class's tension "
                             "exceeds its stiffness, or a stiffness <= 0): the recording is not described by "
                             f"the terms of {fit.network.name}")
    return net


def _mode_table(omega2, se, modes, ideal_modes) -> pd.DataFrame:
    k = len(omega2)
    ideal = ideal_modes.omega2
    if modes is not None:
        # overlap of each measured mode with each degenerate level of the ideal network (its whole span)
        proj = (modes.vectors.T @ ideal_modes.vectors) ** 2                    # (measured, ideal)
        level = _level_index(ideal)
        by_level = np.zeros((k, level.max() + 1))
        np.add.at(by_level.T, level, proj.T)
        best_level = np.argmax(by_level, axis=1)
        best = np.array([np.flatnonzero(level == lv)[np.argmax(proj[m, level == lv])] for m, lv in enumerate(best_level)])
        best_overlap = np.sqrt(by_level[np.arange(k), best_level])
        same = np.sqrt(by_level[np.arange(k), level])
        kind = modes.kind
    else:
        best = np.arange(k)
        best_overlap = same = np.full(k, np.nan)
        kind = ideal_modes.kind
    rel = se / np.maximum(np.abs(omega2), 1e-300)
    # a mode fixed by the unit itself (e.g. a longitudinal mode of the reference springs alone) has a
    # jackknife error at rounding level: z is taken against an error of at least 1e-6 of omega^2
    floor = np.maximum(se, 1e-6 * np.abs(omega2))
    closest = ideal[best]
    return pd.DataFrame({"index": np.arange(1, k + 1), "omega2": omega2, "omega2_se": se,
                         "omega2_ideal": ideal, "closest_ideal_mode": best + 1, "overlap_closest": best_overlap,
                         "omega2_closest_ideal": closest, "ratio_to_ideal": omega2 / closest,
                         "z_vs_ideal": (omega2 - closest) / floor, "overlap_same_index": same, "kind": kind,
                         "resolved": rel <= RESOLVED_RTOL})


def _level_index(omega2, rtol=1e-8) -> np.ndarray:
    """Index of the degenerate level of each eigenvalue of an ascending spectrum."""
    scale = max(1.0, float(np.max(np.abs(omega2))))
    return np.r_[0, np.cumsum(np.diff(omega2) > rtol * scale)]


def _verdict(table, coefficients, ideal_terms, kappa, kappa_ideal, diag, sff) -> dict:
    low = table.head(COMPARED_MODES)
    resolved = low[low["resolved"]]
    unresolved = [int(i) for i in table.loc[~table["resolved"], "index"]]
    notes = []
    if unresolved:
        shown = ", ".join(str(i) for i in unresolved[:12]) + (" ..." if len(unresolved) > 12 else "")
        notes.append(f"the data cannot resolve {len(unresolved)} of the {len(table)} modes (relative error of "
                     f"omega^2 above {RESOLVED_RTOL:g}): {shown}")
    if not (sff > 0) or len(resolved) == 0:
        return {"ideal_describes_data": None, "max_abs_z": None, "unresolved_modes": unresolved,
                "text": "the data resolve none of the lowest modes: no verdict on the ideal network", "notes": notes}
    z = resolved["z_vs_ideal"].to_numpy()
    worst = resolved.iloc[int(np.argmax(np.abs(z)))]
    ok = bool(np.max(np.abs(z)) <= MISFIT_Z)
    w1 = table.iloc[0]
    head = (f"measured omega_1^2 = {w1['omega2']:.4g} +- {w1['omega2_se']:.2g} (units of the longitudinal spring "
            f"constant), ideal network {w1['omega2_ideal']:.4g} (ratio {w1['omega2'] / w1['omega2_ideal']:.3g})")
    if ok:
        text = (f"the ideal network describes the recording: {head}; every resolved mode among the lowest "
                f"{COMPARED_MODES} within {MISFIT_Z:g} standard errors of it (largest |z| = {np.max(np.abs(z)):.1f})")
    else:
        text = (f"THE IDEAL NETWORK DOES NOT DESCRIBE THE RECORDING: {head}; measured mode {int(worst['index'])} "
                f"({worst['kind']}) is {worst['ratio_to_ideal']:.3g} x the omega^2 of the closest ideal mode "
                f"({int(worst['closest_ideal_mode'])}; z = {worst['z_vs_ideal']:+.1f})"
                + (f"; the ideal modes alone would take kappa = {kappa_ideal:.4g} instead of the measured "
                   f"{kappa.value:.4g} {kappa.unit}" if kappa else ""))
    off = [f"{name} = {est.value:.3g} +- {est.se:.2g} (ideal {ideal_terms.get(name, 0.0):.3g})"
           for name, est in coefficients.items()
           if np.isfinite(est.se) and est.se > 0 and abs(est.value - ideal_terms.get(name, 0.0)) > MISFIT_Z * est.se]
    if off:
        notes.append("terms away from the ideal network: " + "; ".join(off))
    return {"ideal_describes_data": ok, "max_abs_z": float(np.max(np.abs(z))), "unresolved_modes": unresolved,
            "text": text, "notes": notes}
