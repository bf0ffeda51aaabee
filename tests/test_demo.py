"""``hexbug demo`` and the bundled sample tracks."""

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hexbug_tracking.analysis import OUTPUT_FILES
from hexbug_tracking.io.tracks import read_tracks, tracks_metadata
from modelfit import demo
from modelfit.cli import main

SAMPLE_DIR = Path(__file__).resolve().parents[1] / "sample_data"


def test_demo_runs_the_whole_chain_and_recovers_the_truth(tmp_path, capsys, monkeypatch):
    """video -> track -> analyze -> fit -> compare on the bundled recording; Pi and D within 10 %."""
    monkeypatch.chdir(tmp_path)
    assert main(["demo"]) == 0  # default folder demo_output/ in the working directory
    out = tmp_path / "demo_output"
    for name in ["tracks.parquet", "FIT.json", "compare/compare.png"] + [f"analysis/{n}" for n in OUTPUT_FILES]:
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    printed = capsys.readouterr().out
    summary = json.loads((out / "analysis" / "summary.json").read_text())
    assert summary["regime"] == "oscillating" and "regime: oscillating" in printed
    truth = demo.sample_truth()
    fit = json.loads((out / "FIT.json").read_text())
    for name in ("Pi", "D"):
        assert abs(fit[name] / truth[name] - 1) < 0.10, (name, fit[name], truth[name])
        assert f"truth {truth[name]:.4g}" in printed
    # the tracks are the truth's to tracking accuracy (same frames, nodes, sub-pixel positions)
    tracks = read_tracks(out / "tracks.parquet")
    true = read_tracks(SAMPLE_DIR / "sample_scene" / "truth.parquet")
    assert len(tracks) == len(true)
    assert np.sqrt(np.mean((tracks["x"] - true["x"]) ** 2 + (tracks["y"] - true["y"]) ** 2)) < 0.1


def test_demo_missing_sample_data_is_a_clear_error(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(demo, "SAMPLE_SCENE", "not_there")
    assert main(["demo", "-o", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "bundled sample recording not found" in err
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
    meta = tracks_metadata(stored)
    truth = meta.parameters
    assert (meta.structure.width, meta.structure.length, meta.fps) == (2, 12, 20.0)
    assert meta.schema_version == 1 and meta.producer == "sample_data/make_sample_tracks.py"
    # the documented missing detections are there
    missing = stored["x"].isna().to_numpy().reshape(1000, 24)
    assert missing[300:303, 5].all() and (missing[600:602].sum(axis=1) >= 20).all()
    # the stored truth reference is the ideal lattice: spacing 60 px, rotated by 4 degrees
    ref = np.asarray(truth["true_reference_positions"])
    assert np.linalg.norm(ref[1] - ref[0]) == pytest.approx(truth["spacing_px"], rel=1e-12)
    d = ref[11] - ref[0]
    assert np.degrees(np.arctan2(d[1], d[0])) == pytest.approx(truth["rotation_deg"], abs=1e-10)
