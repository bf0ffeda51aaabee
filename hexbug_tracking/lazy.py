"""Public names of a package imported on first use (the package roots' API, docs/architecture.md)."""

from __future__ import annotations

import importlib

__all__ = ["lazy_exports"]


def lazy_exports(package: str, api: dict[str, str], namespace: dict):
    """The module ``__getattr__`` and ``__dir__`` of a package whose public names load lazily.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    api : dict of str -> str
        Public name -> module (relative to the package) that defines it.
    namespace : dict
        The package's ``globals()``; a name, once loaded, is stored there.

    Examples
    --------
    >>> getattr_, dir_ = lazy_exports("hexbug_tracking", {"normal_modes": "lattice"}, {})
    >>> getattr_("normal_modes").__name__, dir_()
    ('normal_modes', ['normal_modes'])
    """
    def __getattr__(name):
        if name in api:
            value = getattr(importlib.import_module(f"{package}.{api[name]}"), name)
            namespace[name] = value
            return value
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__():
        return sorted(set(namespace) | set(api))

    return __getattr__, __dir__
