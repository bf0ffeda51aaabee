"""Drawing one frame of an active ladder seen from above, anti-aliased to sub-pixel accuracy.

Everything is drawn by analytic coverage: each shape has a signed distance ``s`` (pixels, negative
inside) and covers a pixel by ``clip(0.5 - s, 0, 1)``, the box-filtered edge. Discs and annuli are
symmetric under this filter, so the intensity centroid of a ring is its true centre (to ~1e-3 px),
and moving a ring by 0.1 px changes the image. Shapes are composited in order, ``over`` style, on a
float32 BGR canvas with values in grey levels (0..255).

Three layers (see docs/architecture.md): :func:`render_frame` takes node positions and polarities and a
:class:`Style`; :func:`frame_shapes` turns them into a plain shape table; :func:`draw_shapes` draws
that table with the numba kernel (``engine="numba"``) or the plain numpy reference
(``engine="numpy"``).

Pixel convention (docs/architecture.md): the origin is the centre of the top-left pixel, x to the right,
y down; pixel ``(row j, column i)`` covers ``[i - 0.5, i + 0.5] x [j - 0.5, j + 0.5]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hexbug_tracking.engine import resolve_engine
from hexbug_tracking.errors import ParameterError

__all__ = ["Style", "render_frame", "frame_shapes", "draw_shapes", "spring_polylines",
           "DISC", "ANNULUS", "BOX", "POLYLINE"]

#: Shape kinds of the shape table (column 0 of ``params``).
DISC, ANNULUS, BOX, POLYLINE = 0, 1, 2, 3
_N_PARAMS = 8


@dataclass(frozen=True)
class Style:
    """Appearance of the scene in pixels; colours are (B, G, R) grey levels 0..255.

    Parameters
    ----------
    ring_inner_px, ring_wall_px : float
        Inner radius of each ring and its wall thickness (pixels).
    body_length_px, body_width_px : float
        Hexbug body (a rounded box) length along its heading and width across (pixels).
    body_offset_px : float
        Distance from the ring centre to the body centroid along the heading (pixels): the Hexbug
        pushes against the front of its ring, so its centroid is not the node position.
    body_corner_px : float
        Corner radius of the body (pixels).
    marker_radius_px, marker_offset_px : float
        Head marker: a disc of this radius, this far ahead of the body centroid (pixels).
    spring_coils : int
        Number of coils drawn per spring.
    spring_radius_px, spring_wire_px : float
        Half-amplitude of the drawn coil and wire thickness (pixels).
    bar_width_px : float
        Thickness of the clamped end bars (pixels).
    floor, ring, spring, bar, body, marker : (3,) tuple of float
        Colours.
    body_colours : tuple of (3,) tuples
        Per-node body colours, cycled over the nodes (a ladder of Hexbugs of assorted colours);
        empty: every body is ``body``.
    """

    ring_inner_px: float
    ring_wall_px: float
    body_length_px: float
    body_width_px: float
    body_offset_px: float
    body_corner_px: float
    marker_radius_px: float
    marker_offset_px: float
    spring_coils: int
    spring_radius_px: float
    spring_wire_px: float
    bar_width_px: float
    floor: tuple = (30.0, 30.0, 30.0)
    ring: tuple = (235.0, 235.0, 235.0)
    spring: tuple = (150.0, 150.0, 150.0)
    bar: tuple = (110.0, 110.0, 110.0)
    body: tuple = (60.0, 150.0, 60.0)
    marker: tuple = (40.0, 40.0, 220.0)
    body_colours: tuple = ()

    @property
    def ring_outer_px(self) -> float:
        """Outer radius of a ring (pixels)."""
        return self.ring_inner_px + self.ring_wall_px


# ----------------------------------------------------------------------------- geometry -> shapes

def spring_polylines(p0: np.ndarray, p1: np.ndarray, *, trim0: np.ndarray, trim1: np.ndarray,
                     coils: int, radius: float) -> np.ndarray:
    """Vertices of zigzag coil springs between pairs of points.

    Parameters
    ----------
    p0, p1 : (B, 2) float arrays, pixels
        End points (node or anchor centres).
    trim0, trim1 : (B,) float arrays, pixels
        Length cut at each end (ring outer radius, half a bar width), so springs start at the edge.
    coils : int
        Number of coils; the polyline has ``2 * coils + 3`` vertices (straight lead at each end).
    radius : float
        Half-amplitude of the zigzag (pixels).

    Returns
    -------
    (B, 2 * coils + 3, 2) float array, pixels
    """
    p0 = np.asarray(p0, float)
    p1 = np.asarray(p1, float)
    d = p1 - p0
    length = np.hypot(d[:, 0], d[:, 1])
    e = d / np.maximum(length, 1e-12)[:, None]
    perp = np.column_stack([-e[:, 1], e[:, 0]])
    a = p0 + e * trim0[:, None]
    span = np.maximum(length - trim0 - trim1, 0.0)
    lead = 0.08 * span
    body = span - 2 * lead
    n_zig = 2 * coils
    # fractions along the coiled part: 0, then the zig vertices at odd quarter periods, then 1
    frac = np.concatenate([[0.0], (np.arange(n_zig) + 0.5) / n_zig, [1.0]])
    side = np.concatenate([[0.0], np.where(np.arange(n_zig) % 2 == 0, 1.0, -1.0), [0.0]])
    along = lead[:, None] + body[:, None] * frac[None, :]
    pts = a[:, None, :] + e[:, None, :] * along[:, :, None] + perp[:, None, :] * (radius * side)[None, :, None]
    start = a[:, None, :]
    end = (a + e * span[:, None])[:, None, :]
    return np.concatenate([start, pts, end], axis=1)


def frame_shapes(positions: np.ndarray, theta: np.ndarray, style: Style, *,
                 anchors: np.ndarray | None = None, bonds: np.ndarray | None = None,
                 bars: np.ndarray | None = None, visible: np.ndarray | None = None,
                 draw_bodies: bool = True, draw_springs: bool = True):
    """The shape table of one frame (plain arrays), in drawing order.

    Parameters
    ----------
    positions : (N, 2) float array, pixels
        Ring centres.
    theta : (N,) float array, radians
        Tail-to-head angle of each Hexbug in image coordinates (``atan2(dy, dx)``, y down).
    style : Style
    anchors : (A, 2) float array, pixels, optional
        Clamped anchor points (where the end springs attach to the bars).
    bonds : (B, 2) int array, optional
        Springs, as indices into ``[positions; anchors]``.
    bars : (K, 2, 2) float array, pixels, optional
        End bars as segments (two end points each), drawn ``style.bar_width_px`` thick.
    visible : (N,) bool array, optional
        Nodes not drawn (ring and Hexbug) where False; their springs are still drawn.
    draw_bodies, draw_springs : bool
        Switch off Hexbugs or springs (e.g. to measure the rings alone).

    Returns
    -------
    params : (S, 8) float64 array
        Row per shape: kind, then its parameters (see :func:`draw_shapes`).
    colours : (S, 3) float32 array
    vertices : (V, 2) float64 array
        Polyline vertices referenced by POLYLINE rows.
    """
    positions = np.asarray(positions, float).reshape(-1, 2)
    theta = np.asarray(theta, float).reshape(-1)
    n = len(positions)
    vis = np.ones(n, bool) if visible is None else np.asarray(visible, bool)
    anchors = np.zeros((0, 2)) if anchors is None else np.asarray(anchors, float).reshape(-1, 2)
    rows, cols, verts = [], [], []
    n_vert = 0

    def add(kind, values, colour):
        row = np.zeros(_N_PARAMS)
        row[0] = kind
        row[1:1 + len(values)] = values
        rows.append(row)
        cols.append(colour)

    if bars is not None:
        for (x0, y0), (x1, y1) in np.asarray(bars, float).reshape(-1, 2, 2):
            verts.append(np.array([[x0, y0], [x1, y1]]))
            add(POLYLINE, (n_vert, 2, style.bar_width_px / 2), style.bar)
            n_vert += 2
    if draw_springs and bonds is not None and len(bonds) and np.isfinite(positions).any():
        bonds = np.asarray(bonds, int).reshape(-1, 2)
        points = np.vstack([positions, anchors])
        bonds = bonds[np.all(np.isfinite(points[bonds]), axis=(1, 2))]
        ends = bonds.copy()
        trim = np.where(ends < n, style.ring_outer_px, style.bar_width_px / 2)
        poly = spring_polylines(points[ends[:, 0]], points[ends[:, 1]], trim0=trim[:, 0], trim1=trim[:, 1],
                                coils=style.spring_coils, radius=style.spring_radius_px)
        m = poly.shape[1]
        for b in range(len(bonds)):
            verts.append(poly[b])
            add(POLYLINE, (n_vert, m, style.spring_wire_px / 2), style.spring)
            n_vert += m
    for i in np.flatnonzero(vis):
        x, y = positions[i]
        add(ANNULUS, (x, y, style.ring_inner_px, style.ring_outer_px), style.ring)
    if draw_bodies:
        c, s = np.cos(theta), np.sin(theta)
        for i in np.flatnonzero(vis):
            bx = positions[i, 0] + style.body_offset_px * c[i]
            by = positions[i, 1] + style.body_offset_px * s[i]
            body = style.body_colours[i % len(style.body_colours)] if style.body_colours else style.body
            add(BOX, (bx, by, c[i], s[i], style.body_length_px / 2, style.body_width_px / 2,
                      min(style.body_corner_px, style.body_width_px / 2)), body)
            if style.marker_radius_px > 0:
                add(DISC, (bx + style.marker_offset_px * c[i], by + style.marker_offset_px * s[i],
                           style.marker_radius_px), style.marker)
    params = np.array(rows, float).reshape(-1, _N_PARAMS)
    colours = np.array(cols, np.float32).reshape(-1, 3)
    vertices = np.concatenate(verts) if verts else np.zeros((0, 2))
    return params, colours, vertices


# ----------------------------------------------------------------------------- kernels

def _bbox(p, vertices):
    """Bounding box (x0, x1, y0, y1), pixels, of one shape, including a 1-pixel filter margin."""
    kind = int(p[0])
    if kind == DISC:
        r = p[3]
        return p[1] - r, p[1] + r, p[2] - r, p[2] + r
    if kind == ANNULUS:
        r = p[4]
        return p[1] - r, p[1] + r, p[2] - r, p[2] + r
    if kind == BOX:
        ex = abs(p[3]) * p[5] + abs(p[4]) * p[6]
        ey = abs(p[4]) * p[5] + abs(p[3]) * p[6]
        return p[1] - ex, p[1] + ex, p[2] - ey, p[2] + ey
    start, count, hw = int(p[1]), int(p[2]), p[3]
    v = vertices[start:start + count]
    return v[:, 0].min() - hw, v[:, 0].max() + hw, v[:, 1].min() - hw, v[:, 1].max() + hw


def _coverage_numpy(p, vertices, x, y):
    """Coverage (0..1) of one shape on pixel-centre grids ``x``, ``y`` (numpy reference)."""
    kind = int(p[0])
    if kind == DISC:
        d = np.hypot(x - p[1], y - p[2])
        return np.clip(p[3] - d + 0.5, 0.0, 1.0)
    if kind == ANNULUS:
        d = np.hypot(x - p[1], y - p[2])
        return np.clip(p[4] - d + 0.5, 0.0, 1.0) - np.clip(p[3] - d + 0.5, 0.0, 1.0)
    if kind == BOX:
        dx, dy = x - p[1], y - p[2]
        lx = np.abs(p[3] * dx + p[4] * dy)
        ly = np.abs(-p[4] * dx + p[3] * dy)
        rad = p[7]
        qx, qy = lx - (p[5] - rad), ly - (p[6] - rad)
        outside = np.hypot(np.maximum(qx, 0.0), np.maximum(qy, 0.0))
        sdf = outside + np.minimum(np.maximum(qx, qy), 0.0) - rad
        return np.clip(0.5 - sdf, 0.0, 1.0)
    start, count, hw = int(p[1]), int(p[2]), p[3]
    dmin = np.full(x.shape, np.inf)
    for k in range(start, start + count - 1):
        ax, ay = vertices[k]
        bx, by = vertices[k + 1]
        ex, ey = bx - ax, by - ay
        ll = ex * ex + ey * ey
        t = np.clip(((x - ax) * ex + (y - ay) * ey) / ll, 0.0, 1.0) if ll > 0 else np.zeros(x.shape)
        dmin = np.minimum(dmin, np.hypot(x - ax - t * ex, y - ay - t * ey))
    return np.clip(hw - dmin + 0.5, 0.0, 1.0)


def _draw_numpy(canvas, params, colours, vertices):
    h, w = canvas.shape[:2]
    for s in range(len(params)):
        x0, x1, y0, y1 = _bbox(params[s], vertices)
        i0, i1 = max(int(np.floor(x0 - 1)), 0), min(int(np.ceil(x1 + 1)) + 1, w)
        j0, j1 = max(int(np.floor(y0 - 1)), 0), min(int(np.ceil(y1 + 1)) + 1, h)
        if i0 >= i1 or j0 >= j1:
            continue
        yy, xx = np.mgrid[j0:j1, i0:i1].astype(float)
        a = _coverage_numpy(params[s], vertices, xx, yy).astype(np.float32)[:, :, None]
        patch = canvas[j0:j1, i0:i1]
        patch += a * (colours[s] - patch)


_numba_kernel = None


def _get_numba_kernel():
    global _numba_kernel
    if _numba_kernel is None:
        import numba

        @numba.njit(cache=True, nogil=True)
        def kernel(canvas, params, colours, vertices):  # pragma: no cover - compiled
            h, w = canvas.shape[0], canvas.shape[1]
            for s in range(params.shape[0]):
                p = params[s]
                kind = int(p[0])
                if kind == 0:
                    r = p[3]
                    x0, x1, y0, y1 = p[1] - r, p[1] + r, p[2] - r, p[2] + r
                elif kind == 1:
                    r = p[4]
                    x0, x1, y0, y1 = p[1] - r, p[1] + r, p[2] - r, p[2] + r
                elif kind == 2:
                    ex = abs(p[3]) * p[5] + abs(p[4]) * p[6]
                    ey = abs(p[4]) * p[5] + abs(p[3]) * p[6]
                    x0, x1, y0, y1 = p[1] - ex, p[1] + ex, p[2] - ey, p[2] + ey
                else:
                    st, cnt, hw = int(p[1]), int(p[2]), p[3]
                    x0, x1, y0, y1 = 1e30, -1e30, 1e30, -1e30
                    for k in range(st, st + cnt):
                        x0 = min(x0, vertices[k, 0]); x1 = max(x1, vertices[k, 0])
                        y0 = min(y0, vertices[k, 1]); y1 = max(y1, vertices[k, 1])
                    x0 -= hw; x1 += hw; y0 -= hw; y1 += hw
                i0 = max(int(np.floor(x0 - 1.0)), 0)
                i1 = min(int(np.ceil(x1 + 1.0)) + 1, w)
                j0 = max(int(np.floor(y0 - 1.0)), 0)
                j1 = min(int(np.ceil(y1 + 1.0)) + 1, h)
                c0, c1, c2 = colours[s, 0], colours[s, 1], colours[s, 2]
                for j in range(j0, j1):
                    yv = float(j)
                    for i in range(i0, i1):
                        xv = float(i)
                        if kind == 0:
                            d = np.sqrt((xv - p[1]) ** 2 + (yv - p[2]) ** 2)
                            a = min(max(p[3] - d + 0.5, 0.0), 1.0)
                        elif kind == 1:
                            d = np.sqrt((xv - p[1]) ** 2 + (yv - p[2]) ** 2)
                            a = min(max(p[4] - d + 0.5, 0.0), 1.0) - min(max(p[3] - d + 0.5, 0.0), 1.0)
                        elif kind == 2:
                            dx, dy = xv - p[1], yv - p[2]
                            lx = abs(p[3] * dx + p[4] * dy)
                            ly = abs(-p[4] * dx + p[3] * dy)
                            rad = p[7]
                            qx, qy = lx - (p[5] - rad), ly - (p[6] - rad)
                            ox, oy = max(qx, 0.0), max(qy, 0.0)
                            sdf = np.sqrt(ox * ox + oy * oy) + min(max(qx, qy), 0.0) - rad
                            a = min(max(0.5 - sdf, 0.0), 1.0)
                        else:
                            st, cnt, hw = int(p[1]), int(p[2]), p[3]
                            dmin = 1e30
                            for k in range(st, st + cnt - 1):
                                ax, ay = vertices[k, 0], vertices[k, 1]
                                ex, ey = vertices[k + 1, 0] - ax, vertices[k + 1, 1] - ay
                                ll = ex * ex + ey * ey
                                t = 0.0
                                if ll > 0:
                                    t = min(max(((xv - ax) * ex + (yv - ay) * ey) / ll, 0.0), 1.0)
                                ddx, ddy = xv - ax - t * ex, yv - ay - t * ey
                                dd = ddx * ddx + ddy * ddy
                                if dd < dmin:
                                    dmin = dd
                            a = min(max(hw - np.sqrt(dmin) + 0.5, 0.0), 1.0)
                        if a > 0.0:
                            af = np.float32(a)
                            canvas[j, i, 0] += af * (c0 - canvas[j, i, 0])
                            canvas[j, i, 1] += af * (c1 - canvas[j, i, 1])
                            canvas[j, i, 2] += af * (c2 - canvas[j, i, 2])

        _numba_kernel = kernel
    return _numba_kernel


def draw_shapes(canvas: np.ndarray, params: np.ndarray, colours: np.ndarray, vertices: np.ndarray, *,
                engine: str = "auto") -> np.ndarray:
    """Composite a shape table onto ``canvas`` in place (and return it).

    Parameters
    ----------
    canvas : (H, W, 3) float32 array, grey levels
    params : (S, 8) float64 array
        ``DISC: cx, cy, r``; ``ANNULUS: cx, cy, r_in, r_out``; ``BOX: cx, cy, cos, sin, half_length,
        half_width, corner_radius``; ``POLYLINE: first_vertex, n_vertices, half_width`` (pixels).
    colours : (S, 3) float32 array
    vertices : (V, 2) float64 array, pixels
    engine : {"auto", "numba", "numpy"}
    """
    engine = resolve_engine(engine)
    if canvas.dtype != np.float32 or canvas.ndim != 3 or canvas.shape[2] != 3:
        raise ParameterError(f"canvas must be an (H, W, 3) float32 array, got {canvas.dtype} {canvas.shape}")
    params = np.ascontiguousarray(params, np.float64).reshape(-1, _N_PARAMS)
    colours = np.ascontiguousarray(colours, np.float32).reshape(-1, 3)
    vertices = np.ascontiguousarray(vertices, np.float64).reshape(-1, 2)
    if engine == "numba":
        _get_numba_kernel()(canvas, params, colours, vertices)
    else:
        _draw_numpy(canvas, params, colours, vertices)
    return canvas


def render_frame(positions: np.ndarray, theta: np.ndarray, style: Style, *, shape: tuple[int, int],
                 anchors: np.ndarray | None = None, bonds: np.ndarray | None = None,
                 bars: np.ndarray | None = None, visible: np.ndarray | None = None,
                 background: np.ndarray | None = None, out: np.ndarray | None = None,
                 draw_bodies: bool = True, draw_springs: bool = True, engine: str = "auto") -> np.ndarray:
    """Draw one frame of the ladder.

    Parameters
    ----------
    positions : (N, 2) float array, pixels
        Ring centres (sub-pixel).
    theta : (N,) float array, radians
        Tail-to-head angle of each Hexbug, image coordinates.
    style : Style
    shape : (int, int)
        Frame size (height, width) in pixels.
    anchors, bonds, bars, visible, draw_bodies, draw_springs
        See :func:`frame_shapes`.
    background : (H, W, 3) float32 array, optional
        Floor image (e.g. a texture); default a uniform ``style.floor``.
    out : (H, W, 3) float32 array, optional
        Canvas to draw into (reused between frames to avoid allocation).
    engine : {"auto", "numba", "numpy"}

    Returns
    -------
    (H, W, 3) float32 array
        BGR grey levels 0..255 (not clipped, not quantized).
    """
    h, w = int(shape[0]), int(shape[1])
    if out is None:
        out = np.empty((h, w, 3), np.float32)
    if background is not None:
        np.copyto(out, background)
    elif style.floor[0] == style.floor[1] == style.floor[2]:
        out.fill(style.floor[0])
    else:  # fill one row, then copy it down (broadcasting (3,) over the whole frame is ~20x slower)
        out[0] = np.asarray(style.floor, np.float32)
        out[1:] = out[0]
    params, colours, vertices = frame_shapes(positions, theta, style, anchors=anchors, bonds=bonds, bars=bars,
                                             visible=visible, draw_bodies=draw_bodies, draw_springs=draw_springs)
    return draw_shapes(out, params, colours, vertices, engine=engine)
