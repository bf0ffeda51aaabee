"""Observables of an active ladder from any tracks table: lattice frame, displacements,
polarizations, mode projections, the power spectrum of ``M_perp`` and the regime.

Layers: :func:`analyze_tracks` takes a tracks table (DataFrame edge); everything under it takes
and returns ndarrays. The spectral part (Welch spectrum, peak, regime label) is in
:mod:`hexbug_tracking.spectrum`.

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

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from .errors import LatticeError, ParameterError
from .lattice import Ladder, NormalModes, normal_modes
from .spectrum import PeakResult, find_peak, regime_label, welch_psd

__all__ = [
    "LatticeFrame",
    "Analysis",
    "lattice_frame",
    "displacements",
    "polarity_components",
    "polarizations",
    "mode_projections",
    "mode_vector_field",
    "tracks_to_arrays",
    "analyze_tracks",
    "fill_short_gaps",
    "MIN_SEEN_FRACTION",
    "MAX_GAP_FRAMES",
    "MAX_LATTICE_RESIDUAL",
]

#: A frame where fewer than this fraction of the N nodes are seen is dropped from M_par, M_perp.
MIN_SEEN_FRACTION = 0.5
#: Longest run of dropped frames (in frames) filled by linear interpolation before the spectrum.
MAX_GAP_FRAMES = 5
#: Largest rms distance (in lattice spacings) of the time-averaged positions from the fitted ideal
#: lattice before the data are declared not to be a W x L lattice.
MAX_LATTICE_RESIDUAL = 0.35


@dataclass(frozen=True, eq=False)
class LatticeFrame:
    """The ladder's frame in the image (or simulation) coordinates.

    Attributes
    ----------
    origin : (2,) float array
        Fitted position of node (row 0, col 0), units of x, y.
    e_par : (2,) float array
        Unit vector along the ladder, from column 0 to column L-1.
    e_perp : (2,) float array
        ``e_par`` rotated by +90 degrees in image coordinates (x right, y down): from row 0 to
        row W-1 for an unrotated ladder.
    spacing : float
        Fitted lattice spacing, units of x, y.
    rotation_deg : float
        Angle of ``e_par`` from the x axis, degrees, ``atan2(e_par_y, e_par_x)``.
    reference : (N, 2) float array
        Reference positions of the nodes (the fitted ideal lattice, or the exact ones when given).
    residual_rms : float
        Rms distance of the fitted positions from the ideal lattice, in lattice spacings.
    n_fitted : int
        Number of nodes that took part in the fit.
    """

    origin: np.ndarray
    e_par: np.ndarray
    e_perp: np.ndarray
    spacing: float
    rotation_deg: float
    reference: np.ndarray
    residual_rms: float = 0.0
    n_fitted: int = 0

    @property
    def basis(self) -> np.ndarray:
        """(2, 2) rows ``e_par``, ``e_perp``: ``basis @ v`` gives the lattice components of ``v``."""
        return np.vstack([self.e_par, self.e_perp])


def _ideal_lattice(shape) -> np.ndarray:
    width, length = int(shape[0]), int(shape[1])
    rows, cols = np.divmod(np.arange(width * length), length)
    return np.column_stack([cols, rows]).astype(float)


def lattice_frame(positions, shape, *, reference=None) -> LatticeFrame:
    """Least-squares fit of the ideal W x L square lattice to node positions.

    The fit is a similarity transform (rotation, translation, spacing; no reflection) of the ideal
    lattice ``(col, row)`` onto the positions, in closed form (2D Procrustes).

    Parameters
    ----------
    positions : (N, 2) or (T, N, 2) float array
        Node positions, any length unit (pixels for a video). A (T, N, 2) array is reduced to its
        per-node median over time, ignoring NaN; nodes never seen are left out of the fit.
    shape : (int, int)
        ``(W, L)``; node order row-major (``node = row * L + col``). W = 1 works.
    reference : (N, 2) float array, optional
        Exact reference positions (e.g. from a simulation); the frame is fitted to them and they
        are returned as ``reference`` unchanged.

    Returns
    -------
    LatticeFrame

    Raises
    ------
    LatticeError
        Wrong number of nodes, fewer than two nodes seen, or positions that are not a W x L lattice.
    """
    width, length = int(shape[0]), int(shape[1])
    n = width * length
    pos = np.asarray(positions if reference is None else reference, dtype=float)
    if pos.ndim == 3:
        pos = np.where(np.isfinite(pos).all(axis=2, keepdims=True), pos, np.nan)
        seen = np.isfinite(pos[..., 0]).any(axis=0)
        med = np.full((pos.shape[1], 2), np.nan)
        if seen.any():
            med[seen] = np.nanmedian(pos[:, seen, :], axis=0)
        pos = med
    if pos.shape != (n, 2):
        raise LatticeError(f"expected positions for {n} = {width} x {length} nodes, got shape {pos.shape}; "
                           "check --width/--length")
    ideal = _ideal_lattice((width, length))
    ok = np.isfinite(pos).all(axis=1)
    if ok.sum() < 2 or (width > 1 and length > 1 and ok.sum() < 3):
        raise LatticeError(f"only {int(ok.sum())} of {n} nodes were ever seen: cannot fit the lattice frame")
    p, q = pos[ok], ideal[ok]
    pc, qc = p.mean(axis=0), q.mean(axis=0)
    dp, dq = p - pc, q - qc
    dot = float(np.sum(dq * dp))
    cross = float(np.sum(dq[:, 0] * dp[:, 1] - dq[:, 1] * dp[:, 0]))
    var_q = float(np.sum(dq ** 2))
    if var_q == 0:
        raise LatticeError("the nodes seen all sit on one lattice site: cannot fit the lattice frame")
    phi = np.arctan2(cross, dot)
    spacing = np.hypot(dot, cross) / var_q
    if not spacing > 0:
        raise LatticeError("the fitted lattice spacing is zero: all nodes sit at the same place")
    e_par = np.array([np.cos(phi), np.sin(phi)])
    e_perp = np.array([-np.sin(phi), np.cos(phi)])
    rot = np.column_stack([e_par, e_perp])
    origin = pc - spacing * rot @ qc
    fitted = origin + spacing * ideal @ rot.T
    residual = float(np.sqrt(np.mean(np.sum((fitted[ok] - p) ** 2, axis=1)))) / spacing
    if residual > MAX_LATTICE_RESIDUAL:
        raise LatticeError(f"the node positions are {residual:.2f} spacings (rms) away from the best-fitting "
                           f"{width} x {length} lattice: the tracks do not match this lattice; check --width/--length")
    ref = fitted if reference is None else np.asarray(reference, dtype=float).copy()
    for arr in (origin, e_par, e_perp, ref):
        arr.setflags(write=False)
    return LatticeFrame(origin=origin, e_par=e_par, e_perp=e_perp, spacing=float(spacing),
                        rotation_deg=float(np.degrees(phi)), reference=ref, residual_rms=residual,
                        n_fitted=int(ok.sum()))


def displacements(positions, frame: LatticeFrame) -> np.ndarray:
    """Displacements from the reference in lattice units, in the frame (e_par, e_perp).

    Parameters
    ----------
    positions : (T, N, 2) float array
        Node positions in the units of ``frame`` (NaN where not seen).
    frame : LatticeFrame

    Returns
    -------
    (T, N, 2) float array
        ``[..., 0]`` along ``e_par``, ``[..., 1]`` along ``e_perp``, in lattice spacings; NaN
        where the node was not seen.
    """
    pos = np.asarray(positions, dtype=float)
    return (pos - frame.reference) @ frame.basis.T / frame.spacing


def polarity_components(theta, e_par, e_perp) -> np.ndarray:
    """Polarity unit vectors in the lattice frame.

    Parameters
    ----------
    theta : (T, N) float array
        Polarity angles ``atan2(dy, dx)`` in the image frame, radians (NaN where not seen).
    e_par, e_perp : (2,) float arrays
        Lattice frame unit vectors in the same frame.

    Returns
    -------
    (T, N, 2) float array
        ``n_i . e_par`` and ``n_i . e_perp``; NaN where not seen.
    """
    theta = np.asarray(theta, dtype=float)
    n = np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    return n @ np.vstack([e_par, e_perp]).T


def polarizations(theta, e_par, e_perp, *, min_seen_fraction: float = MIN_SEEN_FRACTION):
    """Polarizations ``M = (1/N) sum_i n_i . e`` along and across the ladder.

    Parameters
    ----------
    theta : (T, N) float array
        Polarity angles, radians, image frame; NaN where the node was not seen.
    e_par, e_perp : (2,) float arrays
    min_seen_fraction : float
        Frames where fewer than ``min_seen_fraction * N`` nodes are seen get NaN (to be dropped).

    Returns
    -------
    M_par, M_perp : (T,) float arrays
        Mean over the nodes seen in each frame; NaN for frames with too few nodes.
    """
    comp = polarity_components(theta, e_par, e_perp)
    seen = np.isfinite(comp).all(axis=2)
    n_seen = seen.sum(axis=1)
    total = np.where(seen[..., None], comp, 0.0).sum(axis=1)
    keep = n_seen >= max(1, min_seen_fraction * seen.shape[1])
    m = np.full((len(comp), 2), np.nan)
    m[keep] = total[keep] / n_seen[keep, None]
    return m[:, 0], m[:, 1]


def mode_vector_field(field_) -> np.ndarray:
    """(T, N, 2) lattice-frame field -> (T, 2N) node-by-node vectors (par at 2i, perp at 2i+1)."""
    field_ = np.asarray(field_, dtype=float)
    return field_.reshape(field_.shape[0], -1)


def mode_projections(field_, vectors) -> np.ndarray:
    """Projections ``a_k(t) = <phi_k | f(t)> / sqrt(N)`` of a field on the normal modes.

    Parameters
    ----------
    field_ : (T, N, 2) float array
        Polarity (unit vectors) or displacement field in the lattice frame (par, perp), no NaN.
    vectors : (2N, K) float array
        Normal-mode eigenvectors (columns), node-by-node layout (x = par, y = perp).

    Returns
    -------
    (T, K) float array
        For unit polarities and all K = 2N modes, ``sum_k a_k^2 = 1`` (Parseval); for random
        independent polarities ``<a_k^2> = 1/(2N)`` (equipartition).
    """
    flat = mode_vector_field(field_)
    n = flat.shape[1] // 2
    if vectors.shape[0] != flat.shape[1]:
        raise LatticeError(f"the modes are for {vectors.shape[0] // 2} nodes, the field has {n}")
    return flat @ vectors / np.sqrt(n)


def tracks_to_arrays(table: pd.DataFrame, n_nodes: int):
    """Reshape a tracks table into frame-indexed arrays on the full frame grid.

    Parameters
    ----------
    table : DataFrame
        A validated tracks table.
    n_nodes : int
        N = W * L.

    Returns
    -------
    frames : (T,) int array
        Every frame number from the first to the last (frames absent from the table included).
    time : (T,) float array
        Time of each frame (interpolated linearly for absent frames), units of ``time``.
    positions : (T, N, 2) float array
        NaN where a node was not seen or its row is absent.
    theta : (T, N) float array
    """
    frame_col = table["frame"].to_numpy(np.int64)
    node = table["node"].to_numpy(np.int64)
    f0, f1 = int(frame_col.min()), int(frame_col.max())
    frames = np.arange(f0, f1 + 1)
    idx = frame_col - f0
    positions = np.full((len(frames), n_nodes, 2), np.nan)
    theta = np.full((len(frames), n_nodes), np.nan)
    positions[idx, node, 0] = table["x"].to_numpy(float)
    positions[idx, node, 1] = table["y"].to_numpy(float)
    theta[idx, node] = table["theta"].to_numpy(float)
    # a detection with a position but no polarity (or the reverse) counts as not seen
    bad = ~(np.isfinite(positions).all(axis=2) & np.isfinite(theta))
    positions[bad] = np.nan
    theta[bad] = np.nan
    times = table.groupby("frame")["time"].first()
    time = np.interp(frames, times.index.to_numpy(float), times.to_numpy(float))
    return frames, time, positions, theta


def fill_short_gaps(values, *, max_gap: int = MAX_GAP_FRAMES):
    """Fill interior NaN runs of at most ``max_gap`` samples by linear interpolation.

    Parameters
    ----------
    values : (T,) float array
    max_gap : int

    Returns
    -------
    filled : (T,) float array
        NaN runs longer than ``max_gap`` (and NaN at either end) stay NaN.
    n_filled : int
        Number of samples filled.
    """
    values = np.asarray(values, dtype=float).copy()
    bad = ~np.isfinite(values)
    if not bad.any() or bad.all():
        return values, 0
    good = np.flatnonzero(~bad)
    edges = np.diff(np.concatenate([[0], bad.view(np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    n_filled = 0
    for a, b in zip(starts, stops):
        if a == 0 or b == len(values) or b - a > max_gap:
            continue
        values[a:b] = np.interp(np.arange(a, b), good, values[good])
        n_filled += b - a
    return values, n_filled


def _longest_finite_run(values) -> tuple[int, int]:
    ok = np.isfinite(values)
    edges = np.diff(np.concatenate([[0], ok.view(np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    if len(starts) == 0:
        return 0, 0
    i = int(np.argmax(stops - starts))
    return int(starts[i]), int(stops[i])


def _time_unit(attrs: dict) -> str:
    """Unit of the ``time`` column: ``attrs["time_unit"]`` when given; model time units for a
    simulation (``units == "model"`` or ``source == "simulation"``: time is in gamma/k even when
    x, y are in pixels); else seconds (a video)."""
    if attrs.get("time_unit"):
        return str(attrs["time_unit"])
    if str(attrs.get("units", "")).lower().startswith("model") or \
            str(attrs.get("source", "")).lower().startswith("simulation"):
        return "model time unit"
    return "s"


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


def analyze_tracks(table: pd.DataFrame, *, width: int | None = None, length: int | None = None,
                   reference=None, modes: NormalModes | None = None, prestretch: float = 1.28,
                   nperseg: int | None = None, max_gap: int = MAX_GAP_FRAMES,
                   min_seen_fraction: float = MIN_SEEN_FRACTION) -> Analysis:
    """All observables of a tracks table (video or simulation) and its ladder.

    Parameters
    ----------
    table : DataFrame
        A tracks table (see :mod:`hexbug_tracking.tracks`); ``table.attrs`` may hold ``width``,
        ``length``, ``fps``, ``units`` and ``reference_positions`` (exact, from simulations).
    width, length : int, optional
        W and L; default from ``table.attrs`` (then from the largest row and col).
    reference : (N, 2) float array, optional
        Reference positions in the units of x, y. Default ``table.attrs["reference_positions"]``
        when present, else fitted from the data (:func:`lattice_frame`).
    modes : NormalModes, optional
        All 2N normal modes; default those of ``Ladder(W, L, prestretch)``.
    prestretch : float
        ``alpha`` of the ladder whose modes are used when ``modes`` is not given.
    nperseg : int, optional
        Welch segment length in frames (default: see :func:`~hexbug_tracking.spectrum.welch_psd`).
    max_gap : int
        Longest run of dropped frames filled by interpolation before the spectrum.
    min_seen_fraction : float
        A frame with fewer than this fraction of nodes seen is dropped from M_par, M_perp.

    Returns
    -------
    Analysis
        ``summary`` holds at least ``rms_M_perp``, ``rms_M_par``, ``random_level``
        (``1/sqrt(2N)``), ``peak_frequency`` (None without a peak), ``peak_angular_frequency``,
        ``peak_width``, ``regime`` and the numbers that decided it, the Welch window and segment,
        the lattice frame and the NaN-handling counts.
    """
    from .tracks import tracks_shape, validate_tracks

    attrs = dict(table.attrs)
    width_, length_ = tracks_shape(table, {**attrs, "width": width or attrs.get("width"),
                                           "length": length or attrs.get("length")})
    table = validate_tracks(table, width=width_, length=length_)
    n = width_ * length_
    present = np.unique(table["node"].to_numpy())
    if len(present) != n:
        missing = sorted(set(range(n)) - set(present.tolist()))
        raise LatticeError(f"the tracks hold {len(present)} of the {n} nodes of a {width_} x {length_} ladder "
                           f"(no row at all for node {missing[0]}); check --width/--length")
    if min_seen_fraction < 0 or min_seen_fraction > 1:
        raise ParameterError(f"min_seen_fraction must lie in [0, 1], got {min_seen_fraction}")
    if max_gap < 0:
        raise ParameterError(f"max_gap must be >= 0 frames, got {max_gap}")
    frames, time, positions, theta = tracks_to_arrays(table, n)
    if reference is None and attrs.get("reference_positions") is not None:
        reference = np.asarray(attrs["reference_positions"], dtype=float)
    if reference is not None and np.asarray(reference).shape != (n, 2):
        raise LatticeError(f"reference positions have shape {np.asarray(reference).shape}, expected ({n}, 2) "
                           f"for a {width_} x {length_} ladder")
    frame = lattice_frame(positions, (width_, length_), reference=reference)
    if modes is None:
        modes = normal_modes(Ladder(width_, length_, prestretch))
    if modes.vectors.shape[0] != 2 * n:
        raise LatticeError(f"the modes are for {modes.vectors.shape[0] // 2} nodes, the ladder has {n}")

    u = displacements(positions, frame)
    comp = polarity_components(theta, frame.e_par, frame.e_perp)
    m_par, m_perp = polarizations(theta, frame.e_par, frame.e_perp, min_seen_fraction=min_seen_fraction)
    seen = np.isfinite(theta)
    n_seen = seen.sum(axis=1)
    kept = np.isfinite(m_perp)
    if kept.sum() < 2:
        raise LatticeError(f"fewer than two frames have at least {min_seen_fraction:.0%} of the nodes seen: "
                           "nothing to analyse")

    # mode projections: complete frames only (see module docstring)
    complete = seen.all(axis=1)
    if complete.any():
        policy = "complete frames only"
        pol = comp[complete]
        disp = u[complete]
    else:
        policy = "no complete frame: missing nodes zero-filled, field rescaled by sqrt(N / n_seen)"
        use = n_seen > 0
        scale = np.sqrt(n / n_seen[use])[:, None, None]
        pol = np.nan_to_num(comp[use]) * scale
        disp = np.nan_to_num(u[use]) * scale
    a_pol = mode_projections(pol, modes.vectors)
    a_disp = mode_projections(disp, modes.vectors)
    mode_table = modes.table()
    mode_table["polarity_ms"] = np.mean(a_pol ** 2, axis=0)
    mode_table["displacement_ms"] = np.mean(a_disp ** 2, axis=0)
    mode_table["equipartition"] = 1.0 / (2 * n)

    # gap-free series for the spectrum and the summary
    perp_f, n_filled = fill_short_gaps(m_perp, max_gap=max_gap)
    par_f, _ = fill_short_gaps(m_par, max_gap=max_gap)
    start, stop = _longest_finite_run(perp_f)
    seg_perp, seg_par = perp_f[start:stop], par_f[start:stop]
    fps = attrs.get("fps")
    fs = float(fps) if fps and float(fps) > 0 else 1.0 / float(np.median(np.diff(time)))
    psd_result = welch_psd(seg_perp, fs=fs, nperseg=nperseg)
    peak = find_peak(psd_result.frequency, psd_result.psd)
    increments = np.angle(np.exp(1j * np.diff(theta[start:stop], axis=0)))
    regime = regime_label(seg_perp, n_nodes=n, peak=peak, angular_increments=increments)

    time_unit = _time_unit(attrs)
    n_frames_total = len(frames)
    summary = {
        "n_nodes": n, "width": width_, "length": length_,
        "rms_M_perp": float(np.sqrt(np.mean(seg_perp ** 2))),
        "rms_M_par": float(np.sqrt(np.mean(seg_par ** 2))),
        "mean_M_perp": float(np.mean(seg_perp)), "mean_M_par": float(np.mean(seg_par)),
        "random_level": 1.0 / np.sqrt(2 * n), "random_band": 1.0 / np.sqrt(n),
        "peak_frequency": peak.frequency, "peak_angular_frequency": peak.angular_frequency,
        "peak_width": peak.width, "peak_angular_width": None if peak.width is None else 2 * np.pi * peak.width,
        "peak_prominence": peak.prominence, "peak_reason": peak.reason,
        "frequency_unit": f"cycles per {time_unit}", "angular_frequency_unit": f"rad per {time_unit}",
        **regime,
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
        "n_frames_absent": int(n_frames_total - len(np.unique(table["frame"]))),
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
