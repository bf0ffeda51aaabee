"""``hexbug fit`` and ``hexbug compare`` on files: plain CSV, FIT.json, figures, errors."""

import json
from pathlib import Path

import pytest
from _fitdata import simulated_tracks

from hexbug_tracking.io.tracks import read_tracks, tracks_metadata, write_tracks
from modelfit.cli import main


@pytest.fixture(scope="module")
def plain_csv(tmp_path_factory):
    """A plain CSV with only the tracks columns (no sidecar, no reference): dt from 'time'."""
    table = simulated_tracks(0.3, 0.1, frames=3000, save_every=20, seed=9, px_per_la=10.0)
    path = tmp_path_factory.mktemp("fit") / "plain.csv"
    table[["frame", "time", "node", "row", "col", "x", "y", "theta"]].to_csv(path, index=False)
    return path


def test_fit_plain_csv_writes_fit_json(plain_csv, tmp_path, capsys):
    out = tmp_path / "FIT.json"
    assert main(["fit", str(plain_csv), "--width", "2", "--length", "12", "-o", str(out), "--budget", "0"]) == 0
    doc = json.loads(out.read_text())
    assert doc["Pi"] == pytest.approx(0.3, rel=0.15) and doc["D"] == pytest.approx(0.1, rel=0.03)
    assert doc["Pi_interval"][0] <= 0.3 <= doc["Pi_interval"][1]
    assert doc["physical"]["kappa"]["unit"] == "1/s" and doc["physical"]["l_a"]["unit"] == "px"
    assert doc["diagnostics"]["reference_fitted"] is True
    assert doc["cost"]["n_simulations"] == 0
    text = capsys.readouterr().out
    assert "Pi = " in text and "wrote" in text


def test_compare_writes_figures(tmp_path, capsys):
    table = simulated_tracks(0.3, 0.1, frames=1500, save_every=20, seed=10)
    path = tmp_path / "sim.parquet"
    write_tracks(table, path)
    outdir = tmp_path / "cmp"
    assert main(["compare", str(path), "-o", str(outdir), "--budget", "3", "--curve-points", "3"]) == 0
    for name in ("FIT.json", "compare.png", "compare_spectrum.png", "compare_modes.png", "compare_histogram.png",
                 "compare_curve.png"):
        assert (outdir / name).stat().st_size > 0
    assert "goodness of fit" in capsys.readouterr().out


@pytest.mark.parametrize("argv, message", [
    (["fit", "missing.parquet", "-o", "x.json"], "no such tracks file"),
    (["fit", "{csv}", "--width", "2", "--length", "12", "-o", "x.json", "--budget", "2"], "--budget"),
    (["fit", "{csv}", "--width", "3", "--length", "12", "-o", "x.json"], "hold 24 of the 36 nodes"),
])
def test_fit_errors_exit_2_with_one_line(argv, message, plain_csv, tmp_path, capsys):
    argv = [a.replace("{csv}", str(plain_csv)) for a in argv]
    argv = [str(tmp_path / a) if a.endswith(".json") else a for a in argv]
    status = main(argv)
    err = capsys.readouterr().err.strip()
    assert status == 2
    assert len(err.splitlines()) == 1 and message in err
    assert not list(tmp_path.glob("*.json"))                          # nothing half-written


@pytest.mark.slow
def test_video_to_fit_end_to_end(tmp_path):
    """Generated scene (the bundled sample scene: Pi = 0.0530, D = 0.01, 300 frames) -> hexbug track ->
    hexbug fit: Pi and D within 10 % of the scene's truth."""
    scene = Path(__file__).resolve().parents[1] / "sample_data" / "sample_scene.toml"
    assert main(["scene", str(scene), "-o", str(tmp_path / "scene")]) == 0
    video = next(p for p in (tmp_path / "scene").iterdir() if p.name.startswith("video"))
    assert main(["track", str(video), "--width", "2", "--length", "12", "-o", str(tmp_path / "tracks.parquet"),
                 "--quiet"]) == 0
    out = tmp_path / "FIT.json"
    assert main(["fit", str(tmp_path / "tracks.parquet"), "-o", str(out), "--budget", "8"]) == 0
    doc = json.loads(out.read_text())
    truth = tracks_metadata(read_tracks(tmp_path / "scene" / "truth.parquet")).parameters["dynamics"]
    assert doc["Pi"] == pytest.approx(truth["Pi"], rel=0.10)
    assert doc["D"] == pytest.approx(truth["D"], rel=0.10)
