"""The models a sweep can run: what one task simulates and how it reduces the run to observables.

Each task function has the signature ``task(point, *, seed, run, output) -> dict`` (see
:class:`modelfit.sweeps.registry.ModelSpec`) and returns ``{"observables": {...}, "curves": {...}}``; the
curves are small (spectra, densities, mode powers, thinned time series), whole trajectories stay
on the worker. Reductions use the very code that analyses experiments
(:mod:`hexbug_tracking.observables`, :mod:`hexbug_tracking.spectrum`).

Bundled models (registered in :data:`modelfit.sweeps.registry.MODELS`):

``ladder``, ``bending_ladder``
    The active ladder, ``eq:N_harmonic_approx`` (:func:`modelfit.model.simulate.simulate_ladder`);
    ``bending_ladder`` adds the structure keys ``bending`` and ``ring_radius`` (springs that bend
    between finite rings, :mod:`hexbug_tracking.bending`) and the grid key ``width``.
    Structure ``width``, ``length``, ``prestretch``; grid ``Pi`` | ``Pi_over_omega2`` |
    ``Pi_minus_Pic``, ``D`` and optionally ``N``: a size series at the aspect ratio and physical
    size of the structure (``W = sqrt(N W0 / L0)``, ``L = N / W``), every spring stiffness
    rescaled by ``omega_1^2(W0, L0) / omega_1^2(W, L)`` so that the lowest mode keeps its energy
    (as in the paper's Fig. 3e-f).
``rail``
    The particle on a rail, ``eq:SP_rail_noise`` (:func:`modelfit.model.rail.simulate_rail`), structure
    ``omega2`` (= omega_1^2); polarization ``m = cos(theta)``.
``ladder_ramp``
    A quasi-static ramp of the ladder's activity, up then down (:func:`ladder_ramp_task`): structure
    ``width``, ``length``, ``prestretch`` and the ramp ``ramp_from``, ``ramp_to`` (Pi / omega_1^2)
    in ``ramp_points`` steps; grid ``D``. Each step starts from the final state of the previous one.
``cg_mode``
    The deterministic coarse-grained lowest mode, ``eq:toy_model_1mode``
    (:func:`modelfit.model.rail.coarse_mode_limit_cycle` for the limit cycle amplitude and frequency,
    :func:`modelfit.model.rail.integrate_coarse_mode` for the time series and spectrum); needs D > 0.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from hexbug_tracking.errors import ParameterError
from hexbug_tracking.geometry import polarity_components
from hexbug_tracking.lattice import Ladder, normal_modes
from hexbug_tracking.observables import mode_projections, polarizations
from hexbug_tracking.regime import classify_regime, dwell_times
from hexbug_tracking.spectrum import find_hump, find_peak, welch_psd

from ..model.rail import coarse_mode_limit_cycle, integrate_coarse_mode, simulate_rail
from ..model.simulate import simulate_ladder

__all__ = ["ladder_task", "ladder_ramp_task", "rail_task", "cg_mode_task", "resolve_ladder", "resolve_ladder_ramp",
           "resolve_rail", "resolve_cg_mode", "ladder_omega2", "spectrum_observables"]


# ----------------------------------------------------------------------------- shared reductions
def _none_to_nan(value):
    return float("nan") if value is None else float(value)


def spectrum_observables(x, *, sample_dt: float, segment: float = 0.0, prefix: str = "") -> tuple[dict, dict]:
    """Welch spectrum of a series and its largest peak (:mod:`hexbug_tracking.spectrum`).

    Parameters
    ----------
    x : (T,) float array
        Gap-free series sampled every ``sample_dt`` model time units.
    sample_dt : float
    segment : float
        Welch segment length in model time units (0: the default of :func:`welch_psd`).
    prefix : str
        Prefix of the observable names.

    Returns
    -------
    observables : dict
        ``peak_frequency`` (cycles per model time unit, NaN without a peak), ``peak_width``
        (Gaussian sigma), ``peak_prominence`` (:func:`~hexbug_tracking.spectrum.find_peak`);
        ``hump_frequency``, ``hump_width``, ``hump_prominence``
        (:func:`~hexbug_tracking.spectrum.find_hump`: the centre of the broad hump, robust to the
        noise of a finely resolved spectrum); ``psd_resolution``.
    curve : dict
        ``frequency`` (F,), ``psd`` (F,).
    """
    nperseg = None if not segment else min(len(x), max(8, int(round(segment / sample_dt))))
    psd = welch_psd(np.asarray(x, dtype=float), fs=1.0 / sample_dt, nperseg=nperseg)
    obs = {f"{prefix}psd_resolution": psd.resolution}
    for name, found in (("peak", find_peak(psd.frequency, psd.psd)), ("hump", find_hump(psd.frequency, psd.psd))):
        obs.update({f"{prefix}{name}_frequency": _none_to_nan(found.frequency),
                    f"{prefix}{name}_width": _none_to_nan(found.width),
                    f"{prefix}{name}_prominence": _none_to_nan(found.prominence)})
    return obs, {"frequency": psd.frequency, "psd": psd.psd}


def _truncate(spec: dict, fmax: float) -> dict:
    """The spectrum up to ``fmax`` (all of it when ``fmax`` is 0)."""
    if not fmax:
        return spec
    keep = spec["frequency"] <= fmax
    return {k: np.asarray(v)[keep] for k, v in spec.items()}


def _steps(run) -> tuple[int, int]:
    dt = run["dt"]
    n_transient = int(round(run["transient"] / dt))
    n_total = n_transient + int(round(run["duration"] / dt))
    return n_transient, n_total


def _pi_from(point, omega2, *, name):
    keys = [k for k in ("Pi", "Pi_over_omega2", "Pi_minus_Pic") if k in point]
    if len(keys) != 1:
        raise ParameterError(f"give exactly one of Pi, Pi_over_omega2, Pi_minus_Pic for the {name} model")
    d = point["D"]
    if "Pi" in point:
        pi = point["Pi"]
    elif "Pi_over_omega2" in point:
        pi = point["Pi_over_omega2"] * omega2
    else:
        pi = 2.0 * (omega2 + d) + point["Pi_minus_Pic"] * omega2
    if pi < 0:
        raise ParameterError(f"the activity Pi = {pi:g} is negative")
    return float(pi)


# ----------------------------------------------------------------------------- ladder
@lru_cache(maxsize=64)
def ladder_omega2(width: int, length: int, prestretch: float, bending: float = 0.0, ring_radius: float = 0.0) -> float:
    """omega_1^2 (units of k) of ``Ladder(width, length, prestretch)`` with unit stiffness (and bending springs)."""
    return float(normal_modes(Ladder(width, length, prestretch, bending=bending, ring_radius=ring_radius),
                              k=1).omega2[0])


def _bending(point: dict) -> dict:
    """The bending keys of a ``bending_ladder`` point (none for a ``ladder``)."""
    return {k: float(point[k]) for k in ("bending", "ring_radius") if k in point}


def resolve_ladder(point: dict) -> dict:
    """Full parameters of a ladder grid point: W, L, N, stiffness, omega_1^2, Pi, Pi_c (see module doc)."""
    w0, l0, alpha = int(point["width"]), int(point["length"]), float(point["prestretch"])
    if alpha <= 1:
        raise ParameterError(f"structure.prestretch must be > 1 for a gapped ladder, got {alpha}")
    bend = _bending(point)
    omega2 = ladder_omega2(w0, l0, alpha, **bend)
    width, length, stiffness = w0, l0, 1.0
    if "N" in point:
        n = int(point["N"])
        width = int(round(np.sqrt(n * w0 / l0)))
        if width < 1 or width * width * l0 != n * w0:
            raise ParameterError(f"N = {n} is not a {w0} x {l0} ladder scaled at fixed aspect ratio "
                                 f"(needs N = {l0 // np.gcd(w0, l0)} * {w0 // np.gcd(w0, l0)} * s^2 nodes)")
        length = n // width
        stiffness = omega2 / ladder_omega2(width, length, alpha, **bend)
    pi = _pi_from(point, omega2, name="ladder")
    d = float(point["D"])
    return {"width": width, "length": length, "N": width * length, "prestretch": alpha, "stiffness": stiffness,
            "omega2": omega2, "Pi": pi, "Pi_over_omega2": pi / omega2, "D": d, "Pi_c": 2.0 * (omega2 + d), **bend}


def ladder_task(point: dict, *, seed: int, run: dict, output: dict) -> dict:
    """Simulate one active ladder (``eq:N_harmonic_approx``) and reduce it to observables.

    Observables: ``rms_M_perp``, ``rms_M_par``, ``mean_M_perp``, ``mean_abs_M_perp``,
    ``a1_ms`` (``<a_1^2>`` of the polarity on the lowest mode), the spectral peak and hump of
    ``M_perp`` (:func:`spectrum_observables`), the ``regime`` of
    :func:`hexbug_tracking.regime.classify_regime` with its reversal statistics (``n_reversals``,
    ``dwell_time_mean``, ``dwell_time_cv``, ...). Curves: ``spectrum`` (of ``M_perp``), ``modes``
    (index, omega2, kind, polarity_ms) if ``output.modes``, ``timeseries`` (t, M_par, M_perp) if asked.
    """
    network = Ladder(point["width"], point["length"], point["prestretch"], stiffness=point["stiffness"],
                     **_bending(point))
    n_transient, n_total = _steps(run)
    every = run["save_every"]
    n_record = -(-(n_total - n_transient) // every) * every  # whole saved samples
    traj = simulate_ladder(network, pi=point["Pi"], noise=point["D"], dt=run["dt"], n_steps=n_record,
                           save_every=every, seed=seed, integrator=run["integrator"], engine=run["engine"],
                           burn_in=n_transient)
    obs, curves = _ladder_observables(traj.t, traj.theta, network, sample_dt=run["dt"] * every, output=output)
    if output["trajectory"]:
        step = output["timeseries_every"]
        t, n = traj.t[::step], network.n_nodes
        curves["trajectory"] = {"t": np.repeat(t, n), "node": np.tile(np.arange(n), len(t)),
                                "ux": traj.u[::step, :, 0].ravel(), "uy": traj.u[::step, :, 1].ravel(),
                                "theta": traj.theta[::step].ravel()}
    return {"observables": obs, "curves": curves}


def _ladder_observables(t, theta, network, *, sample_dt: float, output: dict) -> tuple[dict, dict]:
    """The observables and curves of :func:`ladder_task` from a stored run ``theta`` (T, N)."""
    comp = polarity_components(theta, np.array([1.0, 0.0]), np.array([0.0, 1.0]))  # (T, N, 2): model frame
    m_par, m_perp = polarizations(theta)
    n = network.n_nodes
    obs = {"rms_M_perp": float(np.sqrt(np.mean(m_perp ** 2))), "rms_M_par": float(np.sqrt(np.mean(m_par ** 2))),
           "mean_M_perp": float(np.mean(m_perp)), "mean_abs_M_perp": float(np.mean(np.abs(m_perp))),
           "random_level": 1.0 / np.sqrt(2 * n), "n_samples": int(len(t))}
    curves = {}
    modes = normal_modes(network)
    power = np.mean(mode_projections(comp, modes.vectors) ** 2, axis=0)
    obs["a1_ms"] = float(power[0])
    if output["modes"]:
        curves["modes"] = {"index": np.arange(1, len(power) + 1), "omega2": modes.omega2,
                           "kind": modes.kind.astype(str), "polarity_ms": power}
    spec_obs, spec = spectrum_observables(m_perp, sample_dt=sample_dt, segment=output["segment"])
    obs.update(spec_obs)
    if output["spectrum"]:
        curves["spectrum"] = _truncate(spec, output["spectrum_fmax"])
    regime = classify_regime(m_perp, fs=1.0 / sample_dt, n_nodes=n)
    obs.update(_regime_observables(regime))
    if output["timeseries"]:
        every = output["timeseries_every"]
        curves["timeseries"] = {"t": t[::every], "M_par": m_par[::every], "M_perp": m_perp[::every]}
    return obs, curves


def _regime_observables(regime) -> dict:
    """The numbers of a :class:`~hexbug_tracking.regime.Regime` a sweep keeps (None as NaN)."""
    s = regime.summary
    return {"regime": regime.regime, "ordered": s["ordered"], "n_reversals": s["n_reversals"],
            **{k: _none_to_nan(s[k]) for k in ("dwell_time_mean", "dwell_time_cv", "dwell_time_cv_error",
                                                "reversal_frequency")},
            "regime_peak_frequency": _none_to_nan(regime.peak.frequency),
            "regime_peak_prominence": _none_to_nan(regime.peak.prominence)}


# ----------------------------------------------------------------------------- ladder ramp
def resolve_ladder_ramp(point: dict) -> dict:
    """Full parameters of a ramp grid point: the ladder's (at the bottom of the ramp) and the ramp's."""
    lo, hi, steps = float(point["ramp_from"]), float(point["ramp_to"]), int(point["ramp_points"])
    if not (0 <= lo < hi) or steps < 2:
        raise ParameterError(f"a ramp needs 0 <= ramp_from < ramp_to and ramp_points >= 2, got {lo}, {hi}, {steps}")
    full = resolve_ladder({k: v for k, v in point.items() if k not in ("ramp_from", "ramp_to", "ramp_points")}
                          | {"Pi_over_omega2": lo})
    return full | {"ramp_from": lo, "ramp_to": hi, "ramp_points": steps}


def ladder_ramp_task(point: dict, *, seed: int, run: dict, output: dict) -> dict:
    """A quasi-static ramp of Pi up and back down; each step starts from the previous step's final state.

    The ``ramp_points`` values ``Pi / omega_1^2`` from ``ramp_from`` to ``ramp_to`` are visited up,
    then down (the top value twice in a row); step ``k`` integrates ``run.transient`` (dropped) plus
    ``run.duration`` model time from the final state ``(u, n)`` of step ``k - 1`` with its own noise
    stream (``SeedSequence(seed).spawn``); the first step starts from u = 0 and random orientations.
    The ramp rate is ``(ramp_to - ramp_from) / (ramp_points - 1)`` omega_1^2 per
    ``run.transient + run.duration``.

    Observables: ``ramp_rate`` (omega_1^2 per unit model time), ``step_time``. Curves: ``ramp``
    (step, direction "up" / "down", Pi_over_omega2, and per step the observables of
    :func:`ladder_task`: rms_M_perp, mean_abs_M_perp, a1_ms, regime, n_reversals, hump_frequency).
    """
    network = Ladder(point["width"], point["length"], point["prestretch"], stiffness=point["stiffness"])
    values = np.linspace(point["ramp_from"], point["ramp_to"], point["ramp_points"])
    path = np.concatenate([values, values[::-1]])
    n_transient, n_total = _steps(run)
    every = run["save_every"]
    n_record = -(-(n_total - n_transient) // every) * every
    streams = np.random.SeedSequence(seed).spawn(len(path))
    theta0 = u0 = None
    kept = ("rms_M_perp", "mean_abs_M_perp", "a1_ms", "regime", "n_reversals", "hump_frequency")
    rows = []
    quiet = {**output, "modes": False, "spectrum": False, "timeseries": False}
    for k, ratio in enumerate(path):
        traj = simulate_ladder(network, pi=ratio * point["omega2"], noise=point["D"], dt=run["dt"],
                               n_steps=n_record, save_every=every, seed=streams[k], integrator=run["integrator"],
                               engine=run["engine"], burn_in=n_transient, theta0=theta0, u0=u0)
        theta0 = np.arctan2(traj.n_final[:, 1], traj.n_final[:, 0])
        u0 = traj.u_final.reshape(-1, 2)
        obs, _ = _ladder_observables(traj.t, traj.theta, network, sample_dt=run["dt"] * every, output=quiet)
        rows.append({"step": k, "direction": "up" if k < len(values) else "down", "Pi_over_omega2": float(ratio),
                     **{key: obs[key] for key in kept}})
    step_time = (n_transient + n_record) * run["dt"]
    return {"observables": {"step_time": step_time,
                            "ramp_rate": float((values[1] - values[0]) / step_time)},
            "curves": {"ramp": {k: np.asarray([row[k] for row in rows]) for k in rows[0]}}}


# ----------------------------------------------------------------------------- rail
def resolve_rail(point: dict) -> dict:
    """Full parameters of a rail grid point: omega2, Pi, Pi_over_omega2, D, Pi_c = omega_1^2."""
    omega2 = float(point["omega2"])
    if "Pi_minus_Pic" in point:
        raise ParameterError("grid.Pi_minus_Pic is the coarse-grained distance to threshold; for the rail model "
                             "give Pi or Pi_over_omega2")
    pi = _pi_from(point, omega2, name="rail")
    return {"omega2": omega2, "Pi": pi, "Pi_over_omega2": pi / omega2, "D": float(point["D"]), "Pi_c": omega2}


def rail_task(point: dict, *, seed: int, run: dict, output: dict) -> dict:
    """Simulate the particle on a rail (``eq:SP_rail_noise``) and reduce it.

    Observables: ``rms_m`` (``sqrt(<m^2>)``, ``m = cos theta``), ``mean_m``, ``mean_abs_m``, the
    spectral peak and hump of ``m`` (:func:`spectrum_observables`), its reversals between the two
    sets of fixed points (hysteresis at half ``rms_m``: ``n_reversals``, ``dwell_time_mean``,
    ``dwell_time_cv``). Curves: ``spectrum`` (of ``m``), ``density`` (theta in (-pi, pi],
    probability density per radian) if ``output.density``, ``phase_density`` (the joint density of
    ``v = omega_1^2 u / Pi`` in [-1.05, 1.05] and theta, ``eq:dotvth``, per unit v and radian) if
    ``output.phase_density``, ``timeseries`` (t, u, theta, m).
    """
    n_transient, n_total = _steps(run)
    traj = simulate_rail(point["Pi"], point["D"], omega1_sq=point["omega2"], dt=run["dt"], steps=n_total,
                         save_every=run["save_every"], seed=seed, scheme=run["integrator"], engine=run["engine"])
    keep = np.arange(len(traj.t)) * run["save_every"] >= n_transient
    t, u, theta = traj.t[keep], traj.x[keep], traj.theta[keep]
    m = np.cos(theta)
    sample_dt = run["dt"] * run["save_every"]
    obs = {"rms_m": float(np.sqrt(np.mean(m ** 2))), "mean_m": float(np.mean(m)),
           "mean_abs_m": float(np.mean(np.abs(m))), "n_samples": int(len(t))}
    spec_obs, spec = spectrum_observables(m, sample_dt=sample_dt, segment=output["segment"])
    obs.update(spec_obs)
    dwell = dwell_times(m, threshold=0.5 * obs["rms_m"], fs=1.0 / sample_dt)
    obs.update({"n_reversals": dwell.n_reversals, "dwell_time_mean": _none_to_nan(dwell.mean),
                "dwell_time_cv": _none_to_nan(dwell.cv)})
    curves = {}
    if output["spectrum"]:
        curves["spectrum"] = _truncate(spec, output["spectrum_fmax"])
    if output["phase_density"] and point["Pi"] > 0:
        bins = output["density_bins"]
        counts, v_edges, th_edges = np.histogram2d(point["omega2"] * u / point["Pi"], np.angle(np.exp(1j * theta)),
                                                   bins=(bins // 2, bins), range=((-1.05, 1.05), (-np.pi, np.pi)))
        area = np.diff(v_edges)[:, None] * np.diff(th_edges)[None, :]
        vc, thc = np.meshgrid(0.5 * (v_edges[1:] + v_edges[:-1]), 0.5 * (th_edges[1:] + th_edges[:-1]), indexing="ij")
        curves["phase_density"] = {"v": vc.ravel(), "theta": thc.ravel(),
                                   "density": (counts / (len(theta) * area)).ravel()}
    if output["density"]:
        wrapped = np.angle(np.exp(1j * theta))
        counts, edges = np.histogram(wrapped, bins=output["density_bins"], range=(-np.pi, np.pi))
        curves["density"] = {"theta": 0.5 * (edges[1:] + edges[:-1]),
                             "density": counts / (counts.sum() * np.diff(edges))}
    if output["timeseries"]:
        every = output["timeseries_every"]
        curves["timeseries"] = {"t": t[::every], "u": u[::every], "theta": theta[::every], "m": m[::every]}
    return {"observables": obs, "curves": curves}


# ----------------------------------------------------------------------------- coarse-grained mode
def resolve_cg_mode(point: dict) -> dict:
    """Full parameters of a coarse-grained grid point: omega2, Pi, D > 0, Pi_c = 2 (omega_1^2 + D), epsilon."""
    omega2 = float(point["omega2"])
    d = float(point["D"])
    if d <= 0:
        raise ParameterError("the coarse-grained mode needs D > 0 (at D = 0 every balanced state is a fixed point)")
    pi = _pi_from(point, omega2, name="cg_mode")
    pi_c = 2.0 * (omega2 + d)
    return {"omega2": omega2, "Pi": pi, "Pi_over_omega2": pi / omega2, "D": d, "Pi_c": pi_c,
            "distance": (pi - pi_c) / omega2}


def cg_mode_task(point: dict, *, seed: int, run: dict, output: dict) -> dict:
    """The coarse-grained lowest mode (``eq:toy_model_1mode``): limit cycle amplitude and frequency.

    Observables: ``amplitude`` (half peak-to-peak of ``m`` on the limit cycle), ``omega_osc``
    (angular frequency from zero crossings), ``drift`` (from
    :func:`modelfit.model.rail.coarse_mode_limit_cycle`, which chooses its own transient; 30 periods
    ``2 pi / Omega`` are measured). If
    ``output.spectrum`` or ``output.timeseries``, a run of ``run.transient + run.duration`` with
    step ``run.dt`` gives the spectrum of ``m`` (and its peak) and the time series (t, u, m).
    The model is deterministic: ``seed`` is unused.
    """
    # 30 periods 2 pi / Omega of measurement: at D <= 1e-4 far from threshold the cycle is a relaxation
    # oscillation several times slower than Omega, and the default 6 would not hold two of its periods
    cycle = coarse_mode_limit_cycle(point["Pi"], point["D"], omega1_sq=point["omega2"], n_periods=30,
                                    engine=run["engine"])
    obs = {"amplitude": cycle.amplitude, "omega_osc": cycle.frequency, "drift": cycle.drift}
    curves = {}
    if output["spectrum"] or output["timeseries"]:
        n_transient, n_total = _steps(run)
        traj = integrate_coarse_mode(point["Pi"], point["D"], omega1_sq=point["omega2"], t_max=n_total * run["dt"],
                                     dt=run["dt"], save_every=run["save_every"], engine=run["engine"])
        keep = np.arange(len(traj.t)) * run["save_every"] >= n_transient
        t, u, m = traj.t[keep], traj.u[keep], traj.m[keep]
        if output["spectrum"]:
            spec_obs, spec = spectrum_observables(m, sample_dt=run["dt"] * run["save_every"], segment=output["segment"])
            obs.update(spec_obs)
            curves["spectrum"] = _truncate(spec, output["spectrum_fmax"])
        if output["timeseries"]:
            every = output["timeseries_every"]
            curves["timeseries"] = {"t": t[::every], "u": u[::every], "m": m[::every]}
    return {"observables": obs, "curves": curves}
