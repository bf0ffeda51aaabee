"""First frame: find every ring of an image with no prior knowledge, and the head-marker colour.

:func:`find_rings` scans circle responses over scales (an image pyramid), takes the scale of the
ring's outer edge, measures the ring model (radii, contrast, floor) from the median radial profile
about the candidates and refines every candidate with :func:`hexbug_tracking.detect.measure_rings`;
:func:`estimate_colors` then fills in the marker colour of the :class:`~hexbug_tracking.detect.RingModel`.
Every later frame is measured by :func:`~hexbug_tracking.detect.measure_rings` from the previous
centres. The names of this module are importable from :mod:`hexbug_tracking.detect` too.
"""

from __future__ import annotations

import math
from dataclasses import replace

import cv2
import numpy as np
import pandas as pd

from .detect import RAY_STEP_PX, RingModel, _bilinear, measure_rings, to_gray
from .errors import ParameterError, VideoError

__all__ = ["find_rings", "estimate_colors", "parse_color"]

_NAMED_COLORS = {"red": (0, 0, 255), "green": (0, 255, 0), "blue": (255, 0, 0), "yellow": (0, 255, 255),
                 "cyan": (255, 255, 0), "magenta": (255, 0, 255), "orange": (0, 165, 255),
                 "white": (255, 255, 255), "black": (0, 0, 0)}


def parse_color(value) -> tuple[float, float, float] | None:
    """A marker colour as (B, G, R) floats from a name, ``#rrggbb``, ``r,g,b`` text or a 3-sequence (R, G, B).

    Returns None for None or ``"auto"``.
    """
    if value is None or (isinstance(value, str) and value.strip().lower() == "auto"):
        return None
    if isinstance(value, str):
        text = value.strip().lower()
        if text in _NAMED_COLORS:
            return tuple(float(v) for v in _NAMED_COLORS[text])
        try:
            if text.startswith("#") and len(text) == 7:
                rgb = [int(text[i:i + 2], 16) for i in (1, 3, 5)]
            else:
                rgb = [int(float(v)) for v in text.split(",")]
        except ValueError:
            rgb = []
        if len(rgb) != 3:
            raise ParameterError(f"marker colour {value!r} not understood; give a name ({', '.join(_NAMED_COLORS)}), "
                                 "#rrggbb or r,g,b")
    else:
        rgb = [float(v) for v in value]
    if len(rgb) != 3 or not all(0 <= v <= 255 for v in rgb):
        raise ParameterError(f"marker colour {value!r}: need three values 0..255 (R, G, B)")
    return float(rgb[2]), float(rgb[1]), float(rgb[0])



def _circle_kernels(r: float):
    """Kernels that average the radial component of the gradient over a circle of radius r."""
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


def _radial_profile(gray, cx, cy, radii, n_angles=64):
    a = np.linspace(0, 2 * np.pi, n_angles, endpoint=False)
    x = cx + radii[None, :] * np.cos(a)[:, None]
    y = cy + radii[None, :] * np.sin(a)[:, None]
    return np.nanmedian(_bilinear(gray, x, y), axis=0)


def _coarse_centre(gray, cx, cy, r_guess, n_angles=64):
    """Centre (to ~0.5 px) of the circle through the outermost strong edge on rays from (cx, cy)."""
    radii = np.arange(0.6 * r_guess, 1.2 * r_guess, RAY_STEP_PX)
    a = 2 * np.pi * np.arange(n_angles) / n_angles
    ca, sa = np.cos(a), np.sin(a)
    for _ in range(3):
        P = _bilinear(gray, cx + radii[None, :] * ca[:, None], cy + radii[None, :] * sa[:, None])
        ok_ray = np.all(np.isfinite(P), axis=1)
        if ok_ray.sum() < 8:
            return cx, cy
        dP = np.abs(np.diff(P[ok_ray], axis=1))
        strong = dP > 0.5 * dP.max(axis=1, keepdims=True)
        j = dP.shape[1] - 1 - np.argmax(strong[:, ::-1], axis=1)
        r_e = 0.5 * (radii[j] + radii[j + 1])
        px, py = cx + r_e * ca[ok_ray], cy + r_e * sa[ok_ray]
        keep = np.ones(len(px), bool)
        for _ in range(3):
            A = np.column_stack([px[keep], py[keep], np.ones(keep.sum())])
            b = px[keep] ** 2 + py[keep] ** 2
            sol = np.linalg.lstsq(A, b, rcond=None)[0]
            ncx, ncy = sol[0] / 2, sol[1] / 2
            rr = math.sqrt(max(sol[2] + ncx ** 2 + ncy ** 2, 0.0))
            res = np.hypot(px - ncx, py - ncy) - rr
            mad = 1.4826 * np.median(np.abs(res[keep] - np.median(res[keep])))
            new = np.abs(res - np.median(res[keep])) <= max(3 * mad, 0.5)
            if new.sum() < 8:
                break
            keep = new
        if not (np.isfinite(ncx) and np.isfinite(ncy)) or math.hypot(ncx - cx, ncy - cy) > 0.5 * r_guess:
            return cx, cy
        done = math.hypot(ncx - cx, ncy - cy) < 0.3
        cx, cy = ncx, ncy
        if done:
            break
    return cx, cy


