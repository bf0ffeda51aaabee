"""Fig. 1 of the paper report (``fig:zero_gravity`` e-j): ladders of width W = 2, 3, 4 whose springs bend.

In the experiment the W = 2 and 3 ladders oscillate (NICA), the W = 4 one is disordered, and the
W = 3 ladder oscillates faster than the W = 2 one; the idealized central-force network cannot show
this, its transverse stiffness does not depend on W. The model counterpart (``sweeps/fig1_width.toml``,
model ``bending_ladder``) gives the springs a flexural rigidity between rings of finite size
(:mod:`hexbug_tracking.bending`), so that omega_1^2 grows with W, and simulates the three widths at
one activity and noise. :func:`section_fig1` draws, per W, the time series of M_perp and M_par
(panels e-g) and the mean squared polarity projections on the network's own normal modes (h-j),
and reports the regime, the frequency and the condensation per W against the experiment.
"""

from __future__ import annotations

import itertools

import numpy as np

from .report_common import Claim, Section, figure, fmt, md_table, save
from .tasks import ladder_omega2

__all__ = ["section_fig1", "threshold_edges", "width_ratio", "BEAM_BOUND_4_3"]

_KIND = {"transverse": "gold", "longitudinal": "tab:blue"}
#: Model time of the time series drawn (the statistics use the whole run).
SHOWN = 15000.0
#: Largest omega_1^2(W = 4) / omega_1^2(W = 3) a ladder of W rows can get from bending: its global bending as a
#: beam has EI = k l^2 W (W^2 - 1) / 12 (rows of axial stiffness k at spacing l), a stiffness per node growing
#: as W^2 - 1; every other part (the prestretch's tension, the springs' own bending, the rungs, a shear
#: compliance in series) grows less with W, so the sum grows at most as (4^2 - 1) / (3^2 - 1).
BEAM_BOUND_4_3 = 15 / 8
#: Prestretch, ring radius (l_eq) and flexural rigidity (k l_eq^3) over which the report looks for this model's
#: largest omega_1^2(W = 4) / omega_1^2(W = 3) (L = 12).
_RATIO_GRID = ((1.001, 1.01, 1.05, 1.1, 1.28), (0.0, 0.2, 0.33, 0.45), (3e-4, 1e-3, 3e-3, 1e-2, 3e-2))


def width_ratio(prestretch: float, ring_radius: float, bending: float, length: int = 12) -> float:
    """``omega_1^2(W = 4) / omega_1^2(W = 3)`` of bending ladders (:func:`hexbug_tracking.Ladder`), L = ``length``.

    Examples
    --------
    >>> round(width_ratio(1.28, 0.33, 0.016), 3), round(width_ratio(1.28, 0.0, 0.0), 3)   # the ideal ladder: 1
    (1.167, 1.0)
    """
    return ladder_omega2(4, length, prestretch, bending, ring_radius) / ladder_omega2(3, length, prestretch, bending,
                                                                                   ring_radius)


def _mean_se(values):
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if len(v) == 0:
        return float("nan"), float("nan"), 0
    return float(v.mean()), float(v.std(ddof=1) / np.sqrt(len(v))) if len(v) > 1 else float("nan"), len(v)


