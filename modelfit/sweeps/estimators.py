"""Small estimators of the paper report (:mod:`modelfit.sweeps.report`): crossings, power laws,
extrapolations and transition widths, each with its sampling error, and averages over replicas.

Every function takes plain arrays; NaN entries (a replica without a peak, say) are left out.
Errors are one standard error: of the mean over replicas (:func:`by_point`), or from the
covariance of a weighted least-squares fit whose weights are those standard errors.
"""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
from scipy.optimize import OptimizeWarning, curve_fit

__all__ = ["crossing_point", "power_law_fit", "linear_extrapolation", "logistic_fit", "by_point", "mean_spectrum"]


def crossing_point(x, y, level) -> float:
    """First ``x`` where ``y`` (sampled at increasing ``x``) crosses ``level`` upwards (linear interpolation); NaN if never."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    above = np.flatnonzero((y[:-1] < level) & (y[1:] >= level))
    if not len(above):
        return float("nan")
    i = above[0]
    return float(x[i] + (level - y[i]) * (x[i + 1] - x[i]) / (y[i + 1] - y[i]))


def _line_fit(x, y, sigma=None):
    """Weighted least squares ``y = a + b x``: ``(a, b, cov)``, the covariance from the weights when
    ``sigma`` is given (absolute errors), else scaled by the residuals."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    design = np.column_stack([np.ones_like(x), x])
    if sigma is None:
        coef, *_ = np.linalg.lstsq(design, y, rcond=None)
        dof = max(len(x) - 2, 1)
        resid = y - design @ coef
        cov = np.linalg.inv(design.T @ design) * float(resid @ resid) / dof
    else:
        w = 1.0 / np.asarray(sigma, float) ** 2
        a = design.T @ (design * w[:, None])
        coef = np.linalg.solve(a, design.T @ (w * y))
        cov = np.linalg.inv(a)
    return float(coef[0]), float(coef[1]), cov


def _usable_errors(err, ok):
    """The errors of the selected points when every one is positive and finite, else None."""
    if err is None:
        return None
    e = np.asarray(err, float)[ok]
    return e if np.all(np.isfinite(e) & (e > 0)) else None


def power_law_fit(x, y, yerr=None) -> tuple[float, float, float]:
    """Fit ``log y = a + b log x``: returns ``(b, standard error of b, exp(a))``; NaN with < 3 points.

    With ``yerr`` (standard errors of ``y``, all positive), a weighted fit in ``log y`` with errors
    ``yerr / y`` and the error of ``b`` from those; otherwise an unweighted fit with the error from
    the scatter.
    """
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y) & (x > 0) & (y > 0)
    if ok.sum() < 3:
        return float("nan"), float("nan"), float("nan")
    err = _usable_errors(yerr, ok)
    a, b, cov = _line_fit(np.log(x[ok]), np.log(y[ok]), None if err is None else err / y[ok])
    return b, float(np.sqrt(cov[1, 1])), float(np.exp(a))


def linear_extrapolation(x, y, yerr=None, *, at: float = 0.0) -> tuple[float, float, float, float]:
    """Straight line through ``(x, y)`` (weighted by ``yerr`` when given) evaluated at ``at``.

    Returns ``(value, error, slope, slope error)``; NaN with fewer than 2 points (3 unweighted).
    """
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    err = _usable_errors(yerr, ok)
    if ok.sum() < (2 if err is not None else 3):
        return (float("nan"),) * 4
    a, b, cov = _line_fit(x[ok], y[ok], err)
    g = np.array([1.0, at])
    return a + b * at, float(np.sqrt(g @ cov @ g)), b, float(np.sqrt(cov[1, 1]))


def _logistic(x, base, top, centre, width):
    with np.errstate(over="ignore", under="ignore"):
        return base + (top - base) / (1.0 + np.exp(-(x - centre) / width))


def logistic_fit(x, y, yerr=None) -> dict:
    """Fit ``y = base + (top - base) / (1 + exp(-(x - centre) / width))`` to a transition curve.

    Returns
    -------
    dict
        ``base``, ``top``, ``centre``, ``width`` and their errors (``*_err``); NaN when the fit
        does not converge or fewer than 5 points are finite. ``width`` is the logistic scale: the
        10-90 % rise takes ``4.39 width``; the slope at the centre is ``(top - base) / (4 width)``.
    """
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    keys = ("base", "top", "centre", "width")
    nan = {**{k: float("nan") for k in keys}, **{f"{k}_err": float("nan") for k in keys}}
    if ok.sum() < 5:
        return nan
    x, y = x[ok], y[ok]
    err = _usable_errors(yerr, ok)
    mid = 0.5 * (y.min() + y.max())
    p0 = (y.min(), y.max(), float(x[np.argmin(np.abs(y - mid))]), 0.1 * float(np.ptp(x)))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", OptimizeWarning)
            popt, pcov = curve_fit(_logistic, x, y, p0=p0, sigma=err, absolute_sigma=err is not None,
                                   bounds=([-np.inf, -np.inf, x.min(), 1e-6 * np.ptp(x)],
                                           [np.inf, np.inf, x.max(), np.ptp(x)]), maxfev=20000)
    except (RuntimeError, ValueError, OptimizeWarning):
        return nan
    perr = np.sqrt(np.diag(pcov))
    return {**dict(zip(keys, map(float, popt))), **{f"{k}_err": float(e) for k, e in zip(keys, perr)}}


def by_point(table: pd.DataFrame, keys, columns) -> pd.DataFrame:
    """Mean and standard error over replicas of ``columns`` for each point ``keys`` (finished tasks).

    NaN values (e.g. a replica without a peak) are left out of that column's mean; ``n`` counts the
    replicas of the point and ``<column>_n`` the finite values of each column.
    """
    ok = table[table["status"] == "ok"]
    groups = ok.groupby(list(keys), sort=True)
    out = groups[list(columns)].mean()
    count = groups[list(columns)].count()
    err = groups[list(columns)].std(ddof=1) / np.sqrt(count.where(count > 0))
    out = out.join(err.add_suffix("_err")).join(count.add_suffix("_n")).join(groups.size().rename("n"))
    return out.reset_index()


def mean_spectrum(table: pd.DataFrame, spectrum: pd.DataFrame, mask) -> tuple[np.ndarray, np.ndarray]:
    """The spectrum averaged over the finished tasks selected by ``mask`` (same frequency grid)."""
    ids = table.loc[mask & (table["status"] == "ok"), "task_id"]
    parts = spectrum[spectrum["task_id"].isin(ids)]
    mean = parts.groupby("frequency", sort=True)["psd"].mean()
    return mean.index.to_numpy(), mean.to_numpy()
