"""Power spectrum of a polarization series, its peak, and the regime label (ndarray core).

- :func:`welch_psd`: Welch estimate (Hann window, 50 % overlap, mean removed per segment,
  one-sided density) with the window and segment length it used.
- :func:`find_peak`: the largest interior peak with the width of a Gaussian fitted around it, or
  the reason why there is none ("no peak" when the spectrum is largest at the lowest frequencies).
- :func:`find_hump`: the centre of a broad hump (a peak spread over many bins of a noisy spectrum),
  from a log-parabola fitted over the hump of the spectrum smoothed in log frequency.

The regime label built on them is in :mod:`hexbug_tracking.regime`.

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

__all__ = ["PSDResult", "PeakResult", "welch_psd", "find_peak", "find_hump", "is_constant",
           "PEAK_MIN_PROMINENCE", "HUMP_SMOOTHING", "HUMP_MIN_PROMINENCE", "HUMP_MIN_BINS"]

#: A peak must stand this many times above the mean spectrum below half its frequency.
PEAK_MIN_PROMINENCE = 4.0
#: Width (standard deviation, in ln f) of the Gaussian that smooths a spectrum before its hump is sought.
HUMP_SMOOTHING = 0.1
#: A hump must stand this many times above the smoothed spectrum's lowest value below it.
HUMP_MIN_PROMINENCE = 1.5
#: The hump is sought where a smoothing width holds at least this many frequency bins.
HUMP_MIN_BINS = 2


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
    if is_constant(x):  # rounding noise of a constant series is not a spectrum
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


def is_constant(x) -> bool:
    """True when ``x`` varies by no more than floating-point rounding of its values."""
    return bool(np.ptp(x) <= 1e-12 * max(float(np.max(np.abs(x))), np.finfo(float).tiny))


def find_hump(frequency, psd, *, smoothing: float = HUMP_SMOOTHING,
              min_prominence: float = HUMP_MIN_PROMINENCE) -> PeakResult:
    """Centre of the broad hump of a noisy spectrum: a log-parabola fitted over the smoothed hump.

    A long Welch segment resolves a broad spectral hump into many noisy bins, and the largest bin
    (:func:`find_peak`) is then a spike somewhere on it. Here the spectrum is first averaged in
    cells of ``smoothing / 3`` in ``ln f`` (each cell weighs the same, however many bins it holds)
    and smoothed by a Gaussian of standard deviation ``smoothing`` in ``ln f``, from the frequency
    where that width holds ``HUMP_MIN_BINS`` bins (below, it would smooth nothing); the hump is the
    largest interior maximum of that curve, if it stands at least ``min_prominence`` times above the
    lowest smoothed value at lower frequencies; its centre is the vertex of the parabola
    ``ln S = a + b ln f + c (ln f)^2`` fitted to the (unsmoothed) cell means over the half-maximum
    region of the smoothed hump. The constant bias of ``ln`` of a periodogram does not move the vertex.
    Meant for a hump several smoothing widths wide; a peak only a few bins wide is :func:`find_peak`'s
    (the smoothing widens it unevenly in ``ln f`` and the vertex comes out low).

    Parameters
    ----------
    frequency, psd : (F,) float arrays
        A spectrum (e.g. from :func:`welch_psd`); zero frequencies and bins are ignored.
    smoothing : float
        Gaussian width in ``ln f`` (0.1: 10 % of the frequency).
    min_prominence : float

    Returns
    -------
    PeakResult
        ``frequency`` the vertex, ``width`` ``f0 sigma`` with ``sigma = sqrt(-1 / (2 c))`` the
        log-normal width of the fitted hump, ``bin_frequency`` the maximum of the smoothed curve,
        ``prominence`` as above; ``frequency is None`` (with the reason) without a hump.

    Examples
    --------
    >>> import numpy as np
    >>> f = np.linspace(0.0, 2.0, 40001)
    >>> spectrum = np.exp(-0.5 * (np.log(np.maximum(f, 1e-9) / 0.3) / 0.4) ** 2) + 0.05  # hump at 0.3
    >>> noisy = spectrum * np.random.default_rng(0).chisquare(4, f.size) / 4   # a noisy periodogram
    >>> hump = find_hump(f, noisy)
    >>> bool(hump), round(hump.frequency, 2), round(float(f[1 + np.argmax(noisy[1:])]), 2) != 0.3
    (True, 0.3, True)
    """
    f = np.asarray(frequency, dtype=float)
    p = np.asarray(psd, dtype=float)
    if not (np.isfinite(smoothing) and smoothing > 0):
        raise ParameterError(f"the hump smoothing must be a positive width in ln f, got {smoothing}")
    step_f = float(np.min(np.diff(f))) if len(f) > 1 else 0.0
    # below HUMP_MIN_BINS bins per smoothing width the "smoothed" spectrum is single noisy bins
    keep = np.isfinite(f) & np.isfinite(p) & (p > 0) & (f >= HUMP_MIN_BINS * step_f / smoothing) & (f > 0)
    if keep.sum() < 8:
        return PeakResult(None, None, None, None, None, "spectrum too short (fewer than 8 positive bins)")
    x, y = np.log(f[keep]), np.log(p[keep])
    step = smoothing / 3.0
    cell = np.floor((x - x[0]) / step).astype(np.int64)
    counts = np.bincount(cell)
    used = counts > 0
    xm = np.bincount(cell, x)[used] / counts[used]
    ym = np.bincount(cell, y)[used] / counts[used]
    if len(xm) < 5:
        return PeakResult(None, None, None, None, None, "spectrum too short for its hump (fewer than 5 cells)")
    with np.errstate(under="ignore"):
        kernel = np.exp(-0.5 * ((xm[:, None] - xm[None, :]) / smoothing) ** 2)
    ys = kernel @ ym / kernel.sum(axis=1)
    k = 1 + int(np.argmax(ys[1:-1]))
    prominence = float(np.exp(ys[k] - ys[:k + 1].min()))
    if prominence < min_prominence:
        return PeakResult(None, None, None, float(np.exp(xm[k])), prominence,
                          f"no hump: the smoothed spectrum rises only {prominence:.2f} x above its minimum below "
                          f"{np.exp(xm[k]):.4g} (< {min_prominence}); it is largest at low frequencies")
    half = ys[k] - np.log(2.0)
    lo, hi = k, k
    while lo > 0 and ys[lo - 1] >= half:
        lo -= 1
    while hi < len(ys) - 1 and ys[hi + 1] >= half:
        hi += 1
    lo, hi = max(0, min(lo, k - 2)), min(len(ys) - 1, max(hi, k + 2))
    c2, c1, _ = np.polyfit(xm[lo:hi + 1], ym[lo:hi + 1], 2)
    vertex = -c1 / (2 * c2) if c2 < 0 else np.nan
    if np.isfinite(vertex) and xm[lo] <= vertex <= xm[hi]:
        centre, sigma = float(np.exp(vertex)), float(np.sqrt(-1.0 / (2 * c2)))
        reason = (f"hump: log-parabola fitted over {hi - lo + 1} cells ({np.exp(xm[lo]):.3g} .. {np.exp(xm[hi]):.3g}) "
                  f"of the spectrum smoothed over {smoothing:g} in ln f")
        width = centre * sigma
    else:
        centre, width = float(np.exp(xm[k])), None
        reason = "hump: the log-parabola has no maximum inside the hump; the smoothed maximum is reported"
    return PeakResult(centre, 2 * np.pi * centre, width, float(np.exp(xm[k])), prominence, reason)
