"""The tracks table: read, build, validate and write (Parquet or CSV, by file extension).

One row per (frame, node) with columns ``frame`` (int), ``time`` (s, or model time units),
``node`` (int, row-major ``row * L + col``), ``row``, ``col``, ``x``, ``y`` (pixels, image
convention, or model lengths) and ``theta`` (polarity angle ``atan2(dy, dx)`` in the same frame,
radians, wrapped to (-pi, pi]). A node not seen in a frame keeps its row with NaN ``x``, ``y``,
``theta``. Optional per-row quality columns (:data:`QUALITY_COLUMNS`), the optional floor
coordinates of a tilted camera (:data:`FLOOR_COLUMNS`, :func:`hexbug_tracking.floor.floor_coordinates`)
and any other extra columns are kept.

A table is validated once, where it enters the suite: when it is read (:func:`read_tracks`), built
from arrays (:func:`tracks_from_arrays`: the tracker, the simulator, the scene truth and the fit's
replicas all use it) or handed in from outside (:func:`validate_tracks`). A validated table carries
its :class:`~hexbug_tracking.io.metadata.Metadata` in ``table.attrs["metadata"]``; functions
downstream take it from there (:func:`tracks_metadata`) and do not check the table again
(:func:`as_tracks` validates only a table that carries no metadata yet). See docs/architecture.md.

On disk the metadata is JSON: Parquet key-value metadata (key ``hexbug``), or a
``<name>.csv.json`` sidecar for CSV.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import LatticeError, TracksFileError
from .files import atomic_write
from .metadata import Metadata, Structure

__all__ = ["COLUMNS", "QUALITY_COLUMNS", "FLOOR_COLUMNS", "read_tracks", "write_tracks", "validate_tracks",
           "as_tracks", "tracks_from_arrays", "tracks_metadata", "sampling_interval", "tracks_format", "sidecar_path",
           "wrap_angle"]

#: Required columns, in order.
COLUMNS = ("frame", "time", "node", "row", "col", "x", "y", "theta")
#: Optional per-row quality columns: localization error of the ring centre (px), of the polarity
#: (rad), and the fraction of the ring edge the measurement used.
QUALITY_COLUMNS = ("sigma_xy", "sigma_theta", "edge_fraction")
#: Optional floor coordinates: the ring centre on the floor plane (units of the metadata's
#: ``camera.calibration["floor"]["units"]``: lattice spacings or cm) and the polarity angle in that plane
#: (radians, (-pi, pi]); when present, the analysis and the fit use them (:mod:`hexbug_tracking.arrays`).
FLOOR_COLUMNS = ("x_floor", "y_floor", "theta_floor")
_INT_COLUMNS = ("frame", "node", "row", "col")
_FLOAT_COLUMNS = ("time", "x", "y", "theta")
_PARQUET_KEY = b"hexbug"
#: Key of the :class:`Metadata` in ``DataFrame.attrs``.
ATTRS_KEY = "metadata"


def sidecar_path(path: str | os.PathLike) -> Path:
    """The JSON sidecar that holds the metadata of a CSV tracks file.

    Examples
    --------
    >>> sidecar_path("run/tracks.csv").name
    'tracks.csv.json'
    """
    path = Path(path)
    return path.with_name(path.name + ".json")


def tracks_format(path: str | os.PathLike) -> str:
    """``"parquet"`` or ``"csv"`` from the file extension of a tracks file.

    Raises
    ------
    TracksFileError
        Any other extension.

    Examples
    --------
    >>> tracks_format("out/tracks.parquet"), tracks_format("tracks.CSV")
    ('parquet', 'csv')
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in (".parquet", ".pq"):
        return "parquet"
    if suffix == ".csv":
        return "csv"
    raise TracksFileError(f"{path}: unknown tracks format {suffix!r}; use .parquet or .csv")


