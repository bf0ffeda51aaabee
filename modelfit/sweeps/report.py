"""Reproduce the paper's transition figures from the bundled sweeps and write a Markdown report.

:func:`write_report` runs the sweep files of ``sweeps/`` (Figs. 2, 3, 4-5 and 6 of the paper) through
:func:`modelfit.sweeps.sweep.run_sweep`, draws one PNG per figure and writes ``REPORT.md`` with the
measured numbers beside the paper's, the parameters, replicas and cost of every figure. Sweep
results are kept in ``OUTDIR/runs/<sweep>/``, so a rerun only draws the figures again (and an
interrupted report resumes where it stopped).

Sizes: the bundled files are the default report, about 18 CPU-minutes of simulation (416 tasks;
measured: 9.1 CPU-minutes at ``scale=0.5``, which took 16.5 minutes of wall time on 2 cores shared
with a load of ~8), i.e. about 10 minutes on 2 free cores; ``scale`` multiplies every run
duration (transients and Welch segments are kept, segments capped at half the run); ``full=True``
runs :data:`FULL_DURATION` times longer with :data:`FULL_REPLICAS` times the replicas, ~20x the
cost (~6 CPU-hours: use a cluster). The paper does not state its run lengths.
The sweep files keep the spectra up to ``output.spectrum_fmax`` only: ``OUTDIR/runs`` takes
about 50 MB.
"""

from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path

import numpy as np
import pandas as pd

from hexbug_tracking.errors import ParameterError
from hexbug_tracking.io.bundled import software_version, source_root
from hexbug_tracking.io.files import atomic_write
from hexbug_tracking.lattice import DEFAULT_PRESTRETCH

from ..model import theory
from .batch import open_client, serial_execution
from .sweep import Sweep, expand_tasks, load_sweep, run_sweep

__all__ = ["FIGURES", "SWEEPS_DIR", "FULL_DURATION", "FULL_REPLICAS", "scale_sweep", "write_report",
           "crossing_point", "power_law_fit"]

#: Where the bundled sweep files live (the repository's ``sweeps/``).
SWEEPS_DIR = source_root() / "sweeps"
#: ``--full``: durations times this, replicas times :data:`FULL_REPLICAS`.
FULL_DURATION = 5.0
FULL_REPLICAS = 4
#: Figure name -> the sweep files it needs.
FIGURES = {
    "fig2": ("fig2",),
    "fig3": ("fig3_pi", "fig3_noise", "fig3_onset", "fig3_size"),
    "fig4_5": ("fig4_5_rail", "fig4_5_rail_noise"),
    "fig6": ("fig6_cg",),
}


def scale_sweep(sweep: Sweep, *, duration: float = 1.0, replicas: int = 1) -> Sweep:
    """A copy of ``sweep`` with run durations times ``duration`` and replicas times ``replicas``.

    The Welch segment is kept (same frequency resolution) unless it would exceed half the run.
    """
    if not (duration > 0 and np.isfinite(duration)):
        raise ParameterError(f"the duration scale must be a positive number, got {duration}")
    run = dict(sweep.run, duration=sweep.run["duration"] * duration)
    output = dict(sweep.output, segment=min(sweep.output["segment"], run["duration"] / 2))
    return dataclasses.replace(sweep, run=run, output=output, replicas=sweep.replicas * int(replicas))


# ----------------------------------------------------------------------------- small analyses
def crossing_point(x, y, level) -> float:
    """First ``x`` where ``y`` (sampled at increasing ``x``) crosses ``level`` upwards (linear interpolation); NaN if never."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    above = np.flatnonzero((y[:-1] < level) & (y[1:] >= level))
    if not len(above):
        return float("nan")
    i = above[0]
    return float(x[i] + (level - y[i]) * (x[i + 1] - x[i]) / (y[i + 1] - y[i]))


def power_law_fit(x, y) -> tuple[float, float, float]:
    """Least-squares fit ``log y = a + b log x``: returns ``(b, standard error of b, exp(a))``; NaN with < 3 points."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y) & (x > 0) & (y > 0)
    if ok.sum() < 3:
        return float("nan"), float("nan"), float("nan")
    lx, ly = np.log(x[ok]), np.log(y[ok])
    (b, a), cov = np.polyfit(lx, ly, 1, cov=True)
    return float(b), float(np.sqrt(cov[0, 0])), float(np.exp(a))


