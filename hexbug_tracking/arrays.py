"""A tracks table as frame-by-node arrays: the input of the observables and of the fit.

:func:`tracks_to_arrays` puts a (validated) tracks table on the full grid of frames from its first to
its last: positions ``(T, N, 2)`` and polarities ``(T, N)``, NaN where a node was not seen or a frame
is absent, with the frame times and the table's metadata. A detection with a position but no
polarity (or the reverse) counts as not seen. The fit's replicas build the same :class:`TrackArrays`
straight from the simulator's arrays, so experiment and model go through the very same code after
this point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from .geometry import LatticeFrame, lattice_frame
from .io.metadata import Metadata
from .io.tracks import as_tracks, tracks_metadata

__all__ = ["TrackArrays", "tracks_to_arrays"]


@dataclass(frozen=True, eq=False)
class TrackArrays:
    """A tracks table on the full frame grid.

    Attributes
    ----------
    frames : (T,) int array
        Every frame number from the first to the last of the table.
    time : (T,) float array
        Time of each frame, units of ``metadata.time_unit`` (interpolated for absent frames).
    positions : (T, N, 2) float array
        ``x``, ``y`` in ``metadata.units``; NaN where not seen or absent.
    theta : (T, N) float array
        Polarity angles, radians, same frame as ``x``, ``y``; NaN where not seen or absent.
    present : (T,) bool array
        Whether the table has rows for that frame.
    metadata : Metadata

    Examples
    --------
    >>> from hexbug_tracking import read_tracks, sample_data_dir
    >>> arrays = tracks_to_arrays(read_tracks(sample_data_dir() / "sample_tracks.parquet"))
    >>> arrays.positions.shape, arrays.dt, round(arrays.lattice_frame().rotation_deg, 1)
    ((1000, 24, 2), 0.05, 4.0)
    """

    frames: np.ndarray
    time: np.ndarray
    positions: np.ndarray
    theta: np.ndarray
    present: np.ndarray
    metadata: Metadata

    @property
    def dt(self) -> float:
        """Frame interval, units of ``time`` (``1 / metadata.fps``)."""
        return self.metadata.frame_interval

    @property
    def n_nodes(self) -> int:
        return self.theta.shape[1]

    @property
    def seen(self) -> np.ndarray:
        """(T, N) bool: the node was measured in that frame."""
        return np.isfinite(self.theta)

    def lattice_frame(self) -> LatticeFrame:
        """The recording's lattice frame: fitted to the exact reference positions when the metadata
        has them, else to the per-node median positions (:func:`~hexbug_tracking.geometry.lattice_frame`)."""
        st = self.metadata.structure
        return lattice_frame(self.positions, (st.width, st.length), reference=self.metadata.reference_positions)


def tracks_to_arrays(table: pd.DataFrame) -> TrackArrays:
    """Reshape a tracks table into frame-indexed arrays on the full frame grid.

    Parameters
    ----------
    table : DataFrame
        A tracks table (validated here if it was not yet, see :func:`~hexbug_tracking.io.tracks.as_tracks`).

    Returns
    -------
    TrackArrays

    Examples
    --------
    >>> import numpy as np
    >>> from hexbug_tracking.io.metadata import Metadata, Structure
    >>> from hexbug_tracking.io.tracks import tracks_from_arrays
    >>> table = tracks_from_arrays(np.ones((4, 3, 2)), np.zeros((4, 3)), Metadata(Structure(1, 3), fps=2.0))
    >>> arrays = tracks_to_arrays(table[table["frame"] != 2])
    >>> arrays.positions.shape, arrays.present.tolist(), arrays.time.tolist(), arrays.dt
    ((4, 3, 2), [True, True, False, True], [0.0, 0.5, 1.0, 1.5], 0.5)
    """
    table = as_tracks(table)
    meta = tracks_metadata(table)
    n = meta.structure.n_nodes
    frame_col = table["frame"].to_numpy(np.int64)
    node = table["node"].to_numpy(np.int64)
    f0, f1 = int(frame_col.min()), int(frame_col.max())
    frames = np.arange(f0, f1 + 1)
    idx = frame_col - f0
    positions = np.full((len(frames), n, 2), np.nan)
    theta = np.full((len(frames), n), np.nan)
    positions[idx, node, 0] = table["x"].to_numpy(float)
    positions[idx, node, 1] = table["y"].to_numpy(float)
    theta[idx, node] = table["theta"].to_numpy(float)
    bad = ~(np.isfinite(positions).all(axis=2) & np.isfinite(theta))
    positions[bad] = np.nan
    theta[bad] = np.nan
    present = np.zeros(len(frames), bool)
    present[idx] = True
    times = table.groupby("frame")["time"].first()
    time = np.interp(frames, times.index.to_numpy(float), times.to_numpy(float))
    return TrackArrays(frames, time, positions, theta, present, meta)
