"""First frame: find every ring of an image with no prior knowledge.

:func:`find_rings` scans circle responses over scales (an image pyramid), takes the scale of the
ring's outer edge, measures the ring model (radii, contrast, floor) from the median radial profile
about the candidates and refines every candidate with
:func:`~hexbug_tracking.detect.measure.measure_rings`. (The Hexbugs' markers are learned
afterwards, from the first frames: :mod:`hexbug_tracking.detect.appearance`.)
Every later frame is measured by :func:`~hexbug_tracking.detect.measure.measure_rings` from the
previous centres.
"""

from __future__ import annotations

import math
from dataclasses import replace

import cv2
import numpy as np
import pandas as pd

from ..errors import ParameterError, VideoError
from .measure import measure_rings
from .rings import RAY_STEP_PX, RingModel, to_gray

__all__ = ["find_rings", "circle_kernels", "SIZE_RANGE"]

def circle_kernels(r: float):
    """Kernels that average the radial component of the gradient over a circle of radius ``r`` (pixels).

    Convolving the x and y image gradients with them and adding gives the circle response used by
    the first-frame search and by the re-acquisition of a lost ring.

    Returns
    -------
    kx, ky : (2n+1, 2n+1) float32 arrays, ``n = ceil(r + 1.5)``
    """
    n = int(math.ceil(r + 1.5))
    yy, xx = np.mgrid[-n:n + 1, -n:n + 1].astype(float)
    rho = np.hypot(xx, yy)
    k = np.clip(1.0 - np.abs(rho - r), 0, None)
    k /= k.sum()
    rho[rho == 0] = 1.0
    return (k * xx / rho).astype(np.float32), (k * yy / rho).astype(np.float32)


def _candidate_scales(shape, ring_radius_px):
    """(level, radius-at-level) pairs to scan; radii 5..11 px at each pyramid level."""
    h, w = shape
    base = np.geomspace(5.0, 10.5, 10)
    out = []
    for level in range(8):
        f = 2 ** level
        for r in base:
            full = r * f
            if full > min(h, w) / 3:
                continue
            if ring_radius_px is not None and not (0.75 * ring_radius_px <= full <= 1.3 * ring_radius_px):
                continue
            out.append((level, float(r)))
    if ring_radius_px is not None and not out:
        raise ParameterError(f"ring radius {ring_radius_px:g} px does not fit a {w} x {h} frame")
    return out


def _peaks(resp: np.ndarray, r: float, threshold: float) -> np.ndarray:
    size = 2 * int(r) + 1
    dil = cv2.dilate(resp, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size)))
    ys, xs = np.nonzero((resp >= dil) & (resp > threshold))
    order = np.argsort(-resp[ys, xs])
    return np.column_stack([xs[order], ys[order], resp[ys, xs][order]])


#: Columns of the coordinate maps :func:`_sample` hands to cv2.remap.
_MAP_WIDTH = 4096