def _by_point(table: pd.DataFrame, keys, columns) -> pd.DataFrame:
    """Mean and standard error over replicas of ``columns`` for each point ``keys``."""
    ok = table[table["status"] == "ok"]
    groups = ok.groupby(list(keys), sort=True)
    out = groups[list(columns)].mean()
    err = groups[list(columns)].std(ddof=1).fillna(0.0) / np.sqrt(groups.size().to_numpy()[:, None])
    out = out.join(err.add_suffix("_err")).join(groups.size().rename("n"))
    return out.reset_index()


def _mean_spectrum(table, spectrum, mask) -> tuple[np.ndarray, np.ndarray]:
    ids = table.loc[mask & (table["status"] == "ok"), "task_id"]
    parts = spectrum[spectrum["task_id"].isin(ids)]
    mean = parts.groupby("frequency", sort=True)["psd"].mean()
    return mean.index.to_numpy(), mean.to_numpy()


def _fmt(v, digits=3) -> str:
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "--"
    if isinstance(v, (int, np.integer)):
        return str(v)
    return f"{v:.{digits}g}"


def _md_table(rows: list[dict]) -> str:
    head = list(rows[0])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(_fmt(r[h]) if not isinstance(r[h], str) else r[h] for h in head) + " |" for r in rows]
    return "\n".join(lines)


def _figure(nrows, ncols, size):
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, axes


def _save(fig, path: Path) -> None:
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))


def _log_axes(ax, values, *, x=False) -> None:
    """Log scale when some values are positive, else a note that nothing was found (no crash)."""
    values = np.asarray(values, dtype=float)
    if np.any(np.isfinite(values) & (values > 0)):
        ax.set_yscale("log")
        if x:
            ax.set_xscale("log")
    else:
        ax.text(0.5, 0.5, "no spectral peak found\n(runs too short or no oscillation)", transform=ax.transAxes,
                ha="center", va="center", color="0.4")


def _colors(name, n):
    from matplotlib import colormaps

    return colormaps[name](np.linspace(0.35, 1.0, max(n, 1)))


# ----------------------------------------------------------------------------- figures
def _fig2(res, outdir: Path) -> str:
    table, curves = res["fig2"].table, res["fig2"].curves
    fig, axes = _figure(3, 2, (11, 8))
    rows = []
    for i, (_, row) in enumerate(table.sort_values("D", ascending=False).iterrows()):
        ts = curves["timeseries"][curves["timeseries"]["task_id"] == row["task_id"]]
        ax = axes[i, 0]
        band = 1 / np.sqrt(row["N"])
        ax.axhspan(-band, band, color="0.85")
        ax.plot(ts["t"], ts["M_perp"], color="tab:red", lw=0.7, label=r"$M_\perp$")
        ax.plot(ts["t"], ts["M_par"], color="k", lw=0.7, label=r"$M_\parallel$")
        ax.set(ylim=(-1.05, 1.05), ylabel="polarization", title=f"D = {row['D']:g}")
        ax.legend(loc="upper right", fontsize=8)
        modes = curves["modes"][curves["modes"]["task_id"] == row["task_id"]]
        ax = axes[i, 1]
        colors = np.where(modes["kind"] == "transverse", "gold", "tab:blue")
        ax.bar(modes["index"], modes["polarity_ms"], color=colors, width=0.8)
        ax.axhline(1 / (2 * row["N"]), color="k", ls="--", lw=1)
        ax.set(yscale="log", ylabel=r"$\langle (a^n_k)^2 \rangle$", title="yellow: transverse, blue: longitudinal")
        rows.append({"D": row["D"], "regime": row["regime"], "rms M_perp": row["rms_M_perp"],
                     "<abs(M_perp)>": row["mean_abs_M_perp"], "rms M_par": row["rms_M_par"], "<a_1^2>": row["a1_ms"],
                     "reversals": int(row["n_reversals"]), "f_peak": row["peak_frequency"]})
    axes[-1, 0].set_xlabel("time (gamma/k)")
    axes[-1, 1].set_xlabel("mode index k")
    _save(fig, outdir / "fig2.png")
    pi_ratio = table["Pi_over_omega2"].iloc[0]
    return ("![Fig. 2](fig2.png)\n\n" + _md_table(rows[::-1]) + "\n\n"
            f"Paper: at Pi/omega_1^2 = {pi_ratio:g}, D = 0 is *frozen-polarized* (|M_perp| large and constant, "
            "M_par small), while D = 1e-3 and 6e-3 oscillate along the lowest mode, whose squared projection "
            "stands far above equipartition 1/(2N) (dashed) while the rest of the spectrum stays flat.\n")


