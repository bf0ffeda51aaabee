"""Direct estimate of the model parameters from the equations of motion (step 1 of ``hexbug fit``).

In physical units the model ``eq:N_harmonic_approx`` reads::

    du/dt     = v0 n - kappa M u
    dtheta/dt = (1/l_a) n_perp . du/dt + sqrt(2 D_r) xi

with ``v0 = F0/gamma``, ``kappa = k/gamma``; the dimensionless parameters are ``Pi = v0/(kappa l_a)``
and ``D = D_r/kappa``. The estimator works on tracked frames sampled every ``dt``:

* **Positions** (projected on the normal modes ``phi_k`` of the ideal ladder, where the equation is
  diagonal): an output-error fit ``q_k(t) = v0 F_k(t; kappa omega_k^2) + r_k + s_k a_k^t``, where
  ``F_k`` is the exact response of mode ``k`` to the *measured polarities* (first-order hold between
  frames, so no finite-difference bias whatever ``kappa omega^2 dt``), ``r_k`` the reference (fitted
  unless the table carries the exact one) and ``s_k`` the initial transient. The regressors are
  built from the angles only, so localization noise on the positions is plain output noise: least
  squares stays unbiased. Profiled over ``v0`` and the nuisances, one-dimensional search over
  ``log kappa`` (or two, with separate longitudinal / transverse rates). ``sigma_pos`` is the rms
  residual (an upper bound on the localization noise).
* **Angles**: ``dtheta ~ (1/l_a) x`` with ``x = n_perp(theta_t) . [u_pred(t+1) - u(t)]``, the
  displacement increment the fitted position equation predicts from the (noise-free, model-
  filtered) state at ``t`` with the polarities held. Using the state at ``t`` only keeps the
  regressor from responding to the angular noise of the interval (the observed increment does: fast
  modes follow the polarities within a frame, which biased ``1/l_a`` several-fold at dt = 1).
  ``2 D_r dt_eff`` is the residual variance, plus twice its lag-1 autocovariance when the angles are
  noisy (the autocovariance is ``-sigma_theta^2``: it cancels the ``2 sigma_theta^2`` of noisy angles;
  applied only when it is resolved, more than 3 standard errors, otherwise the plain variance, twice
  as precise); with noisy angles ``1/l_a`` uses the previous frame's regressor as an instrument.
  ``dt_eff`` corrects, to first order, for the sampling interval: the noise of the interval turns
  the polarities, which changes their drift within that same interval. Far above threshold, where
  the predicted turn exceeds :data:`SUBSTEP_TURN` (rms, per frame), holding the polarities misses
  much of it; the turn is then integrated over the frame in substeps from the same state
  (:func:`~modelfit.fit._kernels.turn_prediction`) and ``1/l_a`` fitted to it by Gauss-Newton (the
  same sums, linearized: the turn's derivative in ``1/l_a`` is the regressor).
* **Uncertainties**: delete-a-block jackknife over ``n_blocks`` contiguous time blocks, on block
  sums (Grams) of the regressions; the stiffness optimum of each deletion from a quadratic fit of
  the criterion on a small grid.

The arithmetic kernels (the Gram sums, a numba kernel with its numpy reference, the output-error
criterion, the angular regressor) live in :mod:`modelfit.fit._kernels`, the bridging of gaps in
:mod:`modelfit.fit.gaps` and :class:`~modelfit.fit.estimate.Estimate` in :mod:`modelfit.fit.estimate`.
The tracks become arrays in the lattice frame through the measurement package's one
implementation (:func:`hexbug_tracking.arrays.tracks_to_arrays`,
:func:`hexbug_tracking.geometry.lattice_frame`).

A parameter the data cannot determine comes back as an :class:`Estimate` with
``identifiable=False``, an unbounded interval and the reason, never NaN.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from hexbug_tracking.arrays import TrackArrays, tracks_to_arrays
from hexbug_tracking.engine import resolve_engine
from hexbug_tracking.errors import ParameterError, TracksFileError
from hexbug_tracking.geometry import LatticeFrame
from hexbug_tracking.io.files import to_json
from hexbug_tracking.lattice import NormalModes, SpringNetwork, normal_modes
from hexbug_tracking.trig import sin_cos

from ._kernels import (
    ANGLE_LAGS,
    OutputError,
    angle_block_stats,
    angle_regressor,
    angle_solve,
    angle_sums,
    frame_blocks,
    jackknife_positions,
    minimize_log_kappa,
    refine_log_kappa,
    turn_prediction,
)
from .estimate import Z95, Estimate, positive_estimate
from .gaps import complete_positions
from .noise import NoiseModel, blur_coefficient, fast_mode_noise

__all__ = ["DirectFit", "estimate_direct", "fit_direct", "MIN_FRAMES"]

#: Fewer usable frames than this: nothing is estimated (every parameter flagged).
MIN_FRAMES = 20
#: Noise counts as detected when the lag-1 autocovariance is this many standard errors below 0.
_NOISE_Z = 3.0
#: Floor of the predicted spread of an increment's noise (``turn_prediction``) when it weights the residual.
MIN_SPREAD = 1e-3
#: Above this rms predicted turn per frame (radians) the angle regression integrates the turn over the
#: frame (:func:`~modelfit.fit._kernels.turn_prediction`) ...
SUBSTEP_TURN = 0.1
#: ... in steps of at most this rms turn ...
SUBSTEP_LENGTH = 0.08
#: ... and at most this many of them.
MAX_SUBSTEPS = 64
#: Gauss-Newton steps of beta on the integrated turn, at most, until beta moves by less than this
#: fraction (its standard error is ~1 %).
GAUSS_NEWTON_STEPS = 8
GAUSS_NEWTON_TOLERANCE = 1e-4
#: Gaps up to this many frames are bridged by linear interpolation of the positions.
MAX_GAP = 2


@dataclass
class DirectFit:
    """Result of :func:`estimate_direct`.

    Attributes
    ----------
    Pi, D : Estimate
        Dimensionless elasto-active coupling ``v0/(kappa l_a)`` and noise ``D_r/kappa``.
    physical : dict of str -> Estimate
        ``v0``, ``kappa`` (and ``kappa_perp_factor`` with separate stiffness), ``l_a``, ``D_r``,
        ``sigma_pos``, ``sigma_theta``, with units.
    diagnostics : dict
        Counts, noise detection, warnings (``list`` of str), block estimates.
    seconds : float
        Wall time of the estimate.
    """

    Pi: Estimate
    D: Estimate
    physical: dict
    diagnostics: dict
    seconds: float = 0.0
    units: dict = field(default_factory=dict)
    replicas: dict = field(default_factory=dict)  # jackknife (delete-a-block) values, for tests
    noise: NoiseModel | None = None

    @property
    def identifiable(self) -> bool:
        return bool(self.Pi) and bool(self.D)

    def to_dict(self) -> dict:
        """JSON-ready (no NaN)."""
        return to_json({"Pi": self.Pi.to_dict(), "D": self.D.to_dict(),
                        "physical": {k: v.to_dict() for k, v in self.physical.items()},
                        "diagnostics": self.diagnostics, "seconds": self.seconds, "units": self.units})


def _failed(reason, units, seconds, diagnostics):
    bad = Estimate(None, (0.0, math.inf), math.inf, False, reason)
    phys = {k: Estimate(None, (0.0, math.inf), math.inf, False, reason, u) for k, u in
            (("v0", units["velocity"]), ("kappa", units["rate"]), ("l_a", units["length"]),
             ("D_r", units["angular_diffusion"]), ("sigma_pos", units["length"]), ("sigma_theta", "rad"))}
    diagnostics = {**diagnostics, "warnings": diagnostics.get("warnings", []) + [reason]}
    return DirectFit(bad, bad, phys, diagnostics, seconds, units)


def _unit_names(units: str) -> dict:
    if units == "model":
        return {"length": "l_a", "time": "gamma/k", "velocity": "l_a k/gamma", "rate": "k/gamma",
                "angular_diffusion": "rad^2 k/gamma"}
    return {"length": "px", "time": "s", "velocity": "px/s", "rate": "1/s", "angular_diffusion": "rad^2/s"}


def estimate_direct(positions: np.ndarray, theta: np.ndarray, *, dt: float, network: SpringNetwork,
                    reference: np.ndarray | None = None, separate_stiffness: bool = False,
                    noise_correction: str = "auto", exact: bool = False, exposure: float | None = None,
                    sigma_theta: float | None = None, sigma_xy: float | None = None, n_blocks: int = 20,
                    units: str = "px", max_gap: int = MAX_GAP, engine: str = "auto", jackknife: bool = True,
                    log_kappa_start: float | None = None, modes: NormalModes | None = None) -> DirectFit:
    """Direct estimate of ``v0, kappa, l_a, D_r`` (hence ``Pi``, ``D``) from lattice-frame arrays.

    Parameters
    ----------
    positions : (T, N, 2) float array
        Node positions in the lattice frame (x along the ladder), any length unit; NaN when unseen.
    theta : (T, N) float array
        Polarities in the lattice frame, radians; NaN when unseen.
    dt : float
        Sampling interval, time units of the data.
    network : SpringNetwork
        The ideal ladder (its normal modes give the dynamical matrix ``M`` in units of k).
    reference : (N, 2) float array, optional
        Exact reference positions (simulations); else fitted as intercepts.
    separate_stiffness : bool
        Fit separate rates for the longitudinal (``kappa``) and transverse (``kappa_perp``) modes;
        ``Pi`` and ``D`` then use ``kappa``, and ``kappa_perp_factor = kappa_perp/kappa`` scales the
        transverse part of ``M`` (the effective ``omega_1^2``).
    noise_correction : {"auto", "on", "off"}
        The estimator of the angular noise (:mod:`modelfit.fit.noise`): ``on`` is the
        covariance-based one, unbiased under exposure averaging and localization noise; ``off`` the
        plain variance of the increments (biased by both: the naive estimate); ``auto`` the
        covariance-based one unless the record is ``exact``, where the variance is kept unless the
        lag-1 autocovariance shows localization noise (more than 3 standard errors).
    exact : bool
        The record is the motion itself (a simulation or a scene's truth, exposure 0).
    exposure : float, optional
        Exposure as a fraction of the frame interval (metadata or command line); None: not known
        (taken as 0 for the angular noise, and said so).
    sigma_theta, sigma_xy : float, optional
        The tracker's own angular (rad) and position (units of the tracks) localization errors,
        when the tracks carry them; else estimated from the data.
    n_blocks : int
        Time blocks of the jackknife.
    units : {"px", "model"}
        Only names the units of the physical parameters.
    max_gap : int
        Gaps up to this many frames are bridged by interpolation for the position equation.
    engine : {"auto", "numba", "numpy"}
        Kernel of the Gram sums (``auto`` = numba; numpy is the reference).
    jackknife : bool
        ``False``: point estimates only (the replicas of step 2, which need no error bars): no
        delete-a-block jackknife, every standard error 0 except the sampling floor of ``D``, and a
        parameter counts as identifiable when its estimate is positive.
    log_kappa_start : float, optional
        Natural log of a stiffness rate near the optimum (the recording's, for its replicas): the
        search is a few Newton steps from there (:func:`~modelfit.fit._kernels.refine_log_kappa`)
        instead of a scan of the whole range; the same optimum to ``1e-4`` in ``log kappa``.
    modes : NormalModes, optional
        ``normal_modes(network)`` when the caller has them (the replicas of step 2).

    Returns
    -------
    DirectFit
    """
    t0 = _time.perf_counter()
    engine = resolve_engine(engine)
    if noise_correction not in ("auto", "on", "off"):
        raise ParameterError(f"noise_correction must be 'auto', 'on' or 'off', got {noise_correction!r}")
    if not (np.isfinite(dt) and dt > 0):
        raise ParameterError(f"the sampling interval dt must be positive, got {dt}")
    positions = np.asarray(positions, dtype=float)
    theta = np.asarray(theta, dtype=float)
    t_len, n = theta.shape
    if positions.shape != (t_len, n, 2) or n != network.n_nodes:
        raise ParameterError(f"positions {positions.shape} and theta {theta.shape} do not match a network of "
                             f"{network.n_nodes} nodes")
    un = _unit_names(units)
    diag: dict = {"frames": int(t_len), "nodes": int(n), "dt": float(dt), "warnings": []}
    modes = normal_modes(network) if modes is None else modes
    if modes.vectors.shape != (2 * n, 2 * n):
        raise ParameterError(f"the modes are for {modes.vectors.shape[0] // 2} nodes, the network has {n}")
    if modes.is_floppy:
        raise ParameterError("the ladder has zero (floppy) modes (prestretch 1?): the stiffness cannot be fitted")
    omega2 = modes.omega2
    kind_perp = modes.kind == "transverse"
    phi = modes.vectors                                              # (2N, K)

    pos_c, th_c, info = complete_positions(positions, theta, network, max_gap)
    diag["interpolated_samples"] = info["interpolated_samples"]
    diag["rebuilt_nodes"] = info["rebuilt_nodes"]
    if info["rebuilt_nodes"]:
        diag["warnings"].append(f"node(s) {info['rebuilt_nodes']} seen in < 50 % of frames: rebuilt quasi-statically "
                                "from their neighbours for the position equation")
    # complete frames
    u_full = pos_c.reshape(t_len, 2 * n).copy()
    sin_c, cos_c = sin_cos(th_c)
    p_full = np.stack([cos_c, sin_c], axis=-1).reshape(t_len, 2 * n)
    del sin_c, cos_c
    if "_rebuild" in info:
        lost, lost_dof, keep_dof, gain = info["_rebuild"]
        ref_flat = None if reference is None else np.asarray(reference, float).ravel()
        if ref_flat is not None:
            base = ref_flat
        else:
            base = np.zeros(2 * n)
            seen_cols = np.any(np.isfinite(u_full), axis=0)
            base[seen_cols] = np.nanmedian(u_full[:, seen_cols], axis=0)
        # nodes never seen: their reference from the lattice fit of the others is not needed (the
        # intercepts absorb it); use the displacement of the observed ones
        uu = u_full - np.where(np.isfinite(base), base, 0.0)
        okk = np.all(np.isfinite(uu[:, keep_dof]), axis=1)
        rebuilt = np.full((t_len, len(lost_dof)), np.nan)
        rebuilt[okk] = uu[okk][:, keep_dof] @ gain.T
        u_full[:, lost_dof] = rebuilt + np.where(np.isfinite(base[lost_dof]), base[lost_dof], 0.0)
        # the lost nodes' polarity is unknown: use the mean polarity of the others (weight 1/N)
        mean_n = np.nanmean(np.where(np.isfinite(p_full), p_full, np.nan).reshape(t_len, n, 2), axis=1) \
            if okk.any() else np.zeros((t_len, 2))
        for i in lost:
            p_full[:, 2 * i:2 * i + 2] = np.where(np.isfinite(p_full[:, 2 * i:2 * i + 2]), p_full[:, 2 * i:2 * i + 2], mean_n)
    complete = np.all(np.isfinite(u_full), axis=1) & np.all(np.isfinite(p_full), axis=1)
    n_obs = int(complete.sum())
    diag["position_samples"] = n_obs
    n_blocks = int(max(2, min(n_blocks, n_obs // 10 if n_obs else 2)))
    starts = (np.arange(n_blocks) * t_len) // n_blocks
    diag["jackknife_blocks"] = n_blocks if jackknife else 0
    if n_obs < MIN_FRAMES:
        return _failed(f"only {n_obs} complete frames (need >= {MIN_FRAMES}): too few frames to fit",
                       un, _time.perf_counter() - t0, diag)
    # polarity series for the response filter: hold the last value over what is still missing
    p_fill = p_full if complete.all() else pd.DataFrame(p_full).ffill().bfill().to_numpy()
    ref_flat = None if reference is None else np.asarray(reference, float).ravel()
    u_disp = u_full - (ref_flat if ref_flat is not None else 0.0)
    q = np.where(complete[:, None], np.where(np.isfinite(u_disp), u_disp, 0.0) @ phi, 0.0)
    p = p_fill @ phi
    del u_full, u_disp, p_full, p_fill, pos_c  # (T, 2N) arrays: a long record holds few of them at once
    oe = OutputError(q, complete, p, omega2, kind_perp, dt, reference is not None, starts, engine=engine)
    q = oe.q  # the same values (zero where incomplete), one copy fewer
    lo = math.log(1e-4 / (dt * omega2.max()))
    hi = math.log(50.0 / (dt * omega2.min()))
    fun = lambda x: oe.sse(x)
    found = None if log_kappa_start is None or separate_stiffness else refine_log_kappa(fun, log_kappa_start, lo, hi)
    lk, edge = (np.array([found]), False) if found is not None else minimize_log_kappa(fun, lo, hi, separate_stiffness)
    v0, sse, sse_k, sff = oe.solve_sums(oe.block_grams(oe.kappas(lk) * omega2).sum(0))
    if edge:
        diag["warnings"].append("the stiffness rate sits at the edge of its search range")
    n_res = n_obs * len(omega2)
    sigma2 = sse / max(n_res - len(omega2) * (1 if reference is not None else 2) - 2, 1)
    diag["position_residual_rms"] = math.sqrt(sigma2)
    jk_pos = jackknife_positions(oe, lk, separate_stiffness, n_blocks) if jackknife else []

    # angle regression on the drift predicted from the model-filtered state at t
    q_model, r_fit = oe.fitted(lk, v0)
    lam = oe.kappas(lk) * omega2
    a = np.exp(-lam * dt)
    angle_args = (q_model, p, theta, np.isfinite(theta), phi, a, lam, v0, starts)
    # an exact record needs the longer lags only if it shows noise after all (below)
    n_lags = 1 if exact else ANGLE_LAGS
    ang = angle_sums(*angle_args, engine=engine, n_lags=n_lags)
    angsum = {k: v.sum() for k, v in ang.items()}
    diag["angle_increments"] = int(angsum["n"])
    diag["rms_angle_increment_rad"] = float(np.sqrt(angsum["yy"] / max(angsum["n"], 1)))

    beta0, g0_0, g1_0, _ = angle_solve(angsum, False)
    ang_w = angsum_w = None  # the block sums of the weighted residuals, far above threshold (below)
    # far above threshold the polarities turn a good part of a turn between frames: the turn is then
    # integrated over the frame in substeps, and beta fitted to it by Gauss-Newton (the regression
    # linearized at the last beta: the same sums, with the turn's derivative in beta as regressor)
    turn_rms = abs(beta0) * math.sqrt(angsum["xx"] / max(angsum["n"], 1.0))
    substeps = 1 if not turn_rms > SUBSTEP_TURN else min(MAX_SUBSTEPS, math.ceil(turn_rms / SUBSTEP_LENGTH))
    diag["angle_substeps"] = substeps
    diag["angle_noise_weighted"] = False
    if substeps > 1:
        _, y_obs, ok_lin, nmu_lin, mm_lin = angle_regressor(q_model, p, np.where(np.isfinite(theta), theta, 0.0),
                                                            np.ones(t_len, bool), phi, a, lam, v0, np.zeros_like(lam))
        ok_lin &= np.isfinite(theta[:-1]) & np.isfinite(theta[1:])
        q_start = q_model[:-1]
        th_start = np.where(ok_lin, theta[:-1], 0.0)
        blocks = frame_blocks(starts, t_len)
        gauss_newton_iv = noise_correction == "on" or (noise_correction == "auto" and not exact)

        # the noise is estimated from the residuals weighted by the predicted spread of each one's own
        # noise over the frame (which then replaces the first-order interval correction nmu, mm): far
        # above threshold that spread ranges over an order of magnitude, and the plain variance is
        # dominated by the most spread increments (the direct D's scatter over exact records 2.3 % -> 0.7 %). 1/l_a
        # stays the plain regression's: weighted, it gained nothing on exact records and leaned further
        # on the tracked angles' errors. Not for exposure-averaged records, whose residual is not the
        # noise of the instant propagated (measured: no gain there)
        weighted = not exposure
        diag["angle_noise_weighted"] = weighted

        def substep_sums(beta_lin, n_lags):
            """The block sums linearized at beta_lin, and those of the weighted residuals (or None)."""
            turn, slope, spread = turn_prediction(q_start, th_start, phi, lam, v0, beta_lin, dt, substeps)
            miss = y_obs - turn
            miss -= (2 * np.pi) * np.round(miss / (2 * np.pi))     # a turn of more than half a turn wraps
            y_lin = miss + beta_lin * slope

            def sums(weight, nmu, mm):
                zero = lambda arr: np.where(ok_lin, arr * weight, 0.0)
                return angle_block_stats(zero(slope), zero(y_lin), ok_lin, blocks, len(starts), zero(nmu),
                                         zero(mm), n_lags)

            plain = sums(1.0, nmu_lin, mm_lin)
            if not weighted:
                return plain, None
            none = np.zeros_like(slope)
            return plain, sums(1.0 / np.sqrt(np.maximum(spread, MIN_SPREAD)), none, none)

        beta_lin = beta0
        for _ in range(GAUSS_NEWTON_STEPS):
            ang, ang_w = substep_sums(beta_lin, n_lags)
            angsum = {k: v.sum() for k, v in ang.items()}
            beta_new = angle_solve(angsum, gauss_newton_iv)[0]
            if abs(beta_new - beta_lin) <= GAUSS_NEWTON_TOLERANCE * abs(beta_lin):
                break  # (the sums linearized at beta_lin hold to second order in the difference)
            beta_lin = beta_new
        angsum_w = None if ang_w is None else {k: v.sum() for k, v in ang_w.items()}
        _, g0_0, g1_0, _ = angle_solve(angsum_w or angsum, False, beta=angle_solve(angsum, False)[0])
    ang_noise_z = -g1_0 / (g0_0 / math.sqrt(max(angsum["n1"], 1.0))) if g0_0 > 0 else 0.0
    if noise_correction == "auto":
        noise_on = bool(not exact or ang_noise_z > _NOISE_Z)
    else:
        noise_on = noise_correction == "on"
    if noise_on and exact:
        if substeps > 1:
            ang, ang_w = substep_sums(beta_lin, ANGLE_LAGS)
            angsum_w = None if ang_w is None else {k: v.sum() for k, v in ang_w.items()}
        else:
            ang = angle_sums(*angle_args, engine=engine, n_lags=ANGLE_LAGS)
        angsum = {k: v.sum() for k, v in ang.items()}
    diag["noise_correction"] = noise_on
    diag["noise_detection_z"] = float(ang_noise_z)
    blur = blur_coefficient(exposure or 0.0)

    def derive(lkk, v0_, angs, angs_w):
        kappa = float(np.exp(lkk[0]))
        kappa_perp = float(np.exp(lkk[-1]))
        beta, g0, g1, g_lags = angle_solve(angs, noise_on)
        if angs_w is not None:  # the noise from the weighted residuals of the same beta
            _, g0, g1, g_lags = angle_solve(angs_w, noise_on, beta=beta)
            angs = angs_w       # (whose interval terms nmu, mm are zero: the spread replaces them)
        # with measurement noise: the long-run variance g0 + 2 (g1 + ... + g_K), 2 D_r dt for any
        # stationary tracking error correlated over up to K = ANGLE_LAGS frames (white noise, motion blur,
        # the lag of H.264's inter-frame prediction); without: the variance
        two_dr_dt = g0 + 2 * g_lags if noise_on else g0
        # sampling-interval correction: the angular noise of the interval moves the polarities, which
        # changes their drift within the same interval (directly, by n . kappa M u, and through the
        # displacements that follow the polarity); to first order the residual variance is
        # 2 D_r [dt + beta dt^2 <n . kappa M u> - beta v0 (dt^2 - 2 <m>)]
        nn_ = max(angs["n"], 1.0)
        eff_dt = dt + beta * dt * dt * angs["nmu"] / nn_ - beta * v0_ * (dt * dt - 2 * angs["mm"] / nn_)
        if not (eff_dt > 0.2 * dt):
            eff_dt = dt
        d_r = max(two_dr_dt, 0.0) / (2 * eff_dt)
        # the lag-1 autocovariance is 2 D_r dt R - sigma^2 (modelfit.fit.noise): the angular noise from
        # the exposure, or the exposure from the tracker's sigma_theta
        if sigma_theta is not None:
            sigma_th2 = sigma_theta ** 2
            exposure_est = 6.0 * (g1 + sigma_th2) / two_dr_dt if two_dr_dt > 0 else 0.0
        else:
            sigma_th2 = max(blur * two_dr_dt - g1, 0.0) if noise_on else 0.0
            exposure_est = math.nan
        pi = v0_ * beta / kappa
        return {"kappa": kappa, "kappa_perp_factor": kappa_perp / kappa, "v0": v0_, "beta": beta,
                "D_r": d_r, "Pi": pi, "D": d_r / kappa, "sigma_theta": math.sqrt(sigma_th2),
                "two_dr_dt_raw": two_dr_dt, "lag1_covariance": g1, "exposure": exposure_est}

    est = derive(np.atleast_1d(lk), v0, angsum, angsum_w)
    jk = [derive(np.atleast_1d(lkb), v0b, {k: angsum[k] - ang[k][b] for k in angsum},
                 None if ang_w is None else {k: angsum_w[k] - ang_w[k][b] for k in angsum_w})
          for b, (lkb, v0b) in enumerate(jk_pos)]
    nb = len(jk)
    keys = ["kappa", "kappa_perp_factor", "v0", "beta", "D_r", "Pi", "D", "sigma_theta", "exposure", "lag1_covariance"]
    se = {}
    for k in keys:
        vals = np.array([j[k] for j in jk], float)
        se[k] = float(math.sqrt((nb - 1) / nb * np.sum((vals - vals.mean()) ** 2))) if nb >= 2 else \
            (math.inf if jackknife else 0.0)
    replicas = {k: np.array([j[k] for j in jk], float) for k in keys}
    # floor the error of D_r by the Gaussian sampling error of a variance from n increments (a
    # jackknife over few blocks is itself noisy)
    n_inc = max(angsum["n"], 1.0)
    floor_rel = math.sqrt((6.0 if noise_on else 2.0) / n_inc)
    se["D_r"] = max(se["D_r"], est["D_r"] * floor_rel)
    se["D"] = max(se["D"], est["D"] * floor_rel)

    # identifiability
    warnings = diag["warnings"]
    reasons = {}
    if not (sff > 0) or diag["rms_angle_increment_rad"] < 1e-12:
        reasons["kappa"] = ("the polarities do not move (frozen state): the response of the displacements, hence "
                            "the stiffness rate, is not identifiable")
        reasons["v0"] = reasons["kappa"]
    if not (angsum["xx"] > 0):
        reasons["beta"] = ("the polarities do not turn towards the displacements above the noise (frozen state "
                           "or too few frames): 1/l_a, hence Pi, is not identifiable")
    if n_obs < 200:
        warnings.append(f"only {n_obs} complete frames: the intervals rest on few data")
    phys = {}
    phys["v0"] = positive_estimate(est["v0"], se["v0"], unit=un["velocity"], name="v0", reason_if_bad=reasons.get("v0"))
    phys["kappa"] = positive_estimate(est["kappa"], se["kappa"], unit=un["rate"], name="kappa",
                                       reason_if_bad=reasons.get("kappa"))
    if separate_stiffness:
        phys["kappa_perp_factor"] = positive_estimate(est["kappa_perp_factor"], se["kappa_perp_factor"],
                                                       name="kappa_perp/kappa", reason_if_bad=reasons.get("kappa"))
    beta_e = positive_estimate(est["beta"], se["beta"], name="1/l_a", reason_if_bad=reasons.get("beta"))
    if beta_e:
        lo_b, hi_b = beta_e.interval
        phys["l_a"] = Estimate(1.0 / est["beta"], (1.0 / hi_b, 1.0 / lo_b if lo_b > 0 else math.inf),
                               se["beta"] / est["beta"] ** 2, True, "", un["length"])
    else:
        phys["l_a"] = Estimate(None, (0.0, math.inf), math.inf, False, beta_e.reason, un["length"])
    d_r, se_dr = est["D_r"], se["D_r"]
    if not (np.isfinite(se_dr) and se_dr > 0):
        se_dr = max(abs(d_r), 1e-300)
    phys["D_r"] = Estimate(d_r, (max(0.0, d_r - Z95 * se_dr), d_r + Z95 * se_dr), se_dr, True, "",
                           un["angular_diffusion"])
    noise = _noise_model(est, se, noise_on=noise_on, exposure=exposure, sigma_theta=sigma_theta,
                         sigma_xy=sigma_xy, q=q, complete=complete, q_model=q_model, r_fit=r_fit, lam=lam, dt=dt)
    diag["noise_model"] = noise.to_dict()
    warnings.extend(noise.notes)
    phys["sigma_pos"] = Estimate(noise.sigma_xy, (0.0, math.inf), math.inf, True, noise.sigma_xy_source,
                                 un["length"])
    phys["sigma_theta"] = Estimate(noise.sigma_theta, (max(0.0, est["sigma_theta"] - Z95 * se["sigma_theta"]),
                                   est["sigma_theta"] + Z95 * se["sigma_theta"]), se["sigma_theta"], True,
                                   noise.sigma_theta_source, "rad")
    pi_reason = reasons.get("beta") or reasons.get("kappa")
    pi_e = positive_estimate(est["Pi"], se["Pi"], name="Pi", reason_if_bad=pi_reason)
    if phys["kappa"]:
        d_val, se_d = est["D"], se["D"]
        if not (np.isfinite(se_d) and se_d > 0):
            se_d = max(d_val, 1e-300)
        if d_val - Z95 * se_d <= 0 or est["two_dr_dt_raw"] < 1e-24:   # below rounding of the angles
            d_e = Estimate(max(d_val, 0.0), (0.0, max(d_val, 0.0) + Z95 * se_d), se_d, True,
                           "compatible with zero noise (upper bound given)")
        else:
            d_e = Estimate(d_val, (d_val - Z95 * se_d, d_val + Z95 * se_d), se_d, True, "")
    elif d_r == 0.0 and diag["rms_angle_increment_rad"] < 1e-12:
        d_e = Estimate(0.0, (0.0, 0.0), 0.0, True, "the polarities never move: no angular noise at all")
    else:
        d_e = Estimate(None, (0.0, math.inf), math.inf, False, phys["kappa"].reason)
    diag["warnings"] = warnings
    diag["raw"] = {k: float(v) for k, v in est.items()}
    diag["reference_fitted"] = reference is None
    seconds = _time.perf_counter() - t0
    return DirectFit(pi_e, d_e, phys, diag, seconds, un, replicas, noise)


def _noise_model(est, se, *, noise_on, exposure, sigma_theta, sigma_xy, q, complete, q_model, r_fit, lam,
                 dt) -> NoiseModel:
    """Each part of the noise model, its size and where it came from (:mod:`modelfit.fit.noise`)."""
    notes = []
    if sigma_theta is not None:
        th_source = "the tracker's per-row sigma_theta (median)"
        if exposure is not None:
            exp_used, exp_source = float(exposure), "given (metadata or --exposure)"
        else:
            exp_used = float(min(max(est["exposure"], 0.0), 1.0)) if np.isfinite(est["exposure"]) else 0.0
            exp_source = ("estimated from the lag-1 covariance of the angle increments and the tracker's "
                          f"sigma_theta ({est['exposure']:.3g} +- {se['exposure']:.2g})")
    else:
        exp_used = 0.0 if exposure is None else float(exposure)
        exp_source = "given (metadata or --exposure)" if exposure is not None else \
            "assumed 0: not known (give --exposure, or tracks with the tracker's sigma_theta)"
        if not noise_on:
            th_source = "not detected in the lag-1 autocovariance of the angle increments (set to 0)"
        else:
            th_source = f"from the lag-1 autocovariance of the angle increments, given exposure {exp_used:g}"
            excess = est["lag1_covariance"] - blur_coefficient(exp_used) * est["two_dr_dt_raw"]
            if excess > 2 * se["lag1_covariance"] and est["two_dr_dt_raw"] > 0:
                notes.append(f"the angle increments are positively correlated (lag-1 autocovariance "
                             f"{est['lag1_covariance'] / est['two_dr_dt_raw']:.3g} x 2 D_r dt): more temporal "
                             f"smoothing than exposure {exp_used:g} explains (an effective exposure of at least "
                             f"{6 * est['lag1_covariance'] / est['two_dr_dt_raw']:.2g}: motion blur, or the video "
                             "codec's inter-frame prediction); D is unaffected (covariance-based estimator)")
    if sigma_xy is not None:
        xy, xy_source = float(sigma_xy), "the tracker's per-row sigma_xy (median)"
    else:
        residual = np.where(complete[:, None], q - q_model - r_fit, 0.0)
        xy = math.sqrt(max(fast_mode_noise(residual, complete, lam * dt), 0.0))
        xy_source = "from the position residuals of the fastest modes (quasi-static, nearly exact at the frames)"
    return NoiseModel("covariance" if noise_on else "variance", exp_used, exp_source, est["sigma_theta"],
                      th_source, xy, xy_source, tuple(notes))


def fit_direct(tracks, *, network: SpringNetwork | None = None, frame: LatticeFrame | None = None,
               exposure: float | None = None, **options) -> DirectFit:
    """Direct estimate from a tracks table (pixels and seconds, or model units).

    Parameters
    ----------
    tracks : DataFrame or TrackArrays
        The recording; its metadata gives the structure, the frame rate, the units, the camera's
        exposure and, for simulations and scene truth, the exact reference positions; its optional
        ``sigma_theta`` and ``sigma_xy`` columns the tracker's localization errors.
    network : SpringNetwork, optional
        The network whose dynamical matrix is fitted (default: the structure the metadata names).
    frame : LatticeFrame, optional
        The recording's lattice frame, when already fitted.
    exposure : float, optional
        Exposure as a fraction of the frame interval, overriding the metadata's.
    **options
        Passed to :func:`estimate_direct` (``separate_stiffness``, ``noise_correction``, ``n_blocks``,
        ``jackknife``, ``log_kappa_start``).

    Returns
    -------
    DirectFit

    Examples
    --------
    >>> from hexbug_tracking import Ladder
    >>> from modelfit import simulate_ladder, trajectory_to_tracks
    >>> ladder = Ladder(2, 12, spacing=10.0)
    >>> traj = simulate_ladder(ladder, pi=0.3, noise=0.1, n_steps=60_000, save_every=20, seed=3)
    >>> fit = fit_direct(trajectory_to_tracks(traj, ladder))
    >>> bool(abs(fit.Pi.value / 0.3 - 1) < 0.1), bool(abs(fit.D.value / 0.1 - 1) < 0.1), fit.noise.estimator
    (True, True, 'variance')
    """
    arrays = tracks if isinstance(tracks, TrackArrays) else tracks_to_arrays(tracks)
    if len(arrays.frames) < 2:
        raise TracksFileError("the tracks table has a single frame; a fit needs a time series")
    meta = arrays.metadata
    frame = arrays.lattice_frame() if frame is None else frame
    # lattice-frame components in the table's own length unit (kappa and l_a carry the units)
    ref = None if meta.reference_positions is None else frame.rotate(meta.reference_positions)
    known = {name: float(np.nanmedian(values)) if np.isfinite(values).any() else None
             for name, values in arrays.quality.items() if name in ("sigma_theta", "sigma_xy")}
    result = estimate_direct(frame.rotate(arrays.positions), frame.angles(arrays.theta), dt=arrays.dt,
                             network=network or meta.structure.network(), reference=ref, units=meta.units,
                             exact=meta.is_exact, exposure=meta.camera.exposure if exposure is None else exposure,
                             **known, **options)
    result.diagnostics["lattice_rotation_deg"] = frame.rotation_deg
    result.diagnostics["lattice_spacing"] = frame.spacing
    result.diagnostics["clock"] = dict(arrays.clock)
    if arrays.clock and not arrays.clock["regular"]:
        c = arrays.clock
        result.diagnostics.setdefault("warnings", []).append(
            f"irregular clock: {c['dropped']} dropped or absent frames (left as gaps), {c['repeated_time']} repeated "
            f"time stamps and {c.get('duplicated_image', 0)} duplicated images (each kept once)")
    return result
