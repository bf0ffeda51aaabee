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

__all__ = ["NoiseModel", "blur_coefficient", "fast_mode_noise"]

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
