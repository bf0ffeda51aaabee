"""Particle on a rail (modelfit.model.rail) against its reference engine and the weak-noise theory.

Sampling errors are measured from independent replicas (own SeedSequence stream each): the
error of a histogram bin or of a rate is the standard error over replicas, which accounts for the
time correlation of each trajectory. The fast configurations and their spreads over seeds were
measured first (see the numbers in each test's docstring).
"""

import numpy as np
import pytest
from scipy.signal import welch

from hexbug_tracking.errors import ParameterError, UnstableTimeStepError
from modelfit.model import theory as T
from modelfit.model.rail import simulate_rail


# ----------------------------------------------------------------------------- engines, seeds
@pytest.mark.parametrize("scheme", ["euler", "heun"])
@pytest.mark.parametrize("rescaled", [False, True])
def test_numba_and_numpy_give_the_same_path(scheme, rescaled):
    kw = dict(steps=3000, save_every=7, seed=11, replicas=3, scheme=scheme, rescaled=rescaled,
              omega1_sq=0.8)
    a = simulate_rail(4.0, 0.2, engine="numpy", **kw)
    b = simulate_rail(4.0, 0.2, engine="numba", **kw)
    np.testing.assert_array_equal(a.theta, b.theta)
    np.testing.assert_array_equal(a.x, b.x)
    assert a.theta.shape == (3, 3000 // 7 + 1) and a.t[1] == pytest.approx(7e-2)


def test_same_seed_same_path_and_replica_streams():
    a = simulate_rail(2.0, 0.1, steps=2000, seed=5, replicas=4)
    b = simulate_rail(2.0, 0.1, steps=2000, seed=5, replicas=4)
    np.testing.assert_array_equal(a.theta, b.theta)
    single = simulate_rail(2.0, 0.1, steps=2000, seed=5)
    np.testing.assert_array_equal(single.theta, a.theta[0])   # replica 0 = the single run
    assert not np.allclose(a.theta[0], a.theta[1])
    c = simulate_rail(2.0, 0.1, steps=2000, seed=6, replicas=4)
    assert not np.allclose(a.theta, c.theta)


def test_blocks_of_random_numbers_do_not_change_the_path(monkeypatch):
    import modelfit.model.rail as rail

    a = simulate_rail(2.0, 0.1, steps=5000, seed=5, replicas=2)
    monkeypatch.setattr(rail, "_BLOCK", 777)
    b = simulate_rail(2.0, 0.1, steps=5000, seed=5, replicas=2)
    # the draws of one replica are one stream, whatever the block size
    np.testing.assert_array_equal(a.theta, b.theta)


def test_zero_noise_draws_no_random_numbers(monkeypatch):
    def forbidden(*args, **kwargs):
        raise AssertionError("a random generator was created at D = 0")

    monkeypatch.setattr(np.random, "default_rng", forbidden)
    r = simulate_rail(2.0, 0.0, steps=1000, theta0=[0.3, 1.0], replicas=2)
    assert np.all(np.isfinite(r.theta))
    # deterministic: theta0 = 0.3 < theta_0 = pi/4 is a marginal fixed point once u relaxes
    assert abs(r.theta[0, -1] - r.theta[0, -2]) < 1e-6


def test_rescaled_form_is_the_same_dynamics():
    """eq:dotvth with t~ = w t, v = w u / Pi, Pi/w, D/w: same noise -> same path."""
    w, pi, d, dt = 0.5, 1.5, 0.05, 1e-2
    a = simulate_rail(pi, d, omega1_sq=w, dt=dt, steps=4000, seed=3, theta0=0.4, x0=0.2)
    b = simulate_rail(pi, d, omega1_sq=w, dt=w * dt, steps=4000, seed=3, theta0=0.4,
                      x0=w * 0.2 / pi, rescaled=True)
    np.testing.assert_allclose(b.theta, a.theta, atol=1e-10)
    np.testing.assert_allclose(b.x, w * a.x / pi, atol=1e-10)
    np.testing.assert_allclose(b.t, w * a.t, rtol=1e-14)


def test_heun_is_second_order_and_euler_first_order():
    kw = dict(theta0=1.2, x0=0.0, omega1_sq=1.0)
    t_end = 5.0
    ref = simulate_rail(3.0, 0.0, dt=1e-4, steps=int(t_end / 1e-4), scheme="heun", **kw)
    errs = {}
    for scheme in ["euler", "heun"]:
        e = []
        for dt in [0.04, 0.02, 0.01]:
            r = simulate_rail(3.0, 0.0, dt=dt, steps=int(round(t_end / dt)), scheme=scheme, **kw)
            e.append(abs(r.theta[-1] - ref.theta[-1]))
        errs[scheme] = np.polyfit(np.log([0.04, 0.02, 0.01]), np.log(e), 1)[0]
    assert errs["euler"] == pytest.approx(1.0, abs=0.15)
    assert errs["heun"] == pytest.approx(2.0, abs=0.2)


# ----------------------------------------------------------------------------- bad input, bounds
@pytest.mark.parametrize("kw", [dict(pi=-1.0), dict(noise=-0.1), dict(omega1_sq=0.0),
                                dict(omega1_sq=-2.0), dict(dt=0.0), dict(steps=-1),
                                dict(save_every=0), dict(scheme="rk4"), dict(engine="cuda"),
                                dict(replicas=0)],
                         ids=["negative_pi", "negative_noise", "zero_stiffness",
                              "negative_stiffness", "zero_dt", "negative_steps",
                              "zero_save_every", "unknown_scheme", "unknown_engine",
                              "zero_replicas"])
def test_bad_input_raises(kw):
    args = dict(pi=2.0, noise=0.1, omega1_sq=1.0, dt=1e-2, steps=10, seed=1)
    args.update(kw)
    with pytest.raises(ParameterError):
        simulate_rail(args.pop("pi"), args.pop("noise"), **args)


def test_noise_needs_a_seed():
    with pytest.raises(ParameterError, match="seed"):
        simulate_rail(2.0, 0.1, steps=10, theta0=0.1)


@pytest.mark.parametrize("pi,w", [(5.0, 1.0), (0.5, 1.0)])
def test_time_step_stability_bound(pi, w):
    bound = 2.0 / max(pi, w)
    with pytest.raises(UnstableTimeStepError, match="stability bound"):
        simulate_rail(pi, 0.1, omega1_sq=w, dt=bound, steps=10, seed=1)        # exactly at
    with pytest.raises(UnstableTimeStepError):
        simulate_rail(pi, 0.1, omega1_sq=w, dt=bound * (1 + 1e-9), steps=10, seed=1)
    dt = 0.9 * bound
    r = simulate_rail(pi, 0.1, omega1_sq=w, dt=dt, steps=20_000, seed=1, theta0=0.2)
    # |u_{n+1}| <= |1 - w dt| |u_n| + Pi dt: bounded (not blowing up) iff w dt < 2
    assert np.all(np.isfinite(r.x)) and np.all(np.isfinite(r.theta))
    assert np.abs(r.x).max() <= pi * dt / (1 - abs(1 - w * dt)) * (1 + 1e-12)


@pytest.mark.parametrize("pi,d", [(5.0, 10.0), (50.0, 1e-3), (1.0, 1e-2), (0.0, 0.1)],
                         ids=["huge_noise", "pi_50_omega1_sq", "pi_at_threshold", "zero_pi"])
def test_hard_cases_stay_finite(pi, d):
    dt = min(1e-2, 1.0 / pi) if pi > 0 else 1e-2
    r = simulate_rail(pi, d, dt=dt, steps=100_000, save_every=10, seed=2, replicas=4)
    assert np.all(np.isfinite(r.theta)) and np.all(np.isfinite(r.x))
    # |u| is bounded by Pi / w (u relaxes towards Pi cos(theta) / w)
    assert np.abs(r.x).max() <= max(pi, 1e-300) * 1.0000001
    m2 = np.mean(np.cos(r.theta) ** 2)
    if d >= 10:   # noise dominates: angles near uniform, <m^2> = 1/2 (sampling error ~1e-2)
        assert m2 == pytest.approx(0.5, abs=0.03)
    if pi >= 50:  # frozen on the stable sets |theta| or |theta - pi| <= theta_0 = 0.142
        assert m2 > np.cos(T.rail_theta0(pi)) ** 2 - 0.01


# ----------------------------------------------------------------------------- weak-noise theory
def _folded_hist(theta, bins):
    return np.array([np.histogram(x, bins)[0] / x.size / np.diff(bins) for x in theta])


def _bin_average(f, bins):
    return np.array([np.mean(f(np.linspace(a, b, 51))) for a, b in zip(bins[:-1], bins[1:])])


def _below_threshold_check(pi, d, total, seed, replicas=16):
    r = simulate_rail(pi, d, dt=0.05, steps=int(total / 0.05), save_every=10, seed=seed,
                      replicas=replicas, scheme="heun")
    th = np.angle(np.exp(1j * r.theta))
    bins = np.linspace(-np.pi, np.pi, 19)
    h = _folded_hist(th, bins)
    mean, err = h.mean(0), h.std(0, ddof=1) / np.sqrt(replicas)
    pred = _bin_average(lambda x: T.rail_density_below(x, pi), bins)
    chi2 = np.mean(((mean - pred) / err) ** 2)
    chi2_uniform = np.mean(((mean - 1 / (2 * np.pi)) / err) ** 2)
    m2 = (np.cos(r.theta) ** 2).mean(1)
    z_m2 = (m2.mean() - T.rail_mean_m2(pi)) / (m2.std(ddof=1) / np.sqrt(replicas))
    return chi2, chi2_uniform, z_m2


def test_below_threshold_histogram_matches_p_star():
    """Pi = 0.7, D = 2e-3 (weak: D << (w - Pi)^2 = 0.09), 16 replicas of 3e4 time units.

    Measured over seeds 1-3: chi2/dof = 0.79, 1.22, 1.11 against p*, 36-44 against a uniform
    density; z of <m^2> = -1.8, -1.2, -1.4 (a small finite-D bias, under 2 sigma).
    """
    chi2, chi2_uniform, z_m2 = _below_threshold_check(0.7, 2e-3, 60 / 2e-3, seed=1)
    assert chi2 < 2.5            # 18 bins, errors estimated from 16 replicas
    assert chi2_uniform > 10     # the test discriminates p* from uniform angles
    assert abs(z_m2) < 4


@pytest.mark.slow
def test_below_threshold_histogram_matches_p_star_slow():
    """Pi = 0.9 (strong contrast of p*), D = 1e-4 as in the paper's Fig. 3b (about 60 s)."""
    chi2, chi2_uniform, z_m2 = _below_threshold_check(0.9, 1e-4, 40 / 1e-4, seed=4)
    assert chi2 < 3.0
    assert chi2_uniform > 30
    assert abs(z_m2) < 4


def _above_threshold_run(pi, d, total, seed, replicas=8):
    """Jump rate between the two sets of fixed points over the weak-noise prediction 4 D J,
    and the L1 distance of the folded angle histogram to the predicted density."""
    r = simulate_rail(pi, d, dt=0.05, steps=int(total / 0.05), save_every=10, seed=seed,
                      replicas=replicas, scheme="heun")
    th0 = T.rail_theta0(pi)
    c0 = 0.5 * np.cos(th0)
    rates = []
    for mm in np.cos(r.theta):
        s = np.where(mm > c0, 1, np.where(mm < -c0, -1, 0))   # hysteresis: count only full jumps
        s = s[s != 0]
        rates.append(np.count_nonzero(np.diff(s)) / r.t[-1])
    rates = np.array(rates)
    flux = T.rail_current(pi, d)[1]
    ratio, err = rates.mean() / (4 * flux), rates.std(ddof=1) / np.sqrt(replicas) / (4 * flux)
    a = np.abs(np.angle(np.exp(1j * r.theta)))
    a = np.minimum(a, np.pi - a)
    bins = np.linspace(0, np.pi / 2, 25)
    h = np.histogram(a.ravel(), bins)[0] / a.size / np.diff(bins) / 4
    pred = _bin_average(lambda x: T.rail_density_above(x, pi), bins)
    l1 = 4 * np.sum(np.abs(h - pred) * np.diff(bins))
    return ratio, err, l1


def test_above_threshold_current_and_density_converge_to_weak_noise_limit():
    """Pi = 2, w = 1. The weak-noise J and density are the D -> 0 limit; the measured
    corrections are large and slow, 1 - rate/(4 D J) = 0.64, 0.48, 0.35, 0.24, 0.16 at
    D = 1e-2, 3e-3, 1e-3, 3e-4, 1e-4 (local exponent 0.23 -> 0.38, towards the D^(1/3) of the
    edge dynamics), extrapolating to 1.03 +- 0.03 (see the slow test). Here: D = 3e-3 and 1e-3,
    8 replicas, ratio 0.51-0.53 and 0.65-0.66 over seeds 1-3 with errors 0.004-0.008.
    """
    r1, e1, l1a = _above_threshold_run(2.0, 3e-3, 60 / 3e-3, seed=1)
    r2, e2, l1b = _above_threshold_run(2.0, 1e-3, 60 / 1e-3, seed=1)
    assert r1 < r2 < 1.0
    assert r2 - r1 > 5 * np.hypot(e1, e2)          # really converging from below
    expo = np.log((1 - r2) / (1 - r1)) / np.log(1e-3 / 3e-3)
    assert 0.15 < expo < 0.45
    assert l1b < l1a                                # the density converges too
    expo_l1 = np.log(l1b / l1a) / np.log(1e-3 / 3e-3)
    assert 0.15 < expo_l1 < 0.6


@pytest.mark.slow
def test_above_threshold_current_extrapolates_to_prediction_slow():
    """D = 3e-4 and 1e-4 (measured ratios 0.758 +- 0.008 and 0.841 +- 0.006), extrapolated
    linearly in D^(1/3) to D = 0 (about 90 s)."""
    r1, e1, _ = _above_threshold_run(2.0, 3e-4, 200 / 3e-4, seed=5)
    r2, e2, _ = _above_threshold_run(2.0, 1e-4, 200 / 1e-4, seed=5)
    x1, x2 = 3e-4 ** (1 / 3), 1e-4 ** (1 / 3)
    r0 = r2 + (r2 - r1) * x2 / (x1 - x2)
    err0 = np.hypot(e2 * x1 / (x1 - x2), e1 * x2 / (x1 - x2))
    assert abs(r0 - 1) < 0.03 + 3 * err0


# ----------------------------------------------------------------------------- spectrum
def _peak_frequency(pi, d, steps, replicas, seed):
    r = simulate_rail(pi, d, dt=1e-2, steps=steps, save_every=10, seed=seed, replicas=replicas)
    f, s = welch(np.cos(r.theta), fs=10.0, nperseg=2 ** 12, axis=-1)
    s = s.mean(0)
    sel = f > 2 * f[1]
    ff, ss = f[sel], s[sel]
    k = int(np.argmax(ss))
    c = np.polyfit(ff[k - 4:k + 5], np.log(ss[k - 4:k + 5]), 2)   # log-parabola around the max
    assert c[0] < 0
    interior = ss[k] / s[1]
    return -c[1] / (2 * c[0]), interior


def test_rail_spectrum_peak_scales_like_d_one_third():
    """Pi = 5, w = 1 (paper Fig. 2d). D = 0.05, 0.2, 1, 8 replicas of 5e3 time units:
    exponents 0.334, 0.324, 0.347 over seeds 1-3 (D >= 0.05, where the peak is well formed)."""
    ds = np.array([0.05, 0.2, 1.0])
    peaks = []
    for d in ds:
        f, interior = _peak_frequency(5.0, d, 500_000, 8, seed=1)
        assert interior > 2.0          # an interior peak, above the low-frequency plateau
        peaks.append(f)
    expo = np.polyfit(np.log(ds), np.log(peaks), 1)[0]
    assert expo == pytest.approx(1 / 3, abs=0.05)
    assert abs(expo - 0.5) > 0.1       # not the sqrt(D) of the coarse-grained mode


@pytest.mark.slow
def test_rail_spectrum_peak_exponent_over_the_papers_range_slow():
    """D = 1e-2 ... 1 (7 values, 16 replicas): measured exponent 0.387 +- 0.012 over the full
    range (local slopes 0.62, 0.44, 0.38, 0.33, 0.33, 0.29: the weak peak at D ~ 1e-2 sits above
    the D^(1/3) law) and 1/3 within 0.03 for D >= 0.05."""
    ds = np.array([1e-2, 2e-2, 5e-2, 1e-1, 2e-1, 5e-1, 1.0])
    peaks = np.array([_peak_frequency(5.0, d, 1_000_000, 16, seed=7)[0] for d in ds])
    full = np.polyfit(np.log(ds), np.log(peaks), 1)[0]
    assert 0.3 < full < 0.45
    upper = np.polyfit(np.log(ds[2:]), np.log(peaks[2:]), 1)[0]
    assert upper == pytest.approx(1 / 3, abs=0.04)
