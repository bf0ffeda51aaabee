"""The dynamical regime of a ladder from its transverse polarization ``M_perp(t)`` (ndarray core).

The paper describes four regimes of the active ladder: **disordered** (polarities random,
``rms M_perp`` at the random level ``1/sqrt(2N)``), **frozen-polarized** (D = 0: a static bent state,
``|M_perp|`` large and constant, Fig. 2c), **stochastic reversals** (low noise: large-amplitude
reversals of ``M_perp`` whose spectrum is dominated by a low-frequency component, Fig. 3b-c) and the
**noise-induced oscillation** (NICA, label ``"oscillating"``: regular reversals, a spectral peak).
:func:`classify_regime` tells them apart from a gap-free series, in this order, and says
``"undetermined"`` (with the reason) when the record is too short to tell:

1. **Order.** ``rms M_perp`` must exceed the random level by ``ORDER_SIGMAS`` sampling errors
   ``1/sqrt(2N) / sqrt(2 n_eff)`` (``n_eff``: samples over the integrated autocorrelation time) and
   by the factor ``ORDER_MIN_RATIO``; otherwise the ladder is disordered (undetermined when
   ``n_eff < MIN_EFFECTIVE_SAMPLES``).
2. **Reversals**, counted with hysteresis: from above ``+h`` to below ``-h`` or back, with
   ``h = max(1/sqrt(2N), REVERSAL_FRACTION rms M_perp)`` (noise around zero is not a reversal). An
   ordered record without reversal is frozen-polarized (on the time span of the record).
3. **Dwell times**, between successive reversals (the stretches before the first and after the last
   reversal are cut by the record and not used). With fewer than ``MIN_DWELLS`` the record is too
   short to tell reversals from an oscillation: undetermined.
4. **Spectral resolution from the data.** The Welch segment is the default of
   :func:`~hexbug_tracking.spectrum.welch_psd` (a quarter of the series) unless that is too short to
   resolve the reversal frequency ``f_rev = 1 / (2 <dwell>)``; then it spans ``SEGMENT_PERIODS``
   periods ``1 / f_rev``, so that ``f_rev`` sits that many bins above zero with bins below it for
   the prominence test (undetermined if the record is shorter than that). A 4000-time-unit record
   with 9 reversals at f ~ 1.1e-3 is resolved instead of being read as a spectrum without peak.
5. **Crossover between stochastic reversals and oscillation**: the regularity of the dwell times,
   their coefficient of variation ``CV = std / mean`` (1 for memoryless reversals, a Poisson
   process whose spectrum is a Lorentzian without peak; ``1/sqrt(k)`` for a gamma distribution of
   shape ``k``; 0 for a clock), against ``REGULAR_CV`` with its jackknife sampling error ``s``:

   - ``CV > REGULAR_CV + 2 s``: **stochastic reversals**;
   - ``CV < REGULAR_CV - 2 s`` and the spectrum has a peak (:func:`~hexbug_tracking.spectrum.find_peak`,
     prominence at least ``PEAK_MIN_PROMINENCE``) within a factor ``PEAK_MATCH`` of ``f_rev``:
     **oscillating**;
   - otherwise undetermined: too few reversals to place CV on either side, or regular reversals
     without a spectral peak at their frequency.

   Why 0.5: alternating +-1 dwells of independent gamma-distributed durations (an alternating
   renewal process) have the spectrum ``(4 / (mu w^2)) Re[(1 - phi) / (1 + phi)]`` (``phi`` the
   characteristic function of a dwell, ``mu`` its mean): no peak at CV = 1, a peak 1.2x above the
   spectrum below half its frequency at CV = 0.71, 2.7x at CV = 0.5 and 3.9x at CV = 0.45. So
   CV = 0.5 is where the reversals alone begin to make the 4x peak that ``find_peak`` asks for. On
   simulated W = 2, L = 12 ladders (D = 1e-5 ... 3e-2, Pi / omega_1^2 = 1.2 ... 6, about 60 periods
   each) CV falls from 0.9 (Pi near omega_1^2, low noise) to 0.1 (Pi = 6 omega_1^2) while the peak's
   prominence rises from 1 to 10^3; the records with 0.45 < CV < 0.56 have prominences 2 to 6.

All inputs must be gap-free (no NaN).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ParameterError
from .spectrum import PEAK_MIN_PROMINENCE, PeakResult, PSDResult, find_peak, is_constant, welch_psd

__all__ = ["REGIMES", "Regime", "DwellTimes", "classify_regime", "dwell_times", "reversal_indices",
           "count_reversals", "integrated_autocorrelation_time", "spectral_segment",
           "ORDER_SIGMAS", "ORDER_MIN_RATIO", "MIN_EFFECTIVE_SAMPLES", "REVERSAL_FRACTION", "MIN_DWELLS",
           "SEGMENT_PERIODS", "REGULAR_CV", "PEAK_MATCH"]

#: Every label :func:`classify_regime` returns; "oscillating" is the noise-induced oscillation (NICA).
REGIMES = ("disordered", "frozen-polarized", "stochastic-reversals", "oscillating", "undetermined")
#: "Ordered" when rms M_perp exceeds the random level 1/sqrt(2N) by this many sampling errors ...
ORDER_SIGMAS = 3.0
#: ... and by at least this factor (i.e. <M_perp^2> at least twice the random value).
ORDER_MIN_RATIO = np.sqrt(2.0)
#: Fewer independent samples than this cannot tell order from chance.
MIN_EFFECTIVE_SAMPLES = 10
#: Hysteresis of a reversal: +-max(1/sqrt(2N), this fraction of rms M_perp).
REVERSAL_FRACTION = 0.5
#: Complete dwell times needed to tell stochastic reversals from an oscillation.
MIN_DWELLS = 5
#: The Welch segment spans at least this many reversal periods.
SEGMENT_PERIODS = 4
#: Crossover: dwell times more regular than this coefficient of variation are an oscillation.
REGULAR_CV = 0.5
#: The spectral peak of an oscillation lies within this factor of the reversal frequency.
PEAK_MATCH = 2.0


@dataclass(frozen=True)
class DwellTimes:
    """Reversals of a series and the dwell times between them.

    Attributes
    ----------
    threshold : float
        Hysteresis ``h`` of a reversal.
    reversals : (R,) int array
        Sample indices where each reversal completes (the series first passes the far threshold).
    times : (R - 1,) float array
        Complete dwell times, units of time (samples / ``fs``).
    mean, cv, cv_error : float or None
        Mean dwell time, coefficient of variation std / mean and its jackknife standard error
        (None with fewer than 2, resp. 3, dwell times).
    """

    threshold: float
    reversals: np.ndarray
    times: np.ndarray
    mean: float | None
    cv: float | None
    cv_error: float | None

    @property
    def n_reversals(self) -> int:
        return int(len(self.reversals))

    @property
    def reversal_frequency(self) -> float | None:
        """``1 / (2 <dwell>)``: a full period holds two reversals."""
        return None if self.mean is None else 0.5 / self.mean


@dataclass(frozen=True, eq=False)
class Regime:
    """The regime of a series and everything that decided it.

    Attributes
    ----------
    regime : str
        One of :data:`REGIMES`.
    reason : str
        One line with the numbers that decided.
    psd : PSDResult
        The Welch spectrum at the resolution chosen from the data (or given).
    peak : PeakResult
        Its largest interior peak, or why there is none.
    dwell : DwellTimes
    summary : dict
        JSON-ready numbers: ``regime``, ``regime_reason``, ``ordered``, ``random_level``,
        ``rms_sampling_error``, ``order_threshold``, ``autocorrelation_time_frames``, ``n_effective``,
        ``n_reversals``, ``reversal_threshold``, ``n_dwell_times``, ``dwell_time_mean``,
        ``dwell_time_cv``, ``dwell_time_cv_error``, ``reversal_frequency``, ``regular_cv``,
        ``psd_nperseg_reason``, ``angular_increment_rms`` (None when unknown).
    """

    regime: str
    reason: str
    psd: PSDResult
    peak: PeakResult
    dwell: DwellTimes
    summary: dict


def integrated_autocorrelation_time(x) -> float:
    """Integrated autocorrelation time ``1 + 2 sum rho(lag)`` in samples (sum up to the first
    lag where the autocorrelation is not positive); 1 for a constant series."""
    x = np.asarray(x, dtype=float)
    if len(x) < 3 or is_constant(x):
        return 1.0
    x = x - x.mean()
    var = float(np.dot(x, x))
    n = len(x)
    spec = np.fft.rfft(x, 2 * n)
    acf = np.fft.irfft(spec * np.conj(spec))[: n // 2] / var
    nonpos = np.flatnonzero(acf[1:] <= 0)
    stop = 1 + (int(nonpos[0]) if len(nonpos) else len(acf) - 1)
    return float(max(1.0, 1.0 + 2.0 * np.sum(acf[1:stop])))


def reversal_indices(x, threshold: float) -> np.ndarray:
    """Sample indices where ``x`` completes a reversal: it reaches below ``-threshold`` after last
    being above ``+threshold``, or the reverse (hysteresis)."""
    x = np.asarray(x, dtype=float)
    side = np.where(x > threshold, 1, np.where(x < -threshold, -1, 0))
    idx = np.flatnonzero(side)
    states = side[idx]
    return idx[1:][states[1:] != states[:-1]]


def count_reversals(x, threshold: float) -> int:
    """Number of sign reversals of ``x`` with hysteresis at ``+-threshold`` (:func:`reversal_indices`)."""
    return int(len(reversal_indices(x, threshold)))


def dwell_times(x, *, threshold: float, fs: float = 1.0) -> DwellTimes:
    """Reversals of ``x`` (hysteresis ``+-threshold``) and the complete dwell times between them.

    Parameters
    ----------
    x : (T,) float array
    threshold : float
    fs : float
        Samples per time unit (dwell times come out in time units).

    Returns
    -------
    DwellTimes

    Examples
    --------
    >>> import numpy as np
    >>> x = np.sign(np.sin(2 * np.pi * np.arange(1000) / 100.0 + 0.1))  # a square wave, period 100
    >>> d = dwell_times(x, threshold=0.5)
    >>> d.n_reversals, float(d.mean), float(d.cv), float(d.reversal_frequency)
    (20, 50.0, 0.0, 0.01)
    """
    rev = reversal_indices(x, threshold)
    times = np.diff(rev) / float(fs)
    mean = float(times.mean()) if len(times) >= 2 else None
    cv = cv_err = None
    if len(times) >= 3:
        cv = float(times.std() / times.mean())
        n = len(times)
        s1, s2 = times.sum(), np.sum(times ** 2)
        loo_mean = (s1 - times) / (n - 1)
        loo_var = np.maximum((s2 - times ** 2) / (n - 1) - loo_mean ** 2, 0.0)
        loo_cv = np.sqrt(loo_var) / loo_mean
        cv_err = float(np.sqrt((n - 1) / n * np.sum((loo_cv - loo_cv.mean()) ** 2)))
    return DwellTimes(float(threshold), rev, times, mean, cv, cv_err)


def spectral_segment(n_samples: int, *, fs: float, dwell: DwellTimes | None) -> tuple[int, str, bool]:
    """The Welch segment (samples) that resolves the reversal frequency of ``dwell``.

    Returns
    -------
    nperseg : int
    reason : str
    resolved : bool
        False when even the whole record spans fewer than ``SEGMENT_PERIODS`` reversal periods.
    """
    n = int(n_samples)
    default = n // 4 if n <= 32768 else max(8192, n // 16)
    default = min(n, max(16, default))
    if dwell is None or dwell.reversal_frequency is None or len(dwell.times) < MIN_DWELLS:
        return default, "default (a quarter of the series, or 1/16 beyond 32768 samples)", True
    needed = int(np.ceil(SEGMENT_PERIODS * fs / dwell.reversal_frequency))
    if needed <= default:
        return default, (f"default: it spans {default * dwell.reversal_frequency / fs:.3g} reversal periods "
                         f"(>= {SEGMENT_PERIODS})"), True
    if needed <= n:
        return needed, (f"{SEGMENT_PERIODS} reversal periods 2 <dwell> = {2 * dwell.mean:.4g} (the default "
                        f"{default} samples would resolve only {default * dwell.reversal_frequency / fs:.2g})"), True
    return n, (f"the whole record: it spans only {n * dwell.reversal_frequency / fs:.2g} reversal periods "
               f"(< {SEGMENT_PERIODS})"), False


def classify_regime(m_perp, *, fs: float, n_nodes: int, nperseg: int | None = None,
                    angular_increments=None) -> Regime:
    """Regime of the ladder from its transverse polarization (see the module docstring).

    Parameters
    ----------
    m_perp : (T,) float array
        Gap-free transverse polarization.
    fs : float
        Samples per time unit (frames per second for a video, per model time unit for a simulation).
    n_nodes : int
        N (the random level is ``1/sqrt(2N)``).
    nperseg : int, optional
        Welch segment in samples; default chosen from the data (step 4).
    angular_increments : (T-1, N) float array, optional
        Frame-to-frame polarity increments wrapped to (-pi, pi], radians; NaN allowed (ignored).
        Only reported (``angular_increment_rms``: how much the polarities still move).

    Returns
    -------
    Regime

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(1)
    >>> classify_regime(rng.normal(0, 1 / np.sqrt(48), 2000), fs=1.0, n_nodes=24).regime  # random polarities
    'disordered'
    >>> t = np.arange(20000) / 10.0                       # 40 periods of a noisy oscillation, f = 0.02
    >>> m = 0.8 * np.sin(2 * np.pi * 0.02 * t + 0.3 * rng.standard_normal(t.size).cumsum() / 30)
    >>> r = classify_regime(m + 0.05 * rng.standard_normal(t.size), fs=10.0, n_nodes=24)
    >>> r.regime, round(r.peak.frequency, 3), r.dwell.cv < 0.2
    ('oscillating', 0.02, True)
    >>> short = classify_regime(m[:1000], fs=10.0, n_nodes=24)   # two periods: too short to tell
    >>> short.regime, short.summary["n_dwell_times"]
    ('undetermined', 2)
    """
    m = np.asarray(m_perp, dtype=float)
    if m.ndim != 1 or not np.all(np.isfinite(m)):
        raise ParameterError("the regime needs a gap-free 1-D M_perp series (no NaN)")
    if not (np.isfinite(fs) and fs > 0):
        raise ParameterError(f"the sampling rate must be positive, got {fs}")
    if int(n_nodes) < 1:
        raise ParameterError(f"n_nodes must be >= 1, got {n_nodes}")
    level = 1.0 / np.sqrt(2 * int(n_nodes))
    rms = float(np.sqrt(np.mean(m ** 2)))
    tau = integrated_autocorrelation_time(m)
    n_eff = max(1.0, len(m) / tau)
    err = level / np.sqrt(2 * n_eff)
    threshold = max(level + ORDER_SIGMAS * err, ORDER_MIN_RATIO * level)
    ordered = rms > threshold
    dwell = dwell_times(m, threshold=max(level, REVERSAL_FRACTION * rms), fs=fs)
    if nperseg is None:
        nperseg, seg_reason, resolved = spectral_segment(len(m), fs=fs, dwell=dwell if ordered else None)
    else:
        seg_reason, resolved = "given", True
    psd = welch_psd(m, fs=fs, nperseg=nperseg)
    peak = find_peak(psd.frequency, psd.psd)
    regime, reason = _decide(rms, threshold, level, n_eff, ordered, dwell, peak, resolved, seg_reason)
    inc_rms = None
    if angular_increments is not None:
        inc = np.asarray(angular_increments, dtype=float)
        inc = inc[np.isfinite(inc)]
        inc_rms = float(np.sqrt(np.mean(inc ** 2))) if inc.size else None
    summary = {"regime": regime, "regime_reason": reason, "ordered": bool(ordered), "random_level": level,
               "rms_sampling_error": float(err), "order_threshold": float(threshold),
               "autocorrelation_time_frames": tau, "n_effective": float(n_eff), "n_reversals": dwell.n_reversals,
               "reversal_threshold": dwell.threshold, "n_dwell_times": int(len(dwell.times)),
               "dwell_time_mean": dwell.mean, "dwell_time_cv": dwell.cv, "dwell_time_cv_error": dwell.cv_error,
               "reversal_frequency": dwell.reversal_frequency, "regular_cv": REGULAR_CV,
               "psd_nperseg_reason": seg_reason, "angular_increment_rms": inc_rms}
    return Regime(regime, reason, psd, peak, dwell, summary)


def _decide(rms, threshold, level, n_eff, ordered, dwell: DwellTimes, peak: PeakResult, resolved, seg_reason):
    head = f"rms M_perp = {rms:.3f}"
    if not ordered:
        if n_eff < MIN_EFFECTIVE_SAMPLES:
            return "undetermined", (f"{head} is not above {threshold:.3f}, but the record holds only "
                                    f"{n_eff:.1f} independent samples (< {MIN_EFFECTIVE_SAMPLES}) to tell order "
                                    "from chance")
        return "disordered", f"{head} is not above the random level {level:.3f} (threshold {threshold:.3f})"
    head = f"{head} > {threshold:.3f}"
    if dwell.n_reversals == 0:
        return "frozen-polarized", f"{head}, no reversal of M_perp (hysteresis +-{dwell.threshold:.3f}) in the record"
    n_dw = len(dwell.times)
    if n_dw < MIN_DWELLS:
        return "undetermined", (f"{head}, but {dwell.n_reversals} reversal(s) give {n_dw} complete "
                                f"dwell time(s) (< {MIN_DWELLS}): the record is too short to tell stochastic "
                                "reversals from an oscillation")
    if not resolved:
        return "undetermined", f"{head}; Welch segment: {seg_reason}"
    cv, s = dwell.cv, dwell.cv_error
    stats = f"{n_dw} dwell times, CV = {cv:.2f} +- {s:.2f}"
    f_rev = dwell.reversal_frequency
    if cv > REGULAR_CV + 2 * s:
        return "stochastic-reversals", (f"{head}, {stats} > {REGULAR_CV} (close to memoryless reversals)"
                                        + (f"; spectral peak at {peak.frequency:.4g}" if peak else "; no spectral peak"))
    if cv >= REGULAR_CV - 2 * s:
        return "undetermined", (f"{head}, {stats} is within 2 sampling errors of the crossover "
                                f"{REGULAR_CV}: too few reversals to tell")
    if peak and abs(np.log(peak.frequency / f_rev)) <= np.log(PEAK_MATCH):
        return "oscillating", (f"{head}, regular reversals ({stats} < {REGULAR_CV}) and a spectral peak at "
                               f"{peak.frequency:.4g} (prominence {peak.prominence:.1f}, reversal frequency "
                               f"{f_rev:.4g})")
    why = (f"the spectral peak at {peak.frequency:.4g} is not within x{PEAK_MATCH:g} of the reversal frequency "
           f"{f_rev:.4g}") if peak else f"no spectral peak (prominence >= {PEAK_MIN_PROMINENCE:g}): {peak.reason}"
    return "undetermined", f"{head}, regular reversals ({stats}) but {why}"
