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

import numpy as np

from .report_common import Claim, Section, figure, fmt, md_table, save

__all__ = ["section_fig1"]

_KIND = {"transverse": "gold", "longitudinal": "tab:blue"}
#: Model time of the time series drawn (the statistics use the whole run).
SHOWN = 15000.0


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
        scan_text = ("\n**Where the three observations could hold together** (`fig1_width_scan`: the same ladders, "
                     "one Pi and D for the three widths on a grid, 2 replicas each; 'a / b' where the replicas' "
                     "regimes differ; f3 - f2 with its standard error):\n\n"
                     + md_table(scan_rows) + "\n")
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
