"""Scenes of any network (triangular patches, wide ladders with bending) with exact truth, and ring-to-site assignment."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from hexbug_tracking.analysis import analyze_tracks
from hexbug_tracking.errors import LatticeError, SceneError
from hexbug_tracking.io.network import write_network
from hexbug_tracking.io.tracks import read_tracks, tracks_metadata
from hexbug_tracking.lattice import Ladder, dynamical_matrix, normal_modes
from hexbug_tracking.networks import Chain, TriangularLattice
from hexbug_tracking.sites import assign_sites
from modelfit.scenes.recording import scene_video
from modelfit.scenes.scene import parse_scene, scene_network

SHORT = {"dynamics": {"duration": 60.0, "burn_in": 50.0, "D": 0.05}}


def _scene(structure, camera, **tables):
    raw = {"structure": structure, "camera": camera, **SHORT, **tables}
    return parse_scene(raw, source="test")


def test_triangular_scene_has_exact_truth_naming_its_network():
    scene = _scene({"network": "triangular", "side": 3, "bending": 0.01, "ring_radius": 0.3},
                   {"resolution": [640, 560], "px_per_cm": 6.0, "lattice_spacing_cm": 9.0, "rotation_deg": 15.0})
    assert (scene.structure["width"], scene.structure["length"]) == (1, 19)
    video, motion = scene_video(scene)
    truth = video.truth()
    st = tracks_metadata(truth).structure
    assert st.name == "triangular patch of 19 nodes (side 3) with bending"
    assert abs(dynamical_matrix(st.network()) - dynamical_matrix(scene_network(scene))).max() < 1e-12
    # the rings are drawn where the truth says: the ring wall is bright at every true centre + inner radius
    frame = video.get_frame(3).astype(float).mean(axis=2)
    f3 = truth[truth["frame"] == 3]
    r = video.style.ring_inner_px + 0.5 * video.style.ring_wall_px
    for x, y in f3[["x", "y"]].to_numpy():
        ring = [frame[int(round(y + r * np.sin(a))), int(round(x + r * np.cos(a)))] for a in np.linspace(0, 6, 8)]
        assert np.median(ring) > 150
    analysis = analyze_tracks(truth)
    assert set(analysis.modes.kind) == {"x", "y"} and analysis.frame.rotation_deg == pytest.approx(15.0)
    assert analysis.frame.residual_rms < 1e-9


def test_wide_ladder_scene_with_bending():
    """W = 6, L = 30 with bending: Pi / omega_1^2 is taken from the bending network's own omega_1^2."""
    scene = _scene({"width": 6, "length": 30, "bending": 0.01, "ring_radius": 0.33},
                   {"resolution": [1920, 1080], "px_per_cm": 6.0, "lattice_spacing_cm": 8.5},
                   )
    real = Ladder(6, 30, bending=0.01, ring_radius=0.33)
    w1 = normal_modes(real, k=1).omega2[0]
    assert w1 > 1.5 * normal_modes(Ladder(6, 30), k=1).omega2[0]
    assert scene.dynamics["Pi"] == pytest.approx(4.17 * w1, rel=1e-12)
    video, _ = scene_video(scene, frames=3)
    truth = video.truth()
    assert tracks_metadata(truth).structure.network().n_nodes == 180 and len(truth) == 3 * 180


def test_scene_network_file_and_command_line(tmp_path):
    path = write_network(Chain(5, bending=0.02), tmp_path / "chain.toml")
    scene_file = tmp_path / "scene.toml"
    scene_file.write_text('[structure]\nnetwork = "chain.toml"\n[camera]\nresolution = [640, 480]\n'
                          '[dynamics]\nduration = 10.0\nburn_in = 0.0\n')
    out = subprocess.run([sys.executable, "-m", "modelfit.cli", "scene", str(scene_file), "-o", str(tmp_path / "s"),
                          "--frames", "2"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    st = tracks_metadata(read_tracks(tmp_path / "s" / "truth.parquet")).structure
    assert st.name == "chain of 5 nodes with bending" and (st.width, st.length) == (1, 5)
    # --network replaces the file's network
    patch = write_network(TriangularLattice(2), tmp_path / "patch.json")
    out = subprocess.run([sys.executable, "-m", "modelfit.cli", "scene", str(scene_file), "-o", str(tmp_path / "p"),
                          "--frames", "2", "--network", str(patch)], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert tracks_metadata(read_tracks(tmp_path / "p" / "truth.parquet")).structure.length == 7
    bad = tmp_path / "bad.toml"
    bad.write_text('[structure]\nnetwork = "missing.toml"\n')
    out = subprocess.run([sys.executable, "-m", "modelfit.cli", "scene", str(bad), "-o", str(tmp_path / "b")],
                         capture_output=True, text=True)
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1 and "missing.toml" in out.stderr


def test_unknown_builder_in_a_scene():
    with pytest.raises(SceneError, match="network = 'hexagon'"):
        parse_scene({"structure": {"network": "hexagon"}})


# ----------------------------------------------------------------------------- rings -> sites
@pytest.mark.parametrize("structure, camera", [
    ({"network": "triangular", "side": 3}, {"resolution": [640, 560], "px_per_cm": 6.0, "lattice_spacing_cm": 9.0,
                                            "rotation_deg": -25.0}),
    ({"width": 6, "length": 30, "bending": 0.01, "ring_radius": 0.33},
     {"resolution": [1920, 1080], "px_per_cm": 6.0, "lattice_spacing_cm": 8.5, "rotation_deg": 3.0}),
], ids=["triangular_rotated", "wide_ladder"])
def test_ring_centres_assigned_to_their_sites(structure, camera):
    scene = _scene(structure, camera)
    video, _ = scene_video(scene, frames=2)
    truth = video.truth()
    centres = truth[truth["frame"] == 1][["x", "y"]].to_numpy()
    rng = np.random.default_rng(3)
    shuffle = rng.permutation(len(centres))
    noisy = centres + rng.normal(0.0, 0.3, centres.shape)        # a tracker's sub-pixel errors
    fit = assign_sites(noisy[shuffle], scene_network(scene))
    np.testing.assert_array_equal(shuffle[fit.order], np.arange(len(centres)))
    assert fit.rotation_deg == pytest.approx(camera["rotation_deg"], abs=0.5)
    assert fit.spacing == pytest.approx(camera["px_per_cm"] * camera["lattice_spacing_cm"], rel=0.01)


def test_symmetric_ladder_gets_row_0_on_top():
    ladder = Ladder(2, 12)
    centres = 60.0 * ladder.positions + [100.0, 200.0]
    fit = assign_sites(centres[::-1], ladder)                 # listed bottom-right first
    np.testing.assert_array_equal(fit.order, np.arange(24)[::-1])
    assert fit.rotation_deg == pytest.approx(0.0, abs=1e-9)


def test_centres_that_do_not_match_the_network():
    patch = TriangularLattice(3)
    with pytest.raises(LatticeError, match="18 ring centres for the 19 nodes"):
        assign_sites(np.zeros((18, 2)), patch)
    chain = 50.0 * Chain(19).positions                         # 19 rings on a line are not a hexagonal patch
    with pytest.raises(LatticeError, match="do not match the sites") as err:
        assign_sites(chain, patch)
    assert "\n" not in str(err.value)
