"""Imaging effects of a scene: what each one does, its parameters, and the chain that applies them.

Only the effects a scene names are built. An effect that is not named costs nothing: no random
stream is created, no buffer allocated, no per-frame work done. Every effect that draws random
numbers has its own stream, seeded from the scene's imaging seed, the effect's fixed code and its
occurrence (and, for per-frame draws, the frame index), so switching one effect on or off never
changes another's draws, and any frame can be rendered alone (the preview equals the video frame).

Order of the chain (fixed, physical): the scene is drawn (``floor_texture`` under it,
``missing_node`` left out, ``motion_blur`` averaged over the exposure), then ``occlusion`` (an object
in the scene), ``camera_shake`` (the whole image moves), ``gaussian_blur`` (optics),
``illumination_gradient`` and ``vignette`` (a fixed gain map), ``flicker`` (a gain per frame),
``contrast``, ``sensor_noise``, quantization to 8 bits, then ``compression`` (a JPEG round trip,
standing in for a lossy camera codec on the in-memory frames; for a real codec in the written file use
``[camera] codec = "h264"``).
"""

from __future__ import annotations

import numpy as np

from hexbug_tracking.io.schema import Key

from .render import BOX, DISC, draw_shapes

__all__ = ["EFFECTS", "EFFECT_CODES", "effect_rng", "ImagingChain", "visibility", "edge_visibility",
           "MIN_EDGE_VISIBLE"]

#: A ring is visible (the truth's ``visible``) when at least this fraction of its outer edge is in view:
#: the tracker measures such a ring from the visible part (``hexbug_tracking.detect.rings``).
MIN_EDGE_VISIBLE = 0.5
#: Points per ring edge at which :func:`edge_visibility` tests the occluders.
_EDGE_SAMPLES = 720


#: Every effect a scene may name, with its parameters (all optional, defaults shown).
EFFECTS: dict[str, dict[str, Key]] = {
    "floor_texture": {
        "amplitude": Key(float, 12.0, 0, 255, doc="rms grey-level variation of the floor"),
        "scale_px": Key(float, 3.0, 0, 200, doc="correlation length of the texture (pixels)", lo_open=True),
    },
    "missing_node": {
        "node": Key(int, 0, 0, None, doc="node index (row * L + col) not drawn"),
        "start_frame": Key(int, 0, 0, None, doc="first frame without it"),
        "n_frames": Key(int, -1, -1, None, doc="number of frames without it (-1: to the end)"),
    },
    "motion_blur": {
        "exposure": Key(float, 0.5, 0, 1, doc="exposure as a fraction of the frame interval", lo_open=True),
        "samples": Key(int, 7, 2, 200, doc="sub-frame positions averaged (at least this many when the "
                                                       "steps per frame allow; centred on the frame time)"),
    },
    "occlusion": {
        "node": Key(int, -1, -1, None, doc="occlude this node (an object following it); -1: use region"),
        "edge_visible": Key(float, 0.0, 0, 1, doc="with node: fraction of the ring's outer edge left in view (0: "
                                                   "a disc hides the whole ring; else a box covers the rest, "
                                                   "cut by a chord)"),
        "angle_deg": Key(float, 0.0, -360, 360, doc="with edge_visible: direction of the covered side from the "
                                                     "ring centre (degrees, image frame)"),
        "region": Key(list, [], doc="[x, y, width, height] of a fixed occluding rectangle (pixels)"),
        "start_frame": Key(int, 0, 0, None, doc="first occluded frame"),
        "n_frames": Key(int, 12, 1, None, doc="number of occluded frames"),
        "grey": Key(float, 90.0, 0, 255, doc="grey level of the occluder"),
    },
    "camera_shake": {
        "amplitude_px": Key(float, 1.0, 0, 100, doc="rms displacement of the image (pixels)"),
        "correlation_frames": Key(float, 4.0, 0, 1e4, doc="correlation time of the shake (frames)", lo_open=True),
    },
    "gaussian_blur": {
        "sigma_px": Key(float, 1.0, 0, 50, doc="standard deviation of the blur (pixels)", lo_open=True),
    },
    "illumination_gradient": {
        "strength": Key(float, 0.3, 0, 1, doc="relative change of brightness across the frame"),
        "angle_deg": Key(float, 0.0, -360, 360, doc="direction of increasing brightness (degrees, image frame)"),
    },
    "vignette": {
        "strength": Key(float, 0.4, 0, 1, doc="relative darkening at the corners"),
    },
    "flicker": {
        "amplitude": Key(float, 0.05, 0, 1, doc="relative amplitude of the periodic brightness change"),
        "frequency_hz": Key(float, 7.0, 0, None, doc="apparent flicker frequency (Hz)"),
        "jitter": Key(float, 0.0, 0, 1, doc="rms relative random brightness change per frame"),
    },
    "contrast": {
        "gain": Key(float, 0.4, 0, 10, doc="contrast gain about the pivot (< 1: low contrast)", lo_open=True),
        "pivot": Key(float, 128.0, 0, 255, doc="grey level left unchanged"),
    },
    "sensor_noise": {
        "sigma": Key(float, 3.0, 0, 255, doc="rms read noise (grey levels)"),
        "shot": Key(float, 0.0, 0, 100, doc="shot-noise variance per grey level (variance = sigma^2 + shot * I)"),
    },
    "compression": {
        "quality": Key(int, 40, 1, 100, doc="JPEG quality of the per-frame lossy round trip"),
    },
}

