"""The paper report (modelfit.sweeps.report): its estimators against exact answers, the ramp task,
the sections on shrunken sweeps, the summary table, provenance and the refusal of a dirty tree."""

from __future__ import annotations

import subprocess
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hexbug_tracking.errors import ParameterError
from hexbug_tracking.lattice import Ladder, normal_modes
from modelfit.model import fixed_points, theory
from modelfit.model.simulate import simulate_ladder
from modelfit.sweeps import report, report_ladder, report_reduced
from modelfit.sweeps import sweep as sw
from modelfit.sweeps.estimators import crossing_point, linear_extrapolation, logistic_fit, power_law_fit
from modelfit.sweeps.tasks import ladder_ramp_task, resolve_ladder_ramp

ROOT = Path(__file__).resolve().parents[1]


class _Result:
    """A stand-in for SweepResult: a table and its curves."""

    def __init__(self, table, curves=None):
        self.table, self.curves = table, curves or {}


# ----------------------------------------------------------------------------- estimators
def test_estimators_against_exact_answers():
    x = np.linspace(0.0, 4.0, 9)
    assert crossing_point(x, x ** 2, 5.0) == pytest.approx(2.0 + (5.0 - 4.0) / (6.25 - 4.0) * 0.5, rel=1e-12)
    assert np.isnan(crossing_point(x, -x, 1.0))
    d = np.geomspace(1e-4, 1e-1, 7)
    slope, err, prefactor = power_law_fit(d, 3.0 * d ** 0.5)
    assert (slope, prefactor) == (pytest.approx(0.5, abs=1e-12), pytest.approx(3.0, rel=1e-10)) and err < 1e-10
    assert np.isnan(power_law_fit(d[:2], d[:2])[0])
    value, error, b, _ = linear_extrapolation([1.0, 2.0, 3.0], [3.0, 5.0, 7.0], [0.1, 0.1, 0.1], at=0.0)
    assert (value, b) == (pytest.approx(1.0), pytest.approx(2.0))
    # the error of the intercept of a 3-point line with unit spacing: sigma sqrt(sum x^2 / (n sum (x - xbar)^2))
    assert error == pytest.approx(0.1 * np.sqrt(14 / (3 * 2)))


def test_scale_sweep_keeps_transients_segments_and_seeds():
    sweep = sw.load_sweep(ROOT / "sweeps" / "fig3_noise.toml")
    half = report.scale_sweep(sweep, duration=0.5, replicas=3)
    assert half.run["duration"] == sweep.run["duration"] / 2 and half.run["transient"] == sweep.run["transient"]
    assert half.replicas == 3 * sweep.replicas and half.output["segment"] == sweep.output["segment"]
    assert report.scale_sweep(sweep, duration=0.1).output["segment"] == sweep.run["duration"] * 0.1 / 2
    # the same grid point keeps its seed in a scaled sweep (only the run settings change)
    assert sw.expand_tasks(half)[0].seed == sw.expand_tasks(sweep)[0].seed


def test_weighted_power_law_error_covers_the_truth_over_many_seeds():
    d = np.geomspace(1e-4, 1e-2, 5)
    inside = 0
    for seed in range(300):
        rng = np.random.default_rng(seed)
        err = 0.02 * d ** 0.5
        y = d ** 0.5 + err * rng.standard_normal(d.size)
        b, be, _ = power_law_fit(d, y, err)
        inside += abs(b - 0.5) < 2 * be
    assert 0.92 < inside / 300 < 0.98


def test_logistic_width_is_recovered_with_its_error():
    x = np.linspace(1.0, 4.0, 13)
    inside = 0
    for seed in range(100):
        rng = np.random.default_rng(seed)
        truth = 0.1 + 0.7 / (1 + np.exp(-(x - 2.2) / 0.25))
        fit = logistic_fit(x, truth + 0.01 * rng.standard_normal(x.size), np.full(x.size, 0.01))
        inside += abs(fit["width"] - 0.25) < 2 * fit["width_err"]
        assert fit["centre"] == pytest.approx(2.2, abs=0.05)
    assert inside >= 88
    assert np.isnan(logistic_fit(x[:4], x[:4])["width"])


