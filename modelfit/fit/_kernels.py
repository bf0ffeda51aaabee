"""Arithmetic of the direct fit (:mod:`modelfit.fit.direct`): Gram sums, output-error criterion,
angular regressor.

The hot loop (the per-mode response to the polarities and the block Gram sums) is a numba kernel,
:func:`grams_numba`, with the plain numpy reference :func:`grams_numpy` kept for the tests.
"""

from __future__ import annotations

import numba
import numpy as np
from scipy import optimize

from hexbug_tracking.trig import sin_cos_scalar

__all__ = ["OutputError", "grams_numba", "grams_numpy", "fitted_numba", "jackknife_positions", "minimize_log_kappa",
           "refine_log_kappa", "angle_regressor", "angle_block_stats", "angle_sums_numba", "angle_sums",
           "angle_sum_names", "angle_solve", "ANGLE_LAGS"]


def hold_weights(lam: np.ndarray, dt: float):
    """a = exp(-lam dt) and first-order-hold weights w0 (for p(t)) and w1 (for p(t+1))."""
    h = lam * dt
    a = np.exp(-h)
    small = h < 1e-3
    hs = np.where(small, 1.0, h)
    # w0 = (1 - e^-h (1 + h)) / (lam^2 dt) = dt * (1 - e^-h(1+h)) / h^2
    g0 = np.where(small, 0.5 - h / 3 + h * h / 8, (1 - a * (1 + hs)) / hs ** 2)
    g_all = np.where(small, 1 - h / 2 + h * h / 6, -np.expm1(-hs) / hs)
    return a, dt * g0, dt * (g_all - g0)


def grams_numpy(q, p, obs, a, w0, w1, starts):
    """Reference: response F by recursion, then per-block Grams of [q, F, 1, a^t] (B, K, 4, 4)."""
    t_len, k = q.shape
    f = np.empty_like(p)
    f[0] = w1 * p[0]
    for t in range(1, t_len):
        f[t] = a * f[t - 1] + w0 * p[t - 1] + w1 * p[t]
    with np.errstate(under="ignore"):
        tr = a[None, :] ** np.arange(t_len)[:, None]
    w = obs[:, None, None] * np.stack([q, f, np.ones_like(f), tr], axis=-1)
    wt = np.ascontiguousarray(w.transpose(1, 2, 0))                 # (K, 4, T)
    bounds = list(starts) + [t_len]
    return np.stack([wt[:, :, s:e] @ wt[:, :, s:e].transpose(0, 2, 1) for s, e in zip(bounds[:-1], bounds[1:])])


@numba.njit(cache=True)
def _advance(f, tr, p, t, a, w0, w1):
    """One step of the response recursion, in place: ``f = a f + w0 p[t-1] + w1 p[t]`` (``f = w1 p[0]``
    at t = 0) and the transient ``tr = a^t`` (flushed to 0 below 1e-300)."""
    for m in range(f.size):
        if t == 0:
            f[m] = w1[m] * p[0, m]
        else:
            f[m] = a[m] * f[m] + w0[m] * p[t - 1, m] + w1[m] * p[t, m]
            tr[m] = tr[m] * a[m]
            if tr[m] < 1e-300:
                tr[m] = 0.0


@numba.njit(cache=True)
def grams_numba(q, p, obs, a, w0, w1, starts):
    """Compiled kernel of :func:`grams_numpy` (same recursion, same sums)."""
    t_len, k = q.shape
    nb = starts.size
    g = np.zeros((nb, k, 4, 4))
    f = np.zeros(k)
    tr = np.ones(k)
    b = 0
    for t in range(t_len):
        while b + 1 < nb and t >= starts[b + 1]:
            b += 1
        _advance(f, tr, p, t, a, w0, w1)
        if obs[t] > 0:
            for m in range(k):
                qq = q[t, m]
                ff = f[m]
                ee = tr[m]
                gb = g[b, m]
                gb[0, 0] += qq * qq
                gb[0, 1] += qq * ff
                gb[0, 2] += qq
                gb[0, 3] += qq * ee
                gb[1, 1] += ff * ff
                gb[1, 2] += ff
                gb[1, 3] += ff * ee
                gb[2, 2] += 1.0
                gb[2, 3] += ee
                gb[3, 3] += ee * ee
    for b in range(nb):
        for m in range(k):
            for i in range(4):
                for j in range(i):
                    g[b, m, i, j] = g[b, m, j, i]
    return g


