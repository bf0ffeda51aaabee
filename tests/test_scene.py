"""Scene files (validation, defaults, camera mapping) and synthetic recordings with exact ground truth."""

import copy
import math

import numpy as np
import pandas as pd
import pytest

import modelfit.scenes.effects as effects_mod
from hexbug_tracking.errors import SceneError
from hexbug_tracking.io.tracks import read_tracks, tracks_metadata
from hexbug_tracking.lattice import Ladder, normal_modes
from modelfit.scenes.effects import EFFECTS
from modelfit.scenes.recording import make_scene, render_tracks, scene_video, simulate_scene
from modelfit.scenes.scene import camera_mapping, load_scene, parse_scene, resolve, write_resolved

# A small, fast scene: 2 x 3 ladder in a 240 x 120 frame, 6 frames of 2 model time units each.
SMALL = {
    "structure": {"width": 2, "length": 3},
    "dynamics": {"Pi": 0.3, "D": 0.05, "duration": 10.0, "burn_in": 2.0, "seed": 3},
    "camera": {"resolution": [240, 120], "px_per_cm": 4.0, "lattice_spacing_cm": 12.0, "fps": 30.0,
               "model_time_per_second": 60.0},
}


def small(*effects, **tables):
    raw = copy.deepcopy(SMALL)
    for table, values in tables.items():
        raw.setdefault(table, {}).update(values)
    raw["effects"] = [dict(e) for e in effects]
    return parse_scene(raw, source="test")


def floats(scene, frames=None):
    video, motion = scene_video(scene, frames=frames)
    return video, [video.get_float_frame(i) for i in range(len(video))]


# ----------------------------------------------------------------------------- scene files

def test_empty_scene_is_the_paper_ladder_with_every_default_filled():
    scene = parse_scene({})
    assert scene.structure == {"width": 2, "length": 12, "prestretch": 1.28, "self_alignment_length_cm": 1.0}
    omega1_sq = normal_modes(Ladder(2, 12, 1.28), k=1).omega2[0]
    assert scene.dynamics["Pi"] == pytest.approx(4.17 * omega1_sq, rel=1e-12)
    assert all(v is not None for t in ("structure", "dynamics", "camera", "appearance")
               for v in getattr(scene, t).values())
    assert scene.camera["codec"] == "h264" and scene.appearance["floor_colour"] == [32, 32, 32]
    assert scene.n_frames == 301 and scene.steps_per_frame == 500     # 1500 / 5 + 1 frames, 5 / 0.01 steps


@pytest.mark.parametrize("suffix", [".toml", ".json"])
def test_resolved_scene_loads_back_to_the_same_scene(tmp_path, suffix):
    scene = small({"type": "sensor_noise", "sigma": 2}, {"type": "occlusion", "node": 1},
                  appearance={"contrast": "dark_on_light"}, dynamics={"extra": {"nonlinear": False}})
    path = write_resolved(scene, tmp_path / f"resolved{suffix}")
    again = load_scene(path)
    assert resolve(again) == resolve(scene)
    assert again.effects[0] == {"type": "sensor_noise", "sigma": 2.0, "shot": 0.0}


def test_pi_over_omega1_sq_sets_pi():
    scene = parse_scene({"dynamics": {"Pi_over_omega1_sq": 2.0}})
    assert scene.dynamics["Pi"] == pytest.approx(2 * 0.012713, rel=1e-3)


