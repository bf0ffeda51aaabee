"""Gaps in the tracks, for the position equation of the direct fit (:mod:`modelfit.fit.direct`).

:func:`complete_positions` bridges short gaps in time by interpolation and prepares the
quasi-static reconstruction of nodes lost most of the time (no active force on a lost node:
``u_lost = -M_ll^-1 M_lo u_obs``).
"""

from __future__ import annotations

import numpy as np

from hexbug_tracking.errors import LatticeError
from hexbug_tracking.lattice import SpringNetwork, dynamical_matrix

__all__ = ["complete_positions"]


def complete_positions(pos: np.ndarray, theta: np.ndarray, network: SpringNetwork, max_gap: int):
    """Bridge short gaps in time; rebuild nodes missing most of the time quasi-statically.

    Returns positions (T, N, 2) and polarities (T, N) with as many complete frames as possible, and a
    dict of what was done.
    """
    t_len, n, _ = pos.shape
    info = {"interpolated_samples": 0, "rebuilt_nodes": []}
    if np.isfinite(theta).all() and np.isfinite(pos).all():  # nothing to bridge or rebuild
        return pos, theta, info
    pos = pos.copy()
    theta = theta.copy()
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
        raise LatticeError(f"{len(never)} of the {n} nodes are never seen: the recording does not match a "
                           f"{network.shape[0]} x {network.shape[1]} ladder; check --width/--length")
    lost = np.flatnonzero(seen_frac < 0.5)
    if 0 < len(lost) < n // 2:
        # quasi-static reconstruction: u_lost = -M_ll^-1 M_lo u_obs (no active force on the lost node)
        m = dynamical_matrix(network).toarray()
        lost_dof = np.ravel(np.column_stack([2 * lost, 2 * lost + 1]))
        keep_dof = np.setdiff1d(np.arange(2 * n), lost_dof)
        gain = -np.linalg.solve(m[np.ix_(lost_dof, lost_dof)], m[np.ix_(lost_dof, keep_dof)])
        info["rebuilt_nodes"] = [int(i) for i in lost]
        info["_rebuild"] = (lost, lost_dof, keep_dof, gain)
    return pos, theta, info

