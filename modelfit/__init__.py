"""Model side of the active-ladder suite: simulator, theory, fits, scenes, sweeps."""

__all__: list[str] = []
