"""What the Hexbugs look like: each node's head marker, from a user's colour or learned from the first frames.

A marker is whatever part of a body differs in colour from the rest of it, at one end: the pixels of
the body (off the floor colour) that lie far, in colour space, from the segment between the floor
colour and the body's own colour (which holds the body and its anti-aliased edge) are the marker's,
when they gather at one end of the body. Nothing assumes the marker is the most saturated thing in
view, so a white marker on a coloured body, a coloured marker on a white body and bodies of any colour
are all handled; a body without such a part has no marker, and its head is told from its tail by
the other evidence (:mod:`hexbug_tracking.heading`).

:class:`Markers` holds each node's marker colour and tolerance (what the ring kernel looks for);
:func:`learn_markers` finds them on frames; :func:`parse_color` reads a colour given by the user.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from ..io.video import PlanarFrame
from .rings import BODY_LEVEL_QUANTILE, inner_disc

__all__ = ["Markers", "learn_markers", "parse_color", "MARKER_MIN_PX"]

#: A marker must cover at least this many pixels on the frames it is learned from.
MARKER_MIN_PX = 3
#: ... and sit this far (fraction of the body's length) from the body's centroid, along its axis.
MARKER_END_FRACTION = 0.1
#: The marker's colour tolerance: this fraction of its distance to the floor and body colours.
MARKER_TOLERANCE_FRACTION = 0.4


@dataclass(frozen=True, eq=False)
class Markers:
    """Each node's head-marker colour, as the ring kernel uses it.

    Attributes
    ----------
    colour : (N, 3) float array
        Marker colour (B, G, R) of each node; NaN for a node without a marker.
    tolerance : (N,) float array
        Colour distance (grey levels) below which a pixel counts as marker (weight ``1 - d / tol``);
        0 where there is no marker.
    area : (N,) float array
        Summed marker weight of a fully visible marker (pixels) on the frames it was learned from.

    Examples
    --------
    >>> m = Markers.none(2)
    >>> m.tolerance.tolist(), m.take([1]).colour.shape
    ([0.0, 0.0], (1, 3))
    """

    colour: np.ndarray
    tolerance: np.ndarray
    area: np.ndarray

    @classmethod
    def none(cls, n: int) -> "Markers":
        """No marker for any of ``n`` nodes."""
        return cls(np.full((n, 3), np.nan), np.zeros(n), np.zeros(n))

    def __len__(self) -> int:
        return len(self.tolerance)

    def take(self, index) -> "Markers":
        """The markers of the nodes ``index``."""
        return Markers(self.colour[index], self.tolerance[index], self.area[index])

    def kernel_arrays(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """(n, 3) colours (0 where none) and (n,) tolerances as contiguous float64, for ``n`` rings."""
        if len(self) != n:
            raise ParameterError(f"markers are given for {len(self)} nodes, the frame has {n} rings")
        return (np.ascontiguousarray(np.nan_to_num(self.colour, nan=0.0), np.float64),
                np.ascontiguousarray(self.tolerance, np.float64))

    def to_dict(self) -> dict:
        """Plain lists (NaN as None), for JSON."""
        return {"colour": [None if np.isnan(c).any() else [float(v) for v in c] for c in self.colour],
                "tolerance": self.tolerance.tolist(), "area": self.area.tolist()}

    @classmethod
    def from_dict(cls, data: dict) -> "Markers":
        """The inverse of :meth:`to_dict`."""
        colour = np.array([[np.nan] * 3 if c is None else c for c in data["colour"]], float).reshape(-1, 3)
        return cls(colour, np.array(data["tolerance"], float), np.array(data["area"], float))


def _segment_distance(points, a, b):
    """Distance (M,) of colour points (M, C) from the segment a-b (C,) in colour space."""
    ab = b - a
    t = np.clip((points - a) @ ab / max(float(ab @ ab), 1e-12), 0.0, 1.0)
    return np.sqrt(((points - a - t[:, None] * ab) ** 2).sum(axis=1))


def _node_marker(frame, cx, cy, r_in, phi, colour=None):
    """The marker colour (3,) and tolerance of one Hexbug on one frame, or None.

    With ``colour`` (B, G, R) given, only the tolerance is worked out (and None returned when the
    colour cannot be told from the floor and the body)."""
    disc = inner_disc(frame, frame.y if isinstance(frame, PlanarFrame) else frame[:, :, 1], cx, cy, r_in)
    if disc is None or not np.isfinite(phi):
        return None
    b, pix = disc["distance"], disc["colour"]
    level = np.quantile(b, BODY_LEVEL_QUANTILE) if len(b) else 0.0
    if not level > 0:
        return None
    floor, body = disc["floor"], np.median(pix[b > 0.5 * level], axis=0)
    along = disc["dx"] * np.cos(phi) + disc["dy"] * np.sin(phi)
    on_body = b > 0.25 * level
    length = np.ptp(along[on_body]) if on_body.any() else 0.0
    if colour is None:
        # the marker's core: the pixels of the body farthest from the floor-body segment (half the
        # farthest one's distance), if that is well above the noise and the body's own contrast
        off = np.where(on_body, _segment_distance(pix, floor, body), 0.0)
        floor_odd = max(6 * np.sqrt(disc["noise2"]), 0.3 * np.linalg.norm(body - floor), 25.0)
        odd = off > max(floor_odd, 0.5 * off.max())
        if odd.sum() < MARKER_MIN_PX or length <= 0:
            return None
        centre = (along[on_body] * b[on_body]).sum() / b[on_body].sum()
        if abs(np.mean(along[odd]) - centre) < MARKER_END_FRACTION * length:
            return None
        colour = np.median(pix[odd], axis=0)
    colour = np.asarray(colour, float)
    tol = MARKER_TOLERANCE_FRACTION * min(np.linalg.norm(colour - floor),
                                          float(_segment_distance(colour[None], floor, body)[0]))
    return (colour, tol) if tol >= 15 else None


def learn_markers(frames, centres, radii, axes, *, colour=None) -> Markers:
    """Each node's head marker, from a few frames.

    Parameters
    ----------
    frames : sequence of (H, W, 3) uint8 BGR arrays or PlanarFrames
        The first frames of the recording (a few, spread over a second or so); the colours (and
        ``colour``) are then B, G, R, or Y, U, V of a
        :class:`~hexbug_tracking.io.video.PlanarFrame`.
    centres : (F, N, 2) float array, pixels
        Ring centres on each frame (NaN where not measured).
    radii : (N, 2) float array, pixels
        Each ring's (r_in, r_out).
    axes : (F, N) float array, radians
        Body axis (modulo pi) of each Hexbug on each frame, e.g. ``measure_rings(...)["phi"]``.
    colour : (B, G, R), optional
        The marker colour, when the user gives it: then only each node's tolerance is learned.

    Returns
    -------
    Markers
        A node's marker is the median of its per-frame marker colours when found on at least half of
        the frames; its ``area`` is left 0 (see :func:`~hexbug_tracking.track.track_video`, which
        measures it).

    Examples
    --------
    >>> frame = np.full((60, 60, 3), 200, np.uint8)
    >>> frame[26:34, 15:45] = (40, 160, 40)              # a green body, axis along x
    >>> frame[27:33, 38:44] = (255, 255, 255)            # a white marker at its +x end
    >>> yy, xx = np.mgrid[:60, :60]
    >>> ring = (np.hypot(xx - 30, yy - 30) > 25) & (np.hypot(xx - 30, yy - 30) < 28)
    >>> frame[ring] = 20
    >>> m = learn_markers([frame], [[[30.0, 30.0]]], [[25.0, 28.0]], [[0.0]])
    >>> m.colour[0].tolist(), bool(m.tolerance[0] > 15)
    ([255.0, 255.0, 255.0], True)
    """
    centres = np.asarray(centres, float)
    radii = np.asarray(radii, float)
    axes = np.asarray(axes, float)
    n = centres.shape[1]
    markers = Markers.none(n)
    if not all(isinstance(f, PlanarFrame) or np.ndim(f) == 3 for f in frames):
        return markers
    for i in range(n):
        found = [_node_marker(f, *centres[k, i], radii[i, 0], axes[k, i], colour)
                 for k, f in enumerate(frames) if np.isfinite(centres[k, i]).all()]
        found = [m for m in found if m is not None]
        if found and len(found) >= 0.5 * len(frames):
            markers.colour[i] = np.median([c for c, _ in found], axis=0)
            markers.tolerance[i] = np.median([t for _, t in found])
    return markers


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


