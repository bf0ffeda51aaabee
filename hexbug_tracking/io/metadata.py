"""The metadata a tracks table carries: one typed object, one shape, whoever made the table.

:class:`Metadata` says what was filmed or simulated (:class:`Structure`: W, L, prestretch), in which
units (``units`` of ``x``, ``y``; ``time_unit`` of ``time``), at which frame rate (``fps``, frames
per time unit), through which camera (:class:`Camera`: exposure, scale, calibration), the exact
reference positions when known (simulations, scene ground truth), where it came from (``source``,
``producer``), the producer's own settings (``parameters``) and summary (``summary``), the
software version and the schema version. The tracker, the simulator, the scene truth and the fit's
replicas all build the same object; ``analyze`` and ``fit`` read the structure from it, so a
recording of a ladder at prestretch 1.5 is analysed with the modes of that ladder without the user
repeating it.

On disk the metadata is the JSON of :meth:`Metadata.to_dict` (Parquet key-value metadata, or a
``.json`` sidecar for CSV); :meth:`Metadata.from_dict` also reads the flat dictionaries written
before the schema existed (``schema_version`` absent). In memory it is ``table.attrs["metadata"]``
(see :mod:`hexbug_tracking.io.tracks` and docs/architecture.md).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from .. import __version__
from ..errors import ParameterError, TracksFileError
from ..lattice import DEFAULT_PRESTRETCH

__all__ = ["Metadata", "Structure", "Camera", "check_exposure", "SCHEMA_VERSION", "LENGTH_UNITS", "TIME_UNITS",
           "EXACT_PRODUCERS"]

#: Version of the metadata schema written by this software.
SCHEMA_VERSION = 1
#: Length units of ``x``, ``y``: pixels of a video (or a rendered simulation), or model lengths l_a;
#: a table's floor coordinates (:data:`~hexbug_tracking.io.tracks.FLOOR_COLUMNS`) are in lattice
#: spacings or cm, which the arrays made from them say (:func:`~hexbug_tracking.arrays.tracks_to_arrays`).
LENGTH_UNITS = ("px", "model", "lattice", "cm")
#: Units of ``time``: seconds of a video, or model time gamma/k of a simulation.
TIME_UNITS = ("s", "model")
#: Producers whose records are the motion itself when their exposure is 0 (no codec, no pixels
#: between the motion and the numbers): the simulator, a scene's ground truth, the fit's replicas.
EXACT_PRODUCERS = ("hexbug simulate", "hexbug scene", "replica")


@dataclass(frozen=True, eq=False)
class Structure:
    """What was filmed or simulated: the ideal W x L ladder and its prestretch, or any spring network.

    Attributes
    ----------
    width, length : int
        W rows and L free columns; node ``row * L + col``. A network that is not a W x L lattice
        (a triangular patch, a network file without ``shape``) is one row of its N nodes: W = 1,
        L = N, ``col`` = node.
    prestretch : float
        ``alpha = l_eq / l0`` of the longitudinal springs (:data:`~hexbug_tracking.lattice.DEFAULT_PRESTRETCH`
        when nobody said otherwise).
    network_data : dict or None
        The network itself (:func:`hexbug_tracking.io.network.network_to_dict`, every node, bond and
        bending term) when it is not the ideal ladder; None for the ideal W x L ladder at
        ``prestretch`` (what every file written before networks says).

    Examples
    --------
    >>> st = Structure(3, 10, 1.5)
    >>> st.n_nodes, st.network().shape, st.name
    (30, (3, 10), 'ladder 3 x 10')
    >>> from hexbug_tracking.networks import TriangularLattice
    >>> patch = Structure.from_network(TriangularLattice(3))
    >>> patch.width, patch.length, patch.name
    (1, 19, 'triangular patch of 19 nodes (side 3)')
    """

    width: int
    length: int
    prestretch: float = DEFAULT_PRESTRETCH
    network_data: dict | None = None

    def __post_init__(self):
        if self.network_data is not None:
            data = self.network_data
            n_free = len(data.get("nodes") or []) - len(data.get("clamped") or [])
            if "builder" not in data and n_free != self.width * self.length:
                raise TracksFileError(f"the metadata's network has {n_free} free nodes, not W x L = {self.width} x "
                                      f"{self.length}")

    @classmethod
    def from_network(cls, network) -> "Structure":
        """The structure of a :class:`~hexbug_tracking.lattice.SpringNetwork` (any spacing)."""
        from ..lattice import Ladder
        from .network import network_to_dict

        width, length = network.shape if network.shape is not None else (1, network.n_nodes)
        if network.shape is not None and not network.has_bending:
            ideal = Ladder(width, length, network.prestretch, spacing=network.spacing)
            if (len(ideal.bonds) == len(network.bonds) and np.array_equal(ideal.bonds, network.bonds)
                    and np.allclose(ideal.positions, network.positions) and np.allclose(ideal.anchors, network.anchors)
                    and np.allclose(ideal.rest_lengths, network.rest_lengths)
                    and np.allclose(ideal.stiffness, network.stiffness)):
                return cls(int(width), int(length), float(network.prestretch))
        return cls(int(width), int(length), float(network.prestretch), network_to_dict(network))

    @property
    def n_nodes(self) -> int:
        """N = W * L."""
        return self.width * self.length

    @property
    def name(self) -> str:
        """What the network is (e.g. ``"ladder 2 x 12"``)."""
        if self.network_data is None:
            return f"ladder {self.width} x {self.length}"
        return self.network_data.get("name") or f"network of {self.n_nodes} nodes"

    def network(self, *, spacing: float = 1.0):
        """The spring network of this structure, lattice spacing ``spacing`` (:func:`~hexbug_tracking.lattice.Ladder`
        for the ideal ladder)."""
        if self.network_data is None:
            from ..lattice import Ladder

            return Ladder(self.width, self.length, self.prestretch, spacing=spacing)
        from .network import network_from_dict

        if "_network" not in self.__dict__:  # parsed once
            object.__setattr__(self, "_network", network_from_dict(self.network_data,
                                                                   source=f"the metadata's network {self.name!r}"))
        return self.__dict__["_network"].scaled(spacing)

    def sites(self) -> np.ndarray | None:
        """(N, 2) rest positions of the nodes in lattice spacings, when the network is not the ideal W x L grid
        (None: the grid ``(col, row)``)."""
        if self.network_data is None:
            return None
        net = self.network()
        return net.positions / net.spacing

    def to_dict(self) -> dict:
        out = {"width": self.width, "length": self.length, "prestretch": self.prestretch}
        if self.network_data is not None:
            out["network"] = self.network_data
        return out


def check_exposure(exposure: float | None) -> float | None:
    """The one check of an exposure (``--exposure``): None, or a fraction of the frame interval in [0, 1].

    Examples
    --------
    >>> check_exposure(0.5), check_exposure(None)
    (0.5, None)
    """
    if exposure is None:
        return None
    if not (isinstance(exposure, (int, float)) and 0.0 <= float(exposure) <= 1.0):
        raise ParameterError(f"the exposure (--exposure) is a fraction of the frame interval in [0, 1], got {exposure}")
    return float(exposure)


@dataclass(frozen=True, eq=False)
class Camera:
    """How the recording was made.

    Attributes
    ----------
    exposure : float or None
        Shutter time as a fraction of the frame interval (0: no motion blur, 1: open the whole
        interval); None when not known.
    px_per_la : float or None
        Pixels per self-alignment length l_a (scenes and simulations written in pixels).
    calibration : dict or None
        The camera geometry, when known (``hexbug track --camera``, a scene's tilted camera):
        ``camera`` (the lens, as ``camera.json`` holds it, or None for a distortion-free lens) and
        ``floor`` (the floor map of the floor coordinates: homography, units, spacing, reference,
        pixels per unit; :meth:`hexbug_tracking.floor.FloorMap.to_dict`).

    Examples
    --------
    >>> Camera(exposure=0.5).to_dict()
    {'exposure': 0.5, 'px_per_la': None, 'calibration': None}
    """

    exposure: float | None = None
    px_per_la: float | None = None
    calibration: dict | None = None

    def __post_init__(self):
        object.__setattr__(self, "exposure", check_exposure(self.exposure))

    def to_dict(self) -> dict:
        return {"exposure": self.exposure, "px_per_la": self.px_per_la, "calibration": self.calibration}


@dataclass(frozen=True, eq=False)
class Metadata:
    """Everything a tracks table says about itself (see the module docstring).

    Attributes
    ----------
    structure : Structure
    fps : float
        Frames per unit of ``time`` (per second for a video, per gamma/k for a simulation).
    units : {"px", "model", "lattice", "cm"}
        Length unit of ``x``, ``y`` (and of ``reference_positions``); ``"lattice"`` (spacings) and
        ``"cm"`` are those of floor coordinates (the arrays of a table with ``x_floor``, ``y_floor``).
    time_unit : {"s", "model"}
        Unit of ``time``.
    source : str
        The file, scene or run the table came from.
    producer : str
        What made it: ``"hexbug track"``, ``"hexbug simulate"``, ``"hexbug scene"``, ``"replica"``,
        or ``"table"`` for a table read without any metadata.
    camera : Camera
    reference_positions : (N, 2) float array or None
        Exact rest positions of the nodes, units of ``x``, ``y`` (simulations, scene truth).
    parameters : dict
        The producer's own settings (tracker options and ring model, simulation parameters, the
        resolved scene), as plain JSON data.
    summary : dict
        The producer's summary (for the tracker: frames, nodes found, gaps, time, lattice angle).
    software_version : str
    schema_version : int

    Examples
    --------
    >>> meta = Metadata(Structure(2, 12), fps=30.0)
    >>> meta.structure.prestretch == DEFAULT_PRESTRETCH, meta.units, meta.time_unit
    (True, 'px', 's')
    >>> Metadata.from_dict(meta.to_dict()).fps
    30.0
    """

    structure: Structure
    fps: float
    units: str = "px"
    time_unit: str = "s"
    source: str = ""
    producer: str = ""
    camera: Camera = field(default_factory=Camera)
    reference_positions: np.ndarray | None = None
    parameters: dict = field(default_factory=dict)
    summary: dict = field(default_factory=dict)
    software_version: str = __version__
    schema_version: int = SCHEMA_VERSION

    def __post_init__(self):
        if self.units not in LENGTH_UNITS:
            raise TracksFileError(f"metadata units must be one of {', '.join(LENGTH_UNITS)}, got {self.units!r}")
        if self.time_unit not in TIME_UNITS:
            raise TracksFileError(f"metadata time_unit must be one of {', '.join(TIME_UNITS)}, got {self.time_unit!r}")
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise TracksFileError(f"metadata fps must be a positive frame rate, got {self.fps}")
        object.__setattr__(self, "fps", float(self.fps))
        if self.reference_positions is not None:
            ref = np.array(self.reference_positions, dtype=float)
            if ref.shape != (self.structure.n_nodes, 2):
                raise TracksFileError(f"reference_positions have shape {ref.shape}, expected "
                                      f"({self.structure.n_nodes}, 2) for a {self.structure.width} x "
                                      f"{self.structure.length} ladder")
            ref.setflags(write=False)
            object.__setattr__(self, "reference_positions", ref)

    @property
    def is_exact(self) -> bool:
        """Whether the numbers are the motion itself (see :data:`EXACT_PRODUCERS`)."""
        return self.producer in EXACT_PRODUCERS and self.camera.exposure == 0

    @property
    def frame_interval(self) -> float:
        """``1 / fps``: time between two frames, units of ``time``."""
        return 1.0 / self.fps

    def replace(self, **changes) -> "Metadata":
        """A copy with some fields changed (``structure=``, ``fps=``, ...)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        """Plain JSON data (what the file stores)."""
        from .files import to_json

        return to_json({
            "schema_version": self.schema_version, "software_version": self.software_version,
            "structure": self.structure.to_dict(), "fps": self.fps, "units": self.units,
            "time_unit": self.time_unit, "source": self.source, "producer": self.producer,
            "camera": self.camera.to_dict(),
            "reference_positions": None if self.reference_positions is None else self.reference_positions,
            "parameters": self.parameters, "summary": self.summary})

    @classmethod
    def from_dict(cls, data: dict, *, fps: float | None = None, source: str = "") -> "Metadata":
        """Metadata from what a file stores: this schema, or the flat dictionary of older files.

        Parameters
        ----------
        data : dict
            :meth:`to_dict` output, or an older flat dictionary (``fps``, ``width``, ``length``,
            ``units``, ``parameters``, ``reference_positions``, ``px_per_la``, ...).
        fps : float, optional
            Frame rate to use when ``data`` has none (e.g. from the ``time`` column).
        source : str
            Names the file in error messages and fills ``source`` when ``data`` has none.

        Raises
        ------
        TracksFileError
            Missing W, L or frame rate, or a value of the wrong kind.
        """
        try:
            if "schema_version" in data:
                return cls._from_schema(data, fps=fps, source=source)
            return cls._from_legacy(data, fps=fps, source=source)
        except (KeyError, TypeError, ValueError) as exc:
            raise TracksFileError(f"{source or 'tracks table'}: metadata not understood ({type(exc).__name__}: {exc})") \
                from None

    @classmethod
    def _from_schema(cls, data, *, fps, source):
        if int(data["schema_version"]) > SCHEMA_VERSION:
            raise TracksFileError(f"{source}: metadata schema version {data['schema_version']} is newer than this "
                                  f"software's ({SCHEMA_VERSION}); update the suite")
        st = data["structure"]
        structure = Structure(int(st["width"]), int(st["length"]),
                              float(st.get("prestretch") or DEFAULT_PRESTRETCH), st.get("network"))
        cam = data.get("camera") or {}
        return cls(structure=structure, fps=float(data.get("fps") or fps or 0.0), units=data.get("units", "px"),
                   time_unit=data.get("time_unit", "s"), source=data.get("source") or source,
                   producer=data.get("producer", ""),
                   camera=Camera(exposure=cam.get("exposure"), px_per_la=cam.get("px_per_la"),
                                 calibration=cam.get("calibration")),
                   reference_positions=data.get("reference_positions"), parameters=dict(data.get("parameters") or {}),
                   summary=dict(data.get("summary") or {}), software_version=data.get("software_version", ""),
                   schema_version=int(data["schema_version"]))

    @classmethod
    def _from_legacy(cls, data, *, fps, source):
        params = dict(data.get("parameters") or {})
        prestretch = params.get("prestretch")
        if prestretch is None and isinstance(params.get("structure"), dict):  # a scene's resolved tables
            prestretch = params["structure"].get("prestretch")
        structure = Structure(int(data["width"]), int(data["length"]), float(prestretch or DEFAULT_PRESTRETCH))
        units = str(data.get("units") or "px")
        origin = str(data.get("source") or "")
        simulated = units == "model" or origin.startswith("simulation")
        time_unit = data.get("time_unit") or ("model" if simulated else "s")
        summary = dict(data.get("summary") or {})
        for key in ("first_frame_positions", "spacing_px", "lattice_angle_deg", "truncated_at"):
            if data.get(key) is not None:
                summary[key] = data[key]
        return cls(structure=structure, fps=float(data.get("fps") or fps or 0.0),
                   units="model" if units == "model" else "px", time_unit="model" if time_unit == "model" else "s",
                   source=origin or source, producer="hexbug simulate" if simulated else "",
                   camera=Camera(px_per_la=data.get("px_per_la")), reference_positions=data.get("reference_positions"),
                   parameters=params, summary=summary, software_version=str(data.get("software_version", "")),
                   schema_version=0)
