"""Observables: lattice frame, displacements, polarizations, mode projections, spectrum, regime."""

import json

import numpy as np
import pandas as pd
import pytest

from hexbug_tracking.analysis import analyze_tracks
from hexbug_tracking.errors import LatticeError, ParameterError, TracksFileError
from hexbug_tracking.geometry import displacements, lattice_frame, polarity_components
from hexbug_tracking.io.tracks import validate_tracks
from hexbug_tracking.lattice import Ladder, normal_modes
from hexbug_tracking.observables import fill_short_gaps, mode_projections, polarizations
from hexbug_tracking.regime import count_reversals, integrated_autocorrelation_time
from hexbug_tracking.spectrum import find_peak, welch_psd


def _frame_vectors(rot_deg):
    r = np.radians(rot_deg)
    return np.array([np.cos(r), np.sin(r)]), np.array([-np.sin(r), np.cos(r)])


def _ladder_positions(width, length, *, rot_deg, spacing, origin):
    e_par, e_perp = _frame_vectors(rot_deg)
    rows, cols = np.divmod(np.arange(width * length), length)
    return np.asarray(origin) + spacing * (cols[:, None] * e_par + rows[:, None] * e_perp)


def _table(positions, theta, *, width, length, fps=10.0, attrs=None):
    t_, n = theta.shape
    frame, node = np.divmod(np.arange(t_ * n), n)
    table = pd.DataFrame({"frame": frame, "time": frame / fps, "node": node, "row": node // length,
                          "col": node % length, "x": positions[..., 0].ravel(), "y": positions[..., 1].ravel(),
                          "theta": np.angle(np.exp(1j * theta)).ravel()})
    table.attrs = {"fps": fps, "width": width, "length": length, "units": "px", **(attrs or {})}
    return table


# ---------------------------------------------------------------- lattice frame

@pytest.mark.parametrize("width, length, rot_deg", [(2, 12, 7.3), (1, 10, -31.0), (3, 5, 171.0), (2, 12, 0.0)],
                         ids=["ladder_small_rotation", "single_chain", "upside_down", "unrotated"])
def test_lattice_frame_recovered_from_rotated_shifted_noisy_ladder(width, length, rot_deg):
    rng = np.random.default_rng(11)
    spacing, origin = 57.0, (312.5, -40.25)
    ref = _ladder_positions(width, length, rot_deg=rot_deg, spacing=spacing, origin=origin)
    # 200 frames of positional noise of 0.1 spacing per frame, 5 % of the detections missing
    pos = ref[None] + 0.1 * spacing * rng.standard_normal((200, width * length, 2))
    pos[rng.random((200, width * length)) < 0.05] = np.nan
    frame = lattice_frame(pos, (width, length))
    # the median of 200 frames has an error ~ 1.25 * 0.1 / sqrt(200) ~ 0.009 spacing per node; the
    # angle error over the ladder's length is ~ that / (L sqrt(W)) rad, far below 0.1 degree
    err = (frame.rotation_deg - rot_deg + 180) % 360 - 180
    assert abs(err) < 0.1
    assert frame.spacing == pytest.approx(spacing, rel=2e-3)
    np.testing.assert_allclose(frame.origin, origin, atol=0.03 * spacing)
    e_par, e_perp = _frame_vectors(rot_deg)
    np.testing.assert_allclose(frame.e_par, e_par, atol=2e-3)
    # e_perp = e_par rotated by +90 degrees in image coordinates (x right, y down)
    np.testing.assert_allclose(frame.e_perp, [-frame.e_par[1], frame.e_par[0]], atol=1e-15)
    np.testing.assert_allclose(frame.reference, ref, atol=0.03 * spacing)


def test_lattice_frame_unrotated_conventions_exact():
    ref = _ladder_positions(3, 4, rot_deg=0, spacing=2.0, origin=(5.0, 1.0))
    frame = lattice_frame(ref, (3, 4))
    np.testing.assert_allclose(frame.e_par, [1, 0], atol=1e-15)  # column 0 -> column L-1
    np.testing.assert_allclose(frame.e_perp, [0, 1], atol=1e-15)  # row 0 -> row W-1 (y down)
    assert frame.spacing == pytest.approx(2.0, rel=1e-14)
    assert frame.residual_rms < 1e-12