BAD = [
    ({"camera": {"fsp": 30}}, ["'fsp'", "[camera]", "fps", "resolution"]),
    ({"dynamix": {}}, ["[dynamix]", "structure", "effects"]),
    ({"effects": [{"type": "blurr"}]}, ["'blurr'", "gaussian_blur", "sensor_noise"]),
    ({"effects": [{"type": "sensor_noise", "sigmaa": 1}]}, ["'sigmaa'", "sigma", "shot"]),
    ({"effects": [{"sigma": 1}]}, ["no 'type'", "sensor_noise"]),
    ({"camera": {"fps": "30"}}, ["[camera] fps", "a number", "str"]),
    ({"structure": {"width": 2.5}}, ["[structure] width", "an integer"]),
    ({"camera": {"fps": -30}}, ["[camera] fps", "> 0"]),
    ({"dynamics": {"D": -1e-3}}, ["[dynamics] D", ">= 0"]),
    ({"structure": {"prestretch": 0.9}}, ["[structure] prestretch", ">= 1.0"]),
    ({"dynamics": {"integrator": "rk4"}}, ["[dynamics] integrator", "'euler'", "'heun'"]),
    ({"camera": {"container": "mkv"}}, ["[camera] container", "'mp4'", "'avi'"]),
    ({"camera": {"codec": "avc1"}}, ["[camera] codec = 'avc1'", "'h264'", "'mp4v'"]),
    ({"camera": {"container": "avi", "codec": "h264"}}, ["[camera] codec = 'h264'", "'MJPG'", "'FFV1'", "'XVID'",
                                                         "container 'mp4'"]),
    ({"camera": {"resolution": [1281, 720]}}, ["even", "[camera] resolution", "'h264'", "'mp4v'"]),
    ({"appearance": {"ring_colour": [300, 0, 0]}}, ["ring_colour", "0..255"]),
    ({"camera": {"resolution": [640]}}, ["[camera] resolution", "two numbers"]),
    ({"effects": [{"type": "sensor_noise", "sigma": -2}]}, ["sensor_noise", "sigma", ">= 0"]),
    ({"effects": [{"type": "compression", "quality": 0}]}, ["compression", "quality", ">= 1", "<= 100"]),
    ({"effects": [{"type": "motion_blur", "exposure": 1.5}]}, ["motion_blur", "exposure", "<= 1"]),
    ({"effects": [{"type": "missing_node", "node": 24}]}, ["node = 24", "0..23"]),
    ({"effects": [{"type": "occlusion"}]}, ["occlusion", "region"]),
    ({"effects": [{"type": "flicker"}, {"type": "flicker"}]}, ["'flicker'", "twice"]),
    ({"dynamics": {"dt": 0.03}}, ["dt", "model_time_per_second", "whole number"]),
    ({"dynamics": {"Pi": 0.05, "Pi_over_omega1_sq": 4}}, ["Pi", "Pi_over_omega1_sq"]),
    ({"camera": {"px_per_cm": 50}}, ["does not fit", "px_per_cm"]),
    ({"effects": {"type": "sensor_noise"}}, ["effects", "[[effects]]"]),
]


@pytest.mark.parametrize("raw, words", BAD, ids=[w[0] for _, w in BAD])
def test_bad_scene_names_the_key_and_the_allowed_values(raw, words):
    with pytest.raises(SceneError) as info:
        parse_scene(raw, source="bad.toml")
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith("bad.toml: ")
    for w in words:
        assert w in msg


def test_bad_files(tmp_path):
    with pytest.raises(SceneError, match="no such scene file"):
        load_scene(tmp_path / "missing.toml")
    (tmp_path / "broken.toml").write_text("[camera\nfps = 3")
    with pytest.raises(SceneError, match="not a valid scene file"):
        load_scene(tmp_path / "broken.toml")


def test_every_effect_default_is_valid():
    for name in EFFECTS:
        extra = {"node": 0} if name == "occlusion" else {}
        scene = small({"type": name, **extra})
        assert set(scene.effects[0]) == {"type", *EFFECTS[name]}


# ----------------------------------------------------------------------------- camera mapping

def test_camera_mapping_scale_rotation_and_angles():
    scene = small(camera={"rotation_deg": 90.0, "resolution": [240, 240]})
    m = camera_mapping(scene)
    sp = 12.0 * 4.0
    assert m.spacing_px == sp and m.px_per_la == 4.0
    # rotated by +90 deg (x -> y in the image): node 1 sits one spacing below node 0
    assert m.reference_px[1] - m.reference_px[0] == pytest.approx([0.0, sp])
    assert m.reference_px.mean(axis=0) == pytest.approx([119.5, 119.5])
    u = np.zeros((6, 2)); u[0] = [1.0, 0.0]
    assert m.positions(u)[0] - m.reference_px[0] == pytest.approx([0.0, 4.0])
    assert m.angles(np.array([0.0, np.pi, -np.pi / 2 - 0.1])) == pytest.approx([np.pi / 2, -np.pi / 2, -0.1])
    assert m.angles(np.array([np.pi / 2])) == pytest.approx([np.pi])  # wrapped to (-pi, pi]


# ----------------------------------------------------------------------------- recordings

def test_truth_is_the_simulated_trajectory_through_the_camera(tmp_path):
    scene = small()
    paths = make_scene(scene, tmp_path, preview=tmp_path / "preview.png", progress=False)
    truth = read_tracks(paths["truth"])
    data = np.load(paths["trajectory"])
    m = camera_mapping(scene)
    n_frames = 6
    assert truth["frame"].nunique() == n_frames and len(truth) == 6 * n_frames
    meta = tracks_metadata(truth)
    assert meta.fps == 30.0 and meta.camera.px_per_la == 4.0 and meta.camera.exposure == 0.0
    assert meta.producer == "hexbug scene" and meta.structure.prestretch == scene.structure["prestretch"]
    assert np.allclose(meta.reference_positions, m.reference_px)
    xy = truth[["x", "y"]].to_numpy().reshape(n_frames, 6, 2)
    assert np.allclose(xy, m.positions(data["u"]), atol=1e-9)
    assert np.allclose(truth["theta"].to_numpy().reshape(n_frames, 6), m.angles(data["theta"]))
    assert data["t"] == pytest.approx(2.0 + 2.0 * np.arange(n_frames))
    assert truth["visible"].all() and truth["time"].to_numpy()[::6] == pytest.approx(np.arange(n_frames) / 30)
    assert paths["video"].name == "video.mp4" and paths["video"].stat().st_size > 0
    assert paths["preview"].stat().st_size > 0 and load_scene(paths["scene"]).dynamics == scene.dynamics
    import cv2

    cap = cv2.VideoCapture(str(paths["video"]))
    n = 0
    while cap.read()[0]:
        n += 1
    assert n == n_frames