def find_rings(frame: np.ndarray, *, n_expected: int | None = None, ring_radius_px: float | None = None,
               contrast: str = "auto", roi=None, marker_color=None, source: str = "frame") -> pd.DataFrame:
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
    marker_color : str or (R, G, B), optional
        Head-marker colour (see :func:`parse_color`); default: the most saturated colour inside
        the rings.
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
    gray_full = to_gray(frame)
    h_full, w_full = gray_full.shape
    x0 = y0 = 0
    gray = gray_full
    if roi is not None:
        x0, y0, rw, rh = (int(v) for v in roi)
        if rw <= 0 or rh <= 0 or x0 < 0 or y0 < 0 or x0 + rw > w_full or y0 + rh > h_full:
            raise ParameterError(f"roi {tuple(roi)} does not lie inside the {w_full} x {h_full} frame")
        gray = gray_full[y0:y0 + rh, x0:x0 + rw]
    scales = _candidate_scales(gray.shape, ring_radius_px)
    pyramid = [gray.astype(np.float32)]
    grads = []
    for level in range(max(s[0] for s in scales) + 1):
        if level > 0:
            pyramid.append(cv2.pyrDown(pyramid[-1]))
        g = pyramid[level]
        gx = cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3)
        gy = cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3)
        grads.append((gx, gy))
    results = []
    for level, r in scales:
        kx, ky = _circle_kernels(r)
        gx, gy = grads[level]
        resp = np.abs(cv2.filter2D(gx, -1, kx, borderType=cv2.BORDER_CONSTANT)
                      + cv2.filter2D(gy, -1, ky, borderType=cv2.BORDER_CONSTANT))
        peaks = _peaks(resp, r, 0.0)
        k = n_expected if n_expected else max(1, min(len(peaks), 4))
        top = peaks[:k, 2]
        score = float(np.median(top)) if len(top) >= k else 0.0
        results.append((level, r, score, peaks))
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
    f = 2 ** level
    strong = peaks[peaks[:, 2] >= 0.3 * score]
    centres = strong[:, :2] * f + (f - 1) / 2.0 + np.array([x0, y0])
    r_guess = r * f
    # Coarse centres from the outermost strong edge on each ray, then contrast and radii from the
    # median radial profile about them.
    centres = np.array([_coarse_centre(gray_full, cx, cy, r_guess) for cx, cy in centres]).reshape(-1, 2)
    radii = np.arange(0.4 * r_guess, 1.5 * r_guess, RAY_STEP_PX)
    floor = float(np.median(gray))
    profiles = np.array([_radial_profile(gray_full, cx, cy, radii) for cx, cy in centres]) - floor
    # the ring model comes from the strongest candidates (as many as there are rings, if known)
    main = np.zeros(len(strong), bool)
    main[:n_expected if n_expected else max(1, int((strong[:, 2] >= 0.7 * score).sum()))] = True
    if contrast == "auto":
        sign = 1 if np.median(profiles[main].max(axis=1) + profiles[main].min(axis=1)) > 0 else -1
    else:
        sign = 1 if contrast == "light" else -1
    prof = np.median(sign * profiles[main], axis=0)
    k_peak = int(np.argmax(prof))
    peak = float(prof[k_peak])
    if not peak > 0:
        raise VideoError(f"{source}: no {'light' if sign > 0 else 'dark'} ring found; check --contrast")
    half = peak / 2
    out_idx = k_peak + int(np.argmax(prof[k_peak:] < half)) if np.any(prof[k_peak:] < half) else len(prof) - 1
    in_idx = int(np.nonzero(prof[:k_peak] < half)[0][-1]) if np.any(prof[:k_peak] < half) else 0
    r_out = radii[out_idx - 1] + (prof[out_idx - 1] - half) / (prof[out_idx - 1] - prof[out_idx]) * RAY_STEP_PX
    r_in = radii[in_idx] + (half - prof[in_idx]) / (prof[in_idx + 1] - prof[in_idx]) * RAY_STEP_PX
    model = RingModel(r_in=float(r_in), r_out=float(r_out), sign=sign, contrast=peak, floor=floor)
    # Keep candidates that look like rings of that size; refine them (several passes: the first
    # guess may be a pixel or two off).
    keep = (sign * profiles).max(axis=1) > 0.3 * peak
    centres = centres[keep]
    scores = strong[keep, 2]
    coarse = measure_rings(gray_full, None, centres, replace(model, search_px=max(2.0 ** level, 0.25 * r_in)),
                           iterations=2, engine="auto", polarity=False)
    centres = np.where(coarse["ok"][:, None], np.column_stack([coarse["x"], coarse["y"]]), centres)
    res = measure_rings(gray_full, None, centres, model, iterations=3, engine="auto", polarity=False)
    ok = res["ok"]
    df = pd.DataFrame({"x": res["x"][ok], "y": res["y"][ok], "score": scores[ok], "r_in": res["r_in"][ok],
                       "r_out": res["r_out"][ok], "contrast": res["contrast"][ok]})
    # Rings are disjoint: drop duplicates closer than a ring diameter (keep the stronger).
    keep_idx = []
    for i in np.argsort(-df["score"].to_numpy()):
        p = df.iloc[i][["x", "y"]].to_numpy(float)
        if all(np.hypot(*(p - df.iloc[j][["x", "y"]].to_numpy(float))) > 1.5 * model.r_out for j in keep_idx):
            keep_idx.append(i)
    df = df.iloc[sorted(keep_idx)].reset_index(drop=True)
    if len(df):
        model = replace(model, r_in=float(df["r_in"].median()), r_out=float(df["r_out"].median()),
                        contrast=float(df["contrast"].median()))
        model = estimate_colors(frame, df[["x", "y"]].to_numpy(float), model, marker_color=marker_color)
    df.attrs["model"] = model
    return df


