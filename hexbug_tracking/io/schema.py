"""Keys of the suite's configuration files (scenes, their effects, network files): type, default, range.

A :class:`Key` describes one key; :meth:`Key.check` returns the value in its canonical type or
raises ``ValueError`` with a one-line message naming the key and what is allowed. The file readers
prefix the file name and raise their own error class (e.g. :class:`~hexbug_tracking.errors.SceneError`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["Key", "read_config", "toml_value"]

_NAMES = {float: "a number", int: "an integer", str: "a string", bool: "true or false"}


@dataclass(frozen=True)
class Key:
    """One key of a configuration table.

    Attributes
    ----------
    kind : type or str
        ``float``, ``int``, ``str``, ``bool``, ``list`` (of numbers), ``"pair"`` (two numbers),
        ``"colour"`` ([R, G, B], integers 0..255), ``"colours"`` (a list of colours) or ``"table"``.
    default : object
        Value when the key is not given (``None``: derived from other keys).
    lo, hi : float, optional
        Allowed range of a number (``lo`` excluded when ``lo_open``).
    choices : tuple
        Allowed values, when only some are.
    doc : str
        What the key means.

    Examples
    --------
    >>> Key(float, 1.0, 0, 10).check(3, "[camera] fps")
    3.0
    >>> Key(int, 2, 1, 50).check(0, "[structure] width")
    Traceback (most recent call last):
    ...
    ValueError: [structure] width = 0 is out of range; it must be an integer >= 1 and <= 50
    """

    kind: object
    default: object
    lo: float | None = None
    hi: float | None = None
    choices: tuple = ()
    lo_open: bool = False
    doc: str = ""

    def describe(self) -> str:
        """What the key accepts, in words."""
        if self.choices:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        special = {list: "a list of numbers", "pair": "a list of two numbers",
                   "colour": "an [R, G, B] list of integers 0..255",
                   "colours": "a list of [R, G, B] lists of integers 0..255", "table": "a table"}
        if self.kind in special:
            return special[self.kind]
        lo = "" if self.lo is None else (f"> {self.lo}" if self.lo_open else f">= {self.lo}")
        hi = "" if self.hi is None else f"<= {self.hi}"
        rng = " and ".join(s for s in (lo, hi) if s)
        return _NAMES[self.kind] + (f" {rng}" if rng else "")

    def check(self, value, label: str):
        """``value`` in the key's canonical type; ``ValueError`` naming ``label`` when it is not allowed."""
        if self.kind == "table":
            if not isinstance(value, dict):
                raise ValueError(f"{label} must be {self.describe()}, got {type(value).__name__}")
            return dict(value)
        if self.kind == "colours":
            if not isinstance(value, list):
                raise ValueError(f"{label} must be {self.describe()}, got {value!r}")
            return [Key("colour", None).check(v, f"{label}[{i}]") for i, v in enumerate(value)]
        if self.kind in (list, "pair", "colour"):
            size = {list: None, "pair": 2, "colour": 3}[self.kind]
            if (not isinstance(value, list) or (size is not None and len(value) != size)
                    or not all(_is_number(v) for v in value)):
                raise ValueError(f"{label} must be {self.describe()}, got {value!r}")
            if self.kind == "colour":
                if not all(float(v).is_integer() and 0 <= v <= 255 for v in value):
                    raise ValueError(f"{label} must be {self.describe()}, got {value!r}")
                return [int(v) for v in value]
            if self.kind == "pair" and not all(math.isfinite(v) for v in value):
                raise ValueError(f"{label} must be finite, got {value!r}")
            return [float(v) for v in value]
        return self._check_scalar(value, label)

    def _check_scalar(self, value, label):
        kind = self.kind
        if kind is bool:
            ok = isinstance(value, bool)
        elif kind is int:
            ok = isinstance(value, int) and not isinstance(value, bool)
        elif kind is float:
            ok = _is_number(value)
        else:
            ok = isinstance(value, str)
        if not ok:
            raise ValueError(f"{label} must be {self.describe()}, got {type(value).__name__} {value!r}")
        if kind is float:
            value = float(value)
            if not math.isfinite(value):
                raise ValueError(f"{label} must be finite, got {value}")
        if self.choices and value not in self.choices:
            raise ValueError(f"{label} = {value!r} is not allowed; use {self.describe()}")
        if kind in (int, float):
            bad = ((self.lo is not None and (value <= self.lo if self.lo_open else value < self.lo))
                   or (self.hi is not None and value > self.hi))
            if bad:
                raise ValueError(f"{label} = {value} is out of range; it must be {self.describe()}")
        return value


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def read_config(path, error, what: str) -> dict:
    """The tables of a configuration file (TOML, or JSON by its suffix); ``error(message)`` when it is
    missing or unreadable (one line naming the file).

    Examples
    --------
    >>> import pathlib, tempfile
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "a.toml"
    >>> _ = path.write_text("[structure]\\nwidth = 3\\n")
    >>> read_config(path, ValueError, "scene")
    {'structure': {'width': 3}}
    """
    import json
    import tomllib
    from pathlib import Path

    path = Path(path)
    if not path.is_file():
        raise error(f"{path}: no such {what} file")
    try:
        text = path.read_text()
        return json.loads(text) if path.suffix.lower() == ".json" else tomllib.loads(text)
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        raise error(f"{path}: not a valid {what} file ({type(exc).__name__}: {exc})") from None


def toml_value(v) -> str:
    """A value as TOML writes it (booleans, numbers, strings, arrays, inline tables), for the writers of
    the files :func:`read_config` reads.

    Examples
    --------
    >>> toml_value({"type": "blur", "on": True, "sizes": [1, 2.5]})
    '{"type" = "blur", "on" = true, "sizes" = [1, 2.5]}'
    """
    import json

    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")