def test_onset_extrapolation_recovers_a_square_root_law():
    """f_osc(Pi) = omega_1 sqrt(D) / 2 pi (1 + 0.3 x) at six distances x, 4 noisy replicas: the
    extrapolated f*_osc has exponent 1/2, the fixed-distance ones too (the law is separable)."""
    omega2 = 0.012713
    rng = np.random.default_rng(3)
    rows = []
    for d in np.geomspace(1e-4, 1e-2, 5):
        for x in (0.25, 0.5, 0.75, 1.0, 1.5, 2.0):
            for r in range(4):
                f = np.sqrt(omega2 * d) / (2 * np.pi) * (1 + 0.3 * x) * (1 + 0.01 * rng.standard_normal())
                rows.append({"D": d, "Pi": 2 * (omega2 + d) + x * omega2, "Pi_c": 2 * (omega2 + d), "omega2": omega2,
                             "peak_frequency": f, "status": "ok", "replica": r})
    _, onset_rows, _, choices = report_ladder._onset_analysis(_Result(pd.DataFrame(rows)), omega2)
    assert all(r["linear / CG"] == pytest.approx(1.0, abs=0.02) for r in onset_rows)
    for c in choices:
        assert abs(c["exponent"] - 0.5) < 3 * c["+-"] + 1e-3, c


def test_size_analysis_recovers_a_width_law():
    rng = np.random.default_rng(4)
    x = np.array([1.0, 1.4, 1.7, 1.9, 2.0, 2.1, 2.2, 2.3, 2.4, 2.6, 2.8, 3.2, 4.17])
    rows = []
    for n, (w, length) in {6: (1, 6), 24: (2, 12), 54: (3, 18), 96: (4, 24), 150: (5, 30)}.items():
        width = 0.6 * (n / 24) ** -0.5
        for r in range(4):
            y = 1 / np.sqrt(2 * n) + 0.7 / (1 + np.exp(-(x - 2.2) / width)) + 0.005 * rng.standard_normal(x.size)
            rows += [{"N": n, "width": w, "length": length, "Pi_over_omega2": xi, "rms_M_perp": yi, "replica": r,
                      "status": "ok"} for xi, yi in zip(x, y)]
    result = report_ladder._size_analysis(_Result(pd.DataFrame(rows)))
    widths = np.array([r["width (omega_1^2)"] for r in result])
    errs = np.array([r["+-"] for r in result])
    slope, slope_err, _ = power_law_fit([r["N"] for r in result], widths, errs)
    assert slope == pytest.approx(-0.5, abs=max(3 * slope_err, 0.05))


def test_current_from_the_exact_weak_noise_density_is_the_predicted_one():
    """eq:current applied to eq:pred_1-2 (the weak-noise density at Pi = 2) gives D J on
    (theta_1, theta_0) and 0 below theta_1: the estimator of Fig. 5e on its exact input."""
    theta = np.linspace(-np.pi, np.pi, 7201, endpoint=False) + np.pi / 7200
    x, j = report_reduced.rail_current_from_density(theta, theory.rail_density(theta, 2.0), 2.0, 1e-3)
    big_j = theory.rail_current(2.0, 1e-3)[0]
    th0, th1 = theory.rail_theta0(2.0), theory.rail_theta1(2.0)
    mid = (x > th1 + 0.05) & (x < th0 - 0.1)
    assert np.median(j[mid]) / 1e-3 == pytest.approx(big_j, rel=0.02)
    assert np.max(np.abs(j[x < th1 - 0.05])) / 1e-3 < 0.02 * big_j


def test_linearized_eigenvalues_match_the_eigenvalue_problem():
    for pi in (0.5, 2.0, 2.02, 3.0):
        np.testing.assert_allclose(report_reduced.linearized_eigenvalues(pi, 1e-2), theory.eigenvalues(pi, 1e-2),
                                   atol=1e-8)


