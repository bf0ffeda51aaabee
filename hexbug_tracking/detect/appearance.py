"""What the Hexbugs look like: the head-marker colour, from a user's colour or from the first frame.

:func:`parse_color` reads a colour given on the command line; :func:`estimate_colors` fills in the
marker colour, tolerance and typical area of a :class:`~hexbug_tracking.detect.rings.RingModel`.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..errors import ParameterError
from .measure import measure_rings
from .rings import RingModel

__all__ = ["estimate_colors", "parse_color"]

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
