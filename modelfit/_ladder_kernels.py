"""Integrators of the N-body ladder, ``eq:N_harmonic_approx``: numba kernels and the numpy reference.

Two engines advance the same scheme with the same random numbers:

* the numba kernels (:func:`run_numba`) work on the sparse neighbour structure: the CSR arrays of
  the dynamical matrix (harmonic forces) or the bond lists (nonlinear geometric springs). The
  polarity is kept as the unit vector ``n = (cos theta, sin theta)`` and turned by the angle
  increment of each step (an exact rotation, renormalised by one Newton step, so ``|n| = 1`` to
  rounding; ``theta`` is only formed, by ``atan2``, when a state is saved). Euler with harmonic
  forces runs as one fused pass per step (forces, update and noise draw node by node, double-
  buffered ``u``); Heun and the nonlinear springs go through :func:`_velocity`;
* the plain numpy reference (:func:`run_numpy`) keeps ``theta`` itself, evaluates
  ``cos``/``sin`` every step and does a dense ``M @ u`` per step. It exists for the tests.

Both draw the angular noise from the same :class:`numpy.random.Generator` in the same order (one
standard normal per node and step, node order, step after step; numba's ``Generator`` support
reproduces numpy's ziggurat bit for bit), so both engines give the same trajectory up to rounding.
With ``sigma == 0`` neither touches the generator.

Model units: time in gamma/k, length in l_a. State layout as DESIGN.md: ``u`` is ``(2N,)`` with
``x`` of node ``i`` at ``2 i`` and ``y`` at ``2 i + 1``.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["run_numba", "run_numpy", "FORCE_HARMONIC", "FORCE_NONLINEAR"]

#: Force models understood by the kernels.
FORCE_HARMONIC = 0
FORCE_NONLINEAR = 1


@numba.njit(cache=True, inline="always", error_model="numpy")
def _rotate(c, s, d):
    """Turn the unit vector (c, s) by the angle d; renormalise to |n| = 1 (one Newton step)."""
    sn = np.sin(d)
    cs = np.cos(d)
    c2 = c * cs - s * sn
    s2 = s * cs + c * sn
    f = 1.5 - 0.5 * (c2 * c2 + s2 * s2)
    return c2 * f, s2 * f


@numba.njit(cache=True, error_model="numpy")
def _velocity(u, c, s, pi, kind, indptr, indices, data, bond_i, bond_j, bond_k, bond_l0, ref, mobile,
              has_pins, v):
    """v = Pi n - (M u) (harmonic) or Pi n + spring forces (nonlinear); pinned nodes do not move."""
    n = c.size
    if kind == FORCE_HARMONIC:
        for i in range(n):
            ax = 0.0
            for p in range(indptr[2 * i], indptr[2 * i + 1]):
                ax += data[p] * u[indices[p]]
            ay = 0.0
            for p in range(indptr[2 * i + 1], indptr[2 * i + 2]):
                ay += data[p] * u[indices[p]]
            v[2 * i] = pi * c[i] - ax
            v[2 * i + 1] = pi * s[i] - ay
    else:
        for i in range(n):
            v[2 * i] = pi * c[i]
            v[2 * i + 1] = pi * s[i]
        for b in range(bond_i.size):
            i = bond_i[b]
            j = bond_j[b]
            xi = ref[i, 0]
            yi = ref[i, 1]
            if i < n:
                xi += u[2 * i]
                yi += u[2 * i + 1]
            xj = ref[j, 0]
            yj = ref[j, 1]
            if j < n:
                xj += u[2 * j]
                yj += u[2 * j + 1]
            dx = xj - xi
            dy = yj - yi
            length = np.sqrt(dx * dx + dy * dy)
            t = bond_k[b] * (length - bond_l0[b]) / length
            if i < n:
                v[2 * i] += t * dx
                v[2 * i + 1] += t * dy
            if j < n:
                v[2 * j] -= t * dx
                v[2 * j + 1] -= t * dy
    if has_pins:
        for i in range(n):
            if not mobile[i]:
                v[2 * i] = 0.0
                v[2 * i + 1] = 0.0


@numba.njit(cache=True, error_model="numpy")
def _euler_harmonic(u, c, s, n_steps, save_every, out_u, out_theta, out_start, dt, pi, sigma, rng,
                    indptr, indices, data, mobile, has_pins):
    """Euler-Maruyama with harmonic forces in one fused pass per step (double-buffered u)."""
    n = c.size
    orig = u
    ub = np.empty(2 * n)
    noisy = sigma > 0.0
    swapped = False
    frame = out_start
    for step in range(n_steps):
        for i in range(n):
            ax = 0.0
            for p in range(indptr[2 * i], indptr[2 * i + 1]):
                ax += data[p] * u[indices[p]]
            ay = 0.0
            for p in range(indptr[2 * i + 1], indptr[2 * i + 2]):
                ay += data[p] * u[indices[p]]
            ci = c[i]
            si = s[i]
            vx = pi * ci - ax
            vy = pi * si - ay
            if has_pins and not mobile[i]:
                vx = 0.0
                vy = 0.0
            ub[2 * i] = u[2 * i] + dt * vx
            ub[2 * i + 1] = u[2 * i + 1] + dt * vy
            d = dt * (ci * vy - si * vx)
            if noisy:
                d += sigma * rng.standard_normal()
            c[i], s[i] = _rotate(ci, si, d)
        u, ub = ub, u
        swapped = not swapped
        if (step + 1) % save_every == 0:
            frame += 1
            _save(u, c, s, out_u, out_theta, frame)
    if swapped:
        orig[:] = u


@numba.njit(cache=True, error_model="numpy")
def _save(u, c, s, out_u, out_theta, frame):
    for i in range(c.size):
        out_u[frame, i, 0] = u[2 * i]
        out_u[frame, i, 1] = u[2 * i + 1]
        th = np.arctan2(s[i], c[i])
        if th <= -np.pi:
            th = np.pi
        out_theta[frame, i] = th


@numba.njit(cache=True, error_model="numpy")
def _run_kernel(u, c, s, n_steps, save_every, out_u, out_theta, out_start, dt, pi, sigma, rng, heun,
                kind, indptr, indices, data, bond_i, bond_j, bond_k, bond_l0, ref, mobile, has_pins):
    """Advance (u, c, s) in place by n_steps; store every save_every-th state from out_start + 1."""
    n = c.size
    v0 = np.empty(2 * n)
    v1 = np.empty(2 * n)
    ut = np.empty(2 * n)
    ct = np.empty(n)
    st = np.empty(n)
    w0 = np.empty(n)
    z = np.zeros(n)
    noisy = sigma > 0.0
    half = 0.5 * dt
    frame = out_start
    for step in range(n_steps):
        if noisy:
            for i in range(n):
                z[i] = sigma * rng.standard_normal()
        _velocity(u, c, s, pi, kind, indptr, indices, data, bond_i, bond_j, bond_k, bond_l0, ref, mobile,
                  has_pins, v0)
        if not heun:
            for i in range(n):
                vx = v0[2 * i]
                vy = v0[2 * i + 1]
                w = c[i] * vy - s[i] * vx
                u[2 * i] += dt * vx
                u[2 * i + 1] += dt * vy
                c[i], s[i] = _rotate(c[i], s[i], dt * w + z[i])
        else:
            for i in range(n):
                vx = v0[2 * i]
                vy = v0[2 * i + 1]
                w0[i] = c[i] * vy - s[i] * vx
                ut[2 * i] = u[2 * i] + dt * vx
                ut[2 * i + 1] = u[2 * i + 1] + dt * vy
                ct[i], st[i] = _rotate(c[i], s[i], dt * w0[i] + z[i])
            _velocity(ut, ct, st, pi, kind, indptr, indices, data, bond_i, bond_j, bond_k, bond_l0, ref, mobile,
                      has_pins, v1)
            for i in range(n):
                vx = v1[2 * i]
                vy = v1[2 * i + 1]
                w1 = ct[i] * vy - st[i] * vx
                u[2 * i] += half * (v0[2 * i] + vx)
                u[2 * i + 1] += half * (v0[2 * i + 1] + vy)
                c[i], s[i] = _rotate(c[i], s[i], half * (w0[i] + w1) + z[i])
        if (step + 1) % save_every == 0:
            frame += 1
            _save(u, c, s, out_u, out_theta, frame)


def run_numba(u, n, n_steps, save_every, out_u, out_theta, out_start, *, dt, pi, sigma, rng, heun, forces):
    """Advance the state ``u`` (2N,) and ``n`` (N, 2) in place by ``n_steps`` steps (numba engine).

    Parameters
    ----------
    u : (2N,) float array, l_a
        Displacements, node by node; updated in place.
    n : (N, 2) float array
        Unit polarity vectors ``(cos theta, sin theta)``; updated in place.
    n_steps, save_every : int
        Steps to take; a state is written every ``save_every`` steps (``n_steps`` must be a multiple).
    out_u : (T, N, 2) float array, out_theta : (T, N) float array
        Output; frames ``out_start + 1 ...`` are written.
    dt, pi, sigma : float
        Time step (gamma/k), activity Pi, and ``sqrt(2 D dt)``.
    rng : numpy.random.Generator
        Source of the angular noise; not touched when ``sigma == 0``.
    heun : bool
        Stochastic Heun (predictor-corrector) instead of Euler-Maruyama.
    forces : dict
        Arrays from :func:`modelfit.simulate._force_arrays`.
    """
    c = np.ascontiguousarray(n[:, 0])
    s = np.ascontiguousarray(n[:, 1])
    if not heun and forces["kind"] == FORCE_HARMONIC:
        _euler_harmonic(u, c, s, int(n_steps), int(save_every), out_u, out_theta, int(out_start), float(dt),
                        float(pi), float(sigma), rng, forces["indptr"], forces["indices"], forces["data"],
                        forces["mobile"], forces["has_pins"])
        n[:, 0] = c
        n[:, 1] = s
        return
    _run_kernel(u, c, s, int(n_steps), int(save_every), out_u, out_theta, int(out_start), float(dt), float(pi),
                float(sigma), rng, bool(heun), forces["kind"], forces["indptr"], forces["indices"], forces["data"],
                forces["bond_i"], forces["bond_j"], forces["bond_k"], forces["bond_l0"], forces["ref"],
                forces["mobile"], forces["has_pins"])
    n[:, 0] = c
    n[:, 1] = s


def _velocity_numpy(u, theta, pi, forces):
    n = np.column_stack([np.cos(theta), np.sin(theta)])
    if forces["kind"] == FORCE_HARMONIC:
        v = pi * n.ravel() - forces["dense"] @ u
    else:
        nn = len(theta)
        ref = forces["ref"]
        pos = ref.copy()
        pos[:nn] += u.reshape(nn, 2)
        d = pos[forces["bond_j"]] - pos[forces["bond_i"]]
        length = np.sqrt(np.sum(d * d, axis=1))
        f = (forces["bond_k"] * (length - forces["bond_l0"]) / length)[:, None] * d
        acc = np.zeros_like(pos)
        np.add.at(acc, forces["bond_i"], f)
        np.add.at(acc, forces["bond_j"], -f)
        v = pi * n.ravel() + acc[:nn].ravel()
    if forces["has_pins"]:
        v = v * np.repeat(forces["mobile"].astype(float), 2)
    vv = v.reshape(-1, 2)
    w = n[:, 0] * vv[:, 1] - n[:, 1] * vv[:, 0]
    return v, w


def _wrap(theta):
    out = np.mod(theta + np.pi, 2 * np.pi) - np.pi
    return np.where(out <= -np.pi, np.pi, out)


def run_numpy(u, theta, n_steps, save_every, out_u, out_theta, out_start, *, dt, pi, sigma, rng, heun, forces):
    """The plain numpy reference: the same scheme on ``theta`` itself, dense ``M @ u`` every step.

    Same arguments as :func:`run_numba`, except ``theta`` (N,) (radians, updated in place) instead of
    ``n``. Draws ``rng.standard_normal(N)`` once per step when ``sigma > 0``, exactly the numbers the
    numba kernel draws.
    """
    frame = out_start
    nn = len(theta)
    for step in range(int(n_steps)):
        z = sigma * rng.standard_normal(nn) if sigma > 0 else np.zeros(nn)
        v0, w0 = _velocity_numpy(u, theta, pi, forces)
        if not heun:
            u += dt * v0
            theta[:] = _wrap(theta + dt * w0 + z)
        else:
            ut = u + dt * v0
            tt = theta + dt * w0 + z
            v1, w1 = _velocity_numpy(ut, tt, pi, forces)
            u += 0.5 * dt * (v0 + v1)
            theta[:] = _wrap(theta + 0.5 * dt * (w0 + w1) + z)
        if (step + 1) % save_every == 0:
            frame += 1
            out_u[frame] = u.reshape(nn, 2)
            out_theta[frame] = theta
