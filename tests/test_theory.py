"""Analytic predictions (modelfit.model.theory) against closed forms and against the simulators.

Tolerances: the coarse-grained mode is deterministic, so its limit-cycle measurements are limited
by the next order of the normal form (measured relative error ~0.6 (Pi - Pi_c)/omega_1^2, see
docs/normal_form.md) and by the transient (drift < 1e-5); the bounds below are set from those.
"""

import numpy as np
import pytest

from hexbug_tracking.errors import ParameterError
from modelfit.model import theory as T
from modelfit.model.rail import coarse_mode_limit_cycle, integrate_coarse_mode, simulate_rail

# ----------------------------------------------------------------------------- bad input
BAD = [
    ("negative_pi", dict(pi=-0.1, noise=0.1, omega1_sq=1.0)),
    ("negative_noise", dict(pi=1.0, noise=-1e-3, omega1_sq=1.0)),
    ("zero_stiffness", dict(pi=1.0, noise=0.1, omega1_sq=0.0)),
    ("negative_stiffness", dict(pi=1.0, noise=0.1, omega1_sq=-1.0)),
    ("nan_pi", dict(pi=float("nan"), noise=0.1, omega1_sq=1.0)),
]


@pytest.mark.parametrize("name,kw", BAD, ids=[b[0] for b in BAD])
@pytest.mark.parametrize("func", ["eigenvalues", "normal_form", "paper_normal_form",
                                  "rail_current", "coarse"])
def test_non_physical_input_raises(name, kw, func):
    with pytest.raises(ParameterError):
        if func == "coarse":
            integrate_coarse_mode(kw["pi"], kw["noise"], omega1_sq=kw["omega1_sq"], t_max=1.0)
        else:
            getattr(T, func)(kw["pi"], kw["noise"], omega1_sq=kw["omega1_sq"])


@pytest.mark.parametrize("kw", [dict(noise=-1.0), dict(noise=0.1, omega1_sq=0.0)])
def test_threshold_and_frequency_refuse_bad_input(kw):
    with pytest.raises(ParameterError):
        T.critical_activity(**kw)
    with pytest.raises(ParameterError):
        T.onset_frequency(**kw)


@pytest.mark.parametrize("func", ["rail_theta0", "rail_theta1", "rail_mean_m2"])
@pytest.mark.parametrize("pi,w", [(-1.0, 1.0), (2.0, 0.0), (2.0, -1.0)])
def test_rail_functions_refuse_bad_input(func, pi, w):
    with pytest.raises(ParameterError):
        getattr(T, func)(pi, omega1_sq=w)


def test_rail_theta0_needs_pi_above_threshold():
    with pytest.raises(ParameterError, match="Pi >= omega1_sq"):
        T.rail_theta0(0.5)
    with pytest.raises(ParameterError):
        T.rail_density_above([0.0], 0.9)
    with pytest.raises(ParameterError):
        T.rail_density_below([0.0], 1.1)


# ----------------------------------------------------------------------------- linear problem
@pytest.mark.parametrize("pi,d,w", [(2.2, 0.1, 1.0), (0.5, 1e-3, 1.0), (3.0, 0.3, 0.7),
                                    (0.06, 1e-3, 0.012713), (50.0, 1e-3, 1.0), (2.0, 0.0, 1.0)])
def test_eigenvalues_are_those_of_the_jacobian(pi, d, w):
    lam = T.eigenvalues(pi, d, omega1_sq=w)
    jac = np.array([[-w, pi], [-w / 2, pi / 2 - d]])
    ref = np.linalg.eigvals(jac)
    ref = ref[np.lexsort((ref.real, ref.imag))]
    np.testing.assert_allclose(lam, ref, rtol=1e-10, atol=1e-13)
    # both roots of the quadratic of eq:eigenvalue_problem
    resid = lam ** 2 - lam * (pi / 2 - w - d) + d * w
    np.testing.assert_allclose(resid, 0.0, atol=1e-12 * max(1.0, pi) ** 2)


def test_eigenvalues_at_threshold_and_growth_rate():
    for d in [1e-3, 1e-2, 0.1, 0.3]:
        pic = T.critical_activity(d)
        assert pic == 2 * (1 + d)
        lam = T.eigenvalues(pic, d)
        np.testing.assert_allclose(lam.real, 0.0, atol=1e-15)
        np.testing.assert_allclose(lam.imag, [-np.sqrt(d), np.sqrt(d)], rtol=1e-14)
        assert T.onset_frequency(d) == pytest.approx(np.sqrt(d), rel=1e-15)
        for delta in [-1e-3, 1e-4, 1e-2]:
            # exact while complex: Re lambda = (Pi - Pi_c)/4 (the paper has eps (2 + mu)/4)
            assert T.eigenvalues(pic + delta, d).real == pytest.approx([delta / 4] * 2, rel=1e-12)