def _width_scan(table):
    """Per (Pi, D) of the scan: regime of each width, f3 - f2, and which observations hold; and the claim."""
    rows, together, faster, regimes_ok = [], [], 0, 0
    for (pi, d), point in table.groupby(["Pi", "D"]):
        by_w = {int(w): g for w, g in point.groupby("width")}
        if not all(w in by_w for w in (2, 3, 4)):
            continue
        label = {w: " / ".join(sorted(by_w[w]["regime"].unique())) for w in (2, 3, 4)}  # "a / b": replicas split
        f2, s2, _ = _mean_se(by_w[2]["peak_frequency"])
        f3, s3, _ = _mean_se(by_w[3]["peak_frequency"])
        err = float(np.hypot(s2, s3))
        up = bool(np.isfinite(err) and f3 - f2 > 2 * err)
        osc = label[2] == label[3] == "oscillating"
        dis = label[4] == "disordered"
        faster += up
        regimes_ok += osc and dis
        if osc and dis and up:
            together.append(f"Pi = {pi:g}, D = {d:g}")
        rows.append({"Pi": pi, "D": d, "Pi / Pi_c (W = 2, 3, 4)": ", ".join(
                         f"{float(by_w[w]['Pi'].iloc[0] / by_w[w]['Pi_c'].iloc[0]):.2f}" for w in (2, 3, 4)),
                     "regime W = 2": label[2], "regime W = 3": label[3], "regime W = 4": label[4],
                     "f3 - f2": f3 - f2, "se": err, "W = 2, 3 oscillate": "yes" if osc else "no",
                     "W = 4 disordered": "yes" if dis else "no", "f3 > f2 (2 se)": "yes" if up else "no"})
    n = len(rows)
    claim = Claim("fig:zero_gravity e-g + f_osc", "(Pi, D) where W = 2, 3 oscillate, W = 4 is disordered and f3 > f2",
                  "the experiment", "; ".join(together) if together else f"none of {n} points", "--",
                  "reproduced" if together else "differs",
                  f"f3 > f2 at {faster} of {n} points, W = 2, 3 oscillating with W = 4 disordered at {regimes_ok}"
                  + ("" if together else ": omega_1^2 grows by x1.17 per width step here, too little to put W = 4 "
                     "far enough below its threshold to be disordered while W = 3 is above its own"))
    return rows, claim