# ----------------------------------------------------------------------------- the ramp task
def test_ramp_continues_each_step_from_the_previous_state():
    point = resolve_ladder_ramp({"width": 2, "length": 4, "prestretch": 1.28, "ramp_from": 1.0, "ramp_to": 3.0,
                                 "ramp_points": 3, "D": 1e-3})
    run = {**sw.RUN_DEFAULTS, "duration": 20.0, "transient": 10.0, "save_every": 10}
    out = ladder_ramp_task(point, seed=5, run=run, output=dict(sw.OUTPUT_DEFAULTS))
    ramp = out["curves"]["ramp"]
    assert ramp["direction"].tolist() == ["up"] * 3 + ["down"] * 3
    np.testing.assert_allclose(ramp["Pi_over_omega2"], [1, 2, 3, 3, 2, 1])
    # the same chain by hand: each step from the final (u, n) of the previous one, its own stream
    network = Ladder(2, 4)
    streams = np.random.SeedSequence(5).spawn(6)
    theta0 = u0 = None
    for k, ratio in enumerate(ramp["Pi_over_omega2"]):
        traj = simulate_ladder(network, pi=ratio * point["omega2"], noise=1e-3, n_steps=2000, save_every=10,
                               seed=streams[k], burn_in=1000, theta0=theta0, u0=u0)
        theta0, u0 = np.arctan2(traj.n_final[:, 1], traj.n_final[:, 0]), traj.u_final.reshape(-1, 2)
        m_perp = np.mean(np.sin(traj.theta), axis=1)
        assert ramp["rms_M_perp"][k] == pytest.approx(np.sqrt(np.mean(m_perp ** 2)), rel=1e-12)
    assert out["observables"]["ramp_rate"] == pytest.approx(1.0 / 30.0)
    with pytest.raises(ParameterError, match="ramp_from < ramp_to"):
        resolve_ladder_ramp({**point, "ramp_from": 3.0, "ramp_to": 1.0})


# ----------------------------------------------------------------------------- sections and the report
def _shrunken(tmp_path, name, grid, *, duration=50.0, **extra):
    data = tomllib.loads((ROOT / "sweeps" / f"{name}.toml").read_text())
    data["run"].update(duration=duration, transient=min(data["run"]["transient"], 10.0))
    data["output"]["segment"] = min(data["output"].get("segment", 0.0), duration / 2)
    data["sweep"]["replicas"] = extra.get("replicas", 1)
    data["grid"] = grid
    (tmp_path / f"{name}.toml").write_text(_toml(data))


def _toml(data) -> str:
    def value(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return f'"{v}"'
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{a} = {value(b)}" for a, b in v.items()) + " }"
        return repr(v)
    return "\n".join(f"[{s}]\n" + "\n".join(f"{k} = {value(v)}" for k, v in vals.items()) for s, vals in data.items())


def test_fig1_section_on_shrunken_width_sweeps(tmp_path):
    """Fig. 1 end to end on short runs: the three sweeps, their figures, the threshold-gap claim."""
    _shrunken(tmp_path, "fig1_width", {"width": [2, 3, 4], "Pi": [0.07], "D": [0.002]})
    _shrunken(tmp_path, "fig1_width_scan", {"width": [2, 3, 4], "Pi": [0.07], "D": [0.002]})
    _shrunken(tmp_path, "fig1_threshold", {"width": [3, 4], "Pi_minus_Pic": [-1.0, 0.0, 1.0], "D": [0.002]})
    text = report.write_report(tmp_path / "report", only=["fig1"], serial=True, sweeps_dir=tmp_path,
                               progress=False).read_text()
    for png in ("fig1.png", "fig1_threshold.png"):
        assert (tmp_path / "report" / png).stat().st_size > 20_000
    section = text[text.index("## Fig. 1"):]
    assert "**How far apart the thresholds must be**" in section and "| disordered up to |" in section
    assert "15/8 = 1.875" in section
    summary = text[text.index("## Summary"):text.index("## Fig. 1")]
    assert "the width's transverse stiffness puts W = 4 below threshold" in summary


