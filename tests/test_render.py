"""The renderer draws what the ground truth says, to sub-pixel accuracy, on both engines."""

import numpy as np
import pytest

from hexbug_tracking.errors import ParameterError
from modelfit.scenes.render import Style, draw_shapes, frame_shapes, render_frame

ENGINES = ["numba", "numpy"]
STYLE = Style(ring_inner_px=10.0, ring_wall_px=2.0, body_length_px=17.0, body_width_px=5.0, body_offset_px=1.5,
              body_corner_px=2.0, marker_radius_px=1.5, marker_offset_px=6.0, spring_coils=4,
              spring_radius_px=2.0, spring_wire_px=1.0, bar_width_px=6.0,
              floor=(20.0, 20.0, 20.0), ring=(230.0, 230.0, 230.0), body=(60.0, 150.0, 60.0),
              marker=(40.0, 40.0, 220.0))
SHAPE = (60, 140)


def _two_rings(rng):
    return np.array([[40.0, 30.0], [100.0, 30.0]]) + rng.uniform(-0.5, 0.5, (2, 2))


def _centroid(frame, centre, radius, floor):
    """Intensity-weighted centroid of (frame - floor) in a square window around ``centre``."""
    x0, y0 = int(centre[0] - radius), int(centre[1] - radius)
    win = frame[y0:y0 + 2 * int(radius) + 1, x0:x0 + 2 * int(radius) + 1, 0].astype(float) - floor
    yy, xx = np.mgrid[y0:y0 + win.shape[0], x0:x0 + win.shape[1]]
    return np.array([(win * xx).sum() / win.sum(), (win * yy).sum() / win.sum()])


@pytest.mark.parametrize("engine", ENGINES)
def test_ring_centre_measured_from_clean_frame_to_5_hundredths_px(engine):
    """Centroid of the annulus (Hexbugs and springs hidden) is the true centre to 0.05 px."""
    rng = np.random.default_rng(1)
    for _ in range(5):
        pos = _two_rings(rng)
        frame = render_frame(pos, np.zeros(2), STYLE, shape=SHAPE, bonds=np.array([[0, 1]]), draw_bodies=False,
                             draw_springs=False, engine=engine)
        for p in pos:
            c = _centroid(frame, p, STYLE.ring_outer_px + 3, 20.0)
            assert np.abs(c - p).max() < 0.05


@pytest.mark.parametrize("engine", ENGINES)
def test_moving_a_ring_by_a_tenth_of_a_pixel_moves_the_image_and_its_centroid(engine):
    pos = np.array([[40.3, 30.2], [100.0, 30.0]])
    a = render_frame(pos, np.zeros(2), STYLE, shape=SHAPE, draw_bodies=False, engine=engine)
    b = render_frame(pos + [[0.1, 0.0], [0, 0]], np.zeros(2), STYLE, shape=SHAPE, draw_bodies=False, engine=engine)
    assert np.abs(a - b).max() > 1.0  # grey levels: the change is visible in 8 bits
    shift = _centroid(b, pos[0], 15, 20.0) - _centroid(a, pos[0], 15, 20.0)
    assert shift == pytest.approx([0.1, 0.0], abs=0.01)


def test_numba_kernel_matches_numpy_reference():
    rng = np.random.default_rng(2)
    pos = _two_rings(rng)
    theta = rng.uniform(-np.pi, np.pi, 2)
    anchors = np.array([[5.0, 30.0], [135.0, 30.0]])
    bonds = np.array([[2, 0], [0, 1], [1, 3]])
    bars = np.array([[[5.0, 10.0], [5.0, 50.0]], [[135.0, 10.0], [135.0, 50.0]]])
    frames = [render_frame(pos, theta, STYLE, shape=SHAPE, anchors=anchors, bonds=bonds, bars=bars, engine=e)
              for e in ENGINES]
    assert np.abs(frames[0] - frames[1]).max() < 1e-3


@pytest.mark.parametrize("theta", [0.3, 2.0, -1.2, -2.9])
def test_hexbug_body_is_off_centre_and_points_along_theta(theta):
    """Body centroid sits body_offset ahead of the ring centre; the head marker is on the theta side."""
    pos = np.array([[70.3, 30.6]])
    frame = render_frame(pos, [theta], STYLE, shape=SHAPE, engine="numba")
    # body pixels: green channel raised above the floor; the marker is red (channel 2)
    green = np.clip(frame[..., 1] - frame[..., 0], 0, None)
    yy, xx = np.mgrid[0:SHAPE[0], 0:SHAPE[1]]
    c = np.array([(green * xx).sum(), (green * yy).sum()]) / green.sum()
    red = np.clip(frame[..., 2] - frame[..., 1], 0, None)
    m = np.array([(red * xx).sum(), (red * yy).sum()]) / red.sum()
    e = np.array([np.cos(theta), np.sin(theta)])
    # the marker hides part of the body, so the green centroid moves back a little: ~0.5 px
    assert np.dot(c - pos[0], e) == pytest.approx(STYLE.body_offset_px, abs=0.6)
    assert np.dot(m - pos[0], e) == pytest.approx(STYLE.body_offset_px + STYLE.marker_offset_px, abs=0.05)
    d = m - pos[0]
    assert abs(e[0] * d[1] - e[1] * d[0]) < 0.05


def test_invisible_nodes_and_nan_positions_are_not_drawn():
    pos = np.array([[40.0, 30.0], [np.nan, np.nan]])
    frame = render_frame(pos, [0.0, np.nan], STYLE, shape=SHAPE, bonds=np.array([[0, 1]]), engine="numba")
    hidden = render_frame(pos, [0.0, 0.0], STYLE, shape=SHAPE, visible=[False, False], engine="numba")
    assert np.all(hidden == np.float32(20.0))
    assert frame[:, 70:].max() == np.float32(20.0)


def test_unknown_engine_and_bad_canvas_raise():
    params, colours, verts = frame_shapes(np.zeros((1, 2)), [0.0], STYLE)
    with pytest.raises(ParameterError, match="engine"):
        draw_shapes(np.zeros((4, 4, 3), np.float32), params, colours, verts, engine="cuda")
    with pytest.raises(ParameterError, match="float32"):
        draw_shapes(np.zeros((4, 4, 3)), params, colours, verts)


@pytest.mark.slow
def test_render_benchmark_quick(tmp_path):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    from bench_render import EFFECT_CASES, main

    table = main(quick=True, outdir=tmp_path)
    assert len(table) == 2 * (len(EFFECT_CASES) + 1) and (table["ms_per_frame"] > 0).all()
    assert (tmp_path / "render_cost.csv").exists() and (tmp_path / "render_cost.png").exists()
