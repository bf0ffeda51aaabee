"""Accuracy of the direct fit of Pi and D on synthetic recordings with known parameters.

Tolerances: each estimate must lie within 4 of its own standard errors of the truth (the
delete-a-block jackknife; 4 sigma keeps a correct estimator from failing by chance, < 1e-4), and the
standard errors must be small enough to make that a real statement (given per case). The spread of D
is checked against the floor sqrt(2/n) of a variance estimated from n Gaussian increments.
"""

import math

import numpy as np
import pytest
from _fitdata import PX_PER_LA, L, W, add_localization_noise, euler_reference, network, simulated_tracks

from hexbug_tracking.io.tracks import tracks_metadata
from modelfit.fit._kernels import grams_numba, grams_numpy
from modelfit.fit.direct import estimate_direct, fit_direct

OMEGA1_SQ = 0.012713

#: (Pi, D, largest allowed relative standard error of Pi): below and above Pi_c = 2 (omega_1^2 + D).
CASES = [
    pytest.param(0.02, 1e-3, 0.25, id="below_Pic_low_noise"),      # Pi_c = 0.027: Pi weakly determined
    pytest.param(0.053, 1e-3, 0.04, id="above_Pic_low_noise"),     # Pi_c = 0.027
    pytest.param(0.053, 6e-3, 0.08, id="above_Pic_paper_fig2"),    # Pi_c = 0.037
    pytest.param(0.15, 0.1, 0.08, id="below_Pic_high_noise"),      # Pi_c = 0.225
    pytest.param(0.3, 0.1, 0.04, id="above_Pic_high_noise"),       # Pi_c = 0.225
]


def _check(est, truth, max_rel_se, name):
    assert est, f"{name} flagged: {est.reason}"
    err = est.value - truth
    assert est.se <= max_rel_se * truth, f"{name}: relative se {est.se / truth:.3f} > {max_rel_se}"
    assert abs(err) <= 4 * est.se, f"{name} = {est.value:.5g}, truth {truth:.5g}, se {est.se:.2g}"
    lo, hi = est.interval
    assert lo <= est.value <= hi and math.isfinite(hi)


@pytest.mark.parametrize("pi, noise, max_rel_se", CASES)
def test_direct_fit_recovers_pi_and_d(pi, noise, max_rel_se):
    table = simulated_tracks(pi, noise, frames=10_000, save_every=20, seed=101)
    fit = fit_direct(table)
    _check(fit.Pi, pi, max_rel_se, "Pi")
    _check(fit.D, noise, 0.006, "D")          # D from 2.4e5 increments: floor sqrt(2/n) = 0.29 %
    kappa = fit.physical["kappa"]
    assert abs(kappa.value - 1.0) <= max(4 * kappa.se, 1e-3)    # model units: kappa = 1
    assert abs(fit.physical["l_a"].value - 1.0) <= 4 * fit.physical["l_a"].se
    assert fit.diagnostics["noise_correction"] is False          # exact tracks: no noise detected


def test_direct_fit_in_pixels_and_seconds_gives_the_same_dimensionless_numbers():
    """A camera scale and a time unit change v0, kappa, l_a, D_r but not Pi, D."""
    table = simulated_tracks(0.3, 0.1, frames=4000, save_every=20, seed=3)
    ref = fit_direct(table)
    scaled = table.copy()
    meta = tracks_metadata(table)
    scaled.attrs = {"metadata": meta.replace(units="px", time_unit="s", reference_positions=None,
                                             fps=meta.fps * 4.0)}  # 4 model time units per second
    scaled["x"] = scaled["x"] * 7.0 + 30.0
    scaled["y"] = scaled["y"] * 7.0 + 50.0
    scaled["time"] = scaled["time"] / 4.0
    fit = fit_direct(scaled)
    assert fit.physical["kappa"].value == pytest.approx(4.0 * ref.physical["kappa"].value, rel=3e-3)
    assert fit.physical["l_a"].value == pytest.approx(7.0 * ref.physical["l_a"].value, rel=0.05)
    assert fit.physical["v0"].unit == "px/s" and fit.physical["D_r"].unit == "rad^2/s"
    assert fit.Pi.value == pytest.approx(ref.Pi.value, rel=0.05)    # reference fitted instead of given
    assert fit.D.value == pytest.approx(ref.D.value, rel=2e-3)