def test_lattice_frame_bad_inputs():
    ref = _ladder_positions(2, 6, rot_deg=10, spacing=1.0, origin=(0, 0))
    with pytest.raises(LatticeError, match="expected positions for 10"):
        lattice_frame(ref, (2, 5))
    scrambled = ref[np.random.default_rng(0).permutation(12)]
    with pytest.raises(LatticeError, match="do not match this lattice"):
        lattice_frame(scrambled, (2, 6))
    one = np.full((12, 2), np.nan)
    one[3] = 1.0
    with pytest.raises(LatticeError, match="only 1 of 12 nodes"):
        lattice_frame(one, (2, 6))


def test_displacements_exact_in_lattice_frame():
    rng = np.random.default_rng(3)
    width, length, spacing, rot = 2, 5, 40.0, 23.0
    ref = _ladder_positions(width, length, rot_deg=rot, spacing=spacing, origin=(100, 80))
    e_par, e_perp = _frame_vectors(rot)
    u_true = 0.2 * rng.standard_normal((30, 10, 2))  # lattice units, (par, perp)
    pos = ref + spacing * (u_true[..., :1] * e_par + u_true[..., 1:] * e_perp)
    pos[4, 7] = np.nan
    frame = lattice_frame(pos, (width, length), reference=ref)
    u = displacements(pos, frame)
    assert np.isnan(u[4, 7]).all()
    u[4, 7] = u_true[4, 7]
    np.testing.assert_allclose(u, u_true, atol=1e-12)


# ---------------------------------------------------------------- polarizations and modes

def test_polarizations_against_plain_loop_with_missing_nodes():
    rng = np.random.default_rng(5)
    theta = rng.uniform(-np.pi, np.pi, (40, 12))
    theta[rng.random(theta.shape) < 0.2] = np.nan
    theta[7, :9] = np.nan  # only 3 of 12 nodes seen: dropped (< 50 %)
    e_par, e_perp = _frame_vectors(-12.0)
    m_par, m_perp = polarizations(theta, e_par, e_perp)
    for t in range(40):
        seen = np.isfinite(theta[t])
        if seen.sum() < 6:
            assert np.isnan(m_par[t]) and np.isnan(m_perp[t])
            continue
        n = np.column_stack([np.cos(theta[t, seen]), np.sin(theta[t, seen])])
        assert m_par[t] == pytest.approx(np.mean(n @ e_par), abs=1e-14)
        assert m_perp[t] == pytest.approx(np.mean(n @ e_perp), abs=1e-14)
    assert np.isnan(m_perp[7])


@pytest.mark.parametrize("width, length", [(2, 12), (3, 5), (1, 8)])
def test_parseval_polarity_and_displacement_projections(width, length):
    rng = np.random.default_rng(width * 100 + length)
    modes = normal_modes(Ladder(width, length))
    n = width * length
    e_par, e_perp = _frame_vectors(33.0)
    comp = polarity_components(rng.uniform(-np.pi, np.pi, (25, n)), e_par, e_perp)
    a = mode_projections(comp, modes.vectors)
    np.testing.assert_allclose(np.sum(a ** 2, axis=1), 1.0, atol=1e-12)
    u = rng.standard_normal((25, n, 2))
    b = mode_projections(u, modes.vectors)
    np.testing.assert_allclose(np.sum(b ** 2, axis=1), np.sum(u ** 2, axis=(1, 2)) / n, rtol=1e-12)


@pytest.mark.parametrize("k", [0, 1, 2, 3, 10, 47], ids=lambda k: f"mode{k + 1}")
def test_field_equal_to_one_mode_puts_all_weight_in_it(k):
    modes = normal_modes(Ladder(2, 12))  # modes 3 and 4 are a degenerate longitudinal pair
    field_ = np.sqrt(24) * modes.vectors[:, k].reshape(1, 24, 2)
    a = mode_projections(field_, modes.vectors)[0]
    assert a[k] == pytest.approx(1.0, abs=1e-12)
    assert np.max(np.abs(np.delete(a, k))) < 1e-12


def test_all_polarities_across_the_ladder_project_on_mode_1_in_closed_form():
    # n_i = e_perp for every node: a_1 = sum_i phi_1,perp(i) / sqrt(N) with phi_1,perp(i) =
    # sin(pi (c+1)/(L+1)) / sqrt(W (L+1)/2), so a_1^2 = cot^2(pi / (2 (L+1))) * 2 / (L (L+1))
    width, length, rot = 2, 12, 14.0
    modes = normal_modes(Ladder(width, length))
    theta = np.full((3, width * length), np.radians(rot + 90))  # e_perp in the image frame
    e_par, e_perp = _frame_vectors(rot)
    a = mode_projections(polarity_components(theta, e_par, e_perp), modes.vectors)
    expected = 2 / np.tan(np.pi / (2 * (length + 1))) ** 2 / (length * (length + 1))
    np.testing.assert_allclose(a[:, 0] ** 2, expected, rtol=1e-12)
    # the rest of the weight is on the odd in-phase transverse harmonics only (Parseval)
    np.testing.assert_allclose(np.sum(a ** 2, axis=1), 1.0, atol=1e-12)


