"""``hexbug analyze``: every output file, the numbers on the bundled sample, bad input."""

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hexbug_tracking.analysis import OUTPUT_FILES
from hexbug_tracking.io.tracks import read_tracks, tracks_metadata
from modelfit.cli import main

SAMPLE = Path(__file__).resolve().parents[1] / "sample_data" / "sample_tracks.parquet"


@pytest.fixture(scope="module")
def sample_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("analyze") / "out"
    assert main(["analyze", str(SAMPLE), "--width", "2", "--length", "12", "-o", str(out)]) == 0
    return out


def test_writes_every_file(sample_run):
    for name in OUTPUT_FILES:
        path = sample_run / name
        assert path.is_file() and path.stat().st_size > 0, name
    assert not list(sample_run.glob(".*.tmp"))  # no temporary left behind
    obs = pd.read_csv(sample_run / "observables.csv")
    assert list(obs.columns[:4]) == ["frame", "time", "M_par", "M_perp"]
    assert len(obs) == 1000 - 2  # frames 600-601 of the sample have 4 of 24 nodes seen: dropped
    modes = pd.read_csv(sample_run / "modes.csv")
    assert {"index", "omega2", "kind", "harmonic", "polarity_ms", "displacement_ms"} <= set(modes.columns)
    assert len(modes) == 48
    assert modes["polarity_ms"].sum() == pytest.approx(1.0, abs=1e-9)  # Parseval, complete frames
    psd = pd.read_csv(sample_run / "psd.csv")
    assert np.isfinite(psd.to_numpy()).all()
    np.testing.assert_allclose(psd["angular_frequency"], 2 * np.pi * psd["frequency"], rtol=1e-9)
    for name in OUTPUT_FILES:
        if name.endswith(".png"):
            assert (sample_run / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_summary_numbers_match_the_sample_truth(sample_run):
    text = (sample_run / "summary.json").read_text()
    s = json.loads(text)  # strict JSON: NaN would not even parse with allow_nan off below
    json.dumps(s, allow_nan=False)
    truth = tracks_metadata(read_tracks(SAMPLE)).parameters
    assert s["regime"] == truth["regime"] == "oscillating"
    assert abs(s["peak_frequency"] - truth["f_osc_hz"]) < s["psd_frequency_resolution"] / 2
    assert s["peak_angular_frequency"] == pytest.approx(2 * np.pi * s["peak_frequency"])
    assert s["frequency_unit"] == "cycles per s"
    assert abs(s["lattice_rotation_deg"] - truth["rotation_deg"]) < 0.1
    assert s["lattice_spacing"] == pytest.approx(truth["spacing_px"], rel=1e-3)
    assert s["dominant_polarity_mode"] == truth["oscillating_mode"]
    assert s["random_level"] == pytest.approx(1 / np.sqrt(48))
    # M_par of the sample is random by construction: within 4 sampling errors of 1/sqrt(2N)
    # (each node's n_par is a normalized Gaussian draw, slightly below 1/2 in mean square)
    assert s["rms_M_par"] < s["random_level"] + 4 * s["rms_sampling_error"]
    assert s["rms_M_perp"] > 3 * s["random_level"]
    assert s["n_frames_dropped"] == 2 and s["n_frames_interpolated"] == 2
    for key in ("rms_M_perp", "rms_M_par", "peak_frequency", "regime", "psd_window", "psd_nperseg",
                "n_missing_detections", "order_threshold", "n_reversals", "peak_prominence"):
        assert key in s


def test_metadata_supplies_width_and_length(tmp_path):
    assert main(["analyze", str(SAMPLE), "-o", str(tmp_path / "o")]) == 0
    assert json.loads((tmp_path / "o" / "summary.json").read_text())["width"] == 2


def test_plain_csv_without_sidecar(tmp_path, capsys):
    table = read_tracks(SAMPLE)
    path = tmp_path / "plain.csv"
    table.to_csv(path, index=False)
    assert main(["analyze", str(path), "--width", "2", "--length", "12", "-o", str(tmp_path / "o")]) == 0
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["psd_sampling_rate"] == pytest.approx(20.0, rel=1e-9)  # from the time column
    assert s["regime"] == "oscillating"
    assert "regime: oscillating" in capsys.readouterr().out


@pytest.mark.parametrize("width, length, message", [
    ("3", "12", "hold 24 of the 36 nodes"),
    ("2", "10", "outside the 2 x 10 lattice"),
    ("1", "24", "outside the 1 x 24 lattice"),
], ids=["too_many_rows", "too_few_columns", "rows_as_columns"])
def test_width_length_mismatch_exit_2_one_line(tmp_path, capsys, width, length, message):
    out = tmp_path / "o"
    assert main(["analyze", str(SAMPLE), "--width", width, "--length", length, "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("hexbug analyze: error:")
    assert message in err
    assert not out.exists()


def test_missing_file_exit_2(tmp_path, capsys):
    assert main(["analyze", str(tmp_path / "nope.parquet"), "-o", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no such tracks file" in err
