"""Step 2 of the fit: replicas through the simulator, bootstrap intervals, goodness of fit."""

import json

import numpy as np
import pytest
from _fitdata import L, W, simulated_tracks

from modelfit.fit.pipeline import fit_document, fit_tracks


@pytest.fixture(scope="module")
def model_data():
    return simulated_tracks(0.3, 0.1, frames=4000, save_every=20, seed=5)


def test_bootstrap_intervals_cover_and_the_model_describes_its_own_data(model_data):
    result = fit_tracks(model_data, budget=6, seed=1)
    ind = result.indirect
    assert ind.n_simulations == 6
    assert ind.Pi.interval[0] <= 0.3 <= ind.Pi.interval[1]
    assert ind.D.interval[0] <= 0.1 <= ind.D.interval[1]
    # replicas simulated with the recording's sampling: same frame count, same frame interval
    assert ind.simulation["frames"] == 4000 and ind.simulation["dt_model"] == pytest.approx(0.2, rel=1e-3)
    assert ind.goodness_of_fit["model_describes_data"] is True
    doc = fit_document(result)
    json.dumps(doc, allow_nan=False)
    for key in ("Pi", "D", "Pi_interval", "D_interval", "physical", "method", "cost", "diagnostics"):
        assert key in doc
    assert doc["cost"]["n_simulations"] == 6 and doc["cost"]["seconds_total"] > 0
    assert doc["theory"]["Pi_c"] == pytest.approx(2 * (0.012713 + doc["D"]), rel=1e-3)


def test_dead_hexbugs_are_not_described_by_the_model(model_data):
    """Six nodes whose polarities never move (dead batteries) are outside the model: the goodness of
    fit says so (|z| of the M_perp histogram and of <M_perp^2> far beyond the replicas' spread)."""
    table = model_data.copy()
    table.attrs = model_data.attrs
    th = table["theta"].to_numpy().reshape(-1, W * L).copy()
    th[:, :6] = th[0, :6]
    table["theta"] = th.ravel()
    result = fit_tracks(table, budget=6, seed=1)
    gof = result.indirect.goodness_of_fit
    assert gof["model_describes_data"] is False
    assert gof["p_value"] < 0.01
    assert "DOES NOT DESCRIBE" in gof["verdict"]


@pytest.mark.slow
def test_bootstrap_interval_coverage_over_seeds():
    """FIT.json's 95 % intervals (parametric bootstrap, budget 8) cover the truth in most of 20 seeds
    (nominal 95 %: >= 16 of 20 has probability 98 % for a correct interval)."""
    tables = simulated_tracks(0.3, 0.1, frames=3000, save_every=20, seed=515, replicas=20)
    hits_pi = hits_d = 0
    for i, t in enumerate(tables):
        r = fit_tracks(t, budget=8, seed=i)
        hits_pi += r.Pi.interval[0] <= 0.3 <= r.Pi.interval[1]
        hits_d += r.D.interval[0] <= 0.1 <= r.D.interval[1]
    print(f"bootstrap coverage over 20 seeds: Pi {hits_pi}/20, D {hits_d}/20")
    assert hits_pi >= 16 and hits_d >= 16


def test_leave_one_out_ks_equals_the_plain_two_sample_distance():
    from modelfit.fit.indirect import _ks, _ks_leave_one_out

    rng = np.random.default_rng(8)
    samples = [np.round(rng.normal(0.1 * i, 1.0, 300 + 17 * i), 1) for i in range(6)]  # ties on purpose
    plain = [_ks(s, np.concatenate(samples[:i] + samples[i + 1:])) for i, s in enumerate(samples)]
    assert np.allclose(_ks_leave_one_out(samples), plain, rtol=0, atol=1e-15)
    assert max(plain) > 0.1  # the shifted samples differ