def section_fig1(res, outdir) -> Section:
    """``fig:zero_gravity`` e-j in the model: W = 2, 3, 4 ladders with bending springs, one Pi and D."""
    result = res["fig1_width"]
    table, curves = result.table, result.curves
    widths = sorted(int(w) for w in table["width"].unique())
    fig, axes = figure(len(widths), 2, (12, 2.9 * len(widths)))
    rows = []
    for i, w in enumerate(widths):
        mine = table[table["width"] == w].sort_values("replica")
        first = mine.iloc[0]
        ts = curves["timeseries"][curves["timeseries"]["task_id"] == first["task_id"]]
        ts = ts[ts["t"] <= ts["t"].min() + SHOWN]  # a few tens of periods, readable
        ax = axes[i, 0]
        band = 1 / np.sqrt(first["N"])
        ax.axhspan(-band, band, color="0.85")
        ax.plot(ts["t"], ts["M_perp"], color="tab:red", lw=0.6, label=r"$M_\perp$")
        ax.plot(ts["t"], ts["M_par"], color="k", lw=0.6, label=r"$M_\parallel$")
        ax.set(ylim=(-1.05, 1.05), ylabel=f"W = {w}: polarization",
               title=f"W = {w}: $\\omega_1^2$ = {first['omega2']:.4f}, $\\Pi/\\Pi_c$ = {first['Pi'] / first['Pi_c']:.2f}: "
                     f"{first['regime']}")
        ax.legend(loc="upper right", fontsize=7)
        modes = curves["modes"][curves["modes"]["task_id"].isin(mine["task_id"])]
        power = modes.groupby("index").agg(polarity_ms=("polarity_ms", "mean"), kind=("kind", "first")).reset_index()
        ax = axes[i, 1]
        ax.bar(power["index"], power["polarity_ms"], width=0.8, color=[_KIND.get(k, "0.5") for k in power["kind"]])
        ax.axhline(1 / (2 * first["N"]), color="k", ls="--", lw=1)
        ax.set(yscale="log", ylabel=r"$\langle (a^n_k)^2 \rangle$",
               title=f"mean of {len(mine)} replicas (yellow: transverse, blue: longitudinal)")
        f, f_se, n_f = _mean_se(mine["peak_frequency"])
        regimes = mine["regime"].value_counts()
        rows.append({"W": w, "N": int(first["N"]), "omega_1^2": first["omega2"], "Pi / Pi_c": first["Pi"] / first["Pi_c"],
                     "regimes (replicas)": ", ".join(f"{k} {v}" for k, v in regimes.items()),
                     "rms M_perp": float(mine["rms_M_perp"].mean()), "random 1/sqrt(2N)": 1 / np.sqrt(2 * first["N"]),
                     "f_peak": f, "f_peak se": f_se, "replicas with a peak": n_f,
                     "<a_1^2> x 2N": float(mine["a1_ms"].mean() * 2 * first["N"])})
    axes[-1, 0].set_xlabel("time (gamma/k)")
    axes[-1, 1].set_xlabel("mode index k")
    save(fig, outdir / "fig1.png")
    by_w = {r["W"]: r for r in rows}

    def majority(w):
        counts = table[table["width"] == w]["regime"].value_counts()
        return counts.index[0] if len(counts) else "--"

    osc = [majority(w) == "oscillating" for w in (2, 3) if w in by_w]
    w4 = majority(4) if 4 in by_w else "--"
    regime_verdict = ("reproduced" if all(osc) and w4 == "disordered" else
                      "partly" if all(osc) and w4 != "oscillating" else "differs")
    claims = [Claim("fig:zero_gravity e-g (Fig. 1)", "regime of W = 2, 3, 4", "NICA, NICA, disordered (FD)",
                    ", ".join(majority(w) for w in widths), "--", regime_verdict,
                    "majority over replicas of the regime classifier; W = 4 sits just below its own threshold")]
    if 2 in by_w and 3 in by_w:
        f2, s2, f3, s3 = by_w[2]["f_peak"], by_w[2]["f_peak se"], by_w[3]["f_peak"], by_w[3]["f_peak se"]
        err = float(np.hypot(s2, s3)) if np.isfinite(s2) and np.isfinite(s3) else float("nan")
        diff = f3 - f2
        claims.append(Claim("fig:zero_gravity e-f", "f_osc(W = 3) - f_osc(W = 2)", "> 0", fmt(diff), fmt(err),
                            "reproduced" if np.isfinite(err) and diff > 2 * err else "differs",
                            f"the W = 3 ladder is stiffer (omega_1^2 x {by_w[3]['omega_1^2'] / by_w[2]['omega_1^2']:.2f}) "
                            f"but closer to its threshold (Pi/Pi_c {by_w[3]['Pi / Pi_c']:.2f} against "
                            f"{by_w[2]['Pi / Pi_c']:.2f}): at one Pi the model's frequency does not rise with W"))
    claims.append(Claim("fig:zero_gravity h-i", "<a_1^2> / equipartition for W = 2, 3 (and 4)", ">> 1 (NICA)",
                        ", ".join(f"{by_w[w]['<a_1^2> x 2N']:.0f}" for w in widths), "--",
                        "reproduced" if all(by_w[w]["<a_1^2> x 2N"] > 10 for w in (2, 3) if w in by_w) else "differs",
                        "the polarity condenses on the lowest, transverse mode"))
    scan_text = ""
    if "fig1_width_scan" in res:
        scan_rows, scan_claim = _width_scan(res["fig1_width_scan"].table)
        claims.append(scan_claim)
        scan_text += ("\n**Where the three observations could hold together** (`fig1_width_scan`: the same ladders, "
                      "one Pi and D for the three widths on a grid, 2 replicas each; 'a / b' where the replicas' "
                      "regimes differ; f3 - f2 with its standard error):\n\n"
                      + md_table(scan_rows) + "\n")
    if "fig1_threshold" in res:
        threshold_text, threshold_claim = _threshold_section(res["fig1_threshold"].table, outdir)
        claims.append(threshold_claim)
        scan_text += threshold_text
    first = table.iloc[0]
    body = ("![Fig. 1](fig1.png)\n\n" + md_table(rows) + "\n\n"
            f"The network: `Ladder(W, {int(first['length'])}, bending={first['bending']:g}, "
            f"ring_radius={first['ring_radius']:g})`, springs of flexural rigidity {first['bending']:g} k l_eq^3 "
            f"between rings of radius {first['ring_radius']:g} l_eq (the experiment's 2.8 cm rings on an 8.5 cm "
            "spacing), three-body terms of the positions (`hexbug_tracking.bending`): omega_1^2 = "
            + ", ".join(f"{by_w[w]['omega_1^2']:.4f}" for w in widths)
            + f" for W = {', '.join(str(w) for w in widths)} (the ideal network: 0.0127 for every W). One activity "
            f"and noise, Pi = {first['Pi']:g} and D = {first['D']:g}, chosen so that the widest ladder sits just "
            "below its threshold Pi_c = 2 (omega_1^2 + D) and the two narrower ones above theirs; a smaller D "
            "sharpens the transition (the paper's D ~ 0.1 for the experiment makes Pi_c nearly W-independent). "
            "The W dependence of this model's omega_1^2 tops out near a factor 1.4 between W = 2 and 4 "
            "(against ~1.5 for the exact beam frame, `tests/test_networks.py`): enough to put the three widths "
            "on both sides of the threshold at one Pi, not enough for the W = 3 ladder, closer to its threshold, "
            "to oscillate faster than the W = 2 one (near onset f_osc = omega_1^2 F(Pi/omega_1^2, D/omega_1^2) "
            "falls faster with Pi/omega_1^2 than omega_1^2 rises); f_peak is the largest peak of the M_perp "
            "spectrum, mean and standard error over the replicas that have one.\n" + scan_text)
    return Section("Fig. 1 -- ladders of width W = 2, 3, 4 with springs that bend (fig:zero_gravity)", body, claims)


