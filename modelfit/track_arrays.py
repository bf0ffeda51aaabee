"""The tracks table as arrays in the lattice frame, and the completion of short gaps (input of the fit).

:func:`tracks_to_arrays` rotates and scales a tracks table onto the ideal square lattice (frames as
rows, nodes as columns); ``_complete_positions`` bridges short gaps in time and rebuilds nodes that
are lost most of the time, for the position equation of :func:`modelfit.fit_direct.estimate_direct`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from hexbug_tracking.errors import TracksFileError
from hexbug_tracking.lattice import SpringNetwork

__all__ = ["TrackArrays", "tracks_to_arrays"]


@dataclass
class TrackArrays:
    """The tracks table as arrays in the lattice frame.

    Attributes
    ----------
    positions : (T, N, 2) float array
        Node positions in the lattice frame (x along the ladder, y across), units of the table; NaN
        where not seen.
    theta : (T, N) float array
        Polarities in the lattice frame, radians; NaN where not seen.
    dt : float
        Sampling interval (time units of the table).
    reference : (N, 2) float array or None
        Exact reference positions in the lattice frame when the table carries them.
    width, length : int
    rotation : float
        Angle (radians) of the lattice's long axis in the image frame.
    spacing : float
        Lattice spacing in the units of the table.
    units : str
        ``"model"`` or ``"px"``.
    """

    positions: np.ndarray
    theta: np.ndarray
    dt: float
    reference: np.ndarray | None
    width: int
    length: int
    rotation: float = 0.0
    spacing: float = 1.0
    units: str = "px"


def _procrustes(points: np.ndarray, grid: np.ndarray):
    """Similarity transform (rotation angle, scale, translation) mapping ``grid`` onto ``points``."""
    ok = np.all(np.isfinite(points), axis=1)
    if ok.sum() < 2:
        raise TracksFileError("fewer than two nodes are ever seen: cannot locate the lattice")
    p, g = points[ok], grid[ok]
    pc, gc = p - p.mean(0), g - g.mean(0)
    zp = pc[:, 0] + 1j * pc[:, 1]
    zg = gc[:, 0] + 1j * gc[:, 1]
    s = np.vdot(zg, zp) / np.vdot(zg, zg).real
    angle, scale = float(np.angle(s)), float(abs(s))
    return angle, scale, p.mean(0) - scale * _rot(angle) @ g.mean(0)


def _rot(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def tracks_to_arrays(table: pd.DataFrame, *, width: int, length: int) -> TrackArrays:
    """Turn a tracks table into lattice-frame arrays for the estimators.

    The lattice frame (long axis, spacing) comes from a least-squares fit of the ideal square
    lattice to the exact reference positions of ``table.attrs["reference_positions"]`` when the
    table carries them (simulations and scene ground truth do), else to the median position
    of each node over the recording (the reference itself is then fitted with the dynamics). Frames missing from
    the table become NaN rows; the sampling interval comes from the ``time`` column.

    Parameters
    ----------
    table : DataFrame
        A tracks table (see :mod:`hexbug_tracking.tracks`).
    width, length : int
        W and L of the ladder.

    Returns
    -------
    TrackArrays
    """
    from hexbug_tracking.tracks import sampling_interval, validate_tracks

    attrs = dict(table.attrs)
    table = validate_tracks(table, width=width, length=length)
    n = width * length
    frames = table["frame"].to_numpy()
    f0 = int(frames.min())
    n_frames = int(frames.max()) - f0 + 1
    if n_frames < 2:
        raise TracksFileError("the tracks table has a single frame; a fit needs a time series")
    dt = float(attrs["fps"]) ** -1 if attrs.get("fps") else sampling_interval(table)
    pos = np.full((n_frames, n, 2), np.nan)
    theta = np.full((n_frames, n), np.nan)
    fi = frames - f0
    node = table["node"].to_numpy()
    pos[fi, node, 0] = table["x"].to_numpy()
    pos[fi, node, 1] = table["y"].to_numpy()
    theta[fi, node] = table["theta"].to_numpy()
    bad = ~np.isfinite(theta) | ~np.all(np.isfinite(pos), axis=2)
    pos[bad] = np.nan
    theta[bad] = np.nan
    rows, cols = np.divmod(np.arange(n), length)
    grid = np.column_stack([cols, rows]).astype(float)
    ref = attrs.get("reference_positions")
    exact = ref is not None and np.shape(ref) == (n, 2)
    if exact:
        points = np.asarray(ref, dtype=float)
    else:
        with np.errstate(all="ignore"):
            seen = np.isfinite(pos[..., 0])
            points = np.full((n, 2), np.nan)
            for i in range(n):
                if seen[:, i].any():
                    points[i] = np.median(pos[seen[:, i], i], axis=0)
    angle, scale, _ = _procrustes(points, grid)
    rot = _rot(-angle)
    pos_l = pos @ rot.T
    theta_l = np.mod(theta - angle + np.pi, 2 * np.pi) - np.pi
    reference = points @ rot.T if exact else None
    units = str(attrs.get("units", "px"))
    return TrackArrays(pos_l, theta_l, dt, reference, width, length, angle, scale, units)


# ----------------------------------------------------------------------------------------------
# position equation
# ----------------------------------------------------------------------------------------------

def _complete_positions(pos: np.ndarray, theta: np.ndarray, network: SpringNetwork, max_gap: int):
    """Bridge short gaps in time; rebuild nodes missing most of the time quasi-statically.

    Returns positions (T, N, 2) and polarities (T, N) with as many complete frames as possible, and a
    dict of what was done.
    """
    t_len, n, _ = pos.shape
    pos = pos.copy()
    theta = theta.copy()
    info = {"interpolated_samples": 0, "rebuilt_nodes": []}
    idx = np.arange(t_len)
    for i in range(n):
        ok = np.isfinite(theta[:, i])
        if ok.all() or ok.sum() < 2:
            continue
        # lengths of the gaps
        miss = ~ok
        starts = np.flatnonzero(miss & ~np.r_[False, miss[:-1]])
        stops = np.flatnonzero(miss & ~np.r_[miss[1:], False]) + 1
        for a, b in zip(starts, stops):
            if a == 0 or b == t_len or b - a > max_gap:
                continue
            seg = idx[a:b]
            for d in range(2):
                pos[seg, i, d] = np.interp(seg, [a - 1, b], [pos[a - 1, i, d], pos[b, i, d]])
            dth = np.angle(np.exp(1j * (theta[b, i] - theta[a - 1, i])))
            theta[seg, i] = theta[a - 1, i] + dth * (seg - a + 1) / (b - a + 1)
            info["interpolated_samples"] += b - a
    theta = np.mod(theta + np.pi, 2 * np.pi) - np.pi
    seen_frac = np.isfinite(theta).mean(axis=0)
    never = np.flatnonzero(seen_frac == 0)
    if len(never) > max(2, n // 8):
        from hexbug_tracking.errors import LatticeError

        raise LatticeError(f"{len(never)} of the {n} nodes are never seen: the recording does not match a "
                           f"{network.shape[0]} x {network.shape[1]} ladder; check --width/--length")
    lost = np.flatnonzero(seen_frac < 0.5)
    if 0 < len(lost) < n // 2:
        # quasi-static reconstruction: u_lost = -M_ll^-1 M_lo u_obs (no active force on the lost node)
        from hexbug_tracking.lattice import dynamical_matrix

        m = dynamical_matrix(network).toarray()
        lost_dof = np.ravel(np.column_stack([2 * lost, 2 * lost + 1]))
        keep_dof = np.setdiff1d(np.arange(2 * n), lost_dof)
        gain = -np.linalg.solve(m[np.ix_(lost_dof, lost_dof)], m[np.ix_(lost_dof, keep_dof)])
        info["rebuilt_nodes"] = [int(i) for i in lost]
        info["_rebuild"] = (lost, lost_dof, keep_dof, gain)
    return pos, theta, info

