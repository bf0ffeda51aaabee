"""Experiment against model, side by side (``hexbug compare`` and ``hexbug fit --figures``).

Four panels a physicist would put next to each other, each from the fit's replicas (the fitted
model simulated with the recording's sampling, length, nodes and noise) against the data:

* the M_perp power spectrum of the data over the model's median with its 5-95 % spread over the
  replicas, with the coarse-grained onset frequency ``omega_1 sqrt(D) / (2 pi)`` marked;
* the mean squared polarity projections on the normal modes (data markers over the model's range);
* the histogram of M_perp (data against all replicas pooled);
* ``sqrt(<M_perp^2>)`` against Pi for the fitted D (short simulations on a grid of Pi), with the
  data point (and its Pi interval) and the predicted threshold ``Pi_c = 2 (omega_1^2 + D)``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from hexbug_tracking.errors import ParameterError
from hexbug_tracking.io.files import atomic_write
from hexbug_tracking.plots import KIND_COLORS, M_PERP_COLOR, axes_or_new
from hexbug_tracking.spectrum import welch_psd

from ..model.simulate import simulate_ladder
from .indirect import MAX_SIM_DT

__all__ = ["plot_spectrum_comparison", "plot_mode_comparison", "plot_histogram_comparison",
           "model_curve", "plot_curve_comparison", "compare_figures"]

MODEL_COLOR = "#2c7fb8"


def _axes(ax):
    return axes_or_new(ax, figsize=(5.2, 3.6))


def _time_unit(result) -> str:
    return "gamma/k" if result.units == "model" else "s"


def plot_spectrum_comparison(result, *, ax=None):
    """Data M_perp spectrum over the model's median and 5-95 % band over replicas. Returns the Axes."""
    ax = _axes(ax)
    ind = result.indirect
    stats = ind.replicas["data_statistics"]
    m_perp = stats.M_perp[stats.kept]
    nper = int(stats.regime.psd.nperseg)
    fs = stats.regime.psd.resolution * nper
    fd = welch_psd(m_perp, fs=fs, nperseg=min(nper, len(m_perp)))
    reps = []
    for m in ind.replicas["M_perp"]:
        if len(m) >= nper:
            reps.append(welch_psd(np.asarray(m), fs=fs, nperseg=nper).psd)
    f = fd.frequency[1:]
    if reps:
        r = np.array(reps)[:, 1:]
        lo, med, hi = np.percentile(r, [5, 50, 95], axis=0)
        ax.fill_between(f, np.maximum(lo, 1e-300), np.maximum(hi, 1e-300), color=MODEL_COLOR, alpha=0.25,
                        lw=0, label=f"model 5-95 % ({len(reps)} replicas)")
        ax.loglog(f, np.maximum(med, 1e-300), color=MODEL_COLOR, lw=1.5, label="model median")
    ax.loglog(f, np.maximum(fd.psd[1:], 1e-300), color=M_PERP_COLOR, lw=1.2, label="data")
    if result.D.value and result.direct.physical["kappa"]:
        w1 = result.omega1_squared
        f_on = math.sqrt(w1 * result.D.value) * result.direct.physical["kappa"].value / (2 * math.pi)
        ax.axvline(f_on, color="0.4", ls="--", lw=1, label=r"onset $\omega_1\sqrt{D}/2\pi$")
    ax.set_xlabel(f"frequency (cycles per {_time_unit(result)})")
    ax.set_ylabel(r"PSD of $M_\perp$")
    ax.set_title(r"$M_\perp$ power spectrum")
    ax.legend(fontsize=7, loc="lower left")
    return ax