def test_random_orientations_give_equipartition_and_random_polarization():
    rng = np.random.default_rng(2024)
    width, length, t_ = 2, 12, 4000
    n = width * length
    theta = rng.uniform(-np.pi, np.pi, (t_, n))
    e_par, e_perp = _frame_vectors(-8.0)
    m_par, m_perp = polarizations(theta, e_par, e_perp)
    # exact moments for independent uniform angles: <M^2> = 1/(2N),
    # <M^4> = (N <s^4> + 3 N (N-1) <s^2>^2) / N^4 with <s^2> = 1/2, <s^4> = 3/8
    mean2 = 1 / (2 * n)
    var2 = (n * 3 / 8 + 3 * n * (n - 1) / 4) / n ** 4 - mean2 ** 2
    sd = np.sqrt(var2 / t_)
    assert abs(np.mean(m_perp ** 2) - mean2) < 4 * sd
    assert abs(np.mean(m_par ** 2) - mean2) < 4 * sd
    modes = normal_modes(Ladder(width, length))
    a2 = mode_projections(polarity_components(theta, e_par, e_perp), modes.vectors) ** 2
    # each <a_k^2> -> 1/(2N); a_k ~ normal, so sd of the time average ~ sqrt(2/T)/(2N)
    assert np.max(np.abs(a2.mean(axis=0) - mean2)) < 4.5 * np.sqrt(2 / t_) * mean2


# ---------------------------------------------------------------- gaps, spectrum, regime

def test_fill_short_gaps():
    x = np.arange(12, dtype=float)
    x[[0, 3, 4, 7, 8, 9, 11]] = np.nan
    filled, n = fill_short_gaps(x, max_gap=2)
    np.testing.assert_allclose(filled[[3, 4]], [3, 4])
    assert np.isnan(filled[[0, 7, 8, 9, 11]]).all()  # ends and a 3-frame gap stay
    assert n == 2


def test_welch_peak_of_a_noisy_sinusoid():
    rng = np.random.default_rng(8)
    fs, f0 = 25.0, 1.7
    t = np.arange(4096) / fs
    x = 0.7 * np.sin(2 * np.pi * f0 * t + 0.3) + 0.3 * rng.standard_normal(len(t))
    res = welch_psd(x, fs=fs)
    assert res.nperseg == 1024 and res.noverlap == 512 and res.n_segments == 7
    peak = find_peak(res.frequency, res.psd)
    assert peak
    assert abs(peak.frequency - f0) < 0.25 * res.resolution
    assert peak.angular_frequency == pytest.approx(2 * np.pi * peak.frequency)
    # a Hann window's main lobe has an rms width of about 0.6 bins
    assert 0.2 * res.resolution < peak.width < 1.5 * res.resolution


def test_red_noise_has_no_peak():
    rng = np.random.default_rng(9)
    x = np.zeros(4096)
    for i in range(1, len(x)):  # Ornstein-Uhlenbeck, correlation time 50 samples
        x[i] = x[i - 1] * (1 - 1 / 50) + 0.1 * rng.standard_normal()
    res = welch_psd(x, fs=1.0)
    peak = find_peak(res.frequency, res.psd)
    assert not peak
    assert peak.frequency is None and "no peak" in peak.reason


def test_constant_series_has_flat_spectrum_no_peak():
    res = welch_psd(np.full(256, 0.8), fs=2.0)
    assert not find_peak(res.frequency, res.psd)
    assert integrated_autocorrelation_time(np.full(256, 0.8)) == 1.0


def test_welch_bad_inputs():
    with pytest.raises(ParameterError, match="at least 8"):
        welch_psd(np.zeros(5), fs=1.0)
    with pytest.raises(ParameterError, match="NaN"):
        welch_psd(np.array([0.0, np.nan] * 10), fs=1.0)
    with pytest.raises(ParameterError, match="nperseg"):
        welch_psd(np.zeros(100), fs=1.0, nperseg=200)


def test_count_reversals_with_hysteresis():
    x = np.array([0.5, 0.05, -0.05, 0.05, -0.5, -0.4, 0.6, 0.0])
    assert count_reversals(x, 0.1) == 2


