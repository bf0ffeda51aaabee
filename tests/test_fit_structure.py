"""``hexbug fit --structure ideal|measured|FILE`` on recordings of a ladder whose springs bend.

The data: ``Ladder(2, 12, bending=0.016, ring_radius=0.33)`` (omega_1^2 = 0.0253, twice the ideal
network's 0.0127), Pi = 0.3, D = 0.1. With the ideal structure the fit returns Pi and D about half
their true values and its goodness-of-fit check flags the misfit; with the measured structure it
recovers omega_1^2 and (Pi, D). The coverage over 50 seeds at 10^4 frames is the slow test (and the
``structure`` row of ``hexbug bench``, ``benchmarks/bench_structure.py``).
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from hexbug_tracking.errors import ParameterError
from hexbug_tracking.io.network import write_network
from hexbug_tracking.io.tracks import write_tracks
from hexbug_tracking.lattice import Ladder, normal_modes
from modelfit.fit.pipeline import fit_document, fit_tracks
from modelfit.model.simulate import simulate_ladder, trajectory_to_tracks

PI, D = 0.3, 0.1
REAL = dict(spacing=10.0, bending=0.016, ring_radius=0.33)


def _tracks(frames, seed):
    real = Ladder(2, 12, **REAL)
    traj = simulate_ladder(real, pi=PI, noise=D, n_steps=20 * (frames - 1), save_every=20, seed=seed, burn_in=4000)
    return trajectory_to_tracks(traj, real)


def test_ideal_structure_is_flagged_and_the_measured_one_recovers_omega1():
    table = _tracks(6000, seed=11)
    w1 = normal_modes(Ladder(2, 12, **REAL), k=1).omega2[0]
    ideal = fit_tracks(table, budget=8, seed=1, structure="ideal")
    assert ideal.omega1_squared == pytest.approx(0.012713, abs=1e-6)
    assert ideal.indirect.goodness_of_fit["model_describes_data"] is False       # flagged
    assert ideal.Pi.value < 0.6 * PI and ideal.D.value < 0.7 * D                  # about half the truth
    measured = fit_tracks(table, budget=8, seed=1, structure="measured")
    assert abs(measured.omega1_squared / w1 - 1) < 0.05
    assert abs(measured.Pi.value / PI - 1) < 0.1 and abs(measured.D.value / D - 1) < 0.03
    assert measured.indirect.goodness_of_fit["model_describes_data"] is True
    doc = fit_document(measured)
    assert doc["structure"]["used"] == "measured" and doc["structure"]["omega1_squared"] == measured.omega1_squared
    assert doc["structure"]["structure_fit"]["verdict"]["ideal_describes_data"] is False
    assert doc["ladder"]["width"] == 2 and "network" not in doc["ladder"]


def test_structure_file_and_bad_combinations(tmp_path):
    table = _tracks(1500, seed=12)
    path = write_network(Ladder(2, 12, **REAL), tmp_path / "real.toml")
    from_file = fit_tracks(table, budget=0, structure=path)
    assert from_file.omega1_squared == pytest.approx(normal_modes(Ladder(2, 12, **REAL), k=1).omega2[0], rel=1e-9)
    assert fit_document(from_file)["structure"]["used"] == str(path)
    assert abs(from_file.Pi.value / PI - 1) < 0.15
    with pytest.raises(ParameterError, match="drop --separate-stiffness"):
        fit_tracks(table, budget=0, structure="measured", separate_stiffness=True)
    with pytest.raises(ParameterError, match="has 36 nodes"):
        fit_tracks(table, budget=0, structure=Ladder(3, 12))
    with pytest.raises(ParameterError, match="'ideal', 'measured' or a network file"):
        fit_tracks(table, budget=0, structure=3)


def test_hexbug_fit_structure_on_the_command_line(tmp_path):
    tracks = write_tracks(_tracks(800, seed=13), tmp_path / "t.parquet")
    out = subprocess.run([sys.executable, "-m", "modelfit.cli", "fit", str(tracks), "-o", str(tmp_path / "FIT.json"),
                          "--budget", "0", "--structure", "measured"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    doc = json.loads((tmp_path / "FIT.json").read_text())
    assert doc["structure"]["used"] == "measured" and doc["structure"]["has_bending"] is True
    bad = subprocess.run([sys.executable, "-m", "modelfit.cli", "fit", str(tracks), "-o", str(tmp_path / "F.json"),
                          "--structure", "measured", "--prestretch", "1.5"], capture_output=True, text=True)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1 and "drop --prestretch" in bad.stderr


@pytest.mark.slow
def test_measured_structure_intervals_cover_the_truth_over_50_seeds():
    """50 seeds at 10^4 frames, budget 16: omega_1^2 within 5 % every time, Pi and D covered at the nominal rate
    (>= 44 of 50: 2.3 binomial standard deviations below 95 %)."""
    w1 = normal_modes(Ladder(2, 12, **REAL), k=1).omega2[0]
    hits_pi, hits_d = [], []
    for seed in range(50):
        r = fit_tracks(_tracks(10_000, seed=1000 + seed), budget=16, seed=1000 + seed, structure="measured")
        assert abs(r.omega1_squared / w1 - 1) < 0.05
        hits_pi.append(r.Pi.interval[0] <= PI <= r.Pi.interval[1])
        hits_d.append(r.D.interval[0] <= D <= r.D.interval[1])
    assert np.sum(hits_pi) >= 44 and np.sum(hits_d) >= 44, (np.sum(hits_pi), np.sum(hits_d))
