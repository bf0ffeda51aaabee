"""The tracker on lab-like footage: bodies of any colour, head and tail from all the evidence, partly
hidden rings, and the per-row quality columns, against the scenes' exact truth.

Body colours are chosen with the floor's luminance (OpenCV's grey weights), so a grey-level method
cannot see the bodies (each test asserts it); marker kinds: the scene's coloured default, white, and
none. Head/tail runs on simulated dynamics (the model's own motion, so that the motion evidence is
the physics'), small rings (outer radius 10-14 px), motion blur with exposure averaging and optical
blur.
"""

import warnings

import numpy as np
import pytest
from _scenes import ladder_video

from hexbug_tracking.heading import LOW_CONFIDENCE
from hexbug_tracking.io.tracks import tracks_metadata
from hexbug_tracking.track import track_video
from modelfit import parse_scene
from modelfit.scenes.recording import scene_video

SMALL = dict(width=2, length=4, resolution=(640, 360))
GREY = np.array([0.299, 0.587, 0.114])  # R, G, B weights of OpenCV's BGR2GRAY
CAMERA = [{"type": "gaussian_blur", "sigma_px": 0.7}, {"type": "sensor_noise", "sigma": 3.0},
          {"type": "compression", "quality": 85}]


def _iso_luminant(floor_grey, hues=(0, 60, 120, 180, 240, 300)):
    """RGB body colours of the given hues with the floor's luminance and one chroma (the largest in gamut)."""
    def colour(hue, chroma):
        h = np.radians(hue)
        v = np.array([np.cos(h), np.cos(h - 2 * np.pi / 3), np.cos(h + 2 * np.pi / 3)])
        v -= GREY @ v
        return floor_grey + chroma * v / np.linalg.norm(v)
    chroma = 200.0
    while any(((colour(h, chroma) < 0) | (colour(h, chroma) > 255)).any() for h in hues):
        chroma -= 1.0
    return [[int(round(c)) for c in colour(h, chroma)] for h in hues]


def _pivot(table, column):
    return table.pivot(index="frame", columns="node", values=column).to_numpy()


def _longest_run(mask):
    """Longest run of True down each column."""
    best = np.zeros(mask.shape[1], int)
    cur = np.zeros(mask.shape[1], int)
    for row in mask:
        cur = np.where(row, cur + 1, 0)
        best = np.maximum(best, cur)
    return best


@pytest.mark.parametrize("effects", [[], CAMERA], ids=["clean", "camera"])
@pytest.mark.parametrize("marker", ["coloured", "white", "none"])
@pytest.mark.parametrize("floor", [60, 180], ids=["dark_floor", "light_floor"])
def test_polarity_of_bodies_with_the_floors_luminance(floor, marker, effects):
    bodies = _iso_luminant(floor)
    assert np.abs(np.array(bodies) @ GREY - floor).max() < 1.0  # invisible in grey levels
    appearance = {"floor_colour": [floor] * 3, "body_colours": bodies}
    if marker == "white":
        appearance["marker_colour"] = [255, 255, 255]
    elif marker == "none":
        appearance["marker_radius_cm"] = 0.0
    frames, pos, theta, vis = ladder_video(n_frames=30, seed=8, effects=effects, appearance=appearance,
                                           contrast="light_on_dark" if floor < 128 else "dark_on_light", **SMALL)
    table = track_video(frames, width=2, length=4, progress=False)
    err = np.degrees(np.abs(np.angle(np.exp(1j * (_pivot(table, "theta") - theta)))))
    rmse = np.sqrt(np.mean(err ** 2, axis=0))
    assert err.max() < 90  # no head/tail flip
    assert rmse.max() <= 2 * np.median(rmse)
    assert rmse.max() < (1.0 if effects else 0.5)
    markers = tracks_metadata(table).parameters["markers"]["colour"]
    assert all((c is None) == (marker == "none") for c in markers)


