"""The reduced-model sections of the paper report: the particle on a rail (Figs. 4, 5) and the
coarse-grained lowest mode (Fig. 6) (:mod:`modelfit.sweeps.report`).

Each ``section_*`` function takes the sweep results it needs and the output folder, draws its PNG
and returns a :class:`~modelfit.sweeps.report_common.Section`.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from ..model import theory
from ..model.rail import integrate_coarse_mode
from .estimators import by_point, mean_spectrum, power_law_fit
from .report_common import Claim, Section, colors, figure, fmt, md_table, save

__all__ = ["section_fig4", "section_fig5", "section_fig6", "rail_current_from_density", "linearized_eigenvalues"]


def _rail_tables(res):
    """The rail sweeps at every noise (fig4_5_rail and its weak-noise part) as one table and curves."""
    parts = [res[k] for k in ("fig4_5_rail", "fig4_5_rail_weak") if k in res]
    table = pd.concat([p.table for p in parts], ignore_index=True)
    curves = {name: pd.concat([p.curves[name] for p in parts if name in p.curves], ignore_index=True)
              for name in ("spectrum", "density", "phase_density") if any(name in p.curves for p in parts)}
    return table, curves


# ----------------------------------------------------------------------------- Fig. 4
def section_fig4(res, outdir) -> Section:
    """``fig:sp_rail_simu``: m(t) below and above threshold, spectra vs Pi and D, the D^(1/3) claim."""
    series = res["fig4_rail_series"]
    t, curves = _rail_tables(res)
    rnoise = res["fig4_5_rail_noise"]
    fig, axes = figure(2, 3, (16, 8.5))
    # (a, b) m(t) with theta_0, theta_1
    for ax, p in ((axes[0, 0], 0.9), (axes[0, 1], 5.0)):
        row = series.table[np.isclose(series.table["Pi"], p)].iloc[0]
        ts = series.curves["timeseries"][series.curves["timeseries"]["task_id"] == row["task_id"]]
        ax.plot(ts["t"], ts["m"], color="tab:blue", lw=0.7)
        if p > row["omega2"]:
            th0, th1 = theory.rail_theta0(p), theory.rail_theta1(p)
            for sign in (1, -1):
                ax.axhline(sign * np.cos(th0), color="k", ls="--", lw=1)
                ax.axhline(sign * np.cos(th1), color="tab:blue", ls="--", lw=1)
            ax.set_title(f"(b) Pi = {p:g} > omega_1^2, D = {row['D']:g}; dashed: cos theta_0 = {np.cos(th0):.3f} "
                         f"(black), cos theta_1 = {np.cos(th1):.3f} (blue)", fontsize=8)
        else:
            ax.set_title(f"(a) Pi = {p:g} < omega_1^2, D = {row['D']:g}", fontsize=9)
        ax.set(xlabel="time (gamma/k)", ylabel="m = cos(theta)", ylim=(-1.05, 1.05))
    # (c) spectra vs Pi at D = 0.1, shifted
    ax = axes[1, 0]
    c_rows = []
    for k, (c, p) in enumerate(zip(colors("Greens", 5), [1.0, 2.0, 3.0, 4.0, 5.0])):
        sel = np.isclose(t["Pi"], p) & np.isclose(t["D"], 0.1)
        f, s = mean_spectrum(t, curves["spectrum"], sel)
        if len(f):
            ax.loglog(f[1:], s[1:] * 10.0 ** k, color=c, lw=1, label=f"Pi = {p:g}")
        ok = t[sel & (t["status"] == "ok")]
        c_rows.append({"Pi": p, "hump frequency": ok["hump_frequency"].mean(),
                       "+-": ok["hump_frequency"].std(ddof=1) / np.sqrt(ok["hump_frequency"].count()),
                       "hump prominence": ok["hump_prominence"].mean(), "replicas with a hump":
                       f"{ok['hump_frequency'].count()} of {len(ok)}"})
    ax.legend(fontsize=7)
    ax.set(xlabel="f (k/gamma)", ylabel="PSD of m (shifted)", title="(c) D = 0.1")
    # (d) spectra vs D at Pi = 5 and the hump frequency
    tn = rnoise.table
    ax = axes[1, 1]
    d_values = sorted(tn["D"].unique())
    for k, (c, d) in enumerate(zip(colors("Blues", len(d_values)), d_values)):
        f, s = mean_spectrum(tn, rnoise.curves["spectrum"], np.isclose(tn["D"], d))
        ax.loglog(f[1:], s[1:] * 10.0 ** k, color=c, lw=1)
    ax.set(xlabel="f (k/gamma)", ylabel="PSD of m (shifted)", title="(d) Pi = 5, D = 1e-4 ... 1")
    sn = by_point(tn, ["D"], ["hump_frequency", "dwell_time_mean", "dwell_time_cv"])
    sn["reversal_frequency"] = 0.5 / sn["dwell_time_mean"]
    with_hump = sn[sn["hump_frequency_n"] >= 0.75 * sn["n"]]
    slope, slope_err, _ = power_law_fit(with_hump["D"], with_hump["hump_frequency"], with_hump["hump_frequency_err"])
    strong = with_hump[with_hump["D"] >= 0.1 - 1e-12]
    s_strong, e_strong, _ = power_law_fit(strong["D"], strong["hump_frequency"], strong["hump_frequency_err"])
    j = theory.rail_current(5.0, 1.0)[0]
    ax = axes[1, 2]
    ax.errorbar(with_hump["D"], with_hump["hump_frequency"], with_hump["hump_frequency_err"], fmt="o",
                color="tab:blue", label="hump of the spectrum (find_hump)")
    ax.plot(sn["D"], sn["reversal_frequency"], "s", mfc="none", color="tab:orange",
            label="reversal frequency 1 / (2 <dwell>)")
    dd = np.geomspace(sn["D"].min(), sn["D"].max(), 30)
    ax.plot(dd, 2 * dd * j, "k:", lw=1, label=f"weak noise: 2 D J (J = {j:.2f}, eq:pred_current)")
    if len(with_hump):
        d0, f0 = float(with_hump["D"].iloc[-1]), float(with_hump["hump_frequency"].iloc[-1])
        ax.plot(dd, f0 * (dd / d0) ** (1 / 3), "k--", lw=1, label="slope 1/3")
    ax.set(xscale="log", yscale="log", xlabel="D", ylabel="frequency", ylim=(sn["reversal_frequency"].min() / 3, 1.0),
           title="(d) Pi = 5: hump frequency (6 replicas) and reversal rate")
    ax.legend(fontsize=7)
    axes[0, 2].axis("off")
    save(fig, outdir / "fig4.png")
    local = [{"D from": a["D"], "D to": b["D"],
              "local exponent": np.log(b["hump_frequency"] / a["hump_frequency"]) / np.log(b["D"] / a["D"]),
              "+-": np.hypot(a["hump_frequency_err"] / a["hump_frequency"],
                             b["hump_frequency_err"] / b["hump_frequency"]) / np.log(b["D"] / a["D"])}
             for (_, a), (_, b) in zip(with_hump.iterrows(), with_hump.iloc[1:].iterrows())]
    d_rows = [{"D": r["D"], "hump frequency": r["hump_frequency"], "+-": r["hump_frequency_err"],
               "replicas with a hump": f"{int(r['hump_frequency_n'])} of {int(r['n'])}",
               "reversal frequency": r["reversal_frequency"], "dwell CV": r["dwell_time_cv"],
               "2 D J (weak noise)": 2 * r["D"] * j} for _, r in sn.iterrows()]
    first = with_hump["D"].min() if len(with_hump) else float("nan")
    claims = [
        Claim("fig:sp_rail_simu d (Fig. 4)", "exponent of the peak frequency vs D at Pi = 5",
              "1/3 (D^(1/3), App. A)", f"{fmt(slope)} (D = {fmt(first)} .. 1); {fmt(s_strong)} (D >= 0.1)",
              f"{fmt(slope_err, 2)}; {fmt(e_strong, 2)}",
              "reproduced" if abs(slope - 1 / 3) <= 2 * slope_err else
              ("partly" if abs(s_strong - 1 / 3) <= 2 * e_strong else "differs"),
              "the local exponent falls from ~1/2 to ~1/3 across the range with a hump; at weak noise the "
              "reversal rate tends to 2 D J (exponent 1, eq:pred_current), not D^(1/3)"),
        Claim("fig:sp_rail_simu d", "a peak emerges for large enough noise", "D >~ 1e-2",
              f"hump in >= 3/4 of the replicas from D = {fmt(first)}", "--",
              "reproduced" if 0.003 < first <= 0.011 else "partly", "find_hump on each replica's spectrum"),
        Claim("fig:sp_rail_simu c", "peak frequency nearly independent of Pi, amplitude growing with Pi (D = 0.1)",
              "weak Pi dependence", ", ".join(f"{r['hump frequency']:.3g}" for r in c_rows if r["Pi"] >= 2),
              ", ".join(fmt(r["+-"], 1) for r in c_rows if r["Pi"] >= 2),
              "reproduced" if _weak_pi_dependence(c_rows) else "partly",
              "hump frequency at Pi = 2 ... 5; prominence " + ", ".join(fmt(r["hump prominence"], 2) for r in c_rows)),
    ]
    body = ("![Fig. 4](fig4.png)\n\n"
            "Peak frequency: the centre of the spectral hump (`hexbug_tracking.spectrum.find_hump`: a log-parabola "
            "fitted over the hump of the spectrum smoothed over 0.1 in ln f), on each replica, mean +- s.e. The "
            "long Welch segments (20000) resolve the hump into many noisy bins; the largest bin "
            "(`find_peak`) is a spike on it, which is what the previous report fitted (widths ~7e-5 on a hump "
            "0.02-0.06 wide). The reversal frequency counts the jumps of m between the two sets of fixed points "
            "(hysteresis at half rms m).\n\n" + md_table(d_rows) + "\n\n"
            "Local exponents between neighbouring D (with a hump):\n\n" + md_table(local) + "\n\n"
            f"Weighted power-law fit over the D with a hump: exponent **{fmt(slope)} +- {fmt(slope_err, 2)}**; "
            f"over D >= 0.1 only: {fmt(s_strong)} +- {fmt(e_strong, 2)}. The D^(1/3) of App. A is an argument "
            "for the time spent turning around the edge theta_0; at weak noise the time to diffuse across the set "
            "of marginal fixed points dominates, and the reversal rate tends to the weak-noise flux 4 D J "
            "(two jumps per period: frequency 2 D J), linear in D.\n\n"
            "Spectra vs Pi at D = 0.1 (c):\n\n" + md_table(c_rows) + "\n")
    return Section("Fig. 4 -- particle on a rail: dynamics and spectra (fig:sp_rail_simu)", body, claims)


def _weak_pi_dependence(c_rows) -> bool:
    f = np.array([r["hump frequency"] for r in c_rows if r["Pi"] >= 2], float)
    return bool(np.all(np.isfinite(f)) and len(f) > 1 and f.std() / f.mean() < 0.2)


# ----------------------------------------------------------------------------- Fig. 5
def rail_current_from_density(theta, density, pi, noise, *, omega1_sq=1.0):
    """Probability current in the set of marginal fixed points from a measured density (``eq:current``).

    ``j = D [Pi s c / g^2 p - w / g d/dtheta (p / g)]`` with ``g = w - Pi sin^2(theta)``, on the bins
    where ``g > 0``; the density is first folded with its symmetries ``p(theta) = p(-theta) =
    p(pi - theta)``, so the result is given on ``[0, pi/2]``.

    Returns
    -------
    theta : (K,) float array, rad, in [0, pi/2] with ``g > 0``
    j : (K,) float array, 1 / model time
    """
    th = np.asarray(theta, float)
    p = np.asarray(density, float)
    a = np.abs(np.angle(np.exp(1j * th)))
    a = np.minimum(a, np.pi - a)
    edges = np.linspace(0.0, np.pi / 2, len(th) // 4 + 1)
    idx = np.clip(np.searchsorted(edges, a, side="right") - 1, 0, len(edges) - 2)
    folded = np.bincount(idx, p, minlength=len(edges) - 1) / np.maximum(np.bincount(idx, minlength=len(edges) - 1), 1)
    centre = 0.5 * (edges[1:] + edges[:-1])
    g = omega1_sq - pi * np.sin(centre) ** 2
    inside = g > 0.02 * omega1_sq
    x, q, gg = centre[inside], folded[inside], g[inside]
    j = noise * (pi * np.sin(x) * np.cos(x) / gg ** 2 * q - omega1_sq / gg * np.gradient(q / gg, x))
    return x, j


def _orbit(pi, *, omega1_sq=1.0):
    """The deterministic orbit of eq:dotvth from the edge theta_0 to the other set of fixed points."""
    pt = pi / omega1_sq
    th0 = theory.rail_theta0(pi, omega1_sq=omega1_sq)

    def rhs(_t, y):
        f = np.cos(y[1]) - y[0]
        return [f, -pt * np.sin(y[1]) * f]

    sol = solve_ivp(rhs, (0.0, 200.0), [np.cos(th0), th0 + 1e-4], method="DOP853", rtol=1e-10, atol=1e-12,
                    max_step=0.05)
    return sol.y[0], sol.y[1]


def section_fig5(res, outdir) -> Section:
    """``fig:sp_rail_weaknoise``: phase-space density, theta densities, the current and sqrt(<m^2>)."""
    t, curves = _rail_tables(res)
    fig, axes = figure(3, 2, (12, 13))
    # (a, c) the phase-space density at the weakest noise, the vector field, fixed points, orbit
    d_min = float(t["D"].min())
    pdens = curves.get("phase_density")
    for ax, p, label in ((axes[0, 0], 0.9, "a"), (axes[1, 0], 2.0, "c")):
        ids = t.loc[np.isclose(t["Pi"], p) & np.isclose(t["D"], d_min) & (t["status"] == "ok"), "task_id"]
        if pdens is not None and len(ids):
            grid = pdens[pdens["task_id"].isin(ids)].groupby(["v", "theta"], sort=True)["density"].mean().unstack()
            ax.pcolormesh(grid.columns.to_numpy(), grid.index.to_numpy(), np.log10(grid.to_numpy() + 1e-4),
                          cmap="Blues", shading="nearest", vmin=-4)
        th = np.linspace(-np.pi, np.pi, 721)
        stable = p * np.sin(th) ** 2 <= 1.0
        ax.plot(np.where(stable, th, np.nan), np.cos(th), "k-", lw=1.5)
        ax.plot(np.where(~stable, th, np.nan), np.cos(th), "k--", lw=1.2)
        vv, tt = np.meshgrid(np.linspace(-1, 1, 13), np.linspace(-np.pi, np.pi, 25), indexing="ij")
        dv = np.cos(tt) - vv
        dth = -p * np.sin(tt) * dv
        norm = np.hypot(dv, dth) + 1e-12
        ax.quiver(tt, vv, dth / norm, dv / norm, color="0.4", scale=40, width=0.003)
        if p > 1:  # the orbit and its images under theta -> -theta and (theta, v) -> (pi - theta, -v)
            v_o, th_o = _orbit(p)
            for th_img, v_img in ((th_o, v_o), (-th_o, v_o), (np.pi - th_o, -v_o), (th_o - np.pi, -v_o)):
                ax.plot(th_img, v_img, color="tab:blue", lw=1.2)
        ax.set(xlabel="theta (rad)", ylabel="v = omega_1^2 u / Pi", xlim=(-np.pi, np.pi), ylim=(-1.05, 1.05),
               title=f"({label}) Pi = {p:g}, D = {d_min:g}: log10 density; fixed points\n(solid: stable), "
                     + ("orbit from theta_0 (blue), vector field" if p > 1 else "vector field"))
    # (b, d) theta densities vs the weak-noise prediction
    dens = curves["density"]
    dens_rows = []
    for ax, p, label in ((axes[0, 1], 0.9, "b"), (axes[1, 1], 2.0, "d")):
        d_all = sorted(t["D"].unique())
        for c, d in zip(colors("Blues", len(d_all)), d_all):
            ids = t.loc[np.isclose(t["Pi"], p) & np.isclose(t["D"], d) & (t["status"] == "ok"), "task_id"]
            mean = dens[dens["task_id"].isin(ids)].groupby("theta", sort=True)["density"].mean()
            ax.plot(mean.index, mean.to_numpy(), color=c, lw=1, label=f"D = {d:g}")
            pred = theory.rail_density(mean.index.to_numpy(), p)
            dens_rows.append({"Pi": p, "D": d, "L1 distance to prediction":
                              float(np.sum(np.abs(mean - pred)) * 2 * np.pi / len(mean))})
        th = np.linspace(-np.pi, np.pi, 721)
        ax.plot(th, theory.rail_density(th, p), "k", lw=1.5, label="weak-noise prediction")
        if p > 1:
            ax.axvline(theory.rail_theta0(p), color="k", ls="--", lw=1)
            ax.axvline(theory.rail_theta1(p), color="tab:blue", ls="--", lw=1)
        ax.set(xlabel="theta (rad)", ylabel="p(theta)", title=f"({label}) Pi = {p:g}")
        ax.legend(fontsize=7)
    # (e) the current at Pi = 2 from the measured densities (eq:current)
    ax = axes[2, 0]
    j_pred, _ = theory.rail_current(2.0, 1.0)
    th0, th1 = theory.rail_theta0(2.0), theory.rail_theta1(2.0)
    cur_rows = []
    for c, d in zip(colors("Blues", t["D"].nunique()), sorted(t["D"].unique())):
        ids = t.loc[np.isclose(t["Pi"], 2.0) & np.isclose(t["D"], d) & (t["status"] == "ok"), "task_id"]
        mean = dens[dens["task_id"].isin(ids)].groupby("theta", sort=True)["density"].mean()
        x, j = rail_current_from_density(mean.index.to_numpy(), mean.to_numpy(), 2.0, d)
        ax.plot(x, j / d, color=c, lw=1, label=f"D = {d:g}")
        band = (x > th1 + 0.1 * (th0 - th1)) & (x < th0 - 0.25 * (th0 - th1))
        low = x < 0.8 * th1
        cur_rows.append({"D": d, "j / D on (theta_1, theta_0)": float(np.mean(j[band]) / d) if band.any() else np.nan,
                         "j / D on (0, theta_1)": float(np.mean(j[low]) / d) if low.any() else np.nan,
                         "prediction J": j_pred})
    xx = np.linspace(0, th0, 200)
    ax.plot(xx, np.where(xx > th1, j_pred, 0.0), "k", lw=1.5, label=f"prediction J H(theta - theta_1), J = {j_pred:.2f}")
    ax.set(xlabel="theta (rad)", ylabel="j / D", title="(e) Pi = 2: current from the measured density (eq:current)",
           ylim=(-1, 2.5 * j_pred))
    ax.legend(fontsize=7)
    # (f) sqrt(<m^2>) vs Pi
    ax = axes[2, 1]
    sm = by_point(t, ["D", "Pi"], ["rms_m"])
    for c, d in zip(colors("Blues", t["D"].nunique()), sorted(t["D"].unique())):
        s = sm[np.isclose(sm["D"], d)]
        ax.errorbar(s["Pi"], s["rms_m"], s["rms_m_err"], fmt="o", color=c, ms=4, label=f"D = {d:g}")
    pp = np.linspace(0.0, t["Pi"].max(), 41)
    ax.plot(pp, [np.sqrt(theory.rail_mean_m2(p)) for p in pp], "k", lw=1.5)
    ax.axhline(1 / np.sqrt(2), color="k", ls="--", lw=1)
    ax.legend(fontsize=7)
    ax.set(xlabel="Pi (omega_1^2 = 1)", ylabel=r"$\sqrt{\langle m^2\rangle}$", title="(f)")
    save(fig, outdir / "fig5.png")
    low_d = sm[np.isclose(sm["D"], d_min)]
    m_rows = [{"Pi": r["Pi"], f"rms m (D = {d_min:g})": r["rms_m"], "+-": r["rms_m_err"],
               "weak-noise prediction": np.sqrt(theory.rail_mean_m2(r["Pi"]))} for _, r in low_d.iterrows()]
    dev = [abs(r[f"rms m (D = {d_min:g})"] - r["weak-noise prediction"]) for r in m_rows]
    l1_low = max(r["L1 distance to prediction"] for r in dens_rows if r["D"] == d_min)
    l1_trend = all(min(r["L1 distance to prediction"] for r in dens_rows if r["Pi"] == p and r["D"] == d_min)
                   <= min(r["L1 distance to prediction"] for r in dens_rows if r["Pi"] == p) + 1e-12 for p in (0.9, 2.0))
    weakest = cur_rows[0]
    claims = [
        Claim("fig:sp_rail_weaknoise b, d (Fig. 5)", "theta density vs eq:pred_density_theta / eq:pred_1-2 at weak "
              "noise", "match for small D", f"L1 distance {l1_low:.3f} at D = {d_min:g}", "--",
              "reproduced" if l1_low < 0.1 and l1_trend else "partly",
              "L1 distance over one turn, smallest at the smallest D" if l1_trend else
              "the distance does not shrink monotonically with D"),
        Claim("fig:sp_rail_weaknoise e", "current on (theta_1, theta_0) at Pi = 2", f"D J, J = {j_pred:.2f}",
              f"j/D = {fmt(weakest['j / D on (theta_1, theta_0)'])} at D = {weakest['D']:g}", "--",
              "reproduced" if abs(weakest["j / D on (theta_1, theta_0)"] / j_pred - 1) < 0.25 else "partly",
              "eq:current applied to the measured density, as in the paper"),
        Claim("fig:sp_rail_weaknoise f", "sqrt(<m^2>) vs Pi at weak noise", "weak-noise prediction",
              f"max deviation {max(dev):.3f} at D = {d_min:g}", fmt(max(r['+-'] for r in m_rows), 2),
              "reproduced" if max(dev) < 0.03 else "partly", "continuous crossover through Pi = omega_1^2"),
    ]
    body = ("![Fig. 5](fig5.png)\n\n"
            "(a, c): the (v, theta) density of the weakest-noise runs (`fig4_5_rail_weak.toml`, 2 x 1e6 time units) "
            "with the fixed points v = cos(theta) (solid where stable, Pi sin^2 theta < omega_1^2; dashed "
            "unstable), the direction of the vector field of eq:dotvth (arrows) and, above threshold, the "
            "deterministic orbit from the edge theta_0 to the other set of fixed points, landing at pi - theta_1. "
            "(e): the current in the set of fixed points from eq:current applied to the measured density, as the "
            "paper does.\n\n"
            "**Weak-noise densities** (b, d): the distance to the prediction should shrink as D decreases.\n\n"
            + md_table(dens_rows) + "\n\n**Current** (e, Pi = 2):\n\n" + md_table(cur_rows) + "\n\n"
            "**sqrt(<m^2>) vs Pi** (f) at the weakest noise against the weak-noise prediction:\n\n"
            + md_table(m_rows) + "\n")
    return Section("Fig. 5 -- particle on a rail: the weak-noise limit (fig:sp_rail_weaknoise)", body, claims)


# ----------------------------------------------------------------------------- Fig. 6
def linearized_eigenvalues(pi, noise, *, omega1_sq=1.0, amplitude=1e-9, n_samples=200):
    """Eigenvalues of ``eq:toy_model_1mode`` linearized at u = m = 0, measured on integrated trajectories.

    Two tiny trajectories (starting at ``u = amplitude`` and at ``m = amplitude``) are integrated by
    :func:`~modelfit.model.rail.integrate_coarse_mode` over 5 times the fastest time scale (they grow
    at most e^5-fold: still linear); the propagator over one sampling interval is the least-squares
    map between consecutive states, and its eigenvalues ``mu`` give ``lambda = log(mu) / interval``.
    The time scale only sizes the run: the result does not depend on ``eq:eigenvalue_problem``,
    which it tests.

    Returns
    -------
    (2,) complex array, sorted by imaginary then real part.
    """
    rate = max(float(np.max(np.abs(theory.eigenvalues(pi, noise, omega1_sq=omega1_sq)))), 1e-6)
    interval = 5.0 / (rate * n_samples)
    states = []
    for u0, m0 in ((amplitude, 0.0), (0.0, amplitude)):
        tr = integrate_coarse_mode(pi, noise, omega1_sq=omega1_sq, t_max=interval * n_samples, dt=interval / 50,
                                   save_every=50, u0=u0, m0=m0)
        states.append(np.column_stack([tr.u, tr.m]))
    before = np.vstack([s[:-1] for s in states])
    after = np.vstack([s[1:] for s in states])
    prop, *_ = np.linalg.lstsq(before, after, rcond=None)
    lam = np.log(np.linalg.eigvals(prop.T).astype(complex)) / interval
    return lam[np.lexsort((lam.real, lam.imag))]


def section_fig6(res, outdir) -> Section:
    """``fig:CG_NICA``: limit cycles, amplitude and frequency vs distance, eigenvalues vs Pi."""
    cg = res["fig6_cg"]
    t = cg.table[cg.table["status"] == "ok"]
    fig, axes = figure(2, 3, (16, 8.5))
    ax = axes[0, 0]
    d_lc = 0.1
    sel = t[np.isclose(t["D"], d_lc)].sort_values("distance")
    for c, (_, row) in zip(colors("Greens", len(sel)), sel.iterrows()):
        ts = cg.curves["timeseries"][cg.curves["timeseries"]["task_id"] == row["task_id"]]
        ax.plot(ts["m"], ts["u"], color=c, lw=1, label=f"{row['distance']:g}")
    ax.plot([0], [0], "ko")
    ax.legend(fontsize=6, title=r"$(\Pi-\Pi_c)/\omega_1^2$", title_fontsize=7)
    ax.set(xlabel="m", ylabel="u", title=f"(a) limit cycles, D = {d_lc:g}")
    ax = axes[0, 1]
    rows = []
    for c, d in zip(colors("Blues", t["D"].nunique()), sorted(t["D"].unique())):
        s = t[np.isclose(t["D"], d)].sort_values("distance")
        ax.loglog(s["distance"], s["amplitude"], "o", color=c, label=f"D = {d:g}")
        xx = np.geomspace(s["distance"].min(), s["distance"].max(), 50)
        ax.loglog(xx, [theory.normal_form(2 * (1 + d) + x, d).amplitude for x in xx], color=c, lw=1)
        near = s[s["distance"] <= 0.05]
        b, be = _exponent_with_correction(near["distance"], near["amplitude"])
        first = s.iloc[0]
        nf = theory.normal_form(first["Pi"], d)
        paper = theory.paper_normal_form(first["Pi"], d)
        rows.append({"D": d, "amplitude exponent (distance <= 0.05, with an O(x) correction)": b, "+-": be,
                     "amplitude / normal form at smallest distance": first["amplitude"] / nf.amplitude,
                     "amplitude / paper's eq. at smallest distance": first["amplitude"] / paper.amplitude,
                     "omega_osc / sqrt(D omega_1^2) there": first["omega_osc"] / np.sqrt(d),
                     "validity Pi - Pi_c << sqrt(D)": f"{first['distance']:g} vs {np.sqrt(d):.3g}"})
    ax.legend(fontsize=7)
    ax.set(xlabel=r"$(\Pi-\Pi_c)/\omega_1^2$", ylabel="amplitude of m",
           title="(b, e) markers: integration; lines: corrected normal form")
    # (c) eigenvalues vs Pi at D = 1e-2
    ax = axes[0, 2]
    d_ev = 1e-2
    pis = np.linspace(0.0, 4.0, 81)
    exact = np.array([theory.eigenvalues(p, d_ev) for p in pis])
    measured = np.array([linearized_eigenvalues(p, d_ev) for p in pis[::4]])
    for k in range(2):
        ax.plot(pis, exact[:, k].real, "k-", lw=1.2)
        ax.plot(pis, exact[:, k].imag, "r-", lw=1.2)
        ax.plot(pis[::4], measured[:, k].real, "ko", mfc="none", ms=4)
        ax.plot(pis[::4], measured[:, k].imag, "ro", mfc="none", ms=4)
    ax.plot(pis, pis / 2 - 1, "k--", lw=1, label=r"D = 0: $\lambda = \Pi/2 - \omega_1^2$")
    pic = 2 * (1 + d_ev)
    ax.axvline(pic, color="0.5", lw=1)
    ax.set(xlabel=r"$\Pi$ ($\omega_1^2 = 1$)", ylabel=r"Re $\lambda$ (black), Im $\lambda$ (red)", ylim=(-1.2, 1.2),
           title="(c) D = 1e-2: eq:eigenvalue_problem (lines),\nlinearized integration (circles)")
    ax.legend(fontsize=7)
    ev_err = float(np.max(np.abs(measured - exact[::4])))
    pi_cross = brentq(lambda p: float(linearized_eigenvalues(p, d_ev).real.max()), 1.5, 3.0, xtol=1e-9)
    im_cross = float(np.abs(linearized_eigenvalues(pi_cross, d_ev).imag).max())
    # (d, f) D = 0.1
    ax = axes[1, 0]
    s = sel
    xx = np.linspace(0, s["distance"].max(), 100)[1:]
    ax.plot(s["distance"], s["amplitude"], "o", color="tab:red", label="integration of eq:toy_model_1mode")
    ax.plot(xx, [theory.normal_form(2 * (1 + d_lc) + x, d_lc).amplitude for x in xx], "k",
            label="normal form (theory.normal_form)")
    ax.plot(xx, [theory.paper_normal_form(2 * (1 + d_lc) + x, d_lc).amplitude for x in xx], "k:",
            label="paper eq:AmplitudeEquationR_cg1mode_main (2R)")
    ax.axvline(np.sqrt(d_lc), color="0.5", ls="--", lw=1, label=r"$\Pi-\Pi_c = \Omega$ (validity of the expansion)")
    ax.legend(fontsize=7)
    ax.set(xlabel=r"$(\Pi-\Pi_c)/\omega_1^2$", ylabel="amplitude of m", title=f"(d) D = {d_lc:g}")
    ax = axes[1, 1]
    ax.loglog(s["distance"], s["amplitude"], "o", color="tab:red")
    ax.loglog(xx, [theory.normal_form(2 * (1 + d_lc) + x, d_lc).amplitude for x in xx], "k")
    ax.axvline(np.sqrt(d_lc), color="0.5", ls="--", lw=1)
    ax.set(xlabel=r"$(\Pi-\Pi_c)/\omega_1^2$", ylabel="amplitude of m", title="(e) log-log of (d)")
    ax = axes[1, 2]
    ax.plot(s["distance"], s["omega_osc"], "o", color="tab:red", label="integration")
    ax.plot(xx, [theory.normal_form(2 * (1 + d_lc) + x, d_lc).frequency for x in xx], "k", label="normal form")
    ax.axhline(np.sqrt(d_lc), color="k", ls="--", lw=1, label=r"$\Omega = \sqrt{D\omega_1^2}$")
    ax.legend(fontsize=7)
    ax.set(xlabel=r"$(\Pi-\Pi_c)/\omega_1^2$", ylabel="angular frequency of m", title=f"(f) D = {d_lc:g}")
    save(fig, outdir / "fig6.png")
    valid = [r for r in rows if r["D"] >= 1e-3]
    exps = [r["amplitude exponent (distance <= 0.05, with an O(x) correction)"] for r in valid]
    errs = [r["+-"] for r in valid]
    ok_exp = all(abs(e - 0.5) <= max(2 * s, 0.01) for e, s in zip(exps, errs))
    paper_ratio = [r["amplitude / paper's eq. at smallest distance"] for r in rows]
    nf_ratio = [r["amplitude / normal form at smallest distance"] for r in valid]
    freq_ratio = [r["omega_osc / sqrt(D omega_1^2) there"] for r in valid]
    claims = [
        Claim("fig:CG_NICA c (Fig. 6)", "Hopf: Re lambda = 0 at Pi_c = 2 (omega_1^2 + D) with Im lambda = "
              "+-sqrt(D omega_1^2)", f"Pi_c = {pic:g}, Im = {np.sqrt(d_ev):.4g}",
              f"Pi_c = {pi_cross:.6g}, Im = {im_cross:.4g}", f"{ev_err:.1e} (max eigenvalue deviation)",
              "reproduced" if abs(pi_cross - pic) < 1e-4 and abs(im_cross / np.sqrt(d_ev) - 1) < 1e-3 else "differs",
              "eigenvalues of the linearized flow measured on integrated trajectories, D = 1e-2"),
        Claim("fig:CG_NICA e", "amplitude ~ (Pi - Pi_c)^(1/2) near threshold (D >= 1e-3)", "1/2",
              ", ".join(fmt(e) for e in exps), ", ".join(fmt(s, 1) for s in errs),
              "reproduced" if ok_exp else "partly",
              "log-log slope of the integrated amplitude over distances <= 0.05, with an O(distance) correction"),
        Claim("fig:CG_NICA d", "amplitude equation eq:AmplitudeEquationR_cg1mode_main", "the paper's normal form",
              f"integration / paper's eq. = {min(paper_ratio):.3g} ... {max(paper_ratio):.3g}; / corrected "
              f"= {min(nf_ratio):.3f} ... {max(nf_ratio):.3f}", "--", "differs",
              "the paper's coefficients are wrong (docs/normal_form.md); the corrected normal form agrees"),
        Claim("fig:CG_NICA f", "frequency -> Omega = sqrt(D omega_1^2) at onset", "1",
              ", ".join(f"{f:.3f}" for f in freq_ratio), "--",
              "reproduced" if all(abs(f - 1) < 0.02 for f in freq_ratio) else "partly",
              "omega_osc / Omega at the smallest distance, D >= 1e-3"),
    ]
    body = ("![Fig. 6](fig6.png)\n\n"
            "Paper: supercritical Hopf bifurcation at Pi_c = 2 (omega_1^2 + D): amplitude ~ sqrt(Pi - Pi_c) "
            "(exponent 1/2) close to threshold, frequency -> Omega = sqrt(D omega_1^2) at onset. The normal "
            "form drawn is the corrected one of `modelfit.model.theory.normal_form`; the paper's main-text "
            "amplitude equation (dotted) is shown for comparison (see `theory.paper_normal_form`). At D = 1e-4 "
            "and 1e-5 the expansion holds only for Pi - Pi_c << sqrt(D) = 0.01, 0.003: all but the smallest "
            "distances lie beyond it, where the amplitude saturates near 1.\n\n" + md_table(rows) + "\n\n"
            f"(c): the largest deviation between the measured and the analytic eigenvalues over Pi = 0 ... 4 is "
            f"{ev_err:.1e}; the measured real part crosses zero at Pi = {pi_cross:.6g} (2 (1 + D) = {pic:g}), "
            f"where |Im lambda| = {im_cross:.5g} (sqrt(D) = {np.sqrt(d_ev):.5g}).\n")
    return Section("Fig. 6 -- coarse-grained Hopf bifurcation (fig:CG_NICA)", body, claims)


def _exponent_with_correction(x, y) -> tuple[float, float]:
    """``log y = a + b log x + c x``: ``(b, its standard error)``; NaN with fewer than 4 points."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y) & (x > 0) & (y > 0)
    if ok.sum() < 4:
        return float("nan"), float("nan")
    design = np.column_stack([np.ones(ok.sum()), np.log(x[ok]), x[ok]])
    coef, *_ = np.linalg.lstsq(design, np.log(y[ok]), rcond=None)
    resid = np.log(y[ok]) - design @ coef
    cov = np.linalg.inv(design.T @ design) * float(resid @ resid) / max(ok.sum() - 3, 1)
    return float(coef[1]), float(np.sqrt(cov[1, 1]))