def _fig3(res, outdir: Path) -> str:
    pis, noise, onset, size = (res[k] for k in ("fig3_pi", "fig3_noise", "fig3_onset", "fig3_size"))
    t = pis.table
    omega2 = float(t["omega2"].iloc[0])
    n = int(t["N"].iloc[0])
    fig, axes = _figure(2, 4, (19, 8.5))
    # (a) spectra vs Pi at D = 1e-3
    ax = axes[0, 0]
    pi_values = sorted(t["Pi_over_omega2"].unique())
    for c, p in zip(_colors("Greens", len(pi_values)), pi_values):
        f, s = _mean_spectrum(t, pis.curves["spectrum"], (t["Pi_over_omega2"] == p) & np.isclose(t["D"], 1e-3))
        shown = (f > 0) & (f <= 0.02)
        ax.loglog(f[shown], s[shown], color=c, lw=1)
    ax.set(xlabel="f (k/gamma)", ylabel=r"PSD of $M_\perp$", title=r"(a) D = 1e-3, "
           r"$\Pi/\omega_1^2$ = " f"{pi_values[0]:g} ... {pi_values[-1]:g}")
    # (b) spectra vs D at Pi = 2 omega_1^2
    ax = axes[1, 0]
    tn = noise.table
    for c, d in zip(_colors("Blues", tn["D"].nunique()), sorted(tn["D"].unique())):
        f, s = _mean_spectrum(tn, noise.curves["spectrum"], tn["D"] == d)
        shown = (f > 0) & (f <= 0.02)
        ax.loglog(f[shown], s[shown], color=c, lw=1, label=f"D = {d:g}")
    ax.legend(fontsize=7)
    ax.set(xlabel="f (k/gamma)", ylabel=r"PSD of $M_\perp$", title=r"(b) $\Pi/\omega_1^2$ = 2")
    # (c) rms M_perp vs Pi, (d) peak frequency vs Pi
    stats = _by_point(t, ["D", "Pi_over_omega2"], ["rms_M_perp", "peak_frequency", "peak_width"])
    d_values = sorted(t["D"].unique())
    rows = []
    for c, d in zip(_colors("Blues", len(d_values)), d_values):
        s = stats[np.isclose(stats["D"], d)]
        pic = 2 * (omega2 + d) / omega2
        axes[0, 1].errorbar(s["Pi_over_omega2"], s["rms_M_perp"], s["rms_M_perp_err"], color=c, marker="o", ms=3,
                            label=f"D = {d:g}")
        axes[0, 1].axvline(pic, color=c, lw=0.8)
        axes[1, 1].plot(s["Pi_over_omega2"], s["peak_frequency"], "o-", color=c, ms=3)
        axes[1, 1].fill_between(s["Pi_over_omega2"], s["peak_frequency"] - s["peak_width"],
                                s["peak_frequency"] + s["peak_width"], color=c, alpha=0.2)
        level = 1 / np.sqrt(2 * n)
        mid = 0.5 * (level + s["rms_M_perp"].max())
        rows.append({"D": d, "Pi_c/omega_1^2 = 2(1 + D/omega_1^2)": pic,
                     "Pi/omega_1^2 at half rise of rms M_perp": crossing_point(s["Pi_over_omega2"], s["rms_M_perp"], mid),
                     "rms M_perp at largest Pi": s["rms_M_perp"].iloc[-1]})
    axes[0, 1].axhline(1 / np.sqrt(2 * n), color="k", ls="--", lw=1)
    axes[0, 1].legend(fontsize=7)
    axes[0, 1].set(xlabel=r"$\Pi/\omega_1^2$", ylabel=r"$\sqrt{\langle M_\perp^2\rangle}$", title="(c) N = 24")
    axes[1, 1].set(xlabel=r"$\Pi/\omega_1^2$", ylabel="peak frequency (k/gamma)",
                   title="(d) largest peak of the spectrum, band = Gaussian width")
    _log_axes(axes[1, 1], stats["peak_frequency"])
    # onset frequency vs D (inset of d)
    so = _by_point(onset.table, ["D"], ["peak_frequency"])
    slope, slope_err, _ = power_law_fit(so["D"], so["peak_frequency"])
    inset = axes[0, 3]
    inset.errorbar(so["D"], so["peak_frequency"], so["peak_frequency_err"], fmt="o", color="tab:blue", ms=4,
                   label="ladder N = 24")
    dd = np.geomspace(so["D"].min(), so["D"].max(), 20)
    inset.loglog(dd, np.sqrt(omega2 * dd) / (2 * np.pi), "k--", lw=1, label=r"$\omega_1\sqrt{D}/2\pi$ (slope 1/2)")
    inset.loglog(dd, np.sqrt(omega2 * dd[-1]) / (2 * np.pi) * (dd / dd[-1]) ** (1 / 3), color="0.5", ls="--", lw=1,
                 label="slope 1/3")
    inset.legend(fontsize=7)
    inset.set(xlabel="D", ylabel="peak frequency (k/gamma)", title=r"(d, inset) $f^\star_{osc}$ at "
              r"$\Pi = \Pi_c + 0.5\,\omega_1^2$")
    axes[1, 3].set_axis_off()
    # (e, f) size series
    ts = size.table
    ss = _by_point(ts, ["N", "Pi_over_omega2"], ["rms_M_perp", "peak_frequency", "peak_width"])
    size_rows = []
    for c, nn in zip(_colors("Purples", ts["N"].nunique()), sorted(ts["N"].unique())):
        s = ss[ss["N"] == nn]
        axes[0, 2].plot(s["Pi_over_omega2"], s["rms_M_perp"], "o-", color=c, ms=3, label=f"N = {nn}")
        axes[1, 2].plot(s["Pi_over_omega2"], s["peak_frequency"], "o-", color=c, ms=3)
        slope_at = np.gradient(s["rms_M_perp"].to_numpy(), s["Pi_over_omega2"].to_numpy())
        size_rows.append({"N": int(nn), "W x L": f"{int(ts.loc[ts['N'] == nn, 'width'].iloc[0])} x "
                          f"{int(ts.loc[ts['N'] == nn, 'length'].iloc[0])}",
                          "max d rms/d(Pi/omega_1^2)": float(np.max(slope_at)),
                          "f_peak at largest Pi": s["peak_frequency"].iloc[-1]})
    pic_size = 2 * (omega2 + 1e-3) / omega2
    for ax in axes[:, 2]:
        ax.axvline(pic_size, color="k", lw=1)
    axes[0, 2].legend(fontsize=7)
    axes[0, 2].set(xlabel=r"$\Pi/\omega_1^2$", ylabel=r"$\sqrt{\langle M_\perp^2\rangle}$", title="(e) D = 1e-3")
    axes[1, 2].set(xlabel=r"$\Pi/\omega_1^2$", ylabel="peak frequency (k/gamma)", title="(f) D = 1e-3")
    _save(fig, outdir / "fig3.png")
    onset_rows = [{"D": r["D"], "f*_osc measured": r["peak_frequency"], "+-": r["peak_frequency_err"],
                   "omega_1 sqrt(D)/(2 pi)": np.sqrt(omega2 * r["D"]) / (2 * np.pi)} for _, r in so.iterrows()]
    return ("![Fig. 3](fig3.png)\n\n"
            "**Threshold.** Paper: the transition of sqrt(<M_perp^2>) from the random level 1/sqrt(2N) "
            "(dashed) is centred near Pi_c = 2 (omega_1^2 + D) (vertical lines) for not too large noise, "
            "sharper for smaller D, and saturates close to 1 at low noise.\n\n" + _md_table(rows) + "\n\n"
            f"**Onset frequency** (inset of d; f*_osc = peak frequency at Pi = Pi_c + "
            f"{((onset.table['Pi'] - onset.table['Pi_c']) / onset.table['omega2']).iloc[0]:.3g} omega_1^2). Paper: slope 1/2 "
            f"(dashed black; gray: 1/3). Measured exponent: **{_fmt(slope)} +- {_fmt(slope_err, 2)}**.\n\n"
            + _md_table(onset_rows) + "\n\n"
            "**Size series** (e, f; stiffness rescaled to keep omega_1^2). Paper: the onset sharpens with N, "
            "the oscillation frequency is essentially independent of N.\n\n" + _md_table(size_rows) + "\n")