def _simulated(marker, px_per_cm, *, seed=0, frames=300, body_offset_cm=0.25, pi_ratio=4.17, noise=0.01):
    appearance = {"body_offset_cm": body_offset_cm}
    if marker == "white":
        appearance["marker_colour"] = [255, 255, 255]
    elif marker == "none":
        appearance["marker_radius_cm"] = 0.0
    raw = {"structure": {"width": 2, "length": 12},
           "dynamics": {"duration": 5.0 * frames, "seed": seed, "Pi_over_omega1_sq": pi_ratio, "D": noise},
           "camera": {"resolution": [640, 360], "px_per_cm": px_per_cm, "seed": seed},
           "appearance": appearance,
           "effects": [{"type": "motion_blur", "exposure": 0.5}, {"type": "gaussian_blur", "sigma_px": 0.8},
                       {"type": "sensor_noise", "sigma": 3.0}]}
    video, _ = scene_video(parse_scene(raw))
    images = np.stack([video.get_frame(i) for i in range(len(video))])
    assert np.abs(images[5].astype(int) - video.get_frame(6).astype(int)).max() > 0
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        table = track_video(images, width=2, length=12, progress=False)
    truth = video.truth()
    flipped = np.abs(np.angle(np.exp(1j * (_pivot(table, "theta") - _pivot(truth, "theta"))))) > np.pi / 2
    return table, flipped, caught, video


@pytest.mark.parametrize("marker,px_per_cm", [("white", 3.6), ("coloured", 5.0)])
def test_head_and_tail_on_small_blurred_rings(marker, px_per_cm):
    table, flipped, caught, video = _simulated(marker, px_per_cm)
    assert 10 <= video.style.ring_outer_px <= 14
    assert video.scene.effect_names >= {"motion_blur", "gaussian_blur"}
    summary = tracks_metadata(table).summary
    assert _longest_run(flipped).max() <= 5
    assert min(summary["sign_confidence"]) >= LOW_CONFIDENCE and not caught
    z = summary["heading_evidence_z"]
    assert np.median(z["marker"]) > 10 and np.median(z["body"]) > 10 and np.median(z["motion"]) > 1


def test_vanishing_evidence_is_reported_not_guessed():
    """No marker, the body centred in its ring: only the motion tells head from tail, weakly at the
    clamped ends of the ladder. Every node flipped for more than a few frames is reported, with a
    warning, and the evidence of the others is the motion's."""
    table, flipped, caught, video = _simulated("none", 4.3, body_offset_cm=0.0)
    summary = tracks_metadata(table).summary
    long_flips = np.flatnonzero(_longest_run(flipped) > 5)
    assert set(long_flips) <= set(summary["uncertain_heading_nodes"])
    assert summary["uncertain_heading_nodes"] and any("head and tail uncertain" in str(w.message) for w in caught)
    confident = np.setdiff1d(np.arange(24), summary["uncertain_heading_nodes"])
    assert len(confident) and not flipped[:, confident].any()
    assert np.median(np.array(summary["heading_evidence_z"]["motion"])[confident]) > 2


@pytest.mark.slow
@pytest.mark.parametrize("marker", ["white", "coloured", "none"])
@pytest.mark.parametrize("px_per_cm", [3.6, 4.3, 5.0])
def test_head_and_tail_on_small_blurred_rings_every_marker_and_size(marker, px_per_cm):
    for seed in (1, 2):
        table, flipped, caught, video = _simulated(marker, px_per_cm, seed=seed)
        summary = tracks_metadata(table).summary
        runs = _longest_run(flipped)
        assert set(np.flatnonzero(runs > 5)) <= set(summary["uncertain_heading_nodes"])
        assert runs.max() <= 5


# ----------------------------------------------------------------------------- partly hidden rings