def _sample(gray32, x, y):
    """Bilinear grey levels of a float32 image at float coordinates (any shape); NaN off the image.

    ``cv2.remap`` (coordinates to 1/32 pixel): plenty for the first frame's coarse steps, which
    the ring fit refines, and many times faster than indexing.
    """
    shape = np.shape(x)
    # the points as a map of at most _MAP_WIDTH columns (cv2.remap takes maps under 32767 rows and
    # columns), padded with a point off the image
    n = int(np.prod(shape, dtype=np.int64))
    width = max(1, min(n, _MAP_WIDTH))
    rows = -(-n // width)
    mx = np.full(rows * width, -10.0, np.float32)
    my = np.full(rows * width, -10.0, np.float32)
    mx[:n], my[:n] = np.ravel(x), np.ravel(y)
    out = cv2.remap(gray32, mx.reshape(rows, width), my.reshape(rows, width), cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_CONSTANT, borderValue=np.nan)
    return out.ravel()[:n].reshape(shape)


def _radial_profiles(gray32, centres, radii, n_angles=64):
    """Median grey level at each of ``radii`` ((K,), or (N, K): each centre its own) about each of
    ``centres``: (N, K) array."""
    a = np.linspace(0, 2 * np.pi, n_angles, endpoint=False)
    radii = np.broadcast_to(radii, (len(centres), np.shape(radii)[-1]))
    x = centres[:, 0, None, None] + radii[:, None, :] * np.cos(a)[None, :, None]
    y = centres[:, 1, None, None] + radii[:, None, :] * np.sin(a)[None, :, None]
    return np.nanmedian(_sample(gray32, x, y), axis=1)


def _circle_fit(px, py, keep):
    """Algebraic circle fits, one per row of the (N, K) points where ``keep``: centres (N,), radii (N,).

    Least squares of ``x^2 + y^2 = a x + b y + c`` by its normal equations (coordinates relative to
    the first point of each row, for conditioning).
    """
    ox, oy = px[:, :1], py[:, :1]
    x, y, w = px - ox, py - oy, keep.astype(float)
    cols = (x, y, np.ones_like(x))
    rhs = x * x + y * y
    M = np.array([[(w * u * v).sum(axis=1) for v in cols] for u in cols]).transpose(2, 0, 1)
    v = np.array([(w * u * rhs).sum(axis=1) for u in cols]).T
    with np.errstate(invalid="ignore", divide="ignore"):
        ok = np.abs(np.linalg.det(M)) > 0
        sol = np.full((len(M), 3), np.nan)
        sol[ok] = np.linalg.solve(M[ok], v[ok][..., None])[..., 0]
    cx, cy = sol[:, 0] / 2, sol[:, 1] / 2
    r = np.sqrt(np.maximum(sol[:, 2] + cx ** 2 + cy ** 2, 0.0))
    return cx + ox[:, 0], cy + oy[:, 0], r


def _coarse_centres(gray32, centres, r_guess, n_angles=64):
    """Centres (to ~0.5 px) of the circles through the outermost strong edge on rays from each of ``centres``.

    ``r_guess`` (a radius, or one per centre, pixels) sets where the rays look: 0.6 to 1.35 times it
    (a candidate's scale may be its inner edge's, 10 % short of the outer one, and a step of the scale
    scan, 9 %, off). Up to three passes, each casting rays from the last centre; a candidate whose fit
    fails or jumps further than half a ring radius keeps the centre it had.
    """
    r_guess = np.broadcast_to(np.asarray(r_guess, float), (len(centres),))
    rel = np.arange(0.6, 1.35, RAY_STEP_PX / float(np.median(r_guess)))
    radii_all = r_guess[:, None] * rel[None, :]
    a = 2 * np.pi * np.arange(n_angles) / n_angles
    ca, sa = np.cos(a)[:, None], np.sin(a)[:, None]
    c = np.array(centres, float).reshape(-1, 2)
    active = np.ones(len(c), bool)
    for _ in range(3):
        idx = np.flatnonzero(active)
        if not len(idx):
            break
        cx, cy = c[idx, 0, None, None], c[idx, 1, None, None]
        radii = radii_all[idx][:, None, :]  # (n, 1, radii)
        P = _sample(gray32, cx + radii * ca, cy + radii * sa)  # (n, rays, radii)
        ok_ray = np.all(np.isfinite(P), axis=2)
        inside = ok_ray.sum(axis=1) >= 8  # fewer rays inside the frame: the candidate keeps its centre
        active[idx[~inside]] = False
        idx, cx, cy, P, ok_ray, radii = idx[inside], cx[inside], cy[inside], P[inside], ok_ray[inside], radii[inside]
        if not len(idx):
            break
        dP = np.abs(np.diff(np.where(ok_ray[..., None], P, 0.0), axis=2))
        strong = dP > 0.5 * dP.max(axis=2, keepdims=True)
        j = dP.shape[2] - 1 - np.argmax(strong[..., ::-1], axis=2)
        r_e = 0.5 * (np.take_along_axis(radii[:, 0], j, axis=1) + np.take_along_axis(radii[:, 0], j + 1, axis=1))
        px, py = cx[..., 0] + r_e * ca[:, 0], cy[..., 0] + r_e * sa[:, 0]
        keep = ok_ray.copy()
        for _ in range(3):  # fit, then drop the points off the circle (robustly), twice more
            ncx, ncy, rr = _circle_fit(px, py, keep)
            res = np.hypot(px - ncx[:, None], py - ncy[:, None]) - rr[:, None]
            kept = np.where(keep, res, np.nan)
            med = np.nanmedian(kept, axis=1)[:, None]
            mad = 1.4826 * np.nanmedian(np.abs(kept - med), axis=1)[:, None]
            new = ok_ray & (np.abs(res - med) <= np.maximum(3 * mad, 0.5))
            enough = new.sum(axis=1) >= 8
            keep = np.where(enough[:, None], new, keep)
            if not enough.any():
                break
        shift = np.hypot(ncx - c[idx, 0], ncy - c[idx, 1])
        moved = np.isfinite(shift) & (shift <= 0.5 * r_guess[idx])
        c[idx[moved]] = np.column_stack([ncx, ncy])[moved]
        active[idx] = moved & (shift >= 0.3)
    return c


def find_rings(frame: np.ndarray, *, n_expected: int | None = None, ring_radius_px: float | None = None,
               contrast: str = "auto", roi=None, source: str = "frame") -> pd.DataFrame:
    """Find every ring of a frame, with no prior knowledge but (optionally) how many there are.

    Parameters
    ----------
    frame : (H, W, 3) uint8 BGR or (H, W) grey array
    n_expected : int, optional
        W * L; used to pick the ring scale (the scale where that many equal circles stand out).
    ring_radius_px : float, optional
        Outer radius of a ring (pixels) if known; restricts the scale search to +-25 %.
    contrast : {"auto", "dark", "light"}
        Dark rings on a light floor, light rings on a dark floor, or decide from the image.
    roi : (x, y, w, h) ints, optional
        Only look there (pixels).
    source : str
        Name used in error messages.

    Returns
    -------
    DataFrame
        One row per ring: ``x``, ``y`` (refined centre, pixels), ``score`` (circle response),
        ``r_in``, ``r_out`` (pixels), ``contrast`` (grey levels).
        ``attrs["model"]`` holds the :class:`RingModel`.

    Raises
    ------
    VideoError
        If no ring-like circle is found at all.
    """
    if contrast not in ("auto", "dark", "light"):
        raise ParameterError(f"contrast must be 'auto', 'dark' or 'light', got {contrast!r}")
    gray_full = to_gray(frame).astype(np.float32, copy=False)
    h_full, w_full = gray_full.shape
    x0 = y0 = 0
    gray = gray_full
    if roi is not None:
        x0, y0, rw, rh = (int(v) for v in roi)
        if rw <= 0 or rh <= 0 or x0 < 0 or y0 < 0 or x0 + rw > w_full or y0 + rh > h_full:
            raise ParameterError(f"roi {tuple(roi)} does not lie inside the {w_full} x {h_full} frame")
        gray = gray_full[y0:y0 + rh, x0:x0 + rw]
    scales = _candidate_scales(gray.shape, ring_radius_px)
    scan = _ScaleScan(gray, n_expected)
    # The coarse pyramid levels first: the fine ones cost nearly all the time (level 0 has the full
    # frame's pixels) and are needed only for small rings. When the coarse scan finds exactly the
    # expected number of rings it is the answer; otherwise every scale is scanned.
    coarse = [s for s in scales if s[0] >= _FAST_MIN_LEVEL]
    if n_expected and coarse and len(coarse) < len(scales):
        try:
            df = _rings_at_best_scale(frame, gray_full, gray, (x0, y0), [scan(*s) for s in coarse], n_expected,
                                      contrast, source)
        except VideoError:
            df = None
        if df is not None and len(df) == n_expected:
            return df
    return _rings_at_best_scale(frame, gray_full, gray, (x0, y0), [scan(*s) for s in scales], n_expected, contrast,
                                source)


#: Lowest pyramid level of the first, fast scale scan (rings of outer radius >= 20 px are seen there).
_FAST_MIN_LEVEL = 2
#: Rings of one video may look up to this many times smaller or larger than the typical one (a
#: camera tilted by ~20 deg sees +-20 % across the frame); each is measured with its own radii.
SIZE_RANGE = 1.33
#: A ring's wall is in proportion to its size under any camera (a tilt or a lens scales both radii of
#: a ring alike): a fitted ring whose r_in / r_out is further than this (relative) from the rings'
#: median is something else (e.g. the gap between three rings of a triangular patch).
WALL_RATIO_TOLERANCE = 0.1


def _one_per_place(xy: np.ndarray, strength: np.ndarray, reach: np.ndarray) -> np.ndarray:
    """Indices of the points kept when, strongest first, a point closer than the larger of the two
    ``reach`` to a kept one is dropped (one ring per place)."""
    from scipy.spatial import cKDTree

    order = np.argsort(-strength, kind="stable")
    if not len(order):
        return order
    tree = cKDTree(xy)
    dropped = np.zeros(len(xy), bool)
    kept = []
    for i in order:
        if dropped[i]:
            continue
        kept.append(i)
        near = np.asarray(tree.query_ball_point(xy[i], float(reach.max())), dtype=int)
        near = near[np.hypot(*(xy[near] - xy[i]).T) < np.maximum(reach[near], reach[i])]
        dropped[near] = True
    return np.asarray(kept, dtype=int)


def _half_radii(profiles: np.ndarray, radii: np.ndarray):
    """Where each (sign-corrected) radial profile, sampled at its row of ``radii``, crosses half its
    peak outside and inside it: ``(r_in, r_out)`` arrays, linearly interpolated; NaN without a crossing."""
    n, k = profiles.shape
    rows = np.arange(n)
    kp = np.argmax(profiles, axis=1)
    half = profiles[rows, kp] / 2
    idx = np.arange(k)[None, :]
    below = profiles < half[:, None]
    after = below & (idx > kp[:, None])
    before = below & (idx < kp[:, None])
    jo = np.argmax(after, axis=1)  # first sample below half outside the peak
    ji = k - 1 - np.argmax(before[:, ::-1], axis=1)  # last one inside it
    out = np.full((n, 2), np.nan)
    for col, j, other, ok in ((1, jo, np.maximum(jo - 1, 0), after.any(axis=1)),
                              (0, ji, np.minimum(ji + 1, k - 1), before.any(axis=1))):
        pj, po = profiles[rows, j], profiles[rows, other]
        with np.errstate(invalid="ignore", divide="ignore"):
            frac = np.clip((po - half) / (po - pj), 0.0, 1.0)
        r = radii[rows, other] + frac * (radii[rows, j] - radii[rows, other])
        out[:, col] = np.where(ok, r, np.nan)
    return out[:, 0], out[:, 1]


class _ScaleScan:
    """Circle response of an image at (pyramid level, radius): ``scan(level, r)`` gives
    ``(level, r, score, peaks)``, score being the median of the ``n_expected`` strongest peaks (4
    if not known). Pyramid levels, gradients and responses are computed once, when first asked for.
    """

    def __init__(self, gray, n_expected):
        self._levels = [np.asarray(gray, np.float32)]
        self._grads = {}
        self._done = {}
        self.n_expected = n_expected

    def _gradients(self, level):
        if level not in self._grads:
            while len(self._levels) <= level:
                self._levels.append(cv2.pyrDown(self._levels[-1]))
            g = self._levels[level]
            self._grads[level] = (cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3), cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3))
        return self._grads[level]

    def __call__(self, level, r):
        if (level, r) not in self._done:
            kx, ky = circle_kernels(r)
            gx, gy = self._gradients(level)
            resp = np.abs(cv2.filter2D(gx, -1, kx, borderType=cv2.BORDER_CONSTANT)
                          + cv2.filter2D(gy, -1, ky, borderType=cv2.BORDER_CONSTANT))
            peaks = _peaks(resp, r, 0.0)
            k = self.n_expected if self.n_expected else max(1, min(len(peaks), 4))
            top = peaks[:k, 2]
            self._done[level, r] = (level, r, float(np.median(top)) if len(top) >= k else 0.0, peaks)
        return self._done[level, r]


