"""Camera geometry (issue 15, point 4): the lens model and camera.json, ``hexbug calibrate``, floor
coordinates of a tilted camera with barrel distortion (against exact scene truth), the ring-centre
(ellipse-centre) bias, scenes seen through a camera, and the first-frame search when the rings'
apparent size varies across the frame.

The tilted scene: 1280 x 720, camera tilted by 10 deg about an axis at 30 deg, barrel distortion
k1 = -0.1 (a 53 deg lens), rings of 21 px outer radius, a ladder at rest in frame 0 that then
swings. "px-equivalent": floor errors times the floor map's pixels per floor unit at the frame centre.
"""

from __future__ import annotations

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest

from hexbug_tracking.arrays import tracks_to_arrays
from hexbug_tracking.calibration import calibrate_camera
from hexbug_tracking.camera import CameraModel, distort_points, read_camera, undistort_points, write_camera
from hexbug_tracking.detect.first_frame import find_rings
from hexbug_tracking.errors import CameraError, ParameterError, SceneError
from hexbug_tracking.floor import FloorMap, fit_floor_map, floor_coordinates, ring_centre_bias
from hexbug_tracking.io.tracks import read_tracks, tracks_metadata, write_tracks
from hexbug_tracking.io.video import ArraySource
from hexbug_tracking.track import track_video
from modelfit.cli import main as hexbug
from modelfit.scenes.camera import board_image
from modelfit.scenes.recording import make_scene, scene_video
from modelfit.scenes.scene import parse_scene

TILTED = {"tilt_deg": 10.0, "tilt_axis_deg": 30.0, "distortion": [-0.1, 0.0, 0.0, 0.0, 0.0], "px_per_cm": 7.5}
N_FRAMES = 40


def _scene(camera=None, *, frames=N_FRAMES, **dynamics):
    return parse_scene({"dynamics": {"duration": 5.0 * (frames - 1), "burn_in": 0.0, "seed": 3, **dynamics},
                        "camera": {**TILTED, **(camera or {})}}, source="test")


def _px_error(floor, truth):
    """Rms distance (px-equivalent) of the floor positions from the truth's, over nodes and frames."""
    f, t = floor.sort_values(["frame", "node"]), truth.sort_values(["frame", "node"])
    scale = tracks_metadata(floor).camera.calibration["floor"]["px_per_unit"]
    d = np.hypot(f["x_floor"].to_numpy() - t["x_floor"].to_numpy(), f["y_floor"].to_numpy() - t["y_floor"].to_numpy())
    assert np.isfinite(d).all()
    return float(np.sqrt(np.mean(d ** 2)) * scale)


@pytest.fixture(scope="module")
def tilted():
    video, _ = scene_video(_scene())
    frames = np.stack([video.get_frame(i) for i in range(len(video))])
    tracks = track_video(ArraySource(frames, fps=30.0), width=2, length=12, progress=False)
    return dict(video=video, frames=frames, truth=video.truth(), tracks=tracks, camera=video.view.camera)


def _board_poses(size, n_side=3, seed=0):
    """Views of a 10 x 7 board spread over the frame, tilted by 15-30 deg, about 1/3 of the frame wide."""
    w, h = size
    rng = np.random.default_rng(seed)
    poses = []
    for u in np.linspace(0.2, 0.8, n_side):
        for v in np.linspace(0.22, 0.78, n_side):
            rv = np.array([rng.choice([-1, 1]) * rng.uniform(0.25, 0.5), rng.choice([-1, 1]) * rng.uniform(0.25, 0.5),
                           rng.uniform(-0.2, 0.2)])
            z = rng.uniform(30, 36) * w / 1280
            t = z * np.array([(u * w - (w - 1) / 2) / w, (v * h - (h - 1) / 2) / w, 1.0]) - cv2.Rodrigues(rv)[0] @ [5.0, 3.5, 0]
            poses.append((rv, t))
    return poses


@pytest.fixture(scope="module")
def boards(tilted):
    """Checkerboard and ChArUco views through the tilted scene's own camera."""
    cam = tilted["camera"]
    poses = _board_poses(cam.image_size)
    return {board: [board_image(cam, p, pattern=(10, 7), square_px=60, board=board, supersample=1) for p in poses]
            for board in ("checkerboard", "charuco")}


# ----------------------------------------------------------------------------- the lens model and its file