def tracks_metadata(table: pd.DataFrame) -> Metadata:
    """The :class:`Metadata` of a validated tracks table.

    Raises
    ------
    TracksFileError
        When the table carries none (it was not read, built or validated by the suite).

    Examples
    --------
    >>> import numpy as np
    >>> from hexbug_tracking.io.metadata import Metadata, Structure
    >>> table = tracks_from_arrays(np.zeros((3, 2, 2)), np.zeros((3, 2)), Metadata(Structure(1, 2), fps=10.0))
    >>> tracks_metadata(table).structure.length
    2
    """
    meta = table.attrs.get(ATTRS_KEY) if isinstance(table, pd.DataFrame) else None
    if not isinstance(meta, Metadata):
        raise TracksFileError("this table carries no tracks metadata: read it with read_tracks, build it with "
                              "tracks_from_arrays, or check it with validate_tracks")
    return meta


def as_tracks(table: pd.DataFrame) -> pd.DataFrame:
    """``table`` itself when it is a validated tracks table, else :func:`validate_tracks` of it.

    What every function that takes a tracks table calls first: a table read, built or validated by
    the suite is not checked again; one made by hand (e.g. in a notebook) is checked once here.
    """
    if isinstance(table, pd.DataFrame) and isinstance(table.attrs.get(ATTRS_KEY), Metadata):
        return table
    return validate_tracks(table)


def write_tracks(table: pd.DataFrame, path: str | os.PathLike, metadata: Metadata | None = None) -> Path:
    """Write a tracks table atomically, with its metadata.

    Parameters
    ----------
    table : DataFrame
        A tracks table (extra columns, e.g. ``visible``, are kept); one without metadata is
        validated first.
    path : path
        ``.parquet`` or ``.csv``; the CSV's metadata goes to ``<path>.json``.
    metadata : Metadata, optional
        Replaces the table's own.

    Returns
    -------
    Path

    Examples
    --------
    >>> import tempfile, pathlib, numpy as np
    >>> from hexbug_tracking.io.metadata import Metadata, Structure
    >>> table = tracks_from_arrays(np.zeros((3, 2, 2)), np.zeros((3, 2)), Metadata(Structure(1, 2), fps=10.0))
    >>> path = write_tracks(table, pathlib.Path(tempfile.mkdtemp()) / "t.parquet")
    >>> len(read_tracks(path))
    6
    """
    path = Path(path)
    fmt = tracks_format(path)
    if metadata is not None:
        table = validate_tracks(table, metadata=metadata)
    table = as_tracks(table)
    meta = tracks_metadata(table).to_dict()
    out = table.reset_index(drop=True)
    out.attrs = {}
    if fmt == "parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        arrow = pa.Table.from_pandas(out, preserve_index=False)
        arrow = arrow.replace_schema_metadata({**(arrow.schema.metadata or {}), _PARQUET_KEY: json.dumps(meta)})
        atomic_write(path, lambda tmp: pq.write_table(arrow, tmp))
    else:
        atomic_write(path, lambda tmp: out.to_csv(tmp, index=False, float_format="%.10g"))
        atomic_write(sidecar_path(path), lambda tmp: Path(tmp).write_text(json.dumps(meta, indent=1)))
    return path


def read_tracks(path: str | os.PathLike, *, width: int | None = None, length: int | None = None,
                prestretch: float | None = None) -> pd.DataFrame:
    """Read and validate a tracks table; its :class:`Metadata` lands in ``table.attrs["metadata"]``.

    Parameters
    ----------
    path : path
        ``.parquet`` or ``.csv`` (a plain CSV with the tracks columns and no sidecar is valid: W and
        L then come from the largest ``row`` and ``col``, the frame rate from ``time``).
    width, length : int, optional
        W and L of the ladder; override the file's metadata.
    prestretch : float, optional
        Overrides the prestretch the file's metadata names.

    Returns
    -------
    DataFrame
        Sorted by (frame, node).

    Examples
    --------
    >>> from hexbug_tracking.io.bundled import sample_data_dir
    >>> table = read_tracks(sample_data_dir() / "sample_scene" / "truth.parquet")
    >>> meta = tracks_metadata(table)
    >>> meta.structure.width, meta.structure.length, meta.fps
    (2, 12, 30.0)
    """
    path = Path(path)
    fmt = tracks_format(path)
    if not path.exists():
        raise TracksFileError(f"{path}: no such tracks file")
    raw: dict = {}
    try:
        if fmt == "parquet":
            import pyarrow.parquet as pq

            arrow = pq.read_table(path)
            stored = (arrow.schema.metadata or {}).get(_PARQUET_KEY)
            raw = json.loads(stored) if stored else {}
            table = arrow.to_pandas()
        else:
            table = pd.read_csv(path)
            side = sidecar_path(path)
            if side.exists():
                raw = json.loads(side.read_text())
    except (OSError, ValueError, json.JSONDecodeError) as exc:
        raise TracksFileError(f"{path}: cannot be read as a {fmt} tracks table ({type(exc).__name__}: {exc})") from None
    except Exception as exc:  # pyarrow raises its own exception types for corrupt files
        if type(exc).__module__.startswith("pyarrow"):
            raise TracksFileError(f"{path}: not a readable Parquet file ({exc})") from None
        raise
    table.attrs = {}
    return validate_tracks(table, stored=raw, width=width, length=length, prestretch=prestretch, source=str(path))


