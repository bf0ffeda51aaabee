"""Figures of the observables, after the paper's Fig. 1 e-j, and of the normal-mode shapes.

Each ``plot_*`` function draws on ``ax`` (a new figure when ``ax=None``) and returns the Axes;
:func:`plot_mode_shapes` and :func:`plot_analysis` return a whole Figure. Figures are made with
:class:`matplotlib.figure.Figure` (no pyplot state), so they are safe in scripts and servers;
in a notebook show one with ``ax.figure``.
"""

from __future__ import annotations

import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure

__all__ = ["plot_polarizations", "plot_mode_projections", "plot_psd", "plot_mode_shapes", "plot_analysis",
           "KIND_COLORS", "M_PERP_COLOR", "M_PAR_COLOR", "axes_or_new"]

#: Mode-geometry colours of the paper's colour bar.
KIND_COLORS = {"transverse": "#f2c600", "longitudinal": "#1f5fbf"}
M_PERP_COLOR = "#d62728"
M_PAR_COLOR = "black"


def axes_or_new(ax, figsize=(6.4, 3.2)):
    """``ax`` itself, or the Axes of a new constrained-layout Figure of ``figsize`` (inches) when None."""
    if ax is None:
        fig = Figure(figsize=figsize, layout="constrained")
        ax = fig.add_subplot()
    return ax


def plot_polarizations(time, M_par, M_perp, *, n_nodes: int, time_unit: str = "s", ax=None):
    """M_perp (red) and M_par (black) against time, with the grey band ``+-1/sqrt(N)``.

    Parameters
    ----------
    time, M_par, M_perp : (T,) float arrays
        Time in ``time_unit``; dimensionless polarizations.
    n_nodes : int
        N, for the random band.
    time_unit : str
    ax : matplotlib Axes, optional

    Returns
    -------
    matplotlib Axes

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0, 10, 200)
    >>> ax = plot_polarizations(t, 0.1 * np.cos(t), 0.5 * np.sin(t), n_nodes=24)
    >>> ax.get_xlabel()
    'time (s)'
    """
    ax = axes_or_new(ax)
    band = 1 / np.sqrt(n_nodes)
    ax.axhspan(-band, band, color="0.85", lw=0, zorder=0, label=r"$\pm 1/\sqrt{N}$")
    ax.plot(time, M_par, color=M_PAR_COLOR, lw=0.8, label=r"$M_\parallel$")
    ax.plot(time, M_perp, color=M_PERP_COLOR, lw=0.8, label=r"$M_\perp$")
    ax.set_ylim(-1.05, 1.05)
    ax.set_xlim(time[0], time[-1])
    ax.set_xlabel(f"time ({time_unit})")
    ax.set_ylabel("polarization")
    ax.legend(loc="lower left", bbox_to_anchor=(0, 1), fontsize="small", ncol=3, frameon=False,
              borderaxespad=0.2)
    return ax


