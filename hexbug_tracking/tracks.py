"""The tracks table: read, validate and write (Parquet or CSV, by file extension).

One row per (frame, node) with columns ``frame`` (int), ``time`` (s, or model time units),
``node`` (int, row-major ``row * L + col``), ``row``, ``col``, ``x``, ``y`` (pixels, image
convention, or model lengths) and ``theta`` (polarity angle ``atan2(dy, dx)`` in the same frame,
radians, wrapped to (-pi, pi]). A node not seen in a frame keeps its row with NaN ``x``, ``y``,
``theta``.

Metadata travels with the file: Parquet key-value metadata (key ``hexbug``), or a
``<name>.csv.json`` sidecar for CSV. It is a JSON dict; the keys the suite uses are listed in
:data:`METADATA_KEYS`. In memory the metadata is the DataFrame's ``attrs`` dict.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from .errors import TracksFileError

__all__ = ["COLUMNS", "METADATA_KEYS", "read_tracks", "write_tracks", "validate_tracks", "tracks_shape",
           "sampling_interval", "atomic_write", "sidecar_path"]

#: Required columns, in order.
COLUMNS = ("frame", "time", "node", "row", "col", "x", "y", "theta")
_INT_COLUMNS = ("frame", "node", "row", "col")
_FLOAT_COLUMNS = ("time", "x", "y", "theta")

#: Metadata keys the suite reads (all optional): ``fps`` (frames per time unit), ``width``,
#: ``length`` (W, L), ``units`` ("px" and seconds for videos, "model" for simulations),
#: ``time_unit`` ("s" for videos, "model" for simulations: gamma/k),
#: ``source``, ``parameters`` (dict), ``software_version``, ``reference_positions`` (N x 2 list,
#: in the units of x, y; exact for simulations), ``px_per_la`` (camera scale of a rendered scene).
METADATA_KEYS = ("fps", "width", "length", "units", "time_unit", "source", "parameters", "software_version",
                 "reference_positions", "px_per_la")
_PARQUET_KEY = b"hexbug"


def sidecar_path(path: str | os.PathLike) -> Path:
    """The JSON sidecar that holds the metadata of a CSV tracks file."""
    path = Path(path)
    return path.with_name(path.name + ".json")


def _format(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix in (".parquet", ".pq"):
        return "parquet"
    if suffix == ".csv":
        return "csv"
    raise TracksFileError(f"{path}: unknown tracks format {suffix!r}; use .parquet or .csv")


def atomic_write(path: str | os.PathLike, write) -> None:
    """Call ``write(tmp_path)`` and move the result onto ``path`` only if it succeeds.

    A failed write leaves neither a partial file nor a stale temporary behind.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600 files; outputs get the usual permissions
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def write_tracks(table: pd.DataFrame, path: str | os.PathLike, metadata: dict | None = None) -> Path:
    """Write a tracks table atomically, with its metadata.

    Parameters
    ----------
    table : DataFrame
        With at least the columns of :data:`COLUMNS` (extra columns, e.g. ``visible``, are kept).
    path : path
        ``.parquet`` or ``.csv``; the CSV's metadata goes to ``<path>.json``.
    metadata : dict, optional
        Merged over ``table.attrs``.

    Returns
    -------
    Path
    """
    path = Path(path)
    fmt = _format(path)
    meta = _jsonable({**table.attrs, **(metadata or {})})
    validate_tracks(table, width=meta.get("width"), length=meta.get("length"))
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


def read_tracks(path: str | os.PathLike, *, width: int | None = None, length: int | None = None) -> pd.DataFrame:
    """Read and validate a tracks table; its metadata lands in ``table.attrs``.

    Parameters
    ----------
    path : path
        ``.parquet`` or ``.csv`` (a plain CSV with the tracks columns and no sidecar is valid).
    width, length : int, optional
        W and L of the ladder; override the file's metadata. When neither says, they are taken from
        the largest ``row`` and ``col`` in the table.

    Returns
    -------
    DataFrame
        Sorted by (frame, node); ``attrs`` holds the metadata with ``width``, ``length`` and
        ``fps`` always filled in (``fps`` from the spacing of ``time`` when not stored).
    """
    path = Path(path)
    fmt = _format(path)
    if not path.exists():
        raise TracksFileError(f"{path}: no such tracks file")
    meta: dict = {}
    try:
        if fmt == "parquet":
            import pyarrow.parquet as pq

            arrow = pq.read_table(path)
            raw = (arrow.schema.metadata or {}).get(_PARQUET_KEY)
            meta = json.loads(raw) if raw else {}
            table = arrow.to_pandas()
        else:
            table = pd.read_csv(path)
            side = sidecar_path(path)
            if side.exists():
                meta = json.loads(side.read_text())
    except (OSError, ValueError, json.JSONDecodeError) as exc:
        raise TracksFileError(f"{path}: cannot be read as a {fmt} tracks table ({type(exc).__name__}: {exc})") from None
    except Exception as exc:  # pyarrow raises its own exception types for corrupt files
        if type(exc).__module__.startswith("pyarrow"):
            raise TracksFileError(f"{path}: not a readable Parquet file ({exc})") from None
        raise
    if width is not None:
        meta["width"] = int(width)
    if length is not None:
        meta["length"] = int(length)
    table = validate_tracks(table, width=meta.get("width"), length=meta.get("length"), source=str(path))
    width_, length_ = tracks_shape(table, meta)
    meta["width"], meta["length"] = width_, length_
    if not meta.get("fps"):
        meta["fps"] = 1.0 / sampling_interval(table, source=str(path))
    table.attrs = meta
    return table


