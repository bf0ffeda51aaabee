"""The structure measured from a recording (``hexbug structure``): known networks, known answers.

The recordings are simulated with a known network (the ideal ladder, a ladder whose springs bend
between finite rings, a triangular patch), so the true ``M`` (units of the longitudinal spring
constant) and ``kappa`` (1 in model units) are known exactly. Each hard case shows that it happened
(the regime of the record, the polarities frozen, modes the short record cannot resolve).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from hexbug_tracking.analysis import analyze_tracks
from hexbug_tracking.errors import TracksFileError
from hexbug_tracking.io.network import read_network
from hexbug_tracking.io.tracks import write_tracks
from hexbug_tracking.lattice import Ladder, dynamical_matrix, normal_modes
from hexbug_tracking.networks import TriangularLattice
from modelfit.fit.structure import RESOLVED_RTOL, infer_structure, measured_network
from modelfit.model.simulate import simulate_ladder, trajectory_to_tracks

#: A ladder whose springs bend between rings 0.66 spacings wide: omega_1^2 = 0.0253, twice the ideal 0.0127.
BENDING = dict(bending=0.016, ring_radius=0.33)


def _tracks(network, pi, noise, frames, *, seed=1, save_every=20, burn_in=4000, px_per_la=None):
    traj = simulate_ladder(network, pi=pi, noise=noise, n_steps=save_every * (frames - 1), save_every=save_every,
                           seed=seed, burn_in=burn_in)
    return trajectory_to_tracks(traj, network, px_per_la=px_per_la)


def test_bending_ladder_measured_in_the_oscillating_regime():
    real = Ladder(2, 12, spacing=10.0, **BENDING)
    table = _tracks(real, 0.15, 0.02, 4000)
    assert analyze_tracks(table).summary["regime"] == "oscillating"
    fit = infer_structure(table)
    truth = normal_modes(real).omega2
    assert truth[0] == pytest.approx(0.0253, abs=1e-4)
    w1 = fit.omega1_squared
    assert abs(w1.value / truth[0] - 1) < 0.01 and w1.se < 0.01 * w1.value
    assert fit.kappa.value == pytest.approx(1.0, abs=4 * fit.kappa.se + 1e-3)
    # the lowest 10 modes, each within 4 of its standard errors (plus 1 %: the candidate terms weigh the end
    # rings' pairs equally, the true network by their springs' end stiffness)
    err = np.abs(fit.omega2[:10] - truth[:10])
    assert np.all(err <= 4 * fit.omega2_se[:10] + 0.01 * truth[:10])
    assert fit.verdict["ideal_describes_data"] is False and "DOES NOT DESCRIBE" in fit.verdict["text"]
    bending = [fit.coefficients[k] for k in ("row-row 180", "row-rung 90", "row clamp")]
    assert all(c.interval[0] > 0 for c in bending)        # the bending terms are resolved, away from zero
    assert fit.coefficients["rung tension"].interval[0] < 0 < fit.coefficients["rung tension"].interval[1]
    m = dynamical_matrix(measured_network(fit)).toarray()
    np.testing.assert_allclose(np.linalg.eigvalsh(m), fit.omega2, rtol=1e-9)   # the network has the measured M


def test_bending_ladder_measured_below_threshold():
    """Pi = 0.02 < omega_1^2 (Pi_c = 2 (omega_1^2 + D) = 0.25): disordered, the structure still measurable."""
    real = Ladder(2, 12, spacing=10.0, **BENDING)
    table = _tracks(real, 0.02, 0.1, 4000, seed=2)
    assert analyze_tracks(table).summary["regime"] == "disordered"
    fit = infer_structure(table)
    w1 = normal_modes(real, k=1).omega2[0]
    assert abs(fit.omega1_squared.value / w1 - 1) < 0.01
    assert fit.verdict["ideal_describes_data"] is False


def test_ideal_network_describes_an_ideal_ladder():
    """On the paper's network: omega_1^2 = 0.0127 in units of the longitudinal spring constant, no bending."""
    table = _tracks(Ladder(2, 12, spacing=10.0), 0.053, 0.01, 3000, seed=3, px_per_la=10.0)
    fit = infer_structure(table)
    assert fit.omega1_squared.value == pytest.approx(0.012713, rel=0.01)
    assert fit.verdict["ideal_describes_data"] is True and fit.verdict["unresolved_modes"] == []
    for name in ("row-row 180", "row-rung 90", "row clamp"):    # candidate bending terms: nil (< 1e-3 of k;
        assert fit.coefficients[name].value < 1e-3                  # 0.3 to 0.8 for the bending network)
    assert fit.kappa.unit == "k/gamma" and fit.v0.unit == "px k/gamma"


