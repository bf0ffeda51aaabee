"""Lattice sites for the rings found on the first frame, and identities kept frame after frame.

:func:`assign_lattice` arranges the W * L ring centres of one frame into the W x L lattice: the two
lattice directions come from the nearest-neighbour bonds (their angles, folded modulo 90 degrees),
the long axis ``e_par`` is the direction holding L nodes (for W == L, the one closer to the image x
axis), oriented to the right (down for a ladder within 17 degrees of vertical), and ``e_perp`` is
perpendicular to it, oriented down (right for a near-horizontal ``e_perp``). Columns are consecutive groups of W along ``e_par`` (robust to the
transverse swings of the ladder), rows are ordered along ``e_perp`` within a column: row 0 / col 0 is
the top-left node as seen in the image (for a vertical ladder: column 0 on top, row 0 on the left).

:class:`SiteTracker` then follows every site on its own: each ring is searched only around its
predicted position (last position plus last velocity, within ``RingModel.margin``), so identities
cannot swap. A ring missed there (it moved faster than predicted) is looked for once more with
rays reaching ``FAST_REACH`` times further. A ring that cannot be measured (hidden by a hand, out of the frame) gets NaN and is
searched for again, every frame, within ``REACQUIRE_FRACTION`` of a lattice spacing of where it was
last seen, away from the other rings; it is picked up again when a ring fit succeeds there.
Per-site search windows make a global linker unnecessary here (trackpy's linker is the benchmark's
baseline, see ``benchmarks/bench_track.py``).
"""

from __future__ import annotations

import math
from dataclasses import replace

import cv2
import numpy as np

from .detect.first_frame import circle_kernels
from .detect.appearance import Markers
from .detect.measure import measure_rings
from .detect.rings import N_ANGLES, PARTIAL_GAP, RingModel, to_gray
from .errors import LatticeError

__all__ = ["LatticeFit", "assign_lattice", "SiteTracker", "REACQUIRE_FRACTION", "FAST_REACH",
           "RADIUS_UPDATE", "MAX_FLOOR_OUTLIERS"]

#: A lost ring is searched for within this fraction of the lattice spacing of its last position.
REACQUIRE_FRACTION = 0.45
#: A ring missed where predicted is first looked for again with rays reaching this many margins.
FAST_REACH = 2.5
#: Weight of a new measurement in each ring's running radii.
RADIUS_UPDATE = 0.1
#: A body axis is not kept when more than this fraction of the floor circle inside its ring is off the
#: floor colour (a body's two ends take ~10-20 %; more is an occluder over the interior).
MAX_FLOOR_OUTLIERS = 0.35


class LatticeFit:
    """Result of :func:`assign_lattice`.

    Attributes
    ----------
    order : (W * L,) int array
        ``centres[order[node]]`` is the ring of node ``row * L + col``.
    e_par, e_perp : (2,) float arrays
        Unit vectors of the ladder's long axis and across it (image frame).
    spacing : float
        Median nearest-neighbour distance (pixels).
    angle : float
        Angle of ``e_par`` (radians, image frame).
    """

    def __init__(self, order, e_par, e_perp, spacing):
        self.order = np.asarray(order, int)
        self.e_par = np.asarray(e_par, float)
        self.e_perp = np.asarray(e_perp, float)
        self.spacing = float(spacing)
        self.angle = math.atan2(self.e_par[1], self.e_par[0])


def _fmt_positions(p, limit=8):
    txt = ", ".join(f"({x:.0f}, {y:.0f})" for x, y in p[:limit])
    return txt + (", ..." if len(p) > limit else "")


def _orient(e, axis):
    """Sign of a lattice direction: along +x (axis 0) or +y (axis 1) unless nearly perpendicular to it."""
    if abs(e[axis]) >= 0.3:
        return e if e[axis] > 0 else -e
    return e if e[1 - axis] > 0 else -e