def test_direct_fit_matches_a_plain_dense_euler_reference():
    """The estimator on data from an independent dense-matrix Euler loop (not modelfit.model.simulate)."""
    u, theta, frame_dt = euler_reference(0.3, 0.1, frames=1500, save_every=10, seed=7)
    net = network()
    fit = estimate_direct(net.positions[None] + u, theta, dt=frame_dt, network=net, reference=net.positions,
                          units="model", exact=True)
    _check(fit.Pi, 0.3, 0.08, "Pi")
    _check(fit.D, 0.1, 0.02, "D")


@pytest.mark.parametrize("sigma_px", [0.2, 0.5])
def test_localization_noise_is_corrected(sigma_px):
    """0.2 and 0.5 px on positions (10 px per l_a) and the matching angle noise: the corrected
    estimates stay within 4 se; the uncorrected D is biased by 2 sigma_theta^2 / (2 dt) (shown)."""
    pi, noise = 0.053, 1e-3
    clean = simulated_tracks(pi, noise, frames=10_000, save_every=20, seed=202, px_per_la=PX_PER_LA)
    table = add_localization_noise(clean, sigma_px, seed=5)
    fit = fit_direct(table)
    raw = fit_direct(table, noise_correction="off")
    assert fit.diagnostics["noise_correction"] is True
    _check(fit.Pi, pi, 0.05, "Pi")
    _check(fit.D, noise, 0.02, "D")
    sigma_theta = math.sqrt(2) * sigma_px / 60.0
    expected_bias = 2 * sigma_theta ** 2 / (2 * noise * 0.2)          # relative, dt = 0.2
    raw_bias = raw.D.value / noise - 1
    print(f"sigma = {sigma_px} px: D corrected {fit.D.value / noise - 1:+.4f}, uncorrected {raw_bias:+.4f} "
          f"(predicted {expected_bias:+.4f}); Pi corrected {fit.Pi.value / pi - 1:+.4f}")
    assert raw_bias == pytest.approx(expected_bias, rel=0.15, abs=4 * fit.D.se / noise)
    assert abs(raw_bias) > 4 * fit.D.se / noise                       # the correction matters
    assert fit.physical["sigma_theta"].value == pytest.approx(sigma_theta, rel=0.1)
    assert fit.physical["sigma_pos"].value == pytest.approx(sigma_px, rel=0.05)


def _spread_ratio(n_rep, frames, seed):
    tables = simulated_tracks(0.3, 0.1, frames=frames, save_every=20, seed=seed, replicas=n_rep)
    d = np.array([fit_direct(t).D.value for t in tables])
    n_inc = (frames - 1) * W * L
    return np.std(d / 0.1, ddof=1) / math.sqrt(2.0 / n_inc)


def test_spread_of_d_is_close_to_the_variance_floor():
    """Exact positions: sd of D over 40 replicas <= 1.3 sqrt(2/n) (n angular increments). With 40
    replicas a true ratio of 1 exceeds 1.3 with probability 0.5 %."""
    ratio = _spread_ratio(40, 1000, seed=303)
    print(f"sd(D)/floor = {ratio:.3f}")
    assert ratio <= 1.3


@pytest.mark.slow
def test_spread_of_d_is_close_to_the_variance_floor_long():
    ratio = _spread_ratio(40, 10_000, seed=304)
    print(f"sd(D)/floor = {ratio:.3f}")
    assert ratio <= 1.3


