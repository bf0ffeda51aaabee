"""Power spectrum of a polarization series, its peak, and the regime label (ndarray core).

- :func:`welch_psd`: Welch estimate (Hann window, 50 % overlap, mean removed per segment,
  one-sided density) with the window and segment length it used.
- :func:`find_peak`: the largest interior peak with the width of a Gaussian fitted around it, or
  the reason why there is none ("no peak" when the spectrum is largest at the lowest frequencies).
- :func:`regime_label`: disordered / frozen-polarized / oscillating, with the numbers that decided.

All inputs must be gap-free (no NaN): :func:`hexbug_tracking.analysis.analyze_tracks` builds
such a series from tracks with missing detections.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy import signal
from scipy.optimize import OptimizeWarning, curve_fit

from .errors import ParameterError

__all__ = ["PSDResult", "PeakResult", "welch_psd", "find_peak", "regime_label",
           "integrated_autocorrelation_time", "count_reversals",
           "PEAK_MIN_PROMINENCE", "ORDER_SIGMAS", "ORDER_MIN_RATIO", "MIN_REVERSALS"]

#: A peak must stand this many times above the mean spectrum below half its frequency.
PEAK_MIN_PROMINENCE = 4.0
#: "Ordered" when rms M_perp exceeds the random level 1/sqrt(2N) by this many sampling errors ...
ORDER_SIGMAS = 3.0
#: ... and by at least this factor (i.e. <M_perp^2> at least twice the random value).
ORDER_MIN_RATIO = np.sqrt(2.0)
#: An ordered series with a spectral peak oscillates when M_perp reverses at least this often.
MIN_REVERSALS = 2


@dataclass(frozen=True)
class PSDResult:
    """A Welch power spectrum and how it was made.

    Attributes
    ----------
    frequency : (F,) float array
        Cycles per time unit of the series (Hz for a video in seconds).
    psd : (F,) float array
        One-sided power spectral density, (unit of the series)^2 per (cycle per time unit).
    window : str
    nperseg, noverlap, n_segments : int
        Segment length and overlap in samples, number of segments averaged.
    detrend : str
    resolution : float
        Frequency step ``fs / nperseg``.
    """

    frequency: np.ndarray
    psd: np.ndarray
    window: str
    nperseg: int
    noverlap: int
    n_segments: int
    detrend: str
    resolution: float


@dataclass(frozen=True)
class PeakResult:
    """The largest interior peak of a spectrum, or why there is none (``frequency is None``).

    Attributes
    ----------
    frequency : float or None
        Centre of the Gaussian fitted around the peak (the peak bin when the fit fails), cycles per
        time unit.
    angular_frequency : float or None
        ``2 pi frequency``.
    width : float or None
        Standard deviation of the fitted Gaussian, cycles per time unit (None if the fit failed).
    bin_frequency : float or None
        Frequency of the largest interior bin.
    prominence : float or None
        Peak value over the mean of the spectrum from the first nonzero frequency to half the
        peak's (1 when the maximum is at the lowest frequency).
    reason : str
        How the peak was found, or why there is none.
    """

    frequency: float | None
    angular_frequency: float | None
    width: float | None
    bin_frequency: float | None
    prominence: float | None
    reason: str

    def __bool__(self) -> bool:
        return self.frequency is not None


def welch_psd(x, *, fs: float, nperseg: int | None = None) -> PSDResult:
    """Welch power spectrum of a gap-free series.

    Parameters
    ----------
    x : (T,) float array
        No NaN.
    fs : float
        Sampling rate, samples per time unit.
    nperseg : int, optional
        Segment length in samples. Default ``T // 4`` (seven half-overlapping segments) up to
        T = 32768, then ``max(8192, T // 16)``; at least 16 and at most T. Seven segments keep the
        false-peak rate of :func:`find_peak` low: for Ornstein-Uhlenbeck noise (correlation time
        20-200 samples, T = 4096) under 2 % of records show a peak, against 12-25 % with three
        segments (200 seeds each). The price is resolution: the series should span at least
        about eight periods of the oscillation looked for.

    Returns
    -------
    PSDResult

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(4096) / 20.0
    >>> psd = welch_psd(np.sin(2 * np.pi * 0.5 * t), fs=20.0)
    >>> psd.nperseg, psd.n_segments, float(psd.frequency[np.argmax(psd.psd)])
    (1024, 7, 0.5078125)
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or len(x) < 8:
        raise ParameterError(f"the power spectrum needs a gap-free series of at least 8 frames, got {x.size}")
    if not np.all(np.isfinite(x)):
        raise ParameterError("the series for the power spectrum contains NaN or infinite values")
    if not (np.isfinite(fs) and fs > 0):
        raise ParameterError(f"the sampling rate must be positive, got {fs}")
    n = len(x)
    if nperseg is None:
        nperseg = n // 4 if n <= 32768 else max(8192, n // 16)
        nperseg = min(n, max(16, nperseg))
    nperseg = int(nperseg)
    if not 8 <= nperseg <= n:
        raise ParameterError(f"nperseg must lie in [8, {n}] (the gap-free series length), got {nperseg}")
    noverlap = nperseg // 2
    with np.errstate(under="ignore"):
        freq, psd = signal.welch(x, fs=fs, window="hann", nperseg=nperseg, noverlap=noverlap,
                                 detrend="constant", scaling="density")
    if _is_constant(x):  # rounding noise of a constant series is not a spectrum
        psd = np.zeros_like(psd)
    n_segments = 1 + (n - nperseg) // (nperseg - noverlap)
    return PSDResult(frequency=freq, psd=psd, window="hann", nperseg=nperseg, noverlap=noverlap,
                     n_segments=int(n_segments), detrend="constant (mean removed per segment)",
                     resolution=float(fs / nperseg))


def _gaussian(f, amplitude, centre, sigma):
    with np.errstate(under="ignore"):
        return amplitude * np.exp(-0.5 * ((f - centre) / sigma) ** 2)


def find_peak(frequency, psd, *, min_prominence: float = PEAK_MIN_PROMINENCE) -> PeakResult:
    """Largest interior peak of a power spectrum, with a Gaussian fitted around it.

    The zero-frequency bin and the last (Nyquist) bin are not interior. There is no peak when
    the interior maximum is the lowest nonzero frequency, or when it stands less than
    ``min_prominence`` times above the mean of the spectrum over the nonzero frequencies up to
    half its own (bins ``1 .. k // 2``): the spectrum is then largest at the lowest frequencies,
    up to noise.

    Parameters
    ----------
    frequency, psd : (F,) float arrays
        As returned by :func:`welch_psd`.
    min_prominence : float

    Returns
    -------
    PeakResult

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(4096) / 20.0
    >>> noisy = np.sin(2 * np.pi * 0.5 * t) + np.random.default_rng(0).normal(0, 1, t.size)
    >>> psd = welch_psd(noisy, fs=20.0)
    >>> peak = find_peak(psd.frequency, psd.psd)
    >>> bool(peak), round(peak.frequency, 2)
    (True, 0.5)
    """
    f = np.asarray(frequency, dtype=float)
    p = np.asarray(psd, dtype=float)
    if len(f) < 4:
        return PeakResult(None, None, None, None, None, "spectrum too short (fewer than 4 frequencies)")
    k = 1 + int(np.argmax(p[1:-1]))
    if not p[k] > 0:
        return PeakResult(None, None, None, None, None, "flat zero spectrum (the series is constant)")
    if k == 1:
        return PeakResult(None, None, None, None, 1.0,
                          "no peak: the spectrum is largest at the lowest frequency")
    low = float(np.mean(p[1:max(2, k // 2 + 1)]))
    prominence = float(p[k] / max(low, p[k] * 1e-12))
    if prominence < min_prominence:
        return PeakResult(None, None, None, float(f[k]), prominence,
                          f"no peak: the maximum at {f[k]:.4g} stands only {prominence:.2f} x above the "
                          f"spectrum below half its frequency (< {min_prominence}); the spectrum is largest "
                          "at low frequencies")
    half = 0.5 * p[k]
    lo, hi = k, k
    while lo > 1 and p[lo - 1] >= half:
        lo -= 1
    while hi < len(p) - 2 and p[hi + 1] >= half:
        hi += 1
    lo, hi = max(1, min(lo - 1, k - 2)), min(len(p) - 1, max(hi + 1, k + 2))
    df = f[1] - f[0]
    ff, pp = f[lo:hi + 1], p[lo:hi + 1]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", OptimizeWarning)
            with np.errstate(under="ignore", over="ignore"):
                popt, _ = curve_fit(_gaussian, ff, pp, p0=(p[k], f[k], df),
                                    bounds=([0, ff[0], df / 20], [10 * p[k], ff[-1], max(ff[-1] - ff[0], df)]))
        centre, sigma = float(popt[1]), float(abs(popt[2]))
        reason = f"largest interior peak, Gaussian fitted over {len(ff)} bins"
    except (RuntimeError, ValueError, OptimizeWarning) as exc:
        centre, sigma = float(f[k]), None
        reason = f"largest interior peak; the Gaussian fit failed ({type(exc).__name__}), bin frequency reported"
    return PeakResult(centre, 2 * np.pi * centre, sigma, float(f[k]), prominence, reason)


def _is_constant(x) -> bool:
    """True when ``x`` varies by no more than floating-point rounding of its values."""
    return bool(np.ptp(x) <= 1e-12 * max(float(np.max(np.abs(x))), np.finfo(float).tiny))


def integrated_autocorrelation_time(x) -> float:
    """Integrated autocorrelation time ``1 + 2 sum rho(lag)`` in samples (sum up to the first
    lag where the autocorrelation is not positive); 1 for a constant series."""
    x = np.asarray(x, dtype=float)
    if len(x) < 3 or _is_constant(x):
        return 1.0
    x = x - x.mean()
    var = float(np.dot(x, x))
    n = len(x)
    spec = np.fft.rfft(x, 2 * n)
    acf = np.fft.irfft(spec * np.conj(spec))[: n // 2] / var
    nonpos = np.flatnonzero(acf[1:] <= 0)
    stop = 1 + (int(nonpos[0]) if len(nonpos) else len(acf) - 1)
    return float(max(1.0, 1.0 + 2.0 * np.sum(acf[1:stop])))


def count_reversals(x, threshold: float) -> int:
    """Number of sign reversals of ``x`` with hysteresis: a reversal is counted when ``x`` goes
    from above ``+threshold`` to below ``-threshold`` or back."""
    state = 0
    count = 0
    for v in np.asarray(x, dtype=float):
        s = 1 if v > threshold else (-1 if v < -threshold else 0)
        if s and s != state:
            if state:
                count += 1
            state = s
    return count


def regime_label(m_perp, *, n_nodes: int, peak: PeakResult, angular_increments=None) -> dict:
    """Regime of the ladder from its transverse polarization, with the numbers that decided it.

    - **disordered**: ``rms(M_perp)`` is not clearly above the random level ``1/sqrt(2N)``: not by
      ``ORDER_SIGMAS`` sampling errors ``1/sqrt(2N) / sqrt(2 n_eff)`` (``n_eff`` = frames over the
      integrated autocorrelation time) or not by the factor ``ORDER_MIN_RATIO``;
    - **oscillating**: ordered, the spectrum has a peak, and ``M_perp`` reverses at least
      ``MIN_REVERSALS`` times (hysteresis at ``+-1/sqrt(2N)``);
    - **frozen-polarized**: ordered without an oscillation; ``angular_increment_rms`` (rad per
      frame) and ``n_reversals`` say how much the polarities still move.

    Parameters
    ----------
    m_perp : (T,) float array
        Gap-free transverse polarization.
    n_nodes : int
    peak : PeakResult
    angular_increments : (T-1, N) float array, optional
        Frame-to-frame polarity increments wrapped to (-pi, pi], radians; NaN allowed (ignored).

    Returns
    -------
    dict
        ``regime``, ``regime_reason``, ``ordered``, ``random_level``, ``rms_sampling_error``,
        ``order_threshold``, ``autocorrelation_time_frames``, ``n_effective``, ``n_reversals``,
        ``angular_increment_rms`` (None when no increment is known).

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(1)
    >>> m_perp = rng.normal(0, 1 / np.sqrt(48), 2000)  # independent random polarities, N = 24
    >>> psd = welch_psd(m_perp, fs=1.0)
    >>> regime_label(m_perp, n_nodes=24, peak=find_peak(psd.frequency, psd.psd))["regime"]
    'disordered'
    """
    m = np.asarray(m_perp, dtype=float)
    level = 1.0 / np.sqrt(2 * n_nodes)
    rms = float(np.sqrt(np.mean(m ** 2)))
    tau = integrated_autocorrelation_time(m)
    n_eff = max(1.0, len(m) / tau)
    err = level / np.sqrt(2 * n_eff)
    threshold = max(level + ORDER_SIGMAS * err, ORDER_MIN_RATIO * level)
    ordered = rms > threshold
    reversals = count_reversals(m, level)
    inc_rms = None
    if angular_increments is not None:
        inc = np.asarray(angular_increments, dtype=float)
        inc = inc[np.isfinite(inc)]
        inc_rms = float(np.sqrt(np.mean(inc ** 2))) if inc.size else None
    if not ordered:
        regime = "disordered"
        reason = f"rms M_perp = {rms:.3f} is not above the random level {level:.3f} (threshold {threshold:.3f})"
    elif peak and reversals >= MIN_REVERSALS:
        regime = "oscillating"
        reason = (f"rms M_perp = {rms:.3f} > {threshold:.3f}, spectral peak at {peak.frequency:.4g} "
                  f"(prominence {peak.prominence:.1f}), {reversals} reversals")
    else:
        regime = "frozen-polarized"
        why = "no spectral peak" if not peak else f"only {reversals} reversals"
        reason = f"rms M_perp = {rms:.3f} > {threshold:.3f}, {why}"
    return {"regime": regime, "regime_reason": reason, "ordered": bool(ordered), "random_level": level,
            "rms_sampling_error": float(err), "order_threshold": float(threshold),
            "autocorrelation_time_frames": tau, "n_effective": float(n_eff), "n_reversals": int(reversals),
            "angular_increment_rms": inc_rms}
