"""Ring detection and sub-pixel refinement, Hexbug polarity, lattice assignment: against exact truth.

Frames come from the scene renderer (analytic anti-aliasing, exact ring centres and angles). The
targets are the issue's: clean frames 0.02 px / 0.5 degree, hard frames 0.15 px / 3 degrees. On a
clean frame a ring offers ~160 edge points (96 rays, two edges, minus those a spring spoils) with
~0.05 px scatter each (pixel-phase of the bilinear profile), so the centre error is
~0.05 * sqrt(2 / 160) ~ 0.006 px: the tolerances leave a factor ~3 for the worst of 8-24 rings.
"""

import numpy as np
import pytest
from _scenes import blur_difference, ladder_video

from hexbug_tracking.detect.appearance import Markers, learn_markers, parse_color
from hexbug_tracking.detect.first_frame import find_rings
from hexbug_tracking.detect.measure import measure_rings
from hexbug_tracking.detect.rings import to_gray
from hexbug_tracking.errors import LatticeError, ParameterError, VideoError
from hexbug_tracking.link import assign_lattice

SMALL = dict(width=2, length=4, resolution=(640, 360))


def _match(found, truth):
    d = np.hypot(found[:, None, 0] - truth[None, :, 0], found[:, None, 1] - truth[None, :, 1])
    return d.argmin(axis=1), d.min(axis=1)


def _angle_err(a, b):
    return np.angle(np.exp(1j * (a - b)))


def _axis_err(axis, theta):
    """Error of a body axis (modulo pi) against a heading."""
    return np.angle(np.exp(2j * (axis - theta))) / 2


def _markers(frame, centres, model):
    """The markers learned on one frame, with their area measured there."""
    radii = np.tile([model.r_in, model.r_out], (len(centres), 1))
    axes = measure_rings(frame, None, centres, model)["phi"]
    markers = learn_markers([frame], centres[None], radii, axes[None])
    weight = measure_rings(frame, None, centres, model, markers=markers)["marker_weight"]
    return Markers(markers.colour, markers.tolerance, weight)


CLEAN_CASES = {
    "light_10px_seed0": dict(px_per_cm=10.0, contrast="light_on_dark", seed=0),
    "dark_10px_seed1": dict(px_per_cm=10.0, contrast="dark_on_light", seed=1),
    "light_7px_seed2": dict(px_per_cm=7.0, contrast="light_on_dark", seed=2),
    "dark_13px_seed3": dict(px_per_cm=13.0, contrast="dark_on_light", seed=3, resolution=(800, 400)),
    "colours_seed4": dict(px_per_cm=10.0, contrast="light_on_dark", seed=4,
                          appearance={"floor_colour": [90, 70, 60], "ring_colour": [250, 240, 200],
                                      "body_colour": [40, 40, 40], "marker_colour": [40, 220, 60]}),
}


@pytest.fixture(scope="module", params=list(CLEAN_CASES))
def clean(request):
    kw = {**SMALL, **CLEAN_CASES[request.param]}
    frames, pos, theta, vis = ladder_video(n_frames=2, **kw)
    return request.param, kw, frames, pos, theta


def test_find_rings_clean(clean):
    name, kw, frames, pos, theta = clean
    found = find_rings(frames[0], n_expected=8)
    model = found.attrs["model"]
    assert len(found) == 8
    j, d = _match(found[["x", "y"]].to_numpy(), pos[0])
    assert sorted(j) == list(range(8))
    assert np.sqrt(np.mean(d ** 2)) < 0.02
    k = kw["px_per_cm"]
    assert model.r_in == pytest.approx(2.5 * k, abs=0.1)
    assert model.r_out == pytest.approx(2.8 * k, abs=0.1)
    assert model.sign == (1 if kw["contrast"] == "light_on_dark" else -1)


@pytest.mark.parametrize("px_per_cm", [10.0, 3.5])
def test_fast_scale_scan_equals_full_scan(monkeypatch, px_per_cm):
    """The first scan skips the fine pyramid levels (made for rings of r_out >= 20 px); it still finds
    rings of 10 px (3.5 px/cm, the thinnest wall the renderer draws), and the same as the full scan.
    (A frame where it finds another count than expected goes on to the full scan:
    ``test_missing_rings_found_count``.)"""
    from hexbug_tracking.detect import first_frame

    frames, pos, theta, vis = ladder_video(n_frames=1, seed=6, px_per_cm=px_per_cm, **SMALL)
    fast = find_rings(frames[0], n_expected=8)
    monkeypatch.setattr(first_frame, "_FAST_MIN_LEVEL", 0)  # every scale in the first scan
    full = find_rings(frames[0], n_expected=8)
    assert len(fast) == 8
    np.testing.assert_allclose(fast[["x", "y"]].to_numpy(), full[["x", "y"]].to_numpy(), atol=1e-9)
    assert fast.attrs["model"] == full.attrs["model"]
    j, d = _match(fast[["x", "y"]].to_numpy(), pos[0])
    assert sorted(j) == list(range(8)) and np.sqrt(np.mean(d ** 2)) < 0.02


