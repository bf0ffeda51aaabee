"""The files of ``hexbug structure``: the measured structure beside the ideal network, for the screen and on disk.

:func:`write_structure` writes, into one folder, ``structure.json`` (everything: ``kappa``, ``v0``,
each class coefficient in units of the longitudinal spring constant, the mode table, the verdict on
the ideal network), ``modes.csv`` (the mode table), ``structure_modes.png`` (the measured spectrum
against the ideal one, and the lowest mode shapes side by side) and ``network_measured.toml`` (the
measured structure as a network file, which ``hexbug fit --structure FILE`` and ``hexbug scene``
read). :func:`format_structure` is the summary for the screen.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hexbug_tracking.errors import ParameterError
from hexbug_tracking.io.files import atomic_write, write_json
from hexbug_tracking.io.network import network_to_dict, write_network

from .structure import StructureFit, measured_network

__all__ = ["write_structure", "format_structure", "plot_structure", "STRUCTURE_FILES"]

#: Files written by :func:`write_structure` (the last only when the measured M is a spring network's).
STRUCTURE_FILES = ("structure.json", "modes.csv", "structure_modes.png", "network_measured.toml")

_KIND_COLOURS = {"transverse": "#f2c600", "longitudinal": "#1f5fbf", "x": "#1f5fbf", "y": "#f2c600"}


def format_structure(fit: StructureFit) -> str:
    """A few lines for the screen.

    Examples
    --------
    >>> from hexbug_tracking import Ladder
    >>> from modelfit import simulate_ladder, trajectory_to_tracks
    >>> from modelfit.fit.structure import infer_structure
    >>> ladder = Ladder(2, 12, spacing=10.0)
    >>> traj = simulate_ladder(ladder, pi=0.05, noise=0.01, n_steps=20_000, save_every=20, seed=2)
    >>> print(format_structure(infer_structure(trajectory_to_tracks(traj, ladder))).splitlines()[0])
    structure of ladder 2 x 12 measured from 1001 frames (7 terms, 20 jackknife blocks)
    """
    d = fit.diagnostics
    lines = [f"structure of {fit.network.ideal().name} measured from {d['complete_frames']} frames "
             f"({len(fit.coefficients)} terms, {d['jackknife_blocks']} jackknife blocks)",
             f"kappa = {fit.kappa}   v0 = {fit.v0}",
             f"omega_1^2 = {fit.omega1_squared} (units of the longitudinal spring constant), ideal network "
             f"{fit.ideal_modes.omega2[0]:.4g}"]
    lines.append("coefficients (units of the longitudinal spring constant; ideal value in brackets):")
    ideal = d.get("coefficients_ideal", {})
    for name, est in fit.coefficients.items():
        note = f"  ({est.reason})" if est.reason else ""
        lines.append(f"  {name:>18s} = {est.value:9.4g} +- {est.se:.2g}  [{ideal.get(name, 0.0):.4g}]{note}")
    table = fit.table.head(6)
    lines.append("lowest modes: " + "; ".join(
        f"{int(r['index'])} {r['kind']} {r['omega2']:.4g} +- {r['omega2_se']:.2g} (ideal {r['omega2_closest_ideal']:.4g})"
        for _, r in table.iterrows()))
    lines.append(fit.verdict["text"])
    lines.extend("note: " + n for n in fit.verdict.get("notes", []))
    lines.extend("warning: " + w for w in d.get("warnings", []))
    lines.append(f"cost: {fit.seconds:.1f} s ({d['criterion_evaluations']} evaluations of the criterion)")
    return "\n".join(lines)


def _draw_mode(ax, network, vector, title, colour):
    pos = network.positions
    points = np.vstack([pos, network.anchors])
    scale = 0.6 * network.spacing
    v = vector.reshape(-1, 2)
    v = v / max(np.abs(v).max(), 1e-300) * scale
    shifted = np.vstack([pos + v, network.anchors])
    for a, b in network.bonds:
        ax.plot(points[[a, b], 0], points[[a, b], 1], color="0.82", lw=0.7, zorder=1)
        ax.plot(shifted[[a, b], 0], shifted[[a, b], 1], color="0.3", lw=0.9, zorder=2)
    ax.scatter(network.anchors[:, 0], network.anchors[:, 1], marker="s", color="black", s=8, zorder=3)
    ax.scatter(shifted[: len(pos), 0], shifted[: len(pos), 1], s=12, color=colour, edgecolors="black",
               linewidths=0.3, zorder=3)
    margin = scale + 0.2 * network.spacing
    lo, hi = points.min(axis=0) - margin, points.max(axis=0) + margin
    ax.set(xlim=(lo[0], hi[0]), ylim=(hi[1], lo[1]), xticks=[], yticks=[], aspect="equal")
    ax.set_title(title, fontsize="small")


def plot_structure(fit: StructureFit, *, n_shapes: int = 4):
    """The measured spectrum against the ideal network's, and the lowest mode shapes side by side.

    Returns
    -------
    matplotlib Figure
    """
    from matplotlib.figure import Figure

    n_shapes = max(1, min(int(n_shapes), len(fit.table)))
    pts = np.vstack([fit.network.positions, fit.network.anchors])
    span = np.ptp(pts, axis=0) + 1.6 * fit.network.spacing
    height = min(max(13 / 3 * span[1] / span[0], 1.0), 3.5)
    fig = Figure(figsize=(13, max(height * n_shapes + 0.8, 5.0)), layout="constrained")
    grid = fig.add_gridspec(n_shapes, 3, width_ratios=[1.1, 1, 1])
    ax = fig.add_subplot(grid[:, 0])
    t = fit.table
    ax.plot(t["index"], t["omega2_ideal"], "o", mfc="none", color="0.4", ms=4, label="ideal network")
    colours = [_KIND_COLOURS.get(str(k), "0.5") for k in t["kind"]]
    ax.errorbar(t["index"], t["omega2"], yerr=1.96 * t["omega2_se"], fmt="none", ecolor="black", lw=0.8, zorder=2)
    ax.scatter(t["index"], t["omega2"], s=14, c=colours, edgecolors="black", linewidths=0.3, zorder=3,
               label="measured (95 %)")
    bad = ~t["resolved"].to_numpy()
    if bad.any():
        ax.scatter(t["index"][bad], t["omega2"][bad], s=60, facecolors="none", edgecolors="tab:red", zorder=4,
                   label="not resolved")
    ax.set(yscale="log", xlabel="mode index k", ylabel=r"$\omega_k^2$ (units of the longitudinal spring constant)")
    ax.set_title(f"{fit.network.ideal().name}: measured against ideal", fontsize="medium")
    ax.legend(fontsize=7, loc="lower right")
    measured = fit.modes
    net = fit.network
    for i in range(n_shapes):
        row = t.iloc[i]
        j = int(row["closest_ideal_mode"]) - 1
        level = np.flatnonzero(np.isclose(fit.ideal_modes.omega2, fit.ideal_modes.omega2[j], rtol=1e-8, atol=0))
        shape = fit.ideal_modes.vectors[:, j]
        if measured is not None and len(level) > 1:  # the ideal mode of a degenerate level closest to the measured one
            basis = fit.ideal_modes.vectors[:, level]
            shape = basis @ (basis.T @ measured.vectors[:, i])
        degenerate = f" (level of {len(level)})" if len(level) > 1 else ""
        _draw_mode(fig.add_subplot(grid[i, 1]), net, shape,
                   f"ideal k = {j + 1}{degenerate}: $\\omega^2$ = {fit.ideal_modes.omega2[j]:.4f}",
                   _KIND_COLOURS.get(str(fit.ideal_modes.kind[j]), "0.5"))
        if measured is not None:
            _draw_mode(fig.add_subplot(grid[i, 2]), net, measured.vectors[:, i],
                       f"measured k = {i + 1}: $\\omega^2$ = {row['omega2']:.4f} $\\pm$ {row['omega2_se']:.1g}"
                       f" (overlap {row['overlap_closest']:.2f})", _KIND_COLOURS.get(str(row["kind"]), "0.5"))
    verdict = "ideal network describes the data" if fit.verdict["ideal_describes_data"] else \
        ("ideal network does NOT describe the data" if fit.verdict["ideal_describes_data"] is False else "no verdict")
    fig.suptitle(f"structure measured from the recording: {verdict}", fontsize="medium")
    return fig


def write_structure(fit: StructureFit, outdir) -> dict:
    """Write the files of :data:`STRUCTURE_FILES` into ``outdir`` (atomically); returns their paths.

    Examples
    --------
    >>> import tempfile
    >>> from hexbug_tracking import Ladder
    >>> from modelfit import simulate_ladder, trajectory_to_tracks
    >>> from modelfit.fit.structure import infer_structure
    >>> ladder = Ladder(2, 6, spacing=10.0)
    >>> traj = simulate_ladder(ladder, pi=0.1, noise=0.01, n_steps=20_000, save_every=20, seed=2)
    >>> paths = write_structure(infer_structure(trajectory_to_tracks(traj, ladder)), tempfile.mkdtemp())
    >>> sorted(p.name for p in paths.values())
    ['modes.csv', 'network_measured.toml', 'structure.json', 'structure_modes.png']
    """
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    paths = {}
    doc = fit.to_dict()
    try:
        network = measured_network(fit)
    except ParameterError as exc:
        network = None
        doc["measured_network"] = None
        doc["measured_network_note"] = str(exc)
    else:
        doc["measured_network"] = network_to_dict(network)
        paths["network"] = write_network(network, outdir / "network_measured.toml")
    paths["json"] = write_json(outdir / "structure.json", doc)
    table = fit.table
    atomic_write(outdir / "modes.csv", lambda tmp: table.to_csv(tmp, index=False, float_format="%.8g"))
    paths["csv"] = outdir / "modes.csv"
    fig = plot_structure(fit)
    atomic_write(outdir / "structure_modes.png", lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    paths["figure"] = outdir / "structure_modes.png"
    return paths
