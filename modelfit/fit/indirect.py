"""Step 2 of ``hexbug fit``: through the simulator (indirect inference, parametric bootstrap, goodness of fit).

The fitted model is simulated with the recording's sampling interval, length, node count and
measured localization noise (positions and angles), in the recording's own units, and every
replica goes through exactly the same code as the data: :func:`modelfit.fit.direct.fit_direct`
for the parameters and :func:`hexbug_tracking.analysis.polarity_statistics` for the observables.

* **Refinement (indirect inference with the direct estimator as auxiliary statistic).** With
  ``b(theta) = E[log theta_hat*] - log theta`` measured on replicas simulated at the direct
  estimate, the refined value is ``log theta_II = log theta_hat - b`` (one bias-correction step; it
  removes what the direct estimator still misses: the first-order hold within a frame, the
  Euler-Maruyama scheme of the simulator, the noise corrections).
* **Uncertainty (parametric bootstrap).** The spread of ``log theta_hat*`` over the replicas gives
  the 95 % interval ``theta_II * exp(+-1.96 sd)`` (normal in log: positive parameters, stable with a
  few tens of replicas).
* **Goodness of fit.** The observables of the data (``<M_perp^2>``, ``<M_par^2>``, peak frequency and
  width of the M_perp spectrum, the mean squared polarity projections of the lowest modes, the
  M_perp histogram) are compared with their distribution over the replicas: a z-score per
  observable, a Monte-Carlo p-value of their sum of squares, and a verdict. A model that does not
  describe the data is said so in words.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field, replace

import numpy as np

from hexbug_tracking.analysis import PolarityStatistics, polarity_statistics
from hexbug_tracking.arrays import TrackArrays
from hexbug_tracking.errors import ParameterError
from hexbug_tracking.io.tracks import wrap_angle
from hexbug_tracking.lattice import SpringNetwork, normal_modes

from ..model.exposure import exposure_average, exposure_sampling, exposure_windows
from ..model.simulate import simulate_ladder
from .direct import DirectFit, fit_direct
from .estimate import Estimate

__all__ = ["IndirectFit", "simulate_like", "replica_batch", "replica_statistics", "indirect_fit", "check_budget",
           "OBSERVABLES", "GOF_P_THRESHOLD", "MAX_SIM_DT"]

#: Observables compared between data and model (names in :attr:`IndirectFit.observables`).
OBSERVABLES = ("ms_M_perp", "ms_M_par", "peak_frequency", "peak_width", "mode1_ms", "mode2_ms", "mode3_ms",
               "hist_M_perp")
#: Below this Monte-Carlo p-value the model is declared not to describe the data.
GOF_P_THRESHOLD = 0.01
#: Largest integration step of the replicas, model time units.
MAX_SIM_DT = 1e-2
#: States averaged inside each exposure of a replica (the camera's motion blur).
EXPOSURE_SAMPLES = 7
#: Replicas simulated together in one call of the simulator (its vectorised path over runs)...
MAX_REPLICA_BATCH = 8
#: ... as long as their saved states take at most this many bytes (streaming: one batch in memory).
REPLICA_BATCH_BYTES = 150_000_000
#: A bias of the direct estimator larger than this (in log) is removed by iterating (:func:`_iterated`).
ITERATE_BIAS = 0.05
#: Most Newton rounds of the iterated bias correction (each of the whole budget), after the three of its
#: finite-difference Jacobian...
MAX_ITERATIONS = 5
#: ... whose steps are this long in log Pi, log D and log kappa.
JACOBIAN_STEP = 0.1
#: Newton steps shorter than this (in log) leave the Jacobian as it is (Broyden's update from them
#: would mostly fit Monte-Carlo noise).
BROYDEN_STEP = 0.05
#: The replicas reproduce the data's direct estimate when the Newton step left in Pi and D is within
#: its Monte-Carlo error or this fraction of one replica's spread (the interval's scale).
ITERATE_TOLERANCE = 0.5
#: Parameters of the direct fit besides Pi and D that the iterated correction moves too (:func:`_iterated`).
NUISANCE = ("kappa", "v0")
#: Values of Pi of the confidence belt, when the direct estimate does not resolve Pi.
BELT_POINTS = 6
#: What FIT.json's ``interval_method`` says, for each route.
BOOTSTRAP = "parametric bootstrap through the simulator (Student prediction interval in log)"
ITERATED = ("indirect inference through the simulator, iterated until the replicas reproduce the direct estimate "
            "(common random numbers; interval through the estimator's Jacobian, Student in log)")
BELT = "Neyman confidence belt through the simulator (the direct estimate's distribution on a grid of Pi)"
JACKKNIFE = "delete-a-block jackknife of the direct estimate"


@dataclass
class IndirectFit:
    """Result of :func:`indirect_fit`.

    Attributes
    ----------
    Pi, D : Estimate
        Refined values with bootstrap 95 % intervals (or the reason they could not be refined).
    direct : DirectFit
        The direct estimate it started from.
    bias : dict
        ``log`` bias of the direct estimator at the direct estimate, per parameter.
    observables : dict
        Per observable: data value, model mean and sd over replicas, z-score.
    goodness_of_fit : dict
        ``p_value``, ``statistic``, ``model_describes_data`` (bool), ``verdict`` (text).
    n_simulations : int
    seconds : float
    replicas : dict
        Per-replica direct estimates (``Pi``, ``D``) and observables, for figures and tests.
    """

    Pi: Estimate
    D: Estimate
    direct: DirectFit
    bias: dict = field(default_factory=dict)
    observables: dict = field(default_factory=dict)
    goodness_of_fit: dict = field(default_factory=dict)
    n_simulations: int = 0
    seconds: float = 0.0
    simulation: dict = field(default_factory=dict)
    replicas: dict = field(default_factory=dict)
    interval_method: str = JACKKNIFE
    belt: dict = field(default_factory=dict)


def _observable_vector(stats: PolarityStatistics) -> dict:
    """The compared numbers of a recording or replica (no NaN: a missing peak is frequency 0, width 0)."""
    peak = stats.regime.peak
    ms = stats.polarity_ms
    m_perp, m_par = stats.M_perp[stats.kept], stats.M_par[stats.kept]
    return {"ms_M_perp": float(np.mean(m_perp ** 2)), "ms_M_par": float(np.mean(m_par ** 2)),
            "peak_frequency": float(peak.frequency or 0.0), "peak_width": float(peak.width or 0.0),
            "mode1_ms": float(ms[0]), "mode2_ms": float(ms[1]) if len(ms) > 1 else 0.0,
            "mode3_ms": float(ms[2]) if len(ms) > 2 else 0.0}


def simulate_like(arrays: TrackArrays, direct: DirectFit, *, spacing: float, pi: float, noise: float,
                  n_replicas: int, seed, network: SpringNetwork, engine: str = "auto", exact_reference: bool,
                  burn_in: float | None = None, kappa: float | None = None, v0: float | None = None):
    """Replicas that look like the recording: same dt, frames, nodes, units and noise.

    Parameters
    ----------
    arrays : TrackArrays
        The recording (for dt, frame count, units, metadata).
    direct : DirectFit
        Gives kappa (time unit), v0 and l_a (length unit) and the noise model (exposure,
        localization noise).
    spacing : float
        The recording's lattice spacing, its length units (lengths are rescaled to it).
    pi, noise : float
        Model parameters to simulate. The self-alignment length is ``v0 / (kappa Pi)``: the
        displacements in the recording's units, ``v0 / kappa`` per unit polarity, are what the data
        fix (at the direct estimate of Pi this is the direct estimate's own ``l_a``).
    n_replicas : int
    seed : int or SeedSequence
        Replica ``r`` uses ``SeedSequence(seed).spawn(n_replicas)[r]`` for the dynamics, and one more
        spawned stream for the localization noise.
    network : SpringNetwork
        The network fitted, spacing 1.
    exact_reference : bool
        Whether to give the replicas' exact reference positions (as the recording had).
    burn_in : float, optional
        Model time simulated and dropped before the first frame (default ``2 / omega_1^2``).
    kappa, v0 : float, optional
        The stiffness rate and self-propulsion speed simulated (the recording's units), instead of the
        direct estimate's (the iterated correction moves them too).

    Returns
    -------
    replicas : iterator of TrackArrays
        In the lattice frame of the model (e_par = x), the recording's units. They are simulated as
        the iterator is consumed, :func:`replica_batch` of them per simulator call (its vectorised
        path over replicas), so only one batch is ever in memory.
    info : dict
        How they are simulated.
    """
    kappa = direct.physical["kappa"].value if kappa is None else kappa
    l_a = (direct.physical["v0"].value if v0 is None else v0) / (kappa * pi)
    noise_model = direct.noise
    exposure = noise_model.exposure
    dt_model = arrays.dt * kappa
    substeps = max(1, int(math.ceil(dt_model / MAX_SIM_DT - 1e-9)))
    if exposure > 0:  # enough steps per frame to sample each exposure, then its states every save_step
        substeps = max(substeps, int(math.ceil((EXPOSURE_SAMPLES - 1) / exposure - 1e-9)))
        save_step, half = exposure_sampling(substeps, exposure, EXPOSURE_SAMPLES)
    else:
        save_step, half = substeps, 0
    sim_dt = dt_model / substeps
    t_len = arrays.positions.shape[0]
    w1 = float(normal_modes(network).omega2[0])
    burn = 2.0 / w1 if burn_in is None else burn_in
    burn_frames = max(int(math.ceil(burn / dt_model)), 1 if half else 0)
    # the transient is integrated and dropped; the saved states start half an exposure before frame 0
    burn_steps = burn_frames * substeps - half
    n_steps = (t_len - 1) * substeps + 2 * half
    frame_index = (half + np.arange(t_len) * substeps) // save_step
    base = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    streams = base.spawn(n_replicas + 1)  # replica r: stream r (as simulate_ladder(replicas=R)); noise: the last
    n_saved = n_steps // save_step + 1
    batch = replica_batch(n_saved, network.n_nodes)
    info = {"dt_model": dt_model, "substeps": substeps, "sim_dt": sim_dt, "burn_in_frames": burn_frames,
            "frames": t_len, "replicas": n_replicas, "replicas_per_call": min(batch, n_replicas),
            "sigma_pos": noise_model.sigma_xy, "sigma_theta": noise_model.sigma_theta, "exposure": exposure,
            "exposure_samples": 2 * half // save_step + 1 if half else 1}

    def generate():
        noise_rng = np.random.default_rng(streams[-1])
        sig_pos, sig_th = noise_model.sigma_xy, noise_model.sigma_theta
        ref = np.asarray(network.positions) * spacing
        meta = arrays.metadata.replace(producer="replica", source="simulation (replica of the recording)",
                                       reference_positions=ref if exact_reference else None, parameters={},
                                       summary={}, camera=replace(arrays.metadata.camera, exposure=exposure))
        quality = {name: np.full((t_len, network.n_nodes), value) for name, value in
                   (("sigma_xy", sig_pos), ("sigma_theta", sig_th)) if name in arrays.quality}
        frames = np.arange(t_len)
        windows = exposure_windows(frame_index, save_step, half, n_saved) if half else None
        for r0 in range(0, n_replicas, batch):
            count = min(batch, n_replicas - r0)
            # a SeedSequence whose next `count` children are streams[r0:r0 + count]
            first = streams[r0]
            seq = np.random.SeedSequence(first.entropy, spawn_key=first.spawn_key[:-1], pool_size=first.pool_size,
                                         n_children_spawned=first.spawn_key[-1])
            traj = simulate_ladder(network, pi=pi, noise=noise, dt=sim_dt, n_steps=n_steps, save_every=save_step,
                                   seed=seq, engine=engine, replicas=count, burn_in=burn_steps)
            for j in range(count):
                if half:
                    u, th = exposure_average(traj.u[j], traj.theta[j], windows)
                else:
                    u, th = traj.u[j], traj.theta[j]
                pos = ref[None] + u * l_a           # model l_a -> recording units
                if sig_pos > 0:
                    pos = pos + noise_rng.normal(0.0, sig_pos, pos.shape)
                if sig_th > 0 or half:  # (the simulator's own angles are in (-pi, pi] already)
                    th = wrap_angle(th + noise_rng.normal(0.0, sig_th, th.shape) if sig_th > 0 else th)
                yield TrackArrays(frames, frames * arrays.dt, pos, th, np.ones(t_len, bool), meta, quality)
            del traj

    return generate(), info


def replica_batch(n_saved: int, n_nodes: int) -> int:
    """Replicas per simulator call: up to :data:`MAX_REPLICA_BATCH`, their saved states within
    :data:`REPLICA_BATCH_BYTES`.

    Examples
    --------
    >>> replica_batch(10_000, 24), replica_batch(100_000, 24), replica_batch(10 ** 7, 24)
    (8, 2, 1)
    """
    per_replica = 24 * n_saved * n_nodes  # float64 u (2 components) and theta
    return int(min(MAX_REPLICA_BATCH, max(1, REPLICA_BATCH_BYTES // per_replica)))


def replica_statistics(replicas, *, network: SpringNetwork, modes, fit_options: dict):
    """Direct estimates (and the raw Pi, resolved or not, and the :data:`NUISANCE` parameters) and
    observables of each replica (the very code applied to the data)."""
    pis, ds, raw, nuisance, obs, mperp, mode_ms = [], [], [], [], [], [], []
    for arrays in replicas:
        fit = fit_direct(arrays, network=network, modes=modes, **fit_options)
        pis.append(fit.Pi.value if fit.Pi else np.nan)
        ds.append(fit.D.value if fit.D else np.nan)
        raw.append(fit.diagnostics.get("raw", {}).get("Pi", np.nan))
        nuisance.append([fit.physical[name].value if fit.physical[name] else np.nan for name in NUISANCE])
        st = polarity_statistics(arrays, modes=modes, increments=False)
        obs.append(_observable_vector(st))
        mperp.append(st.M_perp[st.kept])
        mode_ms.append(st.polarity_ms)
    nuisance = np.array(nuisance, float).reshape(-1, len(NUISANCE))
    return np.array(pis, float), np.array(ds, float), np.array(raw, float), nuisance, obs, mperp, mode_ms


def _ks(a, b) -> float:
    """Two-sample Kolmogorov-Smirnov distance."""
    a, b = np.sort(a), np.sort(b)
    grid = np.concatenate([a, b])
    return float(np.max(np.abs(np.searchsorted(a, grid, side="right") / len(a)
                               - np.searchsorted(b, grid, side="right") / len(b))))


def _ks_leave_one_out(samples) -> np.ndarray:
    """``_ks(samples[i], concatenation of the others)`` for every i, sorting the pooled sample once.

    The distance is a supremum over the points of both samples, i.e. over the pooled points; there the
    empirical CDF of the others is ``(n_pool F_pool - n_i F_i) / (n_pool - n_i)``.
    """
    pooled = np.sort(np.concatenate(samples))
    n_pool = len(pooled)
    f_pool = np.searchsorted(pooled, pooled, side="right")        # counts <= each pooled point
    out = []
    for sample in samples:
        n_i = len(sample)
        count_i = np.searchsorted(np.sort(sample), pooled, side="right")
        f_rest = (f_pool - count_i) / (n_pool - n_i)
        out.append(float(np.max(np.abs(count_i / n_i - f_rest))))
    return np.array(out)


def _goodness_of_fit(data_obs: dict, rep_obs: list, data_mperp, rep_mperp) -> tuple[dict, dict]:
    """Per-observable z-scores and a Monte-Carlo p-value of their sum of squares (leave-one-out)."""
    names = [k for k in OBSERVABLES if k != "hist_M_perp"]
    x = np.array([[o[k] for k in names] for o in rep_obs])           # (R, J)
    d = np.array([data_obs[k] for k in names])
    # histogram distance: KS of each sample against the pooled replicas (leave-one-out for replicas)
    pooled = np.concatenate(rep_mperp)
    ks_data = _ks(data_mperp, pooled)
    ks_rep = _ks_leave_one_out(rep_mperp) if len(rep_mperp) > 2 else np.zeros(len(rep_mperp))
    x = np.column_stack([x, ks_rep])
    d = np.append(d, ks_data)
    names = names + ["hist_M_perp"]
    mean = x.mean(0)
    sd = x.std(0, ddof=1) if len(x) > 1 else np.zeros(len(names))
    floor = 1e-12 * np.maximum(np.abs(mean), 1e-300)
    sd_ok = np.where(sd > floor, sd, np.nan)
    with np.errstate(invalid="ignore", divide="ignore"):
        z = np.where(np.isfinite(sd_ok), (d - mean) / np.where(np.isfinite(sd_ok), sd_ok, 1.0), 0.0)
    table = {n: {"data": float(d[j]), "model_mean": float(mean[j]), "model_sd": float(sd[j]), "z": float(z[j])}
             for j, n in enumerate(names)}
    table["hist_M_perp"]["note"] = "KS distance to the pooled replicas' M_perp values"
    stat = float(np.sum(z ** 2))
    r = len(x)
    if r < 3:
        return table, {"p_value": None, "statistic": stat, "model_describes_data": None,
                       "verdict": "too few replicas for a goodness-of-fit test"}
    rep_stats = []
    for i in range(r):
        rest = np.delete(x, i, axis=0)
        m_, s_ = rest.mean(0), rest.std(0, ddof=1)
        zz = np.where(s_ > floor, (x[i] - m_) / np.where(s_ > floor, s_, 1.0), 0.0)
        rep_stats.append(float(np.sum(zz ** 2)))
    p_mc = (1 + np.sum(np.array(rep_stats) >= stat)) / (r + 1)
    # the Monte-Carlo p-value cannot go below 1/(R+1); the verdict uses the largest |z| against a
    # Student t with R-1 degrees of freedom (the sd is estimated from R replicas; the data point is a
    # new draw: factor sqrt(1 + 1/R)), Bonferroni over the observables
    from scipy import stats as _stats

    informative = [j for j in range(len(names)) if sd[j] > floor[j]]
    zmax = max((abs(z[j]) for j in informative), default=0.0)
    p = float(min(1.0, len(informative) * 2 * _stats.t.sf(zmax / math.sqrt(1 + 1.0 / r), r - 1))) if informative else 1.0
    worst = sorted(table, key=lambda k: -abs(table[k]["z"]))[:3]
    ok = p >= GOF_P_THRESHOLD
    verdict = ("the model describes the data: its observables lie within the spread of the model's replicas "
               f"(p = {p:.2f}, largest |z| = {zmax:.1f})" if ok else
               f"THE MODEL DOES NOT DESCRIBE THE DATA (p = {p:.2g} < {GOF_P_THRESHOLD}); worst: "
               + ", ".join(f"{k} (z = {table[k]['z']:+.1f})" for k in worst))
    return table, {"p_value": p, "test": "largest |z| over the observables, Student t (R-1 dof), Bonferroni",
                   "statistic_max_abs_z": float(zmax), "sum_z2": stat, "p_value_monte_carlo": float(p_mc),
                   "model_describes_data": bool(ok), "verdict": verdict, "replica_statistics": rep_stats}


def check_budget(budget: int) -> int:
    """The one check of a simulation budget: 0 (direct estimate only) or at least 3 replicas.

    Examples
    --------
    >>> check_budget(16)
    16
    """
    if not isinstance(budget, (int, np.integer)) or budget < 0 or budget in (1, 2):
        raise ParameterError(f"the simulation budget (--budget) must be 0 or at least 3 replicas, got {budget}")
    return int(budget)


def indirect_fit(arrays: TrackArrays, direct: DirectFit, *, network: SpringNetwork, spacing: float,
                 budget: int = 16, seed: int = 0, engine: str = "auto",
                 fit_options: dict | None = None) -> IndirectFit:
    """Refine the direct estimate through the simulator; bootstrap intervals; goodness of fit.

    Parameters
    ----------
    arrays : TrackArrays
        The recording.
    direct : DirectFit
        Its direct estimate (:func:`~modelfit.fit.direct.fit_direct`).
    network : SpringNetwork
        The network fitted (spacing 1).
    spacing : float
        The recording's lattice spacing (its length units).
    budget : int
        Number of simulated replicas (each as long as the recording); ``0`` skips step 2 and
        returns the direct estimate with its jackknife intervals (see :func:`check_budget`).
    seed : int
        Seed of the replicas.
    engine : {"auto", "numba", "numpy"}
        Simulator engine.
    fit_options : dict, optional
        Options of the direct fit (applied to data and replicas alike).

    Returns
    -------
    IndirectFit
    """
    t0 = _time.perf_counter()
    fit_options = dict(fit_options or {})
    budget = check_budget(budget)
    if budget == 0:
        return IndirectFit(direct.Pi, direct.D, direct, seconds=_time.perf_counter() - t0,
                           goodness_of_fit={"verdict": "not tested (no simulation budget)", "p_value": None,
                                            "model_describes_data": None}, interval_method=JACKKNIFE)
    if not (direct.D and direct.physical["kappa"] and direct.physical["v0"]):
        reason = "not refined through the simulator: " + (direct.D.reason or direct.physical["kappa"].reason or
                                                          "the direct estimate is not identifiable")
        return IndirectFit(direct.Pi, direct.D, direct, seconds=_time.perf_counter() - t0,
                           goodness_of_fit={"verdict": reason, "p_value": None, "model_describes_data": None},
                           interval_method=JACKKNIFE)
    if "kappa_perp_factor" in direct.physical:
        direct.diagnostics.setdefault("warnings", []).append(
            "the replicas of step 2 use the ideal ladder (transverse stiffness factor 1), not the fitted factor")
    # the replicas go through the very estimator the data went through
    fit_options = {**fit_options, "noise_correction": "on" if direct.noise.estimator == "covariance" else "off"}
    modes = normal_modes(network)
    common = dict(spacing=spacing, network=network, engine=engine, modes=modes, fit_options=fit_options,
                  exact_reference=arrays.metadata.reference_positions is not None)
    if direct.Pi and direct.physical["l_a"]:
        stats, sim_info = _replica_run(arrays, direct, pi=direct.Pi.value, noise=direct.D.value, n_replicas=budget,
                                       seed=seed, **common)
        out, bias, method = _bootstrap(direct, stats)
        belt = {}
        if bias and max(abs(b["log_bias"]) for b in bias.values()) > ITERATE_BIAS:
            out, bias, method, stats, sim_info = _iterated(arrays, direct, stats, sim_info, budget=budget, seed=seed,
                                                           **common)
    else:  # Pi not resolved directly (below threshold): a confidence belt over Pi through the simulator
        out, bias, method, stats, sim_info, belt = _belt(arrays, direct, budget=budget, seed=seed, **common)
    data = polarity_statistics(arrays, modes=modes, increments=False)
    obs_table, gof = _goodness_of_fit(_observable_vector(data), stats["observables"], data.M_perp[data.kept],
                                      stats["M_perp"])
    return IndirectFit(out["Pi"], out["D"], direct, bias, obs_table, gof, stats["n"], _time.perf_counter() - t0,
                       sim_info, {**stats, "data_statistics": data}, interval_method=method, belt=belt)


def _replica_run(arrays, direct, *, pi, noise, n_replicas, seed, spacing, network, engine, modes, fit_options,
                 exact_reference, kappa=None, v0=None):
    """Replicas at (pi, noise) and their statistics: direct estimates (raw too) and observables."""
    replicas, sim_info = simulate_like(arrays, direct, spacing=spacing, pi=pi, noise=noise, n_replicas=n_replicas,
                                       seed=seed, network=network, engine=engine, exact_reference=exact_reference,
                                       kappa=kappa, v0=v0)
    # point estimates only, the stiffness searched from the recording's (the same optimum, to 1e-6 in log)
    fit_options = {**fit_options, "jackknife": False,
                   "log_kappa_start": math.log(direct.physical["kappa"].value)}
    pis, ds, raw, nuisance, obs, mperp, mode_ms = replica_statistics(replicas, network=network, modes=modes,
                                                                     fit_options=fit_options)
    return {"Pi": pis, "D": ds, "Pi_raw": raw, "nuisance": nuisance, "observables": obs, "M_perp": mperp,
            "mode_ms": mode_ms, "n": len(pis)}, sim_info


def _bootstrap(direct, stats):
    """Bias correction (indirect inference) and parametric-bootstrap intervals from replicas at the estimate."""
    pis, ds = stats["Pi"], stats["D"]
    ok = np.isfinite(pis) & np.isfinite(ds) & (pis > 0) & (ds > 0)
    n_ok = int(ok.sum())
    out, bias = {}, {}
    if n_ok < 3:
        for name in ("Pi", "D"):
            est = getattr(direct, name)
            out[name] = Estimate(est.value, est.interval, est.se, True,
                                 f"only {n_ok} replicas could be fitted: interval from the direct fit")
        return out, bias, JACKKNIFE + f" (only {n_ok} replicas could be fitted)"
    for name, val0, reps in (("Pi", direct.Pi.value, pis), ("D", direct.D.value, ds)):
        logs = np.log(reps[ok])
        b = float(logs.mean() - math.log(val0))
        sd = float(logs.std(ddof=1))
        # the bias correction is applied only when it is resolved (|b| > 2 standard errors)
        b_used = b if abs(b) > 2 * sd / math.sqrt(n_ok) else 0.0
        centre = math.exp(math.log(val0) - b_used)
        bias[name] = {"log_bias": b, "applied": b_used != 0.0, "se": sd / math.sqrt(n_ok)}
        # the bias correction carries its own Monte-Carlo error, and the spread is estimated from
        # n_ok replicas: a Student prediction interval
        sd_tot = sd * math.sqrt(1 + 1.0 / n_ok)
        q = _t95(n_ok)
        out[name] = Estimate(centre, (centre * math.exp(-q * sd_tot), centre * math.exp(q * sd_tot)),
                             centre * sd_tot, True, "")
    return out, bias, BOOTSTRAP


def _iterated(arrays, direct, stats, sim_info, *, budget, seed, **common):
    """Indirect inference proper, for a direct estimator whose bias is large (above :data:`ITERATE_BIAS`).

    One bias-correction step assumes the bias is the same at the estimate as at the truth. Far above
    threshold (polarities turning a good part of a turn between frames) the direct estimate of D
    is 0.6-0.8 of the truth (the noise of an interval is partly turned back within it), and its
    bias depends on the parameters. Here ``x = log (Pi, D, kappa, v0)`` is moved until the
    replicas' mean log direct estimate ``m(x)`` equals the data's ``x0``, every round with the same
    seeds (common random numbers, so ``m`` is a smooth function of ``x``). The stiffness rate and the
    speed (the :data:`NUISANCE` parameters) move with Pi and D: their direct estimates are biased
    there too (v0 by a few per cent), and the time scale of the replicas, ``kappa dt``, sets the bias
    of D (with kappa and v0 held at their direct estimates, D came out 3 % low in the median of 40
    exact records). The Jacobian of ``m``: finite differences at
    ``x0`` (steps of :data:`JACOBIAN_STEP` in log) in Pi, D and kappa; in v0 the unit column (the
    estimator is equivariant under a change of length unit, up to the localization noise). Then
    Newton steps (at most 0.5 in log) with Broyden updates (from steps of at least
    :data:`BROYDEN_STEP`), at most :data:`MAX_ITERATIONS` of them, until the step left in Pi and D
    is within its Monte-Carlo error or :data:`ITERATE_TOLERANCE` of one replica's spread (both
    through ``J^-1``). The answer is a last Newton step from the round that came closest. The interval maps
    the replicas' spread of log estimates there and the Monte-Carlo error of their mean through
    ``J^-1`` (delta method), adds the last step as the error of the root, and is a Student
    prediction interval.
    """
    names = ("Pi", "D") + NUISANCE
    ref = np.array([direct.Pi.value, direct.D.value] + [direct.physical[name].value for name in NUISANCE])

    def to_y(values):  # log(value / direct estimate)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.log(values / ref)

    def from_y(y):
        return ref * np.exp(y)

    def estimates_of(st):
        y = to_y(np.column_stack([st["Pi"], st["D"], st["nuisance"]]))
        return y[np.all(np.isfinite(y), axis=1)]

    def run(y):
        v = from_y(y)
        st, info = _replica_run(arrays, direct, pi=float(v[0]), noise=float(v[1]), kappa=float(v[2]), v0=float(v[3]),
                                n_replicas=budget, seed=seed, **common)
        return st, info, estimates_of(st)

    rounds = []  # (y, m, mc, stats, sim_info, estimates): m and mc the mean and its error of the estimates

    def distance(r):
        """How far round r is from the root: the Newton step it leaves in Pi and D, in units of the larger
        of its Monte-Carlo error and ITERATE_TOLERANCE of one replica's spread (both through J^-1)."""
        jinv = np.linalg.pinv(jac)
        spread = np.sqrt(np.diag(jinv @ np.cov(r[5].T, ddof=1) @ jinv.T))
        mc = np.sqrt(np.diag(jinv @ np.diag(r[2] ** 2) @ jinv.T))
        return float(np.max(np.abs(jinv @ r[1])[:2] / np.maximum(mc, ITERATE_TOLERANCE * spread)[:2]))

    def record(y, st, info, est):
        m, mc = est.mean(0), est.std(0, ddof=1) / math.sqrt(len(est))
        rounds.append((y, m, mc, st, info, est))
        return m

    def too_few():
        out, bias, method = _bootstrap(direct, stats)
        return out, bias, method + " (the iterated correction had too few fitted replicas)", stats, sim_info

    def newton(y, m):  # the step towards m = 0 (the data's estimate)
        return y - np.clip(_solve(jac, m), -0.5, 0.5)

    est0 = estimates_of(stats)
    if len(est0) < 3:
        return too_few()
    y0 = np.zeros(len(ref))
    m0 = record(y0, stats, sim_info, est0)
    jac = np.eye(len(ref))
    for j in range(3):
        yj = y0.copy()
        yj[j] += JACOBIAN_STEP
        st, info, est = run(yj)
        if len(est) < 3:
            return too_few()
        jac[:, j] = (record(yj, st, info, est) - m0) / JACOBIAN_STEP
    y, m = y0, m0
    converged = False
    for _ in range(MAX_ITERATIONS):
        y_new = newton(y, m)
        st, info, est = run(y_new)
        if len(est) < 3:
            break
        m_new = record(y_new, st, info, est)
        dy, dm = y_new - y, m_new - m
        if np.linalg.norm(dy) >= BROYDEN_STEP:  # (shorter steps: a secant of Monte-Carlo noise)
            jac = jac + np.outer(dm - jac @ dy, dy) / (dy @ dy)
        y, m = y_new, m_new
        if distance(rounds[-1]) <= 1.0:
            converged = True
            break
    # the round closest to the root (in units of its tolerance), and a last Newton step from it
    closest = min(rounds, key=distance)
    yb, mb, mcb, st, sim_info, est = closest
    converged = converged or distance(closest) <= 1.0
    y_final = newton(yb, mb)
    last_step = y_final - yb
    final = from_y(y_final)
    n_ok = len(est)
    # the spread of one estimate (a new draw: 1 + 1/n), the Monte-Carlo error of the replicas' mean and
    # the last Newton step (how well the root is known), all mapped through J^-1; in log for the interval
    cov = np.cov(est.T, ddof=1) * (1 + 1.0 / n_ok)
    jinv = np.linalg.pinv(jac)
    var = np.diag(jinv @ (cov + np.diag(mcb ** 2)) @ jinv.T) + last_step ** 2
    sd = np.sqrt(np.maximum(var, 0.0))
    q = _t95(n_ok)
    out, bias = {}, {}
    for j, name in enumerate(names):
        centre = float(final[j])
        if j < 2:
            out[name] = Estimate(centre, (centre * math.exp(-q * sd[j]), centre * math.exp(q * sd[j])),
                                 centre * sd[j], True, "" if converged else
                                 "the iterated bias correction came no closer than "
                                 f"{distance(closest):.1f} times its tolerance in {len(rounds)} rounds")
        bias[name] = {"log_bias": float(math.log(ref[j] / centre)), "applied": True, "se": float(mcb[j]),
                      "rounds": len(rounds), "converged": converged, **({} if j < 2 else {"value": centre})}
    bias["jacobian"] = jac.tolist()
    bias["history"] = [{**{name: float(v) for name, v in zip(names, from_y(r[0]))},
                        "mean_estimate": dict(zip(names, from_y(r[1]).tolist()))} for r in rounds]
    stats = {**st, "n": budget * len(rounds)}
    sim_info = {**sim_info, "rounds": len(rounds)}
    return out, bias, ITERATED, stats, sim_info


def _solve(jac, residual):
    """``jac^-1 residual``, least squares when ``jac`` is singular."""
    return np.linalg.lstsq(jac, residual, rcond=None)[0]


def _t95(n: int) -> float:
    """Two-sided 95 % Student quantile with n - 1 degrees of freedom (a spread from n replicas)."""
    from scipy import stats as _stats

    return float(_stats.t.ppf(0.975, max(n - 1, 1)))


def _belt(arrays, direct, *, budget, seed, **common):
    """Pi from a Neyman confidence belt: the direct estimator's distribution simulated on a grid of Pi.

    Below threshold the angular drift that gives Pi directly is small against the noise: the raw
    direct estimate is unbiased but poorly resolved (often below its own error). Replicas with the
    recording's D, kappa, v0, sampling and noise are simulated at ``BELT_POINTS`` values of Pi from
    near 0 to well above the threshold, each giving the mean and spread of the raw estimate; the
    95 % confidence set is every Pi whose replicas make the data's raw estimate unsurprising
    (within a Student quantile of their spread, both interpolated between the grid points). Its ends
    are the interval: 0 when the data are compatible with no coupling at all, not identifiable when
    they are compatible with the largest Pi of the grid (well above the threshold). The estimate is
    where the raw estimator's mean reaches the data's raw value (its bias removed).
    """
    raw = float(direct.diagnostics["raw"]["Pi"])
    se = direct.Pi.se if np.isfinite(direct.Pi.se) else abs(raw)
    d0 = direct.D.value
    omega1 = float(common["modes"].omega2[0])
    top = max(2.0 * (omega1 + d0), raw + 4 * se, 4 * se)
    grid = np.linspace(top / BELT_POINTS, top, BELT_POINTS)
    per_point = max(3, int(math.ceil(budget / 2)))
    seeds = np.random.SeedSequence(seed).spawn(BELT_POINTS)
    runs = [_replica_run(arrays, direct, pi=float(p), noise=d0, n_replicas=per_point, seed=ss, **common)
            for p, ss in zip(grid, seeds)]
    means = np.array([np.nanmean(r[0]["Pi_raw"]) for r in runs])
    sds = np.array([np.nanstd(r[0]["Pi_raw"], ddof=1) for r in runs])
    # the raw estimator's mean and spread between the grid points, linearly (its mean is 0 at Pi = 0);
    # a Student quantile, for spreads estimated from few replicas, and the replica mean's own error
    width = _t95(per_point) * math.sqrt(1 + 1.0 / per_point)
    fine = np.linspace(0.0, top, 2001)
    m = np.interp(fine, np.r_[0.0, grid], np.r_[0.0, means])
    spread = np.maximum(np.interp(fine, np.r_[0.0, grid], np.r_[sds[0], sds]), 1e-300)
    inside = np.isfinite(raw) & (np.abs(raw - m) <= width * spread)
    above = np.flatnonzero(m >= raw)
    centre = float(fine[above[0]]) if len(above) and np.isfinite(raw) else float(top)
    nearest = int(np.argmin(np.abs(grid - centre)))
    stats, sim_info = runs[nearest]
    d_reps = stats["D"][np.isfinite(stats["D"]) & (stats["D"] > 0)]
    out, bias = {}, {}
    belt = {"grid": grid, "raw_mean": means, "raw_sd": sds, "data_raw_Pi": raw, "replicas_per_point": per_point}
    if not inside.any() or inside[-1]:
        reason = (f"the recording is compatible with every Pi from 0 to {top:.3g}, above the threshold (the direct "
                  "estimate's spread over replicas is wider than that range; a longer record resolves it)")
        out["Pi"] = Estimate(None, (0.0, math.inf), math.inf, False, reason)
    else:
        lo = 0.0 if inside[0] else float(fine[np.argmax(inside)])
        hi = float(fine[len(inside) - 1 - np.argmax(inside[::-1])])
        note = "lower bound 0: compatible with no elasto-active coupling" if inside[0] else ""
        out["Pi"] = Estimate(float(np.clip(centre, lo, hi)), (lo, hi), float(np.interp(centre, fine, spread)), True,
                             note)
    if len(d_reps) >= 3:
        logs = np.log(d_reps)
        b = float(logs.mean() - math.log(d0))
        sd = float(logs.std(ddof=1))
        b_used = b if abs(b) > 2 * sd / math.sqrt(len(d_reps)) else 0.0
        dc = math.exp(math.log(d0) - b_used)
        sd_tot = sd * math.sqrt(1 + 1.0 / len(d_reps))
        q = _t95(len(d_reps))
        bias["D"] = {"log_bias": b, "applied": b_used != 0.0, "se": sd / math.sqrt(len(d_reps))}
        out["D"] = Estimate(dc, (dc * math.exp(-q * sd_tot), dc * math.exp(q * sd_tot)), dc * sd_tot, True, "")
    else:
        out["D"] = direct.D
    sim_info = {**sim_info, "belt_points": BELT_POINTS, "replicas": per_point * BELT_POINTS}
    stats = {**stats, "n": per_point * BELT_POINTS}
    return out, bias, BELT, stats, sim_info, belt