def _metadata_from(table, stored: dict, source: str) -> Metadata:
    """The metadata a file stored (any schema), with W and L from the rows and the frame rate from
    ``time`` where it says nothing."""
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in stored.items()}
    st = data.setdefault("structure", {}) if "schema_version" in data else data
    if st.get("width") is None:
        st["width"] = int(table["row"].max()) + 1
    if st.get("length") is None:
        st["length"] = int(table["col"].max()) + 1
    fps = None if data.get("fps") else 1.0 / sampling_interval(table, source=source)
    meta = Metadata.from_dict(data, fps=fps, source=source)
    return meta if stored else meta.replace(producer="table")


def validate_tracks(table: pd.DataFrame, *, metadata: Metadata | None = None, stored: dict | None = None,
                    width: int | None = None, length: int | None = None, prestretch: float | None = None,
                    source: str = "tracks table") -> pd.DataFrame:
    """Check a tracks table against the contract; return it with canonical dtypes, sorted, with metadata.

    Parameters
    ----------
    table : DataFrame
    metadata : Metadata, optional
        The metadata to attach (default: the table's own, or what ``stored`` or its legacy
        ``attrs`` say; W and L from the largest row and col, the frame rate from ``time``).
    stored : dict, optional
        Metadata as a file stores it (:meth:`Metadata.to_dict` or an older flat dictionary).
    width, length, prestretch : optional
        Override the metadata (the command line's ``--width``, ``--length``, ``--prestretch``).
    source : str
        Names the table in error messages.

    Raises
    ------
    TracksFileError
        One specific message per problem: missing columns, a non-numeric or non-integer column,
        duplicate (frame, node) rows, a node outside the W x L lattice, a row/col that disagrees
        with ``node``, an infinite value, an angle not in radians.
    LatticeError
        A node of the W x L lattice with no row at all.

    Examples
    --------
    >>> import pandas as pd
    >>> plain = pd.DataFrame({"frame": [0, 0, 1, 1], "time": [0.0, 0.0, 0.5, 0.5], "node": [0, 1, 0, 1],
    ...                       "row": 0, "col": [0, 1, 0, 1], "x": 0.0, "y": 0.0, "theta": 0.0})
    >>> meta = tracks_metadata(validate_tracks(plain))
    >>> meta.structure.width, meta.structure.length, meta.fps
    (1, 2, 2.0)
    """
    if not isinstance(table, pd.DataFrame):
        raise TracksFileError(f"{source}: expected a pandas DataFrame, got {type(table).__name__}")
    missing = [c for c in COLUMNS if c not in table.columns]
    if missing:
        raise TracksFileError(f"{source}: missing column(s) {', '.join(missing)}; a tracks table needs {', '.join(COLUMNS)}")
    if len(table) == 0:
        raise TracksFileError(f"{source}: the tracks table has no rows")
    out = table.copy()
    out.attrs = {}
    for col in _INT_COLUMNS:
        values = pd.to_numeric(out[col], errors="coerce")
        if values.isna().any():
            raise TracksFileError(f"{source}: column {col!r} must hold integers, found missing or non-numeric values")
        if not np.all(np.mod(values.to_numpy(float), 1) == 0):
            raise TracksFileError(f"{source}: column {col!r} must hold integers, found fractional values")
        out[col] = values.astype(np.int64)
    for col in _FLOAT_COLUMNS + tuple(c for c in QUALITY_COLUMNS + FLOOR_COLUMNS if c in out.columns):
        values = pd.to_numeric(out[col], errors="coerce")
        if (values.isna() & out[col].notna()).any():
            raise TracksFileError(f"{source}: column {col!r} must be numeric, found text such as {out[col][values.isna() & out[col].notna()].iloc[0]!r}")
        out[col] = values.astype(float)
    if out["time"].isna().any():
        raise TracksFileError(f"{source}: column 'time' has missing values; every row needs its time")
    for col in _FLOAT_COLUMNS:
        if np.isinf(out[col]).any():
            raise TracksFileError(f"{source}: column {col!r} has infinite values; use NaN for a node not seen")
    dup = out.duplicated(["frame", "node"])
    if dup.any():
        first = out.loc[dup, ["frame", "node"]].iloc[0]
        raise TracksFileError(f"{source}: {int(dup.sum())} duplicate (frame, node) rows, e.g. frame {first['frame']}, node {first['node']}")
    if (out[["frame", "node", "row", "col"]] < 0).any().any():
        raise TracksFileError(f"{source}: frame, node, row and col must be >= 0")
    if metadata is None:
        own = table.attrs.get(ATTRS_KEY)
        if stored is None:
            stored = own.to_dict() if isinstance(own, Metadata) else {k: v for k, v in table.attrs.items() if k != ATTRS_KEY}
        metadata = _metadata_from(out, stored, source)
    if width is not None or length is not None or prestretch is not None:
        st = metadata.structure
        if st.network_data is not None:
            raise LatticeError(f"{source}: --width, --length and --prestretch describe the ideal ladder only; this table "
                               f"names its network ({st.name}): give the network instead (e.g. --structure FILE)")
        metadata = metadata.replace(structure=Structure(st.width if width is None else int(width),
                                                        st.length if length is None else int(length),
                                                        st.prestretch if prestretch is None else float(prestretch)))
    width_, length_ = metadata.structure.width, metadata.structure.length
    bad = (out["row"] >= width_) | (out["col"] >= length_)
    if bad.any():
        r = out.loc[bad].iloc[0]
        raise TracksFileError(f"{source}: node {r['node']} at (row {r['row']}, col {r['col']}) lies outside the "
                              f"{width_} x {length_} lattice; check --width/--length")
    if np.any(out["node"] != out["row"] * length_ + out["col"]):
        r = out.loc[out["node"] != out["row"] * length_ + out["col"]].iloc[0]
        raise TracksFileError(f"{source}: node {r['node']} does not equal row * L + col = {r['row']} * {length_} + "
                              f"{r['col']}")
    present = np.unique(out["node"].to_numpy())
    if len(present) != width_ * length_:
        absent = sorted(set(range(width_ * length_)) - set(present.tolist()))
        raise LatticeError(f"{source}: the tracks hold {len(present)} of the {width_ * length_} nodes of a {width_} x "
                           f"{length_} ladder (no row at all for node {absent[0]}); check --width/--length")
    theta = out["theta"].to_numpy()
    if np.any(np.abs(theta[np.isfinite(theta)]) > np.pi + 1e-9):
        raise TracksFileError(f"{source}: theta must be an angle in radians in (-pi, pi]")
    out = out.sort_values(["frame", "node"], kind="stable").reset_index(drop=True)
    out.attrs = {ATTRS_KEY: metadata}
    return out


