"""Synthetic recordings with known (Pi, D) for the fit tests (made in code from a seed)."""

from __future__ import annotations

import numpy as np

from hexbug_tracking.lattice import Ladder, dynamical_matrix

W, L = 2, 12
#: Camera scale of the noisy test recordings: 10 px per l_a (lattice spacing 10 l_a = 100 px).
PX_PER_LA = 10.0
#: Hexbug body length in px (4.3 cm bodies on ~7 cm spacing: ~0.6 spacing); sets the angle noise.
BODY_PX = 60.0


def network():
    return Ladder(W, L, 1.28, spacing=10.0)


def simulated_tracks(pi, noise, *, frames=10_000, save_every=20, seed=0, replicas=None, px_per_la=None,
                     burn_frames=0):
    """Tracks straight from the simulator (dt = 0.01, a frame every ``save_every`` steps)."""
    from modelfit.model.simulate import simulate_ladder, trajectory_to_tracks

    net = network()
    traj = simulate_ladder(net, pi=pi, noise=noise, dt=0.01, n_steps=save_every * (frames - 1 + burn_frames),
                           save_every=save_every, seed=seed, replicas=replicas)
    runs = [None] if replicas is None else list(range(replicas))
    out = []
    for r in runs:
        tab = trajectory_to_tracks(traj, net, px_per_la=px_per_la, run=r)
        if burn_frames:
            attrs = tab.attrs
            tab = tab[tab["frame"] >= burn_frames].copy()
            tab["frame"] -= burn_frames
            tab.attrs = attrs
        out.append(tab)
    return out[0] if replicas is None else out


def add_localization_noise(table, sigma_px, *, seed, body_px=BODY_PX):
    """Gaussian noise of ``sigma_px`` on x and y, and the matching angle noise.

    The polarity of a Hexbug is measured from two points a body length apart, each located to
    ``sigma_px``: its angle error is ``sqrt(2) sigma_px / body_px`` radians.
    """
    rng = np.random.default_rng(seed)
    out = table.copy()
    out.attrs = dict(table.attrs)
    n = len(out)
    out["x"] = out["x"] + rng.normal(0.0, sigma_px, n)
    out["y"] = out["y"] + rng.normal(0.0, sigma_px, n)
    sig_th = np.sqrt(2.0) * sigma_px / body_px
    th = np.angle(np.exp(1j * (out["theta"].to_numpy() + rng.normal(0.0, sig_th, n))))
    out["theta"] = np.where(th <= -np.pi, np.pi, th)
    return out


def euler_reference(pi, noise, *, frames, save_every, dt=0.01, seed=0):
    """Plain Euler-Maruyama of eq:N_harmonic_approx with a dense M (the reference, independent of
    modelfit.model.simulate). Returns (u (T, N, 2), theta (T, N), frame interval)."""
    net = network()
    m = dynamical_matrix(net).toarray()
    n = net.n_nodes
    rng = np.random.default_rng(seed)
    th = rng.uniform(-np.pi, np.pi, n)
    u = np.zeros(2 * n)
    us, ths = [u.reshape(n, 2).copy()], [th.copy()]
    sig = np.sqrt(2 * noise * dt)
    for step in range(1, (frames - 1) * save_every + 1):
        nvec = np.column_stack([np.cos(th), np.sin(th)])
        v = pi * nvec.ravel() - m @ u
        vv = v.reshape(n, 2)
        w = nvec[:, 0] * vv[:, 1] - nvec[:, 1] * vv[:, 0]
        u = u + dt * v
        th = th + dt * w + sig * rng.standard_normal(n)
        if step % save_every == 0:
            us.append(u.reshape(n, 2).copy())
            ths.append(np.angle(np.exp(1j * th)))
    return np.array(us), np.array(ths), dt * save_every


def camera_tracks(pi, noise, *, frames, save_every=20, exposure, sigma_px=0.0, body_px=BODY_PX, seed=0,
                  burn_frames=200, quality_columns=False):
    """Tracks as a camera records them: each frame the average over its exposure (positions
    averaged, polarities the direction of their mean), with localization noise of ``sigma_px`` on the
    positions and ``sqrt(2) sigma_px / body_px`` rad on the angles; pixels at PX_PER_LA, model time.
    The metadata says what a tracker would: producer "hexbug track", the exposure."""
    from hexbug_tracking.io.metadata import Camera, Metadata, Structure
    from hexbug_tracking.io.tracks import tracks_from_arrays
    from modelfit.model.exposure import exposure_average, exposure_sampling, exposure_windows
    from modelfit.model.simulate import simulate_ladder

    net = network()
    if exposure > 0:
        step, half = exposure_sampling(save_every, exposure, 9)
    else:
        step, half = save_every, 0
    n_steps = save_every * (frames - 1 + burn_frames) + half
    traj = simulate_ladder(net, pi=pi, noise=noise, dt=0.01, n_steps=n_steps, save_every=step, seed=seed)
    index = (burn_frames + np.arange(frames)) * (save_every // step)
    if half:
        u, th = exposure_average(traj.u, traj.theta, exposure_windows(index, step, half, len(traj.t)))
    else:
        u, th = traj.u[index], traj.theta[index]
    rng = np.random.default_rng([seed, 99])
    sig_th = np.sqrt(2.0) * sigma_px / body_px
    pos = (np.asarray(net.positions)[None] + u) * PX_PER_LA + rng.normal(0.0, sigma_px, u.shape)
    th = th + rng.normal(0.0, sig_th, th.shape)
    meta = Metadata(Structure(W, L, net.prestretch), fps=1.0 / (0.01 * save_every), units="px", time_unit="model",
                    producer="hexbug track", camera=Camera(exposure=float(exposure)))
    columns = {"sigma_xy": np.full(th.shape, sigma_px), "sigma_theta": np.full(th.shape, sig_th)} \
        if quality_columns else None
    return tracks_from_arrays(pos, th, meta, columns=columns)