def _fig4_5(res, outdir: Path) -> str:
    rail, rnoise = res["fig4_5_rail"], res["fig4_5_rail_noise"]
    t = rail.table
    fig, axes = _figure(2, 3, (15, 8.5))
    # Fig. 4c: spectra vs Pi at D = 0.1 (shifted)
    ax = axes[0, 0]
    for k, (c, p) in enumerate(zip(_colors("Greens", 5), [1.0, 2.0, 3.0, 4.0, 5.0])):
        f, s = _mean_spectrum(t, rail.curves["spectrum"], np.isclose(t["Pi"], p) & np.isclose(t["D"], 0.1))
        if len(f):
            ax.loglog(f[1:], s[1:] * 10.0 ** k, color=c, lw=1, label=f"Pi = {p:g}")
    ax.legend(fontsize=7)
    ax.set(xlabel="f (k/gamma)", ylabel="PSD of m (shifted)", title="(4c) D = 0.1")
    # Fig. 4d: spectra vs D at Pi = 5 and the peak frequency
    tn = rnoise.table
    ax = axes[1, 0]
    d_values = sorted(tn["D"].unique())
    for k, (c, d) in enumerate(zip(_colors("Blues", len(d_values)), d_values)):
        f, s = _mean_spectrum(tn, rnoise.curves["spectrum"], np.isclose(tn["D"], d))
        ax.loglog(f[1:], s[1:] * 10.0 ** k, color=c, lw=1)
    ax.set(xlabel="f (k/gamma)", ylabel="PSD of m (shifted)", title="(4d) Pi = 5, D = 1e-4 ... 1")
    sn = _by_point(tn, ["D"], ["peak_frequency"])
    slope, slope_err, _ = power_law_fit(sn["D"], sn["peak_frequency"])
    ax = axes[1, 1]
    ax.errorbar(sn["D"], sn["peak_frequency"], sn["peak_frequency_err"], fmt="o", color="tab:blue")
    good = np.isfinite(sn["peak_frequency"]).to_numpy()
    if good.any():
        dd = np.geomspace(sn["D"].min(), sn["D"].max(), 20)
        d0 = float(np.exp(np.mean(np.log(sn.loc[good, "D"]))))
        f0 = float(np.exp(np.mean(np.log(sn.loc[good, "peak_frequency"]))))
        ax.loglog(dd, f0 * (dd / d0) ** (1 / 3), "k--", lw=1, label="slope 1/3")
        ax.loglog(dd, f0 * (dd / d0) ** 0.5, color="0.5", ls="--", lw=1, label="slope 1/2")
        if np.isfinite(slope):
            ax.loglog(dd, f0 * (dd / d0) ** slope, color="tab:blue", lw=1, label=f"fit: slope {slope:.2f}")
        ax.legend(fontsize=7)
    ax.set(xlabel="D", ylabel="peak frequency", title="(4d) peak frequency, Pi = 5")
    _log_axes(ax, sn["peak_frequency"], x=True)
    # Fig. 5b, d: theta densities at Pi = 0.9 and 2 vs the weak-noise prediction
    dens = rail.curves["density"]
    dens_rows = []
    for ax, p in ((axes[0, 1], 0.9), (axes[0, 2], 2.0)):
        d_all = sorted(t["D"].unique())
        for c, d in zip(_colors("Blues", len(d_all)), d_all):
            ids = t.loc[np.isclose(t["Pi"], p) & np.isclose(t["D"], d) & (t["status"] == "ok"), "task_id"]
            mean = dens[dens["task_id"].isin(ids)].groupby("theta", sort=True)["density"].mean()
            ax.plot(mean.index, mean.to_numpy(), color=c, lw=1, label=f"D = {d:g}")
            pred = theory.rail_density(mean.index.to_numpy(), p)
            width = 2 * np.pi / len(mean)
            dens_rows.append({"Pi": p, "D": d, "L1 distance to prediction": float(np.sum(np.abs(mean - pred)) * width)})
        th = np.linspace(-np.pi, np.pi, 721)
        ax.plot(th, theory.rail_density(th, p), "k", lw=1.5, label="weak-noise prediction")
        ax.set(xlabel="theta (rad)", ylabel="p(theta)", title=f"(5{'b' if p < 1 else 'd'}) Pi = {p:g}")
        ax.legend(fontsize=7)
    # Fig. 5f: sqrt(<m^2>) vs Pi
    ax = axes[1, 2]
    sm = _by_point(t, ["D", "Pi"], ["rms_m"])
    for c, d in zip(_colors("Blues", t["D"].nunique()), sorted(t["D"].unique())):
        s = sm[np.isclose(sm["D"], d)]
        ax.errorbar(s["Pi"], s["rms_m"], s["rms_m_err"], fmt="o", color=c, ms=4, label=f"D = {d:g}")
    pp = np.linspace(0.0, t["Pi"].max(), 41)  # each point integrates the deterministic orbit (slow)
    ax.plot(pp, [np.sqrt(theory.rail_mean_m2(p)) for p in pp], "k", lw=1.5)
    ax.axhline(1 / np.sqrt(2), color="k", ls="--", lw=1)
    ax.legend(fontsize=7)
    ax.set(xlabel="Pi (omega_1^2 = 1)", ylabel=r"$\sqrt{\langle m^2\rangle}$", title="(5f)")
    _save(fig, outdir / "fig4_5.png")
    low = sm[np.isclose(sm["D"], sm["D"].min())]
    m_rows = [{"Pi": r["Pi"], "rms m (D = " + _fmt(r["D"]) + ")": r["rms_m"], "+-": r["rms_m_err"],
               "weak-noise prediction": np.sqrt(theory.rail_mean_m2(r["Pi"]))} for _, r in low.iterrows()]
    return ("![Fig. 4-5](fig4_5.png)\n\n"
            f"**Peak frequency vs D** at Pi = 5: paper D^(1/3); measured exponent **{_fmt(slope)} +- "
            f"{_fmt(slope_err, 2)}** (fit over the D with a peak).\n\n"
            "**Weak-noise densities** (eq:pred_density_theta below, eq:pred_1/2/pred_current above): the "
            "distance to the prediction should shrink as D decreases.\n\n" + _md_table(dens_rows) + "\n\n"
            "**sqrt(<m^2>) vs Pi** at the weakest noise against the weak-noise prediction (paper Fig. 5f):\n\n"
            + _md_table(m_rows) + "\n")