def test_eigenvalues_zero_noise_are_zero_and_pi_half_minus_w():
    lam = np.sort(T.eigenvalues(3.0, 0.0).real)
    np.testing.assert_allclose(lam, [0.0, 0.5], atol=1e-15)


# ----------------------------------------------------------------------------- coarse mode
def _envelope_rate(pi, d, periods=12):
    """Growth rate of a small oscillation of eq:toy_model_1mode from its peaks (1/time)."""
    om = np.sqrt(d)
    tr = integrate_coarse_mode(pi, d, t_max=periods * 2 * np.pi / om, m0=1e-6)
    m = tr.m
    pk = np.nonzero((m[1:-1] > m[:-2]) & (m[1:-1] >= m[2:]) & (m[1:-1] > 0))[0] + 1
    pk = pk[2:]  # skip the start-up
    rate = np.polyfit(tr.t[pk], np.log(m[pk]), 1)[0]
    # zeros of exp(sigma t) cos(omega t + phi) are exactly pi/omega apart: interpolate them
    up = np.nonzero((m[:-1] < 0) & (m[1:] >= 0))[0][1:]
    tc = tr.t[up] - m[up] * (tr.t[up + 1] - tr.t[up]) / (m[up + 1] - m[up])
    freq = 2 * np.pi * (len(tc) - 1) / (tc[-1] - tc[0])
    return rate, freq


@pytest.mark.parametrize("d", [1e-3, 1e-2, 0.1])
def test_hopf_threshold_and_onset_frequency_against_integration(d):
    pic = T.critical_activity(d)
    om = T.onset_frequency(d)
    for delta in [-0.05 * om, 0.05 * om]:
        rate, freq = _envelope_rate(pic + delta, d)
        lam = T.eigenvalues(pic + delta, d)
        # amplitude 1e-6: nonlinear corrections ~1e-12, RK4 error ~(dt Omega)^4 ~ 1e-9
        assert np.sign(rate) == np.sign(delta)
        assert rate == pytest.approx(delta / 4, rel=1e-3)
        assert freq == pytest.approx(lam.imag.max(), rel=1e-4)
    rate, freq = _envelope_rate(pic, d)
    assert abs(rate) < 1e-6 * om
    assert freq == pytest.approx(om, rel=1e-4)


# (D, (Pi - Pi_c) / Omega) -- spans D = 1e-3 .. 0.3 close to threshold
NF_CASES = [(1e-3, 0.01), (1e-3, 0.3), (1e-2, 0.03), (0.1, 0.01), (0.1, 0.1), (0.3, 0.003),
            (0.3, 0.1)]


@pytest.mark.parametrize("d,rel", NF_CASES)
def test_corrected_normal_form_matches_integration(d, rel):
    pic, om = T.critical_activity(d), T.onset_frequency(d)
    delta = rel * om
    lc = coarse_mode_limit_cycle(pic + delta, d)
    nf = T.normal_form(pic + delta, d)
    assert abs(lc.drift) < 1e-4
    # next-order term measured at 0.4-0.65 (Pi - Pi_c)/omega_1^2 (docs/normal_form.md)
    assert abs(nf.amplitude / lc.amplitude - 1) < delta + 1e-4
    # frequency: first-order correction; error O(delta^2 / Omega)
    assert abs(nf.frequency - lc.frequency) < 2 * delta ** 2 / om + 1e-6 * om
    # and the correction is really there (not just Omega); at rel = 0.3 the O(delta^2) term
    # already cancels ~40 % of it at D = 1e-3 (docs/normal_form.md, right panel)
    if 0.05 <= rel <= 0.1:
        assert abs(lc.frequency - om) > 5 * abs(nf.frequency - lc.frequency)


def test_paper_normal_form_disagrees_with_integration_away_from_d_0p1():
    """Documents the paper's error (docs/normal_form.md): off by 18x at D = 1e-3."""
    d = 1e-3
    pic, om = T.critical_activity(d), T.onset_frequency(d)
    pi = pic + 0.01 * om
    lc = coarse_mode_limit_cycle(pi, d)
    for version in ["main", "appendix"]:
        assert T.paper_normal_form(pi, d, version=version).amplitude > 10 * lc.amplitude
    with pytest.raises(ParameterError):
        T.paper_normal_form(pi, d, version="preprint")


def test_normal_form_coefficients():
    for d, w in [(1e-3, 1.0), (0.1, 1.0), (0.3, 0.5), (1e-3, 0.012713)]:
        mu = d / w
        nf = T.normal_form(2 * (w + d) + 1e-3 * w, d, omega1_sq=w)
        assert nf.linear.real == pytest.approx(0.25e-3 * w, rel=1e-9)
        assert nf.linear.imag == pytest.approx(np.sqrt(w * d), rel=1e-14)
        assert nf.cubic == pytest.approx(complex(-w * (1 + 3 * mu) / 2, w * np.sqrt(mu)), rel=1e-14)
        assert nf.amplitude == pytest.approx(np.sqrt(2e-3 / (1 + 3 * mu)), rel=1e-9)


