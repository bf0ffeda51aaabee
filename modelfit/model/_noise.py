"""The angular noise of the ladder simulator: standard normals from SFC64 lanes by a ziggurat.

One *lane* per node and run: an SFC64 generator (Chris Doty-Humphrey's Small Fast Chaotic
generator, the one numpy ships as :class:`numpy.random.SFC64`, bit for bit) whose 256-bit state is
seeded from a :class:`numpy.random.SeedSequence` exactly as numpy seeds an ``SFC64`` (three words
of ``generate_state``, counter 1, twelve rounds discarded). A lane's step costs a few integer
operations with no carry between lanes, so the lanes of all nodes and replicas advance together in
one vectorised loop; that is the point: the first round's cost was numpy's one-at-a-time ziggurat.

Standard normals come from the 64-bit words by a 1024-layer ziggurat (Marsaglia and Tsang 2000, in
the form numpy uses): bits 0-9 pick the layer, bits 11-63 read as a signed (two's complement) 53-bit
integer are the abscissa with its sign.
99.57 % of draws are accepted on the fast path (one multiply and compare, vectorised); the others
(wedges, and the tail beyond :data:`ZIG_R` by Marsaglia's exponential method) take more words from
the same lane, one lane at a time. The layers are built here once from :data:`ZIG_R`; both engines
read these same tables.

Two implementations draw the same numbers: the numba kernels (:func:`fill_normals`, used by every
numba integrator) and the plain numpy reference (:func:`normals_numpy`, used by the numpy engine and
the tests). Lane state: a ``(4, L)`` uint64 array, rows ``a, b, c, counter``, updated in place.

The kernels of :mod:`modelfit.model._kernels` inline :func:`fill_normals`; numba's on-disk cache of
those kernels does not notice a change in this file, so after editing it clear the cache
(``modelfit/model/__pycache__/_kernels*.nb*``) or touch ``_kernels.py``.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["LAYERS", "ZIG_R", "ZIG_W", "ZIG_K", "ZIG_F", "seed_lanes", "fill_normals", "normals_numpy", "next_numpy"]

#: Layers of the ziggurat (a power of two: the layer index is the low bits of a word).
LAYERS = 1024
#: Right edge of the base layer: beyond it the tail. Solves ``f(x_{LAYERS-1}) + V / x_{LAYERS-1} = 1``
#: for ``f(x) = exp(-x^2 / 2)`` and equal layer areas ``V``.
ZIG_R = 4.038849846109505


def _ziggurat(r: float = ZIG_R, layers: int = LAYERS):
    """Layer edges x_0 > x_1 = r > ... > x_{L-1} > x_L = 0 of equal area V under f(x) = exp(-x^2/2)."""
    f = lambda x: math.exp(-0.5 * x * x)  # noqa: E731
    area = r * f(r) + math.sqrt(math.pi / 2) * math.erfc(r / math.sqrt(2))
    x = [area / f(r), r]
    for i in range(1, layers - 1):
        x.append(math.sqrt(-2.0 * math.log(f(x[i]) + area / x[i])))
    closure = f(x[-1]) + area / x[-1] - 1.0
    assert abs(closure) < 1e-12, closure  # ZIG_R is the root: the top layer ends at f(0) = 1
    x.append(0.0)
    x = np.array(x)
    scale = 2.0 ** -52
    width = x[:-1] * scale  # abscissa = signed 53-bit integer * width
    fast = x[1:] / x[:-1] / scale  # |integer abscissas| below this are inside the curve for sure
    height = np.exp(-0.5 * x * x)  # f at each edge; height[L] = 1
    return width, fast, height


ZIG_W, ZIG_K, ZIG_F = _ziggurat()
_MASK = np.uint64(LAYERS - 1)
_U01_SCALE = 2.0 ** -53


def next_numpy(state: np.ndarray) -> np.ndarray:
    """One SFC64 step of every lane of ``state`` (4, L) uint64, in place; returns the (L,) words."""
    a, b, c, w = state
    tmp = a + b + w
    w += np.uint64(1)
    state[0] = b ^ (b >> np.uint64(11))
    state[1] = c + (c << np.uint64(3))
    state[2] = ((c << np.uint64(24)) | (c >> np.uint64(40))) + tmp
    return tmp


def seed_lanes(seqs, n_lanes: int) -> np.ndarray:
    """Lane states seeded as numpy seeds an SFC64: ``(R, 4, n_lanes)`` uint64 for R SeedSequences.

    Lane ``j`` of run ``r`` is ``numpy.random.SFC64`` seeded with words ``3j..3j+2`` of
    ``seqs[r].generate_state(3 n_lanes, uint64)``: counter 1, then twelve rounds discarded (all
    lanes of all runs at once).
    """
    seqs = list(seqs)
    state = np.empty((4, len(seqs), n_lanes), dtype=np.uint64)
    for r, seq in enumerate(seqs):
        state[:3, r] = seq.generate_state(3 * n_lanes, np.uint64).reshape(n_lanes, 3).T
    state[3] = 1
    flat = state.reshape(4, -1)
    for _ in range(12):
        next_numpy(flat)
    return np.ascontiguousarray(state.transpose(1, 0, 2))


def normals_numpy(state: np.ndarray) -> np.ndarray:
    """One standard normal per lane (the plain numpy reference of :func:`fill_normals`)."""
    word = next_numpy(state)
    idx = (word & _MASK).astype(np.intp)
    signed = word.view(np.int64) >> 11
    x = signed.astype(float) * ZIG_W[idx]
    for j in np.flatnonzero(~(np.abs(signed) < ZIG_K[idx])):
        x[j] = _slow_numpy(state, j, int(word[j]))
    return x


def _lane_word(state, j) -> int:
    """The next word of lane j alone, in Python integers (no numpy scalar overflow warnings)."""
    m = (1 << 64) - 1
    a, b, c, w = (int(v) for v in state[:, j])
    tmp = (a + b + w) & m
    state[:, j] = [b ^ (b >> 11), (c + (c << 3)) & m, (((c << 24) | (c >> 40)) + tmp) & m, (w + 1) & m]
    return tmp


def _slow_numpy(state, j, word: int) -> float:
    """The ziggurat after a fast-path rejection in lane j: wedge or tail tests, new words from the lane."""
    while True:
        idx = word & (LAYERS - 1)
        signed = (word >> 11) - (1 << 53) * (word >> 63)  # the top 53 bits, two's complement
        x = signed * ZIG_W[idx]
        if abs(signed) < ZIG_K[idx]:
            return x
        if idx == 0:  # the tail beyond ZIG_R
            while True:
                xx = -math.log1p(-(_lane_word(state, j) >> 11) * _U01_SCALE) / ZIG_R
                yy = -math.log1p(-(_lane_word(state, j) >> 11) * _U01_SCALE)
                if yy + yy > xx * xx:
                    return (-1.0 if signed < 0 else 1.0) * (ZIG_R + xx)
        u = (_lane_word(state, j) >> 11) * _U01_SCALE
        if ZIG_F[idx] + u * (ZIG_F[idx + 1] - ZIG_F[idx]) < math.exp(-0.5 * x * x):
            return x
        word = _lane_word(state, j)


@numba.njit(cache=True, inline="always", error_model="numpy")
def _next(state, j):
    """One SFC64 step of lane j of ``state`` (4, L) uint64."""
    a = state[0, j]
    b = state[1, j]
    c = state[2, j]
    tmp = a + b + state[3, j]
    state[3, j] += np.uint64(1)
    state[0, j] = b ^ (b >> np.uint64(11))
    state[1, j] = c + (c << np.uint64(3))
    state[2, j] = ((c << np.uint64(24)) | (c >> np.uint64(40))) + tmp
    return tmp


@numba.njit(cache=True, error_model="numpy")
def _tail(state, j, sign):
    """A normal beyond ZIG_R from lane j (Marsaglia's exponential method), with the given sign."""
    while True:
        xx = -np.log1p(-np.float64(_next(state, j) >> np.uint64(11)) * _U01_SCALE) / ZIG_R
        yy = -np.log1p(-np.float64(_next(state, j) >> np.uint64(11)) * _U01_SCALE)
        if yy + yy > xx * xx:
            return sign * (ZIG_R + xx)


@numba.njit(cache=True, inline="always", error_model="numpy")
def _slow(state, j, word, zw, zk, zf):
    """Numba twin of :func:`_slow_numpy`."""
    while True:
        idx = word & np.uint64(LAYERS - 1)
        signed = np.int64(word) >> np.int64(11)
        x = np.float64(signed) * zw[idx]
        if abs(signed) < zk[idx]:
            return x
        if idx == 0:
            return _tail(state, j, -1.0 if signed < 0 else 1.0)
        u = np.float64(_next(state, j) >> np.uint64(11)) * _U01_SCALE
        if zf[idx] + u * (zf[idx + 1] - zf[idx]) < np.exp(-0.5 * x * x):
            return x
        word = _next(state, j)


@numba.njit(cache=True, inline="always", error_model="numpy")
def fill_normals(state, z, scale, words, n, zw, zk, zf):
    """``z[j] = scale[j] *`` one standard normal from lane j, for j < n (``words`` (n,) uint64 scratch).

    The fast path runs over all lanes in one loop, counting the rare rejections; these are then
    found and finished lane by lane, with more words from their own lanes, so the numbers do not
    depend on how many lanes are drawn together. (Two passes: a call or a long branch inside the
    first loop slows it down for every lane.)
    """
    a = state[0]  # 1-D rows: numba's 2-D indexing would slow the generator down three times
    b = state[1]
    c = state[2]
    w = state[3]
    rejected = 0
    for j in range(n):
        aa = a[j]
        bb = b[j]
        cc = c[j]
        word = aa + bb + w[j]  # _next, on the rows
        w[j] += np.uint64(1)
        a[j] = bb ^ (bb >> np.uint64(11))
        b[j] = cc + (cc << np.uint64(3))
        c[j] = ((cc << np.uint64(24)) | (cc >> np.uint64(40))) + word
        words[j] = word
        signed = np.int64(word) >> np.int64(11)
        idx = word & np.uint64(LAYERS - 1)
        z[j] = scale[j] * (np.float64(signed) * zw[idx])
        rejected += not abs(signed) < zk[idx]
    j = 0
    while rejected:
        word = words[j]
        if not abs(np.int64(word) >> np.int64(11)) < zk[word & np.uint64(LAYERS - 1)]:
            z[j] = scale[j] * _slow(state, j, word, zw, zk, zf)
            rejected -= 1
        j += 1