def _fig6(res, outdir: Path) -> str:
    cg = res["fig6_cg"]
    t = cg.table[cg.table["status"] == "ok"]
    fig, axes = _figure(2, 2, (11, 8.5))
    ax = axes[0, 0]
    d_lc = 0.1
    sel = t[np.isclose(t["D"], d_lc)].sort_values("distance")
    for c, (_, row) in zip(_colors("Greens", len(sel)), sel.iterrows()):
        ts = cg.curves["timeseries"][cg.curves["timeseries"]["task_id"] == row["task_id"]]
        ax.plot(ts["m"], ts["u"], color=c, lw=1, label=f"{row['distance']:g}")
    ax.plot([0], [0], "ko")
    ax.legend(fontsize=6, title=r"$(\Pi-\Pi_c)/\omega_1^2$", title_fontsize=7)
    ax.set(xlabel="m", ylabel="u", title=f"(a) limit cycles, D = {d_lc:g}")
    ax = axes[0, 1]
    rows = []
    for c, d in zip(_colors("Blues", t["D"].nunique()), sorted(t["D"].unique())):
        s = t[np.isclose(t["D"], d)].sort_values("distance")
        ax.loglog(s["distance"], s["amplitude"], "o", color=c, label=f"D = {d:g}")
        xx = np.geomspace(s["distance"].min(), s["distance"].max(), 50)
        ax.loglog(xx, [theory.normal_form(2 * (1 + d) + x, d).amplitude for x in xx], color=c, lw=1)
        slope, err, _ = power_law_fit(s["distance"].iloc[:3], s["amplitude"].iloc[:3])
        first = s.iloc[0]
        nf = theory.normal_form(first["Pi"], d)
        paper = theory.paper_normal_form(first["Pi"], d)
        rows.append({"D": d, "amplitude exponent (3 smallest distances)": slope, "+-": err,
                     "amplitude / normal form at smallest distance": first["amplitude"] / nf.amplitude,
                     "amplitude / paper's eq. at smallest distance": first["amplitude"] / paper.amplitude,
                     "omega_osc / sqrt(D omega_1^2) there": first["omega_osc"] / np.sqrt(d)})
    ax.legend(fontsize=7)
    ax.set(xlabel=r"$(\Pi-\Pi_c)/\omega_1^2$", ylabel="amplitude of m",
           title="(b, e) markers: integration; lines: corrected normal form")
    ax = axes[1, 0]
    s = sel
    xx = np.linspace(0, s["distance"].max(), 100)[1:]
    ax.plot(s["distance"], s["amplitude"], "o", color="tab:red", label="integration of eq:toy_model_1mode")
    ax.plot(xx, [theory.normal_form(2 * (1 + d_lc) + x, d_lc).amplitude for x in xx], "k", label="normal form (theory.normal_form)")
    ax.plot(xx, [theory.paper_normal_form(2 * (1 + d_lc) + x, d_lc).amplitude for x in xx], "k:",
            label="paper eq:AmplitudeEquationR_cg1mode_main (2R)")
    ax.axvline(np.sqrt(d_lc), color="0.5", ls="--", lw=1, label=r"$\Pi-\Pi_c = \Omega$ (validity of the expansion)")
    ax.legend(fontsize=7)
    ax.set(xlabel=r"$(\Pi-\Pi_c)/\omega_1^2$", ylabel="amplitude of m", title=f"(d) D = {d_lc:g}")
    ax = axes[1, 1]
    ax.plot(s["distance"], s["omega_osc"], "o", color="tab:red", label="integration")
    ax.plot(xx, [theory.normal_form(2 * (1 + d_lc) + x, d_lc).frequency for x in xx], "k", label="normal form")
    ax.axhline(np.sqrt(d_lc), color="k", ls="--", lw=1, label=r"$\Omega = \sqrt{D\omega_1^2}$")
    ax.legend(fontsize=7)
    ax.set(xlabel=r"$(\Pi-\Pi_c)/\omega_1^2$", ylabel="angular frequency of m", title=f"(f) D = {d_lc:g}")
    _save(fig, outdir / "fig6.png")
    return ("![Fig. 6](fig6.png)\n\n"
            "Paper: supercritical Hopf bifurcation at Pi_c = 2 (omega_1^2 + D): amplitude ~ sqrt(Pi - Pi_c) "
            "(exponent 1/2) close to threshold, frequency -> Omega = sqrt(D omega_1^2) at onset. The normal "
            "form drawn is the corrected one of `modelfit.model.theory.normal_form`; the paper's main-text amplitude "
            "equation (dotted) is shown for comparison (see `theory.paper_normal_form`).\n\n" + _md_table(rows) + "\n")


