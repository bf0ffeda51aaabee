"""Simulators of the reduced models: the particle on a rail and the coarse-grained lowest mode.

* :func:`simulate_rail` integrates the single particle on a rail, ``eq:SP_rail_noise``::

      du/dt = Pi cos(theta) - w u,   dtheta/dt = -sin(theta) [Pi cos(theta) - w u] + sqrt(2 D) xi

  (``w = omega_1^2``), or with ``rescaled=True`` its rescaled form ``eq:dotvth`` in the variables
  ``v = w u / Pi`` and ``t~ = w t``, with ``Pi/w`` and ``D/w``. Euler-Maruyama (default,
  ``dt = 1e-2`` as in the paper) or stochastic Heun. The hot loop is a numba kernel; a plain
  numpy kernel is kept as reference and consumes the very same random numbers, so both engines
  give the same path. ``D = 0`` draws no random numbers. Replicas get independent streams from
  ``SeedSequence(seed).spawn(R)``; the same seed gives the same trajectories.
* :func:`integrate_coarse_mode` integrates the deterministic coarse-grained mode
  ``eq:toy_model_1mode`` (fixed-step RK4 numba kernel, or ``scipy.integrate.solve_ivp``), and
  :func:`coarse_mode_limit_cycle` measures the stationary amplitude and frequency of ``m``.

Time is in model units (``gamma/k``), ``u`` in ``l_a``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hexbug_tracking.engine import resolve_engine
from hexbug_tracking.errors import ParameterError, UnstableTimeStepError

from .theory import check_parameters, eigenvalues

__all__ = [
    "RailTrajectory",
    "simulate_rail",
    "CoarseModeTrajectory",
    "integrate_coarse_mode",
    "LimitCycle",
    "coarse_mode_limit_cycle",
]

#: Steps per block of pre-drawn normal numbers (bounds the memory of long runs).
_BLOCK = 1 << 15
_SCHEMES = ("euler", "heun")


def _rail_numpy(x, th, a, b, c, d, amp, dt, heun, noise, nsteps, save_every, out_x, out_th,
                k0):
    """Reference kernel, vectorized over replicas. ``noise`` (R, nsteps) or (R, 0) when amp=0.

    ``x' = a cos th - b x``, ``th' = -sin th (c cos th - d x) + amp xi``. Saves into
    ``out_*[:, j]`` after every step ``k`` (global index ``k0 + k + 1``) that is a multiple of
    ``save_every``. Returns the updated state.
    """
    sq = np.sqrt(dt)
    for k in range(nsteps):
        cs, sn = np.cos(th), np.sin(th)
        fx = a * cs - b * x
        fth = -sn * (c * cs - d * x)
        dw = amp * sq * noise[:, k] if amp > 0 else 0.0
        if heun:
            xp = x + dt * fx
            thp = th + dt * fth + dw
            cs2, sn2 = np.cos(thp), np.sin(thp)
            fx2 = a * cs2 - b * xp
            fth2 = -sn2 * (c * cs2 - d * xp)
            x = x + 0.5 * dt * (fx + fx2)
            th = th + 0.5 * dt * (fth + fth2) + dw
        else:
            x = x + dt * fx
            th = th + dt * fth + dw
        g = k0 + k + 1
        if g % save_every == 0:
            out_x[:, g // save_every] = x
            out_th[:, g // save_every] = th
    return x, th


def _make_numba_kernel():
    import numba

    @numba.njit(cache=True, fastmath=False)
    def kernel(x, th, a, b, c, d, amp, dt, heun, noise, nsteps, save_every, out_x, out_th, k0):
        sq = np.sqrt(dt)
        nr = x.shape[0]
        for r in range(nr):
            xr = x[r]
            tr = th[r]
            for k in range(nsteps):
                cs = np.cos(tr)
                sn = np.sin(tr)
                fx = a * cs - b * xr
                fth = -sn * (c * cs - d * xr)
                dw = amp * sq * noise[r, k] if amp > 0 else 0.0
                if heun:
                    xp = xr + dt * fx
                    thp = tr + dt * fth + dw
                    cs2 = np.cos(thp)
                    sn2 = np.sin(thp)
                    fx2 = a * cs2 - b * xp
                    fth2 = -sn2 * (c * cs2 - d * xp)
                    xr = xr + 0.5 * dt * (fx + fx2)
                    tr = tr + 0.5 * dt * (fth + fth2) + dw
                else:
                    xr = xr + dt * fx
                    tr = tr + dt * fth + dw
                g = k0 + k + 1
                if g % save_every == 0:
                    out_x[r, g // save_every] = xr
                    out_th[r, g // save_every] = tr
            x[r] = xr
            th[r] = tr
        return x, th

    return kernel


_NUMBA_KERNELS = {}


def _kernel(engine, name):
    if engine == "numpy":
        return {"rail": _rail_numpy, "cg": _cg_numpy}[name]
    if name not in _NUMBA_KERNELS:
        _NUMBA_KERNELS["rail"] = _make_numba_kernel()
        _NUMBA_KERNELS["cg"] = _make_numba_cg()
    return _NUMBA_KERNELS[name]


# ----------------------------------------------------------------------------- rail model
@dataclass(frozen=True)
class RailTrajectory:
    """Sampled trajectory of the particle on a rail.

    Attributes
    ----------
    t : (T,) float array
        Sample times (model time, or rescaled time ``w t`` if ``rescaled``).
    x : (T,) or (R, T) float array
        Displacement ``u`` (in ``l_a``), or ``v = w u / Pi`` if ``rescaled``.
    theta : (T,) or (R, T) float array, rad
        Polarity angle, unwrapped (continuous in time); wrap with ``np.angle(np.exp(1j*theta))``.
    rescaled : bool
        Whether ``x``, ``t`` are the variables of ``eq:dotvth``.
    """

    t: np.ndarray
    x: np.ndarray
    theta: np.ndarray
    rescaled: bool

    @property
    def m(self):
        """Polarization ``m = cos(theta)``, same shape as ``theta``."""
        return np.cos(self.theta)


def _check_common(pi, noise, omega1_sq, dt, steps, save_every, scheme):
    w, p, d = check_parameters(pi, noise, omega1_sq)
    if not np.isfinite(dt) or dt <= 0:
        raise ParameterError(f"dt must be a finite number > 0 (got {dt!r})")
    if int(steps) != steps or steps < 0:
        raise ParameterError(f"steps must be an integer >= 0 (got {steps!r})")
    if int(save_every) != save_every or save_every < 1:
        raise ParameterError(f"save_every must be an integer >= 1 (got {save_every!r})")
    if scheme not in _SCHEMES:
        raise ParameterError(f"scheme must be one of {_SCHEMES} (got {scheme!r})")
    return w, p, d


def simulate_rail(pi, noise, *, omega1_sq=1.0, dt=1e-2, steps, save_every=1, theta0=None,
                  x0=0.0, seed=None, replicas=None, scheme="euler", rescaled=False,
                  engine="auto"):
    """Integrate the particle on a rail (``eq:SP_rail_noise``, or ``eq:dotvth`` if rescaled).

    Parameters
    ----------
    pi : float
        Coupling ``Pi >= 0``.
    noise : float
        Angular noise ``D >= 0`` (1 / model time). ``D = 0`` draws no random numbers.
    omega1_sq : float, optional
        Rail stiffness ``w = omega_1^2 > 0`` (1 / model time).
    dt : float, optional
        Time step (model time, or rescaled time if ``rescaled``). Explicit stability needs
        ``dt * max(w, Pi) < 2`` (``dt * max(1, Pi/w) < 2`` rescaled); beyond it
        :class:`UnstableTimeStepError` is raised.
    steps : int
        Number of steps.
    save_every : int, optional
        Save the state every this many steps (the initial state is always saved).
    theta0 : float or (R,) array, optional
        Initial angle(s) (rad). Default: uniform on ``(-pi, pi]``, drawn from each replica's
        stream (needs ``seed``).
    x0 : float or (R,) array, optional
        Initial ``u`` (or ``v`` if ``rescaled``).
    seed : int or numpy.random.SeedSequence, optional
        Required if ``D > 0`` or ``theta0`` is not given.
    replicas : int, optional
        Number of independent replicas ``R`` (own stream each, ``SeedSequence(seed).spawn(R)``).
        ``None``: one trajectory with 1-d outputs (the stream of replica 0).
    scheme : {"euler", "heun"}
        Euler-Maruyama or stochastic Heun (additive noise: predictor-corrector on the drift,
        same increment).
    rescaled : bool, optional
        Integrate ``eq:dotvth``: ``dv/dt = cos - v``, ``dtheta/dt = -(Pi/w) sin (cos - v) +
        sqrt(2 D/w) xi``; ``dt``, ``x0`` and the output are then in rescaled units.
    engine : {"auto", "numpy", "numba"}

    Returns
    -------
    RailTrajectory

    Examples
    --------
    >>> traj = simulate_rail(2.0, 0.1, steps=1000, seed=1)
    >>> traj.theta.shape, float(traj.t[-1])
    ((1001,), 10.0)
    """
    w, p, d = _check_common(pi, noise, omega1_sq, dt, steps, save_every, scheme)
    if rescaled:
        a, b, c, dd, amp = 1.0, 1.0, p / w, p / w, np.sqrt(2.0 * d / w)
        rate = max(1.0, p / w)
    else:
        a, b, c, dd, amp = p, w, p, w, np.sqrt(2.0 * d)
        rate = max(w, p)
    if dt * rate >= 2.0:
        raise UnstableTimeStepError(
            f"dt={dt:g} violates the explicit stability bound dt * max(omega1_sq, Pi) < 2 "
            f"(here {dt * rate:g}); use dt < {2.0 / rate:g}")
    eng = resolve_engine(engine)
    nrep = 1 if replicas is None else int(replicas)
    if nrep < 1:
        raise ParameterError(f"replicas must be >= 1 (got {replicas!r})")
    need_rng = d > 0 or theta0 is None
    if need_rng and seed is None:
        raise ParameterError("seed is required when D > 0 or theta0 is not given; pass seed=<int>")
    rngs = None
    if need_rng:
        ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
        rngs = [np.random.default_rng(s) for s in ss.spawn(nrep)]
    if theta0 is None:
        th = np.array([g.uniform(-np.pi, np.pi) for g in rngs])
    else:
        th = np.broadcast_to(np.asarray(theta0, dtype=float), (nrep,)).copy()
    x = np.broadcast_to(np.asarray(x0, dtype=float), (nrep,)).copy()
    nsave = steps // save_every + 1
    out_x = np.empty((nrep, nsave))
    out_th = np.empty((nrep, nsave))
    out_x[:, 0], out_th[:, 0] = x, th
    kern = _kernel(eng, "rail")
    empty = np.empty((nrep, 0))
    k0 = 0
    while k0 < steps:
        n = min(_BLOCK, steps - k0)
        if d > 0:
            noise_blk = np.stack([g.standard_normal(n) for g in rngs])
        else:
            noise_blk = empty
        x, th = kern(x, th, a, b, c, dd, amp, float(dt), scheme == "heun", noise_blk, n,
                     int(save_every), out_x, out_th, k0)
        k0 += n
    t = np.arange(nsave) * (dt * save_every)
    if replicas is None:
        out_x, out_th = out_x[0], out_th[0]
    return RailTrajectory(t, out_x, out_th, bool(rescaled))


# ----------------------------------------------------------------------------- coarse mode
def _cg_rhs(u, m, pi, w, d):
    f = pi * m - w * u
    return f, 0.5 * (1.0 - m * m) * f - d * m


def _make_cg_kernel(rhs):
    """The RK4 loop for ``eq:toy_model_1mode`` (scalar state) around a right-hand side ``rhs``."""

    def kernel(u, m, pi, w, d, dt, nsteps, save_every, out_u, out_m):
        for k in range(nsteps):
            f1u, f1m = rhs(u, m, pi, w, d)
            f2u, f2m = rhs(u + 0.5 * dt * f1u, m + 0.5 * dt * f1m, pi, w, d)
            f3u, f3m = rhs(u + 0.5 * dt * f2u, m + 0.5 * dt * f2m, pi, w, d)
            f4u, f4m = rhs(u + dt * f3u, m + dt * f3m, pi, w, d)
            u += dt / 6.0 * (f1u + 2.0 * f2u + 2.0 * f3u + f4u)
            m += dt / 6.0 * (f1m + 2.0 * f2m + 2.0 * f3m + f4m)
            if (k + 1) % save_every == 0:
                out_u[(k + 1) // save_every] = u
                out_m[(k + 1) // save_every] = m
        return u, m

    return kernel


#: Reference RK4 kernel (plain Python); the numba engine compiles the very same loop.
_cg_numpy = _make_cg_kernel(_cg_rhs)


def _make_numba_cg():
    import numba

    return numba.njit(cache=False)(_make_cg_kernel(numba.njit(cache=True)(_cg_rhs)))


@dataclass(frozen=True)
class CoarseModeTrajectory:
    """Trajectory of the coarse-grained mode: ``t`` (T,), ``u`` (T,) in ``l_a``, ``m`` (T,)."""

    t: np.ndarray
    u: np.ndarray
    m: np.ndarray


def integrate_coarse_mode(pi, noise, *, omega1_sq=1.0, t_max, dt=None, save_every=1, u0=0.0,
                          m0=1e-2, method="rk4", rtol=1e-10, atol=1e-12, engine="auto"):
    """Integrate the deterministic coarse-grained lowest mode ``eq:toy_model_1mode``.

    Parameters
    ----------
    pi, noise, omega1_sq : float
        ``Pi >= 0``, ``D >= 0``, ``omega_1^2 > 0``.
    t_max : float
        Duration (model time).
    dt : float, optional
        Step of the fixed-step RK4 scheme (model time). Default: the smaller of
        ``T_osc / 200`` (``T_osc = 2 pi / (omega_1 sqrt(D))``) and ``0.5 / max(w, Pi)``.
        For ``solve_ivp`` methods it is the sampling interval.
    save_every : int, optional
        RK4 only: save every this many steps.
    u0, m0 : float
        Initial state; ``|m0| <= 1`` (``m`` is a mean of unit vectors).
    method : {"rk4", "RK45", "DOP853"}
        Fixed-step RK4 kernel (numba or numpy, see ``engine``), or ``scipy.integrate.solve_ivp``
        with tolerances ``rtol``, ``atol``.
    engine : {"auto", "numpy", "numba"}
        RK4 only.

    Returns
    -------
    CoarseModeTrajectory

    Examples
    --------
    >>> traj = integrate_coarse_mode(0.06, 1e-2, omega1_sq=0.0127, t_max=100.0)
    >>> bool(traj.t[-1] >= 100.0), traj.m.shape == traj.t.shape
    (True, True)
    """
    w, p, d = check_parameters(pi, noise, omega1_sq)
    if not np.isfinite(t_max) or t_max <= 0:
        raise ParameterError(f"t_max must be a finite number > 0 (got {t_max!r})")
    if not abs(m0) <= 1.0:
        raise ParameterError(f"m0 must satisfy |m0| <= 1 (got {m0!r}): m is a mean polarity")
    if dt is None:
        dt = 0.5 / max(w, p)
        if d > 0:
            dt = min(dt, 2.0 * np.pi / np.sqrt(w * d) / 200.0)
    if not np.isfinite(dt) or dt <= 0:
        raise ParameterError(f"dt must be a finite number > 0 (got {dt!r})")
    if method == "rk4":
        if dt * max(w, p) > 2.5:
            raise ParameterError(f"dt={dt:g} is beyond RK4's stability bound "
                                 f"dt * max(omega1_sq, Pi) < 2.78; use dt < {2.5 / max(w, p):g}")
        nsteps = int(np.ceil(t_max / dt))
        nsave = nsteps // save_every + 1
        out_u, out_m = np.empty(nsave), np.empty(nsave)
        out_u[0], out_m[0] = u0, m0
        kern = _kernel(resolve_engine(engine), "cg")
        kern(float(u0), float(m0), p, w, d, float(dt), nsteps, int(save_every), out_u, out_m)
        return CoarseModeTrajectory(np.arange(nsave) * dt * save_every, out_u, out_m)
    if method not in ("RK45", "DOP853"):
        raise ParameterError(f"method must be 'rk4', 'RK45' or 'DOP853' (got {method!r})")
    from scipy.integrate import solve_ivp

    t_eval = np.arange(0.0, t_max + 0.5 * dt, dt)
    sol = solve_ivp(lambda _t, y: _cg_rhs(y[0], y[1], p, w, d), (0.0, t_eval[-1]),
                    [float(u0), float(m0)], method=method, t_eval=t_eval, rtol=rtol, atol=atol)
    return CoarseModeTrajectory(sol.t, sol.y[0], sol.y[1])


@dataclass(frozen=True)
class LimitCycle:
    """Measured stationary oscillation of ``m``.

    Attributes
    ----------
    amplitude : float
        Half peak-to-peak of ``m`` over the last ``n_periods`` periods.
    frequency : float
        Angular frequency (rad / model time) from the upward zero crossings of ``m`` in that
        window (linear interpolation), ``nan`` if fewer than two crossings.
    drift : float
        Relative change of the amplitude between the two halves of the window (a measure of
        how far from stationary the run still is).
    """

    amplitude: float
    frequency: float
    drift: float


def coarse_mode_limit_cycle(pi, noise, *, omega1_sq=1.0, m0=None, relax=40.0, n_periods=6,
                            dt=None, engine="auto"):
    """Measure the limit-cycle amplitude and frequency of ``m`` by direct integration (RK4).

    The run lasts ``relax`` relaxation times ``1 / |Re lambda|`` (from
    :func:`modelfit.model.theory.eigenvalues`, at least 50 periods) plus ``n_periods`` periods
    ``2 pi / Omega`` over which the amplitude and frequency are measured.

    Parameters
    ----------
    pi, noise, omega1_sq : float
        ``D > 0``.
    m0 : float, optional
        Initial ``m`` (``u0 = 0``); default 1e-3.
    relax : float, optional
        Transient length in units of ``1 / |Re lambda|``; the amplitude error of the transient
        decays like ``exp(-relax)`` (the limit cycle attracts at rate ``2 Re lambda``).
    n_periods : int, optional
    dt : float, optional
        RK4 step; default ``T_osc / 400``.
    engine : {"auto", "numpy", "numba"}

    Returns
    -------
    LimitCycle

    Examples
    --------
    >>> cycle = coarse_mode_limit_cycle(0.06, 1e-2, omega1_sq=0.0127)  # above Pi_c = 0.0454
    >>> round(cycle.amplitude, 3), round(cycle.frequency, 4)
    (0.653, 0.0128)
    """
    w, p, d = check_parameters(pi, noise, omega1_sq, noise_positive=True)
    period = 2.0 * np.pi / np.sqrt(w * d)
    rate = abs(eigenvalues(p, d, omega1_sq=w).real.max())
    t_relax = relax / max(rate, 1e-300) if rate > 0 else 0.0
    t_relax = max(t_relax, 50.0 * period)
    if dt is None:
        dt = min(period / 400.0, 0.5 / max(w, p))
    tr = integrate_coarse_mode(p, d, omega1_sq=w, t_max=t_relax + n_periods * period, dt=dt,
                               m0=1e-3 if m0 is None else m0, engine=engine)
    sel = tr.t >= tr.t[-1] - n_periods * period
    m, t = tr.m[sel], tr.t[sel]
    amp = 0.5 * (m.max() - m.min())
    half = len(m) // 2
    a1 = 0.5 * (m[:half].max() - m[:half].min())
    a2 = 0.5 * (m[half:].max() - m[half:].min())
    drift = (a2 - a1) / amp if amp > 0 else 0.0
    up = np.nonzero((m[:-1] < 0) & (m[1:] >= 0))[0]
    if len(up) >= 2:
        tc = t[up] - m[up] * (t[up + 1] - t[up]) / (m[up + 1] - m[up])
        freq = 2.0 * np.pi * (len(tc) - 1) / (tc[-1] - tc[0])
    else:
        freq = float("nan")
    return LimitCycle(float(amp), float(freq), float(drift))