def assign_lattice(centres: np.ndarray, width: int, length: int, *, source: str = "video") -> LatticeFit:
    """Arrange ring centres into a W x L lattice (see the module docstring).

    Parameters
    ----------
    centres : (M, 2) float array, pixels
    width, length : int
        W rows and L columns.

    Raises
    ------
    LatticeError
        If M != W * L (the message says how many rings were found and where), or if the rings do not
        form a W x L lattice.
    """
    centres = np.asarray(centres, float).reshape(-1, 2)
    n = width * length
    if len(centres) != n:
        raise LatticeError(f"{source}: found {len(centres)} rings, expected W x L = {width} x {length} = {n}; "
                           f"rings at {_fmt_positions(centres)}; check --width/--length, --roi or --ring-radius")
    if n == 1:
        return LatticeFit([0], [1.0, 0.0], [0.0, 1.0], 0.0)
    d = np.hypot(*(centres[:, None, :] - centres[None, :, :]).transpose(2, 0, 1))
    np.fill_diagonal(d, np.inf)
    spacing = float(np.median(d.min(axis=1)))
    i, j = np.nonzero(np.triu(d < 1.35 * spacing))
    vec = centres[j] - centres[i]
    ang = np.arctan2(vec[:, 1], vec[:, 0])
    phi0 = 0.25 * math.atan2(np.sin(4 * ang).sum(), np.cos(4 * ang).sum())
    options = []
    for a in (phi0, phi0 + math.pi / 2):
        e_par = _orient(np.array([math.cos(a), math.sin(a)]), 0)
        e_perp = _orient(np.array([-e_par[1], e_par[0]]), 1)
        ext_par = np.ptp(centres @ e_par)
        ext_perp = np.ptp(centres @ e_perp)
        want = (length - 1) / max(width - 1, 1e-9)
        have = ext_par / max(ext_perp, 1e-9 * spacing) if width > 1 else (np.inf if ext_par > ext_perp else 0.0)
        mismatch = abs(math.log(max(have, 1e-12) / want)) if width > 1 and length > 1 else (
            0.0 if (width == 1) == (have == np.inf) else 1.0)
        options.append((round(mismatch, 6), -abs(e_par[0]), e_par, e_perp))
    options.sort(key=lambda o: (o[0], o[1]))
    _, _, e_par, e_perp = options[0]
    par = centres @ e_par
    perp = centres @ e_perp
    by_par = np.argsort(par, kind="stable")
    order = np.empty(n, int)
    for col in range(length):
        members = by_par[col * width:(col + 1) * width]
        members = members[np.argsort(perp[members], kind="stable")]
        for row in range(width):
            order[row * length + col] = members[row]
    p = centres[order].reshape(width, length, 2)
    steps, along = [], []
    if length > 1:
        d_row = np.diff(p, axis=1).reshape(-1, 2)
        steps.append(np.hypot(*d_row.T))
        along.append(d_row @ e_par)
    if width > 1:
        d_col = np.diff(p, axis=0).reshape(-1, 2)
        steps.append(np.hypot(*d_col.T))
        along.append(d_col @ e_perp)
    steps = np.concatenate(steps)
    along = np.concatenate(along)
    if np.any(steps < 0.5 * spacing) or np.any(steps > 1.8 * spacing) or np.any(along < 0.5 * spacing):
        raise LatticeError(f"{source}: the {n} rings found do not form a {width} x {length} lattice (neighbour "
                           f"distances {steps.min():.0f}..{steps.max():.0f} px for a spacing of {spacing:.0f} px); "
                           "check --width/--length")
    return LatticeFit(order, e_par, e_perp, spacing)