def estimate_colors(frame, centres, model: RingModel, *, marker_color=None) -> RingModel:
    """Fill in the marker colour, tolerance and typical area of a :class:`RingModel`.

    The marker colour is ``marker_color`` if given, else the median colour of the most saturated
    1 % of the pixels inside the rings (the marker is the most colourful thing there). Its tolerance
    is 40 % of the colour distance to the nearest of the floor and the body colours.
    """
    frame = np.asarray(frame)
    if frame.ndim != 3:
        return replace(model, marker=None, marker_area=0.0)
    h, w = frame.shape[:2]
    pix = []
    r_lim = model.r_in - 1.0
    for cx, cy in centres:
        xs = np.arange(max(0, int(cx - r_lim)), min(w, int(cx + r_lim) + 2))
        ys = np.arange(max(0, int(cy - r_lim)), min(h, int(cy + r_lim) + 2))
        xx, yy = np.meshgrid(xs, ys)
        inside = np.hypot(xx - cx, yy - cy) < r_lim
        pix.append(frame[yy[inside], xx[inside]].astype(float))
    pix = np.concatenate(pix) if pix else np.zeros((0, 3))
    if len(pix) < 10:
        return replace(model, marker=None)
    gray = pix @ np.array([0.114, 0.587, 0.299])
    floorish = np.abs(gray - model.floor) < 0.15 * model.contrast
    floor_col = np.median(pix[floorish], axis=0) if floorish.sum() > 10 else np.full(3, model.floor)
    body = ~floorish
    body_col = np.median(pix[body], axis=0) if body.sum() > 10 else floor_col
    if marker_color is not None:
        mc = np.array(parse_color(marker_color), float)
    else:
        sat = pix.max(axis=1) - pix.min(axis=1)
        top = sat >= np.quantile(sat, 0.99)
        if sat[top].min() < 40:
            return replace(model, marker=None)
        mc = np.median(pix[top], axis=0)
    tol = 0.4 * min(np.linalg.norm(mc - floor_col), np.linalg.norm(mc - body_col))
    if tol < 15:
        return replace(model, marker=None)
    model = replace(model, marker=tuple(float(v) for v in mc), marker_tolerance=float(tol))
    res = measure_rings(frame, None, np.asarray(centres, float), model, iterations=1, engine="auto")
    area = float(np.median(res["marker_weight"])) if len(res["marker_weight"]) else 0.0
    return replace(model, marker_area=area) if area > 1.0 else replace(model, marker=None)