def test_frames_option_gives_the_first_frames_of_the_full_video():
    fx = ({"type": "camera_shake"}, {"type": "flicker", "jitter": 0.05}, {"type": "sensor_noise"},
          {"type": "motion_blur"})
    full, _ = scene_video(small(*fx))
    part, _ = scene_video(small(*fx), frames=3)
    assert len(part) == 3
    for i in range(3):
        assert np.array_equal(part.get_frame(i), full.get_frame(i))
    assert np.array_equal(part.truth()[["x", "y", "theta"]], full.truth().iloc[:18][["x", "y", "theta"]])


def test_same_seed_same_bytes(tmp_path):
    fx = ({"type": "sensor_noise"}, {"type": "camera_shake"}, {"type": "flicker", "jitter": 0.02},
          {"type": "floor_texture"})
    a = make_scene(small(*fx, camera={"container": "avi", "codec": "MJPG"}), tmp_path / "a", progress=False)
    b = make_scene(small(*fx, camera={"container": "avi", "codec": "MJPG"}), tmp_path / "b", progress=False)
    assert a["video"].read_bytes() == b["video"].read_bytes()
    c, _ = scene_video(small(*fx, camera={"seed": 1}))
    d, _ = scene_video(small(*fx))
    assert not np.array_equal(c.get_frame(0), d.get_frame(0))


ALL_EFFECTS = [{"type": "floor_texture"}, {"type": "missing_node", "node": 2}, {"type": "motion_blur"},
               {"type": "occlusion", "node": 1, "start_frame": 1, "n_frames": 2}, {"type": "camera_shake"},
               {"type": "gaussian_blur"}, {"type": "illumination_gradient"}, {"type": "vignette"},
               {"type": "flicker", "jitter": 0.01}, {"type": "contrast"}, {"type": "sensor_noise"},
               {"type": "compression"}]


def test_imaging_effects_never_change_the_motion():
    base = scene_video(small())[0].truth()
    for e in ALL_EFFECTS:
        truth = scene_video(small(e))[0].truth()
        pd.testing.assert_frame_equal(truth[["frame", "node", "x", "y", "theta"]],
                                      base[["frame", "node", "x", "y", "theta"]])
    # all of them at once, too
    truth = scene_video(small(*ALL_EFFECTS))[0].truth()
    assert np.array_equal(truth[["x", "y", "theta"]].to_numpy(), base[["x", "y", "theta"]].to_numpy())


def test_unnamed_effects_draw_no_random_numbers_and_allocate_nothing(monkeypatch):
    calls = []
    real = effects_mod.effect_rng
    monkeypatch.setattr(effects_mod, "effect_rng", lambda seed, name, *a: calls.append(name) or real(seed, name, *a))
    video, _ = scene_video(small())
    video.get_frame(0)
    assert calls == []
    chain = video.chain
    assert chain.background is None and chain.gain_map is None and chain.shake is None
    assert chain.flicker is None and chain.noise is None and video.sub_positions is None
    video, _ = scene_video(small({"type": "sensor_noise"}, {"type": "gaussian_blur"}, {"type": "vignette"}))
    video.get_frame(0), video.get_frame(1)
    assert calls == ["sensor_noise", "sensor_noise"]


def test_each_effect_draws_from_its_own_stream():
    """The sensor noise added to a frame is the same with or without other effects."""
    _, clean = floats(small(), frames=2)
    _, noisy = floats(small({"type": "sensor_noise", "sigma": 4.0}), frames=2)
    _, flick = floats(small({"type": "flicker", "jitter": 0.05}), frames=2)
    _, both = floats(small({"type": "flicker", "jitter": 0.05}, {"type": "sensor_noise", "sigma": 4.0}), frames=2)
    for i in range(2):
        assert np.allclose(both[i] - flick[i], noisy[i] - clean[i], atol=1e-3)
        assert np.std(noisy[i] - clean[i]) == pytest.approx(4.0, rel=0.02)   # 86400 draws: 0.3 % error


def _centroid(image, floor=32.0):
    """Centroid (x, y) of (image - floor) over the whole frame, pixels."""
    w = image.mean(axis=-1).astype(float) - floor
    yy, xx = np.mgrid[0:w.shape[0], 0:w.shape[1]]
    return np.array([(w * xx).sum(), (w * yy).sum()]) / w.sum()