def test_undistort_is_the_inverse_of_distort_to_1e9_px():
    cam = CameraModel([[1280.0, 0.3, 641.0], [0, 1275.0, 358.0], [0, 0, 1]], [-0.3, 0.1, 0.001, -0.002, 0.01],
                      (1280, 720))
    pts = np.random.default_rng(0).uniform([-0.5, -0.5], [1279.5, 719.5], (20000, 2))
    pts[:4] = [[-0.5, -0.5], [1279.5, -0.5], [-0.5, 719.5], [1279.5, 719.5]]  # the corners, where it is hardest
    assert np.abs(distort_points(cam, undistort_points(cam, pts)) - pts).max() < 1e-9
    assert np.abs(undistort_points(cam, distort_points(cam, pts)) - pts).max() < 1e-9
    moved = np.hypot(*(undistort_points(cam, pts) - pts).T)
    assert moved.max() > 50  # a strong lens: the points do move
    assert np.isnan(undistort_points(cam, [[np.nan, 1.0]])).all()
    ideal = CameraModel.ideal(640, 480)
    np.testing.assert_array_equal(undistort_points(ideal, pts[:10]), pts[:10])


def test_camera_file_round_trip(tmp_path):
    cam = CameraModel([[1000.0, 0, 639.2], [0, 1001.0, 360.4], [0, 0, 1]], [-0.12, 0.03, 1e-4, -2e-4, 0.0],
                      (1280, 720), 0.04, {"board": "checkerboard"})
    back = read_camera(write_camera(cam, tmp_path / "camera.json"))
    np.testing.assert_array_equal(back.matrix, cam.matrix)
    np.testing.assert_array_equal(back.distortion, cam.distortion)
    assert back.image_size == (1280, 720) and back.rms_px == 0.04 and back.calibration == {"board": "checkerboard"}


GOOD = CameraModel.ideal(640, 480).to_dict()
BAD_FILES = {
    "missing_key": ({k: v for k, v in GOOD.items() if k != "camera_matrix"}, "camera_matrix"),
    "unknown_key": ({**GOOD, "focal": 3}, "focal"),
    "not_a_matrix": ({**GOOD, "camera_matrix": [[1, 0], [0, 1]]}, "camera_matrix"),
    "negative_focal": ({**GOOD, "camera_matrix": [[-500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]]}, "camera_matrix"),
    "three_coefficients": ({**GOOD, "distortion": [0.1, 0.0, 0.0]}, "distortion"),
    "text_coefficient": ({**GOOD, "distortion": ["a", 0, 0, 0, 0]}, "distortion"),
    "folding_lens": ({**GOOD, "distortion": [-0.9, 0, 0, 0, 0]}, "distortion"),
    "bad_size": ({**GOOD, "image_size": [640]}, "image_size"),
    "not_a_camera": ({**GOOD, "kind": "hexbug scene"}, "kind"),
    "newer_schema": ({**GOOD, "schema_version": 99}, "newer"),
}


@pytest.mark.parametrize("case", list(BAD_FILES))
def test_bad_camera_file_is_a_one_line_error_naming_the_key(tmp_path, case):
    data, key = BAD_FILES[case]
    path = tmp_path / "camera.json"
    path.write_text(json.dumps(data))
    with pytest.raises(CameraError) as info:
        read_camera(path)
    assert key in str(info.value) and "\n" not in str(info.value)


