"""Output files: written atomically, and JSON written without NaN.

Every file the suite writes goes through :func:`atomic_write` (a temporary file next to the
target, renamed onto it only when the write succeeded), so a failed run never leaves a half-written
result behind. :func:`to_json` turns numpy scalars and arrays into plain Python and non-finite
floats into ``None`` (JSON ``null``): no file of the suite holds a NaN.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["atomic_write", "to_json", "write_json"]


def atomic_write(path: str | os.PathLike, write) -> None:
    """Call ``write(tmp_path)`` and move the result onto ``path`` only if it succeeds.

    A failed write leaves neither a partial file nor a stale temporary behind.

    Parameters
    ----------
    path : path
        The file to (over)write; its folder is created.
    write : callable
        ``write(tmp_path)`` writes the whole file at ``tmp_path``.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> target = pathlib.Path(tempfile.mkdtemp()) / "note.txt"
    >>> atomic_write(target, lambda tmp: pathlib.Path(tmp).write_text("done"))
    >>> target.read_text()
    'done'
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


def to_json(obj):
    """``obj`` as plain JSON data: numpy scalars and arrays to Python, NaN and infinities to None.

    Examples
    --------
    >>> import numpy as np
    >>> to_json({"a": np.float64(1.5), "b": [np.nan, 2], "c": np.arange(2)})
    {'a': 1.5, 'b': [None, 2], 'c': [0, 1]}
    """
    if isinstance(obj, dict):
        return {str(k): to_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_json(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_json(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        value = float(obj)
        return value if math.isfinite(value) else None
    return obj


def write_json(path: str | os.PathLike, data, *, indent: int = 1) -> Path:
    """Write ``to_json(data)`` to ``path`` atomically (no NaN in the file); returns the path.

    Examples
    --------
    >>> import tempfile, pathlib, json
    >>> target = pathlib.Path(tempfile.mkdtemp()) / "x.json"
    >>> json.loads(write_json(target, {"x": float("nan")}).read_text())
    {'x': None}
    """
    path = Path(path)
    text = json.dumps(to_json(data), indent=indent, allow_nan=False)
    atomic_write(path, lambda tmp: Path(tmp).write_text(text + "\n"))
    return path