def plot_mode_comparison(result, *, ax=None):
    """Mean squared polarity projections per mode: data markers over the model's 5-95 % range."""
    ax = _axes(ax)
    ind = result.indirect
    stats = ind.replicas["data_statistics"]
    table = stats.modes.table()
    k = table["index"].to_numpy()
    data = stats.polarity_ms
    kinds = table["kind"].to_numpy()
    reps = np.array(ind.replicas["mode_ms"])
    lo, med, hi = np.percentile(reps, [5, 50, 95], axis=0)
    ax.fill_between(k, lo, hi, step="mid", color=MODEL_COLOR, alpha=0.25, lw=0, label="model 5-95 %")
    ax.step(k, med, where="mid", color=MODEL_COLOR, lw=1.2, label="model median")
    colors = [KIND_COLORS.get(kd, "0.5") for kd in kinds]
    ax.scatter(k, data, c=colors, edgecolors="k", s=22, zorder=3, label="data (colour: mode kind)")
    ax.axhline(1.0 / (2 * len(k) / 2), color="k", ls="--", lw=0.8, label="equipartition 1/(2N)")
    ax.set_yscale("log")
    ax.set_xlabel("mode index k (ascending $\\omega^2$)")
    ax.set_ylabel(r"$\langle a_k^2 \rangle$ (polarity)")
    ax.set_title("mode spectrum of the polarities")
    ax.legend(fontsize=7)
    return ax


def plot_histogram_comparison(result, *, ax=None):
    """Histogram of M_perp: data against the replicas pooled."""
    ax = _axes(ax)
    ind = result.indirect
    stats = ind.replicas["data_statistics"]
    data = stats.M_perp[stats.kept]
    pooled = np.concatenate(ind.replicas["M_perp"])
    bins = np.linspace(-1, 1, 51)
    ax.hist(pooled, bins=bins, density=True, color=MODEL_COLOR, alpha=0.35, label="model (replicas pooled)")
    ax.hist(data, bins=bins, density=True, histtype="step", color=M_PERP_COLOR, lw=1.5, label="data")
    n = result.structure.n_nodes
    ax.axvspan(-1 / math.sqrt(n), 1 / math.sqrt(n), color="0.85", zorder=0, label=r"$\pm 1/\sqrt{N}$")
    ax.set_xlabel(r"$M_\perp$")
    ax.set_ylabel("density")
    ax.set_title(r"histogram of $M_\perp$")
    ax.legend(fontsize=7)
    return ax


def model_curve(result, *, n_points: int = 7, frames: int | None = None, seed: int = 1, engine: str = "auto"):
    """``sqrt(<M_perp^2>)`` of the model against Pi at the fitted D (one short replica per point).

    Parameters
    ----------
    result : FitResult
    n_points : int
        Grid of Pi from 0.5 to 2 times max(Pi, Pi_c), log-spaced.
    frames : int, optional
        Frames per simulation (default: the recording's, clipped to 1500-4000).
    seed : int

    Returns
    -------
    pis, rms : (n_points,) float arrays
    """
    network = result.network if result.network is not None else result.structure.network()
    w1 = result.omega1_squared
    d = result.D.value
    pi_c = 2 * (w1 + d)
    top = max(result.Pi.value or pi_c, pi_c)
    pis = np.geomspace(0.4 * top, 2.0 * top, n_points)
    kappa = result.direct.physical["kappa"].value
    dt_model = result.direct.diagnostics["dt"] * kappa
    sub = max(1, int(math.ceil(dt_model / MAX_SIM_DT - 1e-9)))
    t_len = min(max(result.direct.diagnostics["frames"], 1500), 4000) if frames is None else frames
    burn = int(math.ceil(2.0 / w1 / dt_model))
    traj = simulate_ladder(network, pi=pis, noise=np.full(n_points, d), dt=dt_model / sub,
                           n_steps=(t_len + burn) * sub, save_every=sub, seed=seed, engine=engine)
    th = traj.theta[:, burn:]
    m_perp = np.mean(np.sin(th), axis=-1)
    return pis, np.sqrt(np.mean(m_perp ** 2, axis=-1))


