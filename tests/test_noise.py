"""The simulator's angular noise (modelfit.model._noise): SFC64 lanes bit for bit, numba == numpy, and
the statistics of the standard normals over many seeds."""

import numba
import numpy as np
import pytest
from scipy import stats

from modelfit.model import _noise as noise


@numba.njit
def _draw(state, n_steps):
    n = state.shape[1]
    out = np.empty((n_steps, n))
    z = np.empty(n)
    words = np.empty(n, dtype=np.uint64)
    for t in range(n_steps):
        noise.fill_normals(state, z, np.ones(n), words, n, noise.ZIG_W, noise.ZIG_K, noise.ZIG_F)
        out[t] = z
    return out


def test_lanes_are_numpy_sfc64_streams_bit_for_bit():
    seq = np.random.SeedSequence(2024)
    state = noise.seed_lanes([seq], 7)[0]
    words = np.random.SeedSequence(2024).generate_state(21, np.uint64).reshape(7, 3)
    ours = np.array([noise.next_numpy(state) for _ in range(50)])  # (50, 7)
    for lane in (0, 3, 6):
        reference = np.random.SFC64()
        st = reference.state
        st["state"]["state"] = np.array([*words[lane], 1], dtype=np.uint64)
        reference.state = st
        reference.random_raw(12)  # numpy's seeding discards twelve words
        np.testing.assert_array_equal(ours[:, lane], reference.random_raw(50))


def _fast_path_misses(state, n_steps):
    """How many words of n_steps draws miss the ziggurat's fast path (from the words themselves)."""
    state = state.copy()
    misses = 0
    for _ in range(n_steps):
        word = noise.next_numpy(state)
        signed = word.view(np.int64) >> 11
        misses += int(np.sum(~(np.abs(signed) < noise.ZIG_K[(word & np.uint64(noise.LAYERS - 1)).astype(int)])))
    return misses


def test_numba_and_numpy_draw_the_same_normals_slow_paths_included():
    state = noise.seed_lanes([np.random.SeedSequence(5)], 64)[0]
    n_steps = 3000
    assert _fast_path_misses(state, n_steps) > 500  # wedges and tail were taken (0.43 % of 192 000)
    fast = _draw(state.copy(), n_steps)
    ref_state = state.copy()
    ref = np.array([noise.normals_numpy(ref_state) for _ in range(n_steps)])
    np.testing.assert_array_equal(fast, ref)
    assert np.sum(np.abs(ref) > noise.ZIG_R) > 0  # the tail beyond the base layer was sampled


def test_ziggurat_layers_have_equal_area_and_close_at_the_top():
    f = lambda x: np.exp(-0.5 * x * x)  # noqa: E731
    x = noise.ZIG_W * 2.0 ** 52  # layer widths x_0 > x_1 = R > ... > x_{L-1}
    assert x[1] == pytest.approx(noise.ZIG_R, rel=1e-15) and len(x) == noise.LAYERS
    area = x[1:] * (f(np.r_[x[2:], 0.0]) - f(x[1:]))  # layers 1..L-1: rectangles of width x_i
    np.testing.assert_allclose(area, x[0] * f(x[1]), rtol=1e-10)
    tail = np.sqrt(np.pi / 2) * stats.norm.sf(noise.ZIG_R) * 2  # integral of f beyond R
    assert x[0] * f(x[1]) == pytest.approx(noise.ZIG_R * f(noise.ZIG_R) + tail, rel=1e-12)


def test_normal_statistics_over_many_seeds():
    """20 seeds x 64 lanes x 4000 draws: moments, Kolmogorov-Smirnov, tail mass, no correlation in time
    or between lanes; every check at 5 standard errors (or p > 1e-4), for every seed."""
    pvalues, tail, total = [], 0, 0
    for seed in range(20):
        z = _draw(noise.seed_lanes([np.random.SeedSequence(seed)], 64)[0], 4000)  # (time, lane)
        x = z.ravel()
        n = x.size
        assert abs(x.mean()) < 5 / np.sqrt(n)
        assert abs(x.var() - 1) < 5 * np.sqrt(2 / n)
        assert abs(stats.skew(x)) < 5 * np.sqrt(6 / n)
        assert abs(stats.kurtosis(x)) < 5 * np.sqrt(24 / n)
        pvalues.append(stats.kstest(x, "norm").pvalue)
        lag = np.mean(z[1:] * z[:-1])  # within each lane, step to step
        across = np.mean(z[:, 1:] * z[:, :-1])  # neighbouring lanes, same step
        assert abs(lag) < 5 / np.sqrt(n) and abs(across) < 5 / np.sqrt(n)
        tail += int(np.sum(np.abs(x) > noise.ZIG_R))
        total += n
    assert min(pvalues) > 1e-4
    assert stats.kstest(pvalues, "uniform").pvalue > 1e-3  # the p-values themselves look uniform
    expected = 2 * stats.norm.sf(noise.ZIG_R) * total
    assert abs(tail - expected) < 5 * np.sqrt(expected)