def test_gain_effects_scale_the_clean_frame_as_they_should():
    video, clean = floats(small(), frames=3)
    h, w = 120, 240
    yy, xx = np.mgrid[0:h, 0:w]
    xn, yn = (xx - (w - 1) / 2) / (w - 1), (yy - (h - 1) / 2) / (h - 1)
    cases = {
        "illumination_gradient": ({"strength": 0.3, "angle_deg": 0.0}, lambda i: 1 + 0.3 * xn),
        "vignette": ({"strength": 0.4}, lambda i: 1 - 0.4 * (xn ** 2 + yn ** 2) / 0.5),
        "flicker": ({"amplitude": 0.1, "frequency_hz": 7.0},
                    lambda i: np.full((h, w), 1 + 0.1 * math.sin(2 * math.pi * 7.0 * i / 30))),
    }
    for name, (params, gain) in cases.items():
        _, frames = floats(small({"type": name, **params}), frames=3)
        for i in range(3):
            assert np.allclose(frames[i], clean[i] * gain(i)[:, :, None], rtol=1e-5, atol=1e-3), name
    _, low = floats(small({"type": "contrast", "gain": 0.25, "pivot": 100.0}), frames=1)
    assert np.allclose(low[0], 100 + 0.25 * (clean[0] - 100), atol=1e-3)


def test_blur_keeps_and_shake_moves_the_image_centroid():
    """Gaussian blur keeps first moments; camera shake moves everything by the recorded offset."""
    _, clean = floats(small(), frames=3)
    _, blurred = floats(small({"type": "gaussian_blur", "sigma_px": 1.5}), frames=3)
    video, shaken = floats(small({"type": "camera_shake", "amplitude_px": 2.0}), frames=3)
    truth = video.truth()
    for i in range(3):
        assert np.abs(_centroid(blurred[i]) - _centroid(clean[i])).max() < 0.01
        assert np.abs(blurred[i] - clean[i]).max() > 10        # edges are softened
        shake = truth[truth.frame == i][["shake_dx", "shake_dy"]].to_numpy()[0]
        assert np.abs(shake).max() > 0.05
        assert np.abs(_centroid(shaken[i]) - _centroid(clean[i]) - shake).max() < 0.01


def test_floor_texture_is_static_and_only_under_the_ladder():
    video, frames = floats(small({"type": "floor_texture", "amplitude": 8.0}), frames=2)
    _, clean = floats(small(), frames=2)
    diff = [f - c for f, c in zip(frames, clean)]
    floor = np.all(np.abs(clean[0] - 32.0) < 1e-4, axis=-1) & np.all(np.abs(clean[1] - 32.0) < 1e-4, axis=-1)
    assert np.allclose(diff[0][floor], diff[1][floor], atol=1e-4)       # does not change with time
    assert np.std(diff[0][floor]) == pytest.approx(8.0, rel=0.1)
    ring = np.all(np.abs(clean[0] - 235.0) < 1e-3, axis=-1)
    assert np.abs(diff[0][ring]).max() < 1e-3                         # rings cover the floor


def test_compression_degrades_with_lower_quality():
    video = scene_video(small())[0]
    clean = video.get_frame(0).astype(float)
    errs = [np.abs(scene_video(small({"type": "compression", "quality": q}))[0].get_frame(0) - clean).mean()
            for q in (95, 30, 5)]
    assert 0 < errs[0] < errs[1] < errs[2]


def test_occlusion_and_missing_node_hide_nodes_in_truth_and_image():
    occ = {"type": "occlusion", "node": 1, "start_frame": 2, "n_frames": 3, "grey": 90.0}
    video = scene_video(small(occ, {"type": "missing_node", "node": 4}))[0]
    truth = video.truth()
    vis = truth.pivot(index="frame", columns="node", values="visible").to_numpy()
    expected = np.ones((6, 6), bool)
    expected[2:5, 1] = False
    expected[:, 4] = False
    assert np.array_equal(vis, expected)
    base_video = scene_video(small())[0]
    base = base_video.truth()
    assert np.array_equal(truth[["x", "y"]].to_numpy(), base[["x", "y"]].to_numpy())   # truth kept
    for f in (1, 3):
        img = video.get_frame(f)
        r = truth[(truth.frame == f) & (truth.node == 1)].iloc[0]
        patch = img[int(r.y) - 8:int(r.y) + 9, int(r.x) - 8:int(r.x) + 9]
        assert (np.all(patch == 90)) == (f == 3)
        r4 = truth[(truth.frame == f) & (truth.node == 4)].iloc[0]
        d = (video.style.ring_inner_px + 0.6) / np.sqrt(2)    # on the wall, between two springs
        ring_px = img[int(round(r4.y - d)), int(round(r4.x + d))]
        assert np.all(ring_px == 32)           # floor where the ring wall would be
        assert np.all(base_video.get_frame(f)[int(round(r4.y - d)), int(round(r4.x + d))] > 100)