@numba.njit(cache=True)
def fitted_numba(p, a, w0, w1, v0, s):
    """Compiled ``v0 F + s a^t`` (T, K) of :meth:`OutputError.fitted` (the Gram kernels' recursion)."""
    t_len, k = p.shape
    out = np.empty((t_len, k))
    f = np.zeros(k)
    tr = np.ones(k)
    for t in range(t_len):
        _advance(f, tr, p, t, a, w0, w1)
        for m in range(k):
            out[t, m] = v0 * f[m] + s[m] * tr[m]
    return out


def scaled_pinv(zz: np.ndarray) -> np.ndarray:
    """Pseudo-inverse of a stack of small Gram matrices, column-scaled; vanishing columns (a transient
    that has decayed to nothing) drop out instead of overflowing."""
    d = np.sqrt(np.maximum(np.einsum("kii->ki", zz), 0.0))
    alive = d > 1e-90  # the transient column of a fast mode decays to nothing
    ds = np.where(alive, d, 1.0)
    both = alive[:, :, None] & alive[:, None, :]
    zs = np.where(both, zz / ds[:, :, None] / ds[:, None, :], 0.0)
    inv = np.linalg.pinv(zs, rcond=1e-12)
    return np.where(both, inv / ds[:, :, None] / ds[:, None, :], 0.0)


class OutputError:
    """Output-error fit of the position equation in the mode basis.

    ``q_k(t) = v0 F_k(t; lam_k) + r_k + s_k exp(-lam_k t dt) + e_k(t)`` where ``F_k`` is the exact
    response of mode ``k`` (rate ``lam_k = kappa omega_k^2``) to the measured polarity projection
    ``p_k`` (first-order hold between frames), ``r_k`` the reference (fitted unless known) and
    ``s_k`` the initial transient. The regressors are built from the angles only, so localization
    noise on the positions is plain output noise: least squares stays unbiased, at any frame
    interval.
    """

    def __init__(self, q, obs, p, omega2, kind_perp, dt, ref_known, starts, engine="numba"):
        self.engine = engine
        self.q = np.where(obs[:, None], q, 0.0)
        self.obs = obs.astype(float)
        self.p = p
        self.omega2 = omega2
        self.kind_perp = kind_perp
        self.dt = dt
        self.ref_known = ref_known
        self.starts = starts
        self.tt = np.arange(len(q)) * dt
        self._cache = {}

    def kappas(self, log_kappa):
        lk = np.atleast_1d(log_kappa)
        return np.where(self.kind_perp, np.exp(lk[-1]), np.exp(lk[0]))

    def response(self, lam):
        """F (T, K) for the rates lam (K,)."""
        from scipy.signal import lfilter

        a, w0, w1 = hold_weights(lam, self.dt)
        f = np.empty_like(self.p)
        for k in range(len(lam)):
            f[:, k] = lfilter([w1[k], w0[k]], [1.0, -a[k]], self.p[:, k])
        return f  # same recursion as the Gram kernels: f[0] = w1 p[0], f[t] = a f[t-1] + w0 p[t-1] + w1 p[t]

    def block_grams(self, lam):
        """Per-block sums of the products of [q, F, 1, transient] per mode: (B, K, 4, 4)."""
        key = tuple(np.round(np.log(lam), 12))
        if key in self._cache:
            return self._cache[key]
        a, w0, w1 = hold_weights(lam, self.dt)
        if self.engine == "numba":
            g = grams_numba(self.q, self.p, self.obs, a, w0, w1, self.starts.astype(np.int64))
        else:
            g = grams_numpy(self.q, self.p, self.obs, a, w0, w1, self.starts)
        if len(self._cache) > 400:
            self._cache.clear()
        self._cache[key] = g
        return g

    def profile(self, g):
        """Per-mode profiled sums (S_qq, S_qF, S_FF) from Grams (K, 4, 4) after removing the nuisances."""
        nz = [3] if self.ref_known else [2, 3]
        zinv = scaled_pinv(g[:, nz][:, :, nz])
        zq = g[:, nz, 0]
        zf = g[:, nz, 1]
        sqq = g[:, 0, 0] - np.einsum("kz,kzy,ky->k", zq, zinv, zq)
        sqf = g[:, 0, 1] - np.einsum("kz,kzy,ky->k", zq, zinv, zf)
        sff = g[:, 1, 1] - np.einsum("kz,kzy,ky->k", zf, zinv, zf)
        return sqq, sqf, sff

    def solve_sums(self, g):
        """v0, SSE and per-mode nuisances from a summed Gram (K, 4, 4)."""
        sqq, sqf, sff = self.profile(g)
        den = sff.sum()
        v0 = sqf.sum() / den if den > 0 else 0.0
        sse = sqq - 2 * v0 * sqf + v0 ** 2 * sff
        return float(v0), float(max(sse.sum(), 0.0)), sse, float(den)

    def sse(self, log_kappa, drop=None):
        g = self.block_grams(self.kappas(log_kappa) * self.omega2)
        gs = g.sum(0) if drop is None else g.sum(0) - g[drop]
        return self.solve_sums(gs)[1]

    def nuisances(self, log_kappa, v0):
        """r_k and s_k at the full-data optimum."""
        g = self.block_grams(self.kappas(log_kappa) * self.omega2).sum(0)
        nz = [3] if self.ref_known else [2, 3]
        rhs = g[:, nz, 0] - v0 * g[:, nz, 1]
        coef = np.einsum("kzy,ky->kz", scaled_pinv(g[:, nz][:, :, nz]), rhs)
        if self.ref_known:
            return np.zeros(len(self.omega2)), coef[:, 0]
        return coef[:, 0], coef[:, 1]

    def fitted(self, log_kappa, v0):
        """Model displacements q - r (T, K) from the fitted response and transient."""
        lam = self.kappas(log_kappa) * self.omega2
        r, s = self.nuisances(log_kappa, v0)
        a, w0, w1 = hold_weights(lam, self.dt)
        if self.engine == "numba":
            return fitted_numba(self.p, a, w0, w1, float(v0), s), r
        f = self.response(lam)
        with np.errstate(under="ignore"):
            tr = a[None, :] ** np.arange(len(f))[:, None]
        return v0 * f + s * tr, r


