"""Exceptions of the suite.

Every error a user can cause (a bad file, a lattice that does not match, a non-physical
parameter, an unstable time step) is a subclass of :class:`HexbugError`. Its message is one
line that says what is wrong and what to do; the ``hexbug`` command prints it without a
traceback and exits with status 2.
"""

__all__ = [
    "HexbugError",
    "TracksFileError",
    "LatticeError",
    "ParameterError",
    "UnstableTimeStepError",
    "VideoError",
    "SceneError",
    "CameraError",
]


class HexbugError(Exception):
    """Base class of every user-facing error of the suite."""


class TracksFileError(HexbugError):
    """A tracks table is missing, unreadable or violates the tracks-table contract."""


class LatticeError(HexbugError):
    """A lattice description is inconsistent, or does not match the data."""


class ParameterError(HexbugError, ValueError):
    """A parameter is out of its physical or allowed range."""


class UnstableTimeStepError(ParameterError):
    """An explicit integrator was asked for a time step beyond its stability bound."""


class VideoError(HexbugError):
    """A video or image folder cannot be read or does not hold what was expected."""


class SceneError(HexbugError):
    """A scene file has an unknown key, a wrong type or a non-physical value."""


class CameraError(HexbugError):
    """A camera file (``camera.json``) or a set of calibration images is missing, unreadable or inconsistent."""