@pytest.mark.parametrize("engine", ["numpy", "numba"])
def test_measure_rings_clean(clean, engine):
    name, kw, frames, pos, theta = clean
    model = find_rings(frames[0], n_expected=8).attrs["model"]
    # start 1.5 px off: within the model's search margin
    markers = _markers(frames[0], pos[0], model)
    res = measure_rings(frames[1], None, pos[1] + [1.0, -1.1], model, markers=markers, engine=engine)
    assert res["ok"].all()
    err = np.hypot(res["x"] - pos[1][:, 0], res["y"] - pos[1][:, 1])
    assert np.sqrt(np.mean(err ** 2)) < 0.02
    assert np.degrees(np.sqrt(np.mean(_axis_err(res["phi"], theta[1]) ** 2))) < 0.5
    # the marker, learned on another frame, sits ahead of the body along the true heading
    head = np.column_stack([np.cos(theta[1]), np.sin(theta[1])])
    ahead = ((res["mx"] - res["bx"]) * head[:, 0] + (res["my"] - res["by"]) * head[:, 1])
    assert np.all(ahead > 0.5 * 1.5 * kw["px_per_cm"])  # the marker is 1.5 cm ahead of the body centre
    assert np.all(res["marker_weight"] > 0.5 * markers.area)


def test_engines_agree(clean):
    name, kw, frames, pos, theta = clean
    model = find_rings(frames[0], n_expected=8).attrs["model"]
    markers = _markers(frames[0], pos[0], model)
    noisy = np.clip(frames[1] + np.random.default_rng(2).normal(0, 3, frames[1].shape), 0, 255).astype(np.uint8)
    # a ring with 60 % of its edge in view (its radii held, its centre fitted alone), one with 40 %
    hidden = noisy.copy()
    yy, xx = np.mgrid[:hidden.shape[0], :hidden.shape[1]]
    for node, keep in ((2, 0.6), (5, 0.4)):
        x, y = pos[1][node]
        r = model.r_out + 6
        d = model.r_out * np.cos(np.pi * (1 - keep))
        hidden[((xx - x) > d) & (np.abs(xx - x) < r) & (np.abs(yy - y) < r)] = 90
    for image in (noisy, hidden):
        gray = to_gray(image)
        a = measure_rings(image, gray, pos[1] + 0.7, model, markers=markers, engine="numpy")
        b = measure_rings(image, gray, pos[1] + 0.7, model, markers=markers, engine="numba")
        np.testing.assert_array_equal(a["ok"], b["ok"])
        np.testing.assert_array_equal(a["n_points"], b["n_points"])
        for k in ("x", "y", "r_in", "r_out", "rms", "phi", "bx", "by", "sigma_xy", "sigma_theta", "edge_fraction",
                  "edge_gap", "floor_outliers", "elong"):
            np.testing.assert_allclose(a[k], b[k], rtol=0, atol=1e-6, err_msg=k)
        for k in ("mx", "my", "marker_weight"):
            np.testing.assert_allclose(a[k], b[k], rtol=0, atol=1e-3, err_msg=k)
    assert a["ok"].tolist() == [True, True, True, True, True, False, True, True]
    assert a["edge_gap"][2] > np.radians(120) and a["r_out"][2] == model.r_out  # held


def test_colour_sampling_equals_grey_frame(clean):
    """engine="numba" with gray=None reads grey levels from the BGR pixels it samples; it must give
    exactly what the converted frame gives (OpenCV's own fixed-point BGR2GRAY), noise included."""
    name, kw, frames, pos, theta = clean
    model = find_rings(frames[0], n_expected=8).attrs["model"]
    noisy = np.clip(frames[1] + np.random.default_rng(3).normal(0, 20, frames[1].shape), 0, 255).astype(np.uint8)
    a = measure_rings(noisy, to_gray(noisy), pos[1] + 0.7, model, engine="numba")
    b = measure_rings(noisy, None, pos[1] + 0.7, model, engine="numba")
    assert a["ok"].sum() >= 6
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)