def test_report_on_shrunken_reduced_model_sweeps(tmp_path):
    """Figs. 4-6 end to end on cheap runs; the summary table has a row per claim."""
    _shrunken(tmp_path, "fig6_cg", {"D": [0.1, 0.01], "Pi_minus_Pic": [0.005, 0.01, 0.02, 0.05, 0.2]})
    _shrunken(tmp_path, "fig4_5_rail", {"D": [0.01, 0.1], "Pi": [0.9, 2.0, 5.0]}, replicas=2)
    _shrunken(tmp_path, "fig4_5_rail_weak", {"D": [1e-3], "Pi": [0.9, 2.0, 5.0]})
    _shrunken(tmp_path, "fig4_5_rail_noise", {"Pi": [5.0], "D": [0.03, 0.1, 0.3]}, replicas=2)
    _shrunken(tmp_path, "fig4_rail_series", {"Pi": [0.9, 5.0], "D": [0.1]})
    path = report.write_report(tmp_path / "report", only=["fig4", "fig5", "fig6"], serial=True,
                               sweeps_dir=tmp_path, progress=False)
    text = path.read_text()
    assert text.startswith("<!-- provenance: commit=")
    assert text.index("## Fig. 4") < text.index("## Fig. 5") < text.index("## Fig. 6")
    for png in ("fig4.png", "fig5.png", "fig6.png"):
        assert (tmp_path / "report" / png).stat().st_size > 20_000
    summary = text[text.index("## Summary"):text.index("## Fig. 4")]
    assert summary.count("\n| ") >= 11  # header + one row per claim
    for verdict in ("reproduced", "differs"):
        assert f"| {verdict} |" in summary
    # the coarse-grained limit cycle at D = 0.1 against the corrected normal form
    row = [line for line in text.splitlines() if line.startswith("| 0.1 |") and "vs" in line][0]
    assert float(row.split("|")[4]) == pytest.approx(1.0, abs=0.05)
    with pytest.raises(ParameterError, match=r"unknown figure 'fig9'"):
        report.write_report(tmp_path / "r2", only=["fig9"], serial=True, sweeps_dir=tmp_path)


def test_fixed_point_thresholds_of_the_orthogonal_states_are_omega_min_squared():
    """All 2^N states orthogonal to the lowest mode (N = 8, enumerated) destabilize at omega_min^2,
    every random state later; the Jacobian has N zero eigenvalues and one positive just above."""
    ladder = Ladder(2, 4)
    w1 = float(normal_modes(ladder, k=1).omega2[0])
    s = fixed_points.survey_fixed_points(ladder, n_random=300, seed=3)
    assert s.orthogonal_enumerated and s.n_states == 256
    np.testing.assert_allclose(s.orthogonal_thresholds, w1, rtol=1e-12)
    assert s.random_thresholds.min() > 1.05 * w1 and s.max_threshold >= s.random_thresholds.max()
    theta = np.random.default_rng(0).uniform(-np.pi, np.pi, 8)
    pc = fixed_points.stability_threshold(ladder, theta)
    for factor, n_positive in ((0.99, 0), (1.01, 1)):
        ev = np.linalg.eigvals(fixed_points.jacobian(ladder, theta, pi=factor * pc))
        assert np.sum(np.abs(ev) < 1e-10) == 8 and np.sum(ev.real > 1e-10) == n_positive


@pytest.mark.slow
def test_fixed_points_section(tmp_path):
    section = report_ladder.section_fixed_points({}, tmp_path)
    assert [c.verdict for c in section.claims] == ["reproduced"] * 3, [c.why for c in section.claims]
    assert (tmp_path / "fixed_points.png").stat().st_size > 20_000


def _ladder_rows(**kw):
    base = {"status": "ok", "width": 2, "length": 12, "N": 24, "omega2": 0.012713, "replica": 0}
    return {**base, **kw}


