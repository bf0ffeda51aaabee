"""Integrators of the N-body ladder, ``eq:N_harmonic_approx``: numba kernels and the numpy reference.

Two engines advance the same scheme with the same random numbers:

* the numba kernels (:func:`run_numba`) work on the sparse neighbour structure. The polarity is
  kept as the unit vector ``n = (cos theta, sin theta)`` and turned by the angle increment ``d`` of
  each step (renormalised by one Newton step, so ``|n| = 1`` to rounding; ``theta`` is only formed,
  by ``atan2``, when a state is saved). The rotation uses the Taylor polynomials of ``sin d`` and
  ``cos d - 1`` (degree 7 and 8, truncation error < 6e-18) when every ``|d| <= TAYLOR_MAX`` in the
  step, else ``sin``/``cos``, so large noise stays exact.
  Harmonic forces (both schemes) go through :func:`_run_dia`: ``M`` in diagonal storage on split
  x and y rows (a W x L ladder has 8 nonzero diagonals: offsets 0, +-1, +-L in node index for
  xx and yy), unsigned indices so that numba emits no negative-index wraparound and LLVM
  vectorises every node loop. Structures whose diagonal storage would hold more than
  ``_DIA_FILL_MAX`` entries per nonzero fall back to the CSR kernels (:func:`_euler_harmonic`,
  :func:`_run_kernel`), as do the nonlinear springs (bond lists, :func:`_velocity`);
* the plain numpy reference (:func:`run_numpy`) keeps ``theta`` itself, evaluates
  ``cos``/``sin`` every step and does a dense ``M @ u`` per step. It exists for the tests.

Both draw the angular noise from the same :class:`numpy.random.Generator` in the same order (one
standard normal per node and step, node order, step after step; numba's ``Generator`` support
reproduces numpy's ziggurat bit for bit), so both engines give the same trajectory up to rounding.
With ``sigma == 0`` neither touches the generator.

Model units: time in gamma/k, length in l_a. State layout as docs/architecture.md: ``u`` is ``(2N,)`` with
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


#: Largest |angle increment| turned by the Taylor polynomials of :func:`_rotate_small`; the
#: truncation errors there (|d|^9 / 9! for sin, |d|^10 / 10! for cos) are below 6e-18.
TAYLOR_MAX = 0.05
#: Diagonal (DIA) storage is used when it holds at most this many entries per stored nonzero.
_DIA_FILL_MAX = 3.0


@numba.njit(cache=True, inline="always", error_model="numpy")
def _rotate_small(c, s, d):
    """Turn (c, s) by d, |d| <= TAYLOR_MAX: sin and cos - 1 by their Taylor polynomials, renormalised."""
    d2 = d * d
    sn = d * (1.0 + d2 * (-1.0 / 6.0 + d2 * (1.0 / 120.0 + d2 * (-1.0 / 5040.0))))
    cm = d2 * (-0.5 + d2 * (1.0 / 24.0 + d2 * (-1.0 / 720.0 + d2 * (1.0 / 40320.0))))  # cos d - 1
    c2 = c + (c * cm - s * sn)
    s2 = s + (s * cm + c * sn)
    f = 1.5 - 0.5 * (c2 * c2 + s2 * s2)
    return c2 * f, s2 * f


#: The node count of the diagonal-storage kernel is padded up to a multiple of this with inert nodes
#: (no force, no noise, fixed n), so that its vector loops have no scalar remainder.
_CHUNK = 8


@numba.njit(cache=True, error_model="numpy")
def _save_flat(up, pad, c, s, out_u, out_theta, frame, stride):
    for i in range(out_theta.shape[1]):
        out_u[frame, i, 0] = up[pad + i]
        out_u[frame, i, 1] = up[stride + pad + i]
        th = np.arctan2(s[i], c[i])
        if th <= -np.pi:
            th = np.pi
        out_theta[frame, i] = th


@numba.njit(cache=True, inline="always", error_model="numpy")
def _dia_force(up, m, stride, pad, dst, src, off, dia, f):
    """f = M u, M in diagonal storage: f[a m + i] += dia[k m + i] u[b stride + pad + off + i] (flat arrays)."""
    mu = np.uint64(m)
    for i in range(np.uint64(2) * mu):
        f[i] = 0.0
    for k in range(dst.size):
        # unsigned offsets: numba then adds no negative-index wraparound, and LLVM vectorises
        fo = np.uint64(dst[k] * m)
        uo = np.uint64(src[k] * stride + pad + off[k])
        do = np.uint64(k * m)
        for i in range(mu):
            f[fo + i] += dia[do + i] * up[uo + i]


@numba.njit(cache=True, inline="always", error_model="numpy")
def _rotate_all(c, s, d, m):
    """Turn every (c[i], s[i]) by d[i] in place: Taylor when all |d| are small (vectorised), else per node."""
    big = 0
    for i in range(m):
        big += abs(d[i]) > TAYLOR_MAX
    if big == 0:
        for i in range(m):
            c[i], s[i] = _rotate_small(c[i], s[i], d[i])
    else:
        for i in range(m):
            if abs(d[i]) > TAYLOR_MAX:
                c[i], s[i] = _rotate(c[i], s[i], d[i])
            else:
                c[i], s[i] = _rotate_small(c[i], s[i], d[i])


@numba.njit(cache=True, error_model="numpy", fastmath={"contract"})
def _run_dia(u, c0, s0, n_steps, save_every, out_u, out_theta, out_start, dt, pi, sigma, rng, heun, pad, dst,
             src, off, dia, mob):
    """Euler or Heun with harmonic forces, M in diagonal storage, x and y of all nodes in separate rows.

    Flat 1-D work arrays, no views in the loop; ``dia`` (K * m,) and ``mob`` (m,) are padded to
    ``m``, a multiple of ``_CHUNK`` nodes, with zeros. Every inner loop runs over the nodes with unit
    stride (vectorised by LLVM). The noise is drawn first, node by node, exactly as the other engines
    draw it. Only floating-point contraction (FMA) is allowed, which changes results by rounding.
    """
    n = c0.size
    m = mob.size
    stride = m + 2 * pad
    up = np.zeros(2 * stride)
    c = np.ones(m)
    s = np.zeros(m)
    for i in range(n):
        up[pad + i] = u[2 * i]
        up[stride + pad + i] = u[2 * i + 1]
        c[i] = c0[i]
        s[i] = s0[i]
    f = np.empty(2 * m)
    z = np.zeros(m)
    d = np.empty(m)
    ut = np.zeros(2 * stride)
    ct = np.empty(m)
    st = np.empty(m)
    v0 = np.empty(2 * m)
    w0 = np.empty(m)
    noisy = sigma > 0.0
    half = 0.5 * dt
    mu = np.uint64(m)  # unsigned indices below: no wraparound code, vectorised loops
    xo = np.uint64(pad)
    yo = np.uint64(stride + pad)
    frame = out_start
    next_save = save_every
    for step in range(1, n_steps + 1):
        if noisy:
            for i in range(n):
                z[i] = sigma * rng.standard_normal()
        _dia_force(up, m, stride, pad, dst, src, off, dia, f)
        if not heun:
            for i in range(mu):
                ci = c[i]
                si = s[i]
                vx = (pi * ci - f[i]) * mob[i]
                vy = (pi * si - f[mu + i]) * mob[i]
                up[xo + i] += dt * vx
                up[yo + i] += dt * vy
                d[i] = dt * (ci * vy - si * vx) + z[i]
            _rotate_all(c, s, d, m)
        else:
            for i in range(mu):
                ci = c[i]
                si = s[i]
                vx = (pi * ci - f[i]) * mob[i]
                vy = (pi * si - f[mu + i]) * mob[i]
                v0[i] = vx
                v0[mu + i] = vy
                ut[xo + i] = up[xo + i] + dt * vx
                ut[yo + i] = up[yo + i] + dt * vy
                w = ci * vy - si * vx
                w0[i] = w
                d[i] = dt * w + z[i]
                ct[i] = ci
                st[i] = si
            _rotate_all(ct, st, d, m)
            _dia_force(ut, m, stride, pad, dst, src, off, dia, f)
            for i in range(mu):
                ci = ct[i]
                si = st[i]
                vx = (pi * ci - f[i]) * mob[i]
                vy = (pi * si - f[mu + i]) * mob[i]
                w1 = ci * vy - si * vx
                up[xo + i] += half * (v0[i] + vx)
                up[yo + i] += half * (v0[mu + i] + vy)
                d[i] = half * (w0[i] + w1) + z[i]
            _rotate_all(c, s, d, m)
        if step == next_save:
            next_save += save_every
            frame += 1
            _save_flat(up, pad, c, s, out_u, out_theta, frame, stride)
    for i in range(n):
        u[2 * i] = up[pad + i]
        u[2 * i + 1] = up[stride + pad + i]
        c0[i] = c[i]
        s0[i] = s[i]


def _dia_arrays(forces):
    """Diagonal storage of M on the split layout (x row, y row), or None when it would be too sparse.

    Returns ``(pad, dst, src, off, dia)``: diagonal ``k`` adds ``dia[k, i] * u_src[i + off[k]]`` to
    ``f_dst[i]`` (``src``, ``dst`` 0 for x, 1 for y); ``pad = max |off|`` zeros sit on both sides of u.
    Cached in ``forces``.
    """
    if "_dia" in forces:
        return forces["_dia"]
    indptr, indices, data = forces["indptr"], forces["indices"], forces["data"]
    n = forces["mobile"].size
    rows = np.repeat(np.arange(2 * n), np.diff(indptr))
    keep = data != 0.0
    rows, cols, vals = rows[keep], indices[keep], data[keep]
    a, i = rows % 2, rows // 2
    b, j = cols % 2, cols // 2
    keys = np.stack([a, b, j - i], axis=1)
    uniq, which = np.unique(keys, axis=0, return_inverse=True) if len(keys) else (np.zeros((0, 3), np.int64), None)
    result = None
    if len(keys) == 0 or len(uniq) * n <= _DIA_FILL_MAX * len(vals):
        dia = np.zeros((len(uniq), -(-n // _CHUNK) * _CHUNK))
        if len(keys):
            np.add.at(dia, (np.ravel(which), i), vals)
        off = np.ascontiguousarray(uniq[:, 2], dtype=np.int64)
        pad = int(np.max(np.abs(off))) if len(off) else 0
        result = (pad, np.ascontiguousarray(uniq[:, 0], dtype=np.int64), np.ascontiguousarray(uniq[:, 1], dtype=np.int64),
                  off, dia)
        forces["_mob"] = mob = np.zeros(dia.shape[1])
        mob[:n] = forces["mobile"]
    forces["_dia"] = result
    return result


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
        Arrays from :func:`modelfit.model.simulate._force_arrays`.
    """
    c = np.ascontiguousarray(n[:, 0])
    s = np.ascontiguousarray(n[:, 1])
    dia = _dia_arrays(forces) if forces["kind"] == FORCE_HARMONIC else None
    if dia is not None:
        pad, dst, src, off, data = dia
        mob = forces["_mob"]
        _run_dia(u, c, s, int(n_steps), int(save_every), out_u, out_theta, int(out_start), float(dt), float(pi),
                 float(sigma), rng, bool(heun), pad, dst, src, off, data.ravel(), mob)
        n[:, 0] = c
        n[:, 1] = s
        return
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
