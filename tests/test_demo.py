"""``hexbug demo`` and the bundled sample tracks."""

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hexbug_tracking.commands.analyze import OUTPUT_FILES
from hexbug_tracking.tracks import read_tracks
from modelfit.cli import main
from modelfit.commands import demo

SAMPLE_DIR = Path(__file__).resolve().parents[1] / "sample_data"


def test_demo_writes_outputs_and_prints_key_numbers(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["demo"]) == 0  # default folder demo_output/ in the working directory
    out = tmp_path / "demo_output"
    for name in OUTPUT_FILES:
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    printed = capsys.readouterr().out
    s = json.loads((out / "summary.json").read_text())
    assert "regime: oscillating" in printed and "demo_output" in printed
    assert f"{s['peak_frequency']:.4g}" in printed
    truth = demo.analysis_truth()
    assert s["regime"] == truth["regime"]
    assert abs(s["peak_frequency"] - truth["f_osc_hz"]) < s["psd_frequency_resolution"] / 2
    assert s["dominant_polarity_mode"] == truth["oscillating_mode"]
    assert abs(s["lattice_rotation_deg"] - truth["rotation_deg"]) < 0.1


def test_demo_missing_sample_data_is_a_clear_error(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(demo, "SAMPLE_TRACKS", "not_there.parquet")
    assert main(["demo", "-o", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "bundled sample data not found" in err
    assert not (tmp_path / "o").exists()


def test_sample_file_is_small_and_reproduced_by_its_script():
    import importlib.util

    path = SAMPLE_DIR / "sample_tracks.parquet"
    assert path.stat().st_size < 1_000_000
    spec = importlib.util.spec_from_file_location("make_sample_tracks", SAMPLE_DIR / "make_sample_tracks.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    made = module.make_sample_tracks()
    stored = read_tracks(path)
    pd.testing.assert_frame_equal(stored.reset_index(drop=True), made.reset_index(drop=True), check_dtype=False)
    truth = stored.attrs["parameters"]
    assert stored.attrs["width"] == 2 and stored.attrs["length"] == 12 and stored.attrs["fps"] == 20.0
    # the documented missing detections are there
    missing = stored["x"].isna().to_numpy().reshape(1000, 24)
    assert missing[300:303, 5].all() and (missing[600:602].sum(axis=1) >= 20).all()
    # the stored truth reference is the ideal lattice: spacing 60 px, rotated by 4 degrees
    ref = np.asarray(truth["true_reference_positions"])
    assert np.linalg.norm(ref[1] - ref[0]) == pytest.approx(truth["spacing_px"], rel=1e-12)
    d = ref[11] - ref[0]
    assert np.degrees(np.arctan2(d[1], d[0])) == pytest.approx(truth["rotation_deg"], abs=1e-10)
