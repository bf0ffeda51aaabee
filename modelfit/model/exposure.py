"""Sampling a trajectory inside each camera exposure (what both the scenes and the fit need).

A camera frame is an average over its exposure: the shutter is open for ``exposure`` times the
frame interval, centred on the frame time. A simulation resolves that window by saving states every
``save_step`` integrator steps (a divisor of the steps per frame, so the frame states themselves are
among the saved ones) over ``half_window`` steps either side of each frame.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["exposure_sampling", "exposure_windows"]


def exposure_sampling(steps_per_frame: int, exposure: float, samples: int) -> tuple[int, int]:
    """Save step and half-window (integrator steps) that resolve an exposure with about ``samples`` states.

    Parameters
    ----------
    steps_per_frame : int
        Integrator steps between two frames.
    exposure : float
        Shutter time as a fraction of the frame interval (0, 1].
    samples : int
        States wanted inside one exposure (at least this many when the steps per frame allow).

    Returns
    -------
    save_step : int
        A divisor of ``steps_per_frame``.
    half_window : int
        Steps from the frame time to either end of the exposure, a multiple of ``save_step``.

    Examples
    --------
    >>> exposure_sampling(500, 0.5, 7)
    (25, 125)
    """
    target = max(exposure * steps_per_frame / max(samples - 1, 1), 1.0)
    h = max(d for d in range(1, steps_per_frame + 1) if steps_per_frame % d == 0 and d <= target)
    half = int(math.floor(exposure * steps_per_frame / 2 / h + 1e-9)) * h
    return h, half


def exposure_windows(frame_index, save_step: int, half_window: int, n_saved: int) -> np.ndarray:
    """Indices of the saved states inside each frame's exposure, (T, S) (clipped to the saved run).

    Parameters
    ----------
    frame_index : (T,) int array
        Index of each frame's own state among the saved states.
    save_step, half_window : int
        As from :func:`exposure_sampling`.
    n_saved : int
        Number of saved states.

    Examples
    --------
    >>> exposure_windows(np.array([0, 4]), 2, 4, 7).tolist()
    [[0, 0, 0, 1, 2], [2, 3, 4, 5, 6]]
    """
    offsets = np.arange(-half_window // save_step, half_window // save_step + 1)
    return np.clip(np.asarray(frame_index)[:, None] + offsets[None, :], 0, n_saved - 1)