def wrap_angle(theta):
    """Angles wrapped to (-pi, pi] (NaN stays NaN).

    Examples
    --------
    >>> float(wrap_angle(3 * np.pi / 2)), float(wrap_angle(-np.pi)), float(wrap_angle(0.5))
    (-1.5707963267948966, 3.141592653589793, 0.5)
    """
    theta = np.asarray(theta, dtype=float)
    wrapped = theta - (2 * np.pi) * np.round(theta / (2 * np.pi))  # angles inside stay exactly as they are
    with np.errstate(invalid="ignore"):
        return np.where(wrapped <= -np.pi, wrapped + 2 * np.pi, wrapped)


def tracks_from_arrays(positions, theta, metadata: Metadata, *, frames=None, time=None,
                       columns: dict | None = None) -> pd.DataFrame:
    """The tracks table of (T, N) arrays: the one builder of the tracker, simulator, scenes and replicas.

    Parameters
    ----------
    positions : (T, N, 2) float array
        Node positions ``x``, ``y`` in the units ``metadata.units``; NaN where a node was not seen.
    theta : (T, N) float array
        Polarity angles, radians (wrapped to (-pi, pi] here); NaN where not seen.
    metadata : Metadata
        N must be ``metadata.structure.n_nodes``.
    frames : (T,) int array, optional
        Frame numbers (default ``0 .. T-1``).
    time : (T,) float array, optional
        Time of each frame (default ``frames / metadata.fps``).
    columns : dict of str -> (T, N) or (T,) array, optional
        Extra per-row (or per-frame) columns, e.g. ``visible`` or the quality columns.

    Returns
    -------
    DataFrame
        Validated: sorted by (frame, node), ``attrs["metadata"]`` is ``metadata``.

    Raises
    ------
    TracksFileError
        Shapes that do not match, an infinite value.

    Examples
    --------
    >>> import numpy as np
    >>> from hexbug_tracking.io.metadata import Metadata, Structure
    >>> table = tracks_from_arrays(np.zeros((2, 3, 2)), np.full((2, 3), np.pi), Metadata(Structure(1, 3), fps=5.0))
    >>> table[["frame", "time", "node", "col"]].iloc[4].tolist()
    [1.0, 0.2, 1.0, 1.0]
    """
    positions = np.asarray(positions, dtype=float)
    theta = np.asarray(theta, dtype=float)
    n = metadata.structure.n_nodes
    if positions.ndim != 3 or positions.shape[1:] != (n, 2) or theta.shape != positions.shape[:2]:
        raise TracksFileError(f"positions {positions.shape} and theta {theta.shape} do not make (T, N, 2) and (T, N) "
                              f"arrays for the {metadata.structure.width} x {metadata.structure.length} ladder "
                              f"(N = {n})")
    if np.isinf(positions).any() or np.isinf(theta).any():
        raise TracksFileError("positions and theta must be finite (NaN where a node was not seen)")
    t_len = len(theta)
    frames = np.arange(t_len) if frames is None else np.asarray(frames, dtype=np.int64)
    time = frames / metadata.fps if time is None else np.asarray(time, dtype=float)
    if frames.shape != (t_len,) or time.shape != (t_len,) or (t_len > 1 and np.any(np.diff(frames) <= 0)):
        raise TracksFileError(f"frames and time must be increasing (T,) = ({t_len},) arrays")
    node = np.tile(np.arange(n), t_len)
    data = {"frame": np.repeat(frames, n), "time": np.repeat(time, n), "node": node,
            "row": node // metadata.structure.length, "col": node % metadata.structure.length,
            "x": positions[..., 0].ravel(), "y": positions[..., 1].ravel(), "theta": wrap_angle(theta).ravel()}
    for name, values in (columns or {}).items():
        values = np.asarray(values)
        data[name] = np.repeat(values, n) if values.shape == (t_len,) else values.reshape(t_len * n)
    table = pd.DataFrame(data)
    table.attrs = {ATTRS_KEY: metadata}
    return table


def sampling_interval(table: pd.DataFrame, *, source: str = "tracks table") -> float:
    """Sampling interval (time units per frame) from the ``time`` column: median step of frame times.

    Raises
    ------
    TracksFileError
        A single frame, or times that do not increase with the frame number.

    Examples
    --------
    >>> import pandas as pd
    >>> sampling_interval(pd.DataFrame({"frame": [0, 1, 3], "time": [0.0, 0.1, 0.3]}))
    0.1
    """
    times = table.groupby("frame")["time"].first().sort_index()
    if len(times) < 2:
        raise TracksFileError(f"{source}: a single frame has no sampling interval; give the frame rate")
    steps = np.diff(times.to_numpy()) / np.diff(times.index.to_numpy())
    dt = float(np.median(steps))
    if not dt > 0:
        raise TracksFileError(f"{source}: 'time' does not increase with 'frame'; cannot infer the frame rate")
    return dt