def plot_mode_projections(mean_square, kind, *, n_nodes: int, ax=None, label: str = "polarity",
                          color_bar: bool = True):
    """Mean squared projections ``<a_k^2>`` against the mode index k, with the dashed
    equipartition line ``1/(2N)`` and a colour bar of the modes' geometry (yellow transverse,
    blue longitudinal).

    Parameters
    ----------
    mean_square : (K,) float array
        Time-averaged squared projections, modes in ascending omega^2.
    kind : (K,) str array
        ``"transverse"`` or ``"longitudinal"`` per mode.
    n_nodes : int
    ax : matplotlib Axes, optional
    label : str
        Name of the projected field, for the axis label.
    color_bar : bool
        Draw the geometry colour bar under the axis.

    Returns
    -------
    matplotlib Axes

    Examples
    --------
    >>> import numpy as np
    >>> kinds = np.array(["transverse"] * 24 + ["longitudinal"] * 24)
    >>> ax = plot_mode_projections(np.full(48, 1 / 48), kinds, n_nodes=24)
    >>> ax.get_yscale(), len(ax.collections[-1].get_offsets())
    ('log', 48)
    """
    ax = axes_or_new(ax)
    ms = np.asarray(mean_square, dtype=float)
    k = np.arange(1, len(ms) + 1)
    colors = [KIND_COLORS.get(str(c), "0.5") for c in kind]
    floor = max(ms[ms > 0].min() if np.any(ms > 0) else 1e-6, 1e-8)
    ax.vlines(k, floor / 3, np.maximum(ms, floor / 3), color="0.6", lw=0.6, zorder=1)
    ax.scatter(k, np.maximum(ms, floor / 3), c=colors, edgecolors="black", linewidths=0.4, s=22, zorder=2)
    ax.axhline(1 / (2 * n_nodes), color="black", ls="--", lw=1, label=r"equipartition $1/(2N)$")
    ax.set_yscale("log")
    ax.set_xlim(0.3, len(ms) + 0.7)
    ax.set_ylabel(rf"$\langle a_k^2 \rangle$ ({label})")
    ax.legend(loc="upper right", fontsize="small", frameon=False)
    if color_bar:
        bar = ax.inset_axes([0.0, -0.12, 1.0, 0.05], transform=ax.transAxes)
        codes = np.array([[0 if str(c) == "transverse" else 1 for c in kind]])
        cmap = ListedColormap([KIND_COLORS["transverse"], KIND_COLORS["longitudinal"]])
        bar.imshow(codes, aspect="auto", cmap=cmap, vmin=0, vmax=1, extent=(0.3, len(ms) + 0.7, 0, 1))
        bar.set_yticks([])
        bar.set_xlim(ax.get_xlim())
        bar.set_xlabel("mode index k (yellow: transverse, blue: longitudinal)")
        ax.tick_params(labelbottom=False)
    else:
        ax.set_xlabel("mode index k")
    return ax


def plot_psd(frequency, psd, *, peak=None, frequency_unit: str = "Hz", ax=None):
    """Power spectrum of M_perp (log-log), with the peak and its fitted Gaussian width marked.

    Parameters
    ----------
    frequency, psd : (F,) float arrays
        Frequencies in ``frequency_unit`` (cycles per time unit) and the spectral density.
    peak : PeakResult, optional
    frequency_unit : str
    ax : matplotlib Axes, optional

    Returns
    -------
    matplotlib Axes

    Examples
    --------
    >>> import numpy as np
    >>> f = np.linspace(0, 5, 100)
    >>> ax = plot_psd(f, np.exp(-(f - 1) ** 2), frequency_unit="Hz")
    >>> ax.get_xlabel()
    'frequency (Hz)'
    """
    ax = axes_or_new(ax)
    f, p = np.asarray(frequency), np.asarray(psd)
    ok = (f > 0) & (p > 0)
    ax.loglog(f[ok], p[ok], color=M_PERP_COLOR, lw=1)
    if peak is not None and peak.frequency is not None:
        if peak.width is not None:
            ax.axvspan(max(peak.frequency - peak.width, f[ok][0]), peak.frequency + peak.width,
                       color=M_PERP_COLOR, alpha=0.15, lw=0, label="Gaussian width")
        ax.axvline(peak.frequency, color="black", ls=":", lw=1,
                   label=f"peak {peak.frequency:.3g} {frequency_unit}")
        ax.legend(loc="lower left", fontsize="small", frameon=False)
    else:
        ax.text(0.98, 0.95, "no peak", transform=ax.transAxes, ha="right", va="top")
    ax.set_xlabel(f"frequency ({frequency_unit})")
    ax.set_ylabel(r"PSD of $M_\perp$")
    return ax