def _synthetic(kind, seed=1, t_=1200, width=2, length=12):
    rng = np.random.default_rng(seed)
    n = width * length
    rot = 6.0
    ref = _ladder_positions(width, length, rot_deg=rot, spacing=50.0, origin=(80, 60))
    pos = ref[None] + 0.5 * rng.standard_normal((t_, n, 2))
    if kind == "disordered":
        psi = rng.uniform(-np.pi, np.pi, (t_, n))
    elif kind == "frozen":
        psi = np.pi / 2 + 0.05 * rng.standard_normal((t_, n))  # all along e_perp, jitter only
    elif kind == "frozen_zero_noise":
        psi = np.broadcast_to(np.pi / 2 + 0.3 * rng.standard_normal(n), (t_, n))  # constant in time
    else:  # oscillating: all polarities rotate together at 0.5 cycles per time unit
        t = np.arange(t_) / 10.0
        psi = 2 * np.pi * 0.5 * t[:, None] + 0.6 * rng.standard_normal((t_, n))
    return _table(pos, psi + np.radians(rot), width=width, length=length, fps=10.0)


@pytest.mark.parametrize("kind, regime", [("disordered", "disordered"), ("frozen", "frozen-polarized"),
                                          ("frozen_zero_noise", "frozen-polarized"), ("oscillating", "oscillating")])
def test_regime_labels(kind, regime):
    s = analyze_tracks(_synthetic(kind)).summary
    assert s["regime"] == regime, s["regime_reason"]
    if kind == "disordered":
        assert abs(s["rms_M_perp"] - s["random_level"]) < 4 * s["rms_sampling_error"]
    if kind == "frozen":
        assert s["angular_increment_rms"] == pytest.approx(0.05 * np.sqrt(2), rel=0.05)
        assert s["rms_M_perp"] == pytest.approx(np.exp(-0.05 ** 2 / 2), abs=0.01)
    if kind == "frozen_zero_noise":
        assert s["angular_increment_rms"] < 1e-12
        assert s["peak_frequency"] is None and "constant" in s["peak_reason"]
        assert s["n_reversals"] == 0
    if kind == "oscillating":
        assert abs(s["peak_frequency"] - 0.5) < s["psd_frequency_resolution"] / 2
        # <cos(xi)> = exp(-sigma^2/2) for Gaussian xi: amplitude of M_perp, rms = that / sqrt(2)
        assert s["rms_M_perp"] == pytest.approx(np.exp(-0.18) / np.sqrt(2), abs=0.02)


# ---------------------------------------------------------------- analyze_tracks (DataFrame edge)

def test_analyze_tracks_missing_data_never_leaks_nan():
    table = _synthetic("oscillating", t_=800)
    rng = np.random.default_rng(4)
    nan_rows = rng.random(len(table)) < 0.03
    nan_rows |= (table["frame"].between(100, 102)).to_numpy()  # 3 frames with nothing seen: interpolated
    nan_rows |= (table["frame"].between(500, 530)).to_numpy()  # a long gap: spectrum on frames 0..499
    table.loc[nan_rows, ["x", "y", "theta"]] = np.nan
    table = table[~table["frame"].isin([200, 201])]  # two frames absent altogether
    a = analyze_tracks(table)
    s = a.summary
    json.dumps(s, allow_nan=False)  # no NaN anywhere in the summary
    assert np.isfinite(a.M_perp).all() and np.isfinite(a.psd["psd"]).all()
    assert s["n_frames_absent"] == 2
    assert s["n_frames_dropped"] == 3 + 2 + 31
    assert s["n_frames_interpolated"] == 3 + 2
    assert (s["segment_start_frame"], s["segment_stop_frame"]) == (0, 499)
    assert s["n_missing_detections"] == int(nan_rows.reshape(800, 24)[~np.isin(np.arange(800), [200, 201])].sum()) + 48
    assert s["polarity_projection_sum"] == pytest.approx(1.0, abs=1e-12)
    assert s["regime"] == "oscillating"


def test_analyze_tracks_uses_exact_reference_from_metadata():
    table = _synthetic("frozen", t_=100)
    ref = _ladder_positions(2, 12, rot_deg=6.0, spacing=50.0, origin=(80, 60))
    table.attrs["reference_positions"] = ref.tolist()
    a = analyze_tracks(table)
    assert a.summary["reference_source"] == "given"
    np.testing.assert_array_equal(a.frame.reference, ref)
    assert a.frame.rotation_deg == pytest.approx(6.0, abs=1e-10)
    table.attrs["reference_positions"] = ref[:5].tolist()
    with pytest.raises(TracksFileError, match=r"reference_positions have shape \(5, 2\), expected \(24, 2\)"):
        analyze_tracks(table)