class SiteTracker:
    """Follows every lattice site from frame to frame (see the module docstring).

    Parameters
    ----------
    positions : (N, 2) float array, pixels
        Ring centres on the starting frame, in node order.
    model : RingModel
    spacing : float
        Lattice spacing (pixels).
    radii : (N, 2) float array, pixels, optional
        Each ring's own (r_in, r_out) on the starting frame (default the model's); afterwards each is
        followed as a running mean (weight :data:`RADIUS_UPDATE`) of its fully seen measurements
        and held while part of its edge is hidden.
    markers : Markers, optional
        Each node's head marker (:mod:`hexbug_tracking.detect.appearance`); can be set later
        (attribute ``markers``), e.g. once learned from the first frames.
    n_angles, iterations : int
        Passed to :func:`~hexbug_tracking.detect.measure.measure_rings`.
    engine : {"auto", "numpy", "numba"}
    """

    def __init__(self, positions, model: RingModel, spacing: float, *, radii=None, markers: Markers | None = None,
                 n_angles: int = N_ANGLES, iterations: int = 2, engine: str = "auto"):
        self.last = np.array(positions, float).reshape(-1, 2)
        self.prev = self.last.copy()
        self.markers = Markers.none(len(self.last)) if markers is None else markers
        self.found = np.isfinite(self.last).all(axis=1)
        self.had_velocity = np.zeros(len(self.last), bool)
        self.radii = (np.tile([model.r_in, model.r_out], (len(self.last), 1)) if radii is None
                      else np.array(radii, float).reshape(-1, 2))
        self.radii = np.where(np.isfinite(self.radii), self.radii, [model.r_in, model.r_out])
        self.model = model
        self.spacing = float(spacing)
        self.n_angles = int(n_angles)
        self.iterations = int(iterations)
        self.engine = engine
        self._kernels = circle_kernels(model.r_out)

    # -- state that a resumed run restores
    def state(self) -> dict:
        return {"last": self.last.tolist(), "prev": self.prev.tolist(), "found": self.found.tolist(),
                "had_velocity": self.had_velocity.tolist(), "radii": self.radii.tolist(),
                "markers": self.markers.to_dict()}

    def restore(self, state: dict) -> None:
        self.last = np.array(state["last"], float)
        self.prev = np.array(state["prev"], float)
        self.found = np.array(state["found"], bool)
        self.had_velocity = np.array(state["had_velocity"], bool)
        self.radii = np.array(state["radii"], float)
        self.markers = Markers.from_dict(state["markers"])

    def predict(self) -> np.ndarray:
        v = np.where(self.had_velocity[:, None], self.last - self.prev, 0.0)
        vmax = 0.5 * self.model.margin
        speed = np.hypot(v[:, 0], v[:, 1])
        v = np.where((speed > vmax)[:, None], v * (vmax / np.maximum(speed, 1e-12))[:, None], v)
        return self.last + v

    def step(self, frame: np.ndarray, gray: np.ndarray) -> dict:
        """Measure every site on one frame.

        ``gray`` may be None: grey levels are then read from the uint8 BGR ``frame`` where needed.
        Returns :func:`~hexbug_tracking.detect.measure.measure_rings`'s dict (NaN where a site was
        not found; the body axis ``phi`` also NaN where the ring's interior is hidden beyond
        :data:`MAX_FLOOR_OUTLIERS`) plus ``found``.
        """
        guess = np.where(self.found[:, None], self.predict(), np.nan)
        res = measure_rings(frame, gray, guess, self.model, radii=self.radii, markers=self.markers,
                            n_angles=self.n_angles, iterations=self.iterations, engine=self.engine)
        ok = res["ok"].copy()
        retry = np.flatnonzero(~ok & self.found)
        if len(retry):
            # moved further than the rays reach (fast motion): once more with a longer reach
            wide = replace(self.model, search_px=FAST_REACH * self.model.margin)
            again = measure_rings(frame, gray, guess[retry], wide, radii=self.radii[retry], n_angles=self.n_angles,
                                  iterations=self.iterations + 1, polarity=False, engine=self.engine)
            centres = np.column_stack([again["x"], again["y"]])
            fine = measure_rings(frame, gray, np.where(again["ok"][:, None], centres, np.nan), self.model,
                                 radii=self.radii[retry], markers=self.markers.take(retry), n_angles=self.n_angles,
                                 iterations=self.iterations, engine=self.engine)
            for k in res:
                res[k][retry] = np.where(fine["ok"], fine[k], res[k][retry])
            ok = res["ok"].copy()
        x, y = res["x"].copy(), res["y"].copy()
        for i in np.flatnonzero(~ok):
            p = self._reacquire(frame, gray, i, x, y, ok)
            if p is not None:
                for k in res:
                    res[k][i] = p[k]
                ok[i] = True
                x[i], y[i] = p["x"], p["y"]
        with np.errstate(invalid="ignore"):
            res["phi"] = np.where(ok & (res["floor_outliers"] <= MAX_FLOOR_OUTLIERS), res["phi"], np.nan)
        pos = np.column_stack([x, y])
        new_prev = np.where((ok & self.found)[:, None], self.last, pos)
        self.had_velocity = ok & self.found
        self.prev = np.where(ok[:, None], new_prev, self.prev)
        self.last = np.where(ok[:, None], pos, self.last)
        self.found = ok
        whole = ok & (res["edge_gap"] <= PARTIAL_GAP)
        measured = np.column_stack([res["r_in"], res["r_out"]])
        self.radii = np.where(whole[:, None], self.radii + RADIUS_UPDATE * (measured - self.radii), self.radii)
        res["found"] = ok
        return res

    def _reacquire(self, frame, gray, i, x, y, ok):
        """Search for lost ring ``i`` around where it was last seen; a measurement dict or None."""
        m = self.model
        cx, cy = self.last[i]
        reach = REACQUIRE_FRACTION * self.spacing if self.spacing > 0 else 2 * m.r_out
        half = int(math.ceil(reach + m.r_out + 3))
        h, w = frame.shape[:2] if gray is None else gray.shape
        x0, y0 = max(0, int(cx) - half), max(0, int(cy) - half)
        x1, y1 = min(w, int(cx) + half + 1), min(h, int(cy) + half + 1)
        if x1 - x0 < 8 or y1 - y0 < 8:
            return None
        patch = np.ascontiguousarray(gray[y0:y1, x0:x1]) if gray is not None else to_gray(frame[y0:y1, x0:x1])
        gx = cv2.Sobel(patch, cv2.CV_32F, 1, 0, ksize=3)
        gy = cv2.Sobel(patch, cv2.CV_32F, 0, 1, ksize=3)
        kx, ky = self._kernels
        resp = np.abs(cv2.filter2D(gx, -1, kx, borderType=cv2.BORDER_CONSTANT)
                      + cv2.filter2D(gy, -1, ky, borderType=cv2.BORDER_CONSTANT))
        peaks = []
        for _ in range(3):  # the three strongest circle responses, each suppressing its surroundings
            _, val, _, (px_, py_) = cv2.minMaxLoc(resp)
            if not val > 0:
                break
            peaks.append((px_, py_, val))
            cv2.circle(resp, (px_, py_), int(m.r_out), 0.0, -1)
        others = np.column_stack([x, y])[ok]
        for px, py, _ in peaks:
            gxy = np.array([[px + x0, py + y0]], float)
            if math.hypot(gxy[0, 0] - cx, gxy[0, 1] - cy) > reach:
                continue
            coarse = measure_rings(frame, gray, gxy, replace(m, search_px=max(m.margin, 0.3 * m.r_in)),
                                   radii=self.radii[i:i + 1], n_angles=self.n_angles, iterations=2, polarity=False,
                                   engine=self.engine)
            if not coarse["ok"][0]:
                continue
            res = measure_rings(frame, gray, np.array([[coarse["x"][0], coarse["y"][0]]]), m, radii=self.radii[i:i + 1],
                                markers=self.markers.take([i]), n_angles=self.n_angles, iterations=self.iterations,
                                engine=self.engine)
            if not res["ok"][0]:
                continue
            p = np.array([res["x"][0], res["y"][0]])
            if math.hypot(p[0] - cx, p[1] - cy) > reach:
                continue
            if len(others) and np.min(np.hypot(*(others - p).T)) < 1.5 * m.r_out:
                continue
            return {k: v[0] for k, v in res.items()}
        return None