def jackknife_positions(oe: OutputError, lk, separate: bool, n_blocks: int):
    """Delete-a-block optima (log kappa, v0) from a quadratic fit of the SSE on a small grid.

    The per-block Grams are computed once per grid point, so each deletion costs nothing; the grid
    is widened until every deletion's optimum lies inside it.
    """
    lk = np.atleast_1d(np.asarray(lk, float))
    half = 0.01
    omega2, perp = oe.omega2, oe.kind_perp
    for _ in range(6):
        offs = np.linspace(-half, half, 5)
        grams = [oe.block_grams(np.exp(lk[0] + o) * omega2) if not separate else None for o in offs]
        out, inside = [], True
        if not separate:
            tot = [g.sum(0) for g in grams]
            for b in range(n_blocks):
                vals = np.array([oe.solve_sums(t - g[b])[1] for t, g in zip(tot, grams)])
                v0s = np.array([oe.solve_sums(t - g[b])[0] for t, g in zip(tot, grams)])
                c2, c1, c0 = np.polyfit(offs, vals, 2)
                x = -c1 / (2 * c2) if c2 > 0 else offs[int(np.argmin(vals))]
                inside &= abs(x) <= half
                out.append((np.array([lk[0] + x]), float(np.polyval(np.polyfit(offs, v0s, 2), x))))
        else:
            gpar = [oe.block_grams(np.exp(lk[0] + o) * omega2) for o in offs]
            gperp = [oe.block_grams(np.exp(lk[-1] + o) * omega2) for o in offs]
            pts = [(i, j) for i in range(5) for j in range(5)]
            comb = {(i, j): np.where(perp[None, :, None, None], gperp[j], gpar[i]) for i, j in pts}
            design = np.array([[1, offs[i], offs[j], offs[i] ** 2, offs[i] * offs[j], offs[j] ** 2] for i, j in pts])
            for b in range(n_blocks):
                vals = np.array([oe.solve_sums(comb[ij].sum(0) - comb[ij][b])[1] for ij in pts])
                c = np.linalg.lstsq(design, vals, rcond=None)[0]
                hess = np.array([[2 * c[3], c[4]], [c[4], 2 * c[5]]])
                try:
                    x = -np.linalg.solve(hess, c[1:3])
                except np.linalg.LinAlgError:
                    x = np.zeros(2)
                inside &= bool(np.all(np.abs(x) <= half))
                v0s = np.array([oe.solve_sums(comb[ij].sum(0) - comb[ij][b])[0] for ij in pts])
                cv = np.linalg.lstsq(design, v0s, rcond=None)[0]
                v0b = float(cv @ np.array([1, x[0], x[1], x[0] ** 2, x[0] * x[1], x[1] ** 2]))
                out.append((lk + x, v0b))
        if inside:
            break
        half *= 4
    return out