HARD_CASES = {
    "inverted_noise_blur": dict(contrast="dark_on_light", effects=[{"type": "gaussian_blur", "sigma_px": 1.2},
                                                                   {"type": "sensor_noise", "sigma": 5.0}]),
    "low_contrast": dict(effects=[{"type": "contrast", "gain": 0.3}, {"type": "sensor_noise", "sigma": 2.0}]),
    "motion_blur": dict(effects=[{"type": "motion_blur", "exposure": 0.5}, {"type": "sensor_noise", "sigma": 3.0}],
                        amplitude_px=3.0),
    "heavy_jpeg": dict(effects=[{"type": "sensor_noise", "sigma": 3.0}, {"type": "compression", "quality": 30}]),
    "gradient_vignette_rotated": dict(rotation_deg=5.0, effects=[{"type": "illumination_gradient", "strength": 0.4},
                                                                 {"type": "vignette", "strength": 0.3},
                                                                 {"type": "sensor_noise", "sigma": 3.0}]),
}


@pytest.mark.parametrize("case", list(HARD_CASES))
def test_hard_frames(case):
    kw = {**SMALL, "seed": 7, **HARD_CASES[case]}
    frames, pos, theta, vis = ladder_video(n_frames=3, **kw)
    if case == "motion_blur":
        assert blur_difference(frames, **kw) > 20  # the frames are blurred (0 without the effect)
    found = find_rings(frames[0], n_expected=8)
    assert len(found) == 8
    model = found.attrs["model"]
    res = measure_rings(frames[2], None, pos[1], model)
    assert res["ok"].all()
    err = np.hypot(res["x"] - pos[2][:, 0], res["y"] - pos[2][:, 1])
    assert np.sqrt(np.mean(err ** 2)) < 0.15
    assert np.degrees(np.sqrt(np.mean(_axis_err(res["phi"], theta[2]) ** 2))) < 3.0


def test_occluded_ring_is_not_invented():
    frames, pos, theta, vis = ladder_video(n_frames=1, seed=3, **SMALL,
                                           effects=[{"type": "occlusion", "node": 5, "start_frame": 0, "n_frames": 1}])
    model = find_rings(ladder_video(n_frames=1, seed=3, **SMALL)[0][0], n_expected=8).attrs["model"]
    res = measure_rings(frames[0], None, pos[0], model)
    assert not res["ok"][5] and np.isnan(res["x"][5]) and np.isnan(res["phi"][5])
    assert res["ok"][np.arange(8) != 5].all()


def test_missing_rings_found_count():
    frames, pos, theta, vis = ladder_video(n_frames=1, seed=3, **SMALL,
                                           effects=[{"type": "missing_node", "node": 2}])
    found = find_rings(frames[0], n_expected=8)
    assert len(found) == 7


def test_blank_frame_has_no_ring():
    with pytest.raises(VideoError, match="no ring"):
        find_rings(np.full((200, 300, 3), 128, np.uint8))


def test_given_radius_and_contrast():
    frames, pos, theta, vis = ladder_video(n_frames=1, seed=5, **SMALL)
    found = find_rings(frames[0], n_expected=8, ring_radius_px=28.0, contrast="light")
    assert len(found) == 8
    with pytest.raises(VideoError, match="no dark ring"):
        find_rings(frames[0], n_expected=8, contrast="dark")
    with pytest.raises(ParameterError):
        find_rings(frames[0], contrast="grey")


def test_roi_limits_the_search():
    frames, pos, theta, vis = ladder_video(n_frames=1, seed=5, **SMALL)
    x_cut = int(pos[0][:, 0].min() + pos[0][:, 0].max()) // 2
    found = find_rings(frames[0], roi=(0, 0, x_cut, 360))
    assert len(found) == 4 and np.all(found["x"] < x_cut)
    with pytest.raises(ParameterError, match="roi"):
        find_rings(frames[0], roi=(0, 0, 5000, 10))


def test_parse_color():
    assert parse_color("red") == (0.0, 0.0, 255.0)
    assert parse_color("#ff8000") == (0.0, 128.0, 255.0)
    assert parse_color("10,20,30") == (30.0, 20.0, 10.0)
    assert parse_color(None) is None and parse_color("auto") is None
    with pytest.raises(ParameterError, match="marker colour"):
        parse_color("chartreuse-ish")
    with pytest.raises(ParameterError):
        parse_color((300, 0, 0))


def test_given_marker_colour():
    kw = {**SMALL, "seed": 4, "appearance": {"marker_colour": [30, 60, 230]}}
    frames, pos, theta, vis = ladder_video(n_frames=1, **kw)
    model = find_rings(frames[0], n_expected=8).attrs["model"]
    radii = np.tile([model.r_in, model.r_out], (8, 1))
    axes = measure_rings(frames[0], None, pos[0], model)["phi"]
    given = learn_markers([frames[0]], pos[0][None], radii, axes[None], colour=(230.0, 60.0, 30.0))
    assert np.all(given.colour == [230.0, 60.0, 30.0]) and np.all(given.tolerance > 15)
    learned = learn_markers([frames[0]], pos[0][None], radii, axes[None])
    assert np.abs(learned.colour - [230.0, 60.0, 30.0]).max() < 8


