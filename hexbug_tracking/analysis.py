"""Everything ``hexbug analyze`` measures on a tracks table (video or simulation), and its files.

:func:`analyze_tracks` takes a tracks table (the DataFrame edge); :func:`analyze_arrays` does the
work on :class:`~hexbug_tracking.arrays.TrackArrays`, so the fit's simulated replicas go through the
same code as the data; under them, ndarray functions (:mod:`hexbug_tracking.geometry`,
:mod:`hexbug_tracking.observables`, :mod:`hexbug_tracking.spectrum`). The structure whose normal
modes are used is the one the table's metadata names. :func:`write_analysis` writes the files of
:data:`OUTPUT_FILES`; :func:`format_analysis` is the summary for the screen.

Missing detections (NaN ``x``, ``y``, ``theta``) are handled explicitly, observable by observable:

- **lattice frame**: fitted to the per-node *median* over time of the positions seen (NaN
  ignored); a node never seen takes no part in the fit (its reference still follows from it).
- **displacements**: NaN where the node was not seen (they are not invented).
- **M_par, M_perp**: the mean of ``n_i . e`` over the nodes seen in that frame; a frame where
  fewer than ``min_seen_fraction * N`` nodes are seen is *dropped* (not reported at all).
- **mode projections**: only frames where all N nodes are seen (a projection onto a normal mode
  needs the whole field; zero-filling would bias every ``<a_k^2>`` down). If no frame is complete,
  missing nodes are zero-filled and the field is rescaled by ``sqrt(N / n_seen)`` (stated in the
  summary as ``mode_frames_policy``).
- **power spectrum and regime**: on a gap-free series: gaps of at most ``max_gap`` frames (dropped
  or absent frames) are filled by linear interpolation of ``M_perp`` and ``M_par``; the spectrum
  and all summary numbers use the longest gap-free stretch that remains.

No NaN reaches a spectrum or a summary number; counts of each treatment are in the summary.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from .arrays import TrackArrays, tracks_to_arrays
from .errors import LatticeError, ParameterError
from .geometry import LatticeFrame, displacements, polarity_components
from .io.files import atomic_write, write_json
from .io.tracks import wrap_angle
from .lattice import NormalModes, normal_modes
from .observables import (
    MAX_GAP_FRAMES,
    MIN_SEEN_FRACTION,
    fill_short_gaps,
    longest_finite_run,
    mode_projections,
    polarizations,
)
from .regime import Regime, classify_regime
from .spectrum import PeakResult

__all__ = ["Analysis", "PolarityStatistics", "analyze_tracks", "analyze_arrays", "polarity_statistics",
           "write_analysis", "format_analysis", "OUTPUT_FILES", "TIME_UNIT_NAMES"]

#: Files written by :func:`write_analysis`, in order.
OUTPUT_FILES = ("observables.csv", "modes.csv", "psd.csv", "summary.json", "polarizations.png",
                "mode_projections.png", "psd.png", "analysis.png")
#: How the summaries name each time unit of the metadata.
TIME_UNIT_NAMES = {"s": "s", "model": "model time unit"}


@dataclass(eq=False)
class Analysis:
    """Everything :func:`analyze_tracks` measures.

    Attributes
    ----------
    frames, time : (T,) arrays
        Frames kept for the polarizations (too-sparse frames dropped) and their times.
    M_par, M_perp, n_seen : (T,) arrays
        Polarizations and the number of nodes seen in each kept frame.
    frame : LatticeFrame
    displacements : (T_all, N, 2) float array
        On the full frame grid, lattice spacings, NaN where not seen.
    modes : NormalModes
    mode_table : DataFrame
        index, omega2, kind, harmonic, branch, polarity_ms, displacement_ms, equipartition.
    psd : DataFrame
        frequency, angular_frequency, psd (of M_perp on the gap-free stretch).
    peak : PeakResult
    summary : dict
        JSON-ready numbers (no NaN): see :func:`analyze_tracks`.

    Examples
    --------
    >>> from hexbug_tracking import read_tracks, sample_data_dir
    >>> analysis = analyze_tracks(read_tracks(sample_data_dir() / "sample_tracks.parquet"))
    >>> len(analysis.M_perp), analysis.mode_table.shape[0], analysis.frame.spacing > 59
    (998, 48, True)
    """

    frames: np.ndarray
    time: np.ndarray
    M_par: np.ndarray
    M_perp: np.ndarray
    n_seen: np.ndarray
    frame: LatticeFrame
    displacements: np.ndarray
    modes: NormalModes
    mode_table: pd.DataFrame
    psd: pd.DataFrame
    peak: PeakResult
    summary: dict = field(default_factory=dict)

    @property
    def observables(self) -> pd.DataFrame:
        """The kept frames as a DataFrame: frame, time, M_par, M_perp, n_seen."""
        return pd.DataFrame({"frame": self.frames, "time": self.time, "M_par": self.M_par,
                             "M_perp": self.M_perp, "n_seen": self.n_seen})


def analyze_tracks(table: pd.DataFrame, *, modes: NormalModes | None = None, nperseg: int | None = None,
                   max_gap: int = MAX_GAP_FRAMES, min_seen_fraction: float = MIN_SEEN_FRACTION,
                   skip: float = 0.0) -> Analysis:
    """All observables of a tracks table (video or simulation) and its ladder.

    Parameters
    ----------
    table : DataFrame
        A tracks table (see :mod:`hexbug_tracking.io.tracks`); its metadata gives the structure
        (W, L, prestretch), the frame rate and, for simulations and scene truth, the exact
        reference positions.
    modes : NormalModes, optional
        All 2N normal modes; default those of the structure the metadata names.
    nperseg : int, optional
        Welch segment length in frames (default: chosen from the data by
        :func:`~hexbug_tracking.regime.classify_regime`, a quarter of the series unless that cannot
        resolve the reversals of M_perp).
    max_gap : int
        Longest run of dropped frames filled by interpolation before the spectrum.
    min_seen_fraction : float
        A frame with fewer than this fraction of nodes seen is dropped from M_par, M_perp.
    skip : float
        Drop the frames of the first ``skip`` units of ``time`` (seconds of video, model time for a
        simulation): a start-up transient. Everything, the lattice frame included, uses the rest.

    Returns
    -------
    Analysis
        ``summary`` holds at least ``rms_M_perp``, ``rms_M_par``, ``random_level``
        (``1/sqrt(2N)``), ``peak_frequency`` (None without a peak), ``peak_angular_frequency``,
        ``peak_width``, ``regime`` and the numbers that decided it
        (:func:`~hexbug_tracking.regime.classify_regime`), the Welch window and segment, the
        lattice frame, the NaN-handling counts and ``skipped_time``, ``n_frames_skipped``.

    Examples
    --------
    >>> from hexbug_tracking import read_tracks, sample_data_dir
    >>> analysis = analyze_tracks(read_tracks(sample_data_dir() / "sample_tracks.parquet"))
    >>> analysis.summary["regime"], round(analysis.summary["peak_frequency"], 2)
    ('oscillating', 0.3)
    """
    return analyze_arrays(tracks_to_arrays(table), modes=modes, nperseg=nperseg, max_gap=max_gap,
                          min_seen_fraction=min_seen_fraction, skip=skip)


def _skip_start(arrays: TrackArrays, skip: float) -> tuple[TrackArrays, int]:
    """The frames from ``time[0] + skip`` on, and how many were dropped."""
    if not (np.isfinite(skip) and skip >= 0):
        raise ParameterError(f"skip must be a duration >= 0 (units of the table's time), got {skip}")
    if skip == 0:
        return arrays, 0
    keep = arrays.time >= arrays.time[0] + skip
    if keep.sum() < 2:
        raise ParameterError(f"skip = {skip:g} drops the whole record (it spans {arrays.time[-1] - arrays.time[0]:g} "
                             "units of time); skip less")
    return dataclasses.replace(arrays, frames=arrays.frames[keep], time=arrays.time[keep],
                               positions=arrays.positions[keep], theta=arrays.theta[keep],
                               present=arrays.present[keep]), int((~keep).sum())


@dataclass(eq=False)
class PolarityStatistics:
    """The polarity part of an analysis (:func:`polarity_statistics`): what step 2 of the fit compares.

    Attributes
    ----------
    frame : LatticeFrame
    modes : NormalModes
    kept : (T,) bool array
        Frames with enough nodes seen for the polarizations.
    M_par, M_perp : (T,) float arrays
        On the full frame grid, NaN where not kept.
    seen : (T, N) bool array
    a_pol : (F, 2N) float array
        Polarity projections on the modes in the ``mode_frames``.
    polarity_ms : (2N,) float array
        ``<a_k^2>`` of the polarity on each mode, over ``mode_frames``.
    mode_frames : (T,) bool array
        Frames of the mode projections; ``mode_scale`` (T,) rescales zero-filled frames.
    policy : str
        Which frames the projections use (complete frames, or zero-filled ones if none is complete).
    segment : (start, stop)
        The longest gap-free stretch of the gap-filled ``M_perp`` (spectrum, regime); ``n_filled``
        samples were interpolated.
    regime : Regime
        Of that stretch; its ``psd`` and ``peak`` are the spectrum's.
    """

    frame: LatticeFrame
    modes: NormalModes
    kept: np.ndarray
    M_par: np.ndarray
    M_perp: np.ndarray
    seen: np.ndarray
    a_pol: np.ndarray
    polarity_ms: np.ndarray
    mode_frames: np.ndarray
    mode_scale: np.ndarray
    policy: str
    segment: tuple
    n_filled: int
    regime: Regime


def polarity_statistics(arrays: TrackArrays, *, modes: NormalModes | None = None, nperseg: int | None = None,
                        max_gap: int = MAX_GAP_FRAMES, min_seen_fraction: float = MIN_SEEN_FRACTION,
                        increments: bool = True) -> PolarityStatistics:
    """Polarizations, polarity mode projections, spectrum and regime of a tracks table on its frame grid.

    The part of :func:`analyze_arrays` that does not need the displacements (same parameters);
    ``increments=False`` leaves the rms angular increment out of the regime's summary. Step 2 of the
    fit compares these numbers between a recording and its replicas.

    Examples
    --------
    >>> from hexbug_tracking import read_tracks, sample_data_dir, tracks_to_arrays
    >>> stats = polarity_statistics(tracks_to_arrays(read_tracks(sample_data_dir() / "sample_tracks.parquet")))
    >>> stats.regime.regime, int(stats.kept.sum()), len(stats.polarity_ms)
    ('oscillating', 998, 48)
    """
    meta = arrays.metadata
    n = meta.structure.width * meta.structure.length
    if min_seen_fraction < 0 or min_seen_fraction > 1:
        raise ParameterError(f"min_seen_fraction must lie in [0, 1], got {min_seen_fraction}")
    if max_gap < 0:
        raise ParameterError(f"max_gap must be >= 0 frames, got {max_gap}")
    theta = arrays.theta
    frame = arrays.lattice_frame()
    if modes is None:
        modes = normal_modes(meta.structure.network())
    if modes.vectors.shape[0] != 2 * n:
        raise LatticeError(f"the modes are for {modes.vectors.shape[0] // 2} nodes, the ladder has {n}")

    comp = polarity_components(theta, frame.e_par, frame.e_perp)
    m_par, m_perp = polarizations(theta, frame.e_par, frame.e_perp, min_seen_fraction=min_seen_fraction,
                                  components=comp)
    seen = np.isfinite(theta)
    kept = np.isfinite(m_perp)
    if kept.sum() < 2:
        raise LatticeError(f"fewer than two frames have at least {min_seen_fraction:.0%} of the nodes seen: "
                           "nothing to analyse")

    # mode projections: complete frames only (see module docstring)
    complete = seen.all(axis=1)
    if complete.any():
        policy = "complete frames only"
        use, scale = complete, np.ones(len(theta))
        pol = comp[complete]
    else:
        policy = "no complete frame: missing nodes zero-filled, field rescaled by sqrt(N / n_seen)"
        n_seen = seen.sum(axis=1)
        use = n_seen > 0
        scale = np.sqrt(n / np.maximum(n_seen, 1))
        pol = np.nan_to_num(comp[use]) * scale[use][:, None, None]
    a_pol = mode_projections(pol, modes.vectors)

    # gap-free series for the spectrum and the regime
    perp_f, n_filled = fill_short_gaps(m_perp, max_gap=max_gap)
    start, stop = longest_finite_run(perp_f)
    inc = wrap_angle(np.diff(theta[start:stop], axis=0)) if increments else None
    regime = classify_regime(perp_f[start:stop], fs=meta.fps, n_nodes=n, nperseg=nperseg, angular_increments=inc)
    return PolarityStatistics(frame=frame, modes=modes, kept=kept, M_par=m_par, M_perp=m_perp, seen=seen,
                              a_pol=a_pol, polarity_ms=np.mean(a_pol ** 2, axis=0), mode_frames=use,
                              mode_scale=scale, policy=policy, segment=(start, stop), n_filled=int(n_filled),
                              regime=regime)


def analyze_arrays(arrays: TrackArrays, *, modes: NormalModes | None = None, nperseg: int | None = None,
                   max_gap: int = MAX_GAP_FRAMES, min_seen_fraction: float = MIN_SEEN_FRACTION,
                   skip: float = 0.0) -> Analysis:
    """:func:`analyze_tracks` of a tracks table already on its frame grid (same parameters)."""
    arrays, n_skipped = _skip_start(arrays, skip)
    stats = polarity_statistics(arrays, modes=modes, nperseg=nperseg, max_gap=max_gap,
                                min_seen_fraction=min_seen_fraction)
    meta = arrays.metadata
    width_, length_ = meta.structure.width, meta.structure.length
    n = width_ * length_
    frames, time = arrays.frames, arrays.time
    frame, modes, kept, seen, a_pol = stats.frame, stats.modes, stats.kept, stats.seen, stats.a_pol
    m_par, m_perp = stats.M_par, stats.M_perp
    reference = meta.reference_positions
    n_seen = seen.sum(axis=1)

    u = displacements(arrays.positions, frame)
    disp = u[stats.mode_frames]
    if stats.policy != "complete frames only":
        disp = np.nan_to_num(disp) * stats.mode_scale[stats.mode_frames][:, None, None]
    a_disp = mode_projections(disp, modes.vectors)
    mode_table = modes.table()
    mode_table["polarity_ms"] = stats.polarity_ms
    mode_table["displacement_ms"] = np.mean(a_disp ** 2, axis=0)
    mode_table["equipartition"] = 1.0 / (2 * n)

    start, stop = stats.segment
    perp_f, _ = fill_short_gaps(m_perp, max_gap=max_gap)
    par_f, _ = fill_short_gaps(m_par, max_gap=max_gap)
    seg_perp, seg_par = perp_f[start:stop], par_f[start:stop]
    n_filled = stats.n_filled
    regime = stats.regime
    psd_result, peak = regime.psd, regime.peak
    policy = stats.policy
    fs = meta.fps

    time_unit = TIME_UNIT_NAMES[meta.time_unit]
    n_frames_total = len(frames)
    summary = {
        "n_nodes": n, "width": width_, "length": length_, "prestretch": meta.structure.prestretch,
        "rms_M_perp": float(np.sqrt(np.mean(seg_perp ** 2))),
        "rms_M_par": float(np.sqrt(np.mean(seg_par ** 2))),
        "mean_M_perp": float(np.mean(seg_perp)), "mean_M_par": float(np.mean(seg_par)),
        "random_level": 1.0 / np.sqrt(2 * n), "random_band": 1.0 / np.sqrt(n),
        "peak_frequency": peak.frequency, "peak_angular_frequency": peak.angular_frequency,
        "peak_width": peak.width, "peak_angular_width": None if peak.width is None else 2 * np.pi * peak.width,
        "peak_prominence": peak.prominence, "peak_reason": peak.reason,
        "frequency_unit": f"cycles per {time_unit}", "angular_frequency_unit": f"rad per {time_unit}",
        **regime.summary,
        "psd_window": psd_result.window, "psd_nperseg": psd_result.nperseg,
        "psd_noverlap": psd_result.noverlap, "psd_n_segments": psd_result.n_segments,
        "psd_detrend": psd_result.detrend, "psd_sampling_rate": fs,
        "psd_frequency_resolution": psd_result.resolution,
        "segment_start_frame": int(frames[start]), "segment_stop_frame": int(frames[stop - 1]),
        "segment_n_frames": int(stop - start), "segment_duration": float(time[stop - 1] - time[start]),
        "lattice_rotation_deg": frame.rotation_deg, "lattice_spacing": frame.spacing,
        "lattice_origin": frame.origin.tolist(), "e_par": frame.e_par.tolist(), "e_perp": frame.e_perp.tolist(),
        "lattice_residual_rms": frame.residual_rms,
        "reference_source": "given" if reference is not None else "fitted to the median positions",
        "n_frames_total": n_frames_total,
        "skipped_time": float(skip), "n_frames_skipped": n_skipped,
        "n_frames_absent": int((~arrays.present).sum()), "clock": dict(arrays.clock),
        "n_missing_detections": int((~seen).sum()),
        "n_frames_dropped": int((~kept).sum()),
        "min_seen_fraction": min_seen_fraction,
        "n_frames_interpolated": int(n_filled), "max_gap_frames": int(max_gap),
        "n_mode_frames": int(len(a_pol)), "mode_frames_policy": policy,
        "polarity_projection_sum": float(np.mean(np.sum(a_pol ** 2, axis=1))),
        "dominant_polarity_mode": int(mode_table["index"].iloc[int(np.argmax(mode_table["polarity_ms"]))]),
        "dominant_polarity_mode_ms": float(mode_table["polarity_ms"].max()),
        "equipartition": 1.0 / (2 * n),
        "time_unit": time_unit,
    }
    psd_table = pd.DataFrame({"frequency": psd_result.frequency, "angular_frequency": 2 * np.pi * psd_result.frequency,
                              "psd": psd_result.psd})
    return Analysis(frames=frames[kept], time=time[kept], M_par=m_par[kept], M_perp=m_perp[kept],
                    n_seen=n_seen[kept], frame=frame, displacements=u, modes=modes, mode_table=mode_table,
                    psd=psd_table, peak=peak, summary=summary)


def write_analysis(analysis: Analysis, outdir: str | Path, *, figures: bool = True) -> list[Path]:
    """Write the files of :data:`OUTPUT_FILES` for an analysis, each atomically.

    Parameters
    ----------
    analysis : Analysis
    outdir : path
        Created if needed.
    figures : bool
        Also write the PNG figures.

    Returns
    -------
    list of Path
        The files written.

    Examples
    --------
    >>> import tempfile
    >>> from hexbug_tracking import read_tracks, sample_data_dir
    >>> analysis = analyze_tracks(read_tracks(sample_data_dir() / "sample_tracks.parquet"))
    >>> [p.name for p in write_analysis(analysis, tempfile.mkdtemp(), figures=False)]
    ['observables.csv', 'modes.csv', 'psd.csv', 'summary.json']
    """
    from . import plots

    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    written = []

    def put(name, write):
        atomic_write(outdir / name, write)
        written.append(outdir / name)

    obs = analysis.observables
    put("observables.csv", lambda tmp: obs.to_csv(tmp, index=False, float_format="%.10g"))
    put("modes.csv", lambda tmp: analysis.mode_table.to_csv(tmp, index=False, float_format="%.10g"))
    put("psd.csv", lambda tmp: analysis.psd.to_csv(tmp, index=False, float_format="%.10g"))
    written.append(write_json(outdir / "summary.json", analysis.summary))
    if figures:
        s = analysis.summary
        unit = s["frequency_unit"].replace("cycles per s", "Hz")
        ax = plots.plot_polarizations(analysis.time, analysis.M_par, analysis.M_perp, n_nodes=s["n_nodes"],
                                      time_unit=s["time_unit"])
        ax.set_title(f"regime: {s['regime']}", fontsize="medium", loc="right")
        figs = {"polarizations.png": ax.figure}
        ax = plots.plot_mode_projections(analysis.mode_table["polarity_ms"].to_numpy(),
                                         analysis.mode_table["kind"].to_numpy(), n_nodes=s["n_nodes"])
        figs["mode_projections.png"] = ax.figure
        figs["psd.png"] = plots.plot_psd(analysis.psd["frequency"], analysis.psd["psd"], peak=analysis.peak,
                                         frequency_unit=unit).figure
        figs["analysis.png"] = plots.plot_analysis(analysis)
        for name, fig in figs.items():
            put(name, lambda tmp, fig=fig: fig.savefig(tmp, dpi=120, format="png"))
    return written


def format_analysis(analysis: Analysis) -> str:
    """The key numbers of an analysis, a few lines for the screen.

    Examples
    --------
    >>> from hexbug_tracking import read_tracks, sample_data_dir
    >>> text = format_analysis(analyze_tracks(read_tracks(sample_data_dir() / "sample_tracks.parquet")))
    >>> text.splitlines()[-1].startswith("regime: oscillating")
    True
    """
    s = analysis.summary
    unit = s["frequency_unit"]
    peak = ("no peak" if s["peak_frequency"] is None else
            f"{s['peak_frequency']:.4g} {unit} (omega = {s['peak_angular_frequency']:.4g} "
            f"{s['angular_frequency_unit']})")
    return "\n".join([
        f"{s['width']} x {s['length']} ladder, {s['segment_n_frames']} frames analysed "
        f"({s['n_frames_dropped']} dropped, {s['n_frames_interpolated']} interpolated)",
        f"rms M_perp = {s['rms_M_perp']:.4f}, rms M_par = {s['rms_M_par']:.4f}, "
        f"random level 1/sqrt(2N) = {s['random_level']:.4f}",
        f"peak of the M_perp spectrum: {peak}",
        f"regime: {s['regime']} ({s['regime_reason']})"])