def minimize_log_kappa(fun, lo, hi, separate, start=None, n_grid=11):
    """Grid + Brent on log kappa (or coordinate-wise for the par/perp pair)."""
    def one_d(f, a, b, n):
        grid = np.linspace(a, b, n)
        vals = np.array([f(x) for x in grid])
        vals = np.where(np.isfinite(vals), vals, np.inf)
        i = int(np.argmin(vals))
        res = optimize.minimize_scalar(f, bounds=(grid[max(i - 1, 0)], grid[min(i + 1, n - 1)]), method="bounded",
                                       options={"xatol": 1e-6})
        return float(res.x), i in (0, n - 1)
    if not separate:
        x, edge = one_d(fun, lo, hi, n_grid) if start is None else one_d(fun, start[0] - 0.3, start[0] + 0.3, 7)
        return np.array([x]), edge
    x = np.array([0.5 * (lo + hi)] * 2) if start is None else np.array(start, float)
    edge = False
    for it in range(4):
        for j in range(2):
            def fj(v, j=j):
                y = x.copy(); y[j] = v
                return fun(y)
            if start is None and it == 0:
                x[j], e = one_d(fj, lo, hi, n_grid)
            else:
                x[j], e = one_d(fj, x[j] - 0.3, x[j] + 0.3, 7)
            edge |= e
    return x, edge


def refine_log_kappa(fun, start: float, lo: float, hi: float, *, step: float = 0.02, xatol: float = 1e-4,
                     max_evals: int = 20) -> float | None:
    """Minimum of a smooth one-dimensional criterion near ``start`` by successive parabolic interpolation.

    For the replicas of step 2, whose optimum lies near the recording's: a handful of evaluations
    instead of the grid and Brent search of :func:`minimize_log_kappa`. Three points ``start`` and
    ``start +- step``, then the vertex of the parabola through the best three points so far, until a
    vertex lies within ``xatol`` of the best point evaluated; that point is returned (the caller has
    its Gram sums cached). With ``xatol`` = 1e-4 in log kappa the replicas' Pi and D move by under a
    hundredth of their standard errors (measured on 1e4-frame records), for about two evaluations fewer
    per replica than Brent's 1e-6 and a last one at the vertex.

    Returns
    -------
    float or None
        The best point evaluated, within ``xatol`` of the minimum; None when a parabola is not convex,
        a vertex leaves ``[lo, hi]`` or moves more than 0.5 from ``start``, or ``max_evals`` is reached
        (the caller then searches the whole range).

    Examples
    --------
    >>> round(refine_log_kappa(lambda x: (x - 0.3) ** 2 + (x - 0.3) ** 4, 0.2, -5.0, 5.0), 4)
    0.3
    """
    xs = [float(start) - step, float(start), float(start) + step]
    fs = [fun(x) for x in xs]
    for _ in range(max_evals - 3):
        best = np.argsort(fs)[:3]
        (a, b, c) = sorted(xs[i] for i in best)
        fa, fb, fc = (fs[xs.index(x)] for x in (a, b, c))
        if not (a < b < c):
            return None
        curvature = ((fc - fb) / (c - b) - (fb - fa) / (b - a)) / (c - a)
        if not (np.isfinite(curvature) and curvature > 0):
            return None
        v = b - 0.5 * (((b - a) ** 2 * (fb - fc) - (b - c) ** 2 * (fb - fa))
                       / ((b - a) * (fb - fc) - (b - c) * (fb - fa)))
        if not (lo < v < hi) or abs(v - start) > 0.5:
            return None
        if abs(v - xs[best[0]]) < xatol:
            return xs[best[0]]  # already evaluated (its Grams are cached), within xatol of the vertex
        xs.append(v)
        fs.append(fun(v))
    return None


# ----------------------------------------------------------------------------------------------
# angle equation
# ----------------------------------------------------------------------------------------------