def test_gram_kernels_agree():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(300, 6))
    p = rng.normal(size=(300, 6))
    obs = (rng.random(300) > 0.1).astype(float)
    a = np.exp(-rng.uniform(0.01, 3, 6))
    w0, w1 = rng.uniform(0.1, 1, 6), rng.uniform(0.1, 1, 6)
    starts = np.array([0, 70, 150, 220])
    g1 = grams_numpy(q, p, obs, a, w0, w1, starts)
    g2 = grams_numba(q, p, obs, a, w0, w1, starts)
    np.testing.assert_allclose(g2, g1, rtol=1e-10, atol=1e-10)


@pytest.mark.slow
@pytest.mark.parametrize("pi, noise, max_rel_se", CASES)
def test_accuracy_and_coverage_over_seeds(pi, noise, max_rel_se):
    """The issue's targets over 40 seeds (1e4 frames, 24 nodes): median relative error <= 3 % (Pi)
    and <= 5 % (D) wherever the data can determine Pi to 3 % (median se <= 3 %); where they cannot
    (below Pi_c at low noise: median se 14 %) the median error must stay within its own median se.
    Nominal 95 % jackknife intervals cover the truth in 90-98 % of seeds (+- 2 binomial sd for 40
    seeds: 85-100 %). Measured (seed 909): median |error| of Pi 8.5 / 2.1 / 2.7 / 2.8 / 1.7 %, of D
    0.21-0.25 %, coverage Pi 1.00 / 0.90 / 0.90 / 0.95 / 0.97, D 0.95-0.97 (cases in CASES order)."""
    tables = simulated_tracks(pi, noise, frames=10_000, save_every=20, seed=909, replicas=40)
    fits = [fit_direct(t) for t in tables]
    pe = np.array([abs(f.Pi.value / pi - 1) if f.Pi else np.inf for f in fits])
    de = np.array([abs(f.D.value / noise - 1) for f in fits])
    pse = np.median([f.Pi.se / pi for f in fits])
    cov_pi = np.mean([f.Pi.interval[0] <= pi <= f.Pi.interval[1] for f in fits])
    cov_d = np.mean([f.D.interval[0] <= noise <= f.D.interval[1] for f in fits])
    print(f"Pi {pi} D {noise}: median err Pi {np.median(pe):.4f} (median se {pse:.4f}), D {np.median(de):.4f}; "
          f"coverage Pi {cov_pi:.2f} D {cov_d:.2f}")
    assert np.median(de) <= 0.05
    if pse <= 0.03:
        assert np.median(pe) <= 0.03
    else:
        assert np.median(pe) <= pse
    assert 0.85 <= cov_pi <= 1.0 and 0.85 <= cov_d <= 1.0


def test_separate_stiffness_factor_is_one_for_the_ideal_ladder():
    """Separate longitudinal / transverse rates on data from the ideal ladder: the factor is 1."""
    table = simulated_tracks(0.3, 0.1, frames=4000, save_every=20, seed=8)
    fit = fit_direct(table, separate_stiffness=True)
    factor = fit.physical["kappa_perp_factor"]
    assert abs(factor.value - 1.0) <= max(4 * factor.se, 2e-3)
    assert abs(fit.Pi.value - 0.3) <= 4 * fit.Pi.se


def test_softer_transverse_springs_are_seen_by_the_separate_factor():
    """A W = 1 chain stretched by 1.6 but fitted as the 1.28 ideal ladder: its transverse modes are
    (1 - 1/alpha) times the longitudinal ones, so the transverse rate factor is
    (1 - 1/1.6) / (1 - 1/1.28) = 1.71 while the longitudinal kappa stays 1 (the real-ladder case of
    a transverse stiffness that is not the ideal network's)."""
    from hexbug_tracking.lattice import Ladder
    from modelfit.model.simulate import simulate_ladder, trajectory_to_tracks

    net = Ladder(1, 12, 1.6, spacing=10.0)          # W = 1: every transverse mode is an in-phase mode
    traj = simulate_ladder(net, pi=0.15, noise=0.05, dt=0.01, n_steps=20 * 3999, save_every=20, seed=4)
    table = trajectory_to_tracks(traj, net)
    fit = fit_direct(table, network=Ladder(1, 12, 1.28), separate_stiffness=True)
    expected = (1 - 1 / 1.6) / (1 - 1 / 1.28)
    factor = fit.physical["kappa_perp_factor"]
    assert factor.value == pytest.approx(expected, rel=0.02)
    assert fit.physical["kappa"].value == pytest.approx(1.0, rel=0.01)