def test_hysteresis_section_on_a_synthetic_ramp(tmp_path):
    """Two ramps, one with equal branches (no hysteresis) and one with a shifted down branch."""
    tasks, ramps = [], []
    for d, shift in ((1e-4, 0.0), (1e-3, 0.3)):
        for r in range(4):
            tid = f"{d}-{r}"
            tasks.append(_ladder_rows(task_id=tid, D=d, replica=r, ramp_rate=1e-5, step_time=25000.0))
            x = np.linspace(1.0, 4.0, 13)
            rng = np.random.default_rng(r)
            for direction, xs in (("up", x), ("down", x[::-1])):
                centre = 2.2 - (shift if direction == "down" else 0.0)
                y = 0.15 + 0.6 / (1 + np.exp(-(xs - centre) / 0.2)) + 0.005 * rng.standard_normal(xs.size)
                ramps.append(pd.DataFrame({"task_id": tid, "direction": direction, "Pi_over_omega2": xs,
                                           "rms_M_perp": y}))
    result = _Result(pd.DataFrame(tasks), {"ramp": pd.concat(ramps, ignore_index=True)})
    section = report_ladder.section_hysteresis({"hysteresis": result}, tmp_path)
    assert (tmp_path / "hysteresis.png").is_file()
    assert section.claims[0].verdict == "differs"
    rows = [line for line in section.body.splitlines() if line.startswith("| 0.0001") or line.startswith("| 0.001")]
    p_equal, p_shifted = (float(r.split("|")[6]) for r in rows)
    area = float(rows[1].split("|")[4])
    assert p_equal > 0.05 and p_shifted < 1e-3
    assert area == pytest.approx(-0.6 * 0.3, rel=0.1)  # down stays ordered 0.3 omega_1^2 longer: up - down < 0


# ----------------------------------------------------------------------------- provenance
def _git(cwd, *args):
    return subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True, check=True).stdout


def test_provenance_sees_changes_outside_reports_only(tmp_path):
    _git(tmp_path, "init", "-q")
    (tmp_path / "reports").mkdir()
    (tmp_path / "code.py").write_text("x = 1\n")
    (tmp_path / "reports" / "REPORT.md").write_text("old\n")
    _git(tmp_path, "add", ".")
    _git(tmp_path, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "first")
    prov = report.provenance(tmp_path)
    assert len(prov["commit"]) == 40 and not prov["dirty"]
    (tmp_path / "reports" / "REPORT.md").write_text("new\n")
    assert not report.provenance(tmp_path)["dirty"]  # the report itself may differ
    (tmp_path / "code.py").write_text("x = 2\n")
    prov = report.provenance(tmp_path)
    assert prov["dirty"] and prov["changed"] == ["code.py"]


def test_committed_report_is_refused_from_a_dirty_tree_and_marked_with_allow_dirty(tmp_path, monkeypatch):
    committed = tmp_path / "paper"
    monkeypatch.setattr(report, "COMMITTED_REPORT", committed)
    # a section that runs no sweep (fig1 now runs sweeps/fig1_width.toml): provenance is what is tested here
    monkeypatch.setitem(report.FIGURES, "fig1", ())
    monkeypatch.setitem(report.SECTIONS, "fig1", lambda res, outdir: report.Section("Fig. 1", "", []))
    monkeypatch.setattr(report, "provenance", lambda root=None: {"commit": "a" * 40, "dirty": True,
                                                                  "changed": ["modelfit/x.py"]})
    with pytest.raises(ParameterError, match="must be built from a clean checkout.*modelfit/x.py"):
        report.write_report(committed, only=["fig1"], serial=True)
    text = report.write_report(committed, only=["fig1"], serial=True, allow_dirty=True).read_text()
    lines = text.splitlines()
    assert lines[0] == f"<!-- provenance: commit={'a' * 40} scale=1 dirty=true -->"
    assert lines[1].startswith("**WARNING: built from a dirty tree**")
    quick = report.write_report(tmp_path / "elsewhere", only=["fig1"], serial=True, scale=0.5).read_text()
    assert "scale=0.5" in quick.splitlines()[0] and "**Not the default report**" in quick
