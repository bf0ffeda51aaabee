"""Head and tail from all the evidence (hexbug_tracking.heading), on synthetic records with known headings:
each kind of evidence alone, the marker put at the tail, a turn too fast for continuity, a long gap,
and no evidence at all."""

import numpy as np

from hexbug_tracking.heading import LOW_CONFIDENCE, resolve_headings


def _record(seed=0, t=600, n=4, turn=0.05, speed=0.3, body=1.0, marker=None, noise=0.3):
    """Headings (T, N) of a random walk, axes modulo pi (random representative), positions driven along
    the heading, body centroids ``body`` ahead, marker centroids ``marker`` ahead of the body."""
    rng = np.random.default_rng(seed)
    heading = np.cumsum(rng.normal(0, turn, (t, n)), axis=0) + rng.uniform(-np.pi, np.pi, n)
    n_vec = np.stack([np.cos(heading), np.sin(heading)], -1)
    positions = np.cumsum(speed * n_vec + rng.normal(0, 0.3, (t, n, 2)), axis=0)
    axis = heading + np.pi * rng.integers(0, 2, (t, n)) + rng.normal(0, 0.01, (t, n))
    out = {"axis": axis, "positions": positions,
           "body": body * n_vec + rng.normal(0, noise, (t, n, 2))}
    if marker is not None:
        out["marker"] = out["body"] + marker * n_vec + rng.normal(0, noise, (t, n, 2))
        out["marker_weight"] = np.full((t, n), 10.0)
        out["marker_area"] = np.full(n, 10.0)
    return heading, out


def _flipped(theta, heading):
    return np.abs(np.angle(np.exp(1j * (theta - heading)))) > np.pi / 2


def test_each_kind_of_evidence_alone_decides():
    for kw in (dict(speed=0.0, body=1.0), dict(speed=0.3, body=0.0), dict(speed=0.0, body=0.0, marker=5.0)):
        heading, rec = _record(**kw)
        res = resolve_headings(**rec)
        assert not _flipped(res.theta, heading).any(), kw
        assert res.sign_confidence.min() > 0.99 and not res.marker_at_tail


def test_no_evidence_is_low_confidence():
    heading, rec = _record(speed=0.0, body=0.0)
    res = resolve_headings(**rec)
    assert (res.sign_confidence < LOW_CONFIDENCE).all()
    assert res.summary()["uncertain_heading_nodes"] == [0, 1, 2, 3]


def test_a_marker_at_the_tail_is_found_by_the_physics():
    heading, rec = _record(marker=-5.0)
    res = resolve_headings(**rec)
    assert res.marker_at_tail and res.summary()["marker_at_tail"]
    assert not _flipped(res.theta, heading).any()


def test_a_turn_too_fast_for_continuity_is_redecided_within_frames():
    heading, rec = _record(speed=0.0, body=1.0, turn=0.02)
    heading[300:] += 0.9 * np.pi  # a 162 degree turn in one frame: continuity takes the wrong end
    rec["axis"][300:] += 0.9 * np.pi
    n_vec = np.stack([np.cos(heading), np.sin(heading)], -1)
    rec["body"] = n_vec + np.random.default_rng(1).normal(0, 0.3, n_vec.shape)  # the body turns with it
    res = resolve_headings(**rec)
    flipped = _flipped(res.theta, heading)
    assert flipped[:295].sum() == 0 and flipped[310:].sum() == 0 and flipped.sum() <= 5 * 4


def test_a_long_gap_is_bridged_by_the_evidence_after_it():
    heading, rec = _record(speed=0.0, body=1.0)
    rec["axis"][200:260, 1] = np.nan  # hidden for 60 frames, turning meanwhile
    res = resolve_headings(**rec)
    assert np.isnan(res.theta[200:260, 1]).all() and np.isnan(res.posterior[200:260, 1]).all()
    assert not _flipped(res.theta, heading)[np.isfinite(res.theta)].any()


def _self_aligning_record(seed=0, t=3000, n=6, gain=1.2, turn_noise=0.2, body=0.3):
    """Hexbugs that turn toward their ring's velocity by tens of degrees per frame (the collective
    rotation far above threshold): turn = gain * (n x du) + noise; weak body offset per frame."""
    rng = np.random.default_rng(seed)
    steps = rng.normal(0, 0.8, (t, n, 2))
    heading = np.empty((t, n))
    heading[0] = rng.uniform(-np.pi, np.pi, n)
    for k in range(1, t):
        cross = np.cos(heading[k - 1]) * steps[k - 1, :, 1] - np.sin(heading[k - 1]) * steps[k - 1, :, 0]
        heading[k] = heading[k - 1] + gain * cross + rng.normal(0, turn_noise, n)
    n_vec = np.stack([np.cos(heading), np.sin(heading)], -1)
    positions = np.concatenate([np.zeros((1, n, 2)), np.cumsum(steps[:-1], axis=0)])
    axis = heading + np.pi * rng.integers(0, 2, (t, n)) + rng.normal(0, 0.02, (t, n))
    return heading, {"axis": axis, "positions": positions, "body": body * n_vec + rng.normal(0, 1.0, (t, n, 2))}


def test_fast_self_aligned_turns_follow_the_motion(monkeypatch):
    """Turns of ~40 degrees per frame driven by the ring's motion: the chain that predicts each turn
    from n x du flips far fewer frames than turns centred on 0 (the model without the prediction)."""
    import hexbug_tracking.heading as heading_module

    heading, rec = _self_aligning_record()
    turns = np.abs(np.angle(np.exp(1j * np.diff(heading, axis=0))))
    assert np.median(turns) > np.radians(30)  # the hard case: fast turns
    with_drive = _flipped(resolve_headings(**rec).theta, heading).mean()
    monkeypatch.setattr(heading_module, "_turn_model", lambda *a, **k: None)
    without = _flipped(resolve_headings(**rec).theta, heading).mean()
    assert without > 0.01  # turns centred on 0 cannot follow them
    assert with_drive < without / 5 and with_drive < 0.005, (with_drive, without)


def test_compiled_chain_matches_the_numpy_reference():
    """The forward-backward kernel gives the reference's sides and posteriors, with gaps, unknown axis
    errors, per-frame spreads and a drive (NaN in places), and per-node spreads without a drive."""
    from hexbug_tracking.heading import _decode

    rng = np.random.default_rng(0)
    t, n = 400, 7
    axis = rng.uniform(-np.pi, np.pi, (t, n))
    axis[rng.random((t, n)) < 0.1] = np.nan
    axis[50:80, 2] = np.nan
    llr = rng.normal(0, 2, (t, n))
    spread = rng.uniform(0.05, 1, (t, n))
    sigma = np.where(rng.random((t, n)) < 0.1, np.nan, rng.uniform(0, 0.1, (t, n)))
    drive = np.where(rng.random((t, n)) < 0.1, np.nan, rng.normal(0, 0.5, (t, n)))
    for args in ((spread, sigma, drive), (spread[0], sigma)):
        side_ref, post_ref = _decode(axis, llr, *args, engine="numpy")
        side, post = _decode(axis, llr, *args)
        assert np.array_equal(side, side_ref) and np.count_nonzero(side == 0) == np.isnan(axis).sum()
        np.testing.assert_allclose(post, post_ref, rtol=0, atol=1e-12)
        assert 0.2 < np.mean(side == 1) < 0.8  # both sides occur: the comparison is not trivial