def test_region_occlusion_hides_the_part_of_the_ring_edge_it_covers():
    m = camera_mapping(small())
    r = scene_video(small())[0].style.ring_outer_px
    x0, y0 = m.reference_px[0]
    whole = {"type": "occlusion", "region": [x0 - r - 1, y0 - r - 1, 2 * r + 2, 2 * r + 2], "n_frames": 100}
    video = scene_video(small(whole))[0]
    assert not video.visible[:, 0].any() and video.visible[:, 1:].all()
    # a region beyond x0 + r / 2 covers 120 degrees of the edge: node 0 stays visible, 2/3 of its edge in view
    side = {"type": "occlusion", "region": [x0 + r / 2, y0 - 2 * r, 2 * r, 4 * r], "n_frames": 100}
    video = scene_video(small(side))[0]
    drift = np.abs(video.positions[:, 0, 0] - x0).max()
    assert video.visible.all()
    assert np.abs(video.edge_visible[:, 0] - 2 / 3).max() < 0.01 + 2 * drift / (np.pi * r)
    assert (video.edge_visible[:, 1:] == 1).all()


def test_node_occluder_leaves_the_asked_fraction_of_the_edge_in_view():
    for f in (0.75, 0.6, 0.4):
        occ = {"type": "occlusion", "node": 2, "edge_visible": f, "angle_deg": 30.0, "n_frames": 100}
        video = scene_video(small(occ))[0]
        assert np.abs(video.edge_visible[:, 2] - f).max() < 0.003
        assert video.visible[:, 2].all() == (f >= 0.5)
        truth = video.truth()
        assert np.allclose(truth.loc[truth.node == 2, "edge_visible"], video.edge_visible[:, 2])
        # the occluder's grey is drawn on the covered side of the wall, the floor-coloured hole on the other
        x, y = video.positions[1, 2]
        r = video.style.ring_inner_px + video.style.ring_wall_px / 2
        img = video.get_frame(1)
        c, s = np.cos(np.radians(30.0)), np.sin(np.radians(30.0))
        assert np.all(img[int(round(y + r * s)), int(round(x + r * c))] == 90)
        assert np.all(img[int(round(y - r * s)), int(round(x - r * c))] > 150)


