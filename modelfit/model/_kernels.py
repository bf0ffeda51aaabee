"""Integrators of the N-body ladder, ``eq:N_harmonic_approx``: numba kernels and the numpy reference.

Two engines advance the same scheme with the same random numbers:

* the numba kernels (:func:`run_numba`) work on the sparse neighbour structure. The polarity is
  kept as the unit vector ``n = (cos theta, sin theta)`` and turned by the angle increment ``d`` of
  each step (renormalised by one Newton step, so ``|n| = 1`` to rounding; ``theta`` is only formed,
  by ``atan2``, when a state is saved). The rotation uses the Taylor polynomials of ``sin d`` and
  ``cos d - 1`` (degree 11 and 12, truncation error < 3e-18) when every ``|d| <= TAYLOR_MAX`` in the
  step, else ``sin``/``cos``, so large noise stays exact.
  Harmonic forces (both schemes) go through :func:`_run_dia`: ``M`` in diagonal storage on split
  x and y rows (a W x L ladder has 8 nonzero diagonals: offsets 0, +-1, +-L in node index for
  xx and yy), unsigned indices so that numba emits no negative-index wraparound and LLVM
  vectorises every node loop. Structures whose diagonal storage would hold more than
  ``_DIA_FILL_MAX`` entries per nonzero fall back to the CSR kernels (:func:`_euler_harmonic`,
  :func:`_run_kernel`), as do the nonlinear springs (bond lists, :func:`_velocity`);
* the plain numpy reference (:func:`run_numpy`) keeps ``theta`` itself, evaluates
  ``cos``/``sin`` every step and does a dense ``M @ u`` per step. It exists for the tests.

Both draw the angular noise from the same lanes (:mod:`modelfit.model._noise`: one SFC64 lane per
node and run, a ziggurat on its words; ``fill_normals`` in the kernels, ``normals_numpy`` in the
reference), one standard normal per node and step, so both engines give the same trajectory up to
rounding. With ``sigma == 0`` neither touches the lanes.

The diagonal-storage kernel advances all runs (replicas, parameter sets) of a call together: its
work arrays are *lanes* ``j = i R + r`` (node ``i``, run ``r``), so every loop of a step runs over
``N R`` contiguous lanes and vectorises across replicas as well as nodes. The CSR and bond-list
kernels advance the runs one after the other.

Model units: time in gamma/k, length in l_a. State layout as docs/architecture.md: ``u`` is ``(2N,)`` with
``x`` of node ``i`` at ``2 i`` and ``y`` at ``2 i + 1``.
"""

from __future__ import annotations

import numba
import numpy as np

from hexbug_tracking.trig import atan2_scalar

from ._noise import ZIG_F, ZIG_K, ZIG_W, fill_normals, normals_numpy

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
def _euler_harmonic(u, c, s, n_steps, save_every, out_u, out_theta, out_start, dt, pi, sigma, lanes,
                    indptr, indices, data, mobile, has_pins):
    """Euler-Maruyama with harmonic forces in one fused pass per step (double-buffered u)."""
    n = c.size
    orig = u
    ub = np.empty(2 * n)
    noisy = sigma > 0.0
    z = np.zeros(n)
    scale = np.full(n, sigma)
    words = np.empty(n, dtype=np.uint64)
    swapped = False
    frame = out_start
    for step in range(n_steps):
        if noisy:
            fill_normals(lanes, z, scale, words, n, ZIG_W, ZIG_K, ZIG_F)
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
            c[i], s[i] = _rotate(ci, si, dt * (ci * vy - si * vx) + z[i])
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
        th = atan2_scalar(s[i], c[i])
        if th <= -np.pi:
            th = np.pi
        out_theta[frame, i] = th