def _drift_terms(q, p, phi, a, lam, v0, c):
    """The matrix products of the angle regression (numpy/BLAS, shared by both engines).

    Returns the displacement increment each node's state at t predicts over one frame ``du``
    (T-1, N, 2), the elastic force ``kappa M u`` at t ``kmu`` (T-1, N, 2), and the diagonal 2x2 blocks
    ``(mxx, myy, mxy)`` (N,) of ``Phi diag(m(lam)) Phi^T`` (see :func:`angle_regressor`).
    """
    t_len = q.shape[0]
    n = phi.shape[0] // 2
    one_a = 1.0 - a
    # du = [-(1 - a) q + c + v0 (1 - a) / lam p] Phi^T and kmu = [(q - r) lam] Phi^T, r = c / (1 - a),
    # as products with column-scaled Phi (no (T, K) temporaries)
    r = c / np.where(one_a > 0, one_a, 1.0)
    du = (q[:-1] @ (phi * -one_a).T + p[:-1] @ (phi * (v0 * one_a / lam)).T + c @ phi.T).reshape(t_len - 1, n, 2)
    kmu = (q[:-1] @ (phi * lam).T - (r * lam) @ phi.T).reshape(t_len - 1, n, 2)
    dt = -np.log(a[0]) / lam[0]
    h = lam * dt
    m = np.where(h < 1e-4, dt * dt / 2 * (1 - h / 3), dt / lam - one_a / lam ** 2)
    bm = (phi * m) @ phi.T
    diag = np.diag(bm)
    return du, kmu, (diag[0::2].copy(), diag[1::2].copy(), bm[2 * np.arange(n), 2 * np.arange(n) + 1])


def angle_regressor(q, p, theta, complete, phi, a, lam, v0, c):
    """Predicted drift regressor of the angular increments, from the state at t only (numpy reference).

    ``x_t,i = n_perp(theta_t,i) . [u_pred(t+1) - u(t)]_i``: the displacement increment the position
    equation predicts over one frame from the state at ``t`` with the polarities held (exact in each
    mode), so ``dtheta ~ x / l_a``. Only time-``t`` quantities enter, so the regressor does not
    respond to the angular noise of the interval (the observed increment would: fast modes follow
    the polarities within the frame). Returns x (T-1, N), the increments y (T-1, N), the validity
    mask and the two terms of the sampling-interval correction (T-1, N): ``n . (kappa M u)`` and
    ``n_perp . [Phi diag(m(lam)) Phi^T]_ii n_perp``, ``m(lam) = dt/lam - (1 - exp(-lam dt))/lam^2``
    (the sampling-interval correction of the noise in :func:`modelfit.fit.direct.estimate_direct`).
    """
    du, kmu, (mxx, myy, mxy) = _drift_terms(q, p, phi, a, lam, v0, c)
    th = theta[:-1]                                                 # the state at t, t < T - 1
    sn, cs = np.sin(th), np.cos(th)
    x = cs * du[..., 1] - sn * du[..., 0]
    d = theta[1:] - th
    y = d - (2 * np.pi) * np.round(d / (2 * np.pi))                # wrapped to [-pi, pi]
    ok = complete[:-1, None] & np.isfinite(y)
    nmu = cs * kmu[..., 0] + sn * kmu[..., 1]
    mm = sn * sn * mxx + cs * cs * myy - 2 * sn * cs * mxy
    z = lambda arr: np.where(ok, arr, 0.0)
    return z(x), z(y), ok, z(nmu), z(mm)


