"""Measurement side of the active-ladder suite: video -> tracks table -> observables.

The public functions are importable from here (``from hexbug_tracking import track_video``); they
are imported on first use, so that importing the package (and ``hexbug --help``) stays fast. The
layout, the data path and the contracts are in docs/architecture.md; this package never imports
:mod:`modelfit`.
"""

from __future__ import annotations

from .errors import (
    CameraError,
    HexbugError,
    LatticeError,
    ParameterError,
    SceneError,
    TracksFileError,
    UnstableTimeStepError,
    VideoError,
)
from .lazy import lazy_exports

__version__ = "0.1.0"

#: Public name -> module that defines it (imported on first access).
_API = {
    # structure and normal modes
    "SpringNetwork": "lattice", "Ladder": "lattice", "NormalModes": "lattice", "FloppyModeWarning": "lattice",
    "dynamical_matrix": "lattice", "normal_modes": "lattice", "DEFAULT_PRESTRETCH": "lattice",
    "with_bending": "lattice", "relax": "lattice", "dynamical_matrix_terms": "lattice",
    "TriangularLattice": "networks", "Chain": "networks", "build_network": "networks",
    "read_network": "io.network", "write_network": "io.network", "assign_sites": "sites",
    # the tracks table and its metadata
    "read_tracks": "io.tracks", "write_tracks": "io.tracks", "validate_tracks": "io.tracks",
    "tracks_from_arrays": "io.tracks", "tracks_metadata": "io.tracks",
    "Metadata": "io.metadata", "Structure": "io.metadata", "Camera": "io.metadata",
    "open_source": "io.video", "sample_data_dir": "io.bundled",
    # video -> tracks
    "track_video": "track", "annotate_video": "annotate",
    # camera geometry: the lens, its calibration, floor coordinates of a tilted camera
    "CameraModel": "camera", "read_camera": "camera", "write_camera": "camera", "undistort_points": "camera",
    "distort_points": "camera", "calibrate_camera": "calibration", "floor_coordinates": "floor",
    # tracks -> observables
    "tracks_to_arrays": "arrays", "TrackArrays": "arrays", "lattice_frame": "geometry",
    "LatticeFrame": "geometry", "polarizations": "observables", "mode_projections": "observables",
    "welch_psd": "spectrum", "find_peak": "spectrum", "classify_regime": "regime",
    "analyze_tracks": "analysis", "Analysis": "analysis", "write_analysis": "analysis",
    "format_analysis": "analysis",
    "plot_polarizations": "plots", "plot_mode_projections": "plots", "plot_psd": "plots",
    "plot_mode_shapes": "plots", "plot_analysis": "plots",
}

__all__ = ["CameraError", "HexbugError", "LatticeError", "ParameterError", "SceneError", "TracksFileError",
           "UnstableTimeStepError", "VideoError", "__version__", *_API]


__getattr__, __dir__ = lazy_exports(__name__, _API, globals())