# ----------------------------------------------------------------------------- lattice

def _grid(width, length, angle_deg=0.0, spacing=85.0, jitter=0.0, seed=0):
    rows, cols = np.divmod(np.arange(width * length), length)
    p = np.column_stack([cols, rows]) * spacing
    a = np.radians(angle_deg)
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    p = p @ rot.T + 500 + np.random.default_rng(seed).normal(0, jitter, p.shape)
    return p


@pytest.mark.parametrize("width,length,angle", [(2, 12, 0.0), (2, 12, 5.0), (2, 12, -30.0), (3, 3, 10.0),
                                                (1, 6, 3.0), (2, 5, 90.0), (4, 2, 0.0)])
def test_assign_lattice(width, length, angle):
    p = _grid(width, length, angle, jitter=6.0, seed=width + length)
    perm = np.random.default_rng(1).permutation(len(p))
    fit = assign_lattice(p[perm], width, length)
    got = perm[fit.order]
    if angle == 90.0:
        # vertical ladder: column 0 on top (e_par down), row 0 on the left (e_perp to +x)
        assert fit.e_par[1] > 0.99 and fit.e_perp[0] > 0.99
        rows, cols = np.divmod(np.arange(width * length), length)
        q = p[got]
        assert np.all(np.diff(q[:, 1].reshape(width, length), axis=1) > 0)
        assert np.all(np.diff(q[:, 0].reshape(width, length), axis=0) > 0)
    else:
        np.testing.assert_array_equal(got, np.arange(width * length))
        assert np.degrees(fit.angle) == pytest.approx(angle, abs=3.0)
    assert fit.spacing == pytest.approx(85.0, rel=0.15)


def test_assign_lattice_count_mismatch_says_where():
    p = _grid(2, 4)
    with pytest.raises(LatticeError, match=r"found 7 rings, expected W x L = 2 x 4 = 8; rings at \(500, 500\)"):
        assign_lattice(p[:7], 2, 4)


def test_assign_lattice_wrong_shape():
    # 8 rings as a 2 x 4 ladder are no 1 x 8 chain (and a 4 x 2 reading is the same ladder turned)
    with pytest.raises(LatticeError, match="do not form a 1 x 8 lattice"):
        assign_lattice(_grid(2, 4), 1, 8)
    assign_lattice(_grid(2, 4), 4, 2)


def test_coarse_centres_known_ring_and_candidates_off_the_frame():
    """First-frame coarse centres: a drawn ring's centre to ~0.5 px; candidates whose rays fall off
    the frame keep their position (and raise no warning)."""
    from hexbug_tracking.detect.first_frame import _coarse_centres

    yy, xx = np.mgrid[:100, :100]
    rho = np.hypot(xx - 50, yy - 50)
    gray = np.where((rho > 16) & (rho < 20), 200.0, 10.0).astype(np.float32)
    c = _coarse_centres(gray, np.array([[52.0, 48.5], [-15.0, 50.0], [50.0, 120.0]]), 20.0)
    assert np.hypot(*(c[0] - 50)) < 0.5
    np.testing.assert_array_equal(c[1:], [[-15.0, 50.0], [50.0, 120.0]])


@pytest.mark.parametrize("engine", ["numba", "numpy"])
def test_rings_of_different_sizes_need_their_own_radii(engine):
    """Two ladders side by side, rings 15 % apart in size (as across a tilted camera's frame): with
    each ring's own radii every ring is measured to the clean target; with the model's one size the
    larger rings fail its radius check."""
    kw = dict(width=1, length=2, resolution=(320, 200), n_frames=1, seed=5)
    small, pos_s, _, _ = ladder_video(px_per_cm=8.0, **kw)
    large, pos_l, _, _ = ladder_video(px_per_cm=9.2, **kw)
    frame = np.concatenate([small[0], large[0]], axis=1)
    truth = np.vstack([pos_s[0], pos_l[0] + [320.0, 0.0]])
    model = find_rings(small[0], n_expected=2).attrs["model"]
    radii = np.array([[2.5, 2.8]]) * np.array([[8.0], [8.0], [9.2], [9.2]])  # cm x px/cm
    res = measure_rings(frame, None, truth + 0.7, model, radii=radii, engine=engine)
    assert res["ok"].all()
    assert np.hypot(res["x"] - truth[:, 0], res["y"] - truth[:, 1]).max() < 0.02
    assert res["r_out"][2:] == pytest.approx(2.8 * 9.2, abs=0.1)
    one_size = measure_rings(frame, None, truth + 0.7, model, engine=engine)
    assert one_size["ok"].tolist() == [True, True, False, False]