_DRAW = {"fig2": _fig2, "fig3": _fig3, "fig4_5": _fig4_5, "fig6": _fig6}
_TITLES = {"fig2": "Fig. 2 -- noise-induced oscillation of the ladder",
           "fig3": "Fig. 3 -- transition to collective actuation vs Pi, D and N",
           "fig4_5": "Figs. 4-5 -- particle on a rail",
           "fig6": "Fig. 6 -- coarse-grained Hopf bifurcation"}


def _describe(sweep: Sweep, result, wall: float) -> str:
    grid = "; ".join(f"{k} = " + ", ".join(_fmt(v) for v in vals) for k, vals in sweep.grid.items())
    structure = ", ".join(f"{k} = {v}" for k, v in sweep.structure.items())
    cpu = float(np.nansum(result.table.get("cpu_s", pd.Series(dtype=float))))
    task_wall = float(np.nansum(result.table.get("wall_s", pd.Series(dtype=float))))
    return (f"- `{sweep.name}` ({sweep.model}; {structure}): {grid}; {sweep.replicas} replica(s), "
            f"dt = {sweep.run['dt']:g}, duration {sweep.run['duration']:g} after a transient of "
            f"{sweep.run['transient']:g} (model time), "
            f"{'RK4 (deterministic)' if sweep.model == 'cg_mode' else sweep.run['integrator']}; seed {sweep.seed}. "
            f"{result.n_tasks} tasks ({result.n_failed} failed); cost: CPU {cpu:.0f} s and wall {task_wall:.0f} s "
            f"summed over tasks (wall > CPU when the cores are shared); this invocation ran {result.n_run} tasks in "
            f"{wall:.0f} s and reused {result.n_skipped}.\n")