def turn_prediction(q, theta, phi, lam, v0, beta, dt, substeps):
    """The turn of every polarity over one frame that the deterministic model predicts from the state
    at t, integrated in ``substeps`` steps, and its derivative in ``beta`` (numpy).

    Within each step the modes relax exactly towards the polarities held (as in
    :func:`angle_regressor`) and the polarities turn by ``beta n_perp . du`` (exponential midpoint:
    the polarities of the half step drive the whole step; second order, 8 steps miss a 41-degree turn
    by 0.4 %, one step by 20 %). Far above threshold the polarities turn a good part of a turn
    between frames and the held-polarity prediction misses much of it: on bench_fit_video's
    rotation (36 degrees per frame) the direct D was 3x the truth with D = 1e-2 and 180x with 1e-4
    (the miss, not the noise); with the integrated turn it is 0.6-0.8 D for both (what is left: the
    noise of an interval partly turned back within it, which step 2 removes).

    Parameters
    ----------
    q : (T - 1, K) float array
        Mode displacements at the start of each frame interval.
    theta : (T - 1, N) float array
        Polarities at the start (radians; finite).
    phi : (2N, K) float array
        Mode vectors.
    lam : (K,) float array
        Mode rates ``kappa omega_k^2``.
    v0, beta, dt : float
        Speed, inverse self-alignment length (the units of ``q``), frame interval.
    substeps : int

    Returns
    -------
    turn, dturn_dbeta : (T - 1, N) float arrays
    spread : (T - 1, N) float array
        How much the polarity's own angular noise of the frame has spread by its end, in units of
        its variance without propagation (``2 D_r dt``): ``(1/dt) int_0^dt exp(2 int_s^dt lambda) ds``,
        with ``lambda = beta (n_perp . d(du)/d theta - n . du/dt)`` the rate at which a perturbation
        of the node's own polarity grows (> 0: a polarity pushing against the spring force turns
        away from it) or decays along the predicted path, constant within each substep. It leaves
        out the displacement's feedback over the following substeps (a perturbed polarity moves its
        node, whose spring then turns it back): a weight, not a variance. On bench_fit_video's
        rotation it ranges over a factor 15 between nodes and frames and follows the simulated
        variance within a factor ~1.5 (about twice it); weighting the residuals by ``1 / spread``
        cuts the scatter of the direct D over exact records of that rotation from 2.3 % to 0.7 %
        (both in ``tests/test_fit_camera.py``).

    Examples
    --------
    One node (its modes are x and y, rates 1), displaced by 1 along y with its polarity along x: it
    moves along (1, -1) (1 - exp(-t)) and turns towards that velocity, clockwise; over so short a
    frame its noise hardly spreads:

    >>> q, theta = np.array([[0.0, 1.0]]), np.zeros((1, 1))
    >>> turn, slope, spread = turn_prediction(q, theta, np.eye(2), np.ones(2), 1.0, 1.0, 0.1, 8)
    >>> round(float(turn[0, 0]), 4), round(float(slope[0, 0]), 4), round(float(spread[0, 0]), 4)
    (-0.0952, -0.095, 0.9998)
    """
    h = dt / substeps
    a, a_half = np.exp(-lam * h), np.exp(-lam * h / 2)
    gain, gain_half = (1.0 - a) * v0 / lam, (1.0 - a_half) * v0 / lam
    t_len, n = theta.shape
    # each node's own displacement response to its polarity over a step: sum_k gain_k phi_k(i) phi_k(i)^T
    own = np.einsum("k,iak,ibk->iab", gain, phi.reshape(n, 2, -1), phi.reshape(n, 2, -1))

    def turn(th, dth, qq, dq, gain_, one_a):
        """The held-polarity displacement and turn from (qq, th), their beta-derivatives and the turn's
        derivative in the node's own polarity over beta (``lambda h / beta`` of a full step)."""
        cs, sn = np.cos(th), np.sin(th)
        p = np.stack([cs, sn], axis=-1).reshape(t_len, 2 * n) @ phi
        dp = np.stack([-sn * dth, cs * dth], axis=-1).reshape(t_len, 2 * n) @ phi
        step, dstep = gain_ * p - one_a * qq, gain_ * dp - one_a * dq
        du = (step @ phi.T).reshape(t_len, n, 2)
        ddu = (dstep @ phi.T).reshape(t_len, n, 2)
        x = cs * du[..., 1] - sn * du[..., 0]
        dx = cs * ddu[..., 1] - sn * ddu[..., 0] - dth * (sn * du[..., 1] + cs * du[..., 0])
        response = own[:, 0, 0] * sn * sn - 2 * own[:, 0, 1] * sn * cs + own[:, 1, 1] * cs * cs
        return step, dstep, x, dx, response - (cs * du[..., 0] + sn * du[..., 1])

    th, dth = theta.copy(), np.zeros_like(theta)
    qq, dq = q.copy(), np.zeros_like(q)
    variance = np.zeros_like(theta)
    for _ in range(substeps):
        # exponential midpoint: the polarities of the half step drive the whole step
        _, _, x, dx, _ = turn(th, dth, qq, dq, gain_half, 1.0 - a_half)
        th_mid, dth_mid = th + beta * x, dth + x + beta * dx
        step, dstep, x, dx, own_slope = turn(th_mid, dth_mid, qq, dq, gain, 1.0 - a)
        growth = 2 * beta * own_slope                          # 2 lambda h
        small = np.abs(growth) < 1e-6
        kept = np.where(small, 1.0 + growth / 2, np.expm1(growth) / np.where(small, 1.0, growth))
        variance = variance * np.exp(growth) + h * kept
        th, dth = th + beta * x, dth + x + beta * dx
        qq, dq = qq + step, dq + dstep
    return th - theta, dth, variance / dt


def frame_blocks(starts, t_len: int) -> np.ndarray:
    """The time block of each of ``t_len`` frames, blocks beginning at the frames ``starts``.

    Examples
    --------
    >>> frame_blocks(np.array([0, 3]), 5).tolist()
    [0, 0, 0, 1, 1]
    """
    return np.searchsorted(starts, np.arange(t_len), side="right") - 1