#: Fixed code of each effect, used in its random stream's seed (never renumber).
EFFECT_CODES = {"floor_texture": 1, "missing_node": 2, "motion_blur": 3, "occlusion": 4, "camera_shake": 5,
                "gaussian_blur": 6, "illumination_gradient": 7, "vignette": 8, "flicker": 9, "contrast": 10,
                "sensor_noise": 11, "compression": 12}

#: Effects that may be named more than once.
REPEATABLE = ("occlusion", "missing_node")


def effect_rng(seed: int, name: str, occurrence: int = 0, frame: int | None = None) -> np.random.Generator:
    """The random stream of one effect (and one frame, for per-frame draws)."""
    key = (EFFECT_CODES[name], occurrence) if frame is None else (EFFECT_CODES[name], occurrence, 1, frame)
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=key))


def _named(effects, name):
    return [(k, e) for k, e in enumerate_occurrences(effects) if e["type"] == name]


def enumerate_occurrences(effects):
    """Yield ``(occurrence, effect)`` where occurrence counts earlier effects of the same type."""
    seen: dict[str, int] = {}
    for e in effects:
        k = seen.get(e["type"], 0)
        seen[e["type"]] = k + 1
        yield k, e


def _in_window(e, frame):
    start, n = e["start_frame"], e["n_frames"]
    return frame >= start and (n < 0 or frame < start + n)


def _occluder_shape(e, positions, ring_outer_px):
    """The shape-table row (:func:`~modelfit.scenes.render.draw_shapes`) of an occluder, given the
    node positions (N, 2) of the frame."""
    if e["node"] < 0:
        x, y, w, h = e["region"]
        return np.array([BOX, x + w / 2, y + h / 2, 1.0, 0.0, w / 2, h / 2, 0.0], float)
    x, y = positions[e["node"]]
    reach = ring_outer_px + 6.0
    if e["edge_visible"] <= 0:
        return np.array([DISC, x, y, reach, 0, 0, 0, 0], float)
    # a box beyond the chord at distance d that leaves the fraction edge_visible of the outer edge in view
    d = ring_outer_px * np.cos(np.pi * (1.0 - e["edge_visible"]))
    c, s = np.cos(np.radians(e["angle_deg"])), np.sin(np.radians(e["angle_deg"]))
    mid = (d + reach) / 2
    return np.array([BOX, x + mid * c, y + mid * s, c, s, (reach - d) / 2, reach, 0.0], float)


def _covers(shape, x, y):
    """True where the shape covers the points (x, y) (same arrays), pixels."""
    if shape[0] == DISC:
        return np.hypot(x - shape[1], y - shape[2]) < shape[3]
    dx, dy = x - shape[1], y - shape[2]
    along, across = shape[3] * dx + shape[4] * dy, -shape[4] * dx + shape[3] * dy
    return (np.abs(along) < shape[5]) & (np.abs(across) < shape[6])


def edge_visibility(effects, positions: np.ndarray, frames: np.ndarray, *, ring_outer_px: float) -> np.ndarray:
    """Fraction of each ring's outer edge in view in each frame.

    Parameters
    ----------
    effects : list of dict
        Resolved effects of the scene.
    positions : (T, N, 2) float array, pixels
        Ring centres in the steady camera frame.
    frames : (T,) int array
        Frame indices.
    ring_outer_px : float
        Outer ring radius (pixels).

    Returns
    -------
    (T, N) float array
        1 for a ring in full view, 0 for a missing node or a NaN position; occluders (``occlusion``)
        hide the part of the edge circle they cover (tested at 720 points).
    """
    positions = np.asarray(positions, float)
    frames = np.asarray(frames)
    frac = np.all(np.isfinite(positions), axis=-1).astype(float)
    ang = 2 * np.pi * (np.arange(_EDGE_SAMPLES) + 0.5) / _EDGE_SAMPLES
    ring = ring_outer_px * np.column_stack([np.cos(ang), np.sin(ang)])
    hidden = {}
    for e in effects:
        if e["type"] not in ("missing_node", "occlusion"):
            continue
        for k in np.flatnonzero([_in_window(e, int(f)) for f in frames]):
            if e["type"] == "missing_node":
                frac[k, e["node"]] = 0.0
                continue
            shape = _occluder_shape(e, positions[k], ring_outer_px)
            nodes = [e["node"]] if e["node"] >= 0 else range(positions.shape[1])
            for i in nodes:
                pts = positions[k, i] + ring
                mask = hidden.setdefault((k, i), np.zeros(_EDGE_SAMPLES, bool))
                mask |= _covers(shape, pts[:, 0], pts[:, 1])
    for (k, i), mask in hidden.items():
        frac[k, i] = min(frac[k, i], 1.0 - mask.mean())
    return frac