def test_normal_form_scales_with_omega1_sq():
    """eq:toy_model_1mode depends on Pi/w and D/w only (time rescaling): so must the amplitude."""
    w = 0.012713
    lc = coarse_mode_limit_cycle(w * (2.2 + 0.01), w * 0.1, omega1_sq=w)
    nf = T.normal_form(w * (2.2 + 0.01), w * 0.1, omega1_sq=w)
    assert nf.amplitude == pytest.approx(T.normal_form(2.21, 0.1).amplitude, rel=1e-12)
    assert abs(nf.amplitude / lc.amplitude - 1) < 0.01


def test_at_threshold_amplitude_decays_algebraically_with_the_cubic_coefficient():
    """Pi = Pi_c exactly: sigma = 0, dR/dt = c_r R^3, so R^-2 grows like 2 |c_r| t."""
    d = 0.1
    pic = T.critical_activity(d)
    nf = T.normal_form(pic, d)
    assert nf.amplitude == 0.0 and nf.frequency == pytest.approx(np.sqrt(d))
    period = 2 * np.pi / np.sqrt(d)
    tr = integrate_coarse_mode(pic, d, t_max=400 * period, m0=0.02)
    amps, times = [], []
    for k in [100, 200, 399]:
        sel = (tr.t >= k * period) & (tr.t < (k + 1) * period)
        amps.append(0.5 * (tr.m[sel].max() - tr.m[sel].min()))
        times.append(tr.t[sel].mean())
    inv_r2 = (2.0 / np.array(amps)) ** 2          # R = amplitude / 2
    slope = np.polyfit(times, inv_r2, 1)[0]
    assert slope == pytest.approx(-2 * nf.cubic.real, rel=0.02)
    # the paper's cubic coefficient 3 D (1 + mu)/2 = 0.165 would give a slope 4x smaller
    assert abs(slope - 2 * 0.165) > 0.5


def test_normal_form_zero_noise_is_refused_and_coarse_mode_freezes():
    with pytest.raises(ParameterError, match="D > 0"):
        T.normal_form(2.5, 0.0)
    # D = 0: no Hopf; the coarse mode runs onto the line of fixed points Pi m = w u
    tr = integrate_coarse_mode(2.5, 0.0, t_max=200.0, m0=0.1)
    assert np.all(np.isfinite(tr.m)) and np.all(np.abs(tr.m) <= 1)
    assert abs(2.5 * tr.m[-1] - tr.u[-1]) < 1e-8
    late = tr.m[tr.t > 150]
    assert np.ptp(late) < 1e-8


def test_huge_pi_coarse_mode_and_normal_form_finite():
    d = 1e-3
    nf = T.normal_form(50.0, d)
    assert np.isfinite(nf.amplitude) and np.isfinite(nf.frequency)
    lam = T.eigenvalues(50.0, d)
    assert np.all(np.isreal(lam)) and lam.real.max() > 0
    tr = integrate_coarse_mode(50.0, d, t_max=100.0, m0=1e-3)
    assert np.all(np.isfinite(tr.u)) and np.all(np.abs(tr.m) <= 1 + 1e-12)


