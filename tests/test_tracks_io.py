"""Tracks table: round trips with metadata, validation errors, atomic writes."""

import json

import numpy as np
import pandas as pd
import pytest

from hexbug_tracking.errors import LatticeError, TracksFileError
from hexbug_tracking.io.metadata import Camera, Metadata, Structure
from hexbug_tracking.io.tracks import read_tracks, sidecar_path, tracks_metadata, write_tracks
from hexbug_tracking.lattice import DEFAULT_PRESTRETCH


def make_table(width=2, length=3, frames=5, fps=25.0, seed=0):
    rng = np.random.default_rng(seed)
    frame, node = np.meshgrid(np.arange(frames), np.arange(width * length), indexing="ij")
    frame, node = frame.ravel(), node.ravel()
    table = pd.DataFrame({
        "frame": frame, "time": frame / fps, "node": node, "row": node // length, "col": node % length,
        "x": 100 + 50.0 * (node % length) + rng.normal(0, 0.1, frame.size),
        "y": 80 + 50.0 * (node // length) + rng.normal(0, 0.1, frame.size),
        "theta": rng.uniform(-np.pi, np.pi, frame.size),
    })
    table.loc[7, ["x", "y", "theta"]] = np.nan
    return table


@pytest.mark.parametrize("suffix", [".parquet", ".csv"])
def test_round_trip_keeps_values_and_metadata(tmp_path, suffix):
    table = make_table()
    path = tmp_path / f"tracks{suffix}"
    meta = Metadata(Structure(2, 3, 1.5), fps=25.0, units="px", camera=Camera(exposure=0.5, px_per_la=4.0),
                    parameters={"pi": 0.05}, reference_positions=np.zeros((6, 2)), producer="test")
    write_tracks(table, path, meta)
    back = read_tracks(path)
    pd.testing.assert_frame_equal(back[table.columns.tolist()], table, check_exact=False, rtol=1e-9)
    m = tracks_metadata(back)
    assert m.fps == 25.0 and m.parameters == {"pi": 0.05} and m.producer == "test"
    assert (m.structure.width, m.structure.length, m.structure.prestretch) == (2, 3, 1.5)
    assert (m.camera.exposure, m.camera.px_per_la) == (0.5, 4.0)
    assert m.reference_positions.tolist() == [[0.0, 0.0]] * 6
    assert np.isnan(back.loc[7, "theta"])


@pytest.mark.parametrize("suffix", [".parquet", ".csv"])
def test_files_written_before_the_schema_are_still_read(tmp_path, suffix):
    # the flat dictionary of the first round: prestretch among the parameters (simulator) or in the
    # scene's resolved tables (scene truth), px_per_la at the top
    path = tmp_path / f"old{suffix}"
    table = make_table()
    legacy = {"fps": 25.0, "width": 2, "length": 3, "units": "px", "source": "hexbug scene s.toml",
              "px_per_la": 4.0, "parameters": {"structure": {"prestretch": 1.5}}}
    if suffix == ".csv":
        table.to_csv(path, index=False)
        sidecar_path(path).write_text(json.dumps(legacy))
    else:
        import pyarrow as pa
        import pyarrow.parquet as pq

        arrow = pa.Table.from_pandas(table, preserve_index=False)
        pq.write_table(arrow.replace_schema_metadata({b"hexbug": json.dumps(legacy)}), path)
    m = tracks_metadata(read_tracks(path))
    assert m.schema_version == 0 and m.structure.prestretch == 1.5 and m.camera.px_per_la == 4.0
    assert (m.units, m.time_unit, m.fps) == ("px", "s", 25.0)


def test_plain_csv_without_sidecar_infers_fps_and_shape(tmp_path):
    path = tmp_path / "plain.csv"
    make_table(fps=30.0).to_csv(path, index=False)
    m = tracks_metadata(read_tracks(path))
    assert m.fps == pytest.approx(30.0) and m.producer == "table"
    assert (m.structure.width, m.structure.length, m.structure.prestretch) == (2, 3, DEFAULT_PRESTRETCH)
    with pytest.raises(LatticeError, match="hold 6 of the 12 nodes"):
        read_tracks(path, width=4, length=3)  # the command line can always say W and L
    m = tracks_metadata(read_tracks(path, width=2, length=3, prestretch=1.4))
    assert m.structure.prestretch == 1.4


def bad(table, **changes):
    table = table.copy()
    for key, value in changes.items():
        table[key] = value
    return table


@pytest.mark.parametrize("case, mutate, message", [
    ("missing_column", lambda t: t.drop(columns="theta"), "missing column.*theta"),
    ("text_in_float", lambda t: bad(t, x=["a"] + list(t["x"][1:])), "'x' must be numeric"),
    ("fractional_frame", lambda t: bad(t, frame=t["frame"] + 0.5), "'frame' must hold integers, found fractional"),
    ("duplicate", lambda t: pd.concat([t, t.iloc[[3]]]), "duplicate \\(frame, node\\)"),
    ("outside_lattice", lambda t: bad(t, row=t["row"] + 5, node=t["node"] + 15), "outside the 2 x 3 lattice"),
    ("node_mismatch", lambda t: bad(t, node=t["node"][::-1].to_numpy()), "does not equal row \\* L \\+ col"),
    ("infinite", lambda t: bad(t, y=np.r_[np.inf, t["y"][1:]]), "infinite"),
    ("angle_in_degrees", lambda t: bad(t, theta=np.degrees(t["theta"])), "theta must be an angle in radians"),
    ("empty", lambda t: t.iloc[:0], "no rows"),
])
def test_each_bad_file_gives_its_own_error(tmp_path, case, mutate, message):
    path = tmp_path / f"{case}.csv"
    mutate(make_table()).to_csv(path, index=False)
    json_path = sidecar_path(path)
    json_path.write_text(json.dumps({"width": 2, "length": 3}))
    with pytest.raises(TracksFileError, match=message):
        read_tracks(path)


def test_unreadable_and_missing_files(tmp_path):
    with pytest.raises(TracksFileError, match="no such tracks file"):
        read_tracks(tmp_path / "nothing.parquet")
    junk = tmp_path / "junk.parquet"
    junk.write_bytes(b"this is not parquet")
    with pytest.raises(TracksFileError, match="not a readable Parquet file|cannot be read"):
        read_tracks(junk)
    with pytest.raises(TracksFileError, match="unknown tracks format"):
        read_tracks(tmp_path / "tracks.txt")


def test_failed_write_leaves_nothing_behind(tmp_path):
    path = tmp_path / "out.parquet"
    write_tracks(make_table(), path)
    before = path.read_bytes()
    with pytest.raises(TracksFileError):
        write_tracks(make_table().drop(columns="x"), path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.parquet"]


def test_wrap_angle_lands_in_the_half_open_interval_and_keeps_angles_inside():
    from hexbug_tracking.io.tracks import wrap_angle

    rng = np.random.default_rng(3)
    inside = rng.uniform(-np.pi, np.pi, 1000)
    assert np.array_equal(wrap_angle(inside), inside)               # bit for bit
    edges = np.array([np.pi, -np.pi, 3 * np.pi, -3 * np.pi, 1.5 * np.pi, np.nextafter(np.pi, 4), np.nan])
    wide = np.concatenate([rng.uniform(-60, 60, 100_000), edges])
    out = wrap_angle(wide)
    ok = np.isfinite(out)
    assert np.isnan(out[-1]) and ok[:-1].all()
    assert (out[ok] > -np.pi).all() and (out[ok] <= np.pi).all()
    # the same direction: cos and sin unchanged
    assert np.allclose(np.cos(out[ok]), np.cos(wide[ok]), atol=1e-12)
    assert np.allclose(np.sin(out[ok]), np.sin(wide[ok]), atol=1e-12)
    assert np.allclose(out[-7:-1], [np.pi, np.pi, np.pi, np.pi, -np.pi / 2, np.nextafter(np.pi, 4) - 2 * np.pi])
