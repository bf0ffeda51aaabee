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
#: Length units of ``x``, ``y``: pixels of a video (or a rendered simulation), or model lengths l_a.
LENGTH_UNITS = ("px", "model")
#: Units of ``time``: seconds of a video, or model time gamma/k of a simulation.
TIME_UNITS = ("s", "model")
#: Producers whose records are the motion itself when their exposure is 0 (no codec, no pixels
#: between the motion and the numbers): the simulator, a scene's ground truth, the fit's replicas.
EXACT_PRODUCERS = ("hexbug simulate", "hexbug scene", "replica")


@dataclass(frozen=True, eq=False)
class Structure:
    """What was filmed or simulated: a W x L ladder (rows x free columns) and its prestretch.

    Attributes
    ----------
    width, length : int
        W rows and L free columns; node ``row * L + col``.
    prestretch : float
        ``alpha = l_eq / l0`` of the longitudinal springs (:data:`~hexbug_tracking.lattice.DEFAULT_PRESTRETCH`
        when nobody said otherwise).

    Examples
    --------
    >>> st = Structure(3, 10, 1.5)
    >>> st.n_nodes, st.network().shape
    (30, (3, 10))
    """

    width: int
    length: int
    prestretch: float = DEFAULT_PRESTRETCH

    @property
    def n_nodes(self) -> int:
        """N = W * L."""
        return self.width * self.length

    def network(self, *, spacing: float = 1.0):
        """The spring network of this structure (:func:`~hexbug_tracking.lattice.Ladder`)."""
        from ..lattice import Ladder

        return Ladder(self.width, self.length, self.prestretch, spacing=spacing)

    def to_dict(self) -> dict:
        return {"width": self.width, "length": self.length, "prestretch": self.prestretch}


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
        Camera intrinsics and distortion (``hexbug calibrate``), when known.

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
    units : {"px", "model"}
        Length unit of ``x``, ``y`` (and of ``reference_positions``).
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
                              float(st.get("prestretch") or DEFAULT_PRESTRETCH))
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
