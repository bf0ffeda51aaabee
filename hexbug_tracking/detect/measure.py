"""Every ring of one frame: centre, radii and the Hexbug's body axis and marker (the engine switch).

:func:`measure_rings` refines each ring near a first guess and measures its Hexbug, with the
compiled kernel (:func:`hexbug_tracking.detect._numba.measure_rings_numba`) or the plain numpy
reference (:func:`hexbug_tracking.detect.rings.measure_rings_numpy`); both follow the method of
:mod:`hexbug_tracking.detect.rings` and give the same values (the tests run both).
"""

from __future__ import annotations

import numpy as np

from ..engine import resolve_engine
from ..errors import ParameterError
from ..io.video import PlanarFrame
from ._numba import measure_rings_numba
from .appearance import Markers
from .rings import N_ANGLES, RingModel, measure_rings_numpy, to_gray

__all__ = ["measure_rings"]


def measure_rings(frame, gray, centres, model: RingModel, *, radii=None, markers: Markers | None = None,
                  n_angles: int = N_ANGLES, iterations: int = 2, polarity: bool = True, engine: str = "auto") -> dict:
    """Refine the centre of each ring near ``centres`` and measure its Hexbug's body axis and marker.

    Parameters
    ----------
    frame : (H, W, 3) uint8 BGR array, PlanarFrame or None
        Colour frame (body colour and marker; a :class:`~hexbug_tracking.io.video.PlanarFrame`: rings
        on its luma, colours in its Y, U, V); may be a grey (H, W) array if ``gray`` is None.
    gray : (H, W) uint8 or float32 array or None
        Grey levels; when None they come from ``frame`` (``engine="numba"`` with a uint8 BGR frame
        reads them from the pixels it samples, without converting the whole frame; same values).
    centres : (N, 2) float array, pixels
        Starting guesses (e.g. last frame's centres); NaN rows are skipped. They must lie within
        ``model.margin`` of the true centres.
    model : RingModel
    radii : (N, 2) float array, pixels, optional
        Each ring's own (r_in, r_out) (e.g. rings of different apparent size under a tilted camera);
        default the model's for all. A ring is accepted when its fitted radii are within
        ``max(1, 0.08 r_out)`` of its own; NaN rows are skipped.
    markers : Markers, optional
        Each ring's head-marker colour (:mod:`hexbug_tracking.detect.appearance`); default none.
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
        ``ok`` (ring measured), ``x``, ``y`` (centre, pixels), ``r_in``, ``r_out`` (pixels; the ring's
        own, held, when part of its edge is hidden), ``contrast`` (grey levels), ``n_points`` (edge
        points used), ``rms`` (fit residual, pixels), ``sigma_xy`` (standard error of the centre per
        coordinate, pixels, from the fit's residuals), ``edge_fraction`` (fraction of the 2 x
        ``n_angles`` edge points used), ``edge_gap`` (widest arc without an edge point, radians; a
        ring is measured only if it is at most pi), ``phi`` (body axis angle modulo pi, radians),
        ``sigma_theta`` (its standard error from the floor's pixel noise, radians), ``bx``, ``by``
        (body centroid relative to the ring centre, pixels), ``mx``, ``my`` (marker centroid
        relative to the ring centre, pixels, NaN if no marker pixel), ``marker_weight`` (summed
        marker weight, pixels), ``elong`` (body elongation 0..1), ``floor_outliers`` (fraction of
        the floor circle inside the ring off the floor colour: a body end, or an occluder).
    """
    if n_angles < 16 or iterations < 1:
        raise ParameterError(f"need n_angles >= 16 and iterations >= 1, got {n_angles}, {iterations}")
    engine = resolve_engine(engine)
    centres = np.asarray(centres, float).reshape(-1, 2)
    if radii is None:
        radii = np.tile([model.r_in, model.r_out], (len(centres), 1))
    radii = np.asarray(radii, float).reshape(-1, 2)
    if len(radii) != len(centres):
        raise ParameterError(f"radii has {len(radii)} rows for {len(centres)} centres")
    if markers is None:
        markers = Markers.none(len(centres))
    if isinstance(frame, PlanarFrame):
        gray = frame.y
    elif gray is None and engine == "numba" and _is_bgr8(frame):
        # reads grey levels from the colour pixels it samples
        return measure_rings_numba(np.ascontiguousarray(frame), None, centres, radii, model, markers, n_angles,
                                   iterations, polarity)
    if gray is None:
        gray = to_gray(frame)
    gray = np.ascontiguousarray(gray) if np.asarray(gray).dtype == np.uint8 else np.ascontiguousarray(gray, np.float32)
    if engine == "numba":
        return measure_rings_numba(frame, gray, centres, radii, model, markers, n_angles, iterations, polarity)
    return measure_rings_numpy(frame, gray, centres, radii, model, markers, n_angles, iterations, polarity)


def _is_bgr8(frame) -> bool:
    return isinstance(frame, np.ndarray) and frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