@pytest.mark.parametrize("px_per_cm", [10.0, 5.0])
def test_partly_hidden_rings_are_measured_from_their_visible_edge(px_per_cm):
    node, window = 5, slice(5, 25)
    base = dict(n_frames=30, seed=4, px_per_cm=px_per_cm, **SMALL)
    noise = [{"type": "sensor_noise", "sigma": 3.0}]
    frames, pos, theta, vis = ladder_video(effects=noise, **base)
    clean = track_video(frames, width=2, length=4, progress=False)
    err0 = np.hypot(_pivot(clean, "x") - pos[..., 0], _pivot(clean, "y") - pos[..., 1])
    unoccluded = np.sqrt(np.mean(err0[window, node] ** 2))
    for visible in (0.75, 0.6, 0.4):
        occluder = {"type": "occlusion", "node": node, "edge_visible": visible, "angle_deg": 40.0, "start_frame": 5,
                    "n_frames": 20}
        frames, pos, theta, vis, video = ladder_video(effects=noise + [occluder], return_video=True, **base)
        truth = video.truth()
        assert np.allclose(_pivot(truth, "edge_visible")[window, node], visible, atol=0.01)
        table = track_video(frames, width=2, length=4, progress=False)
        x, y = _pivot(table, "x"), _pivot(table, "y")
        found = np.isfinite(x)
        assert np.array_equal(found, vis)  # measured where at least half the edge is seen, never invented
        if visible >= 0.5:
            err = np.hypot(x - pos[..., 0], y - pos[..., 1])[window, node]
            assert np.sqrt(np.mean(err ** 2)) <= 2 * unoccluded
            fraction = _pivot(table, "edge_fraction")
            assert fraction[window, node].max() < fraction[:5, node].min()
            # the occluder reaches inside the ring: the body is not measured rather than measured wrong
            assert np.isnan(_pivot(table, "theta")[window, node]).all()
        else:
            assert not found[window, node].any() and found[:5, node].all() and found[25:, node].all()


@pytest.mark.parametrize("case", ["noise", "blur_noise", "small_noise"])
def test_quality_columns_match_the_errors(case):
    """sigma_xy and sigma_theta come from each fit's own residuals and pixel noise; over many rows
    they match the rms errors against the truth within a factor 2."""
    effects = {"noise": [{"type": "sensor_noise", "sigma": 8.0}],
               "blur_noise": [{"type": "gaussian_blur", "sigma_px": 1.0}, {"type": "sensor_noise", "sigma": 5.0}],
               "small_noise": [{"type": "sensor_noise", "sigma": 5.0}]}[case]
    frames, pos, theta, vis = ladder_video(n_frames=20, seed=3, effects=effects,
                                           px_per_cm=4.5 if case == "small_noise" else 10.0, **SMALL)
    table = track_video(frames, width=2, length=4, progress=False)
    err_xy = np.concatenate([(_pivot(table, "x") - pos[..., 0]).ravel(), (_pivot(table, "y") - pos[..., 1]).ravel()])
    err_theta = np.angle(np.exp(1j * (_pivot(table, "theta") - theta)))
    ratio_xy = np.sqrt(np.mean(err_xy ** 2) / np.mean(_pivot(table, "sigma_xy") ** 2))
    ratio_theta = np.sqrt(np.mean(err_theta ** 2) / np.mean(_pivot(table, "sigma_theta") ** 2))
    assert 0.5 < ratio_xy < 2 and 0.5 < ratio_theta < 2
    assert np.all(_pivot(table, "edge_fraction") > 0.6)


# ----------------------------------------------------------------------------- bigger structures and frames

def _ring_scale(r_out):
    """px_per_cm and the wall (cm) that give rings of outer radius ``r_out`` px (walls at least 1.2 px)."""
    ppc = r_out / 2.8
    return (ppc, 0.3) if 0.3 * ppc >= 1.2 else ((r_out - 1.2) / 2.5, 1.2 / ((r_out - 1.2) / 2.5))


def _track_scores(width, length, resolution, ppc, n_frames, effects, wall_cm=0.3):
    frames, pos, theta, vis = ladder_video(n_frames=n_frames, width=width, length=length, resolution=resolution,
                                           px_per_cm=ppc, effects=effects, seed=6, appearance={"ring_wall_cm": wall_cm})
    table = track_video(frames, width=width, length=length, progress=False)
    err = np.hypot(_pivot(table, "x") - pos[..., 0], _pivot(table, "y") - pos[..., 1])
    dth = np.degrees(np.angle(np.exp(1j * (_pivot(table, "theta") - theta))))
    return np.sqrt(np.mean(err ** 2)), np.sqrt(np.mean(dth ** 2)), np.abs(dth).max()