def visibility(effects, positions: np.ndarray, frames: np.ndarray, *, ring_outer_px: float) -> np.ndarray:
    """Which nodes can be measured in each frame: at least :data:`MIN_EDGE_VISIBLE` of the ring's edge in view.

    Parameters and shapes as :func:`edge_visibility`; returns a (T, N) bool array, False for a
    missing node, a ring hidden beyond that fraction, or a NaN position.
    """
    return edge_visibility(effects, positions, frames, ring_outer_px=ring_outer_px) >= MIN_EDGE_VISIBLE


_noise_kernel = None


def _add_noise(flat: np.ndarray, rng: np.random.Generator, sigma: float, shot: float) -> None:
    """Add ``sqrt(sigma^2 + shot * max(I, 0)) * N(0, 1)`` to each value of ``flat`` in place.

    One standard normal per value, drawn in order from ``rng`` (numba draws the same numbers as
    ``rng.standard_normal(flat.size)``, 2-3x faster than numpy's float32 path, and without a buffer).
    """
    global _noise_kernel
    if _noise_kernel is None:
        import numba

        @numba.njit(cache=True, nogil=True)
        def kernel(img, gen, sig, sh):  # pragma: no cover - compiled
            s2 = sig * sig
            for k in range(img.size):
                z = gen.standard_normal()
                if sh > 0.0:
                    v = img[k] if img[k] > 0 else np.float32(0.0)
                    img[k] += np.float32(np.sqrt(s2 + sh * v) * z)
                else:
                    img[k] += np.float32(sig * z)

        _noise_kernel = kernel
    _noise_kernel(flat, rng, sigma, shot)


_quantize_kernel = None


def _quantize(image: np.ndarray) -> np.ndarray:
    """Round float grey levels to uint8, clipped to 0..255, in one pass (numba)."""
    global _quantize_kernel
    if _quantize_kernel is None:
        import numba

        @numba.njit(cache=True, nogil=True)
        def kernel(src, dst):  # pragma: no cover - compiled
            for k in range(src.size):
                v = src[k] + np.float32(0.5)
                dst[k] = 0 if v < 0 else (255 if v >= 255 else np.uint8(v))

        _quantize_kernel = kernel
    out = np.empty(image.shape, np.uint8)
    _quantize_kernel(image.reshape(-1), out.reshape(-1))
    return out