def plot_curve_comparison(result, *, curve=None, ax=None):
    """The data point on the model's ``sqrt(<M_perp^2>)``-vs-Pi curve, with ``Pi_c``."""
    ax = _axes(ax)
    w1 = result.omega1_squared
    d = result.D.value
    pi_c = 2 * (w1 + d)
    if curve is None:
        curve = model_curve(result)
    pis, rms = curve
    ax.plot(pis, rms, "o-", color=MODEL_COLOR, label=f"model, D = {d:.3g}")
    stats = result.indirect.replicas["data_statistics"]
    y = math.sqrt(float(np.mean(stats.M_perp[stats.kept] ** 2)))
    lo, hi = result.Pi.interval
    x = result.Pi.value
    ax.errorbar([x], [y], xerr=[[x - lo], [(hi if math.isfinite(hi) else x) - x]], fmt="s", color=M_PERP_COLOR,
                ms=7, capsize=3, label="data (fitted Pi, 95 %)")
    ax.axvline(pi_c, color="0.3", ls="-", lw=1, label=r"$\Pi_c = 2(\omega_1^2 + D)$")
    n = result.structure.n_nodes
    ax.axhline(1 / math.sqrt(2 * n), color="0.5", ls="--", lw=0.8, label=r"random $1/\sqrt{2N}$")
    ax.set_xscale("log")
    ax.set_xlabel(r"$\Pi$")
    ax.set_ylabel(r"$\sqrt{\langle M_\perp^2 \rangle}$")
    ax.set_title(r"transition curve at the fitted $D$")
    ax.legend(fontsize=7)
    return ax


def compare_figures(result, outdir, *, curve_points: int = 7, seed: int = 1, dpi: int = 110) -> dict:
    """Write compare.png (four panels) and one PNG per panel into ``outdir``; return their paths.

    Needs a fit with step 2 (``budget > 0``) and identifiable Pi and D; otherwise writes nothing and
    returns ``{"skipped": reason}``.

    Examples
    --------
    >>> from hexbug_tracking import Ladder
    >>> from modelfit import fit_tracks, simulate_ladder, trajectory_to_tracks
    >>> ladder = Ladder(2, 12, spacing=10.0)
    >>> traj = simulate_ladder(ladder, pi=0.3, noise=0.1, n_steps=40_000, save_every=20, seed=3)
    >>> result = fit_tracks(trajectory_to_tracks(traj, ladder), budget=3, seed=1)
    >>> sorted(compare_figures(result, "figures", curve_points=3))
    ['compare.png', 'compare_curve.png', 'compare_histogram.png', 'compare_modes.png', 'compare_spectrum.png']
    """
    if curve_points < 2:
        raise ParameterError(f"the model curve needs at least 2 Pi values (--curve-points), got {curve_points}")
    ind = result.indirect
    if not ind.n_simulations or "data_statistics" not in ind.replicas:
        return {"skipped": "no replicas (fit without simulation budget, or Pi / D not identifiable)"}
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    curve = model_curve(result, n_points=curve_points, seed=seed)
    panels = {"compare_spectrum.png": plot_spectrum_comparison, "compare_modes.png": plot_mode_comparison,
              "compare_histogram.png": plot_histogram_comparison,
              "compare_curve.png": lambda r, ax=None: plot_curve_comparison(r, curve=curve, ax=ax)}
    paths = {}
    fig = Figure(figsize=(11, 7.5), layout="constrained")
    axes = fig.subplots(2, 2).ravel()
    for ax, (name, fn) in zip(axes, panels.items()):
        fn(result, ax=ax)
        single = fn(result)
        path = outdir / name
        atomic_write(path, lambda tmp, f=single.figure: f.savefig(tmp, dpi=dpi, format="png"))
        paths[name] = str(path)
    p = ind.goodness_of_fit.get("p_value")
    ok = ind.goodness_of_fit.get("model_describes_data")
    fig.suptitle(f"experiment vs model: Pi = {result.Pi.value:.4g}, D = {result.D.value:.4g}; goodness of fit "
                 + ("not tested" if p is None else f"p = {p:.2f} ({'model describes the data' if ok else 'MODEL DOES NOT DESCRIBE THE DATA'})"),
                 fontsize=10)
    path = outdir / "compare.png"
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=dpi, format="png"))
    paths["compare.png"] = str(path)
    return paths
