"""Sine and cosine of polarity angles, and the angle of a unit vector: compiled, numpy as reference.

Every observable of a polarity field starts from ``cos theta`` and ``sin theta`` (the unit vectors),
and numpy's float64 ``sin`` and ``cos`` run at about 11 ns per value on this suite's machines: on a
1e4-frame, 24-node record they cost more than the mode projections. :func:`sin_cos` evaluates both
in one pass that LLVM vectorises (about 2 ns per value): Cody-Waite reduction by ``pi/2`` in three
parts and the minimax polynomials of fdlibm's ``__kernel_sin`` and ``__kernel_cos`` on
``[-pi/4, pi/4]``; within 1 ulp of numpy's values for ``|theta| <= 2 pi`` and 2 ulp up to
:data:`REDUCTION_MAX` (absolute error <= 1.2e-16, tested), NaN stays NaN. Larger angles (never a
polarity) go to numpy.

:func:`atan2_scalar` is the angle of a vector for compiled kernels (the simulator forms ``theta``
from its unit vectors at every saved state): fdlibm's ``atan`` reduction and polynomial on
``[0, 1]``, then the octant; within 2 ulp of ``np.arctan2`` (tested), about 2 ns against 20 ns for
the libm call numba makes.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["sin_cos", "sin_cos_numpy", "sin_cos_scalar", "atan2_scalar", "REDUCTION_MAX"]

#: Largest |angle| (radians) the three-part reduction keeps within an ulp; beyond it numpy is used.
REDUCTION_MAX = 1e5

_TWO_OVER_PI = 6.36619772367581382433e-01
_PIO2_1 = 1.57079632673412561417e+00    # the first 33 bits of pi/2
_PIO2_2 = 6.07710050630396597660e-11    # the next 33 bits
_PIO2_2T = 2.02226624879595063154e-21   # pi/2 - _PIO2_1 - _PIO2_2
_S = (-1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04,
      2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10)
_C = (4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05,
      -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11)
S1, S2, S3, S4, S5, S6 = _S
C1, C2, C3, C4, C5, C6 = _C


@numba.njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def sin_cos_scalar(v):
    """``(sin v, cos v)`` for ``|v| <= REDUCTION_MAX`` (the kernel of :func:`sin_cos`, for other kernels)."""
    k = math.floor(v * _TWO_OVER_PI + 0.5)                 # nearest multiple of pi/2
    r = ((v - k * _PIO2_1) - k * _PIO2_2) - k * _PIO2_2T   # |r| <= pi/4
    z = r * r
    sn = r + r * z * (S1 + z * (S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)))))
    hz = 0.5 * z
    one_m = 1.0 - hz
    cs = one_m + (((1.0 - one_m) - hz) + z * z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6))))))
    q = k - 4.0 * math.floor(k * 0.25)                     # quadrant 0..3
    odd = (q == 1.0) | (q == 3.0)
    s_ = cs if odd else sn
    c_ = sn if odd else cs
    return (-s_ if q >= 2.0 else s_), (-c_ if (q == 1.0) | (q == 2.0) else c_)


@numba.njit(cache=True, error_model="numpy", fastmath={"contract"})
def _sin_cos_kernel(x, s_out, c_out):
    """Fills both outputs; False if some |x| > REDUCTION_MAX (the caller then uses numpy)."""
    inside = True
    for i in range(x.size):
        v = x[i]
        inside &= not (abs(v) > REDUCTION_MAX)   # NaN passes
        s_out[i], c_out[i] = sin_cos_scalar(v)
    return inside


def sin_cos_numpy(theta):
    """Reference of :func:`sin_cos`: ``np.sin(theta), np.cos(theta)``."""
    theta = np.asarray(theta, dtype=float)
    return np.sin(theta), np.cos(theta)


def sin_cos(theta):
    """``sin theta`` and ``cos theta`` of an array of angles, in one compiled pass.

    Parameters
    ----------
    theta : float array, any shape
        Radians; NaN gives NaN.

    Returns
    -------
    sin, cos : float arrays of the same shape
        Within 1 ulp of ``np.sin``, ``np.cos`` for ``|theta| <= 2 pi`` (see the module docstring).

    Examples
    --------
    >>> s, c = sin_cos(np.array([0.0, np.pi / 2, -np.pi / 3, np.nan]))
    >>> s.round(12).tolist(), c.round(12).tolist()
    ([0.0, 1.0, -0.866025403784, nan], [1.0, 0.0, 0.5, nan])
    """
    theta = np.asarray(theta, dtype=float)
    flat = np.ascontiguousarray(theta).ravel()
    s, c = np.empty_like(flat), np.empty_like(flat)
    if not _sin_cos_kernel(flat, s, c):
        return sin_cos_numpy(theta)
    return s.reshape(theta.shape), c.reshape(theta.shape)


_AT = (3.33333333333329318027e-01, -1.99999999998764832476e-01, 1.42857142725034663711e-01,
       -1.11111104054623557880e-01, 9.09088713343650656196e-02, -7.69187620504482999495e-02,
       6.66107313738753120669e-02, -5.83357013379057348645e-02, 4.97687799461593236017e-02,
       -3.65315727442169155270e-02, 1.62858201153657823623e-02)
A0, A1, A2, A3, A4, A5, A6, A7, A8, A9, A10 = _AT
_ATAN_HALF_HI, _ATAN_HALF_LO = 4.63647609000806093515e-01, 2.26987774529616870924e-17   # atan(1/2)
_ATAN_ONE_HI, _ATAN_ONE_LO = 7.85398163397448278999e-01, 3.06161699786838301793e-17     # atan(1)
_PIO2_HI, _PIO2_LO = 1.57079632679489655800e+00, 6.12323399573676603587e-17
_PI_HI, _PI_LO = 3.1415926535897931160e+00, 1.2246467991473531772e-16


@numba.njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def _atan_unit(t):
    """atan(t) for 0 <= t <= 1: fdlibm's reduction to |x| < 7/16 and its polynomial."""
    hi = 0.0
    lo = 0.0
    reduced = True
    if t < 0.4375:
        x = t
        reduced = False
    elif t < 0.6875:
        x = (2.0 * t - 1.0) / (2.0 + t)
        hi, lo = _ATAN_HALF_HI, _ATAN_HALF_LO
    else:
        x = (t - 1.0) / (t + 1.0)
        hi, lo = _ATAN_ONE_HI, _ATAN_ONE_LO
    z = x * x
    w = z * z
    s1 = z * (A0 + w * (A2 + w * (A4 + w * (A6 + w * (A8 + w * A10)))))
    s2 = w * (A1 + w * (A3 + w * (A5 + w * (A7 + w * A9))))
    if reduced:
        return hi - ((x * (s1 + s2) - lo) - x)
    return x - x * (s1 + s2)


@numba.njit(cache=True, inline="always", error_model="numpy", fastmath={"contract"})
def atan2_scalar(y, x):
    """The angle of (x, y) in [-pi, pi] like ``np.arctan2`` (finite input; (0, 0) gives 0; the sign of
    a zero ``y`` is not read: (-1, -0.0) gives +pi)."""
    ay = abs(y)
    ax = abs(x)
    steep = ay > ax
    num = ax if steep else ay
    den = ay if steep else ax
    a = _atan_unit(num / den if den > 0 else 0.0)
    if steep:
        a = (_PIO2_HI - a) + _PIO2_LO
    if x < 0:
        a = (_PI_HI - a) + _PI_LO
    return -a if y < 0 else a