def test_track_with_a_bad_camera_file_prints_one_line(tmp_path, capsys):
    (tmp_path / "frames").mkdir()
    cv2.imwrite(str(tmp_path / "frames" / "f0.png"), np.zeros((48, 64, 3), np.uint8))
    bad = tmp_path / "camera.json"
    bad.write_text(json.dumps({**GOOD, "distortion": [0.1, 0.0]}))
    args = ["track", str(tmp_path / "frames"), "--width", "2", "--length", "4", "-o", str(tmp_path / "t.parquet")]
    out = subprocess.run([sys.executable, "-m", "modelfit.cli", *args, "--camera", str(bad)], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1 and "distortion" in out.stderr, out.stderr
    for camera, words in ((tmp_path / "nothere.json", "no such camera file"),
                          (tmp_path / "frames" / "f0.png", "not a readable JSON")):
        assert hexbug([*args, "--camera", str(camera)]) == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and words in err, err
    assert not (tmp_path / "t.parquet").exists()


# ----------------------------------------------------------------------------- hexbug calibrate

def _mapping_mismatch(true: CameraModel, found: CameraModel, points):
    """Rms distance (px) between the two lenses' undistorted images of ``points``, after the homography
    that best relates them (a calibration is defined up to a rotation of the camera frame and a change
    of K, which a floor homography absorbs): what is left is the error of the distortion itself."""
    a, b = undistort_points(true, points), undistort_points(found, points)
    h, _ = cv2.findHomography(b, a, 0)
    mapped = cv2.perspectiveTransform(b.reshape(-1, 1, 2), h).reshape(-1, 2)
    return float(np.sqrt(np.mean(np.sum((mapped - a) ** 2, axis=1))))


@pytest.mark.parametrize("board", ["checkerboard", "charuco"])
def test_calibrate_recovers_focal_length_and_distortion(tilted, boards, board):
    true = tilted["camera"]
    camera, report = calibrate_camera(boards[board], board=board, pattern=(10, 7))
    assert len(report["used"]) == len(boards[board]) and report["rms_px"] < 0.1
    np.testing.assert_allclose(np.diag(camera.matrix)[:2], np.diag(true.matrix)[:2], rtol=5e-3)
    assert camera.distortion[0] < -0.05  # the barrel lens was seen
    ys, xs = np.mgrid[40:680:20, 60:1220:20]
    grid = np.column_stack([xs.ravel(), ys.ravel()]).astype(float)
    assert _mapping_mismatch(true, camera, grid) < 0.05
    # without the distortion terms the same views leave a much larger mismatch (the hard case happened)
    assert _mapping_mismatch(true, CameraModel(camera.matrix, np.zeros(5), camera.image_size), grid) > 1.0


def test_calibrate_cli_writes_camera_json(tmp_path, capsys, boards):
    for i, view in enumerate(boards["checkerboard"]):
        cv2.imwrite(str(tmp_path / f"view{i:02d}.png"), view)
    cv2.imwrite(str(tmp_path / "blank.png"), np.full((720, 1280), 128, np.uint8))
    assert hexbug(["calibrate", str(tmp_path), "-o", str(tmp_path / "camera.json"), "--quiet"]) == 0
    assert hexbug(["calibrate", *map(str, sorted(tmp_path.glob("*.png"))), "-o", str(tmp_path / "c2.json")]) == 0
    out = capsys.readouterr().out
    assert f"calibrated from {len(boards['checkerboard'])} of {len(boards['checkerboard']) + 1} images" in out
    assert "no board found in: blank.png" in out
    cam = read_camera(tmp_path / "camera.json")
    assert cam.image_size == (1280, 720) and cam.calibration["images_used"] == len(boards["checkerboard"])


def test_calibrate_bad_input_is_one_line(tmp_path, capsys, boards):
    views = boards["checkerboard"]
    for i, view in enumerate(views[:2]):
        cv2.imwrite(str(tmp_path / f"view{i}.png"), view)
    (tmp_path / "broken.png").write_bytes(b"not an image at all")
    small = tmp_path / "small.png"
    cv2.imwrite(str(small), views[0][::2, ::2])
    cases = [([str(tmp_path / "view0.png"), str(tmp_path / "view1.png")], "need at least 3"),
             ([str(tmp_path / "view0.png"), "--pattern", "8x5"], "check --pattern"),
             ([str(tmp_path / "view0.png"), str(small)], "images of one size"),
             ([str(tmp_path / "view0.png"), "--pattern", "7"], "--pattern must be COLSxROWS"),
             ([str(tmp_path / "nothere.png")], "no such image")]
    for args, words in cases:
        assert hexbug(["calibrate", *args, "-o", str(tmp_path / "camera.json"), "--quiet"]) == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and words in err, err
    # an unreadable image: OpenCV's own warning is silenced, in a subprocess its stderr is one line
    out = subprocess.run([sys.executable, "-m", "modelfit.cli", "calibrate", str(tmp_path / "broken.png"), "-o",
                          str(tmp_path / "camera.json")], capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1 and "cannot be read" in out.stderr
    assert not (tmp_path / "camera.json").exists()


# ----------------------------------------------------------------------------- floor coordinates

def test_floor_coordinates_of_a_tilted_distorting_camera(tilted):
    truth, tracks = tilted["truth"], tilted["tracks"]
    floor = floor_coordinates(tracks, tilted["camera"], reference_frame=0)
    err = _px_error(floor, truth)
    assert err < 0.05
    # the hard case happened: the motion is real, and a homography without the lens is far off
    t = truth.sort_values(["frame", "node"])
    assert np.hypot(t["x_floor"] - t["col"], t["y_floor"] - t["row"]).max() > 0.1  # spacings
    assert _px_error(floor_coordinates(tracks, None, reference_frame=0), truth) > 0.3
    # polarity on the floor: the image angles are off by ~1 deg under this camera, the floor angles are not
    f = floor.sort_values(["frame", "node"])
    on_floor = np.angle(np.exp(1j * (f["theta_floor"].to_numpy() - t["theta_floor"].to_numpy())))
    in_image = np.angle(np.exp(1j * (f["theta"].to_numpy() - t["theta_floor"].to_numpy())))
    assert np.degrees(np.sqrt(np.mean(on_floor ** 2))) < 0.3 < 0.5 < np.degrees(np.sqrt(np.mean(in_image ** 2)))


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(6))
def test_floor_coordinates_over_seeds(seed):
    """The accuracy is not one lucky seed's: each of six (motion, Hexbug headings) within 0.05 px."""
    video, _ = scene_video(_scene({"seed": seed}, seed=seed))
    frames = np.stack([video.get_frame(i) for i in range(len(video))])
    tracks = track_video(ArraySource(frames, fps=30.0), width=2, length=12, progress=False)
    truth = video.truth()
    assert _px_error(floor_coordinates(tracks, video.view.camera, reference_frame=0), truth) < 0.05
    assert _px_error(floor_coordinates(tracks, None, reference_frame=0), truth) > 0.3


def test_the_ring_centre_is_corrected_for_the_ellipse_centre_bias(tilted):
    """With the bias model the fitted floor map is the camera's own; without it the map is off by the
    bias (which the floor coordinates of rings, fitted to the same rings, mostly absorb)."""
    true_map = FloorMap(np.array(tracks_metadata(tilted["truth"]).camera.calibration["floor"]["homography"]),
                        tilted["camera"])
    grid = np.stack(np.meshgrid(np.linspace(0, 11, 23), np.linspace(0, 1, 5), indexing="ij"), -1).reshape(-1, 2)
    errors = {}
    for correct in (True, False):
        floor = floor_coordinates(tilted["tracks"], tilted["camera"], reference_frame=0, correct_centres=correct)
        fitted = FloorMap(np.array(tracks_metadata(floor).camera.calibration["floor"]["homography"]), tilted["camera"])
        errors[correct] = float(np.sqrt(np.mean(np.sum((fitted.to_image(grid) - true_map.to_image(grid)) ** 2, 1))))
        assert tracks_metadata(floor).camera.calibration["floor"]["correct_centres"] is correct
    assert errors[True] < 0.02 and errors[False] > 0.04 and errors[False] > 3 * errors[True]


def test_ring_centre_bias_model():
    rest = np.array([[c, r] for r in range(3) for c in range(4)], float)
    straight = fit_floor_map(rest * 80.0 + 100.0, rest)
    assert np.abs(ring_centre_bias(straight, rest, (0.25, 0.3), n_angles=96)).max() < 1e-9
    from modelfit.scenes.camera import tilt_homography

    g = tilt_homography((640, 480), tilt_deg=20.0, tilt_axis_deg=0.0, focal_px=640.0)
    tilted = FloorMap(g @ [[80.0, 0, 200], [0, 80.0, 160], [0, 0, 1]])
    small = ring_centre_bias(tilted, rest, (0.2, 0.25), n_angles=96)
    large = ring_centre_bias(tilted, rest, (0.4, 0.5), n_angles=96)
    np.testing.assert_allclose(large, 4 * small, rtol=0.02)  # ~ r^2: a second-order effect of the perspective
    assert np.abs(small[:, 1]).min() > 0.01  # along the tilt, towards the far side's image


def test_floor_coordinates_with_a_camera_from_hexbug_calibrate(tilted, boards):
    camera, _ = calibrate_camera(boards["checkerboard"], pattern=(10, 7))
    floor = floor_coordinates(tilted["tracks"], camera, reference_frame=0, image_size=(1280, 720))
    assert _px_error(floor, tilted["truth"]) < 0.05


def test_median_positions_fix_the_floor_of_a_ladder_at_rest():
    """Without a reference frame the plane comes from the nodes' median positions: exact for a ladder
    whose nodes sit at rest (no activity: Pi = 0) while the Hexbugs turn."""
    video, _ = scene_video(_scene(frames=12, Pi=0.0, D=0.2))
    frames = np.stack([video.get_frame(i) for i in range(len(video))])
    tracks = track_video(ArraySource(frames, fps=30.0), width=2, length=12, progress=False)
    truth = video.truth()
    assert np.allclose(truth["x_floor"], truth["col"]) and np.ptp(truth["theta"]) > 1.0
    floor = floor_coordinates(tracks, video.view.camera)
    assert tracks_metadata(floor).camera.calibration["floor"]["reference"] == "median positions"
    assert _px_error(floor, truth) < 0.05


def test_floor_options_are_checked(tilted):
    tracks = tilted["tracks"]
    with pytest.raises(ParameterError, match="--reference-frame 99"):
        floor_coordinates(tracks, tilted["camera"], reference_frame=99)
    with pytest.raises(ParameterError, match="--spacing-cm"):
        floor_coordinates(tracks, tilted["camera"], spacing_cm=-2.0)
    with pytest.raises(CameraError, match="calibrate at the video's resolution"):
        floor_coordinates(tracks, tilted["camera"], image_size=(1920, 1080))
    chain = tracks[tracks["row"] == 0].copy()
    chain.attrs = {}
    from hexbug_tracking.io.tracks import validate_tracks

    with pytest.raises(CameraError, match="one line"):
        floor_coordinates(validate_tracks(chain, width=1, length=12), tilted["camera"])


def test_floor_columns_are_what_the_analysis_uses(tilted, tmp_path):
    tracks = tilted["tracks"]
    plain = tracks_to_arrays(tracks)
    assert plain.metadata.units == "px" and "x_floor" not in tracks.columns
    floor = floor_coordinates(tracks, tilted["camera"], reference_frame=0, spacing_cm=8.5)
    path = write_tracks(floor, tmp_path / "floor.parquet")
    again = read_tracks(path)
    assert {"x_floor", "y_floor", "theta_floor"} <= set(again.columns)
    arrays = tracks_to_arrays(again)
    assert arrays.metadata.units == "cm"
    f = again.sort_values(["frame", "node"])
    np.testing.assert_array_equal(arrays.positions[..., 0].ravel(), f["x_floor"].to_numpy())
    np.testing.assert_array_equal(arrays.theta.ravel(), f["theta_floor"].to_numpy())
    frame = arrays.lattice_frame()  # the rest lattice itself: spacing 8.5 cm, along x_floor
    assert frame.spacing == pytest.approx(8.5) and frame.rotation_deg == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_array_equal(plain.positions, tracks_to_arrays(tracks).positions)  # the plain table unchanged


def test_track_cli_with_camera(tmp_path, tilted, capsys):
    folder = tmp_path / "frames"
    folder.mkdir()
    for i, frame in enumerate(tilted["frames"][:10]):
        cv2.imwrite(str(folder / f"f{i:03d}.png"), frame)
    write_camera(tilted["camera"], tmp_path / "camera.json")
    args = ["track", str(folder), "--width", "2", "--length", "12", "--quiet"]
    assert hexbug([*args, "-o", str(tmp_path / "plain.parquet")]) == 0
    assert hexbug([*args, "-o", str(tmp_path / "floor.parquet"), "--camera", str(tmp_path / "camera.json"),
                   "--reference-frame", "0", "--spacing-cm", "8.5"]) == 0
    plain, floor = read_tracks(tmp_path / "plain.parquet"), read_tracks(tmp_path / "floor.parquet")
    assert "x_floor" not in plain.columns and tracks_metadata(plain).camera.calibration is None
    np.testing.assert_array_equal(plain[["x", "y", "theta"]].to_numpy(), floor[["x", "y", "theta"]].to_numpy())
    cal = tracks_metadata(floor).camera.calibration
    assert cal["floor"]["units"] == "cm" and cal["floor"]["reference"] == "frame 0" and cal["camera"]["image_size"]
    assert _px_error(floor, tilted["truth"][tilted["truth"]["frame"] < 10].assign(
        x_floor=lambda t: t["x_floor"] * 8.5, y_floor=lambda t: t["y_floor"] * 8.5)) < 0.05
    assert hexbug([*args, "-o", str(tmp_path / "x.parquet"), "--spacing-cm", "8.5"]) == 2
    assert "give --camera" in capsys.readouterr().err


# ----------------------------------------------------------------------------- scenes through a camera

def test_scene_camera_defaults_leave_the_frames_bit_for_bit(tmp_path):
    base = {"structure": {"width": 2, "length": 3}, "dynamics": {"duration": 10.0, "burn_in": 0.0},
            "camera": {"resolution": [320, 160], "px_per_cm": 4.0, "lattice_spacing_cm": 12.0}}
    plain, _ = scene_video(parse_scene(base))
    explicit, _ = scene_video(parse_scene({**base, "camera": {**base["camera"], "tilt_deg": 0.0,
                                                              "distortion": [0.0] * 5}}))
    assert plain.view is None and explicit.view is None
    np.testing.assert_array_equal(plain.get_frame(2), explicit.get_frame(2))
    assert "x_floor" not in plain.truth().columns
    barely, _ = scene_video(parse_scene({**base, "camera": {**base["camera"], "tilt_deg": 0.5}}))
    assert not np.array_equal(plain.get_frame(2), barely.get_frame(2))
    paths = make_scene(parse_scene({**base, "camera": {**base["camera"], "tilt_deg": 0.5}}), tmp_path, frames=2,
                       progress=False)
    assert read_camera(paths["camera"]).image_size == (320, 160)
    assert "camera" not in make_scene(parse_scene(base), tmp_path / "flat", frames=2, progress=False)
    t = barely.truth()
    assert {"x_floor", "y_floor", "theta_floor"} <= set(t.columns)
    np.testing.assert_allclose(t[["x_floor", "y_floor"]].to_numpy()[:6], [[0, 0], [1, 0], [2, 0], [0, 1], [1, 1],
                                                                          [2, 1]], atol=1e-9)


def test_scene_truth_is_the_flat_truth_through_the_camera(tilted):
    video, truth = tilted["video"], tilted["truth"]
    t = truth.sort_values(["frame", "node"])
    flat = video.positions.reshape(-1, 2)
    np.testing.assert_allclose(t[["x", "y"]].to_numpy(), video.view.project(flat), atol=1e-12)
    # through the camera's own floor map: the floor coordinates and the image positions agree exactly
    fmap = FloorMap(np.array(tracks_metadata(truth).camera.calibration["floor"]["homography"]), video.view.camera)
    np.testing.assert_allclose(fmap.to_floor(t[["x", "y"]].to_numpy()), t[["x_floor", "y_floor"]].to_numpy(), atol=1e-9)


@pytest.mark.parametrize("camera, words", [({"distortion": [-0.1, 0.0]}, "five numbers"),
                                           ({"distortion": [-0.9, 0.0, 0.0, 0.0, 0.0]}, "folds"),
                                           ({"tilt_deg": 75.0}, "tilt_deg")])
def test_bad_scene_camera_is_a_scene_error(camera, words):
    with pytest.raises(SceneError, match=words):
        _scene(camera)


def test_first_frame_search_finds_every_ring_when_sizes_vary_by_20_percent():
    """A wide lens (90 deg) tilted by 13 deg along the ladder: the near rings look 20 % larger than the
    median ring, the far ones 17 % smaller; each is found, with its own radii."""
    scene = parse_scene({"structure": {"width": 2, "length": 14}, "dynamics": {"duration": 5.0, "burn_in": 0.0},
                         "camera": {"tilt_deg": 13.0, "tilt_axis_deg": 90.0, "focal_px": 640.0, "px_per_cm": 7.0}},
                        source="test")
    video, _ = scene_video(scene)
    truth = video.truth()
    t0 = truth[truth["frame"] == 0]
    fmap = video.view.floor_map(video.mapping)
    scale = np.sqrt(np.abs(np.linalg.det(fmap.jacobian(t0[["x_floor", "y_floor"]].to_numpy()))))
    r_out = video.style.ring_outer_px / video.mapping.spacing_px * scale
    assert r_out.max() / np.median(r_out) > 1.2 and np.median(r_out) / r_out.min() > 1.15
    found = find_rings(video.get_frame(0), n_expected=28)
    assert len(found) == 28
    d = np.hypot(found["x"].to_numpy()[:, None] - t0["x"].to_numpy(), found["y"].to_numpy()[:, None] - t0["y"].to_numpy())
    match = np.argmin(d, axis=1)
    assert len(set(match)) == 28 and d.min(axis=1).max() < 0.5
    np.testing.assert_allclose(found["r_out"].to_numpy(), r_out[match], rtol=0.03)
