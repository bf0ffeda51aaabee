"""The regime classifier (hexbug_tracking.regime): the four regimes of the paper and "undetermined",
on synthetic series with known dwell-time statistics and on simulated ladders of several lengths;
the spectral resolution chosen from the data; the false-peak rate on disordered records; the
``--skip`` / ``--burn-in`` transients."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hexbug_tracking import Ladder, normal_modes
from hexbug_tracking.errors import ParameterError
from hexbug_tracking.io.tracks import read_tracks, write_tracks
from hexbug_tracking.observables import polarizations
from hexbug_tracking.regime import MIN_DWELLS, REGULAR_CV, classify_regime, dwell_times
from hexbug_tracking.spectrum import find_hump, find_peak, welch_psd
from modelfit.cli import main
from modelfit.model.simulate import simulate_ladder, trajectory_to_tracks
from modelfit.sweeps.report_ladder import ou_false_peaks

LADDER = Ladder(2, 12)
OMEGA2 = float(normal_modes(LADDER, k=1).omega2[0])


def _telegraph(shape: float, n_dwells: int, seed: int, *, mean: float = 50.0, noise: float = 0.05):
    """Alternating +-0.8 dwells with gamma(shape) durations (CV = 1/sqrt(shape)), plus white noise."""
    rng = np.random.default_rng(seed)
    durations = np.maximum(1, np.round(rng.gamma(shape, mean / shape, n_dwells))).astype(int)
    x = np.concatenate([np.full(d, 0.8 * (-1) ** k) for k, d in enumerate(durations)])
    return x + noise * rng.standard_normal(len(x))


def _ladder_mperp(ratio, noise, duration, *, seed=1, transient=500.0, save=1.0):
    every = int(round(save / 0.01))
    steps = int(round(duration / 0.01)) // every * every
    traj = simulate_ladder(LADDER, pi=ratio * OMEGA2, noise=noise, n_steps=steps, save_every=every, seed=seed,
                           burn_in=int(round(transient / 0.01)))
    return polarizations(traj.theta)[1], 1.0 / save


# ----------------------------------------------------------------------------- dwell times and the crossover
def test_dwell_times_of_a_known_sequence():
    x = np.array([0.0, 0.5, 0.05, -0.5, -0.05, -0.6, 0.7, 0.7, 0.1, -0.4, 0.0])
    d = dwell_times(x, threshold=0.3, fs=2.0)
    assert d.reversals.tolist() == [3, 6, 9] and d.times.tolist() == [1.5, 1.5]
    assert d.mean == 1.5 and d.cv is None  # fewer than 3 dwell times: no CV
    assert d.reversal_frequency == pytest.approx(1 / 3)


@pytest.mark.parametrize("shape", [1.0, 4.0, 16.0])
def test_jackknife_error_of_the_cv_covers_the_truth(shape):
    """Over 200 seeds, |CV_hat - 1/sqrt(k)| < 2 jackknife errors in about 95 % of the records."""
    truth = 1 / np.sqrt(shape)
    inside = 0
    for seed in range(200):
        times = np.random.default_rng(seed).gamma(shape, 1.0, 60)
        idx = np.concatenate([[0], np.cumsum(np.maximum(1, np.round(times * 100)).astype(int))])
        x = np.zeros(idx[-1] + 1)
        for k in range(len(idx) - 1):
            x[idx[k]:idx[k + 1]] = (-1) ** k
        d = dwell_times(x, threshold=0.5)
        inside += abs(d.cv - truth) < 2 * d.cv_error
    assert 0.88 <= inside / 200 <= 0.99


@pytest.mark.parametrize("shape, regime", [(1.0, "stochastic-reversals"), (2.0, "stochastic-reversals"),
                                           (16.0, "oscillating"), (64.0, "oscillating")],
                         ids=["memoryless", "gamma2", "gamma16", "clock_like"])
def test_crossover_on_gamma_dwell_times_over_many_seeds(shape, regime):
    labels = [classify_regime(_telegraph(shape, 150, seed), fs=1.0, n_nodes=24).regime for seed in range(20)]
    assert labels.count(regime) >= 19, labels


def test_crossover_itself_is_undetermined_on_a_short_record():
    """CV = 0.5 (gamma of shape 4) with 20 dwell times: within two sampling errors of the crossover."""
    labels = []
    for seed in range(20):
        r = classify_regime(_telegraph(4.0, 22, seed), fs=1.0, n_nodes=24)
        assert abs(r.dwell.cv - REGULAR_CV) < 0.3
        labels.append(r.regime)
    assert labels.count("undetermined") >= 15, labels
    assert "within 2 sampling errors of the crossover" in r.reason


def test_too_few_reversals_is_undetermined_with_the_reason():
    r = classify_regime(_telegraph(64.0, MIN_DWELLS + 1, 3), fs=1.0, n_nodes=24)  # MIN_DWELLS - 1 complete ones
    assert r.regime == "undetermined" and "too short to tell" in r.reason
    assert r.summary["n_dwell_times"] == MIN_DWELLS - 1


def test_frozen_and_disordered_and_bad_input():
    rng = np.random.default_rng(5)
    assert classify_regime(np.full(3000, 0.9) + 0.01 * rng.standard_normal(3000), fs=1.0,
                           n_nodes=24).regime == "frozen-polarized"
    r = classify_regime(rng.normal(0, 1 / np.sqrt(48), 3000), fs=1.0, n_nodes=24)
    assert r.regime == "disordered" and r.summary["psd_nperseg_reason"].startswith("default")
    slow = np.repeat(rng.normal(0, 1 / np.sqrt(48), 6), 500)  # 6 independent values: too few to tell
    assert classify_regime(slow, fs=1.0, n_nodes=24).regime == "undetermined"
    with pytest.raises(ParameterError, match="gap-free"):
        classify_regime(np.array([0.1, np.nan, 0.2] * 10), fs=1.0, n_nodes=24)
    with pytest.raises(ParameterError, match="sampling rate"):
        classify_regime(np.zeros(100), fs=0.0, n_nodes=24)


# ----------------------------------------------------------------------------- simulated ladders
def test_simulated_ladder_regimes_and_record_lengths():
    """The issue's case: D = 1e-3, Pi = 4.17 omega_1^2. At 4000 time units (about 9 reversals) the
    default Welch segment (a quarter) resolves only 1e-3, about the oscillation frequency, and
    finds no peak (the hard case happens); the classifier lengthens the segment and finds it."""
    m, fs = _ladder_mperp(4.17, 1e-3, 4000.0)
    default = welch_psd(m, fs=fs)
    assert not find_peak(default.frequency, default.psd)
    r = classify_regime(m, fs=fs, n_nodes=24)
    assert r.regime == "oscillating", r.reason
    assert r.psd.nperseg > default.nperseg and 1.0e-3 < r.peak.frequency < 1.3e-3
    assert 7 <= r.summary["n_reversals"] <= 11
    short = classify_regime(m[:1200], fs=fs, n_nodes=24)  # ~2 reversals
    assert short.regime == "undetermined" and "too short" in short.reason
    long, fs = _ladder_mperp(4.17, 1e-3, 20000.0, seed=2)
    assert classify_regime(long, fs=fs, n_nodes=24).regime == "oscillating"
    frozen, fs = _ladder_mperp(4.17, 0.0, 2000.0)
    assert classify_regime(frozen, fs=fs, n_nodes=24).regime == "frozen-polarized"
    below, fs = _ladder_mperp(0.5, 3e-2, 4000.0)
    assert classify_regime(below, fs=fs, n_nodes=24).regime == "disordered"


@pytest.mark.slow
def test_simulated_stochastic_reversals_at_low_noise():
    """D = 1e-4, Pi = 1.2 omega_1^2: rare reversals with nearly memoryless dwell times (CV ~ 0.9)."""
    m, fs = _ladder_mperp(1.2, 1e-4, 300_000.0, save=5.0)
    r = classify_regime(m, fs=fs, n_nodes=24)
    assert r.regime == "stochastic-reversals", r.reason
    assert r.dwell.cv > 0.7 and r.summary["n_dwell_times"] >= 20


def test_false_peak_rate_on_disordered_records():
    """Disordered records with no spectral peak in truth (Ornstein-Uhlenbeck noise, correlation
    20-200 samples, 4096 samples, at the random level of N = 24): few peaks, no ordered label."""
    rates = ou_false_peaks(200)
    assert rates["peak_rate"] < 0.03 and rates["ordered_rate"] == 0 and rates["undetermined_rate"] < 0.1


@pytest.mark.slow
def test_false_peak_rate_on_disordered_records_many_seeds():
    """The number quoted in reports/paper/REPORT.md: a false peak in under 2 % of 2000 records."""
    rates = ou_false_peaks(2000)
    assert rates["peak_rate"] < 0.02 and rates["ordered_rate"] < 0.005 and rates["undetermined_rate"] < 0.1


# ----------------------------------------------------------------------------- the hump
def test_hump_of_a_noisy_broad_peak_over_many_seeds():
    """A log-normal hump (width 0.4 in ln f) at f0 under chi^2 noise: the largest bin is a spike,
    the fitted hump centre is within 5 % of f0 in every one of 30 records, unbiased to 1 %."""
    f = np.linspace(0.0, 2.0, 20001)
    errors = []
    for seed in range(30):
        f0 = 0.05 * 1.15 ** (seed % 10)
        truth = np.exp(-0.5 * (np.log(np.maximum(f, 1e-9) / f0) / 0.4) ** 2) + 0.02
        noisy = truth * np.random.default_rng(seed).chisquare(6, f.size) / 6
        spike = f[1 + np.argmax(noisy[1:])]
        hump = find_hump(f, noisy)
        errors.append(hump.frequency / f0 - 1)
        assert abs(errors[-1]) < 0.05 and hump.width == pytest.approx(0.4 * f0, rel=0.3), (seed, hump)
        assert abs(find_peak(f, noisy).width or 0) < 0.1 * hump.width or abs(spike / f0 - 1) > 0.05  # hard case
    assert abs(np.mean(errors)) < 0.01
    monotonic = 1.0 / (1.0 + (f / 0.1) ** 2) * np.random.default_rng(1).chisquare(6, f.size) / 6
    assert not find_hump(f, monotonic)


# ----------------------------------------------------------------------------- transients
def test_burn_in_equals_dropping_the_first_steps():
    ladder = Ladder(2, 4)
    full = simulate_ladder(ladder, pi=0.05, noise=1e-2, n_steps=600, save_every=10, seed=4)
    late = simulate_ladder(ladder, pi=0.05, noise=1e-2, n_steps=300, save_every=10, seed=4, burn_in=300)
    np.testing.assert_array_equal(late.theta, full.theta[30:])
    np.testing.assert_array_equal(late.u, full.u[30:])
    np.testing.assert_array_equal(late.t, full.t[30:])
    with pytest.raises(ParameterError, match="burn_in"):
        simulate_ladder(ladder, pi=0.05, noise=1e-2, n_steps=10, burn_in=-1)


def test_skip_drops_the_start_up_transient(tmp_path, capsys):
    """D = 0 from random orientations: the ladder polarizes within ~1000 time units; skipping them
    leaves a constant |M_perp|, frozen-polarized."""
    traj = simulate_ladder(LADDER, pi=4.17 * OMEGA2, noise=0.0, n_steps=400_000, save_every=100, seed=3)
    path = write_tracks(trajectory_to_tracks(traj, LADDER), tmp_path / "sim.parquet")
    assert main(["analyze", str(path), "-o", str(tmp_path / "all")]) == 0
    assert main(["analyze", str(path), "--skip", "2000", "-o", str(tmp_path / "late")]) == 0
    whole = json.loads((tmp_path / "all" / "summary.json").read_text())
    late = json.loads((tmp_path / "late" / "summary.json").read_text())
    assert late["n_frames_skipped"] == 2000 and late["skipped_time"] == 2000.0
    assert late["segment_n_frames"] == 2001 and whole["segment_n_frames"] == 4001
    assert late["regime"] == "frozen-polarized"
    m_late = json.loads((tmp_path / "late" / "summary.json").read_text())["rms_M_perp"]
    assert abs(late["mean_M_perp"]) == pytest.approx(m_late, rel=1e-6)  # constant: |mean| = rms
    assert abs(whole["mean_M_perp"]) < whole["rms_M_perp"] * (1 - 1e-3)  # the transient is in it
    capsys.readouterr()
    for bad, message in (("-5", "skip must be a duration >= 0"), ("9000", "drops the whole record")):
        assert main(["analyze", str(path), "--skip", bad, "-o", str(tmp_path / "x")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0]


def test_simulate_burn_in_cli(tmp_path, capsys):
    out = tmp_path / "s.parquet"
    assert main(["simulate", "--pi", "0.05", "--noise", "0.01", "--steps", "1000", "--save-every", "100",
                 "--seed", "1", "--burn-in", "50", "-o", str(out)]) == 0
    assert "t = 50 .. 60 gamma/k" in capsys.readouterr().out
    table = read_tracks(out)
    assert table["time"].min() == 50.0 and table["frame"].min() == 0
    assert main(["simulate", "--pi", "0.05", "--noise", "0.01", "--steps", "100", "--burn-in", "-1",
                 "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "burn_in must be >= 0" in err[0]