@numba.njit(cache=True, error_model="numpy")
def _run_kernel(u, c, s, n_steps, save_every, out_u, out_theta, out_start, dt, pi, sigma, lanes, heun,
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
    scale = np.full(n, sigma)
    words = np.empty(n, dtype=np.uint64)
    noisy = sigma > 0.0
    half = 0.5 * dt
    frame = out_start
    for step in range(n_steps):
        if noisy:
            fill_normals(lanes, z, scale, words, n, ZIG_W, ZIG_K, ZIG_F)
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
#: truncation errors there (|d|^13 / 13! for sin, |d|^14 / 14! for cos) are below 3e-18, under the
#: rounding of the polynomials themselves (6e-17). Wide enough that the exact, scalar turn is almost
#: never needed: at D = 0.1 and dt = 0.01 (sigma 0.045) one increment in four exceeded the earlier
#: 0.05 and the replica batches ran 2.5x slower; 0.25 is 5.6 sigma there.
TAYLOR_MAX = 0.25
#: Diagonal (DIA) storage is used when it holds at most this many entries per stored nonzero.
_DIA_FILL_MAX = 3.0


@numba.njit(cache=True, inline="always", error_model="numpy")
def _rotate_small(c, s, d):
    """Turn (c, s) by d, |d| <= TAYLOR_MAX: sin and cos - 1 by their Taylor polynomials, renormalised."""
    d2 = d * d
    sn = d * (1.0 + d2 * (-1.0 / 6.0 + d2 * (1.0 / 120.0 + d2 * (-1.0 / 5040.0 + d2 * (
        1.0 / 362880.0 + d2 * (-1.0 / 39916800.0))))))
    cm = d2 * (-0.5 + d2 * (1.0 / 24.0 + d2 * (-1.0 / 720.0 + d2 * (1.0 / 40320.0 + d2 * (  # cos d - 1
        -1.0 / 3628800.0 + d2 * (1.0 / 479001600.0))))))
    c2 = c + (c * cm - s * sn)
    s2 = s + (s * cm + c * sn)
    f = 1.5 - 0.5 * (c2 * c2 + s2 * s2)
    return c2 * f, s2 * f


#: The node count of the diagonal-storage kernel is padded up to a multiple of this with inert nodes
#: (no force, no noise, fixed n), so that its vector loops have no scalar remainder.
_CHUNK = 8


@numba.njit(cache=True, error_model="numpy")
def _save_lanes(up, c, s, out_u, out_theta, frame, xo, yo, n, runs):
    for r in range(runs):
        for i in range(n):
            j = i * runs + r
            out_u[r, frame, i, 0] = up[xo + j]
            out_u[r, frame, i, 1] = up[yo + j]
            th = atan2_scalar(s[j], c[j])
            if th <= -np.pi:
                th = np.pi
            out_theta[r, frame, i] = th


#: Diagonals of M are summed in groups of this many per store (zero diagonals fill the last group of
#: a coordinate row): the force pass then stores each lane's force once per group, not per diagonal.
#: Three fits the ladder (3 diagonals for x, 5 for y: one zero slot in all); :func:`_dia_force` has
#: exactly three slots.
_GROUP = 3


@numba.njit(cache=True, inline="always", error_model="numpy")
def _dia_force(up, f, m, runs, row, pad, gdst, gfirst, gsrc, goff, gdia):
    """f = M u on lanes ``j = i runs + r``; M in diagonal storage over nodes, the same for every run.

    Group ``g`` adds ``sum_q gdia[(3 g + q) m + i] u_src[(pad + i + off) runs + r]`` (``q < 3``) to
    ``f_dst[i runs + r]``, or sets it for the first group of its row: one loop over all nodes for a
    single run, else a loop over the runs for each node (its coefficients read once). ``row`` is the
    length of one coordinate row of ``up``.
    """
    mu = np.uint64(m)
    ru = np.uint64(runs)
    for g in range(gdst.size):
        fo = np.uint64(gdst[g] * m * runs)
        # unsigned offsets: numba then adds no negative-index wraparound, and LLVM vectorises
        u0 = np.uint64(gsrc[3 * g] * row + (pad + goff[3 * g]) * runs)
        u1 = np.uint64(gsrc[3 * g + 1] * row + (pad + goff[3 * g + 1]) * runs)
        u2 = np.uint64(gsrc[3 * g + 2] * row + (pad + goff[3 * g + 2]) * runs)
        d0 = np.uint64(3 * g * m)
        d1 = d0 + mu
        d2 = d1 + mu
        first = gfirst[g]
        if runs == 1:
            if first:
                for i in range(mu):
                    f[fo + i] = gdia[d0 + i] * up[u0 + i] + gdia[d1 + i] * up[u1 + i] + gdia[d2 + i] * up[u2 + i]
            else:
                for i in range(mu):
                    f[fo + i] += gdia[d0 + i] * up[u0 + i] + gdia[d1 + i] * up[u1 + i] + gdia[d2 + i] * up[u2 + i]
        else:
            for i in range(mu):
                c0 = gdia[d0 + i]
                c1 = gdia[d1 + i]
                c2 = gdia[d2 + i]
                b = i * ru
                if first:
                    for r in range(ru):
                        f[fo + b + r] = c0 * up[u0 + b + r] + c1 * up[u1 + b + r] + c2 * up[u2 + b + r]
                else:
                    for r in range(ru):
                        f[fo + b + r] += c0 * up[u0 + b + r] + c1 * up[u1 + b + r] + c2 * up[u2 + b + r]


@numba.njit(cache=True, inline="always", error_model="numpy")
def _rotate_all(c, s, d, m, big):
    """Turn every (c[i], s[i]) by d[i] in place: Taylor when no |d| is large (``big == 0``, vectorised),
    else per node."""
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
def _run_dia(up, c_in, s_in, lanes, n_steps, save_every, out_u, out_theta, out_start, dt, pm, scale, noisy, heun, pad,
             gdst, gfirst, gsrc, goff, gdia, n, m, runs):
    """Euler or Heun with harmonic forces, M in diagonal storage, all runs at once on lanes ``j = i runs + r``.

    ``up`` (2 row,) holds x then y of every lane, ``row = (m + 2 pad) runs``, lane ``j`` at
    ``pad runs + j`` of its row, with ``pad runs`` zeros on both sides; ``c_in``, ``s_in`` (m runs,)
    the polarity (Euler turns it into a second buffer and back, step after step); ``pm`` (m runs,)
    the activity Pi of the lane's run times its node's mobility (0 for pinned and padding nodes,
    whose rows of M are zero); ``scale`` (n runs,) sigma of the lane's run;
    ``lanes`` (4, n runs) the noise generators. Every inner loop runs over contiguous lanes
    (vectorised by LLVM). The noise is drawn first, one normal per lane, as the other engines draw
    it. Only floating-point contraction (FMA) is allowed, which changes results by rounding.
    """
    width = m * runs
    row = (m + 2 * pad) * runs
    c = c_in
    s = s_in
    f = np.empty(2 * width)
    z = np.zeros(width)
    words = np.empty(n * runs, dtype=np.uint64)
    d = np.empty(width)
    ut = np.zeros(2 * row)
    ct = np.empty(width)
    st = np.empty(width)
    v0 = np.empty(2 * width)
    w0 = np.empty(width)
    half = 0.5 * dt
    wu = np.uint64(width)  # unsigned indices below: no wraparound code, vectorised loops
    xo = np.uint64(pad * runs)
    yo = np.uint64(row + pad * runs)
    frame = out_start
    next_save = save_every
    for step in range(1, n_steps + 1):
        if noisy:
            fill_normals(lanes, z, scale, words, n * runs, ZIG_W, ZIG_K, ZIG_F)
        _dia_force(up, f, m, runs, row, pad, gdst, gfirst, gsrc, goff, gdia)
        big = 0
        if not heun:  # one pass: move, and turn into the other polarity buffer (Taylor; exact where |d| is large)
            for j in range(wu):
                ci = c[j]
                si = s[j]
                vx = pm[j] * ci - f[j]
                vy = pm[j] * si - f[wu + j]
                up[xo + j] += dt * vx
                up[yo + j] += dt * vy
                dj = dt * (ci * vy - si * vx) + z[j]
                d[j] = dj
                big += abs(dj) > TAYLOR_MAX
                ct[j], st[j] = _rotate_small(ci, si, dj)
            if big:
                for j in range(width):
                    if abs(d[j]) > TAYLOR_MAX:
                        ct[j], st[j] = _rotate(c[j], s[j], d[j])
            c, ct = ct, c
            s, st = st, s
        else:
            for j in range(wu):
                ci = c[j]
                si = s[j]
                vx = pm[j] * ci - f[j]
                vy = pm[j] * si - f[wu + j]
                v0[j] = vx
                v0[wu + j] = vy
                ut[xo + j] = up[xo + j] + dt * vx
                ut[yo + j] = up[yo + j] + dt * vy
                w = ci * vy - si * vx
                w0[j] = w
                dj = dt * w + z[j]
                d[j] = dj
                big += abs(dj) > TAYLOR_MAX
                ct[j] = ci
                st[j] = si
            _rotate_all(ct, st, d, width, big)
            _dia_force(ut, f, m, runs, row, pad, gdst, gfirst, gsrc, goff, gdia)
            big = 0
            for j in range(wu):
                ci = ct[j]
                si = st[j]
                vx = pm[j] * ci - f[j]
                vy = pm[j] * si - f[wu + j]
                w1 = ci * vy - si * vx
                up[xo + j] += half * (v0[j] + vx)
                up[yo + j] += half * (v0[wu + j] + vy)
                dj = half * (w0[j] + w1) + z[j]
                d[j] = dj
                big += abs(dj) > TAYLOR_MAX
            _rotate_all(c, s, d, width, big)
        if step == next_save:
            next_save += save_every
            frame += 1
            _save_lanes(up, c, s, out_u, out_theta, frame, xo, yo, n, runs)
    if c is not c_in:  # the polarity ended in the other buffer
        c_in[:] = c
        s_in[:] = s


def _dia_arrays(forces):
    """Diagonal storage of M on the split layout (x row, y row), or None when it would be too sparse.

    Returns ``(pad, gdst, gfirst, gsrc, goff, gdia)``: the diagonals in groups of :data:`_GROUP` (see
    :func:`_dia_force`); slot ``q`` of group ``g`` adds ``gdia[4 g + q, i] * u_src[i + off]`` to
    ``f_dst[i]`` (``src``, ``dst`` 0 for x, 1 for y); ``pad = max |off|`` zeros sit on both sides of u.
    Cached in ``forces``, with ``forces["_mob"]``: the mobility of each (padded) node.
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
        m = -(-n // _CHUNK) * _CHUNK
        dia = np.zeros((len(uniq), m))
        if len(keys):
            np.add.at(dia, (np.ravel(which), i), vals)
        pad = int(np.max(np.abs(uniq[:, 2]))) if len(uniq) else 0
        gdst, gfirst, slots, coef = [], [], [], []
        for row in (0, 1):  # the diagonals of each coordinate row of f, in groups of _GROUP (zero-filled)
            mine = np.flatnonzero(uniq[:, 0] == row)
            for start in range(0, max(len(mine), 1), _GROUP):
                part = mine[start:start + _GROUP]
                gdst.append(row)
                gfirst.append(start == 0)
                for q in range(_GROUP):
                    slots.append(uniq[part[q], 1:] if q < len(part) else (0, 0))
                    coef.append(dia[part[q]] if q < len(part) else np.zeros(m))
        slots = np.array(slots, dtype=np.int64).reshape(-1, 2)
        result = (pad, np.array(gdst, dtype=np.int64), np.array(gfirst, dtype=np.bool_),
                  np.ascontiguousarray(slots[:, 0]), np.ascontiguousarray(slots[:, 1]), np.concatenate(coef))
        forces["_mob"] = mob = np.zeros(m)
        mob[:n] = forces["mobile"]
    forces["_dia"] = result
    return result


def _run_dia_runs(u, n, n_steps, save_every, out_u, out_theta, out_start, dt, pi, sigma, lanes, heun, forces, dia):
    """Pack R runs into the lane layout of :func:`_run_dia`, advance them, unpack (arguments of :func:`run_numba`)."""
    runs, nodes = n.shape[:2]
    pad = dia[0]
    mob = forces["_mob"]
    m = mob.size
    up = np.zeros((2, m + 2 * pad, runs))
    up[0, pad:pad + nodes] = u[:, 0::2].T
    up[1, pad:pad + nodes] = u[:, 1::2].T
    c = np.ones((m, runs))
    s = np.zeros((m, runs))
    c[:nodes] = n[:, :, 0].T
    s[:nodes] = n[:, :, 1].T
    pm = np.ascontiguousarray((mob[:, None] * pi[None, :]).ravel())
    scale = np.ascontiguousarray(np.broadcast_to(sigma, (nodes, runs)).ravel())
    flat = np.ascontiguousarray(lanes.transpose(1, 2, 0).reshape(4, nodes * runs))
    up, c, s = up.ravel(), c.ravel(), s.ravel()
    _run_dia(up, c, s, flat, int(n_steps), int(save_every), out_u, out_theta, int(out_start), float(dt), pm, scale,
             bool(np.any(sigma > 0)), bool(heun), *dia, nodes, m, runs)
    up = up.reshape(2, m + 2 * pad, runs)
    u[:, 0::2] = up[0, pad:pad + nodes].T
    u[:, 1::2] = up[1, pad:pad + nodes].T
    n[:, :, 0] = c.reshape(m, runs)[:nodes].T
    n[:, :, 1] = s.reshape(m, runs)[:nodes].T
    lanes[:] = flat.reshape(4, nodes, runs).transpose(2, 0, 1)


def run_numba(u, n, n_steps, save_every, out_u, out_theta, out_start, *, dt, pi, sigma, lanes, heun, forces):
    """Advance the states of R runs in place by ``n_steps`` steps (numba engine).

    Parameters
    ----------
    u : (R, 2N) float array, l_a
        Displacements, node by node; updated in place.
    n : (R, N, 2) float array
        Unit polarity vectors ``(cos theta, sin theta)``; updated in place.
    n_steps, save_every : int
        Steps to take; a state is written every ``save_every`` steps (``n_steps`` must be a multiple).
    out_u : (R, T, N, 2) float array, out_theta : (R, T, N) float array
        Output; frames ``out_start + 1 ...`` are written.
    dt : float
        Time step (gamma/k).
    pi, sigma : (R,) float arrays
        Activity Pi and ``sqrt(2 D dt)`` of each run.
    lanes : (R, 4, N) uint64 array
        The noise generators of each run (:func:`modelfit.model._noise.seed_lanes`), updated in place;
        not touched when every ``sigma`` is 0.
    heun : bool
        Stochastic Heun (predictor-corrector) instead of Euler-Maruyama.
    forces : dict
        Arrays from :func:`modelfit.model.simulate._force_arrays`.
    """
    runs, nodes = n.shape[:2]
    pi = np.asarray(pi, dtype=float)
    sigma = np.asarray(sigma, dtype=float)
    dia = _dia_arrays(forces) if forces["kind"] == FORCE_HARMONIC else None
    if dia is not None:
        _run_dia_runs(u, n, n_steps, save_every, out_u, out_theta, out_start, dt, pi, sigma, lanes, heun, forces, dia)
        return
    for r in range(runs):  # CSR and bond-list kernels: one run after the other
        c = np.ascontiguousarray(n[r, :, 0])
        s = np.ascontiguousarray(n[r, :, 1])
        ur = np.ascontiguousarray(u[r])
        args = (ur, c, s, int(n_steps), int(save_every), out_u[r], out_theta[r], int(out_start), float(dt),
                float(pi[r]), float(sigma[r]), lanes[r])
        if not heun and forces["kind"] == FORCE_HARMONIC:
            _euler_harmonic(*args, forces["indptr"], forces["indices"], forces["data"], forces["mobile"],
                            forces["has_pins"])
        else:
            _run_kernel(*args, bool(heun), forces["kind"], forces["indptr"], forces["indices"], forces["data"],
                        forces["bond_i"], forces["bond_j"], forces["bond_k"], forces["bond_l0"], forces["ref"],
                        forces["mobile"], forces["has_pins"])
        u[r] = ur
        n[r, :, 0] = c
        n[r, :, 1] = s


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


def run_numpy(u, theta, n_steps, save_every, out_u, out_theta, out_start, *, dt, pi, sigma, lanes, heun, forces):
    """The plain numpy reference: the same scheme on ``theta`` itself, dense ``M @ u`` every step.

    Same arguments as :func:`run_numba`, except ``theta`` (R, N) (radians, updated in place) instead
    of ``n``. Run after run, draws one normal per node and step from the run's lanes
    (:func:`modelfit.model._noise.normals_numpy`) when its ``sigma > 0``: exactly the numbers the
    numba kernels draw.
    """
    nn = theta.shape[1]
    for r in range(theta.shape[0]):
        frame = out_start
        ur, th, pr, sr = u[r], theta[r], float(pi[r]), float(sigma[r])
        for step in range(int(n_steps)):
            z = sr * normals_numpy(lanes[r]) if sr > 0 else np.zeros(nn)
            v0, w0 = _velocity_numpy(ur, th, pr, forces)
            if not heun:
                ur += dt * v0
                th[:] = _wrap(th + dt * w0 + z)
            else:
                ut = ur + dt * v0
                tt = th + dt * w0 + z
                v1, w1 = _velocity_numpy(ut, tt, pr, forces)
                ur += 0.5 * dt * (v0 + v1)
                th[:] = _wrap(th + 0.5 * dt * (w0 + w1) + z)
            if (step + 1) % save_every == 0:
                frame += 1
                out_u[r, frame] = ur.reshape(nn, 2)
                out_theta[r, frame] = th