@pytest.mark.parametrize("r_out", [12, 60])
def test_ring_sizes_12_to_60_px_meet_the_targets(r_out):
    ppc, wall = _ring_scale(r_out)
    resolution = [int(2 * np.ceil((6 * 8.5 + 6) * ppc / 2)), int(2 * np.ceil(max((2 * 8.5 + 6) * ppc, 160) / 2))]
    for effects, (target_px, target_deg) in (([], (0.02, 0.5)), (CAMERA, (0.05, 1.0))):
        rmse, theta_rmse, worst = _track_scores(2, 4, resolution, ppc, 6, effects, wall)
        assert rmse < target_px and theta_rmse < target_deg and worst < 90


@pytest.mark.slow
@pytest.mark.parametrize("case", ["W6xL30_1080p", "W2xL12_4K", "rings_16_to_40"])
def test_big_ladders_big_frames_and_ring_sizes(case):
    if case == "W6xL30_1080p":
        runs = [(6, 30, (1920, 1080), 6.5)]
    elif case == "W2xL12_4K":
        runs = [(2, 12, (3840, 2160), 30.0)]
    else:
        runs = [(2, 4, (int(2 * np.ceil(57 * r / 2.8 / 2)), int(2 * np.ceil(23 * r / 2.8 / 2))), r / 2.8)
                for r in (16, 20, 28, 40)]
    for width, length, resolution, ppc in runs:
        for effects, (target_px, target_deg) in (([], (0.02, 0.5)), (CAMERA, (0.05, 1.0))):
            rmse, theta_rmse, worst = _track_scores(width, length, resolution, ppc, 10, effects)
            assert rmse < target_px and theta_rmse < target_deg and worst < 90, (width, length, resolution, effects)


@pytest.mark.parametrize("effects", [[], CAMERA], ids=["clean", "camera"])
def test_triangular_patch_tracked_on_its_own_sites(effects):
    from modelfit.scenes.scene import scene_network

    frames, pos, theta, vis, video = ladder_video(n_frames=10, structure={"network": "triangular", "side": 3},
                                                  resolution=(800, 640), px_per_cm=7.0, seed=2, rotation_deg=12.0,
                                                  effects=effects, return_video=True)
    table = track_video(frames, network=scene_network(video.scene), progress=False)
    meta = tracks_metadata(table)
    assert meta.structure.name.startswith("triangular patch of 19 nodes")
    assert meta.summary["lattice_angle_deg"] == pytest.approx(12.0, abs=0.5)
    err = np.hypot(_pivot(table, "x") - pos[..., 0], _pivot(table, "y") - pos[..., 1])  # node i at node i's truth
    dth = np.degrees(np.abs(np.angle(np.exp(1j * (_pivot(table, "theta") - theta)))))
    assert np.sqrt(np.mean(err ** 2)) < (0.05 if effects else 0.02) and np.sqrt(np.mean(dth ** 2)) < 0.5
    assert dth.max() < 90


def test_track_network_file_from_the_command_line(tmp_path, capsys):
    from _scenes import write_folder

    from hexbug_tracking.io.network import write_network
    from hexbug_tracking.io.tracks import read_tracks
    from hexbug_tracking.networks import TriangularLattice
    from modelfit.cli import main as hexbug
    from modelfit.scenes.scene import scene_network

    frames, pos, theta, vis, video = ladder_video(n_frames=4, structure={"network": "triangular", "side": 3},
                                                  resolution=(800, 640), px_per_cm=7.0, seed=3, return_video=True)
    folder = write_folder(frames, tmp_path / "frames")
    net = write_network(scene_network(video.scene), tmp_path / "patch.toml")
    out = tmp_path / "t.parquet"
    assert hexbug(["track", str(folder), "--network", str(net), "-o", str(out), "--quiet"]) == 0
    table = read_tracks(out)
    assert np.sqrt(np.nanmean((_pivot(table, "x") - pos[..., 0]) ** 2)) < 0.05
    assert hexbug(["track", str(folder), "--network", str(net), "--width", "2", "--length", "4", "-o", str(out)]) == 2
    assert "either --width and --length" in capsys.readouterr().err
    write_network(TriangularLattice(4), tmp_path / "big.toml")
    assert hexbug(["track", str(folder), "--network", str(tmp_path / "big.toml"), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "found 19 rings, expected the 37 nodes" in err[0]