def test_analyze_tracks_lattice_mismatch():
    table = _synthetic("frozen", t_=50)
    with pytest.raises(LatticeError, match="hold 24 of the 36 nodes"):
        validate_tracks(table, width=3, length=12)
    with pytest.raises(TracksFileError, match="outside the 2 x 10 lattice"):
        validate_tracks(table, width=2, length=10)


def test_analyze_single_chain():
    s = analyze_tracks(_synthetic("oscillating", width=1, length=10)).summary
    assert (s["width"], s["length"], s["n_nodes"]) == (1, 10, 10)
    assert abs(s["lattice_rotation_deg"] - 6.0) < 0.1
    assert s["regime"] == "oscillating"
    assert s["polarity_projection_sum"] == pytest.approx(1.0, abs=1e-12)


def test_mode_projections_without_any_complete_frame_are_rescaled():
    # node 0 is never seen: zero-filled and rescaled by sqrt(N / n_seen), so that the Parseval
    # sum of a random field stays 1 on average (sum_k a_k^2 = |n|^2 / N = 1 for every frame)
    table = _synthetic("disordered", t_=300)
    table.loc[table["node"] == 0, ["x", "y", "theta"]] = np.nan
    s = analyze_tracks(table).summary
    assert s["mode_frames_policy"].startswith("no complete frame")
    assert s["n_mode_frames"] == 300
    assert s["polarity_projection_sum"] == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("attrs, unit", [({}, "s"), ({"units": "model"}, "model time unit"),
                                         ({"units": "px", "source": "simulation"}, "model time unit"),
                                         ({"time_unit": "model"}, "model time unit")],
                         ids=["video", "simulation_model_units", "simulation_in_pixels", "explicit"])
def test_frequency_unit_follows_the_table(attrs, unit):
    table = _synthetic("frozen", t_=60)
    table.attrs.update(attrs)
    s = analyze_tracks(table).summary
    assert s["time_unit"] == unit and s["frequency_unit"] == f"cycles per {unit}"


def test_sin_cos_kernel_within_an_ulp_of_numpy():
    from hexbug_tracking.trig import REDUCTION_MAX, sin_cos

    rng = np.random.default_rng(11)
    theta = np.concatenate([rng.uniform(-2 * np.pi, 2 * np.pi, 200_000),
                            [0.0, np.pi, -np.pi, np.pi / 2, -np.pi / 4, 3 * np.pi / 4, 1e-300]])
    s, c = sin_cos(theta.reshape(3, -1))   # any shape
    s, c = s.ravel(), c.ravel()
    for mine, ref in ((s, np.sin(theta)), (c, np.cos(theta))):
        assert np.all(np.abs(mine - ref) <= np.spacing(np.abs(ref)))          # <= 1 ulp
    wide = rng.uniform(-REDUCTION_MAX, REDUCTION_MAX, 100_000)
    s, c = sin_cos(wide)
    assert np.max(np.abs(s - np.sin(wide))) < 2e-16 and np.max(np.abs(c - np.cos(wide))) < 2e-16
    s, c = sin_cos(np.array([np.nan, 2 * REDUCTION_MAX, 0.5]))   # NaN stays NaN; beyond the range: numpy
    assert np.isnan(s[0]) and np.isnan(c[0]) and s[1] == np.sin(2 * REDUCTION_MAX) and c[2] == np.cos(0.5)


def test_atan2_kernel_within_two_ulp_of_numpy():
    import numba

    from hexbug_tracking.trig import atan2_scalar

    @numba.njit
    def angles(y, x):
        out = np.empty(y.size)
        for i in range(y.size):
            out[i] = atan2_scalar(y[i], x[i])
        return out

    rng = np.random.default_rng(12)
    theta = rng.uniform(-np.pi, np.pi, 200_000)
    y = np.concatenate([np.sin(theta), rng.normal(size=50_000), [0.0, 1.0, -1.0, 0.0, -0.0, 1e-300, -1e-300]])
    x = np.concatenate([np.cos(theta), rng.normal(size=50_000), [1.0, 0.0, 0.0, -1.0, -1.0, -1.0, -1.0]])
    ref = np.arctan2(y, x)
    ref[-3] = np.pi  # y = -0.0, x < 0: +pi (np.arctan2 says -pi; the simulator keeps (-pi, pi] anyway)
    got = angles(y, x)
    assert np.all(np.abs(got - ref) <= 2 * np.spacing(np.maximum(np.abs(ref), 1e-300)))
    assert got[-4] == got[-3] == got[-2] == np.pi and got[-1] == -np.pi
