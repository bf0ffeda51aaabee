"""Sampling a trajectory inside each camera exposure (what both the scenes and the fit need).

A camera frame is an average over its exposure: the shutter is open for ``exposure`` times the
frame interval, centred on the frame time. A simulation resolves that window by saving states every
``save_step`` integrator steps (a divisor of the steps per frame, so the frame states themselves are
among the saved ones) over ``half_window`` steps either side of each frame.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["exposure_sampling", "exposure_windows", "exposure_average"]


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


def exposure_average(u: np.ndarray, theta: np.ndarray, windows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """What a camera records of a trajectory: each frame the average over its exposure.

    Positions are averaged; a polarity is the direction of its mean unit vector over the exposure
    (the axis of a blurred body).

    Parameters
    ----------
    u : (S, N, 2) float array
        Displacements at the saved states.
    theta : (S, N) float array
        Polarity angles at the saved states, radians.
    windows : (T, W) int array
        Saved states inside each frame's exposure (:func:`exposure_windows`).

    Returns
    -------
    u : (T, N, 2) float array
    theta : (T, N) float array
        Wrapped to (-pi, pi].

    Examples
    --------
    >>> u = np.arange(5.0)[:, None, None] * np.ones((5, 1, 2))
    >>> theta = np.linspace(0, 0.4, 5)[:, None]
    >>> avg_u, avg_theta = exposure_average(u, theta, np.array([[1, 2, 3]]))
    >>> avg_u[0, 0].tolist(), round(float(avg_theta[0, 0]), 12)
    ([2.0, 2.0], 0.2)
    """
    acc_u = np.zeros((len(windows),) + u.shape[1:])
    acc_n = np.zeros((len(windows),) + theta.shape[1:], complex)
    for j in range(windows.shape[1]):
        acc_u += u[windows[:, j]]
        acc_n += np.exp(1j * theta[windows[:, j]])
    angle = np.angle(acc_n)
    return acc_u / windows.shape[1], np.where(angle <= -np.pi, np.pi, angle)