def threshold_edges(table) -> list[dict]:
    """Per (W, D): how far up a ladder stays disordered and from where it oscillates, in Pi / Pi_c.

    Parameters
    ----------
    table : pandas.DataFrame
        Rows of a ``bending_ladder`` (or ``ladder``) sweep with columns ``width``, ``D``, ``Pi``,
        ``Pi_c``, ``omega2``, ``regime`` (one row per replica).

    Returns
    -------
    list of dict
        ``W``, ``D``, ``omega_1^2``, ``disordered up to`` (the largest Pi / Pi_c of the grid up to which
        every replica at every point is disordered), ``next above`` (the grid point after it),
        ``oscillating from`` (the smallest Pi / Pi_c from which every replica at every point oscillates),
        ``next below``; NaN where the grid holds no such point.

    Examples
    --------
    >>> import pandas as pd
    >>> regimes = ["disordered", "disordered", "stochastic-reversals", "oscillating", "oscillating"]
    >>> t = pd.DataFrame({"width": 3, "D": 0.001, "omega2": 0.03, "Pi_c": 0.062,
    ...                   "Pi": 0.062 * np.array([0.5, 0.6, 0.8, 1.0, 1.1]), "regime": regimes})
    >>> row = threshold_edges(t)[0]
    >>> [round(row[k], 2) for k in ("disordered up to", "next above", "oscillating from", "next below")]
    [0.6, 0.8, 1.0, 0.8]
    """
    rows = []
    for (w, d), group in table.groupby(["width", "D"]):
        x = (group["Pi"] / group["Pi_c"]).round(9)
        regimes = group["regime"].groupby(x).agg(set).sort_index()
        xs = regimes.index.to_numpy(float)
        n_dis = next((i for i, r in enumerate(regimes) if r != {"disordered"}), len(xs))
        n_osc = next((i for i, r in enumerate(regimes.iloc[::-1]) if r != {"oscillating"}), len(xs))

        def at(i):
            return float(xs[i]) if 0 <= i < len(xs) else float("nan")

        rows.append({"W": int(w), "D": float(d), "omega_1^2": float(group["omega2"].iloc[0]),
                     "disordered up to": at(n_dis - 1), "next above": at(n_dis),
                     "oscillating from": at(len(xs) - n_osc) if n_osc else float("nan"),
                     "next below": at(len(xs) - n_osc - 1)})
    return rows