def test_motion_blur_averages_positions_inside_the_exposure():
    still = small(dynamics={"Pi": 0.0, "D": 0.0})                    # nothing moves
    _, a = floats(still, frames=2)
    _, b = floats(small({"type": "motion_blur"}, dynamics={"Pi": 0.0, "D": 0.0}), frames=2)
    assert np.allclose(a[0], b[0], atol=1e-3)
    video, motion = scene_video(small({"type": "motion_blur", "exposure": 0.5, "samples": 5}))
    assert motion.sub_u.shape[1] >= 5
    # the blurred frame is the mean of the sub-frame renders, centred on the frame time
    assert np.array_equal(motion.sub_u[3, motion.sub_u.shape[1] // 2], motion.u[3])
    m = camera_mapping(video.scene)
    sub_p = m.positions(motion.sub_u[3])
    mean_img = np.mean([video._draw(p, t, np.ones(6, bool)).copy()
                        for p, t in zip(sub_p, m.angles(motion.sub_theta[3]))], axis=0)
    assert np.allclose(video.get_float_frame(3), mean_img, atol=1e-3)
    # the truth is the instant at the middle of the exposure, so its table's exposure is 0 (no camera)
    truth = video.truth()
    assert tracks_metadata(truth).camera.exposure == 0.0
    assert np.allclose(truth[truth["frame"] == 3].sort_values("node")[["x", "y"]].to_numpy(), m.positions(motion.u[3]))


def test_render_tracks_reproduces_the_scene_frames(tmp_path):
    video = scene_video(small({"type": "sensor_noise"}))[0]
    truth = video.truth()
    again = render_tracks(truth, small({"type": "sensor_noise"}))
    for i in (0, 5):
        assert np.array_equal(again.get_frame(i), video.get_frame(i))
    # a table with a node not seen: nothing invented, nothing drawn for it
    table = truth.copy()
    table.loc[table.node == 0, ["x", "y", "theta"]] = np.nan
    out = render_tracks(table, small(), tmp_path / "re", progress=False)
    re_truth = read_tracks(out["truth"])
    assert not re_truth[re_truth.node == 0]["visible"].any() and re_truth[re_truth.node != 0]["visible"].all()
    blur = render_tracks(truth, small({"type": "motion_blur"}))
    assert blur.sub_positions.shape[:2] == (6, 7)


def test_scene_command(tmp_path, capsys):
    from modelfit.cli import main

    path = tmp_path / "s.toml"
    path.write_text('[structure]\nwidth = 2\nlength = 3\n[dynamics]\nPi = 0.3\nduration = 10.0\nburn_in = 0.0\n'
                    '[camera]\nresolution = [240, 120]\npx_per_cm = 4.0\nlattice_spacing_cm = 12.0\n'
                    'model_time_per_second = 60.0\ncontainer = "avi"\ncodec = "FFV1"\n')
    args = ["scene", str(path), "-o", str(tmp_path / "out"), "--frames", "2", "--preview", str(tmp_path / "p.png")]
    assert main(args) == 0
    assert "truth.parquet" in capsys.readouterr().out
    assert (tmp_path / "out" / "video.avi").exists() and (tmp_path / "p.png").exists()
    assert read_tracks(tmp_path / "out" / "truth.parquet")["frame"].nunique() == 2
    assert main(args[:-4] + ["--frames", "0"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--frames" in err


# ----------------------------------------------------------------------------- committed scenes and sample

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENE_FILES = sorted((ROOT / "scenes").glob("*.toml")) + [ROOT / "sample_data" / "sample_scene.toml"]


@pytest.mark.parametrize("path", SCENE_FILES, ids=lambda p: p.name)
def test_committed_scene_files_load(path):
    scene = load_scene(path)
    assert scene.n_frames == (901 if path.parent.name == "sample_data" else 301) and scene.structure["width"] == 2 and scene.structure["length"] == 12
    assert scene.dynamics["Pi"] / 0.012713 == pytest.approx(4.17, rel=1e-3)


def test_hard_scene_hides_node_7_for_twelve_frames():
    video, _ = scene_video(load_scene(ROOT / "scenes" / "hard.toml"), frames=45)
    hidden = np.flatnonzero(~video.visible[:, 7])
    assert hidden.tolist() == list(range(30, 42)) and video.visible[:, np.arange(24) != 7].all()


def test_sample_recording_matches_its_scene_file():
    """The committed truth is what ``hexbug scene sample_data/sample_scene.toml`` makes (first frames)."""
    folder = ROOT / "sample_data" / "sample_scene"
    truth = read_tracks(folder / "truth.parquet")
    assert truth["frame"].nunique() == 901 and tracks_metadata(truth).fps == 30.0
    assert resolve(load_scene(folder / "scene_resolved.toml")) == resolve(load_scene(SCENE_FILES[-1]))
    video, motion = scene_video(load_scene(SCENE_FILES[-1]), frames=3)
    again = video.truth()
    assert np.array_equal(again[["x", "y", "theta"]].to_numpy(), truth.iloc[:72][["x", "y", "theta"]].to_numpy())
    # the oscillation regime: the transverse polarization reverses within the 30 s
    data = np.load(folder / "trajectory.npz")
    m_perp = np.sin(data["theta"]).mean(axis=1)
    assert m_perp.max() > 0.4 and m_perp.min() < -0.4
    import cv2

    cap = cv2.VideoCapture(str(folder / "video.mp4"))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 901
    ok, first = cap.read()
    # H.264 is lossy: compare the pictures, not the bytes
    a, b = first.astype(float).mean(axis=-1), video.get_frame(0).astype(float).mean(axis=-1)
    assert ok and np.corrcoef(a.ravel(), b.ravel())[0, 1] > 0.98 and np.abs(a - b).mean() < 5.0


@pytest.mark.slow
def test_sample_recording_regenerates_bit_for_bit(tmp_path):
    folder = ROOT / "sample_data" / "sample_scene"
    paths = make_scene(SCENE_FILES[-1], tmp_path, progress=False)
    pd.testing.assert_frame_equal(read_tracks(paths["truth"]), read_tracks(folder / "truth.parquet"))
    assert np.array_equal(np.load(paths["trajectory"])["u"], np.load(folder / "trajectory.npz")["u"])


def _circle_fit_centre(image, guess, radius):
    """Centre of a ring from its outer edge: half-level crossings along rays between the springs,
    then an algebraic (Kasa) circle fit. Independent of the renderer's code."""
    from scipy.ndimage import map_coordinates

    grey = image.astype(float).mean(axis=-1)
    outside = 32.0
    half = 0.5 * (235.0 + outside)
    pts = []
    for quadrant in (45, 135, 225, 315):
        for a in np.deg2rad(quadrant + np.linspace(-25, 25, 11)):
            r = np.arange(radius - 2.0, radius + 2.0, 0.02)
            xs, ys = guess[0] + r * np.cos(a), guess[1] + r * np.sin(a)
            prof = map_coordinates(grey, [ys, xs], order=1)
            k = np.flatnonzero((prof[:-1] >= half) & (prof[1:] < half))[-1]
            f = (prof[k] - half) / (prof[k] - prof[k + 1])
            rr = r[k] + f * (r[k + 1] - r[k])
            pts.append([guess[0] + rr * np.cos(a), guess[1] + rr * np.sin(a)])
    pts = np.array(pts)
    a_mat = np.column_stack([2 * pts, np.ones(len(pts))])
    sol = np.linalg.lstsq(a_mat, (pts ** 2).sum(axis=1), rcond=None)[0]
    return sol[:2]


def test_truth_matches_ring_centres_measured_in_the_written_frames():
    """End to end: ring centres fitted in the 8-bit frames of a clean 8 px/cm scene, within 0.05 px."""
    scene = small(camera={"resolution": [480, 240], "px_per_cm": 8.0})
    video = scene_video(scene, frames=2)[0]
    truth = video.truth()
    errs = []
    for f in range(2):
        frame = video.get_frame(f)
        for r in truth[truth.frame == f].itertuples():
            c = _circle_fit_centre(frame, [r.x, r.y], video.style.ring_outer_px)
            errs.append(c - [r.x, r.y])
    errs = np.array(errs)
    assert np.abs(errs).max() < 0.05
    assert np.abs(errs.mean(axis=0)).max() < 0.02


def test_render_tracks_puts_a_model_units_table_through_the_camera():
    from modelfit.model.simulate import simulate_ladder, trajectory_to_tracks

    scene = small()
    net = Ladder(2, 3, 1.28, spacing=10.0)
    traj = simulate_ladder(net, pi=0.3, noise=0.05, n_steps=40, save_every=10, seed=1)
    table = trajectory_to_tracks(traj, net)
    video = render_tracks(table, scene)
    m = camera_mapping(scene)
    assert np.allclose(video.positions, m.positions(traj.u))
    assert np.allclose(video.theta, m.angles(traj.theta))
    table.attrs["metadata"] = tracks_metadata(table).replace(reference_positions=None)
    with pytest.raises(SceneError, match="reference_positions"):
        render_tracks(table, scene)


def test_shot_noise_variance_grows_with_the_grey_level():
    cam = {"resolution": [480, 240], "px_per_cm": 8.0}
    _, clean = floats(small(camera=cam), frames=1)
    _, noisy = floats(small({"type": "sensor_noise", "sigma": 2.0, "shot": 0.5}, camera=cam), frames=1)
    d = noisy[0] - clean[0]
    floor = np.abs(clean[0] - 32.0) < 1e-4
    ring = np.abs(clean[0] - 235.0) < 1e-3
    assert floor.sum() > 200000 and ring.sum() > 500
    # variance sigma^2 + shot * I; relative error of a variance from n draws ~ sqrt(2 / n)
    assert d[floor].var() == pytest.approx(4 + 0.5 * 32, rel=5 * np.sqrt(2 / floor.sum()))
    assert d[ring].var() == pytest.approx(4 + 0.5 * 235, rel=5 * np.sqrt(2 / ring.sum()))


def test_dynamics_extra_options_reach_the_simulator():
    base = simulate_scene(small())
    nonlinear = simulate_scene(small(dynamics={"extra": {"nonlinear": True}}))
    assert not np.array_equal(base.u, nonlinear.u)                 # geometric springs change the motion
    assert np.abs(base.u - nonlinear.u).max() > 1e-6
    with pytest.raises(SceneError, match="extra"):
        simulate_scene(small(dynamics={"extra": {"bogus": 1}}))


# ----------------------------------------------------------------------------- video codecs

def _decode(path):
    """All frames of a video file read back by OpenCV, and its announced count, fps and size."""
    import cv2

    cap = cv2.VideoCapture(str(path))
    info = (int(cap.get(cv2.CAP_PROP_FRAME_COUNT)), cap.get(cv2.CAP_PROP_FPS),
            int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
    frames = []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        frames.append(f)
    cap.release()
    return np.array(frames), info


def test_h264_crf_mapping():
    from modelfit.scenes.h264 import h264_crf

    assert [h264_crf(q) for q in (100, 95, 81, 50, 40, 15, 1)] == [0, 18, 23, 34, 37, 46, 51]
    crfs = [h264_crf(q) for q in range(1, 101)]
    assert all(a >= b for a, b in zip(crfs, crfs[1:]))


def test_h264_scene_decodes_with_its_frame_count_size_fps_and_frames(tmp_path):
    # fps 25: 2.4 model time units a frame, 5 frames over the 10 units
    scene = small(camera={"codec": "h264", "fps": 25.0})
    paths = make_scene(scene, tmp_path, progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scene_resolved.toml", "trajectory.npz", "truth.parquet",
                                                           "video.mp4"]               # no partial file left
    decoded, (count, fps, w, h) = _decode(paths["video"])
    assert (count, fps, w, h) == (5, 25.0, 240, 120) and decoded.shape == (5, 120, 240, 3)
    video = scene_video(scene)[0]
    err = decoded.astype(float) - np.array([video.get_frame(i) for i in range(5)])
    # measured (quality 95 = crf 18): mean |error| 1.7-2.2 grey levels a frame, of which ~0.9 is the floor
    # 32 -> 31 of limited-range YUV; the rest is at the edges (4:2:0 chroma, quantization)
    assert np.abs(err).mean(axis=(1, 2, 3)).max() < 3.0
    assert abs(err.mean()) < 1.5


def test_h264_quality_sets_the_loss(tmp_path):
    """Lower quality (higher crf) loses more; crf 0 keeps greys to 1 level (limited-range 8-bit YUV)."""
    from scipy.ndimage import distance_transform_edt

    def round_trip(scene, name):
        decoded, _ = _decode(make_scene(scene, tmp_path / name, progress=False)["video"])
        video = scene_video(scene)[0]
        return decoded.astype(int), np.array([video.get_frame(i) for i in range(len(video))]).astype(int)

    maes, runs = [], {}
    for q in (100, 95, 40, 15):                                   # crf 0, 18, 37, 46
        runs[q] = round_trip(small(camera={"codec": "h264", "quality": q}), str(q))
        maes.append(np.abs(runs[q][0] - runs[q][1]).mean())
    assert maes == sorted(maes) and len(set(maes)) == 4
    # measured mean |error|: 1.21, 2.02, 5.95, 9.30 grey levels (crf 0: mostly the floor 32 -> 31)
    assert maes[0] < 1.5 and maes[-1] > 6.0
    # crf 0: grey pixels (floor, rings, springs) at least 4 px from colour (the 4:2:0 chroma filter
    # spreads over ~3 px; measured: 4 levels at 3 px, 1 beyond) come back within one level
    # (limited-range 8-bit YUV)
    decoded, frames = runs[100]
    grey = np.all(frames == frames[..., :1], axis=-1)
    far = np.array([distance_transform_edt(g) for g in grey]) >= 4
    assert far.mean() > 0.9 and np.abs(decoded - frames)[far].max() <= 1


def test_h264_same_frames_same_bytes(tmp_path):
    fx = ({"type": "sensor_noise"}, {"type": "flicker", "jitter": 0.02}, {"type": "camera_shake"})
    a = make_scene(small(*fx, camera={"codec": "h264"}), tmp_path / "a", progress=False)["video"]
    b = make_scene(small(*fx, camera={"codec": "h264"}), tmp_path / "b", progress=False)["video"]
    c = make_scene(small(*fx, camera={"codec": "h264", "seed": 1}), tmp_path / "c", progress=False)["video"]
    assert a.read_bytes() == b.read_bytes() and a.read_bytes() != c.read_bytes()


@pytest.mark.parametrize("container,codec", [("mp4", "mp4v"), ("avi", "MJPG"), ("avi", "FFV1"), ("avi", "XVID")])
def test_opencv_codecs_still_write_every_frame(tmp_path, container, codec):
    scene = small(camera={"container": container, "codec": codec})
    paths = make_scene(scene, tmp_path, progress=False)
    decoded, (count, fps, w, h) = _decode(paths["video"])
    assert paths["video"].name == f"video.{container}" and decoded.shape == (6, 120, 240, 3)
    assert (fps, w, h) == (30.0, 240, 120)
    frames = np.array([f for f in scene_video(scene)[0]])
    assert np.abs(decoded.astype(float) - frames).mean() < (0.01 if codec == "FFV1" else 6.0)


def test_ffmpeg_failure_is_one_line_with_what_it_said(tmp_path):
    from hexbug_tracking.errors import VideoError
    from modelfit.scenes.h264 import write_h264

    frames = [np.zeros((16, 32, 3), np.uint8)] * 3
    with pytest.raises(VideoError) as info:
        write_h264(frames, tmp_path / "v.mp4", size=(32, 16), fps=30.0, crf=18, preset="no-such-preset")
    msg = str(info.value)
    assert "\n" not in msg and "ffmpeg could not encode v.mp4" in msg and "invalid preset 'no-such-preset'" in msg
    assert list(tmp_path.iterdir()) == []                        # neither the video nor a partial file
    with pytest.raises(VideoError, match=r"frame 1 is uint8 \(16, 30, 3\)"):
        write_h264([frames[0], np.zeros((16, 30, 3), np.uint8)], tmp_path / "v.mp4", size=(32, 16), fps=30.0, crf=18)
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(VideoError, match="even frame size"):
        write_h264(frames, tmp_path / "v.mp4", size=(31, 16), fps=30.0, crf=18)


def test_missing_ffmpeg_says_what_to_install(tmp_path, monkeypatch):
    import imageio_ffmpeg

    from hexbug_tracking.errors import VideoError

    def no_binary():
        raise RuntimeError("No ffmpeg exe could be found")

    monkeypatch.setattr(imageio_ffmpeg, "get_ffmpeg_exe", no_binary)
    with pytest.raises(VideoError, match="imageio-ffmpeg.*'mp4v'"):
        make_scene(small(camera={"codec": "h264"}), tmp_path, progress=False)
    assert not (tmp_path / "video.mp4").exists()
