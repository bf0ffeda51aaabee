"""What the camera adds to the motion: exposure averaging and localization noise (the fit's noise model).

A frame is an average over the exposure (a fraction ``e`` of the frame interval ``dt``, centred on the
frame time), and every measured angle and position carries a localization error. For the diffusive
part of an angle, the increments ``d_t = theta_{t+1} - theta_t`` between frames then have (the
single-particle-tracking results of Berglund 2010, Vestergaard, Blainey & Flyvbjerg 2014)::

    <d_t^2>         = 2 D_r dt (1 - 2 R) + 2 sigma^2
    <d_t d_{t+1}>   = 2 D_r dt R - sigma^2                 R = e / 6 (a uniform shutter)
    <d_t d_{t+k}>   = 0 for k >= 2

so ``<d^2> + 2 <d d'> = 2 D_r dt`` whatever the blur and the noise. The video codec adds an error
correlated over several frames: H.264's inter-frame prediction carries part of a frame's picture
over from its neighbours, so tracked angles lag the truth (bench_fit_video's camera scene at quality
81: increments 0.94 x the true ones, angle errors of 1.7 deg with autocorrelation 0.17, 0.09, 0.05,
0.04 at lags 1-4; the same frames in MJPG: slope 1.000, 0.2 deg, white). For any stationary error
``<d_t d_{t+k}>`` sums to zero over the lags (the increments of a stationary series telescope), so the
*long-run variance* ``<d^2> + 2 sum_{k=1..K} <d_t d_{t+k}> = 2 D_r dt`` holds for blur, white noise and
such correlated errors alike, up to the error correlation beyond ``K``
(:data:`~modelfit.fit._kernels.ANGLE_LAGS` = 4: on that scene the ratio to the truth's is 0.965 with
lag 1 only, 0.994 with 4): the *covariance-based* estimator of the direct fit
(``estimator="covariance"``), applied to the residuals of the angle regression. It needs neither the
exposure nor the noise; they enter only through the lag-1 term, so one of them follows from the
other: the angular noise from a known exposure, or the exposure from the tracker's own
``sigma_theta`` (per-row quality columns of the tracks table). Without either, the fit assumes the
given or default exposure and says so.

The *variance* estimator (``<d^2> = 2 D_r dt``, about three times as precise: each extra lag adds
the sampling noise of one autocovariance) is exact only for records without blur or noise: the
simulator's, a scene's ground truth (exact records,
:attr:`hexbug_tracking.io.metadata.Metadata.is_exact`), where it is kept unless the lag-1
autocovariance shows localization noise.

The position noise is estimated from the fastest modes' residuals of the position fit: a fast mode
follows the polarities quasi-statically, so the model is nearly exact for it at the frame times
(on the bundled scene's exact truth, 0.008 px rms against 0.3 px for the slowest mode), and its
residual is the localization noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["NoiseModel", "blur_coefficient", "fast_mode_noise", "noise_precision_bound"]

#: The fastest this fraction of the modes gives the position-noise estimate.
FAST_MODE_FRACTION = 0.25


@dataclass(frozen=True)
class NoiseModel:
    """The noise model the fit used: each part, its size and where it came from.

    Attributes
    ----------
    estimator : {"covariance", "variance"}
        How ``D_r`` came from the angle increments (see the module docstring).
    exposure : float
        Exposure as a fraction of the frame interval, used for the replicas of step 2.
    exposure_source : str
    sigma_theta : float
        Angular localization noise, rad.
    sigma_theta_source : str
    sigma_xy : float
        Position localization noise per coordinate, units of the tracks.
    sigma_xy_source : str
    notes : tuple of str
        What the data say against the assumptions (e.g. more temporal smoothing than the exposure
        explains).
    """

    estimator: str
    exposure: float
    exposure_source: str
    sigma_theta: float
    sigma_theta_source: str
    sigma_xy: float
    sigma_xy_source: str
    notes: tuple = field(default_factory=tuple)

    def to_dict(self) -> dict:
        return {"estimator": self.estimator, "exposure": self.exposure, "exposure_source": self.exposure_source,
                "sigma_theta": self.sigma_theta, "sigma_theta_unit": "rad",
                "sigma_theta_source": self.sigma_theta_source, "sigma_xy": self.sigma_xy,
                "sigma_xy_source": self.sigma_xy_source, "notes": list(self.notes)}


def blur_coefficient(exposure: float) -> float:
    """Berglund's motion-blur coefficient ``R`` of a uniform shutter open ``exposure`` of the frame interval.

    Examples
    --------
    >>> blur_coefficient(1.0), blur_coefficient(0.0)
    (0.16666666666666666, 0.0)
    """
    return float(exposure) / 6.0


def noise_precision_bound(noise_ratio: float, exposure: float = 0.0, *, error_lags: int = 0,
                          sigma_known: bool = False) -> float:
    """The least standard error of ``D_r`` from a camera's angle increments, relative to exact records.

    The increments of a diffusing angle filmed with blur and white localization noise are a Gaussian
    MA(1) series with the covariances of the module docstring; its spectral density per ``2 D_r dt``
    is ``s(w) = (1 - 2 R + 2 R cos w) + eps (1 - cos w)``, ``eps = sigma^2 / (D_r dt)``. Whittle's
    Fisher information per increment about ``D_r`` is ``<(ds/dD / s)^2> / 2`` over the frequencies;
    without blur and noise it is ``1 / (2 D_r^2)``, the information of the exact records, whose
    estimator (the variance) reaches it. The bound is the square root of their ratio: no unbiased
    estimator from the camera's increments has a standard error below ``bound`` times what the
    exact records allow. What is not known beforehand costs information (the efficient information
    of ``D_r``, the rest nuisance parameters): the noise's size (the fit estimates it, or the
    exposure, from the same increments) and, with ``error_lags`` K, the tracking error's
    autocovariances up to lag K (a codec's correlated errors; their increments are correlated up
    to lag K + 1, the long-run variance of the direct fit takes ``K + 1 =``
    :data:`~modelfit.fit._kernels.ANGLE_LAGS` lags). Without noise or blur the bound is then
    ``sqrt(3 + 2 K)``, what that long-run variance reaches: its ``2 (K + 1)`` autocovariances each
    add the sampling noise of one more variance.

    The drift of the model (the polarity's turn towards its displacement) leaves the bound of the
    exact records unchanged to leading order (the variance of a Gaussian regression is orthogonal
    to its mean parameters). The positions carry further information about the polarities, which
    this bound on the angles alone leaves out.

    Parameters
    ----------
    noise_ratio : float
        ``eps = sigma_theta^2 / (D_r dt)``: the angular localization variance (rad^2) over the
        diffusion of one frame interval ``dt``; >= 0.
    exposure : float
        Exposure as a fraction of the frame interval, 0..1.
    error_lags : int
        Lags of the tracking error's autocovariance that are unknown besides its variance (0: a
        white error).
    sigma_known : bool
        The white noise's size known beforehand (no nuisance parameter; ``error_lags`` must be 0).

    Returns
    -------
    float
        >= 1; 1 for exact records (``noise_ratio`` 0 and ``sigma_known``).

    Examples
    --------
    Without blur and with the noise known, ``(1 + 2 eps)^(3/4) / (1 + eps)^(1/2)``:

    >>> round(noise_precision_bound(2.6, sigma_known=True), 4), round(6.2 ** 0.75 / 3.6 ** 0.5, 4)
    (2.0708, 2.0708)
    >>> round(noise_precision_bound(2.6), 2), round(noise_precision_bound(0.0, error_lags=3), 4)
    (2.45, 3.0)
    """
    if not (noise_ratio >= 0 and 0 <= exposure <= 1 and error_lags >= 0 and not (sigma_known and error_lags)):
        raise ValueError(f"need noise_ratio >= 0, 0 <= exposure <= 1 and error_lags >= 0 (0 with sigma_known), "
                         f"got {noise_ratio}, {exposure}, {error_lags}")
    w = np.linspace(0.0, np.pi, 4097)  # the integrand is smooth and even: Simpson is exact enough
    weights = np.ones_like(w)
    weights[1:-1:2], weights[2:-1:2] = 4.0, 2.0
    weights /= weights.sum()
    blur = blur_coefficient(exposure)
    diffusion = 1 - 2 * blur + 2 * blur * np.cos(w)  # d s / d(D_r dt)
    s = diffusion + noise_ratio * (1 - np.cos(w))
    # d s / d c_k of the error's autocovariance c_k (k = 0: its variance), up to constant factors
    nuisance = [] if sigma_known else [(1 - np.cos(w)) * np.cos(k * w) for k in range(error_lags + 1)]
    scores = np.array([diffusion, *nuisance]) / s
    fisher = (scores * weights) @ scores.T  # per increment, relative to the exact records' (units of D_r)
    return float(max(1.0, math.sqrt(np.linalg.inv(fisher)[0, 0])))


def fast_mode_noise(residual: np.ndarray, observed: np.ndarray, rates_dt: np.ndarray) -> float:
    """Localization-noise variance from the position residuals of the fastest modes.

    Parameters
    ----------
    residual : (T, K) float array
        Data minus model of each mode.
    observed : (T,) bool array
        Frames where the residual is defined.
    rates_dt : (K,) float array
        Relaxation rate of each mode times the frame interval.

    Returns
    -------
    float
        Mean square residual over the fastest :data:`FAST_MODE_FRACTION` of the modes (at least
        two): the noise variance per coordinate, units of the tracks squared (NaN without data).

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> residual = np.column_stack([np.cumsum(rng.normal(size=2000)), rng.normal(0, 0.1, (2000, 3))])
    >>> round(fast_mode_noise(residual, np.ones(2000, bool), np.array([0.01, 5.0, 8.0, 9.0])) ** 0.5, 2)
    0.1
    """
    fast = np.argsort(rates_dt)[::-1][:max(2, int(round(FAST_MODE_FRACTION * len(rates_dt))))]
    if not observed.any():
        return math.nan
    return float(np.mean(residual[observed][:, fast] ** 2))
