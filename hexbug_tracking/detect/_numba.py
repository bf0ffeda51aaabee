"""Compiled kernel of :func:`hexbug_tracking.detect.measure.measure_rings` (``engine="numba"``).

A line-by-line port of the numpy reference in :mod:`hexbug_tracking.detect.rings` (``_edges_numpy``,
``_fit_concentric``, ``_refine_one``, ``_polarity_one``), sharing its constants; the tests run both
engines on the same frames and compare. Plain arrays and scalars only; ``nogil`` so that decoding
in another thread overlaps with it.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..io.video import PlanarFrame

from .rings import (
    BODY_LEVEL_QUANTILE,
    BODY_THRESHOLD,
    FLOOR_INSET,
    FLOOR_INSET_PX,
    FLOOR_SAMPLES,
    FLOOR_TOLERANCE,
    MAX_EDGE_GAP,
    MEASURED_KEYS,
    MIN_CONTRAST_FRACTION,
    MIN_POINT_FRACTION,
    N_TAIL,
    OUTLIER_FLOOR_PX,
    OUTLIER_SIGMAS,
    PARTIAL_GAP,
    QUANTIZATION_VARIANCE,
    RAY_STEP_PX,
    RECAST_PX,
)

__all__ = ["measure_rings_numba"]

_N_OUT = len(MEASURED_KEYS)


@nb.njit(cache=True, nogil=True)
def _px(img, y, x):
    """Grey level of pixel (y, x) of an (H, W, 1) grey or (H, W, 3) uint8 BGR image.

    For BGR it is OpenCV's own 8-bit ``COLOR_BGR2GRAY`` (fixed point, 15 bits), so sampling the
    colour frame gives exactly the values of the converted frame without converting all of it.
    """
    if img.shape[2] == 3:
        return float((np.int64(img[y, x, 0]) * 3735 + np.int64(img[y, x, 1]) * 19235
                      + np.int64(img[y, x, 2]) * 9798 + 16384) >> 15)
    return float(img[y, x, 0])


@nb.njit(cache=True, nogil=True)
def _bil(g, x, y):
    h, w = g.shape[0], g.shape[1]
    x0 = math.floor(x)
    y0 = math.floor(y)
    if x0 < 0 or y0 < 0 or x0 > w - 2 or y0 > h - 2:
        return np.nan
    xi, yi = int(x0), int(y0)
    fx, fy = x - x0, y - y0
    return (_px(g, yi, xi) * (1 - fx) * (1 - fy) + _px(g, yi, xi + 1) * fx * (1 - fy)
            + _px(g, yi + 1, xi) * (1 - fx) * fy + _px(g, yi + 1, xi + 1) * fx * fy)


@nb.njit(cache=True, nogil=True)
def _median_inplace(a, n):
    """Median of ``a[:n]`` (as ``np.median``), reordering ``a[:n]``; allocation-free quickselect."""
    k = n // 2
    lo, hi = 0, n - 1
    while lo < hi:
        mid = (lo + hi) // 2  # median-of-three pivot, moved to hi
        if a[mid] < a[lo]:
            a[mid], a[lo] = a[lo], a[mid]
        if a[hi] < a[lo]:
            a[hi], a[lo] = a[lo], a[hi]
        if a[mid] < a[hi]:
            a[mid], a[hi] = a[hi], a[mid]
        pivot = a[hi]
        store = lo
        for i in range(lo, hi):
            if a[i] < pivot:
                a[i], a[store] = a[store], a[i]
                store += 1
        a[store], a[hi] = a[hi], a[store]
        if store == k:
            break
        if store < k:
            lo = store + 1
        else:
            hi = store - 1
    upper = a[k]
    if n % 2:
        return upper
    lower = a[0]
    for i in range(1, k):
        lower = max(lower, a[i])
    return (lower + upper) / 2


@nb.njit(cache=True, nogil=True)
def _select_inplace(a, n, k):
    """The k-th smallest of ``a[:n]`` (``np.partition(a[:n], k)[k]``), reordering ``a[:n]``."""
    lo, hi = 0, n - 1
    while lo < hi:
        pivot = a[(lo + hi) // 2]
        i, j = lo, hi
        while i <= j:
            while a[i] < pivot:
                i += 1
            while a[j] > pivot:
                j -= 1
            if i <= j:
                a[i], a[j] = a[j], a[i]
                i += 1
                j -= 1
        if k <= j:
            hi = j
        elif k >= i:
            lo = i
        else:
            break
    return a[k]


@nb.njit(cache=True, nogil=True)
def _median_where(values, good, buf):
    """Median of ``values[good]``; ``buf`` is scratch space of at least ``good.sum()`` floats."""
    j = 0
    for a in range(len(values)):
        if good[a]:
            buf[j] = values[a]
            j += 1
    return _median_inplace(buf, j)


@nb.njit(cache=True, nogil=True)
def _sample_rays(g, cx, cy, r0, n_r, ca, sa, sign, floor, patch, P, good):
    """P[a, k] = sign * (grey level at radius r0 + k * step on ray a - floor); good[a] False off the image.

    Where all the rays lie inside the image, the grey levels of the annulus they cross are first
    copied into ``patch`` (row by row: memory-friendly, each pixel converted once), and the rays
    are read from there; the values are exactly those of :func:`_bil`.
    """
    h, w = g.shape[0], g.shape[1]
    reach = r0 + (n_r - 1) * RAY_STEP_PX
    xl, yl = math.floor(cx - reach), math.floor(cy - reach)
    size = int(2 * reach) + 3  # covers floor(c + reach) + 1 - floor(c - reach) on both axes
    n_ang = len(ca)
    if xl >= 0 and yl >= 0 and xl + size <= w and yl + size <= h and size <= patch.shape[0]:
        xl, yl = int(xl), int(yl)
        ox, oy = cx - xl, cy - yl  # centre in patch coordinates (exact: xl, yl are integers)
        # pixels within one pixel of the annulus r0 .. reach (bilinear reads the 2 x 2 cell)
        hole2 = max(r0 - 1.5, 0.0) ** 2
        outer = reach + 1.5
        for j in range(size):
            dy = j - oy
            half = outer * outer - dy * dy
            if half <= 0:
                continue
            half = math.sqrt(half)
            i0, i1 = max(0, int(ox - half)), min(size - 1, int(ox + half) + 1)
            inner = hole2 - dy * dy
            h0, h1 = i1 + 1, i1 + 1  # the hole (pixels no ray reads): columns h0 .. h1 - 1
            if inner > 0:
                inner = math.sqrt(inner)
                h0, h1 = max(i0, int(ox - inner) + 1), min(i1 + 1, int(math.ceil(ox + inner)))
            for i in range(i0, h0):
                patch[j, i] = _px(g, yl + j, xl + i)
            for i in range(h1, i1 + 1):
                patch[j, i] = _px(g, yl + j, xl + i)
        for a in range(n_ang):
            good[a] = True
            for k in range(n_r):
                r = r0 + k * RAY_STEP_PX
                x, y = ox + r * ca[a], oy + r * sa[a]
                xi, yi = int(x), int(y)
                fx, fy = x - xi, y - yi
                v = (patch[yi, xi] * (1 - fx) * (1 - fy) + patch[yi, xi + 1] * fx * (1 - fy)
                     + patch[yi + 1, xi] * (1 - fx) * fy + patch[yi + 1, xi + 1] * fx * fy)
                P[a, k] = sign * (v - floor)
        return
    for a in range(n_ang):
        good[a] = True
        for k in range(n_r):
            r = r0 + k * RAY_STEP_PX
            v = _bil(g, cx + r * ca[a], cy + r * sa[a])
            if not math.isfinite(v):
                good[a] = False
                v = 0.0
            P[a, k] = sign * (v - floor)
        if not good[a]:
            for k in range(n_r):
                P[a, k] = 0.0


@nb.njit(cache=True, nogil=True)
def _ray_directions(n_ang):
    ang = 2 * math.pi * np.arange(n_ang) / n_ang
    return np.cos(ang), np.sin(ang)


@nb.njit(cache=True, nogil=True)
def _edges(g, cx, cy, r_in, r_out, sign, floor, contrast0, m, ca, sa, px, py, pe, pa, patch):
    """Fill px, py, pe (edge: 0 outer, 1 inner), pa (ray) with edge points; returns (count, contrast,
    profile max)."""
    n_ang = len(ca)
    n_r = int(math.floor((r_out + m + 1e-9 - (r_in - m)) / RAY_STEP_PX)) + 1
    P = np.empty((n_ang, n_r))
    good = np.ones(n_ang, np.bool_)
    _sample_rays(g, cx, cy, r_in - m, n_r, ca, sa, sign, floor, patch, P, good)
    n_good = 0
    for a in range(n_ang):
        if good[a]:
            n_good += 1
    if n_good == 0:
        return 0, 0.0, 0.0
    kp = np.empty(n_ang, np.int64)
    peak = np.empty(n_ang)
    fo = np.zeros(n_ang)
    fi = np.zeros(n_ang)
    for a in range(n_ang):
        best = -np.inf
        kb = 0
        for k in range(n_r):
            r = r_in - m + k * RAY_STEP_PX
            if r >= r_in - m / 2 and r <= r_out + m / 2 and P[a, k] > best:
                best = P[a, k]
                kb = k
        kp[a] = kb
        peak[a] = P[a, kb]
        for k in range(N_TAIL):
            fo[a] += P[a, n_r - N_TAIL + k] / N_TAIL
            fi[a] += P[a, k] / N_TAIL
    # median radial profile: only its maximum is used, which sits where the mean profile peaks
    buf = np.empty(n_good)
    k_mean = 0
    best_mean = -np.inf
    for k in range(n_r):
        s = 0.0
        for a in range(n_ang):
            s += P[a, k]
        if s > best_mean:
            best_mean = s
            k_mean = k
    pmax = -np.inf
    for k in range(max(0, k_mean - 2), min(n_r, k_mean + 3)):
        pmax = max(pmax, _median_where(P[:, k], good, buf))
    cont = np.empty(2 * n_ang)
    n_cont = 0
    count = 0
    c = np.empty(n_ang)
    near = np.empty(n_ang, np.bool_)
    for edge in range(2):
        # the floor level and the contrast of the rays that see the floor near the ring model's level
        # (an occluder over most of the other rays does not move them)
        n_near = 0
        for a in range(n_ang):
            fl = fo[a] if edge == 0 else fi[a]
            near[a] = good[a] and abs(fl) < FLOOR_TOLERANCE * contrast0
            n_near += near[a]
        if n_near == 0:
            continue
        fl_med = _median_where(fo if edge == 0 else fi, near, buf)
        for a in range(n_ang):
            fl = fo[a] if edge == 0 else fi[a]
            c[a] = peak[a] - fl
            near[a] = good[a] and abs(fl - fl_med) < FLOOR_TOLERANCE * contrast0
        c_med = _median_where(c, near, buf)
        for a in range(n_ang):
            fl = fo[a] if edge == 0 else fi[a]
            t = (peak[a] + fl) / 2
            if not good[a] or not (c[a] > MIN_CONTRAST_FRACTION * c_med) or not (c[a] > 0) or not (abs(fl - fl_med) < FLOOR_TOLERANCE * abs(c_med)):
                continue
            j = -1
            if edge == 0:
                for k in range(kp[a] + 1, n_r):
                    if P[a, k] < t:
                        j = k
                        break
                if j < 0:
                    continue
                clean = True
                for k in range(j + 2, n_r):
                    if P[a, k] >= t:
                        clean = False
                        break
                j0, j1 = max(j - 1, 0), j
            else:
                for k in range(kp[a] - 1, -1, -1):
                    if P[a, k] < t:
                        j = k
                        break
                if j < 0:
                    continue
                clean = True
                for k in range(0, j - 1):
                    if P[a, k] >= t:
                        clean = False
                        break
                j0, j1 = min(j + 1, n_r - 1), j
            if not clean:
                continue
            p0, p1 = P[a, j0], P[a, j1]
            denom = p0 - p1 if p0 != p1 else 1.0
            frac = min(max((p0 - t) / denom, 0.0), 1.0)
            r0 = r_in - m + j0 * RAY_STEP_PX
            r1 = r_in - m + j1 * RAY_STEP_PX
            rc = r0 + (r1 - r0) * frac
            px[count] = cx + rc * ca[a]
            py[count] = cy + rc * sa[a]
            pe[count] = edge
            pa[count] = a
            count += 1
            cont[n_cont] = c[a]
            n_cont += 1
    contrast = _median_inplace(cont, n_cont) if n_cont > 0 else 0.0
    return count, contrast, pmax


@nb.njit(cache=True, nogil=True)
def _solve_spd(A, b, x):
    """x = A^-1 b for a small symmetric positive definite A, by Cholesky (A is overwritten with L).

    NaN where A is not positive definite (degenerate edge points): the caller's finiteness check
    then rejects the ring. Allocation-free, unlike ``np.linalg.solve``, whose call costs more than
    this whole 4 x 4 solve.
    """
    n = len(b)
    for j in range(n):
        d = A[j, j]
        for k in range(j):
            d -= A[j, k] * A[j, k]
        if not d > 0:
            for i in range(n):
                x[i] = np.nan
            return
        A[j, j] = math.sqrt(d)
        for i in range(j + 1, n):
            v = A[i, j]
            for k in range(j):
                v -= A[i, k] * A[j, k]
            A[i, j] = v / A[j, j]
    for i in range(n):  # L y = b
        v = b[i]
        for k in range(i):
            v -= A[i, k] * x[k]
        x[i] = v / A[i, i]
    for i in range(n - 1, -1, -1):  # L^T x = y
        v = x[i]
        for k in range(i + 1, n):
            v -= A[k, i] * x[k]
        x[i] = v / A[i, i]


@nb.njit(cache=True, nogil=True)
def _fit(px, py, pe, n, cx, cy, r_out, r_in, keep, fix_radii):
    for i in range(n):
        keep[i] = True
    res = np.empty(n)
    rs = np.empty(n)
    A = np.empty((4, 4))
    b = np.empty(4)
    step = np.empty(4)
    for sweep in range(3):
        for _ in range(4):
            # normal equations of the Gauss-Newton step for (cx, cy, r_out, r_in), in scalars
            a00 = a01 = a11 = a0o = a1o = a0i = a1i = n_o = n_i = 0.0
            b0 = b1 = b_o = b_i = 0.0
            for i in range(n):
                if not keep[i]:
                    continue
                dx, dy = px[i] - cx, py[i] - cy
                rho = math.sqrt(dx * dx + dy * dy)
                if rho <= 0:
                    rho = 1e-9
                j0 = -dx / rho
                j1 = -dy / rho
                a00 += j0 * j0
                a01 += j0 * j1
                a11 += j1 * j1
                if pe[i] == 0:
                    r = rho - r_out
                    a0o -= j0
                    a1o -= j1
                    n_o += 1.0
                    b_o += r
                else:
                    r = rho - r_in
                    a0i -= j0
                    a1i -= j1
                    n_i += 1.0
                    b_i += r
                b0 -= j0 * r
                b1 -= j1 * r
            A[0, 0], A[1, 0], A[1, 1] = a00, a01, a11
            A[2, 0], A[2, 1], A[2, 2] = a0o, a1o, n_o if n_o > 0 else 1.0
            A[3, 0], A[3, 1], A[3, 2], A[3, 3] = a0i, a1i, 0.0, n_i if n_i > 0 else 1.0
            b[0], b[1], b[2], b[3] = b0, b1, b_o, b_i
            if fix_radii:  # the centre alone: the radii's rows and columns dropped
                A[2, 0] = A[2, 1] = A[3, 0] = A[3, 1] = A[3, 2] = 0.0
                A[2, 2] = A[3, 3] = 1.0
                b[2] = b[3] = 0.0
            _solve_spd(A, b, step)
            cx += step[0]
            cy += step[1]
            r_out += step[2]
            r_in += step[3]
            if abs(step[0]) + abs(step[1]) < 1e-6:
                break
        if sweep == 2:
            break
        for i in range(n):
            res[i] = math.sqrt((px[i] - cx) ** 2 + (py[i] - cy) ** 2) - (r_out if pe[i] == 0 else r_in)
        changed = False
        n_keep = 0
        new = keep.copy()
        for edge in range(2):
            n_sel = 0
            n_k = 0
            for i in range(n):
                if pe[i] == edge:
                    n_sel += 1
                    if keep[i]:
                        n_k += 1
            if n_sel < 3:
                continue
            j = 0
            for i in range(n):
                if pe[i] == edge and keep[i]:
                    rs[j] = res[i]
                    j += 1
            med = _median_inplace(rs, n_k) if n_k > 0 else 0.0
            for i in range(n_k):
                rs[i] = abs(rs[i] - med)
            mad = 1.4826 * _median_inplace(rs, n_k) if n_k > 0 else 0.0
            tol = max(OUTLIER_SIGMAS * mad, OUTLIER_FLOOR_PX)
            for i in range(n):
                if pe[i] == edge:
                    new[i] = abs(res[i] - med) <= tol
        for i in range(n):
            if new[i]:
                n_keep += 1
            if new[i] != keep[i]:
                changed = True
        if not changed or n_keep < 6:
            break
        for i in range(n):
            keep[i] = new[i]
    return cx, cy, r_out, r_in


@nb.njit(cache=True, nogil=True)
def _reaches_inside(samples, n_ch, n_samples, floor_c, level, hidden_start, hidden, cx, cy, r_f, w, h):
    """True when the part of the edge hidden (the arc ``hidden_start`` .. ``+ hidden``, radians)
    reaches inside the ring: two or more floor-circle pixels in that sector off the floor colour."""
    if hidden <= 0:
        return False
    n_off = 0
    j = 0
    for k in range(n_samples):  # the samples kept in order, skipping those off the frame
        a = 2 * math.pi * k / n_samples
        x, y = math.floor(cx + r_f * math.cos(a) + 0.5), math.floor(cy + r_f * math.sin(a) + 0.5)
        if not (0 <= x < w and 0 <= y < h):
            continue
        if (a - hidden_start) % (2 * math.pi) < hidden:
            d2 = 0.0
            for ch in range(n_ch):
                d2 += (samples[ch, j] - floor_c[ch]) ** 2
            if math.sqrt(d2) > 0.5 * level:
                n_off += 1
        j += 1
    return n_off >= 2


@nb.njit(cache=True, nogil=True)
def _polarity(c0, c1, c2, s1, s2, n_ch, cx, cy, r_in, marker, tol, has_marker, hidden_start, hidden, dist, sel, offx,
              offy, out):
    """Body axis, centroid, marker and their quality of one Hexbug into ``out`` (the numpy reference is
    :func:`hexbug_tracking.detect.rings._polarity_one`); ``dist``, ``sel``, ``offx``, ``offy`` are
    scratch arrays as long as the disc's bounding box. The colour is three planes (:func:`_channels`):
    pixel (y, x) has ``c0[y, x]``, ``c1[y >> s1, x >> s1]``, ``c2[y >> s2, x >> s2]``, the first ``n_ch``
    of which are real (a grey frame: one), read without a branch."""
    h, w = c0.shape[0], c0.shape[1]
    # the floor inside the ring: per-channel median and scatter of a circle of pixels just inside the wall
    r_f = r_in - max(FLOOR_INSET_PX, FLOOR_INSET * r_in)
    samples = np.empty((3, FLOOR_SAMPLES))
    n_s = 0
    for k in range(FLOOR_SAMPLES):
        a = 2 * math.pi * k / FLOOR_SAMPLES
        x, y = math.floor(cx + r_f * math.cos(a) + 0.5), math.floor(cy + r_f * math.sin(a) + 0.5)
        if 0 <= x < w and 0 <= y < h:
            yi, xi = int(y), int(x)
            samples[0, n_s] = c0[yi, xi]
            samples[1, n_s] = c1[yi >> s1, xi >> s1]
            samples[2, n_s] = c2[yi >> s2, xi >> s2]
            n_s += 1
    if n_s < FLOOR_SAMPLES // 2:
        return
    floor_c = np.zeros(3)
    noise2 = 0.0
    buf = np.empty(FLOOR_SAMPLES)
    for ch in range(n_ch):
        for k in range(n_s):
            buf[k] = samples[ch, k]
        floor_c[ch] = _median_inplace(buf, n_s)
        for k in range(n_s):
            buf[k] = abs(samples[ch, k] - floor_c[ch])
        noise2 += (1.4826 * _median_inplace(buf, n_s)) ** 2 / n_ch
    noise2 += QUANTIZATION_VARIANCE
    r_lim = r_in - 1.0
    x0, x1 = max(0, int(math.floor(cx - r_lim))), min(w - 1, int(math.ceil(cx + r_lim)))
    y0, y1 = max(0, int(math.floor(cy - r_lim))), min(h - 1, int(math.ceil(cy + r_lim)))
    nx, ny = x1 - x0 + 1, y1 - y0 + 1
    if nx <= 0 or ny <= 0:
        return
    colour = has_marker and n_ch == 3
    # one pass over the disc: each pixel's colour distance from the floor and offset, kept in the
    # scratch arrays (the distances twice: ``sel`` is reordered by the quantile), and the marker sums
    tol2 = (tol * (1.0 + 1e-6)) ** 2
    n_in = 0
    s = msx = msy = 0.0
    for j in range(ny):
        dy = y0 + j - cy
        for i in range(nx):
            dx = x0 + i - cx
            if dx * dx + dy * dy < r_lim * r_lim:
                yi, xi = y0 + j, x0 + i
                a0, a1, a2 = float(c0[yi, xi]), float(c1[yi >> s1, xi >> s1]), float(c2[yi >> s2, xi >> s2])
                d = math.sqrt((a0 - floor_c[0]) ** 2 + (a1 - floor_c[1]) ** 2 + (a2 - floor_c[2]) ** 2)
                dist[n_in] = d
                sel[n_in] = d
                offx[n_in] = dx
                offy[n_in] = dy
                n_in += 1
                if colour:
                    d2 = ((np.float32(a0) - np.float32(marker[0])) ** 2 + (np.float32(a1) - np.float32(marker[1])) ** 2
                          + (np.float32(a2) - np.float32(marker[2])) ** 2)
                    if d2 < tol2:  # (cheap pre-test, a little wider than mw > 0: same sums, fewer roots)
                        mw = 1.0 - math.sqrt(d2) / tol
                        if mw > 0:
                            s += mw
                            msx += mw * dx
                            msy += mw * dy
    if n_in == 0:
        return
    level = _select_inplace(sel, n_in, int(BODY_LEVEL_QUANTILE * (n_in - 1)))
    n_out = 0
    for k in range(n_s):
        d2 = 0.0
        for ch in range(n_ch):
            d2 += (samples[ch, k] - floor_c[ch]) ** 2
        if math.sqrt(d2) > 0.5 * level:
            n_out += 1
    out[19] = n_out / n_s
    if _reaches_inside(samples, n_ch, FLOOR_SAMPLES, floor_c, level, hidden_start, hidden, cx, cy, r_f, w, h):
        return
    # weights: the contrast above the threshold, capped at the level (a marker weighs as body); the
    # centroid and second moments from raw sums about the ring centre
    t0 = BODY_THRESHOLD * level
    m0 = sx = sy = sxx = syy = sxy = 0.0
    for p in range(n_in):
        wgt = min(dist[p], level) - t0
        dist[p] = wgt
        if wgt > 0:
            dx, dy = offx[p], offy[p]
            m0 += wgt
            sx += wgt * dx
            sy += wgt * dy
            sxx += wgt * dx * dx
            syy += wgt * dy * dy
            sxy += wgt * dx * dy
    if not m0 > 0:
        return
    bx, by = sx / m0, sy / m0
    m20, m02, m11 = sxx / m0 - bx * bx, syy / m0 - by * by, sxy / m0 - bx * by
    # the axis angle's sensitivity to each body pixel's weight, times the pixels' noise
    a, c = m20 - m02, 2 * m11
    den = max(a * a + c * c, 1e-300)
    sens = 0.0
    for p in range(n_in):
        if dist[p] > 0:
            ux, uy = offx[p] - bx, offy[p] - by
            dphi = 0.5 * (2 * a * (ux * uy - m11) - c * (ux * ux - uy * uy - a)) / (m0 * den)
            sens += dphi * dphi
    out[8] = 0.5 * math.atan2(c, a)
    out[9] = bx
    out[10] = by
    out[14] = math.hypot(a, c) / max(m20 + m02, 1e-12)
    out[16] = math.sqrt(noise2 * sens)
    if colour:
        out[13] = s
        if s > 0:
            out[11] = msx / s
            out[12] = msy / s


@nb.njit(cache=True, nogil=True)
def _largest_gap(used, n_ang):
    """Largest arc (radians) between two rays with an edge point (2 pi when none has one), and the
    angle of the ray where it starts."""
    first = -1
    for a in range(n_ang):
        if used[a]:
            first = a
            break
    if first < 0:
        return 2 * math.pi, 0.0
    best = run = 0
    start = last = first
    for k in range(1, n_ang + 1):
        a = (first + k) % n_ang
        if used[a]:
            if run > best:
                best, start = run, last
            run = 0
            last = a
        else:
            run += 1
    return (best + 1) * 2 * math.pi / n_ang, start * 2 * math.pi / n_ang


@nb.njit(cache=True, nogil=True)
def _margin(r_in, r_out, search_px):
    """:attr:`~hexbug_tracking.detect.rings.RingModel.margin` of a ring with these radii."""
    return max(5.0, 1.25 * (r_out - r_in), search_px)


@nb.njit(cache=True, nogil=True)
def _touch(g, cx, cy, reach):
    """Read one byte per cache line of the box a ring's rays will cross: independent loads the CPU
    overlaps, so that the ring's pixels arrive from memory together rather than row after row."""
    if not (math.isfinite(cx) and math.isfinite(cy)):
        return 0.0
    h, w = g.shape[0], g.shape[1]
    x0, x1 = max(0, int(cx - reach)), min(w - 1, int(cx + reach))
    y0, y1 = max(0, int(cy - reach)), min(h - 1, int(cy + reach))
    s = 0
    step = max(1, 64 // g.shape[2])
    for y in range(y0, y1 + 1):
        for x in range(x0, x1 + 1, step):
            s += g[y, x, 0]
    return float(s)


@nb.njit(cache=True, nogil=True)
def _measure_all(g, c0, c1, c2, s1, s2, n_ch, centres, radii, sign, contrast0, floor, search_px, n_ang, iterations,
                 polarity, markers, tols):
    n = centres.shape[0]
    out = np.full((n, _N_OUT), np.nan)
    px = np.empty(2 * n_ang)
    py = np.empty(2 * n_ang)
    pe = np.empty(2 * n_ang, np.int64)
    pa = np.empty(2 * n_ang, np.int64)
    keep = np.empty(2 * n_ang, np.bool_)
    used = np.empty(n_ang, np.bool_)
    dist, sel, offx, offy = np.empty(0), np.empty(0), np.empty(0), np.empty(0)  # the polarity's scratch
    side = 4
    for i in range(n):
        side = max(side, int(2 * (radii[i, 1] + _margin(radii[i, 0], radii[i, 1], search_px))) + 4)
    patch = np.empty((side, side))
    ca, sa = _ray_directions(n_ang)
    sink = 0.0
    if n > 0:
        sink = _touch(g, centres[0, 0], centres[0, 1], radii[0, 1] + _margin(radii[0, 0], radii[0, 1], search_px) + 2.0)
    for i in range(n):
        out[i, 0] = 0.0
        out[i, 6] = 0.0
        out[i, 13] = 0.0
        cx, cy = centres[i, 0], centres[i, 1]
        r_in0, r_out0 = radii[i, 0], radii[i, 1]
        wall = r_out0 - r_in0
        margin = _margin(r_in0, r_out0, search_px)
        if i + 1 < n:  # the next ring's pixels come from memory while this one is measured
            reach = radii[i + 1, 1] + _margin(radii[i + 1, 0], radii[i + 1, 1], search_px) + 2.0
            sink += _touch(g, centres[i + 1, 0], centres[i + 1, 1], reach)
        if not (math.isfinite(cx) and math.isfinite(cy) and math.isfinite(r_in0) and math.isfinite(r_out0)):
            continue
        failed = False
        fix = False
        count = 0
        contrast = pmax = 0.0
        r_out = r_out0
        r_in = r_in0
        for it in range(iterations):
            count, contrast, pmax = _edges(g, cx, cy, r_in0, r_out0, sign, floor, contrast0, margin, ca, sa, px,
                                           py, pe, pa, patch)
            n_outer = 0
            for a in range(n_ang):
                used[a] = False
            for k in range(count):
                used[pa[k]] = True
                if pe[k] == 0:
                    n_outer += 1
            if count < MIN_POINT_FRACTION * 2 * n_ang or n_outer < 6:
                failed = True
                break
            # part of the edge hidden: the ring's own radii held, the centre fitted alone
            fix = _largest_gap(used, n_ang)[0] > PARTIAL_GAP
            ncx, ncy, r_out, r_in = _fit(px, py, pe, count, cx, cy, r_out0, r_in0, keep, fix)
            shift = math.hypot(ncx - cx, ncy - cy)
            cx, cy = ncx, ncy
            if not math.isfinite(shift) or shift > margin:
                failed = True
                break
            if shift < RECAST_PX:
                break
        if failed:
            continue
        n_keep = n0 = n1 = 0
        sr = 0.0
        a00 = a01 = a11 = a0o = a1o = a0i = a1i = 0.0
        hcc = hcs = hss = hrc = hrs = 0.0  # sums for the residuals' second harmonic (an elliptical image)
        for a in range(n_ang):
            used[a] = False
        for k in range(count):
            if keep[k]:
                used[pa[k]] = True
                n_keep += 1
                dx, dy = px[k] - cx, py[k] - cy
                rho = max(math.sqrt(dx * dx + dy * dy), 1e-9)
                j0, j1 = dx / rho, dy / rho  # (minus) the fit's Jacobian for the centre
                a00 += j0 * j0
                a01 += j0 * j1
                a11 += j1 * j1
                if pe[k] == 0:
                    n0 += 1
                    a0o += j0
                    a1o += j1
                else:
                    n1 += 1
                    a0i += j0
                    a1i += j1
                rr = rho - (r_out if pe[k] == 0 else r_in)
                sr += rr * rr
                cos2, sin2 = j0 * j0 - j1 * j1, 2 * j0 * j1  # cos and sin of twice the ray's angle
                hcc += cos2 * cos2
                hcs += cos2 * sin2
                hss += sin2 * sin2
                hrc += rr * cos2
                hrs += rr * sin2
        if n_keep < MIN_POINT_FRACTION * 2 * n_ang:
            continue
        gap, gap_start = _largest_gap(used, n_ang)
        if gap > MAX_EDGE_GAP:  # less than half of the edge in view: not measured
            continue
        tl = max(1.0, 0.08 * r_out0)
        if (abs(r_out - r_out0) > tl or abs(r_in - r_in0) > tl or contrast < 0.4 * contrast0
                or min(n0, n1) < 0.2 * n_ang):
            continue
        rms = math.sqrt(sr / n_keep)
        # a thin wall: the residuals' scatter once an ellipse (a tilted camera's view) is taken out
        det2 = hcc * hss - hcs * hcs
        sr_wall = sr - ((hss * hrc - hcs * hrs) * hrc + (hcc * hrs - hcs * hrc) * hrs) / det2 if det2 > 0 else sr
        if math.sqrt(max(sr_wall, 0.0) / n_keep) > 0.3 + 0.25 * wall or pmax < MIN_CONTRAST_FRACTION * contrast0:
            continue
        # centre covariance: residual variance times the centre block of the inverse normal matrix (with
        # the radii free, their Schur complement), the points counted no denser than one per pixel of edge
        if not fix:
            a00 -= a0o * a0o / max(n0, 1) + a0i * a0i / max(n1, 1)
            a01 -= a0o * a1o / max(n0, 1) + a0i * a1i / max(n1, 1)
            a11 -= a1o * a1o / max(n0, 1) + a1i * a1i / max(n1, 1)
        det = a00 * a11 - a01 * a01
        dof = n_keep - (2 if fix else 4)
        density = max(1.0, n_ang / (2 * math.pi * r_out0))
        var = sr / max(dof, 1) * density * 0.5 * (a00 + a11) / det if det > 0 else np.inf
        out[i, 0] = 1.0
        out[i, 1] = cx
        out[i, 2] = cy
        out[i, 3] = r_in
        out[i, 4] = r_out
        out[i, 5] = contrast
        out[i, 6] = n_keep
        out[i, 7] = rms
        out[i, 15] = math.sqrt(var)
        out[i, 17] = n_keep / (2.0 * n_ang)
        out[i, 18] = gap
        if polarity:
            hidden = gap if gap > PARTIAL_GAP else 0.0
            side = int(2 * r_in0) + 3
            if len(dist) < side * side:
                dist, sel = np.empty(side * side), np.empty(side * side)
                offx, offy = np.empty(side * side), np.empty(side * side)
            _polarity(c0, c1, c2, s1, s2, n_ch, cx, cy, r_in0, markers[i], tols[i], tols[i] > 0, gap_start, hidden,
                      dist, sel, offx, offy, out[i])
    return out, sink


def _channels(frame, gray):
    """The colour planes (c0, c1, c2), their chroma shifts (s1, s2) and the number of real channels
    for the polarity kernel: B, G, R of a BGR frame (strided views), Y, U, V of a PlanarFrame, or the grey
    levels alone (two all-zero 1 x 1 planes, shift 30: every pixel reads them)."""
    if isinstance(frame, PlanarFrame):
        return frame.y, frame.u, frame.v, 1, 1, 3
    if frame is not None and np.ndim(frame) == 3:
        return frame[:, :, 0], frame[:, :, 1], frame[:, :, 2], 0, 0, 3
    zero = np.zeros((1, 1), gray.dtype)
    return gray, zero, zero, 30, 30, 1


def measure_rings_numba(frame, gray, centres, radii, model, markers, n_angles, iterations, polarity):
    """Same contract as :func:`hexbug_tracking.detect.rings.measure_rings_numpy`.

    ``frame`` may be a :class:`~hexbug_tracking.io.video.PlanarFrame` (the rings on its luma, colours
    on its planes), and ``gray`` None for a uint8 BGR ``frame``: the kernel then reads grey levels
    straight from the colour pixels it samples (identical to ``cv2.cvtColor(frame, COLOR_BGR2GRAY)``),
    which spares converting the whole frame.
    """
    if isinstance(frame, PlanarFrame):
        img = frame.y[:, :, None]
    elif gray is None:
        if not (frame is not None and np.ndim(frame) == 3 and frame.dtype == np.uint8 and frame.shape[2] == 3):
            raise ValueError("measure_rings_numba: gray=None needs a uint8 BGR frame")
        img = frame = np.ascontiguousarray(frame)
    else:
        img = gray.reshape(gray.shape[0], gray.shape[1], 1)
    if frame is not None and np.ndim(frame) == 3 and frame.dtype != np.uint8:
        frame = np.clip(frame, 0, 255).astype(np.uint8)
    colours, tols = markers.kernel_arrays(len(centres))
    out, _ = _measure_all(img, *_channels(frame, gray), np.ascontiguousarray(centres, np.float64),
                          np.ascontiguousarray(radii, np.float64), float(model.sign), float(model.contrast),
                          float(model.floor), float(model.search_px), int(n_angles), int(iterations), bool(polarity),
                          colours, tols)
    res = {k: out[:, j].copy() for j, k in enumerate(MEASURED_KEYS)}
    res["ok"] = res["ok"] > 0
    res["n_points"] = res["n_points"].astype(int)
    return res
