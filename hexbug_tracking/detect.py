"""Ring detection, sub-pixel ring-centre refinement and Hexbug polarity, frame by frame.

The node position is the centre of a ring (an annulus of known inner and outer radius), never the
centroid of the Hexbug inside it. The centre comes from a fit of two concentric circles to edge
points found along ``n_angles`` rays cast from the current estimate: on each ray the profile is
sampled (bilinear, 0.5 px steps) across the ring wall and the outer and inner edges are placed where
the profile crosses half-way between the wall level and the floor level *of that ray* (so an
illumination gradient does not bias it). Rays spoiled by a spring, the Hexbug or an occluder (the
profile does not return to the floor level, or the contrast is wrong) are dropped, then edge points
with outlying residuals are dropped (median absolute deviation), and the fit is repeated after
re-casting the rays from the new centre. Anti-aliasing and blur move both edges of a ring radially,
symmetrically about its centre, so the centre is unbiased.

The polarity is the Hexbug's body axis from the second moments of the body inside the ring (its
contrast against the floor, the ring wall excluded), with head and tail told apart by the head
marker (pixels close to the marker colour) or, where the marker is not seen, by continuity with
the previous frame (first frame: the body sits ahead of the ring centre, the Hexbug pushes forward).

Layers (STYLE.md): :func:`find_rings` (first frame, whole image, returns a DataFrame);
:func:`measure_rings` (one frame, known rings, ndarrays); the kernels ``_measure_numpy`` (plain
numpy reference) and ``_measure_numba`` (compiled), chosen by ``engine``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import cv2
import numpy as np
import pandas as pd

from .errors import ParameterError, VideoError

__all__ = ["RingModel", "find_rings", "measure_rings", "to_gray", "is_black", "resolve_engine", "parse_color",
           "estimate_colors", "RAY_STEP_PX", "N_ANGLES"]

#: Radial step of the profile samples along each ray (pixels).
RAY_STEP_PX = 0.5
#: Default number of rays cast per ring.
N_ANGLES = 128
#: Samples at each end of a ray that give its floor level.
_N_TAIL = 3
#: A ray's edge is kept when its wall contrast is at least this fraction of the ring's median.
_MIN_CONTRAST_FRACTION = 0.5
#: ... and its floor level is within this fraction of the contrast of the ring's median floor.
_FLOOR_TOLERANCE = 0.2
#: Edge points further than this many robust standard deviations from the circle are dropped.
_OUTLIER_SIGMAS = 3.5
#: ... but never closer than this (pixels): on a clean frame the scatter is tiny.
_OUTLIER_FLOOR_PX = 0.03
#: A ring is measured only if this fraction of its 2 * n_angles edge points survive.
_MIN_POINT_FRACTION = 0.3
#: Rays are cast again from the new centre only if the fit moved it by more than this (pixels):
#: rays from a centre that far off still meet the edges where they are (see benchmarks/track_knobs).
_RECAST_PX = 0.5
#: Body pixels: contrast above this fraction of the largest contrast inside the ring.
_BODY_THRESHOLD = 0.2
_NAMED_COLORS = {"red": (0, 0, 255), "green": (0, 255, 0), "blue": (255, 0, 0), "yellow": (0, 255, 255),
                 "cyan": (255, 255, 0), "magenta": (255, 0, 255), "orange": (0, 165, 255),
                 "white": (255, 255, 255), "black": (0, 0, 0)}


def resolve_engine(engine: str) -> str:
    """``"auto"`` -> ``"numba"``; anything else but ``"numpy"`` / ``"numba"`` raises ParameterError."""
    if engine == "auto":
        return "numba"
    if engine not in ("numpy", "numba"):
        raise ParameterError(f"engine must be 'auto', 'numpy' or 'numba', got {engine!r}")
    return engine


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


@dataclass(frozen=True)
class RingModel:
    """What every ring of one video looks like (found on the first frame, fixed afterwards).

    Attributes
    ----------
    r_in, r_out : float
        Radii of the inner and outer edges of the wall (pixels, half-level contour).
    sign : int
        +1 for rings lighter than the floor, -1 for darker.
    contrast : float
        Median wall-minus-floor grey-level difference (positive, grey levels).
    floor : float
        Median floor grey level.
    marker : (3,) tuple of float or None
        Head-marker colour (B, G, R), None when no marker was found.
    marker_tolerance : float
        Colour distance (grey levels) below which a pixel counts as marker.
    marker_area : float
        Typical summed marker weight of one Hexbug (pixels) on the first frame.
    search_px : float
        Extra reach of the rays (pixels) for a first guess that may be far off.
    """

    r_in: float
    r_out: float
    sign: int
    contrast: float
    floor: float
    marker: tuple | None = None
    marker_tolerance: float = 60.0
    marker_area: float = 0.0
    search_px: float = 0.0

    @property
    def wall(self) -> float:
        return self.r_out - self.r_in

    @property
    def margin(self) -> float:
        """How far beyond the wall each ray reaches (pixels), which bounds the motion per frame.

        ``max(5, 1.25 * wall, search_px)``.
        """
        return max(5.0, 1.25 * self.wall, self.search_px)

    @property
    def contrast_name(self) -> str:
        return "light" if self.sign > 0 else "dark"


def to_gray(frame: np.ndarray) -> np.ndarray:
    """Grey levels (H, W) of a BGR (H, W, 3) or grey (H, W) frame: uint8 for uint8 input, else float32.

    (8-bit grey is what OpenCV's conversion gives anyway; keeping it 8-bit spares a full-frame copy.)
    """
    frame = np.asarray(frame)
    if frame.ndim == 3:
        if frame.dtype != np.uint8 and frame.dtype != np.float32:
            frame = frame.astype(np.float32)
        frame = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
    if frame.dtype == np.uint8:
        return np.ascontiguousarray(frame)
    return np.ascontiguousarray(frame, np.float32)


# ----------------------------------------------------------------------------- first frame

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
    pix, ring_pix = [], []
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


# ----------------------------------------------------------------------------- every frame

def _bilinear(g, x, y):
    """Bilinear interpolation of ``g`` at float coordinates; NaN outside the image."""
    h, w = g.shape
    x0 = np.floor(x)
    y0 = np.floor(y)
    inside = (x0 >= 0) & (y0 >= 0) & (x0 <= w - 2) & (y0 <= h - 2)
    xi = np.where(inside, x0, 0).astype(np.intp)
    yi = np.where(inside, y0, 0).astype(np.intp)
    fx = x - x0
    fy = y - y0
    v = (g[yi, xi] * (1 - fx) * (1 - fy) + g[yi, xi + 1] * fx * (1 - fy)
         + g[yi + 1, xi] * (1 - fx) * fy + g[yi + 1, xi + 1] * fx * fy)
    return np.where(inside, v, np.nan)


def _edges_numpy(gray, cx, cy, model, n_angles):
    """Edge points of one ring from rays cast at (cx, cy): (x, y, edge) arrays, edge 0 = outer."""
    m = model.margin
    radii = np.arange(model.r_in - m, model.r_out + m + 1e-9, RAY_STEP_PX)
    ang = 2 * np.pi * np.arange(n_angles) / n_angles
    ca, sa = np.cos(ang), np.sin(ang)
    P = model.sign * (_bilinear(gray, cx + radii[None, :] * ca[:, None], cy + radii[None, :] * sa[:, None])
                      - model.floor)
    good_ray = np.all(np.isfinite(P), axis=1)
    P = np.where(good_ray[:, None], P, 0.0)
    n_r = len(radii)
    idx = np.arange(n_r)
    band = (radii >= model.r_in - m / 2) & (radii <= model.r_out + m / 2)
    Pb = np.where(band[None, :], P, -np.inf)
    kp = np.argmax(Pb, axis=1)
    peak = P[np.arange(n_angles), kp]
    fo = P[:, -_N_TAIL:].mean(axis=1)
    fi = P[:, :_N_TAIL].mean(axis=1)
    # median radial profile; only its maximum is used, taken near the peak of the mean profile
    k_mean = int(np.argmax(P.sum(axis=0)))
    near = slice(max(0, k_mean - 2), min(n_r, k_mean + 3))
    profile = np.median(P[good_ray][:, near], axis=0) if good_ray.any() else np.zeros(1)
    xs, ys, es = [], [], []
    contrast_all = []
    for edge, fl in ((0, fo), (1, fi)):
        c = peak - fl
        t = (peak + fl) / 2
        below = P < t[:, None]
        if edge == 0:
            cand = below & (idx[None, :] > kp[:, None])
            has = cand.any(axis=1)
            j = np.argmax(cand, axis=1)
            j0, j1 = np.maximum(j - 1, 0), j
            # beyond the crossing the profile must stay below the threshold (no spring, no neighbour)
            after = np.where(idx[None, :] >= (j + 2)[:, None], P, -np.inf).max(axis=1)
            clean = after < t
        else:
            cand = below & (idx[None, :] < kp[:, None])
            has = cand.any(axis=1)
            j = n_r - 1 - np.argmax(cand[:, ::-1], axis=1)
            j0, j1 = np.minimum(j + 1, n_r - 1), j
            before = np.where(idx[None, :] <= (j - 2)[:, None], P, -np.inf).max(axis=1)
            clean = before < t
        c_med = np.median(c[good_ray]) if good_ray.any() else 0.0
        fl_med = np.median(fl[good_ray]) if good_ray.any() else 0.0
        ok = (good_ray & has & clean & (c > _MIN_CONTRAST_FRACTION * c_med) & (c > 0)
              & (np.abs(fl - fl_med) < _FLOOR_TOLERANCE * abs(c_med)))
        rows = np.arange(n_angles)
        p0, p1 = P[rows, j0], P[rows, j1]
        denom = np.where(p0 != p1, p0 - p1, 1.0)
        frac = np.clip((p0 - t) / denom, 0.0, 1.0)
        r_cross = radii[j0] + (radii[j1] - radii[j0]) * frac
        ok &= np.isfinite(r_cross)
        xs.append(cx + r_cross[ok] * ca[ok])
        ys.append(cy + r_cross[ok] * sa[ok])
        es.append(np.full(int(ok.sum()), edge))
        contrast_all.append(c[ok])
    cont = np.concatenate(contrast_all)
    return (np.concatenate(xs), np.concatenate(ys), np.concatenate(es),
            float(np.median(cont)) if len(cont) else 0.0, radii, profile, float(np.median(fi[good_ray])) if good_ray.any() else 0.0)


def _fit_concentric(x, y, e, cx, cy, r_out, r_in):
    """Gauss-Newton fit of two concentric circles with robust rejection; returns cx, cy, r_out, r_in, keep."""
    keep = np.ones(len(x), bool)
    for sweep in range(3):
        for _ in range(4):
            xk, yk, ek = x[keep], y[keep], e[keep]
            dx, dy = xk - cx, yk - cy
            rho = np.hypot(dx, dy)
            rho = np.where(rho > 0, rho, 1e-9)
            res = rho - np.where(ek == 0, r_out, r_in)
            J = np.column_stack([-dx / rho, -dy / rho, -(ek == 0).astype(float), -(ek == 1).astype(float)])
            has = J[:, 2:].any(axis=0)
            J = J[:, np.r_[True, True, has]]
            step = np.linalg.lstsq(J, -res, rcond=None)[0]
            cx += step[0]
            cy += step[1]
            k = 2
            if has[0]:
                r_out += step[k]
                k += 1
            if has[1]:
                r_in += step[k]
            if abs(step[0]) + abs(step[1]) < 1e-6:
                break
        if sweep == 2:
            break
        rho = np.hypot(x - cx, y - cy)
        res = rho - np.where(e == 0, r_out, r_in)
        new_keep = np.ones(len(x), bool)
        for edge in (0, 1):
            sel = e == edge
            if sel.sum() < 3:
                continue
            r_sel = res[sel & keep]
            med = np.median(r_sel) if len(r_sel) else 0.0
            mad = 1.4826 * np.median(np.abs(r_sel - med)) if len(r_sel) else 0.0
            tol = max(_OUTLIER_SIGMAS * mad, _OUTLIER_FLOOR_PX)
            new_keep[sel] = np.abs(res[sel] - med) <= tol
        if np.array_equal(new_keep, keep) or new_keep.sum() < 6:
            break
        keep = new_keep
    return cx, cy, r_out, r_in, keep


def _refine_one(gray, cx, cy, model, n_angles, iterations):
    out = dict(ok=False, x=np.nan, y=np.nan, r_in=np.nan, r_out=np.nan, contrast=0.0, n_points=0, rms=np.nan,
               interior=0.0)
    for it in range(iterations):
        x, y, e, contrast, radii, profile, interior = _edges_numpy(gray, cx, cy, model, n_angles)
        if len(x) < _MIN_POINT_FRACTION * 2 * n_angles or (e == 0).sum() < 6:
            return out
        ncx, ncy, r_out, r_in, keep = _fit_concentric(x, y, e, cx, cy, model.r_out, model.r_in)
        shift = math.hypot(ncx - cx, ncy - cy)
        cx, cy = ncx, ncy
        if shift > model.margin or not np.isfinite(shift):
            return out
        if shift < _RECAST_PX:
            break
    if keep.sum() < _MIN_POINT_FRACTION * 2 * n_angles:
        return out
    # the surviving points must surround the centre, not sit on one side of it
    ang = np.arctan2(y[keep] - cy, x[keep] - cx)
    if math.hypot(np.cos(ang).mean(), np.sin(ang).mean()) > 0.5:
        return out
    tol = max(1.0, 0.08 * model.r_out)
    if (abs(r_out - model.r_out) > tol or abs(r_in - model.r_in) > tol or contrast < 0.4 * model.contrast
            or min((e[keep] == 0).sum(), (e[keep] == 1).sum()) < 0.2 * n_angles):
        return out
    rho = np.hypot(x[keep] - cx, y[keep] - cy)
    res = rho - np.where(e[keep] == 0, r_out, r_in)
    # a real ring: a thin circular wall (small residuals) whose median profile has the ring's contrast
    if np.sqrt(np.mean(res ** 2)) > 0.3 + 0.25 * model.wall or profile.max() < _MIN_CONTRAST_FRACTION * model.contrast:
        return out
    out.update(ok=True, x=cx, y=cy, r_in=r_in, r_out=r_out, contrast=contrast, n_points=int(keep.sum()),
               rms=float(np.sqrt(np.mean(res ** 2))), interior=interior)
    return out


def _polarity_one(frame, gray, cx, cy, model, interior):
    """Body axis angle (mod pi), body centroid and marker centroid of one Hexbug (numpy reference)."""
    h, w = gray.shape
    r_lim = model.r_in - 1.0
    x0, x1 = max(0, int(math.floor(cx - r_lim))), min(w - 1, int(math.ceil(cx + r_lim)))
    y0, y1 = max(0, int(math.floor(cy - r_lim))), min(h - 1, int(math.ceil(cy + r_lim)))
    yy, xx = np.mgrid[y0:y1 + 1, x0:x1 + 1]
    dx, dy = xx - cx, yy - cy
    inside = dx * dx + dy * dy < r_lim * r_lim
    b = np.abs(model.sign * (gray[y0:y1 + 1, x0:x1 + 1] - model.floor) - interior)
    b = np.where(inside, b, 0.0)
    t0 = _BODY_THRESHOLD * b.max()
    wgt = np.clip(b - t0, 0, None)
    m0 = wgt.sum()
    result = dict(phi=np.nan, bx=np.nan, by=np.nan, mx=np.nan, my=np.nan, marker_weight=0.0, elong=0.0)
    if not m0 > 0:
        return result
    bx, by = (wgt * dx).sum() / m0, (wgt * dy).sum() / m0
    ux, uy = dx - bx, dy - by
    mu20, mu02, mu11 = (wgt * ux * ux).sum() / m0, (wgt * uy * uy).sum() / m0, (wgt * ux * uy).sum() / m0
    result.update(phi=0.5 * math.atan2(2 * mu11, mu20 - mu02), bx=bx, by=by,
                  elong=math.hypot(mu20 - mu02, 2 * mu11) / max(mu20 + mu02, 1e-12))
    if model.marker is not None and frame is not None and frame.ndim == 3:
        col = frame[y0:y1 + 1, x0:x1 + 1].astype(np.float32)
        dist = np.sqrt(((col - np.asarray(model.marker, np.float32)) ** 2).sum(axis=2))
        mw = np.where(inside, np.clip(1.0 - dist / model.marker_tolerance, 0, None), 0.0)
        s = mw.sum()
        result["marker_weight"] = float(s)
        if s > 0:
            result.update(mx=(mw * dx).sum() / s, my=(mw * dy).sum() / s)
    return result


def _measure_numpy(frame, gray, centres, model, n_angles, iterations, polarity):
    n = len(centres)
    keys = ("ok", "x", "y", "r_in", "r_out", "contrast", "n_points", "rms", "phi", "bx", "by", "mx", "my",
            "marker_weight", "elong")
    out = {k: np.full(n, np.nan) for k in keys}
    out["ok"] = np.zeros(n, bool)
    out["n_points"] = np.zeros(n, int)
    out["marker_weight"] = np.zeros(n)
    for i, (cx, cy) in enumerate(centres):
        if not (np.isfinite(cx) and np.isfinite(cy)):
            continue
        r = _refine_one(gray, float(cx), float(cy), model, n_angles, iterations)
        for k in ("ok", "x", "y", "r_in", "r_out", "contrast", "n_points", "rms"):
            out[k][i] = r[k]
        if r["ok"] and polarity:
            p = _polarity_one(frame, gray, r["x"], r["y"], model, r["interior"])
            for k, v in p.items():
                out[k][i] = v
    return out


def measure_rings(frame, gray, centres, model: RingModel, *, n_angles: int = N_ANGLES, iterations: int = 2,
                  polarity: bool = True, engine: str = "auto") -> dict:
    """Refine the centre of each ring near ``centres`` and measure its Hexbug's body axis.

    Parameters
    ----------
    frame : (H, W, 3) uint8 BGR array or None
        Colour frame (for the marker); may be a grey (H, W) array if ``gray`` is None.
    gray : (H, W) uint8 or float32 array or None
        Grey levels (computed from ``frame`` when None).
    centres : (N, 2) float array, pixels
        Starting guesses (e.g. last frame's centres); NaN rows are skipped. They must lie within
        ``model.margin`` of the true centres.
    model : RingModel
    n_angles : int
        Rays per ring.
    iterations : int
        Most passes of (cast rays, fit) per ring; a pass re-casts the rays from the last centre, and
        is skipped once the centre moved by less than 0.5 px.
    polarity : bool
        Also measure the Hexbug body axis and marker.
    engine : {"auto", "numpy", "numba"}

    Returns
    -------
    dict of (N,) arrays
        ``ok`` (ring measured), ``x``, ``y`` (centre, pixels), ``r_in``, ``r_out`` (pixels),
        ``contrast`` (grey levels), ``n_points`` (edge points used), ``rms`` (fit residual, pixels),
        ``phi`` (body axis angle modulo pi, radians), ``bx``, ``by`` (body centroid relative to the
        ring centre, pixels), ``mx``, ``my`` (marker centroid relative to the ring centre, pixels,
        NaN if no marker pixel), ``marker_weight`` (summed marker weight, pixels), ``elong``
        (body elongation 0..1).
    """
    if n_angles < 16 or iterations < 1:
        raise ParameterError(f"need n_angles >= 16 and iterations >= 1, got {n_angles}, {iterations}")
    engine = resolve_engine(engine)
    centres = np.asarray(centres, float).reshape(-1, 2)
    if gray is None:
        gray = to_gray(frame)
    gray = np.ascontiguousarray(gray) if np.asarray(gray).dtype == np.uint8 else np.ascontiguousarray(gray, np.float32)
    if engine == "numba":
        from ._detect_numba import measure_numba

        return measure_numba(frame, gray, centres, model, n_angles, iterations, polarity)
    return _measure_numpy(frame, gray, centres, model, n_angles, iterations, polarity)


def is_black(frame: np.ndarray, *, level: float = 8.0) -> bool:
    """True if every pixel of the frame is darker than ``level`` grey levels (a blank frame)."""
    return bool(np.asarray(frame).max() < level)