class ImagingChain:
    """The imaging effects of a scene, built once and applied frame by frame.

    Parameters
    ----------
    effects : list of dict
        Resolved effects (``type`` plus every parameter).
    shape : (int, int)
        Frame (height, width) in pixels.
    fps : float
        Frames per second (for flicker).
    n_frames : int
        Number of frames of the video (for sequences drawn at once: camera shake, flicker jitter).
    seed : int
        Imaging seed.
    ring_outer_px : float
        Outer ring radius (size of the disc occluding a node).
    """

    def __init__(self, effects, *, shape, fps, n_frames, seed, ring_outer_px):
        self.effects = list(effects)
        self.shape = (int(shape[0]), int(shape[1]))
        self.fps = float(fps)
        self.seed = int(seed)
        self.ring_outer_px = float(ring_outer_px)
        names = {e["type"] for e in self.effects}
        self.names = names
        h, w = self.shape
        self.background = None
        if "floor_texture" in names:
            self.background = self._floor_texture()
        self.gain_map = None
        if names & {"illumination_gradient", "vignette"}:
            yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
            xn, yn = (xx - (w - 1) / 2) / max(w - 1, 1), (yy - (h - 1) / 2) / max(h - 1, 1)
            gain = np.ones((h, w), np.float32)
            for _, e in _named(self.effects, "illumination_gradient"):
                a = np.deg2rad(e["angle_deg"])
                gain *= (1 + e["strength"] * (np.cos(a) * xn + np.sin(a) * yn)).astype(np.float32)
            for _, e in _named(self.effects, "vignette"):
                r2 = (xn ** 2 + yn ** 2) / 0.5  # 1 at the corners
                gain *= (1 - e["strength"] * r2).astype(np.float32)
            # (H, W, 3) contiguous: an in-place multiply by an (H, W, 1) map is ~3x slower
            self.gain_map = np.repeat(gain[:, :, None], 3, axis=2)
        self.shake = None
        if "camera_shake" in names:
            (k, e), = _named(self.effects, "camera_shake")
            rng = effect_rng(self.seed, "camera_shake", k)
            a = np.exp(-1.0 / e["correlation_frames"])
            steps = rng.standard_normal((int(n_frames), 2))
            shake = np.empty((int(n_frames), 2))
            shake[0] = steps[0]
            for i in range(1, len(shake)):
                shake[i] = a * shake[i - 1] + np.sqrt(1 - a * a) * steps[i]
            self.shake = e["amplitude_px"] * shake
        self.flicker = None
        if "flicker" in names:
            (k, e), = _named(self.effects, "flicker")
            t = np.arange(int(n_frames)) / self.fps
            gain = 1 + e["amplitude"] * np.sin(2 * np.pi * e["frequency_hz"] * t)
            if e["jitter"] > 0:
                gain = gain + e["jitter"] * effect_rng(self.seed, "flicker", k).standard_normal(len(t))
            self.flicker = gain.astype(np.float32)
        self.noise = None
        if "sensor_noise" in names:
            (self.noise,) = _named(self.effects, "sensor_noise")

    def _floor_texture(self):
        import cv2

        (k, e), = _named(self.effects, "floor_texture")
        h, w = self.shape
        rng = effect_rng(self.seed, "floor_texture", k)
        noise = rng.standard_normal((h, w)).astype(np.float32)
        smooth = cv2.GaussianBlur(noise, (0, 0), e["scale_px"], borderType=cv2.BORDER_REFLECT)
        smooth *= e["amplitude"] / max(float(smooth.std()), 1e-12)
        return smooth[:, :, None]

    def floor(self, floor_colour) -> np.ndarray | None:
        """The floor image (H, W, 3) float32 with its texture, or None for a uniform floor."""
        if self.background is None:
            return None
        return np.asarray(floor_colour, np.float32) + self.background

    def shake_offsets(self, frame: int) -> tuple[float, float]:
        """Image displacement (dx, dy) in pixels of ``frame`` (0, 0 without camera shake)."""
        if self.shake is None:
            return 0.0, 0.0
        return float(self.shake[frame, 0]), float(self.shake[frame, 1])

    def occlude(self, image: np.ndarray, frame: int, positions: np.ndarray) -> None:
        """Draw the occluders active in ``frame`` onto ``image`` (in place)."""
        for _, e in _named(self.effects, "occlusion"):
            if not _in_window(e, frame):
                continue
            grey = np.full((1, 3), e["grey"], np.float32)
            draw_shapes(image, _occluder_shape(e, positions, self.ring_outer_px)[None], grey, np.zeros((0, 2)))

    def optics(self, image: np.ndarray, frame: int) -> np.ndarray:
        """Camera shake, blur, gain map, flicker, contrast and sensor noise, in that order.

        ``image`` is an (H, W, 3) float32 array (grey levels); the result may be a new array.
        """
        import cv2

        if self.shake is not None:
            dx, dy = self.shake[frame]
            m = np.array([[1.0, 0.0, dx], [0.0, 1.0, dy]])
            image = cv2.warpAffine(image, m, (self.shape[1], self.shape[0]), flags=cv2.INTER_LINEAR,
                                   borderMode=cv2.BORDER_REPLICATE)
        for _, e in _named(self.effects, "gaussian_blur"):
            image = cv2.GaussianBlur(image, (0, 0), e["sigma_px"], borderType=cv2.BORDER_REPLICATE)
        if self.gain_map is not None:
            image *= self.gain_map
        if self.flicker is not None:
            image *= self.flicker[frame]
        for _, e in _named(self.effects, "contrast"):
            image -= e["pivot"]
            image *= e["gain"]
            image += e["pivot"]
        if self.noise is not None:
            k, e = self.noise
            rng = effect_rng(self.seed, "sensor_noise", k, frame)
            image = np.ascontiguousarray(image)
            _add_noise(image.reshape(-1), rng, float(e["sigma"]), float(e["shot"]))
        return image

    def finish(self, image: np.ndarray) -> np.ndarray:
        """Quantize to uint8 (rounding, clipped to 0..255), then the lossy compression round trip."""
        out = _quantize(np.ascontiguousarray(image, np.float32))
        for _, e in _named(self.effects, "compression"):
            import cv2

            ok, buf = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, int(e["quality"])])
            out = cv2.imdecode(buf, cv2.IMREAD_COLOR)
        return out