def angle_block_stats(x, y, ok, blocks, n_blocks, nmu, mm, n_lags=None):
    """Block sums for the angular regression dtheta = beta x + noise (x from :func:`angle_regressor`),
    residual products up to lag ``n_lags`` (default :data:`ANGLE_LAGS`)."""
    n_lags = ANGLE_LAGS if n_lags is None else n_lags
    ok1 = ok[:-1] & ok[1:]
    b = blocks[:-1]
    out = {}
    for name, val in (("n", ok.astype(float)), ("xx", x * x), ("xy", x * y), ("yy", y * y),
                      ("nmu", nmu), ("mm", mm)):
        out[name] = np.bincount(b, weights=val.sum(axis=1), minlength=n_blocks)
    # instrument: the regressor of the previous frame (its angle noise is independent of this increment's)
    out["zy"] = np.bincount(blocks[1:-1], weights=(x[:-1] * y[1:] * ok1).sum(axis=1), minlength=n_blocks)
    out["zx"] = np.bincount(blocks[1:-1], weights=(x[:-1] * x[1:] * ok1).sum(axis=1), minlength=n_blocks)
    for k in range(1, n_lags + 1):  # lag-k pairs (t, t + k), at the block of t
        okk = ok[:-k] & ok[k:]
        bk = blocks[:-(k + 1)]
        for name, val in ((f"n{k}", okk.astype(float)), (f"xx{k}", x[:-k] * x[k:] * okk),
                          (f"xy{k}", (x[:-k] * y[k:] + y[:-k] * x[k:]) * okk), (f"yy{k}", y[:-k] * y[k:] * okk)):
            out[name] = np.bincount(bk, weights=val.sum(axis=1), minlength=n_blocks)
    return out


#: Lags of the residual autocovariances the angular noise is estimated from: with the variance, their
#: sum (the long-run variance) is 2 D_r dt whatever the stationary tracking error correlated up to this
#: lag (H.264's inter-frame prediction makes tracked angles lag the truth: modelfit.fit.noise).
ANGLE_LAGS = 4


def angle_sum_names(n_lags: int = ANGLE_LAGS) -> tuple:
    """The block sums of the angle regression, in the row order of :func:`angle_sums_numba`."""
    return ("n", "xx", "xy", "yy", "nmu", "mm", "zy", "zx") + tuple(
        f"{name}{k}" for k in range(1, n_lags + 1) for name in ("n", "xx", "xy", "yy"))


@numba.njit(cache=True, error_model="numpy")
def angle_sums_numba(du, kmu, theta, theta_ok, mxx, myy, mxy, starts, n_lags):
    """Compiled :func:`angle_regressor` + :func:`angle_block_stats` for complete states: the same sums
    (rows :func:`angle_sum_names`, (8 + 4 n_lags, n_blocks)) in one pass over (t, node), no (T, N) temporaries.

    ``theta`` (T, N) with 0 where not seen, ``theta_ok`` (T, N) whether seen; an increment counts when
    both of its ends are seen. Block ``b`` holds the increments ``t`` from ``starts[b]`` to the next
    start (the last block ends at T - 1); the instrument pairs ``(t - 1, t)`` go to the block of ``t``,
    the lag-k pairs ``(t - k, t)`` to the block of ``t - k`` (as ``angle_block_stats``).
    """
    t_len, n = theta.shape
    n_blocks = starts.size
    out = np.zeros((8 + 4 * n_lags, n_blocks))
    two_pi = 2.0 * np.pi
    ring = n_lags + 1                           # the last n_lags increments of each node, and their blocks
    x_past = np.zeros((n, ring))
    y_past = np.zeros((n, ring))
    ok_past = np.zeros((n, ring), dtype=np.bool_)
    block_of = np.zeros(ring, dtype=np.int64)
    past_slot = np.zeros(ring, dtype=np.int64)
    lag = np.zeros(4 * n_lags)                  # lag sums of pairs whose first increment is in this block
    for b in range(n_blocks):
        t_end = starts[b + 1] if b + 1 < n_blocks else t_len - 1
        s_n = s_xx = s_xy = s_yy = s_nmu = s_mm = s_zy = s_zx = 0.0
        lag[:] = 0.0
        for t in range(starts[b], min(t_end, t_len - 1)):
            slot = t % ring
            block_of[slot] = b
            n_back = min(n_lags, t)
            for k in range(1, n_back + 1):
                past_slot[k] = (t - k) % ring
            for i in range(n):
                ok = theta_ok[t, i] and theta_ok[t + 1, i]
                x = 0.0
                y = 0.0
                if ok:
                    th = theta[t, i]
                    sn, cs = sin_cos_scalar(th)
                    x = cs * du[t, i, 1] - sn * du[t, i, 0]
                    d = theta[t + 1, i] - th
                    y = d - two_pi * np.rint(d / two_pi)
                    s_n += 1.0
                    s_xx += x * x
                    s_xy += x * y
                    s_yy += y * y
                    s_nmu += cs * kmu[t, i, 0] + sn * kmu[t, i, 1]
                    s_mm += sn * sn * mxx[i] + cs * cs * myy[i] - 2.0 * sn * cs * mxy[i]
                    for k in range(1, n_back + 1):           # the pairs (t - k, t)
                        past = past_slot[k]
                        if not ok_past[i, past]:
                            continue
                        xp = x_past[i, past]
                        yp = y_past[i, past]
                        if k == 1:
                            s_zy += xp * y                   # instrument pairs at the block of t
                            s_zx += xp * x
                        r = 8 + 4 * (k - 1)
                        bk = block_of[past]
                        if bk == b:
                            lag[r - 8] += 1.0
                            lag[r - 7] += xp * x
                            lag[r - 6] += xp * y + yp * x
                            lag[r - 5] += yp * y
                        else:                                # t - k lies in an earlier block
                            out[r, bk] += 1.0
                            out[r + 1, bk] += xp * x
                            out[r + 2, bk] += xp * y + yp * x
                            out[r + 3, bk] += yp * y
                x_past[i, slot] = x
                y_past[i, slot] = y
                ok_past[i, slot] = ok
        out[0, b] += s_n
        out[1, b] += s_xx
        out[2, b] += s_xy
        out[3, b] += s_yy
        out[4, b] += s_nmu
        out[5, b] += s_mm
        out[6, b] += s_zy
        out[7, b] += s_zx
        for r in range(4 * n_lags):
            out[8 + r, b] += lag[r]
    return out