def plot_mode_shapes(network, modes, n_shapes: int = 6):
    """The lowest mode shapes drawn on the network, one panel per mode.

    Parameters
    ----------
    network : SpringNetwork
    modes : NormalModes
    n_shapes : int
        Number of modes drawn (the lowest ones).

    Returns
    -------
    matplotlib Figure

    Examples
    --------
    >>> from hexbug_tracking import Ladder, normal_modes
    >>> ladder = Ladder(2, 12)
    >>> len(plot_mode_shapes(ladder, normal_modes(ladder), n_shapes=4).axes)
    4
    """
    n_shapes = max(1, min(int(n_shapes), len(modes)))
    ncols = 2 if n_shapes > 1 else 1
    nrows = int(np.ceil(n_shapes / ncols))
    pos = network.positions
    points = np.vstack([pos, network.anchors])
    scale = 0.6 * network.spacing
    margin = scale + 0.2 * network.spacing
    lo, hi = points.min(axis=0) - margin, points.max(axis=0) + margin
    panel_w = 5.5
    panel_h = panel_w * (hi[1] - lo[1]) / (hi[0] - lo[0]) + 0.35
    fig = Figure(figsize=(panel_w * ncols, panel_h * nrows + 0.2), layout="constrained")
    for i in range(n_shapes):
        ax = fig.add_subplot(nrows, ncols, i + 1)
        v = modes.vectors[:, i].reshape(-1, 2)
        v = v / np.abs(v).max() * scale
        shifted = np.vstack([pos + v, network.anchors])
        for a, b in network.bonds:
            ax.plot(points[[a, b], 0], points[[a, b], 1], color="0.8", lw=0.8, zorder=1)
            ax.plot(shifted[[a, b], 0], shifted[[a, b], 1], color="0.3", lw=1, zorder=2)
        ax.scatter(network.anchors[:, 0], network.anchors[:, 1], marker="s", color="black", s=14, zorder=3)
        ax.scatter(shifted[: len(pos), 0], shifted[: len(pos), 1], s=16, zorder=3,
                   color=KIND_COLORS.get(str(modes.kind[i]), "0.5"), edgecolors="black", linewidths=0.4)
        ax.set_title(f"k = {i + 1}: $\\omega^2$ = {modes.omega2[i]:.4f}, {modes.kind[i]}, "
                     f"m = {modes.harmonic[i]}", fontsize="small")
        ax.set_aspect("equal")
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(hi[1], lo[1])  # image convention: y down, row 0 on top
        ax.set_xticks([])
        ax.set_yticks([])
    return fig


def plot_analysis(analysis):
    """Summary figure of an :class:`~hexbug_tracking.observables.Analysis`: polarizations,
    polarity and displacement mode spectra, and the power spectrum of M_perp.

    Returns
    -------
    matplotlib Figure

    Examples
    --------
    >>> from hexbug_tracking import analyze_tracks, read_tracks, sample_data_dir
    >>> fig = plot_analysis(analyze_tracks(read_tracks(sample_data_dir() / "sample_tracks.parquet")))
    >>> len(fig.axes) >= 3
    True
    """
    s = analysis.summary
    fig = Figure(figsize=(11, 7), layout="constrained")
    grid = fig.add_gridspec(2, 2)
    plot_polarizations(analysis.time, analysis.M_par, analysis.M_perp, n_nodes=s["n_nodes"],
                       time_unit=s["time_unit"], ax=fig.add_subplot(grid[0, :]))
    table = analysis.mode_table
    plot_mode_projections(table["polarity_ms"].to_numpy(), table["kind"].to_numpy(), n_nodes=s["n_nodes"],
                          ax=fig.add_subplot(grid[1, 0]))
    unit = s["frequency_unit"].replace("cycles per s", "Hz")
    plot_psd(analysis.psd["frequency"], analysis.psd["psd"], peak=analysis.peak, frequency_unit=unit,
             ax=fig.add_subplot(grid[1, 1]))
    fig.suptitle(f"{s['width']} x {s['length']} ladder: regime {s['regime']}, "
                 f"rms $M_\\perp$ = {s['rms_M_perp']:.3f} (random {s['random_level']:.3f})", fontsize="medium")
    return fig
