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

Layers (docs/architecture.md): :func:`~hexbug_tracking.detect.first_frame.find_rings` (first frame,
whole image, returns a DataFrame); :func:`~hexbug_tracking.detect.measure.measure_rings` (one frame,
known rings, ndarrays, engine switch); under it this module's :func:`measure_rings_numpy` (the plain
numpy reference) and :func:`hexbug_tracking.detect._numba.measure_rings_numba` (compiled), which
share the constants defined here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import cv2
import numpy as np

from ..io.video import PlanarFrame

__all__ = ["RingModel", "measure_rings_numpy", "to_gray", "is_black", "RAY_STEP_PX", "N_ANGLES", "N_TAIL",
           "MIN_CONTRAST_FRACTION", "FLOOR_TOLERANCE", "OUTLIER_SIGMAS", "OUTLIER_FLOOR_PX", "MIN_POINT_FRACTION",
           "RECAST_PX", "BODY_LEVEL_QUANTILE", "BODY_THRESHOLD", "QUANTIZATION_VARIANCE", "MAX_EDGE_GAP", "PARTIAL_GAP", "FLOOR_SAMPLES", "FLOOR_INSET_PX",
           "FLOOR_INSET", "MEASURED_KEYS", "inner_disc"]

#: Radial step of the profile samples along each ray (pixels).
RAY_STEP_PX = 0.5
#: Default number of rays cast per ring (the knob curve in benchmarks/REPORT.md): about 0.008 px on
#: clean 720p frames; 64 rays give ~0.012 px, 128 rays ~0.006 px at 1.3x the measuring time.
N_ANGLES = 96
#: Samples at each end of a ray that give its floor level.
N_TAIL = 3
#: A ray's edge is kept when its wall contrast is at least this fraction of the ring's median.
MIN_CONTRAST_FRACTION = 0.5
#: ... and its floor level is within this fraction of the contrast of the ring's median floor.
FLOOR_TOLERANCE = 0.2
#: Edge points further than this many robust standard deviations from the circle are dropped.
OUTLIER_SIGMAS = 3.5
#: ... but never closer than this (pixels): on a clean frame the scatter is tiny.
OUTLIER_FLOOR_PX = 0.03
#: A ring is measured only if this fraction of its 2 * n_angles edge points survive.
MIN_POINT_FRACTION = 0.3
#: Rays are cast again from the new centre only if the fit moved it by more than this (pixels):
#: rays from a centre that far off still meet the edges where they are (see benchmarks/track_knobs).
RECAST_PX = 0.5
#: The body's contrast level: this quantile of the colour distance from the floor over the pixels inside
#: the ring (the body covers more than 5 % of them, a marker less, so a bright marker does not set it).
BODY_LEVEL_QUANTILE = 0.95
#: Body pixels: contrast above this fraction of the body's level; each weighs its contrast above it,
#: capped at the level (a marker weighs as body).
BODY_THRESHOLD = 0.2
#: Variance (grey levels^2) of 8-bit rounding, the least noise a pixel has.
QUANTIZATION_VARIANCE = 1.0 / 12.0
#: A ring is measured only if no arc wider than this (radians) lacks edge points: at least half of
#: its edge is in view.
MAX_EDGE_GAP = math.pi
#: With an arc wider than this (radians) without edge points (a hand, a cable; a spring spoils
#: ~20 degrees), the ring's radii are held at its own and its centre is fitted alone.
PARTIAL_GAP = math.radians(45.0)
#: The floor colour inside a ring is the per-channel median of this many pixels on a circle ...
FLOOR_SAMPLES = 64
#: ... this far inside the inner wall: max(FLOOR_INSET_PX, FLOOR_INSET * r_in) pixels.
FLOOR_INSET_PX = 1.5
FLOOR_INSET = 0.1