def _rings_at_best_scale(frame, gray_full, gray, offset, results, n_expected, contrast, source):
    """The rings at the best of the scanned scales ``results`` (from :class:`_ScaleScan`)."""
    best = max(s[2] for s in results)
    if not best > 0:
        raise VideoError(f"{source}: no ring found (the frame has no circular edges)")
    # The largest scale (local maximum of the response) that responds nearly as well as the best:
    # the outer edge of the rings, not the smaller head markers or the inner edge.
    good = []
    for k, s in enumerate(results):
        nb = [results[j][2] for j in (k - 1, k + 1) if 0 <= j < len(results) and results[j][0] == s[0]]
        if s[2] >= 0.6 * best and all(s[2] >= v for v in nb):
            good.append(s)
    level, r, score, peaks = max(good, key=lambda s: s[1] * 2 ** s[0])
    r_best = r * 2 ** level
    # Candidates at every scanned scale a ring of this video may have (a tilted camera sees the far
    # rings smaller), one per place: the strongest response there, with its own scale.
    cand = []
    for lv, rr, _, pk in results:
        f = 2 ** lv
        if abs(math.log(rr * f / r_best)) <= math.log(SIZE_RANGE):
            sel = pk[pk[:, 2] >= 0.3 * score]
            cand.append(np.column_stack([sel[:, :2] * f + (f - 1) / 2.0, sel[:, 2], np.full(len(sel), rr * f)]))
    cand = np.vstack(cand)
    cand = cand[_one_per_place(cand[:, :2], cand[:, 2], 0.5 * cand[:, 3])]
    if not len(cand):
        raise VideoError(f"{source}: no ring found (no circular edge stands out)")
    centres, scores, r_guess = cand[:, :2] + np.asarray(offset, float), cand[:, 2], cand[:, 3]
    # Coarse centres from the outermost strong edge on each ray, then contrast and radii from the
    # median radial profile about each (radii in units of its own scale).
    centres = _coarse_centres(gray_full, centres, r_guess)
    rel = np.arange(0.4, 1.5, RAY_STEP_PX / r_best)
    floor = float(np.median(gray[::4, ::4]))  # (a 1/16 sample: the same level, 16 times faster)
    profiles = _radial_profiles(gray_full, centres, r_guess[:, None] * rel) - floor
    # the ring model comes from the strongest candidates (as many as there are rings, if known)
    main = np.zeros(len(scores), bool)
    main[:n_expected if n_expected else max(1, int((scores >= 0.7 * score).sum()))] = True
    if contrast == "auto":
        sign = 1 if np.median(profiles[main].max(axis=1) + profiles[main].min(axis=1)) > 0 else -1
    else:
        sign = 1 if contrast == "light" else -1
    peak = float(np.median(sign * profiles[main], axis=0).max())
    if not peak > 0:
        raise VideoError(f"{source}: no {'light' if sign > 0 else 'dark'} ring found; check --contrast")
    # each ring's own radii: where its profile crosses half its peak, outside and inside the peak
    r_in, r_out = _half_radii(sign * profiles, r_guess[:, None] * rel)
    if not (np.isfinite(r_in[main]) & np.isfinite(r_out[main])).any():
        raise VideoError(f"{source}: no {'light' if sign > 0 else 'dark'} ring wall found; check --contrast")
    model = RingModel(r_in=float(np.nanmedian(r_in[main])), r_out=float(np.nanmedian(r_out[main])), sign=sign,
                      contrast=peak, floor=floor)
    # Keep candidates that look like rings; refine them with their own radii (several passes: the
    # first guess may be a pixel or two off), the second time with the radii the first one fitted.
    keep = ((sign * profiles).max(axis=1) > 0.3 * peak) & np.isfinite(r_in) & np.isfinite(r_out)
    centres, scores, radii = centres[keep], scores[keep], np.column_stack([r_in, r_out])[keep]
    coarse = measure_rings(gray_full, None, centres, replace(model, search_px=max(2.0 ** level, 0.25 * model.r_in)),
                           radii=radii, iterations=2, engine="auto", polarity=False)
    fitted = coarse["ok"][:, None]
    centres = np.where(fitted, np.column_stack([coarse["x"], coarse["y"]]), centres)
    radii = np.where(fitted, np.column_stack([coarse["r_in"], coarse["r_out"]]), radii)
    res = measure_rings(gray_full, None, centres, model, radii=radii, iterations=3, engine="auto", polarity=False)
    ok = res["ok"]
    df = pd.DataFrame({"x": res["x"][ok], "y": res["y"][ok], "score": scores[ok], "r_in": res["r_in"][ok],
                       "r_out": res["r_out"][ok], "contrast": res["contrast"][ok]})
    ratio = df["r_in"] / df["r_out"]
    df = df[np.abs(ratio / ratio.median() - 1) <= WALL_RATIO_TOLERANCE]
    # Rings are disjoint: drop duplicates closer than a ring diameter (keep the stronger).
    df = df.iloc[np.sort(_one_per_place(df[["x", "y"]].to_numpy(float), df["score"].to_numpy(),
                                        1.5 * df["r_out"].to_numpy()))].reset_index(drop=True)
    if len(df):
        model = replace(model, r_in=float(df["r_in"].median()), r_out=float(df["r_out"].median()),
                        contrast=float(df["contrast"].median()))
    df.attrs["model"] = model
    return df