def angle_sums(q, p, theta, theta_ok, phi, a, lam, v0, starts, engine: str = "numba", n_lags: int = ANGLE_LAGS):
    """Block sums of the angle regression (dict of (n_blocks,) arrays, keys :func:`angle_sum_names`) for
    complete model states ``q``, ``p`` (T, K), time blocks beginning at the frames ``starts``, residual
    products up to lag ``n_lags``: the numba kernel, or the numpy reference (:func:`angle_regressor`
    and :func:`angle_block_stats`)."""
    th0 = np.where(theta_ok, theta, 0.0)
    c = np.zeros_like(lam)
    starts = np.asarray(starts, np.int64)
    if engine == "numba":
        du, kmu, (mxx, myy, mxy) = _drift_terms(q, p, phi, a, lam, v0, c)
        return dict(zip(angle_sum_names(n_lags), angle_sums_numba(du, kmu, th0, theta_ok, mxx, myy, mxy, starts,
                                                                  n_lags)))
    x, y, ok, nmu, mm = angle_regressor(q, p, th0, np.ones(len(q), bool), phi, a, lam, v0, c)
    ok &= theta_ok[:-1] & theta_ok[1:]
    for arr in (x, y, nmu, mm):  # fresh arrays: zeroed in place where an increment is missing
        arr[~ok] = 0.0
    blocks = frame_blocks(starts, len(q))
    return angle_block_stats(x, y, ok, blocks, len(starts), nmu, mm, n_lags)


def angle_solve(s, noise_on, beta=None):
    """beta, the residual variance g0, lag-1 autocovariance g1 and the sum of the autocovariances of the
    lags the block sums hold (1 to :data:`ANGLE_LAGS`) of the angular regression (the residuals of
    ``beta`` when it is given)."""
    n = s["n"]
    if beta is None and noise_on and s["zx"] > 0:
        # noisy angles: the regressor depends on theta(t), whose noise is also in the increment;
        # instrumental variable = the previous frame's regressor
        beta = s["zy"] / s["zx"]
    elif beta is None:
        beta = s["xy"] / s["xx"] if s["xx"] > 0 else 0.0
    g0 = (s["yy"] - 2 * beta * s["xy"] + beta ** 2 * s["xx"]) / max(n, 1.0)
    lags = [(s[f"yy{k}"] - beta * s[f"xy{k}"] + beta ** 2 * s[f"xx{k}"]) / max(s[f"n{k}"], 1.0)
            for k in range(1, ANGLE_LAGS + 1) if f"n{k}" in s]
    return beta, g0, lags[0], float(sum(lags))