def test_numpy_engine_gives_the_same_fit():
    table = simulated_tracks(0.3, 0.1, frames=600, save_every=20, seed=12)
    a = fit_direct(table, engine="numba")
    b = fit_direct(table, engine="numpy")
    assert b.Pi.value == pytest.approx(a.Pi.value, rel=1e-9)
    assert b.D.value == pytest.approx(a.D.value, rel=1e-9)
    with pytest.raises(Exception, match="engine"):
        fit_direct(table, engine="gpu")


def test_replica_shortcuts_give_the_same_point_estimate():
    """Step 2's replicas are fitted without the jackknife and with the stiffness searched near a start:
    the same point estimates as the full direct fit."""
    table = simulated_tracks(0.3, 0.1, frames=1500, save_every=20, seed=4)
    full = fit_direct(table)
    start = math.log(full.physical["kappa"].value) + 0.1
    quick = fit_direct(table, jackknife=False, log_kappa_start=start)
    # the search stops within 1e-4 of the optimum in log kappa (refine_log_kappa); Pi and D, what the
    # replicas are fitted for, move by far less than their errors
    assert quick.physical["kappa"].value == pytest.approx(full.physical["kappa"].value, rel=1e-4)
    assert abs(quick.Pi.value - full.Pi.value) < 0.01 * full.Pi.se
    assert abs(quick.D.value - full.D.value) < 0.01 * full.D.se
    assert quick.Pi.se == 0.0 and full.Pi.se > 0


@pytest.mark.parametrize("frames, n_blocks", [(3000, 7), (50, 2)])
def test_angle_sums_kernel_equals_the_numpy_reference(frames, n_blocks):
    """The compiled angle-regression sums (one pass, no temporaries) against angle_regressor +
    angle_block_stats: unseen angles, block boundaries and an increment of exactly -pi included."""
    from modelfit.fit import _kernels

    rng = np.random.default_rng(frames)
    k = 48
    q, p = rng.normal(size=(frames, k)), rng.normal(size=(frames, k))
    phi = np.linalg.qr(rng.normal(size=(k, k)))[0]
    lam = np.exp(rng.uniform(-3, 1, k))
    a = np.exp(-lam * 0.2)
    theta = rng.uniform(-np.pi, np.pi, (frames, k // 2))
    theta[rng.random(theta.shape) < 0.05] = np.nan
    theta[5, 3], theta[6, 3] = np.pi, 0.0
    seen = np.isfinite(theta)
    starts = (np.arange(n_blocks) * frames) // n_blocks
    for n_lags in (1, _kernels.ANGLE_LAGS):
        fast = _kernels.angle_sums(q, p, theta, seen, phi, a, lam, 0.7, starts, engine="numba", n_lags=n_lags)
        ref = _kernels.angle_sums(q, p, theta, seen, phi, a, lam, 0.7, starts, engine="numpy", n_lags=n_lags)
        assert set(fast) == set(ref) == set(_kernels.angle_sum_names(n_lags))
        for name in _kernels.angle_sum_names(n_lags):
            assert fast[name].shape == (n_blocks,)
            np.testing.assert_allclose(fast[name], ref[name], rtol=1e-12, atol=1e-12 * np.abs(ref[name]).max())
        assert fast["n"].sum() == np.sum(seen[:-1] & seen[1:])
        k = n_lags  # the longest lag's pairs: both increments seen
        assert fast[f"n{k}"].sum() == np.sum(seen[:-1 - k] & seen[1:-k] & seen[k:-1] & seen[k + 1:])
