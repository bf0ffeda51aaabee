"""Measurement side of the active-ladder suite: video -> tracks -> observables.

Never imports :mod:`modelfit` (see DESIGN.md).
"""

from .errors import HexbugError, LatticeError, ParameterError, TracksFileError
from .lattice import FloppyModeWarning, Ladder, NormalModes, SpringNetwork, dynamical_matrix, normal_modes

__version__ = "0.1.0"

__all__ = [
    "HexbugError", "LatticeError", "ParameterError", "TracksFileError",
    "FloppyModeWarning", "Ladder", "NormalModes", "SpringNetwork", "dynamical_matrix", "normal_modes",
    "__version__",
]
