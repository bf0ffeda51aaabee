"""Analytic predictions of the paper, as functions.

Two reduced models of the active ladder are covered (equation labels of
``paper/noise_induced_collective_actuation.tex``):

* the **coarse-grained lowest mode** ``eq:toy_model_1mode``::

      du/dt = Pi m - w u,       dm/dt = (1 - m^2)/2 (Pi m - w u) - D m,     w = omega_1^2

  with its Hopf threshold ``Pi_c = 2 (w + D)``, the eigenvalues of ``eq:eigenvalue_problem``,
  the onset angular frequency ``Omega = omega_1 sqrt(D)`` and the normal form of the
  bifurcation. :func:`normal_form` is the corrected normal form derived in ``docs/normal_form.md``
  (checked against direct integration for D from 1e-3 to 0.3); :func:`paper_normal_form` keeps
  the paper's ``eq:AmplitudeEquationR_cg1mode_main`` (main text) and its appendix version for
  comparison -- both disagree with the integration except by coincidence near ``D = 0.1``.

* the **particle on a rail** ``eq:SP_rail_noise`` / ``eq:dotvth`` in the weak-noise limit:
  ``theta_0 = arcsin(omega_1 / sqrt(Pi))``, the landing angle ``theta_1`` of the deterministic
  orbit, the density ``p*(theta)`` below threshold (``eq:pred_density_theta``), the density and
  current above threshold (``eq:pred_1``, ``eq:pred_2``, ``eq:pred_current``) and ``<m^2>``.

Units are the model units (time ``gamma/k``). The weak-noise rail results depend on ``Pi`` and
``omega_1^2`` only through ``Pi / omega_1^2``; the paper writes them with ``omega_1^2 = 1``. Here
the current is returned per unit of (unrescaled) model time: the probability flux through
``theta in (theta_1, theta_0)`` is ``j = D J`` with ``J`` from ``eq:pred_current`` evaluated at
``Pi / omega_1^2`` (for ``omega_1^2 = 1`` this is the paper's ``j = D J``).

All densities are evaluated without dividing by ``omega_1^2 - Pi sin^2 theta`` (they are built
as ``p*(theta) psi(theta)``, never as a ratio), so they stay finite at ``theta -> theta_0``; the
exponentials are bounded by ``e^{1/2}`` on the support, so huge ``Pi`` cannot overflow.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from hexbug_tracking.errors import ParameterError

__all__ = [
    "check_parameters",
    "critical_activity",
    "eigenvalues",
    "onset_frequency",
    "NormalForm",
    "normal_form",
    "paper_normal_form",
    "rail_theta0",
    "rail_theta1",
    "rail_density_below",
    "rail_current",
    "rail_density_above",
    "rail_density",
    "rail_mean_m2",
]

#: Gauss-Legendre order used for the (smooth) quadratures of the rail densities.
_GL_ORDER = 64
_GL_X, _GL_W = np.polynomial.legendre.leggauss(_GL_ORDER)


# ----------------------------------------------------------------------------- validation
def check_parameters(pi=None, noise=None, omega1_sq=1.0, *, noise_positive=False):
    """The one validator of the model's physical parameters (those not None); returns them as floats.

    Raises
    ------
    ParameterError
        ``omega1_sq <= 0``, ``Pi < 0``, ``D < 0`` (or ``D == 0`` with ``noise_positive``), or a
        non-finite value.

    Examples
    --------
    >>> check_parameters(0.05, 1e-3, 0.0127)
    [0.0127, 0.05, 0.001]
    """
    out = []
    if omega1_sq is not None:
        w = float(omega1_sq)
        if not np.isfinite(w) or w <= 0.0:
            raise ParameterError(f"omega1_sq must be a finite number > 0 (got {omega1_sq!r}); "
                                 "pass the lowest eigenvalue of the dynamical matrix")
        out.append(w)
    if pi is not None:
        p = float(pi)
        if not np.isfinite(p) or p < 0.0:
            raise ParameterError(f"Pi must be a finite number >= 0 (got {pi!r}); "
                                 "the elasto-active coupling l_e/l_a cannot be negative")
        out.append(p)
    if noise is not None:
        d = float(noise)
        if not np.isfinite(d) or d < 0.0 or (noise_positive and d == 0.0):
            need = "> 0" if noise_positive else ">= 0"
            raise ParameterError(f"noise D must be a finite number {need} (got {noise!r})"
                                 + ("; the Hopf normal form needs D > 0" if noise_positive else ""))
        out.append(d)
    return out


# ----------------------------------------------------------------------------- coarse mode
def critical_activity(noise, *, omega1_sq=1.0):
    """Hopf threshold of the coarse-grained mode, ``Pi_c = 2 (omega_1^2 + D)``.

    Parameters
    ----------
    noise : float
        Angular noise ``D`` (1 / model time), ``>= 0``.
    omega1_sq : float, optional
        Lowest eigenvalue ``omega_1^2`` of the dynamical matrix (1 / model time), ``> 0``.

    Returns
    -------
    float
        ``Pi_c`` (dimensionless coupling ``l_e / l_a``).

    Examples
    --------
    >>> critical_activity(1e-3, omega1_sq=0.0127)
    0.0274
    """
    w, d = check_parameters(None, noise, omega1_sq)
    return 2.0 * (w + d)


def eigenvalues(pi, noise, *, omega1_sq=1.0):
    """Both roots of ``eq:eigenvalue_problem``: ``lambda^2 - lambda (Pi/2 - w - D) + D w = 0``.

    These are the eigenvalues of the coarse-grained mode linearized about ``u = m = 0``.

    Parameters
    ----------
    pi, noise, omega1_sq : float
        ``Pi``, ``D`` and ``omega_1^2`` (see :func:`critical_activity`).

    Returns
    -------
    (2,) complex array, 1 / model time
        The two roots, ordered by increasing imaginary part then real part (complex conjugate
        pair ``(a - i b, a + i b)`` when the discriminant is negative).

    Examples
    --------
    >>> lam = eigenvalues(0.053, 1e-2, omega1_sq=0.0127)  # above Pi_c: a growing oscillation
    >>> bool(lam.real.max() > 0), round(float(abs(lam.imag).max()), 4)
    (True, 0.0111)
    """
    w, p, d = check_parameters(pi, noise, omega1_sq)
    tr = 0.5 * p - w - d
    disc = complex(tr * tr - 4.0 * d * w)
    sq = np.sqrt(disc)
    # stable quadratic formula: no cancellation when one root is tiny (D -> 0)
    if tr.real >= 0:
        q = 0.5 * (tr + sq)
    else:
        q = 0.5 * (tr - sq)
    if q == 0:
        roots = np.array([0.0, 0.0], dtype=complex)
    else:
        roots = np.array([q, d * w / q], dtype=complex)
    order = np.lexsort((roots.real, roots.imag))
    return roots[order]


def onset_frequency(noise, *, omega1_sq=1.0):
    """Angular frequency at the Hopf onset, ``Omega = omega_1 sqrt(D)``.

    Parameters
    ----------
    noise, omega1_sq : float
        ``D`` and ``omega_1^2`` (1 / model time).

    Returns
    -------
    float
        ``Omega`` in rad / model time (the imaginary part of :func:`eigenvalues` at ``Pi_c``).

    Examples
    --------
    >>> round(onset_frequency(1e-2, omega1_sq=0.0127), 5)  # omega_1 sqrt(D)
    0.01127
    """
    w, d = check_parameters(None, noise, omega1_sq)
    return float(np.sqrt(w * d))


@dataclass(frozen=True)
class NormalForm:
    """Hopf normal form ``dz/dt = (sigma + i omega) z + (c_r + i c_i) |z|^2 z``.

    The state is ``(u, m) ~ z q + conj(z q)`` with ``q = (2 (1 - i sqrt(mu)), 1)`` (the paper's
    ``(a, 1)``), so ``m = 2 Re z`` and the amplitude of ``m`` is ``2 |z|``.

    Attributes
    ----------
    linear : complex
        ``sigma + i omega`` (1 / model time): growth rate and angular frequency of small
        oscillations.
    cubic : complex
        ``c_r + i c_i`` (1 / model time); ``c_r < 0`` means a supercritical bifurcation.
    amplitude : float
        Predicted stationary amplitude of ``m`` (half peak-to-peak), ``2 sqrt(-sigma / c_r)``
        above threshold, 0 at or below it.
    frequency : float
        Predicted angular frequency of the limit cycle, ``omega + c_i |z|^2`` (rad / model
        time); ``omega`` below threshold.
    """

    linear: complex
    cubic: complex
    amplitude: float
    frequency: float


def normal_form(pi, noise, *, omega1_sq=1.0):
    """Corrected normal form of the coarse-grained Hopf bifurcation (``docs/normal_form.md``).

    Center-manifold (first Lyapunov coefficient) reduction of ``eq:toy_model_1mode`` at
    ``Pi_c = 2 (w + D)``, with ``mu = D / w``::

        sigma = (Pi - Pi_c) / 4,          c = w (-(1 + 3 mu) + 2 i sqrt(mu)) / 2,
        |m|   = 2 |z| = sqrt(2 (Pi - Pi_c) / (w (1 + 3 mu))),
        freq  = Omega + (Pi - Pi_c) sqrt(mu) / (2 (1 + 3 mu)).

    ``sigma`` is the exact real part of :func:`eigenvalues` while they are complex. Valid for
    ``0 < Pi - Pi_c << Omega = omega_1 sqrt(D)`` (the relative error of the amplitude grows
    like ``(Pi - Pi_c) / Omega``, see the comparison table).

    Parameters
    ----------
    pi : float
        Coupling ``Pi >= 0``.
    noise : float
        ``D > 0`` (at ``D = 0`` there is no Hopf bifurcation: ``Omega = 0``, the two eigenvalues
        become real (``0`` and ``Pi/2 - w``) and ``Pi - Pi_c << Omega`` cannot hold; this raises
        :class:`ParameterError`).
    omega1_sq : float, optional
        ``omega_1^2 > 0``.

    Returns
    -------
    NormalForm

    Examples
    --------
    >>> nf = normal_form(0.06, 1e-2, omega1_sq=0.0127)
    >>> round(nf.linear.real, 5), round(nf.amplitude, 3)  # growth rate (Pi - Pi_c) / 4
    (0.00365, 0.827)
    """
    w, p, d = check_parameters(pi, noise, omega1_sq, noise_positive=True)
    mu = d / w
    delta = p - 2.0 * (w + d)
    sigma = 0.25 * delta
    omega = np.sqrt(w * d)
    cr = -0.5 * w * (1.0 + 3.0 * mu)
    ci = w * np.sqrt(mu)
    if delta > 0:
        z2 = -sigma / cr
        amp = 2.0 * np.sqrt(z2)
        freq = omega + ci * z2
    else:
        amp, freq = 0.0, omega
    return NormalForm(complex(sigma, omega), complex(cr, ci), float(amp), float(freq))


def paper_normal_form(pi, noise, *, omega1_sq=1.0, version="main"):
    """The paper's amplitude equation, kept for comparison (it disagrees with integration).

    ``version="main"``: ``eq:AmplitudeEquationR_cg1mode_main``,
    ``dR/dT = eps (2 + mu)/4 R - 3 D (1 + mu)/2 R^3`` with ``eps = (Pi - Pi_c)/Pi_c`` and the
    slow time ``T = eps t`` read as ``dR/dt`` after undoing the scaling (``R -> R sqrt(eps)``),
    i.e. ``sigma = eps (2 + mu)/4``.
    ``version="appendix"``: ``eq:AmplEq_cg1mode``, ``dA/dt = Delta (2 + mu + i sqrt(mu))/4 A
    - w (1 + mu)(3 mu + i sqrt(mu))/2 |A|^2 A`` with ``Delta = Pi - Pi_c``.

    In both, ``m_0 = A e^{i Omega t} + c.c.``, so the amplitude of ``m`` is ``2 R``; the
    returned ``amplitude`` is ``2 R`` (note that ``R`` alone, which the paper's Fig. 6d may
    plot, happens to be close to the true amplitude near ``D = 0.1, omega_1^2 = 1`` only).

    Parameters
    ----------
    pi, noise, omega1_sq : float
        As in :func:`normal_form` (``D > 0``).
    version : {"main", "appendix"}

    Returns
    -------
    NormalForm
    """
    w, p, d = check_parameters(pi, noise, omega1_sq, noise_positive=True)
    mu = d / w
    pic = 2.0 * (w + d)
    delta = p - pic
    omega = np.sqrt(w * d)
    if version == "main":
        sigma = delta / pic * (2.0 + mu) / 4.0
        lin = complex(sigma, omega)
        cub = complex(-1.5 * d * (1.0 + mu), 0.0)
    elif version == "appendix":
        lin = complex(delta * (2.0 + mu) / 4.0, omega + delta * np.sqrt(mu) / 4.0)
        cub = -0.5 * w * (1.0 + mu) * complex(3.0 * mu, np.sqrt(mu))
    else:
        raise ParameterError(f"version must be 'main' or 'appendix' (got {version!r})")
    if lin.real > 0:
        r2 = -lin.real / cub.real
        amp, freq = 2.0 * np.sqrt(r2), lin.imag + cub.imag * r2
    else:
        amp, freq = 0.0, lin.imag
    return NormalForm(lin, cub, float(amp), float(freq))


# ----------------------------------------------------------------------------- rail model
def rail_theta0(pi, *, omega1_sq=1.0):
    """Edge of the set of marginally stable fixed points, ``theta_0 = arcsin(omega_1/sqrt(Pi))``.

    Parameters
    ----------
    pi : float
        Coupling, ``Pi >= omega_1^2`` (below, every fixed point is stable and there is no edge).
    omega1_sq : float, optional
        Rail stiffness ``omega_1^2 > 0``.

    Returns
    -------
    float
        ``theta_0`` in radians, in ``(0, pi/2]``.

    Examples
    --------
    >>> round(rail_theta0(2.0), 6)
    0.785398
    """
    w, p = check_parameters(pi, None, omega1_sq)
    if p < w:
        raise ParameterError(f"theta_0 exists only for Pi >= omega1_sq (got Pi={p:g} < {w:g}); "
                             "below threshold all fixed points are stable")
    return float(np.arcsin(min(1.0, np.sqrt(w / p))))


def rail_theta1(pi, *, omega1_sq=1.0, kick=1e-7, rtol=1e-12):
    """Landing angle ``theta_1`` of the deterministic orbit leaving ``theta_0`` (``eq:dotvth``).

    The noise-free rescaled dynamics ``dv/dt = cos(theta) - v``,
    ``dtheta/dt = -(Pi/w) sin(theta) (cos(theta) - v)`` is integrated (DOP853) from
    ``(v, theta) = (cos theta_0, theta_0 + k)`` until it settles on the other set of fixed points
    at ``pi - theta_1``. The edge is degenerate (the unstable direction is tangent to the line of
    fixed points), so the result depends linearly on the offset ``k``; it is extrapolated to
    ``k -> 0`` from ``k`` and ``2 k`` (Richardson), with ``k = kick * min(1, (pi/2 - theta_0)^2)``.

    Parameters
    ----------
    pi : float
        ``Pi >= omega_1^2``.
    omega1_sq : float, optional
    kick : float, optional
        Offset from the edge (rad) before the near-threshold scaling.
    rtol : float, optional
        Relative tolerance of the integrator.

    Returns
    -------
    float
        ``theta_1`` in radians, ``0 <= theta_1 <= theta_0`` (``theta_1 = theta_0 = pi/2`` at
        ``Pi = omega_1^2``). Accurate to ~1e-9 rad for ``Pi / omega_1^2 >= 1.01``; for
        ``Pi / omega_1^2 - 1 < 1e-3`` a near-threshold expansion is used
        (``pi/2 - theta_1 = (2 - 0.2 (Pi/w - 1)) (pi/2 - theta_0)``, fitted to the integration).

    Examples
    --------
    >>> round(rail_theta1(2.0), 4)
    0.1628
    """
    th0 = rail_theta0(pi, omega1_sq=omega1_sq)
    return _theta1_rescaled(float(pi) / float(omega1_sq), float(th0), float(kick), float(rtol))


#: Below ``Pi/w - 1 < _NEAR``, theta_1 uses the near-threshold expansion (see _theta1_rescaled).
_NEAR = 1e-3


@functools.lru_cache(maxsize=256)
def _theta1_rescaled(pt, th0, kick, rtol):
    """theta_1 at ``pt = Pi/w`` (cached: the densities call it repeatedly)."""
    from scipy.integrate import solve_ivp

    gap = np.pi / 2 - th0
    if gap <= 0.0:
        return float(th0)
    if pt - 1.0 < _NEAR:
        # near threshold the orbit is a short hop symmetric about pi/2: measured
        # (pi/2 - theta_1)/(pi/2 - theta_0) = 2 - 0.2 (pt - 1) + O((pt - 1)^2) for pt - 1 in
        # [1e-3, 1e-2] (integration); the integration itself becomes too stiff below 1e-3.
        return float(np.pi / 2 - gap * (2.0 - 0.2 * (pt - 1.0)))

    def rhs(_t, y):
        f = np.cos(y[1]) - y[0]
        return [f, -pt * np.sin(y[1]) * f]

    def settled(_t, y):  # distance to the line of fixed points, once past pi/2
        return abs(np.cos(y[1]) - y[0]) - 1e-13 if y[1] > np.pi / 2 else 1.0

    settled.terminal = True

    def land(k):
        sol = solve_ivp(rhs, (0.0, 1e12), [np.cos(th0), th0 + k], method="DOP853", rtol=rtol,
                        atol=1e-15, events=settled)
        return np.pi - sol.y[1, -1]

    k = kick * min(1.0, gap * gap)
    th1 = 2.0 * land(k) - land(2.0 * k)
    # an orbit overshooting pi lands at pi + |theta_1|: by the theta -> -theta symmetry the
    # inflow points are then again pi +- |theta_1|, so only |theta_1| matters
    return float(min(abs(th1), th0))


def rail_density_below(theta, pi, *, omega1_sq=1.0):
    """Weak-noise density of ``theta`` below threshold, ``eq:pred_density_theta``, normalized.

    ``p(theta) = [w - Pi sin^2 theta] exp(Pi sin^2 theta / (2 w)) / Z`` on ``(-pi, pi]``.

    Parameters
    ----------
    theta : array_like, rad
        Angles at which to evaluate (any shape).
    pi : float
        ``0 <= Pi <= omega_1^2``.
    omega1_sq : float, optional

    Returns
    -------
    ndarray, same shape as ``theta``, 1 / rad
        Probability density, integrating to 1 over one turn.
    """
    w, p = check_parameters(pi, None, omega1_sq)
    if p > w:
        raise ParameterError(f"rail_density_below needs Pi <= omega1_sq (got {p:g} > {w:g}); "
                             "use rail_density_above")
    pt = p / w
    th = np.asarray(theta, dtype=float)
    z = 4.0 * _gl(lambda x: _pstar(x, pt), 0.0, np.pi / 2)
    return _pstar(th, pt) / z


def _pstar(theta, pt):
    """Unnormalized ``p*`` in rescaled units: ``(1 - pt s^2) exp(pt s^2 / 2)``."""
    s2 = np.sin(theta) ** 2
    return (1.0 - pt * s2) * np.exp(0.5 * pt * s2)


def _g(theta, pt):
    """``p* exp(-pt s^2) = (1 - pt s^2) exp(-pt s^2 / 2)`` (integrand of ``eq:pred_2``)."""
    s2 = np.sin(theta) ** 2
    return (1.0 - pt * s2) * np.exp(-0.5 * pt * s2)


def _gl(f, a, b):
    """Gauss-Legendre integral of ``f`` on ``[a, b]``; ``a``, ``b`` may be arrays (broadcast)."""
    a = np.asarray(a, dtype=float)[..., None]
    b = np.asarray(b, dtype=float)[..., None]
    half = 0.5 * (b - a)
    x = 0.5 * (a + b) + half * _GL_X
    return np.sum(_GL_W * f(x), axis=-1) * half[..., 0]


def _above(pi, omega1_sq):
    w, p = check_parameters(pi, None, omega1_sq)
    if p <= w:
        raise ParameterError(f"the above-threshold rail prediction needs Pi > omega1_sq "
                             f"(got {p:g} <= {w:g}); use rail_density_below")
    pt = p / w
    th0 = rail_theta0(p, omega1_sq=w)
    th1 = rail_theta1(p, omega1_sq=w)
    big_g = lambda x: _gl(lambda y: _g(y, pt), x, th0)       # noqa: E731  G(x)=int_x^th0 g
    a = _gl(lambda x: _pstar(x, pt), 0.0, th1) * big_g(th1)
    b = _gl(lambda x: _pstar(x, pt) * big_g(x), th1, th0)
    inv4j = a + b
    return pt, th0, th1, 1.0 / (4.0 * inv4j), big_g


def rail_current(pi, noise, *, omega1_sq=1.0):
    """Weak-noise probability current of the rail model above threshold, ``eq:pred_current``.

    Parameters
    ----------
    pi : float
        ``Pi > omega_1^2`` (for ``Pi <= omega_1^2`` the current is 0 and 0 is returned).
    noise : float
        ``D >= 0`` (1 / model time).
    omega1_sq : float, optional

    Returns
    -------
    J : float
        Dimensionless ``J`` of ``eq:pred_current`` (evaluated at ``Pi / omega_1^2``).
    flux : float
        ``D J``: probability per unit model time crossing any ``theta`` in
        ``(theta_1, theta_0)`` (four such exits per turn, so jumps between the two sets of
        fixed points happen at the rate ``4 D J``).

    Examples
    --------
    >>> j, flux = rail_current(2.0, 0.1)
    >>> round(j, 4), round(flux, 4)
    (2.5275, 0.2527)
    """
    w, p, d = check_parameters(pi, noise, omega1_sq)
    if p <= w:
        return 0.0, 0.0
    j = _above(p, w)[3]
    return float(j), float(d * j)


def rail_density_above(theta, pi, *, omega1_sq=1.0):
    """Weak-noise density of ``theta`` above threshold (``eq:pred_1``, ``eq:pred_2``).

    ``p = p* psi`` with ``psi`` constant on ``[0, theta_1]``,
    ``psi(theta) = J int_theta^theta_0 p*(t) exp(-Pi sin^2 t / w) dt`` on ``[theta_1, theta_0]``,
    zero outside the sets of fixed points ``|theta| <= theta_0``, ``|theta - pi| <= theta_0``
    (in the weak-noise limit the orbits between them carry ``O(D)`` weight), symmetric under
    ``theta -> -theta`` and ``theta -> theta + pi``; normalized to 1 over one turn.

    Parameters
    ----------
    theta : array_like, rad
    pi : float
        ``Pi > omega_1^2``.
    omega1_sq : float, optional

    Returns
    -------
    ndarray, same shape as ``theta``, 1 / rad
    """
    pt, th0, th1, j, big_g = _above(pi, omega1_sq)
    th = np.asarray(theta, dtype=float)
    a = np.abs(np.angle(np.exp(1j * th)))          # |theta| wrapped to [0, pi]
    a = np.minimum(a, np.pi - a)                    # fold the set around pi onto the one at 0
    inside = a <= th0
    out = np.zeros_like(a)
    ai = a[inside]
    psi = j * big_g(np.maximum(ai, th1))
    out[inside] = _pstar(ai, pt) * psi
    return out


def rail_density(theta, pi, *, omega1_sq=1.0):
    """Weak-noise density of ``theta`` on either side of the threshold ``Pi = omega_1^2``.

    Dispatches to :func:`rail_density_below` (``Pi <= omega_1^2``) or
    :func:`rail_density_above`. Same parameters and return value.

    Examples
    --------
    >>> import numpy as np
    >>> rail_density(np.array([0.0, 1.0]), 2.0).round(4).tolist()  # no weight beyond theta_0 = pi / 4
    [0.7413, 0.0]
    """
    w, p = check_parameters(pi, None, omega1_sq)
    if p <= w:
        return rail_density_below(theta, p, omega1_sq=w)
    return rail_density_above(theta, p, omega1_sq=w)


def rail_mean_m2(pi, *, omega1_sq=1.0):
    """Weak-noise ``<m^2> = <cos^2 theta>`` of the rail model (Fig. 3f of the paper).

    Parameters
    ----------
    pi : float
        ``Pi >= 0``.
    omega1_sq : float, optional

    Returns
    -------
    float
        ``<cos^2 theta>`` (``1/2`` at ``Pi = 0``, uniform angles; ``-> 1`` as ``Pi -> inf``).
    """
    w, p = check_parameters(pi, None, omega1_sq)
    if p <= w:
        pt = p / w
        num = _gl(lambda x: np.cos(x) ** 2 * _pstar(x, pt), 0.0, np.pi / 2)
        den = _gl(lambda x: _pstar(x, pt), 0.0, np.pi / 2)
        return float(num / den)
    pt, th0, th1, _j, _ = _above(p, w)
    # the density is only a function of theta; integrate it piecewise (kink at theta_1)
    f = lambda x: np.cos(x) ** 2 * rail_density_above(x, p, omega1_sq=w)  # noqa: E731
    return float(4.0 * (_gl(f, 0.0, th1) + _gl(f, th1, th0)))
