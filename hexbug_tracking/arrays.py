"""A tracks table as frame-by-node arrays on its clock: the input of the observables and of the fit.

:func:`tracks_to_arrays` puts a (validated) tracks table on the regular clock of its frame rate, from
its first frame to its last: positions ``(T, N, 2)`` and polarities ``(T, N)``, NaN where a node was
not seen or a slot of the clock has no frame, with the frame times and the table's metadata. A
detection with a position but no polarity (or the reverse) counts as not seen.

Real clocks are not regular. The slot of each frame is its time in frame intervals (``1 / fps``);
a camera that drops frames leaves slots without a frame (absent: NaN, which the observables bridge
or leave out like any missing detection); two frames in one slot (a repeated time stamp), and a
frame whose measurements repeat the previous frame's exactly (a duplicated image; not looked for in
exact records such as simulations), are kept once; time stamps off the clock by more than
``CLOCK_TOLERANCE`` of an interval are an error that says where. Nothing is treated silently as a
regular interval: :attr:`TrackArrays.clock` counts each case. The fit's replicas build the same :class:`TrackArrays`
straight from the simulator's arrays, so experiment and model go through the very same code after
this point.

Which coordinates: a table with floor coordinates (``x_floor``, ``y_floor``, ``theta_floor``: a tilted
or distorting camera, :func:`hexbug_tracking.floor.floor_coordinates`) gives arrays of those,
and its arrays' metadata says so: ``units`` are ``"lattice"`` (spacings) or ``"cm"``, the
reference positions are the rest lattice in those units (which defines the floor frame), and a
``sigma_xy`` column is converted from pixels at the frame centre's scale. Any other table gives
arrays of ``x``, ``y``, ``theta`` with its own metadata: this is the one place where the choice is made.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from .geometry import LatticeFrame, lattice_frame
from .io.metadata import Metadata
from .errors import TracksFileError
from .floor import rest_positions
from .io.tracks import FLOOR_COLUMNS, QUALITY_COLUMNS, as_tracks, tracks_metadata

__all__ = ["TrackArrays", "tracks_to_arrays", "CLOCK_TOLERANCE"]

#: A frame's time may be this fraction of a frame interval off the regular clock.
CLOCK_TOLERANCE = 0.25


@dataclass(frozen=True, eq=False)
class TrackArrays:
    """A tracks table on the full frame grid.

    Attributes
    ----------
    frames : (T,) int array
        The slots of the clock, numbered like the table's frames on a regular clock (the first
        frame's number plus the slot).
    time : (T,) float array
        Time of each frame, units of ``metadata.time_unit`` (interpolated for absent frames).
    positions : (T, N, 2) float array
        ``x``, ``y`` (or the floor coordinates, module docstring) in ``metadata.units``; NaN where
        not seen or absent.
    theta : (T, N) float array
        Polarity angles, radians, same frame as the positions; NaN where not seen or absent.
    present : (T,) bool array
        Whether the table has rows for that frame.
    metadata : Metadata
    quality : dict of str -> (T, N) float array
        The optional per-row quality columns the table has (``sigma_xy``, ``sigma_theta``,
        ``edge_fraction``), NaN where not seen.
    clock : dict
        ``regular`` (bool), ``dropped`` (slots without a frame), ``repeated_time`` and
        ``duplicated_image`` (frames kept once), ``absent`` (slots with no measurement at all).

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
    quality: dict = field(default_factory=dict)
    clock: dict = field(default_factory=dict)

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
        return lattice_frame(self.positions, (st.width, st.length), reference=self.metadata.reference_positions,
                             sites=st.sites())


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
    >>> rng = np.random.default_rng(0)
    >>> table = tracks_from_arrays(rng.normal(size=(4, 3, 2)), rng.uniform(-3, 3, (4, 3)),
    ...                            Metadata(Structure(1, 3), fps=2.0))
    >>> arrays = tracks_to_arrays(table[table["frame"] != 2])
    >>> arrays.positions.shape, arrays.present.tolist(), arrays.time.tolist(), arrays.clock["dropped"]
    ((4, 3, 2), [True, True, False, True], [0.0, 0.5, 1.0, 1.5], 1)
    """
    table = as_tracks(table)
    meta = tracks_metadata(table)
    columns = ("x", "y", "theta")
    if all(c in table.columns for c in FLOOR_COLUMNS):  # a tilted camera's floor coordinates, when there are some
        columns, meta = FLOOR_COLUMNS, _floor_metadata(meta)
    n = meta.structure.n_nodes
    frame_col = table["frame"].to_numpy(np.int64)
    node = table["node"].to_numpy(np.int64)
    times = table.groupby("frame")["time"].first()
    table_frames = times.index.to_numpy(np.int64)
    slot_of, kept, clock = _clock(table_frames, times.to_numpy(float), meta.frame_interval)
    n_slots = int(slot_of.max()) + 1
    row_frame = np.searchsorted(table_frames, frame_col)
    keep = kept[row_frame]
    idx, node = slot_of[row_frame][keep], node[keep]
    positions = np.full((n_slots, n, 2), np.nan)
    theta = np.full((n_slots, n), np.nan)
    positions[idx, node, 0] = table[columns[0]].to_numpy(float)[keep]
    positions[idx, node, 1] = table[columns[1]].to_numpy(float)[keep]
    theta[idx, node] = table[columns[2]].to_numpy(float)[keep]
    bad = ~(np.isfinite(positions).all(axis=2) & np.isfinite(theta))
    positions[bad] = np.nan
    theta[bad] = np.nan
    present = np.zeros(n_slots, bool)
    present[idx] = True
    if not meta.is_exact:  # a duplicated image repeats every measurement bit for bit
        seen = np.isfinite(theta)
        same = np.zeros(n_slots, bool)
        same[1:] = (present[1:] & present[:-1] & (seen[1:].sum(axis=1) >= max(1, n // 2))
                    & np.all((theta[1:] == theta[:-1]) | ~seen[1:], axis=1)
                    & np.all((positions[1:] == positions[:-1]).all(axis=2) | ~seen[1:], axis=1))
        positions[same], theta[same], present[same] = np.nan, np.nan, False
        clock["duplicated_image"] = int(same.sum())
    clock["absent"] = int((~present).sum())
    clock["regular"] = not (clock["dropped"] or clock["repeated_time"] or clock.get("duplicated_image"))
    quality = {}
    for name in QUALITY_COLUMNS:
        if name in table.columns:
            quality[name] = np.full((n_slots, n), np.nan)
            quality[name][idx, node] = table[name].to_numpy(float)[keep]
            quality[name][bad | ~present[:, None]] = np.nan
    if columns == FLOOR_COLUMNS and "sigma_xy" in quality:  # pixels -> floor units, at the frame centre's scale
        quality["sigma_xy"] /= (meta.camera.calibration or {}).get("floor", {}).get("px_per_unit") or np.nan
    slots = np.arange(n_slots)
    t_kept = times.to_numpy(float)[kept]
    time = np.interp(slots, slot_of[kept], t_kept)
    return TrackArrays(int(table_frames[0]) + slots, time, positions, theta, present, meta, quality, clock)


def _floor_metadata(meta: Metadata) -> Metadata:
    """The metadata of arrays made from floor coordinates: their units (lattice spacings or cm, as
    ``camera.calibration["floor"]`` says; lattice spacings when it says nothing) and the exact rest
    lattice as the reference (the floor frame is defined by it)."""
    floor = (meta.camera.calibration or {}).get("floor") or {}
    units, spacing = floor.get("units", "lattice"), float(floor.get("spacing") or 1.0)
    return meta.replace(units=units, reference_positions=rest_positions(meta.structure) * spacing)


def _clock(frames: np.ndarray, times: np.ndarray, dt: float):
    """Slot of each frame on the regular clock of interval ``dt``, which frames to keep, and the counts."""
    rel = (times - times[0]) / dt
    slots = np.rint(rel).astype(np.int64)
    off = np.abs(rel - slots)
    if np.any(off > CLOCK_TOLERANCE):
        k = int(np.argmax(off))
        raise TracksFileError(f"frame {frames[k]} at time {times[k]:.6g} is {rel[k]:.3f} frame intervals after the first: "
                              f"the time stamps are off the clock of {1 / dt:.6g} frames per unit time; give the "
                              "right frame rate (--fps) or resample the tracks onto a regular clock")
    step = np.diff(slots)
    if np.any(step < 0):
        k = int(np.argmax(step < 0)) + 1
        raise TracksFileError(f"time goes backwards at frame {frames[k]} ({times[k]:.6g} after {times[k - 1]:.6g}): "
                              "the frames are not in time order")
    kept = np.r_[True, step > 0]
    counts = {"repeated_time": int((~kept).sum()), "dropped": int(np.sum(np.maximum(step - 1, 0))),
              "table_frames": int(len(frames))}
    return slots, kept, counts