def write_report(outdir: str | os.PathLike = "reports/paper", *, full: bool = False, scale: float | None = None,
                 only=None, scheduler: str | None = None, workers: int | None = None, serial: bool = False,
                 progress: bool | None = None, sweeps_dir: str | os.PathLike = SWEEPS_DIR) -> Path:
    """Run the bundled sweeps and write ``OUTDIR/REPORT.md`` with its figures.

    Parameters
    ----------
    outdir : path
    full : bool
        The paper's statistics: durations x :data:`FULL_DURATION`, replicas x :data:`FULL_REPLICAS`.
    scale : float, optional
        Multiply every run duration by this (after ``full``); e.g. 0.2 for a quick look.
    only : list of str, optional
        Names from :data:`FIGURES` (default all).
    scheduler, workers, serial, progress
        As for :func:`modelfit.sweeps.sweep.run_sweep`; one client serves all the sweeps.
    sweeps_dir : path
        Folder of the sweep files.

    Returns
    -------
    Path
        The report file.

    Examples
    --------
    >>> path = write_report("report", only=["fig6"], scale=0.05, serial=True, progress=False)  # a quick look
    >>> path.name, (path.parent / "fig6.png").is_file()
    ('REPORT.md', True)
    """
    outdir = Path(outdir)
    names = list(FIGURES) if not only else list(only)
    for name in names:
        if name not in FIGURES:
            raise ParameterError(f"unknown figure {name!r}; use some of {', '.join(FIGURES)}")
    factor = (FULL_DURATION if full else 1.0) * (1.0 if scale is None else float(scale))
    replicas = FULL_REPLICAS if full else 1
    serial = serial_execution(workers=workers, scheduler=scheduler, serial=serial)
    client = None  # opened on the first sweep that has tasks left to run
    sections = {}
    n_run = n_reused = 0
    start = time.perf_counter()
    try:
        for name in names:
            results, described = {}, []
            for sweep_name in FIGURES[name]:
                sweep = scale_sweep(load_sweep(Path(sweeps_dir) / f"{sweep_name}.toml"), duration=factor,
                                    replicas=replicas)
                run_dir = outdir / "runs" / sweep_name
                pending = [t for t in expand_tasks(sweep) if not (run_dir / "tasks" / f"{t.task_id}.parquet").exists()]
                if pending and not serial and client is None:
                    client = open_client(scheduler=scheduler, workers=workers)
                t0 = time.perf_counter()
                results[sweep_name] = run_sweep(sweep, run_dir, client=client, serial=serial or client is None,
                                                progress=progress)
                n_run += results[sweep_name].n_run
                n_reused += results[sweep_name].n_skipped
                described.append(_describe(sweep, results[sweep_name], time.perf_counter() - t0))
            body = _DRAW[name](results, outdir)
            sections[name] = f"## {_TITLES[name]}\n\n" + "".join(described) + "\n" + body
    finally:
        if client is not None:
            cluster = client.cluster
            client.close()
            if cluster is not None and scheduler is None:
                cluster.close()
    where = "serially" if serial else (f"on {scheduler}" if scheduler else f"on a local cluster ({workers or os.cpu_count()} workers)")
    head = ("# Reproduction of the paper's transition figures\n\n"
            f"Produced by `hexbug report{' --full' if full else ''}{f' --scale {scale:g}' if scale else ''}` "
            f"({where}; {time.perf_counter() - start:.0f} s wall for this invocation, which ran {n_run} tasks and reused "
            f"{n_reused} finished ones; software {software_version()}). Durations x {factor:g} and "
            f"replicas x {replicas} relative to the bundled sweep files in `sweeps/`. Model units: time gamma/k, "
            "frequencies in cycles per unit time (k/gamma); omega_1^2 = 0.012713 for the W = 2, L = 12 ladder "
            f"(prestretch {DEFAULT_PRESTRETCH}). Raw tables: `runs/<sweep>/results.parquet` (one row per task) and "
            "`runs/<sweep>/spectrum.parquet` etc.\n\n"
            "Definitions used below (the paper does not give them): the *half rise* of sqrt(<M_perp^2>) is "
            "where it first crosses the midpoint between the random level 1/sqrt(2N) and its largest value on "
            "the grid (linear interpolation); *f\\*_osc* is the peak frequency at Pi = Pi_c + 0.5 omega_1^2; a "
            "peak is the largest interior maximum of the Welch spectrum standing at least 3x above the spectrum "
            "below it (`hexbug_tracking.spectrum.find_peak`), with the sigma of a Gaussian fitted around it as "
            "its width; the regime label is `hexbug_tracking.spectrum.regime_label`. Error bars are standard "
            "errors over replicas. Shorter runs than the paper's mostly cost low-frequency resolution: at "
            "D <= 1e-4 the oscillation period (~ 2 pi / (omega_1 sqrt(D)) > 5000) is comparable with the "
            "Welch segment, and the weak-noise rail densities need runs much longer than 1/D to equilibrate.\n\n")
    path = outdir / "REPORT.md"
    atomic_write(path, lambda tmp: Path(tmp).write_text(head + "\n".join(sections[k] for k in FIGURES if k in sections)))
    return path