def test_rk4_agrees_with_dop853_and_engines_agree():
    a = integrate_coarse_mode(2.25, 0.1, t_max=60.0, dt=0.01, m0=0.05)
    b = integrate_coarse_mode(2.25, 0.1, t_max=60.0, dt=0.01, m0=0.05, method="DOP853",
                              rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(a.m, b.m, atol=1e-9)
    c = integrate_coarse_mode(2.25, 0.1, t_max=5.0, dt=0.01, m0=0.05, engine="numpy")
    d = integrate_coarse_mode(2.25, 0.1, t_max=5.0, dt=0.01, m0=0.05, engine="numba")
    np.testing.assert_array_equal(c.m, d.m)


# ----------------------------------------------------------------------------- rail model
def test_rail_theta0_closed_form():
    for pi, w in [(2.0, 1.0), (5.0, 1.0), (0.05, 0.012713), (1.0, 1.0)]:
        assert T.rail_theta0(pi, omega1_sq=w) == pytest.approx(np.arcsin(np.sqrt(w / pi)))
    assert T.rail_theta0(2.0) == pytest.approx(np.pi / 4, rel=1e-15)


@pytest.mark.parametrize("pi", [1.5, 2.0, 3.0])
def test_rail_theta1_matches_noise_free_simulation(pi):
    """Landing angle of the orbit from the edge, from the simulator's own (Heun) integration."""
    th0 = T.rail_theta0(pi)
    th1 = T.rail_theta1(pi)
    assert 0 < th1 < th0
    def landing(kick):
        r = simulate_rail(pi, 0.0, rescaled=True, dt=1e-2, steps=600_000, save_every=600_000,
                          theta0=th0 + kick, x0=np.cos(th0), scheme="heun")
        return np.pi - r.theta[-1]

    # the landing angle depends linearly on the offset from the (degenerate) edge: extrapolate
    # from 1e-3 and 2e-3; residual O(kick^2) ~ 1e-5 plus Heun error O(dt^2)
    landed = 2 * landing(1e-3) - landing(2e-3)
    assert landed == pytest.approx(th1, abs=1e-4)
    assert abs(landing(1e-3) - th1) > abs(landed - th1)
    # the same edge scaling in physical units (omega_1^2 = 0.5)
    assert T.rail_theta1(0.5 * pi, omega1_sq=0.5) == pytest.approx(th1, abs=1e-9)


@pytest.mark.parametrize("pi", [0.0, 0.5, 0.9, 1.0, 1.0 + 1e-9, 1.01, 2.0, 5.0, 50.0, 1e4])
def test_rail_density_normalized_finite_and_symmetric(pi):
    th = np.linspace(-np.pi, np.pi, 40_001)
    p = T.rail_density(th, pi)
    assert np.all(np.isfinite(p)) and np.all(p >= 0)
    from scipy.integrate import quad
    f = lambda x: float(T.rail_density(np.array([x]), pi)[0])  # noqa: E731
    if pi <= 1.0:
        norm = quad(f, -np.pi, np.pi, limit=200)[0]
    else:   # support: four copies of [0, theta_0], kink at theta_1
        th0, th1 = T.rail_theta0(pi), T.rail_theta1(pi)
        pieces = [(0, th1), (th1, th0)] if th1 > 0 else [(0, th0)]
        norm = 4 * sum(quad(f, a, b)[0] for a, b in pieces)
    assert norm == pytest.approx(1.0, abs=1e-8)
    np.testing.assert_allclose(p, p[::-1], atol=1e-12)           # theta -> -theta
    # evaluation exactly at and around the edge (where w - Pi sin^2 -> 0) stays finite
    if pi >= 1.0:
        th0 = T.rail_theta0(pi)
        edge = T.rail_density(np.array([th0, np.nextafter(th0, 0), np.nextafter(th0, 4)]), pi)
        assert np.all(np.isfinite(edge)) and np.all(edge < 1e-6 * max(p.max(), 1.0))


def test_rail_density_below_closed_form_and_m2():
    th = np.linspace(-np.pi, np.pi, 7)
    p = T.rail_density_below(th, 0.5)
    s2 = np.sin(th) ** 2
    ref = (1 - 0.5 * s2) * np.exp(0.25 * s2)
    np.testing.assert_allclose(p / p[0], ref / ref[0], rtol=1e-14)
    assert T.rail_mean_m2(0.0) == pytest.approx(0.5, abs=1e-14)
    assert T.rail_density_below(0.3, 0.0) == pytest.approx(1 / (2 * np.pi), rel=1e-14)
    # <m^2> rises with Pi towards 1 (paper Fig. 3f)
    m2 = [T.rail_mean_m2(p) for p in [0.0, 0.5, 1.0, 2.0, 5.0, 50.0]]
    assert np.all(np.diff(m2) > 0) and 0.99 < m2[-1] < 1


def test_rail_current_closed_forms():
    assert T.rail_current(0.9, 1e-3) == (0.0, 0.0)
    j, flux = T.rail_current(2.0, 1e-3)
    assert flux == pytest.approx(1e-3 * j)
    # J from eq:pred_current recomputed with scipy.quad
    from scipy.integrate import quad
    pi = 2.0
    th0, th1 = T.rail_theta0(pi), T.rail_theta1(pi)
    ps = lambda t: (1 - pi * np.sin(t) ** 2) * np.exp(0.5 * pi * np.sin(t) ** 2)  # noqa: E731
    g = lambda t: ps(t) * np.exp(-pi * np.sin(t) ** 2)                               # noqa: E731
    a = quad(ps, 0, th1)[0] * quad(g, th1, th0)[0]
    b = quad(lambda t: ps(t) * quad(g, t, th0)[0], th1, th0)[0]
    assert j == pytest.approx(1 / (4 * (a + b)), rel=1e-8)
    # the rail model depends on Pi / w only; the flux is per unit time: D J
    assert T.rail_current(1.0, 1e-3, omega1_sq=0.5)[0] == pytest.approx(j, rel=1e-9)
    # huge Pi stays finite
    assert np.isfinite(T.rail_current(1e4, 1.0)[1])
