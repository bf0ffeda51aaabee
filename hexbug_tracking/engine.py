"""The one engine switch of the suite's hot loops: compiled (numba) kernel or plain numpy reference."""

from .errors import ParameterError

__all__ = ["ENGINES", "resolve_engine"]

#: Accepted values of every ``engine=`` argument.
ENGINES = ("auto", "numba", "numpy")


def resolve_engine(engine: str) -> str:
    """``"auto"`` -> ``"numba"`` (numba is a dependency); ``"numba"`` / ``"numpy"`` as asked.

    Raises
    ------
    ParameterError
        For any other name.
    """
    if engine not in ENGINES:
        raise ParameterError(f"engine must be one of {', '.join(map(repr, ENGINES))}, got {engine!r}")
    return "numba" if engine == "auto" else engine