def _threshold_section(table, outdir):
    """The crossover of the W = 3 and 4 ladders (sweep ``fig1_threshold``): the threshold gap W = 4 would need."""
    edges = threshold_edges(table)
    by = {(r["W"], r["D"]): r for r in edges}
    d_values = sorted({r["D"] for r in edges})
    fig, axes = figure(1, len(d_values), (5.2 * len(d_values), 3.6))
    markers = {"disordered": "o", "oscillating": "s", "stochastic-reversals": "^", "undetermined": "x",
               "frozen-polarized": "D"}
    for ax, d in zip(axes[0], d_values):
        for w, color in ((3, "tab:green"), (4, "tab:purple")):
            g = table[(table["width"] == w) & (table["D"] == d)]
            x = g["Pi"] / g["Pi_c"]
            ratio = g["rms_M_perp"] * np.sqrt(2 * g["N"])
            mean = ratio.groupby(x.round(9)).mean()
            ax.plot(mean.index, mean.to_numpy(), color=color, lw=1, label=f"W = {w}")
            for regime, m in markers.items():
                pick = (g["regime"] == regime).to_numpy()
                if pick.any():
                    ax.scatter(x[pick], ratio[pick], marker=m, s=18, color=color, label=regime if w == 3 else None)
        ax.axhline(np.sqrt(2), color="k", ls="--", lw=0.8)
        ax.set(yscale="log", xlabel=r"$\Pi / \Pi_c$, $\Pi_c = 2(\omega_1^2 + D)$ of each width",
               ylabel=r"rms $M_\perp$ / random level $1/\sqrt{2N}$", title=f"D = {d:g}")
        ax.legend(fontsize=7)
    save(fig, outdir / "fig1_threshold.png")
    need, have = [], []
    for d in d_values:
        w3, w4 = by.get((3, d)), by.get((4, d))
        if w3 is None or w4 is None:
            continue
        need.append((w3["next below"] / w4["next above"], w3["oscillating from"] / w4["disordered up to"], d))
        have.append((w4["omega_1^2"] + d) / (w3["omega_1^2"] + d))
    low = min((n[0] for n in need), default=float("nan"))
    best, best_at = max((width_ratio(*at), at) for at in itertools.product(*_RATIO_GRID))
    text = ("\n**How far apart the thresholds must be** (`fig1_threshold`: the W = 3 and 4 ladders through "
            "their crossover, each on its own scale Pi = Pi_c + x omega_1^2, 2 replicas per point; "
            "'disordered up to': the largest Pi / Pi_c up to which every replica is disordered, 'oscillating "
            "from': the smallest from which every replica oscillates, each with its neighbour on the grid; in the "
            "figure, markers are replicas, lines their means, the dashed line the classifier's order threshold "
            "sqrt(2) times the random level):\n\n"
            "![threshold](fig1_threshold.png)\n\n" + md_table(edges) + "\n\n"
            "At one Pi the W = 3 ladder oscillates and the W = 4 one is disordered only if Pi_c(4) / Pi_c(3) is at "
            "least (oscillating from, W = 3) / (disordered up to, W = 4): "
            + "; ".join(f"{a:.2f} to {b:.2f} at D = {d:g}" for a, b, d in need)
            + " (the grid brackets the edges). The ladders here have Pi_c(4) / Pi_c(3) = "
            + ", ".join(f"{h:.2f}" for h in have)
            + f", and no bending can give more than omega_1^2(4) / omega_1^2(3) = 15/8 = {BEAM_BOUND_4_3:.3f}: the "
            "ladder's global bending as a beam of W rows has EI = k l^2 W (W^2 - 1) / 12, a stiffness per node "
            "growing as W^2 - 1, and everything else (the prestretch's tension, the springs' own bending, the "
            "rungs, a shear compliance in series) grows less with W. This model reaches "
            f"{best:.2f} at most (prestretch {best_at[0]:g}, ring radius {best_at[1]:g}, flexural rigidity "
            f"{best_at[2]:g} k l_eq^3) over prestretch {min(_RATIO_GRID[0]):g}-{max(_RATIO_GRID[0]):g}, ring radius "
            f"{min(_RATIO_GRID[1]):g}-{max(_RATIO_GRID[1]):g} l_eq and flexural rigidity {min(_RATIO_GRID[2]):g}-"
            f"{max(_RATIO_GRID[2]):g} k l_eq^3 (`width_ratio`). "
            "So within the paper's model (each node the same friction, active force and noise, linear "
            "elasticity), a width-dependent transverse stiffness cannot make a W = 4 ladder disordered next to "
            "an oscillating W = 3 one; the experiment's W = 4 needs something the model lacks (a larger noise or "
            "friction per node in the wider ladder, or nonlinear elasticity).\n")
    claim = Claim("fig:zero_gravity + text after fig:simulation_noise",
                  "the width's transverse stiffness puts W = 4 below threshold next to an oscillating W = 3",
                  "W = 4 disordered, W = 3 oscillating (the experiment)",
                  f"needs Pi_c(4)/Pi_c(3) >= {low:.2f}; bending gives <= 15/8", "--",
                  "differs" if low > BEAM_BOUND_4_3 else "partly",
                  "fig1_threshold: the edges of disorder and oscillation in Pi / Pi_c; the beam bound on omega_1^2")
    return text, claim