def validate_tracks(table: pd.DataFrame, *, width: int | None = None, length: int | None = None,
                    source: str = "tracks table") -> pd.DataFrame:
    """Check a tracks table against the contract; return it with canonical dtypes, sorted.

    Raises
    ------
    TracksFileError
        One specific message per problem: missing columns, a non-numeric or non-integer column,
        duplicate (frame, node) rows, a node outside the W x L lattice, a row/col that disagrees
        with ``node``, an infinite value.
    """
    if not isinstance(table, pd.DataFrame):
        raise TracksFileError(f"{source}: expected a pandas DataFrame, got {type(table).__name__}")
    missing = [c for c in COLUMNS if c not in table.columns]
    if missing:
        raise TracksFileError(f"{source}: missing column(s) {', '.join(missing)}; a tracks table needs {', '.join(COLUMNS)}")
    if len(table) == 0:
        raise TracksFileError(f"{source}: the tracks table has no rows")
    out = table.copy()
    for col in _INT_COLUMNS:
        values = pd.to_numeric(out[col], errors="coerce")
        if values.isna().any():
            raise TracksFileError(f"{source}: column {col!r} must hold integers, found missing or non-numeric values")
        if not np.all(np.mod(values.to_numpy(float), 1) == 0):
            raise TracksFileError(f"{source}: column {col!r} must hold integers, found fractional values")
        out[col] = values.astype(np.int64)
    for col in _FLOAT_COLUMNS:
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
    if width is not None and length is not None:
        bad = (out["row"] >= width) | (out["col"] >= length)
        if bad.any():
            r = out.loc[bad].iloc[0]
            raise TracksFileError(f"{source}: node {r['node']} at (row {r['row']}, col {r['col']}) lies outside the "
                                  f"{width} x {length} lattice; check --width/--length")
    length_ = length if length is not None else int(out["col"].max()) + 1
    if np.any(out["node"] != out["row"] * length_ + out["col"]):
        r = out.loc[out["node"] != out["row"] * length_ + out["col"]].iloc[0]
        raise TracksFileError(f"{source}: node {r['node']} does not equal row * L + col = {r['row']} * {length_} + {r['col']}")
    theta = out["theta"].to_numpy()
    if np.any(np.abs(theta[np.isfinite(theta)]) > np.pi + 1e-9):
        raise TracksFileError(f"{source}: theta must be an angle in radians in (-pi, pi]")
    return out.sort_values(["frame", "node"], kind="stable").reset_index(drop=True)


def tracks_shape(table: pd.DataFrame, metadata: dict | None = None) -> tuple[int, int]:
    """(W, L) of the ladder: from the metadata when given, else from the largest row and col."""
    metadata = metadata if metadata is not None else table.attrs
    width = metadata.get("width") or int(table["row"].max()) + 1
    length = metadata.get("length") or int(table["col"].max()) + 1
    return int(width), int(length)


def sampling_interval(table: pd.DataFrame, *, source: str = "tracks table") -> float:
    """Sampling interval (time units per frame) from the ``time`` column: median step of frame times."""
    times = table.groupby("frame")["time"].first().sort_index()
    if len(times) < 2:
        raise TracksFileError(f"{source}: a single frame has no sampling interval; give the frame rate")
    steps = np.diff(times.to_numpy()) / np.diff(times.index.to_numpy())
    dt = float(np.median(steps))
    if not dt > 0:
        raise TracksFileError(f"{source}: 'time' does not increase with 'frame'; cannot infer the frame rate")
    return dt