#: What :func:`~hexbug_tracking.detect.measure.measure_rings` returns for each ring, in the kernel's order.
MEASURED_KEYS = ("ok", "x", "y", "r_in", "r_out", "contrast", "n_points", "rms", "phi", "bx", "by", "mx", "my",
                 "marker_weight", "elong", "sigma_xy", "sigma_theta", "edge_fraction", "edge_gap", "floor_outliers")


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
    search_px : float
        Extra reach of the rays (pixels) for a first guess that may be far off.
    """

    r_in: float
    r_out: float
    sign: int
    contrast: float
    floor: float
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


def to_gray(frame) -> np.ndarray:
    """Grey levels (H, W) of a BGR (H, W, 3) or grey (H, W) frame: uint8 for uint8 input, else float32;
    the luma of a :class:`~hexbug_tracking.io.video.PlanarFrame`.

    (8-bit grey is what OpenCV's conversion gives anyway; keeping it 8-bit spares a full-frame copy.)
    """
    if isinstance(frame, PlanarFrame):
        return np.ascontiguousarray(frame.y)
    frame = np.asarray(frame)
    if frame.ndim == 3:
        if frame.dtype != np.uint8 and frame.dtype != np.float32:
            frame = frame.astype(np.float32)
        frame = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
    if frame.dtype == np.uint8:
        return np.ascontiguousarray(frame)
    return np.ascontiguousarray(frame, np.float32)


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
    """Edge points of one ring from rays cast at (cx, cy): x, y, edge (0 = outer), ray arrays, the
    median edge contrast and the median radial profile near its peak."""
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
    fo = P[:, -N_TAIL:].mean(axis=1)
    fi = P[:, :N_TAIL].mean(axis=1)
    # median radial profile; only its maximum is used, taken near the peak of the mean profile
    k_mean = int(np.argmax(P.sum(axis=0)))
    near = slice(max(0, k_mean - 2), min(n_r, k_mean + 3))
    profile = np.median(P[good_ray][:, near], axis=0) if good_ray.any() else np.zeros(1)
    xs, ys, es, rays, contrast_all = [np.zeros(0)], [np.zeros(0)], [np.zeros(0, int)], [np.zeros(0, int)], [np.zeros(0)]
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
        # the floor level and the contrast of the rays that see the floor near the ring model's level
        # (an occluder over most of the other rays does not move them)
        near = good_ray & (np.abs(fl) < FLOOR_TOLERANCE * model.contrast)
        if not near.any():
            continue
        fl_med = np.median(fl[near])
        c_med = np.median(c[good_ray & (np.abs(fl - fl_med) < FLOOR_TOLERANCE * model.contrast)])
        ok = (good_ray & has & clean & (c > MIN_CONTRAST_FRACTION * c_med) & (c > 0)
              & (np.abs(fl - fl_med) < FLOOR_TOLERANCE * abs(c_med)))
        rows = np.arange(n_angles)
        p0, p1 = P[rows, j0], P[rows, j1]
        denom = np.where(p0 != p1, p0 - p1, 1.0)
        frac = np.clip((p0 - t) / denom, 0.0, 1.0)
        r_cross = radii[j0] + (radii[j1] - radii[j0]) * frac
        ok &= np.isfinite(r_cross)
        xs.append(cx + r_cross[ok] * ca[ok])
        ys.append(cy + r_cross[ok] * sa[ok])
        es.append(np.full(int(ok.sum()), edge))
        rays.append(rows[ok])
        contrast_all.append(c[ok])
    cont = np.concatenate(contrast_all)
    return (np.concatenate(xs), np.concatenate(ys), np.concatenate(es), np.concatenate(rays),
            float(np.median(cont)) if len(cont) else 0.0, profile)


def _fit_concentric(x, y, e, cx, cy, r_out, r_in, fix_radii=False):
    """Gauss-Newton fit of two concentric circles (or of their centre alone, ``fix_radii``) with robust
    rejection; returns cx, cy, r_out, r_in, keep."""
    keep = np.ones(len(x), bool)
    for sweep in range(3):
        for _ in range(4):
            xk, yk, ek = x[keep], y[keep], e[keep]
            dx, dy = xk - cx, yk - cy
            rho = np.hypot(dx, dy)
            rho = np.where(rho > 0, rho, 1e-9)
            res = rho - np.where(ek == 0, r_out, r_in)
            J = np.column_stack([-dx / rho, -dy / rho, -(ek == 0).astype(float), -(ek == 1).astype(float)])
            has = J[:, 2:].any(axis=0) & (not fix_radii)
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
            tol = max(OUTLIER_SIGMAS * mad, OUTLIER_FLOOR_PX)
            new_keep[sel] = np.abs(res[sel] - med) <= tol
        if np.array_equal(new_keep, keep) or new_keep.sum() < 6:
            break
        keep = new_keep
    return cx, cy, r_out, r_in, keep


def _largest_gap(rays, n_angles):
    """Largest arc (radians) between two rays (indices) with an edge point (2 pi when there are none),
    and the angle of the ray where it starts."""
    used = np.unique(rays)
    if len(used) == 0:
        return 2 * math.pi, 0.0
    steps = np.diff(np.r_[used, used[0] + n_angles])
    k = int(np.argmax(steps))
    return float(steps[k]) * 2 * math.pi / n_angles, float(used[k]) * 2 * math.pi / n_angles


def _refine_one(gray, cx, cy, model, n_angles, iterations):
    out = dict(ok=False, x=np.nan, y=np.nan, r_in=np.nan, r_out=np.nan, contrast=0.0, n_points=0, rms=np.nan,
               sigma_xy=np.nan, edge_fraction=np.nan, edge_gap=np.nan)
    fix = False
    for it in range(iterations):
        x, y, e, ray, contrast, profile = _edges_numpy(gray, cx, cy, model, n_angles)
        if len(x) < MIN_POINT_FRACTION * 2 * n_angles or (e == 0).sum() < 6:
            return out
        fix = _largest_gap(ray, n_angles)[0] > PARTIAL_GAP
        ncx, ncy, r_out, r_in, keep = _fit_concentric(x, y, e, cx, cy, model.r_out, model.r_in, fix)
        shift = math.hypot(ncx - cx, ncy - cy)
        cx, cy = ncx, ncy
        if shift > model.margin or not np.isfinite(shift):
            return out
        if shift < RECAST_PX:
            break
    if keep.sum() < MIN_POINT_FRACTION * 2 * n_angles:
        return out
    gap, gap_start = _largest_gap(ray[keep], n_angles)
    if gap > MAX_EDGE_GAP:  # less than half of the edge in view
        return out
    tol = max(1.0, 0.08 * model.r_out)
    if (abs(r_out - model.r_out) > tol or abs(r_in - model.r_in) > tol or contrast < 0.4 * model.contrast
            or min((e[keep] == 0).sum(), (e[keep] == 1).sum()) < 0.2 * n_angles):
        return out
    dx, dy, ek = x[keep] - cx, y[keep] - cy, e[keep]
    rho = np.maximum(np.hypot(dx, dy), 1e-9)
    res = rho - np.where(ek == 0, r_out, r_in)
    # a real ring: a thin wall (small residuals once an ellipse, a tilted camera's view, is taken out)
    # whose median profile has the ring's contrast
    rms = float(np.sqrt(np.mean(res ** 2)))
    harmonic = np.column_stack([(dx * dx - dy * dy) / rho ** 2, 2 * dx * dy / rho ** 2])
    wall = res - harmonic @ np.linalg.lstsq(harmonic, res, rcond=None)[0]
    if np.sqrt(np.mean(wall ** 2)) > 0.3 + 0.25 * model.wall or profile.max() < MIN_CONTRAST_FRACTION * model.contrast:
        return out
    # centre covariance: residual variance times the centre block of the inverse normal matrix (radii
    # free: their Schur complement), the points counted no denser than one per pixel of edge
    jac = np.column_stack([dx / rho, dy / rho])
    normal = jac.T @ jac
    if not fix:
        for edge in (0, 1):
            g = jac[ek == edge].sum(axis=0)
            normal -= np.outer(g, g) / max(int((ek == edge).sum()), 1)
    dof = len(res) - (2 if fix else 4)
    density = max(1.0, n_angles / (2 * math.pi * model.r_out))
    det = normal[0, 0] * normal[1, 1] - normal[0, 1] ** 2
    var = float((res ** 2).sum()) / max(dof, 1) * density * 0.5 * (normal[0, 0] + normal[1, 1]) / det \
        if det > 0 else np.inf
    out.update(ok=True, x=cx, y=cy, r_in=r_in, r_out=r_out, contrast=contrast, n_points=int(keep.sum()), rms=rms,
               sigma_xy=math.sqrt(var), edge_fraction=keep.sum() / (2.0 * n_angles), edge_gap=gap,
               edge_gap_start=gap_start)
    return out


def pixel_colours(frame, gray, ys, xs) -> np.ndarray:
    """Colour values (M, C) of the pixels (ys, xs): B, G, R of a BGR frame, Y, U, V of a
    :class:`~hexbug_tracking.io.video.PlanarFrame` (each pixel's chroma sample of its 2 x 2 block), or
    the grey level (C = 1) when ``frame`` is None or grey."""
    if isinstance(frame, PlanarFrame):
        planes = (frame.y[ys, xs], frame.u[ys // 2, xs // 2], frame.v[ys // 2, xs // 2])
        return np.column_stack(planes).astype(np.float64)
    if frame is not None and np.ndim(frame) == 3:
        return frame[ys, xs].astype(np.float64)
    return np.asarray(gray)[ys, xs].astype(np.float64)[:, None]


def inner_disc(frame, gray, cx, cy, r_in):
    """The pixels inside a ring and its floor colour: what the body axis and the marker are measured on.

    Parameters
    ----------
    frame : (H, W, 3) array, PlanarFrame or None
        Colour frame (BGR, or planar YUV); None or grey: ``gray`` is used.
    gray : (H, W) array
    cx, cy, r_in : float
        Ring centre and inner radius (pixels).

    Returns
    -------
    dict or None
        ``dx``, ``dy`` (M,) pixel offsets from the centre (pixels ``r < r_in - 1``); ``colour`` (M, C)
        their values (C = 3 channels, or 1 for grey); ``floor`` (C,) the per-channel median of
        :data:`FLOOR_SAMPLES` pixels on a circle :data:`FLOOR_INSET` inside the wall and
        ``floor_samples`` (K, C) those pixels at angles ``floor_angles`` (K,); ``noise2`` the mean per-channel variance of the floor
        (robust, from the samples); ``distance`` (M,) each pixel's colour distance from the floor.
        None when the circle leaves the frame.
    """
    h, w = gray.shape[:2]
    r_f = r_in - max(FLOOR_INSET_PX, FLOOR_INSET * r_in)
    a = 2 * np.pi * np.arange(FLOOR_SAMPLES) / FLOOR_SAMPLES
    fx = np.floor(cx + r_f * np.cos(a) + 0.5).astype(int)
    fy = np.floor(cy + r_f * np.sin(a) + 0.5).astype(int)
    in_frame = (fx >= 0) & (fx < w) & (fy >= 0) & (fy < h)
    r_lim = r_in - 1.0
    x0, x1 = max(0, int(math.floor(cx - r_lim))), min(w - 1, int(math.ceil(cx + r_lim)))
    y0, y1 = max(0, int(math.floor(cy - r_lim))), min(h - 1, int(math.ceil(cy + r_lim)))
    if in_frame.sum() < FLOOR_SAMPLES // 2 or x1 < x0 or y1 < y0:
        return None
    samples = pixel_colours(frame, gray, fy[in_frame], fx[in_frame])
    floor = np.median(samples, axis=0)
    yy, xx = np.mgrid[y0:y1 + 1, x0:x1 + 1]
    dx, dy = xx - cx, yy - cy
    inside = dx * dx + dy * dy < r_lim * r_lim
    values = pixel_colours(frame, gray, yy[inside], xx[inside])
    return dict(dx=dx[inside], dy=dy[inside], colour=values, floor=floor, floor_samples=samples,
                floor_angles=a[in_frame],
                noise2=float(np.mean((1.4826 * np.median(np.abs(samples - floor), axis=0)) ** 2)) + QUANTIZATION_VARIANCE,
                distance=np.sqrt(((values - floor) ** 2).sum(axis=1)))


def _polarity_one(frame, gray, cx, cy, r_in, marker, tolerance, hidden_start=0.0, hidden=0.0):
    """Body axis angle (mod pi), centroid, marker centroid and their quality, of one Hexbug (numpy reference).

    ``marker`` is the node's (B, G, R) marker colour and ``tolerance`` its colour tolerance (0: no
    marker). ``hidden_start`` .. ``+ hidden`` (radians) is the arc of the ring's edge an occluder hides
    (``hidden`` 0: none); when it reaches inside the ring (two or more pixels of the floor circle in
    that sector off the floor colour) the body is not measured.
    """
    result = dict(phi=np.nan, bx=np.nan, by=np.nan, mx=np.nan, my=np.nan, marker_weight=0.0, elong=np.nan,
                  sigma_theta=np.nan, floor_outliers=np.nan)
    disc = inner_disc(frame, gray, cx, cy, r_in)
    if disc is None or not len(disc["dx"]):
        return result
    dx, dy, b = disc["dx"], disc["dy"], disc["distance"]
    level = np.partition(b, int(BODY_LEVEL_QUANTILE * (len(b) - 1)))[int(BODY_LEVEL_QUANTILE * (len(b) - 1))]
    off_floor = np.sqrt(((disc["floor_samples"] - disc["floor"]) ** 2).sum(axis=1))
    result["floor_outliers"] = float(np.mean(off_floor > 0.5 * level))
    if hidden > 0:
        sector = np.mod(disc["floor_angles"] - hidden_start, 2 * np.pi) < hidden
        if (sector & (off_floor > 0.5 * level)).sum() >= 2:
            return result
    t0 = BODY_THRESHOLD * level
    wgt = np.clip(np.minimum(b, level) - t0, 0, None)
    m0 = wgt.sum()
    if not m0 > 0:
        return result
    bx, by = (wgt * dx).sum() / m0, (wgt * dy).sum() / m0
    ux, uy = dx - bx, dy - by
    mu20, mu02, mu11 = (wgt * ux * ux).sum() / m0, (wgt * uy * uy).sum() / m0, (wgt * ux * uy).sum() / m0
    am, cm = mu20 - mu02, 2 * mu11
    # the axis angle's sensitivity to each body pixel's weight, times the pixels' noise
    dphi = 0.5 * (2 * am * (ux * uy - mu11) - cm * (ux * ux - uy * uy - am)) / (m0 * max(am * am + cm * cm, 1e-300))
    result.update(phi=0.5 * math.atan2(cm, am), bx=bx, by=by, elong=math.hypot(am, cm) / max(mu20 + mu02, 1e-12),
                  sigma_theta=math.sqrt(disc["noise2"] * float((dphi[wgt > 0] ** 2).sum())))
    if tolerance > 0 and disc["colour"].shape[1] == 3:
        dist = np.sqrt(((disc["colour"].astype(np.float32) - np.asarray(marker, np.float32)) ** 2).sum(axis=1))
        mw = np.clip(1.0 - dist / tolerance, 0, None)
        s = mw.sum()
        result["marker_weight"] = float(s)
        if s > 0:
            result.update(mx=(mw * dx).sum() / s, my=(mw * dy).sum() / s)
    return result


def measure_rings_numpy(frame, gray, centres, radii, model, markers, n_angles, iterations, polarity):
    """The plain numpy reference of :func:`hexbug_tracking.detect.measure.measure_rings` (same contract;
    ``radii`` is the (N, 2) array of each ring's (r_in, r_out), ``markers`` a
    :class:`~hexbug_tracking.detect.appearance.Markers`)."""
    n = len(centres)
    out = {k: np.full(n, np.nan) for k in MEASURED_KEYS}
    out["ok"] = np.zeros(n, bool)
    out["n_points"] = np.zeros(n, int)
    out["marker_weight"] = np.zeros(n)
    colours, tolerances = markers.kernel_arrays(n)
    for i, (cx, cy) in enumerate(centres):
        if not (np.isfinite(cx) and np.isfinite(cy) and np.all(np.isfinite(radii[i]))):
            continue
        ring = replace(model, r_in=float(radii[i, 0]), r_out=float(radii[i, 1]))
        r = _refine_one(gray, float(cx), float(cy), ring, n_angles, iterations)
        gap_start = r.pop("edge_gap_start", 0.0)
        for k, v in r.items():
            out[k][i] = v
        if r["ok"] and polarity:
            hidden = r["edge_gap"] if r["edge_gap"] > PARTIAL_GAP else 0.0
            p = _polarity_one(frame, gray, r["x"], r["y"], ring.r_in, colours[i], tolerances[i], gap_start, hidden)
            for k, v in p.items():
                out[k][i] = v
    return out


def is_black(frame, *, level: float = 8.0) -> bool:
    """True if every pixel of the frame is darker than ``level`` grey levels (a blank frame; a
    :class:`~hexbug_tracking.io.video.PlanarFrame`'s luma in its own levels)."""
    if isinstance(frame, PlanarFrame):
        return bool(frame.y.max() < (16 + level * 219 / 255 if frame.limited else level))
    return bool(np.asarray(frame).max() < level)