def test_short_noisy_record_says_which_modes_it_cannot_resolve():
    """300 frames of a 4 x 8 ladder seen every 5 model time units with 3 px of localization noise."""
    from _fitdata import add_localization_noise

    real = Ladder(4, 8, spacing=10.0, **BENDING)
    table = add_localization_noise(_tracks(real, 0.1, 0.05, 300, save_every=500, px_per_la=10.0), 3.0, seed=4)
    fit = infer_structure(table)
    unresolved = fit.verdict["unresolved_modes"]
    assert unresolved and "cannot resolve" in fit.verdict["notes"][0]
    rel = fit.table["omega2_se"] / fit.table["omega2"]
    assert np.all(rel[fit.table["index"].isin(unresolved)] > RESOLVED_RTOL)
    assert fit.table["resolved"].iloc[0]                                         # the lowest mode is resolved
    assert abs(fit.omega2[0] / normal_modes(real, k=1).omega2[0] - 1) < 4 * rel.iloc[0]


def test_frozen_record_cannot_be_measured():
    """D = 0 after a transient: the polarities stop turning, the positions stop moving: nothing to regress."""
    table = _tracks(Ladder(2, 6, spacing=10.0), 0.1, 0.0, 200, burn_in=200_000)
    theta = table["theta"].to_numpy().reshape(200, -1)
    assert np.abs(np.diff(theta, axis=0)).max() < 1e-9                            # frozen indeed
    with pytest.raises(TracksFileError, match="frozen") as err:
        infer_structure(table)
    assert "\n" not in str(err.value)


def test_triangular_patch_measured():
    patch = TriangularLattice(3, spacing=10.0, bending=0.01, ring_radius=0.3)
    fit = infer_structure(_tracks(patch, 0.5, 0.05, 2000, seed=5))
    truth = normal_modes(patch).omega2
    assert set(fit.modes.kind) == {"x", "y"}
    np.testing.assert_allclose(fit.omega2[:6], truth[:6], rtol=0.02)
    assert fit.verdict["ideal_describes_data"] is False


def test_hexbug_structure_writes_its_files(tmp_path):
    real = Ladder(2, 8, spacing=10.0, **BENDING)
    path = write_tracks(_tracks(real, 0.2, 0.05, 1500, seed=6, px_per_la=10.0), tmp_path / "t.parquet")
    out = subprocess.run([sys.executable, "-m", "modelfit.cli", "structure", str(path), "-o", str(tmp_path / "s")],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "THE IDEAL NETWORK DOES NOT DESCRIBE THE RECORDING" in out.stdout
    doc = json.loads((tmp_path / "s" / "structure.json").read_text())
    assert doc["kappa"]["unit"] == "k/gamma" and math.isclose(doc["kappa"]["value"], 1.0, rel_tol=0.01)
    assert doc["omega1_squared"]["value"] == pytest.approx(normal_modes(real, k=1).omega2[0], rel=0.02)
    assert (tmp_path / "s" / "structure_modes.png").stat().st_size > 20_000
    table = (tmp_path / "s" / "modes.csv").read_text().splitlines()
    assert table[0].startswith("index,omega2,omega2_se,omega2_ideal") and len(table) == 1 + 2 * real.n_nodes
    net = read_network(tmp_path / "s" / "network_measured.toml")
    assert normal_modes(net, k=1).omega2[0] == pytest.approx(doc["omega1_squared"]["value"], rel=1e-9)


@pytest.mark.slow
def test_omega1_interval_coverage_over_seeds():
    """The jackknife 95 % interval of omega_1^2 covers the truth at the nominal rate (30 seeds, 3000 frames)."""
    real = Ladder(2, 12, spacing=10.0, **BENDING)
    truth = normal_modes(real, k=1).omega2[0]
    hits = []
    for seed in range(30):
        w1 = infer_structure(_tracks(real, 0.3, 0.1, 3000, seed=100 + seed)).omega1_squared
        hits.append(w1.interval[0] <= truth <= w1.interval[1])
    assert np.mean(hits) >= 0.8, np.mean(hits)
