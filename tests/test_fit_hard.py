"""Hard cases of the fit: zero noise, frozen data, few frames, gaps, a missing node, bad input."""

import json
import math

import numpy as np
import pytest
from _fitdata import PX_PER_LA, add_localization_noise, network, simulated_tracks

from hexbug_tracking.errors import ParameterError, TracksFileError
from modelfit.fit.direct import estimate_direct, fit_direct
from modelfit.fit.pipeline import fit_document, fit_tracks, format_fit


def _no_nan(doc):
    text = json.dumps(doc, allow_nan=False)      # raises on NaN / inf
    assert "NaN" not in text


def test_zero_noise_gives_d_zero_with_an_upper_bound():
    """D = 0 from a random start: the transient determines Pi; D >= 0 with a finite upper bound."""
    table = simulated_tracks(0.053, 0.0, frames=3000, save_every=20, seed=1)
    fit = fit_direct(table)
    assert fit.D.value >= 0 and fit.D.interval[0] == 0.0
    assert math.isfinite(fit.D.interval[1]) and fit.D.interval[1] < 1e-6
    assert fit.Pi and fit.Pi.value == pytest.approx(0.053, rel=0.01)
    _no_nan(fit_document(fit_tracks(table, budget=0)))


def test_zero_noise_frozen_polarized_with_localization_noise():
    """Frozen-polarized D = 0 state seen through 0.2 px noise: Pi not identifiable, D bounded."""
    table = simulated_tracks(0.053, 0.0, frames=3000, save_every=20, seed=1, burn_frames=3000,
                             px_per_la=PX_PER_LA)
    fit = fit_direct(add_localization_noise(table, 0.2, seed=1))
    assert not fit.Pi and fit.Pi.value is None and math.isinf(fit.Pi.interval[1])
    assert "not" in fit.Pi.reason
    assert fit.D.value >= 0 and fit.D.interval[0] == 0.0 and math.isfinite(fit.D.interval[1])


def test_frozen_polarities_flag_pi():
    """Pi << omega_1^2 and D = 1e-7: the polarities barely move; through 0.2 px noise Pi is flagged."""
    table = simulated_tracks(0.005, 1e-7, frames=3000, save_every=20, seed=1, burn_frames=500,
                             px_per_la=PX_PER_LA)
    fit = fit_direct(add_localization_noise(table, 0.2, seed=1))
    assert not fit.Pi
    assert fit.Pi.interval == (0.0, math.inf)
    # through the simulator: the direct estimate's spread over replicas covers every Pi up to above
    # the threshold, so Pi stays not identifiable, with that reason
    result = fit_tracks(add_localization_noise(table, 0.2, seed=1), budget=4)
    doc = fit_document(result)
    _no_nan(doc)
    assert doc["Pi"] is None and doc["Pi_interval"] == [0.0, None] and doc["Pi_identifiable"] is False
    assert "compatible with every Pi" in doc["Pi_reason"] and doc["interval_method"].startswith("Neyman")
    assert result.indirect.n_simulations == 6 * 3
    assert "not identifiable" in format_fit(result)


def test_constant_recording_is_flagged_not_nan():
    table = simulated_tracks(0.053, 1e-3, frames=300, save_every=20, seed=1)
    first = table[table["frame"] == 0]
    for c in ("x", "y", "theta"):
        table[c] = np.tile(first[c].to_numpy(), 300)
    fit = fit_direct(table)
    assert not fit.Pi and not fit.physical["kappa"]
    assert fit.D.value == 0.0 and fit.D.interval == (0.0, 0.0)
    assert "never move" in fit.D.reason
    _no_nan(fit_document(fit_tracks(table, budget=0)))


def test_fifty_frames():
    """50 frames: a finite estimate with honest (wide) intervals that contain the truth, and a warning."""
    table = simulated_tracks(0.3, 0.1, frames=50, save_every=20, seed=1)
    fit = fit_direct(table)
    assert any("50 complete frames" in w for w in fit.diagnostics["warnings"])
    for est, truth in ((fit.Pi, 0.3), (fit.D, 0.1)):
        lo, hi = est.interval
        assert lo <= truth <= hi
    assert fit.Pi.se / 0.3 > 5 * fit.D.se / 0.1            # Pi much less certain than D
    _no_nan(fit.to_dict())


def test_too_few_frames_fail_with_reason():
    table = simulated_tracks(0.3, 0.1, frames=12, save_every=20, seed=1)
    fit = fit_direct(table)
    assert not fit.Pi and not fit.D and "too few frames" in fit.Pi.reason
    _no_nan(fit_document(fit_tracks(table, budget=0)))


def test_nan_gaps():
    """3 % missing detections at random and a 5-frame hole in every node: still within 4 se."""
    table = simulated_tracks(0.3, 0.1, frames=6000, save_every=20, seed=2)
    rng = np.random.default_rng(0)
    mask = (rng.random(len(table)) < 0.03) | table["frame"].between(1000, 1004).to_numpy()
    table.loc[mask, ["x", "y", "theta"]] = np.nan
    fit = fit_direct(table)
    assert fit.diagnostics["interpolated_samples"] > 0
    assert abs(fit.Pi.value - 0.3) <= 4 * fit.Pi.se
    assert abs(fit.D.value - 0.1) <= 4 * fit.D.se


def test_one_node_missing():
    """A node never seen: rebuilt quasi-statically for the position equation, said in a warning;
    Pi within 10 %, D within 3 % (the rebuilt node biases the fit a little: no 4-se claim)."""
    table = simulated_tracks(0.3, 0.1, frames=6000, save_every=20, seed=2)
    table.loc[table["node"] == 5, ["x", "y", "theta"]] = np.nan
    fit = fit_direct(table)
    assert fit.diagnostics["rebuilt_nodes"] == [5]
    assert any("node(s) [5]" in w for w in fit.diagnostics["warnings"])
    assert fit.Pi.value == pytest.approx(0.3, rel=0.10)
    assert fit.D.value == pytest.approx(0.1, rel=0.03)


def test_bad_input():
    net = network()
    pos = np.zeros((30, 24, 2))
    th = np.zeros((30, 24))
    with pytest.raises(ParameterError, match="sampling interval"):
        estimate_direct(pos, th, dt=-1.0, network=net)
    with pytest.raises(ParameterError, match="noise_correction"):
        estimate_direct(pos, th, dt=1.0, network=net, noise_correction="maybe")
    with pytest.raises(ParameterError, match="do not match"):
        estimate_direct(pos[:, :5], th[:, :5], dt=1.0, network=net)
    one = simulated_tracks(0.3, 0.1, frames=2, save_every=20, seed=1)
    with pytest.raises(TracksFileError, match="single frame"):
        fit_direct(one[one["frame"] == 0])
    table = simulated_tracks(0.3, 0.1, frames=200, save_every=20, seed=1)
    with pytest.raises(ParameterError, match="budget"):
        fit_tracks(table, budget=2)
