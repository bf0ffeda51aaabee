"""Scene files: what the camera sees, validated, with every default filled in.

A scene is a TOML file with the tables ``[structure]``, ``[dynamics]``, ``[camera]``,
``[appearance]`` and a list ``[[effects]]`` (each with ``type = "<name>"`` and its parameters; see
:data:`modelfit.scenes.effects.EFFECTS`). Every key is optional; :data:`SCHEMA` gives the defaults, which
describe a realistic top-down recording of the paper's W = 2, L = 12 ladder in its noise-induced
oscillation regime.

Physical choices behind the defaults (the paper does not quote them):

- ``[structure] self_alignment_length_cm = 1.0``: l_a in cm. With Pi / omega_1^2 ~ 4 the middle
  nodes swing by ~ 3-5 l_a, i.e. a few cm, as in the experiment's movies.
- ``[structure] network = "ladder"``: the ideal W x L ladder of the paper; also ``"triangular"``
  (a hexagonal patch with ``side`` nodes per edge, its rim clamped), ``"chain"``, or a network file
  (:mod:`hexbug_tracking.io.network`, path relative to the scene file; ``hexbug scene --network``).
  ``bending`` (the springs' flexural rigidity, k l_eq^3), ``ring_radius`` (l_eq) and
  ``rung_prestretch`` give the builders' real springs between rings (:mod:`hexbug_tracking.bending`);
  W and L of a network that is not a ladder are derived (1 x N). The ground truth's metadata names
  the network.
- ``[camera] lattice_spacing_cm = 8.5``: ring centre to ring centre (rings of 5.6 cm outer
  diameter and a ~3 cm stretched spring between them).
- ``[camera] model_time_per_second = 150``: model time units (gamma/k) per second of video.
  The NICA period is ~ 500 gamma/k at D ~ 1e-2, so the ladder swings every ~ 3 s, as in the movies.
- ``[camera] px_per_cm = 10``: the 1.1 m long ladder fills a 1280 x 720 frame.
- ``[camera] tilt_deg = 0``, ``distortion = [0, 0, 0, 0, 0]``: a camera straight above the floor
  with a perfect lens (today's frames); a tilted, distorting camera (``tilt_deg``,
  ``tilt_axis_deg``, ``focal_px``, ``distortion``) is described in :mod:`modelfit.scenes.camera`.

The camera mapping (model units -> pixels): the reference lattice (spacing ``lattice_spacing_cm``)
plus the displacements ``u * self_alignment_length_cm`` are centred on the ladder's middle, rotated
by ``rotation_deg`` (image frame, y down: a positive angle turns x towards y, clockwise on screen),
scaled by ``px_per_cm`` and put at the image centre plus ``offset_px``. Polarities turn by the same
angle. Frame ``k`` shows model time ``burn_in + k * model_time_per_second / fps``.

Video codecs (``[camera] container``, ``codec``, ``quality``; see :data:`CODECS`):

- ``"h264"`` (mp4 only; the default for mp4): H.264 High profile, 4:2:0, written by the ffmpeg
  binary of the ``imageio-ffmpeg`` package (libx264), fed the 8-bit BGR frames on a pipe
  (:mod:`modelfit.scenes.h264`). ``quality`` (1..100) maps to x264's constant rate factor by
  :func:`modelfit.scenes.h264.h264_crf`: piecewise linear through (100, crf 0), (95, crf 18: x264's
  "visually lossless") and (1, crf 51, the worst), so the default quality 95 gives crf 18,
  quality 81 crf 23 (x264's own default), quality 40 crf 37, quality 15 crf 46. Preset
  ``veryfast`` (:data:`modelfit.scenes.h264.H264_PRESET`): at 1920 x 1080 it encodes in about the time
  the renderer takes for a frame with a few effects, where ``medium`` takes 2-4 times longer for
  files at most ~20 % smaller. One encoder thread, bit-exact colour conversion and container: the
  same frames give the same bytes (for one ffmpeg build). Width and height must be even.
  The codec's loss is in the written file only: :meth:`SceneVideo.get_frame` and the preview are
  the frames before encoding (the ``compression`` effect, a JPEG round trip, acts on the frames).
- ``"mp4v"`` (MPEG-4 part 2, mp4), ``"MJPG"``, ``"FFV1"`` (lossless), ``"XVID"`` (avi): OpenCV's
  writer; ``quality`` is the JPEG quality of MJPG and is not used by the others.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hexbug_tracking.errors import HexbugError, SceneError
from hexbug_tracking.io.files import atomic_write
from hexbug_tracking.io.schema import Key, read_config, toml_value
from hexbug_tracking.io.network import read_network
from hexbug_tracking.lattice import DEFAULT_PRESTRETCH, SpringNetwork, normal_modes
from hexbug_tracking.networks import BUILDERS, build_network

from .camera import CAMERA_KEYS, scene_camera
from .effects import EFFECTS, REPEATABLE
from .render import Style

__all__ = ["SCHEMA", "Scene", "load_scene", "parse_scene", "resolve", "write_resolved", "CameraMapping",
           "camera_mapping", "render_style", "CODECS", "scene_network"]

_COLOURS_LIGHT_ON_DARK = {"floor_colour": [32, 32, 32], "ring_colour": [235, 235, 235],
                          "spring_colour": [150, 150, 150], "wall_colour": [110, 110, 110],
                          "body_colour": [60, 150, 60], "marker_colour": [220, 40, 40]}
_COLOURS_DARK_ON_LIGHT = {"floor_colour": [225, 225, 225], "ring_colour": [25, 25, 25],
                          "spring_colour": [95, 95, 95], "wall_colour": [130, 130, 130],
                          "body_colour": [70, 110, 190], "marker_colour": [230, 200, 40]}

#: Container -> codecs that can be written; the first is the container's default. ``"h264"`` goes
#: through ffmpeg (imageio-ffmpeg's libx264); the others through OpenCV's writer (this
#: opencv-python-headless build has no H.264 encoder: 'avc1' / 'H264' fail).
CODECS = {"mp4": ("h264", "mp4v"), "avi": ("MJPG", "FFV1", "XVID")}

#: Every key of every table, with its default and allowed values. ``None`` defaults are derived.
SCHEMA: dict[str, dict[str, Key]] = {
    "structure": {
        "width": Key(int, 2, 1, 50), "length": Key(int, 12, 1, 500),
        "prestretch": Key(float, DEFAULT_PRESTRETCH, 1.0, 5.0),
        "self_alignment_length_cm": Key(float, 1.0, 0, 100, lo_open=True),
        # optional: absent from a resolved scene unless given (the default is the ideal ladder)
        "network": Key(str, None, doc="a builder (ladder, triangular, chain) or a network file (TOML/JSON, "
                                        "relative to the scene file); default the ladder"),
        "side": Key(int, None, 2, 30, doc="nodes per edge of a triangular patch (default 3)"),
        "rung_prestretch": Key(float, None, 1.0, 5.0), "bending": Key(float, None, 0, 10),
        "ring_radius": Key(float, None, 0, 0.49),
    },
    "dynamics": {
        "Pi": Key(float, None, 0, 100), "Pi_over_omega1_sq": Key(float, None, 0, 1e4),
        "D": Key(float, 1e-2, 0, 100), "dt": Key(float, 1e-2, 0, 1, lo_open=True),
        "duration": Key(float, 1500.0, 0, 1e8, lo_open=True), "burn_in": Key(float, 1000.0, 0, 1e8),
        "integrator": Key(str, "euler", choices=("euler", "heun")), "seed": Key(int, 0, 0, 2 ** 63 - 1),
        "extra": Key("table", {}),
    },
    "camera": {
        "resolution": Key("pair", [1280, 720]), "fps": Key(float, 30.0, 0, 1000, lo_open=True),
        "px_per_cm": Key(float, 10.0, 0, 1000, lo_open=True),
        "lattice_spacing_cm": Key(float, 8.5, 0, 1000, lo_open=True),
        "model_time_per_second": Key(float, 150.0, 0, 1e8, lo_open=True),
        "rotation_deg": Key(float, 0.0, -180, 180), "offset_px": Key("pair", [0.0, 0.0]),
        "container": Key(str, "mp4", choices=tuple(CODECS)), "codec": Key(str, None),
        "quality": Key(int, 95, 1, 100), "seed": Key(int, 0, 0, 2 ** 63 - 1),
        **CAMERA_KEYS,
    },
    "appearance": {
        "contrast": Key(str, "light_on_dark", choices=("light_on_dark", "dark_on_light")),
        "ring_inner_radius_cm": Key(float, 2.5, 0, 100, lo_open=True),
        "ring_wall_cm": Key(float, 0.3, 0, 100, lo_open=True),
        "body_length_cm": Key(float, 4.3, 0, 100, lo_open=True),
        "body_width_cm": Key(float, 1.2, 0, 100, lo_open=True),
        "body_offset_cm": Key(float, 0.25, -100, 100), "body_corner_cm": Key(float, 0.45, 0, 100),
        "marker_radius_cm": Key(float, 0.3, 0, 100), "marker_offset_cm": Key(float, 1.5, -100, 100),
        "spring_coils": Key(int, 10, 1, 200), "spring_diameter_cm": Key(float, 1.0, 0, 100),
        "spring_wire_cm": Key(float, 0.12, 0, 100, lo_open=True),
        "bar_width_cm": Key(float, 2.0, 0, 100, lo_open=True), "bar_overhang_cm": Key(float, 6.0, 0, 1000),
        **{name: Key("colour", None) for name in _COLOURS_LIGHT_ON_DARK},
        "body_colours": Key("colours", [], doc="per-node body colours [[R, G, B], ...], cycled over the nodes "
                                               "(Hexbugs of assorted colours); empty: body_colour for all"),
    },
}
_TABLES = tuple(SCHEMA) + ("effects",)


@dataclass(frozen=True)
class Scene:
    """A resolved scene: every key of :data:`SCHEMA` filled in, effects with all their parameters.

    Attributes
    ----------
    structure, dynamics, camera, appearance : dict
    effects : list of dict
        Each with ``type`` and every parameter of that effect.
    source : str
        Where the scene came from (file path or ``"<dict>"``).
    """

    structure: dict
    dynamics: dict
    camera: dict
    appearance: dict
    effects: list = field(default_factory=list)
    source: str = "<dict>"

    @property
    def effect_names(self) -> set[str]:
        """Names of the effects the scene calls for."""
        return {e["type"] for e in self.effects}

    @property
    def frame_interval(self) -> float:
        """Model time between two frames (gamma/k units)."""
        return self.camera["model_time_per_second"] / self.camera["fps"]

    @property
    def n_frames(self) -> int:
        """Number of frames of the full video."""
        return int(math.floor(self.dynamics["duration"] / self.frame_interval + 1e-9)) + 1

    @property
    def steps_per_frame(self) -> int:
        """Integrator steps between two frames."""
        return int(round(self.frame_interval / self.dynamics["dt"]))

    def to_dict(self) -> dict:
        """The resolved scene as plain data (what ``scene_resolved.toml`` holds)."""
        return resolve(self)


def _err(source, msg):
    return SceneError(f"{source}: {msg}")


def _check(source, spec: Key, value, label):
    try:
        return spec.check(value, label)
    except ValueError as exc:
        raise _err(source, str(exc)) from None


def _check_effect(source, index, raw):
    where = f"[[effects]] #{index + 1}"
    if not isinstance(raw, dict):
        raise _err(source, f"{where} must be a table with a 'type' key")
    if "type" not in raw:
        raise _err(source, f"{where} has no 'type'; allowed types: {', '.join(EFFECTS)}")
    name = raw["type"]
    if name not in EFFECTS:
        raise _err(source, f"{where} type = {name!r} is not a known effect; allowed: {', '.join(EFFECTS)}")
    params = EFFECTS[name]
    out = {"type": name}
    for key, value in raw.items():
        if key == "type":
            continue
        if key not in params:
            raise _err(source, f"{where} ({name}) has unknown key {key!r}; allowed keys: {', '.join(params)}")
    for key, p in params.items():
        out[key] = _check(source, p, raw.get(key, p.default), f"{where} ({name}) {key}")
    return out


def parse_scene(raw: dict, *, source: str = "<dict>") -> Scene:
    """Validate a scene given as nested dicts (as read from TOML) and fill in every default.

    Raises
    ------
    SceneError
        Naming the table and key, and the allowed keys, effects, type or range.

    Examples
    --------
    >>> scene = parse_scene({"structure": {"width": 2, "length": 3}, "dynamics": {"duration": 20.0, "burn_in": 0.0},
    ...                      "camera": {"resolution": [320, 160], "px_per_cm": 4.0, "lattice_spacing_cm": 12.0}})
    >>> scene.n_frames, scene.camera["codec"], scene.appearance["contrast"]
    (5, 'h264', 'light_on_dark')
    """
    if not isinstance(raw, dict):
        raise _err(source, "a scene must be a table of tables")
    for table in raw:
        if table not in _TABLES:
            raise _err(source, f"unknown table [{table}]; allowed tables: {', '.join(_TABLES)}")
    resolved = {}
    for table, keys in SCHEMA.items():
        given = raw.get(table, {})
        if not isinstance(given, dict):
            raise _err(source, f"[{table}] must be a table, got {type(given).__name__}")
        for key in given:
            if key not in keys:
                raise _err(source, f"unknown key {key!r} in [{table}]; allowed keys: {', '.join(keys)}")
        out = {}
        for key, spec in keys.items():
            out[key] = None if key not in given else _check(source, spec, given[key], f"[{table}] {key}")
            if out[key] is None and spec.default is not None:
                out[key] = spec.default if not isinstance(spec.default, (list, dict)) else type(spec.default)(spec.default)
        resolved[table] = out
    effects_raw = raw.get("effects", [])
    if not isinstance(effects_raw, list):
        raise _err(source, "effects must be a list of tables: write each as [[effects]] with a 'type'")
    effects = [_check_effect(source, i, e) for i, e in enumerate(effects_raw)]
    _derive(source, resolved, effects)
    return Scene(resolved["structure"], resolved["dynamics"], resolved["camera"], resolved["appearance"],
                 effects, source)


def _structure_network(source, st) -> SpringNetwork:
    """The network a ``[structure]`` table names (spacing 1); fills in W and L of a network that is not a ladder."""
    name = st.get("network") or "ladder"
    if name in BUILDERS:
        keys = {"ladder": ("width", "length", "prestretch", "rung_prestretch", "bending", "ring_radius"),
                "triangular": ("side", "prestretch", "bending", "ring_radius"),
                "chain": ("length", "prestretch", "bending", "ring_radius")}[name]
        try:
            network = build_network(name, **{k: st[k] for k in keys if st.get(k) is not None})
        except HexbugError as exc:
            raise _err(source, f"[structure] network = {name!r}: {exc}") from None
    else:
        path = Path(name)
        if not path.is_absolute() and source not in ("<dict>", ""):
            path = Path(source).parent / path
        try:
            network = read_network(path).scaled(1.0)
        except HexbugError as exc:
            raise _err(source, f"[structure] network = {name!r}: {exc}") from None
        st["network"] = str(path.resolve())
    st["width"], st["length"] = network.shape if network.shape is not None else (1, network.n_nodes)
    st["prestretch"] = float(network.prestretch)
    for key in [k for k, v in st.items() if v is None]:  # the optional keys nobody gave
        del st[key]
    return network


def scene_network(scene: Scene, *, spacing: float = 1.0) -> SpringNetwork:
    """The spring network of a scene's ``[structure]`` (builder or file), lattice spacing ``spacing``.

    Examples
    --------
    >>> scene = parse_scene({"structure": {"network": "triangular", "side": 2}, "camera": {"resolution": [640, 480]}})
    >>> scene_network(scene).n_nodes, scene.structure["width"], scene.structure["length"]
    (7, 1, 7)
    """
    return _structure_network(scene.source, dict(scene.structure)).scaled(spacing)


def _derive(source, r, effects):
    st, dyn, cam, app = r["structure"], r["dynamics"], r["camera"], r["appearance"]
    network = _structure_network(source, st)
    # Pi: given directly, or as a multiple of omega_1^2 of the network
    if dyn["Pi"] is not None and dyn["Pi_over_omega1_sq"] is not None:
        raise _err(source, "[dynamics] give either Pi or Pi_over_omega1_sq, not both")
    if dyn["Pi"] is None:
        ratio = 4.17 if dyn["Pi_over_omega1_sq"] is None else dyn["Pi_over_omega1_sq"]
        omega1_sq = float(normal_modes(network, k=1).omega2[0]) if st["prestretch"] > 1 else 0.0
        dyn["Pi"] = ratio * omega1_sq
    del dyn["Pi_over_omega1_sq"]
    steps = cam["model_time_per_second"] / cam["fps"] / dyn["dt"]
    if abs(steps - round(steps)) > 1e-6 * max(steps, 1) or round(steps) < 1:
        raise _err(source, f"[camera] model_time_per_second / fps / [dynamics] dt = {steps:.6g} must be a "
                           "whole number of time steps per frame; change dt, fps or model_time_per_second")
    burn = dyn["burn_in"] / dyn["dt"]
    if abs(burn - round(burn)) > 1e-6 * max(burn, 1):
        raise _err(source, f"[dynamics] burn_in = {dyn['burn_in']} must be a whole number of time steps dt")
    w, h = cam["resolution"]
    if not (float(w).is_integer() and float(h).is_integer() and 16 <= w <= 8192 and 16 <= h <= 8192):
        raise _err(source, f"[camera] resolution = {cam['resolution']} must be [width, height], whole pixels "
                           "16..8192")
    w, h = int(w), int(h)
    cam["resolution"] = [w, h]
    if cam["focal_px"] is None:
        cam["focal_px"] = float(w)
    if cam["codec"] is None:
        cam["codec"] = CODECS[cam["container"]][0]
    if cam["codec"] not in CODECS[cam["container"]]:
        allowed = ", ".join(repr(c) for c in CODECS[cam["container"]])
        other = [c for c, codecs in CODECS.items() if cam["codec"] in codecs]
        hint = f" (or container {other[0]!r})" if other else ""
        raise _err(source, f"[camera] codec = {cam['codec']!r} cannot be written to {cam['container']}; "
                           f"use one of {allowed}{hint}")
    if cam["codec"] == "h264" and (w % 2 or h % 2):
        raise _err(source, f"[camera] resolution = {cam['resolution']} must have an even width and height for "
                           "codec 'h264' (4:2:0 chroma); change the resolution or use codec 'mp4v'")
    palette = _COLOURS_LIGHT_ON_DARK if app["contrast"] == "light_on_dark" else _COLOURS_DARK_ON_LIGHT
    for key, colour in palette.items():
        if app[key] is None:
            app[key] = list(colour)
    if app["ring_wall_cm"] * cam["px_per_cm"] < 1.0:
        raise _err(source, f"[appearance] ring_wall_cm x [camera] px_per_cm = "
                           f"{app['ring_wall_cm'] * cam['px_per_cm']:.3g} px: the ring wall must be at least 1 px wide")
    n = network.n_nodes
    seen = {}
    for e in effects:
        seen[e["type"]] = seen.get(e["type"], 0) + 1
        if seen[e["type"]] > 1 and e["type"] not in REPEATABLE:
            raise _err(source, f"effect {e['type']!r} is named twice; only {', '.join(REPEATABLE)} may repeat")
        if "node" in e and e["node"] >= n:
            raise _err(source, f"[[effects]] ({e['type']}) node = {e['node']} is out of range; the ladder has "
                               f"nodes 0..{n - 1}")
        if e["type"] == "occlusion" and e["node"] < 0 and (len(e["region"]) != 4 or min(e["region"][2:]) <= 0):
            raise _err(source, "[[effects]] (occlusion) needs node >= 0 or region = [x, y, width, height] "
                               "with width, height > 0 (pixels)")
    # the reference lattice must fit in the frame
    mapping = camera_mapping(Scene(st, dyn, cam, app, effects, source), network=network)
    pts = np.vstack([mapping.reference_px, mapping.anchors_px])
    view = scene_camera(cam, source=source)  # a lens that folds the frame is an error here
    if view is not None:
        pts = view.project(pts)
    margin = (app["ring_inner_radius_cm"] + app["ring_wall_cm"]) * cam["px_per_cm"]
    if (pts.min(axis=0) - margin < -0.5).any() or (pts[:, 0].max() + margin > w - 0.5) or \
            (pts[:, 1].max() + margin > h - 0.5):
        raise _err(source, f"the ladder does not fit in the {w} x {h} frame; lower [camera] px_per_cm "
                           f"(now {cam['px_per_cm']}) or lattice_spacing_cm, or raise resolution")


def load_scene(path: str | os.PathLike, *, network: str | os.PathLike | None = None) -> Scene:
    """Read a scene file (TOML, or the JSON a previous run resolved) and resolve it.

    ``network`` (a network file, ``hexbug scene --network``) replaces the ``[structure] network`` the file names.

    Raises
    ------
    SceneError
        The file is missing or not valid TOML/JSON, or a key, type or value is not allowed.

    Examples
    --------
    >>> from hexbug_tracking import sample_data_dir
    >>> scene = load_scene(sample_data_dir() / "sample_scene.toml")
    >>> scene.n_frames, scene.structure["width"], scene.structure["length"], scene.dynamics["D"]
    (901, 2, 12, 0.01)
    """
    raw = read_config(path, SceneError, "scene")
    if network is not None and isinstance(raw, dict):
        raw.setdefault("structure", {})
        if isinstance(raw["structure"], dict):
            raw["structure"]["network"] = str(Path(network).resolve())
    return parse_scene(raw, source=str(path))


def resolve(scene: Scene) -> dict:
    """The resolved scene as nested plain data (tables, then the ``effects`` list)."""
    out = {t: dict(getattr(scene, t)) for t in SCHEMA}
    out["effects"] = [dict(e) for e in scene.effects]
    return json.loads(json.dumps(out))


def write_resolved(scene: Scene, path: str | os.PathLike) -> Path:
    """Write the resolved scene to ``path`` (.toml or .json), atomically; it loads back to the same scene."""
    path = Path(path)
    data = resolve(scene)
    if path.suffix.lower() == ".json":
        text = json.dumps(data, indent=1)
    else:
        lines = [f"# resolved scene (every default filled in) from {scene.source}"]
        for table in SCHEMA:
            lines.append(f"\n[{table}]")
            lines += [f"{k} = {toml_value(v)}" for k, v in data[table].items()]
        for e in data["effects"]:
            lines.append("\n[[effects]]")
            lines += [f"{k} = {toml_value(v)}" for k, v in e.items()]
        text = "\n".join(lines) + "\n"
    atomic_write(path, lambda tmp: Path(tmp).write_text(text))
    return path


@dataclass(frozen=True)
class CameraMapping:
    """Model units -> pixels for one scene.

    Attributes
    ----------
    px_per_la : float
        Pixels per self-alignment length (scale of the displacements ``u``).
    spacing_px : float
        Lattice spacing in pixels.
    rotation : float
        Rotation of the ladder in the image (radians).
    reference_px : (N, 2) float array
        Reference ring centres in pixels.
    anchors_px : (A, 2) float array
        Clamped anchor points in pixels (for a ladder: left bar rows, then right bar rows).
    bars_px : (K, 2, 2) float array
        Segments of the clamps, pixels: the two end bars of a ladder or a chain; a short post across
        its spring at each anchor of another network.
    """

    px_per_la: float
    spacing_px: float
    rotation: float
    reference_px: np.ndarray
    anchors_px: np.ndarray
    bars_px: np.ndarray

    def positions(self, u: np.ndarray) -> np.ndarray:
        """Ring centres (..., N, 2) in pixels from model displacements ``u`` (..., N, 2) in l_a."""
        c, s = math.cos(self.rotation), math.sin(self.rotation)
        u = np.asarray(u, float)
        du = np.stack([c * u[..., 0] - s * u[..., 1], s * u[..., 0] + c * u[..., 1]], axis=-1)
        return self.reference_px + self.px_per_la * du

    def angles(self, theta: np.ndarray) -> np.ndarray:
        """Polarity angles in the image (wrapped to (-pi, pi]) from model angles (radians)."""
        a = np.asarray(theta, float) + self.rotation
        return np.pi - np.mod(np.pi - a, 2 * np.pi)


def camera_mapping(scene: Scene, *, network: SpringNetwork | None = None) -> CameraMapping:
    """The camera mapping of a scene (see the module docstring); ``network`` is its network when already built."""
    st, cam, app = scene.structure, scene.camera, scene.appearance
    w_, l_ = st["width"], st["length"]
    sp = cam["lattice_spacing_cm"] * cam["px_per_cm"]
    network = scene_network(scene) if network is None else network
    ref, anc = network.positions, network.anchors          # lattice spacings (spacing 1)
    centre = 0.5 * (ref.min(axis=0) + ref.max(axis=0))
    over = app["bar_overhang_cm"] / cam["lattice_spacing_cm"]
    if st.get("network", "ladder") in ("ladder", "chain"):
        bars = np.array([[[-1.0, -over], [-1.0, w_ - 1 + over]], [[l_, -over], [l_, w_ - 1 + over]]])
    else:  # a post across the spring at each clamped anchor
        points = np.vstack([ref, anc])
        posts = []
        for a in range(len(anc)):
            b = network.bonds[np.any(network.bonds == len(ref) + a, axis=1)][0]
            d = points[b[0]] - points[b[1]]
            e = np.array([-d[1], d[0]]) / np.linalg.norm(d)
            posts.append([anc[a] - 0.25 * e, anc[a] + 0.25 * e])
        bars = np.array(posts).reshape(-1, 2, 2)
    rot = math.radians(cam["rotation_deg"])
    c, s = math.cos(rot), math.sin(rot)
    img_c = np.array([(cam["resolution"][0] - 1) / 2, (cam["resolution"][1] - 1) / 2]) + np.array(cam["offset_px"])

    def to_px(p):
        q = (p - centre) * sp
        return np.stack([c * q[..., 0] - s * q[..., 1], s * q[..., 0] + c * q[..., 1]], axis=-1) + img_c

    return CameraMapping(px_per_la=st["self_alignment_length_cm"] * cam["px_per_cm"], spacing_px=sp,
                         rotation=rot, reference_px=to_px(ref), anchors_px=to_px(anc), bars_px=to_px(bars))


def render_style(scene: Scene):
    """The :class:`modelfit.scenes.render.Style` of a scene (lengths in pixels, colours BGR)."""
    a, k = scene.appearance, scene.camera["px_per_cm"]

    def bgr(rgb):
        return (float(rgb[2]), float(rgb[1]), float(rgb[0]))

    return Style(ring_inner_px=a["ring_inner_radius_cm"] * k, ring_wall_px=a["ring_wall_cm"] * k,
                 body_length_px=a["body_length_cm"] * k, body_width_px=a["body_width_cm"] * k,
                 body_offset_px=a["body_offset_cm"] * k, body_corner_px=a["body_corner_cm"] * k,
                 marker_radius_px=a["marker_radius_cm"] * k, marker_offset_px=a["marker_offset_cm"] * k,
                 spring_coils=a["spring_coils"], spring_radius_px=a["spring_diameter_cm"] * k / 2,
                 spring_wire_px=a["spring_wire_cm"] * k, bar_width_px=a["bar_width_cm"] * k,
                 floor=bgr(a["floor_colour"]), ring=bgr(a["ring_colour"]), spring=bgr(a["spring_colour"]),
                 bar=bgr(a["wall_colour"]), body=bgr(a["body_colour"]), marker=bgr(a["marker_colour"]),
                 body_colours=tuple(bgr(c) for c in a["body_colours"]))
