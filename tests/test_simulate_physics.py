"""Physics of the N-body ladder (paper Figs. 2-3, W = 2, L = 12) and the hard cases of issue 3.

Spectra use ``scipy.signal.welch`` directly. Tolerances come from the sampling error of each
estimate (stated at each assert); the fast versions run by default, the long ones are marked slow.
"""

import warnings

import numpy as np
import pytest
from scipy.signal import welch

from hexbug_tracking.errors import ParameterError, UnstableTimeStepError
from hexbug_tracking.lattice import FloppyModeWarning, Ladder, dynamical_matrix, normal_modes
from hexbug_tracking.observables import polarizations
from modelfit.model import _noise
from modelfit.model._kernels import TAYLOR_MAX
from modelfit.model.simulate import force_balance, simulate_ladder, stability_bound

N = 24
W1 = 0.012712954876101912  # omega_1^2, W=2, L=12, alpha=1.28
PI = 4.17 * W1
EQUIPARTITION = 1 / (2 * N)


@pytest.fixture(scope="module")
def ladder():
    return Ladder(2, 12, spacing=10.0)


@pytest.fixture(scope="module")
def modes(ladder):
    return normal_modes(ladder)


def pi_c(noise):
    """Hopf threshold of the coarse-grained mode, Pi_c = 2 (omega_1^2 + D)."""
    return 2 * (W1 + noise)


def peak_frequency(signal, fs, nperseg):
    """Frequency of the largest interior peak of the Welch spectrum (parabolic fit of log P), and P."""
    f, p = welch(signal, fs=fs, nperseg=nperseg, axis=-1)
    p = p.reshape(-1, p.shape[-1]).mean(axis=0)
    k = int(np.argmax(p[1:-1])) + 1
    a, b, c = np.log(p[k - 1:k + 2])
    shift = 0.5 * (a - c) / (a - 2 * b + c)
    return (k + shift) * (f[1] - f[0]), f, p, k


def mode_projections(theta, modes):
    """<a_k^2>, a_k = <phi_k | n> / sqrt(N), averaged over frames (and runs)."""
    n = np.stack([np.cos(theta), np.sin(theta)], axis=-1).reshape(-1, 2 * N)
    return np.mean((n @ modes.vectors / np.sqrt(N)) ** 2, axis=0)


# --------------------------------------------------------------------------------------------------
# the three regimes at Pi / omega_1^2 = 4.17 (Fig. 2)
# --------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def frozen(ladder):
    """D = 0 from the paper's initial state: 4e5 steps (4000 time units); converged by ~3000."""
    return simulate_ladder(ladder, pi=PI, noise=0.0, n_steps=400_000, save_every=1000, seed=0)


def test_zero_noise_frozen_polarized(ladder, frozen):
    traj = frozen
    m_par, m_perp = polarizations(traj.theta)
    late = slice(3 * len(traj.t) // 4, None)
    # a static state: M_perp and u constant over the last 1000 time units (the approach to the
    # marginal fixed point is exponential, ~2 decades per 1000 time units)
    assert np.ptp(m_perp[late]) < 1e-8 and np.max(np.ptp(traj.u[late], axis=0)) < 1e-7
    # |M_perp| large (polarities along phi_perp,1), M_par inside the random range 1/sqrt(2N)
    assert abs(m_perp[-1]) > 0.8
    assert abs(m_par[-1]) < 1 / np.sqrt(2 * N)
    # the final state is force-balanced: u = Pi M^-1 n
    ustar = force_balance(ladder, traj.theta[-1], pi=PI)
    assert np.max(np.abs(traj.u[-1] - ustar)) < 1e-9 * np.max(np.abs(ustar))


def test_weak_noise_oscillates_along_lowest_mode(ladder, modes):
    """D = 1e-3: interior peak of the M_perp spectrum; polarity condensed on mode 1, rest ~ equipartition."""
    traj = simulate_ladder(ladder, pi=PI, noise=1e-3, n_steps=2_000_000, save_every=100, seed=1)
    m_perp = polarizations(traj.theta)[1][100:]
    f_peak, f, p, k = peak_frequency(m_perp, fs=1.0, nperseg=4096)
    # interior peak: well above the lowest bins (20000 time units hold ~ 20 periods)
    assert k >= 3 and p[k] > 5 * p[1]
    omega_onset = np.sqrt(W1 * 1e-3) / (2 * np.pi)  # onset frequency at Pi_c; above it the peak moves up
    assert omega_onset < f_peak < 4 * omega_onset
    a2 = mode_projections(traj.theta[100:], modes)
    assert modes.kind[0] == "transverse" and modes.harmonic[0] == 1
    assert a2[0] > 10 * EQUIPARTITION  # measured ~25x
    rest = a2[1:] / EQUIPARTITION
    # what mode 1 does not take is shared: mean (1 - a2[0]) / (2N - 1) exactly, each of order 1
    assert np.mean(rest) == pytest.approx((1 - a2[0]) / (2 * N - 1) / EQUIPARTITION, rel=1e-9)
    assert 0.3 < np.mean(rest) < 1.0 and np.max(rest) < 4.0


# --------------------------------------------------------------------------------------------------
# the transition (Fig. 3): rms M_perp across Pi_c, onset frequency ~ sqrt(D)
# --------------------------------------------------------------------------------------------------
def _rms_m_perp(ladder, ratios, noise, n_steps, replicas, seed):
    traj = simulate_ladder(ladder, pi=np.asarray(ratios) * W1, noise=noise, n_steps=n_steps, save_every=100,
                           seed=seed, replicas=replicas)
    m_perp = polarizations(traj.theta)[1][:, len(traj.t) // 5:]
    rms = np.sqrt(np.mean(m_perp ** 2, axis=1)).reshape(len(ratios), replicas)
    return rms.mean(axis=1), rms.std(axis=1, ddof=1) / np.sqrt(replicas)


def test_rms_m_perp_rises_across_pi_c(ladder):
    ratios = [0.9, 2.0, 3.1]
    rms, err = _rms_m_perp(ladder, ratios, 1e-3, 800_000, 3, seed=2)
    random = 1 / np.sqrt(2 * N)
    # below omega_1^2 the polarities diffuse independently: rms ~ 1/sqrt(2N); correlation time
    # ~1/D = 1000 over 6400 time units per run gives ~ +-25% per run, ~ +-15% for 3 runs
    assert 0.7 * random < rms[0] < 1.4 * random
    assert rms[2] > 0.45 and rms[2] > 3 * rms[0]
    assert rms[0] < rms[1] < rms[2]
    assert pi_c(1e-3) / W1 == pytest.approx(2.157, abs=1e-3)  # the crossing sits inside the range


@pytest.mark.slow
def test_rms_m_perp_rises_across_pi_c_paper_range(ladder):
    ratios = [0.89, 1.21, 1.45, 1.61, 1.77, 1.85, 1.93, 2.01, 2.17, 2.33, 2.49, 2.81, 3.13]
    rms, err = _rms_m_perp(ladder, ratios, 1e-3, 4_000_000, 4, seed=3)
    assert 0.8 / np.sqrt(2 * N) < rms[0] < 1.25 / np.sqrt(2 * N)
    assert rms[-1] > 0.5
    # monotone within 3 standard errors
    assert np.all(np.diff(rms) > -3 * np.hypot(err[1:], err[:-1]))
    # the steepest rise lies around Pi_c = 2 (omega_1^2 + D) (the paper: "good estimates of the
    # inflection points")
    slope = np.diff(rms) / np.diff(ratios)
    mid = 0.5 * (np.asarray(ratios[1:]) + np.asarray(ratios[:-1]))
    assert abs(mid[np.argmax(slope)] - pi_c(1e-3) / W1) < 0.7


def _onset_exponent(ladder, noises, n_steps, replicas, seed):
    freqs = []
    for i, noise in enumerate(noises):
        traj = simulate_ladder(ladder, pi=pi_c(noise), noise=noise, n_steps=n_steps, save_every=100,
                               seed=seed + i, replicas=replicas)
        m_perp = polarizations(traj.theta)[1][:, 200:]
        freqs.append(peak_frequency(m_perp, fs=1.0, nperseg=4096)[0])
    freqs = np.array(freqs)
    slope = np.polyfit(np.log(noises), np.log(freqs), 1)[0]
    return slope, freqs / (np.sqrt(W1 * np.asarray(noises)) / (2 * np.pi))


def test_onset_frequency_scales_like_sqrt_noise(ladder):
    slope, ratio = _onset_exponent(ladder, [3e-3, 1e-2, 3e-2], 2_000_000, 1, seed=10)
    # sqrt(D) (the coarse-grained Hopf frequency Omega = omega_1 sqrt(D)), not the rail's D^(1/3)
    assert abs(slope - 0.5) < 0.1
    # and near the predicted value: the peak sits 1.2-1.3 x above Omega / 2 pi (finite-N fluctuations)
    assert np.all((0.9 < ratio) & (ratio < 1.6))


@pytest.mark.slow
def test_onset_frequency_scales_like_sqrt_noise_long(ladder):
    slope, ratio = _onset_exponent(ladder, [1e-3, 3e-3, 1e-2, 3e-2], 4_000_000, 4, seed=20)
    assert abs(slope - 0.5) < 0.07
    assert np.all((0.9 < ratio) & (ratio < 1.5))


# --------------------------------------------------------------------------------------------------
# hard cases
# --------------------------------------------------------------------------------------------------
def test_huge_noise_randomizes(ladder):
    traj = simulate_ladder(ladder, pi=PI, noise=10.0, n_steps=20_000, save_every=10, seed=4)
    assert np.all(np.isfinite(traj.u)) and np.all(np.abs(traj.theta) <= np.pi)
    m_par, m_perp = polarizations(traj.theta[10:])
    # frames 0.1 apart, orientation correlation time 1/D = 0.1: ~2000 nearly independent frames,
    # so <M^2> is known to ~ sqrt(2/2000) ~ 3% (1 sigma); allow 4 sigma
    assert np.mean(m_perp ** 2) == pytest.approx(1 / (2 * N), rel=0.13)
    assert np.mean(m_par ** 2) == pytest.approx(1 / (2 * N), rel=0.13)


@pytest.mark.parametrize("engine", ["numba", "numpy"])
def test_zero_activity_is_pure_rotational_diffusion(ladder, engine):
    """Pi = 0, u0 = 0: u stays 0 and theta_T - theta_0 is the sum of the drawn increments, exactly.

    The increments are the normals of the run's noise lanes (modelfit.model._noise, seeded from four
    words of the run's generator); sigma = 0.2 turns beyond the Taylor range in a fifth of the steps.
    """
    theta0 = np.linspace(-3, 3, N)
    noise, dt, n_steps = 2.0, 0.01, 5000
    traj = simulate_ladder(ladder, pi=0.0, noise=noise, n_steps=n_steps, save_every=n_steps, seed=5, theta0=theta0,
                           engine=engine)
    assert np.all(traj.u == 0)
    lanes = _noise.seed_lanes([np.random.SeedSequence(np.random.default_rng(5).bit_generator.random_raw(4))], N)[0]
    z = np.array([_noise.normals_numpy(lanes) for _ in range(n_steps)])
    assert np.mean(np.sqrt(2 * noise * dt) * np.abs(z) > TAYLOR_MAX) > 0.05
    expected = theta0 + np.sqrt(2 * noise * dt) * z.sum(axis=0)
    assert np.max(np.abs(np.angle(np.exp(1j * (traj.theta[-1] - expected))))) < 1e-11


def test_activity_far_above_threshold(ladder):
    """Pi = 50 omega_1^2 (above omega_2^2 too): finite and bounded, with or without noise.

    At D = 0 this is no longer frozen: M_perp keeps reversing (the noise-free collective actuation of
    higher modes); the rigorous bound |u| <= Pi sqrt(N) / omega_1^2 (from u = 0, since |Pi n| = Pi sqrt(N)
    and M >= omega_1^2) must hold at every saved state.
    """
    pi = 50 * W1
    bound = pi * np.sqrt(N) / W1
    for noise in (0.0, 1e-3):
        traj = simulate_ladder(ladder, pi=pi, noise=noise, n_steps=100_000, save_every=1000, seed=6)
        assert np.all(np.isfinite(traj.u)) and np.all(np.abs(traj.theta) <= np.pi)
        assert np.max(np.linalg.norm(traj.u.reshape(len(traj.t), -1), axis=1)) <= bound
        assert np.max(np.abs(traj.u)) > 10  # a genuinely large deformation (Pi / omega_1^2 = 50 l_a)


@pytest.mark.parametrize("factor", [1.0, 1.0 + 1e-6, 2.0], ids=["dt_at_stability_bound", "dt_just_over", "dt_twice"])
def test_unstable_time_step_refused(ladder, factor):
    lam = np.linalg.eigvalsh(dynamical_matrix(ladder).toarray())[-1]
    with pytest.raises(UnstableTimeStepError, match=r"stability bound dt \* omega_max\^2 < 2"):
        simulate_ladder(ladder, pi=PI, noise=1e-3, n_steps=10, dt=2 / lam * factor, seed=0)


@pytest.mark.parametrize("integrator", ["euler", "heun"])
def test_dt_just_under_stability_bound_stays_finite(ladder, integrator):
    dt = stability_bound(ladder) * (1 - 1e-6)
    traj = simulate_ladder(ladder, pi=PI, noise=1e-3, n_steps=2000, dt=dt, seed=0, save_every=100,
                           integrator=integrator)
    assert np.all(np.isfinite(traj.u)) and np.max(np.abs(traj.u)) < PI / W1 * np.sqrt(N)


def test_large_ladder(modes):
    big = Ladder(10, 60, spacing=10.0)
    bound = stability_bound(big)  # sparse eigensolver above 400 degrees of freedom
    lam = np.linalg.eigvalsh(dynamical_matrix(big).toarray())[-1]
    assert bound == pytest.approx(2 / lam, rel=1e-10)
    with pytest.raises(UnstableTimeStepError, match="stability bound"):
        simulate_ladder(big, pi=0.05, noise=0.0, n_steps=10, dt=bound)
    kw = dict(pi=4.17 * W1, noise=1e-3, n_steps=200, save_every=50, seed=8)
    fast = simulate_ladder(big, **kw)
    ref = simulate_ladder(big, engine="numpy", **kw)
    assert fast.u.shape == (5, 600, 2)
    assert np.max(np.abs(fast.u - ref.u)) < 1e-10
    long = simulate_ladder(big, pi=4.17 * W1, noise=1e-3, n_steps=10_000, save_every=1000, seed=8)
    assert np.all(np.isfinite(long.u)) and np.all(np.abs(long.theta) <= np.pi)


def test_activity_exactly_at_threshold(ladder):
    noise = 1e-3
    traj = simulate_ladder(ladder, pi=pi_c(noise), noise=noise, n_steps=1_000_000, save_every=100, seed=9,
                           replicas=2)
    assert np.all(np.isfinite(traj.u)) and np.all(np.abs(traj.theta) <= np.pi)
    rms = np.sqrt(np.mean(polarizations(traj.theta[:, 2000:])[1] ** 2))
    # between the disordered value (0.144) and the saturated one (~0.6 at 3.1 omega_1^2)
    assert 1 / np.sqrt(2 * N) < rms < 0.6


def _energy(ladder, traj):
    m = dynamical_matrix(ladder)
    u = traj.u.reshape(len(traj.t), -1)
    mu = (m @ u.T).T
    n = np.stack([np.cos(traj.theta), np.sin(traj.theta)], -1).reshape(len(traj.t), -1)
    return 0.5 * np.sum(u * mu, axis=1), PI * np.sum(mu * n, axis=1), np.sum(mu * mu, axis=1)


def _continue_frozen(ladder, frozen, n_steps):
    """Continue the frozen D = 0 state for n_steps: |n| = 1, energy and power balance stay put."""
    theta0 = np.arctan2(frozen.n_final[:, 1], frozen.n_final[:, 0])
    traj = simulate_ladder(ladder, pi=PI, noise=0.0, n_steps=n_steps, save_every=n_steps // 100, theta0=theta0,
                           u0=frozen.u_final.reshape(N, 2))
    assert np.max(np.abs(np.linalg.norm(traj.n_final, axis=1) - 1)) < 1e-14
    energy, power_in, power_out = _energy(ladder, traj)
    assert np.ptp(energy) < 1e-10 * energy[-1]  # the last 1e-11 of the exponential approach
    assert np.max(np.abs(power_in - power_out)) < 1e-10 * power_out[-1]
    assert np.max(np.abs(traj.u[-1] - frozen.u[-1])) < 1e-9


def test_no_drift_zero_noise(ladder, frozen):
    _continue_frozen(ladder, frozen, 100_000)


@pytest.mark.slow
def test_no_drift_ten_million_steps(ladder, frozen):
    _continue_frozen(ladder, frozen, 10_000_000)
    # with noise: |n| = 1, wrapped angles, stationary energy balance <Pi (Mu).n> = <|Mu|^2>
    traj = simulate_ladder(ladder, pi=PI, noise=1e-3, n_steps=10_000_000, save_every=1000, seed=12)
    assert np.max(np.abs(np.linalg.norm(traj.n_final, axis=1) - 1)) < 1e-14
    assert np.all(np.abs(traj.theta) <= np.pi)
    energy, power_in, power_out = _energy(ladder, traj)
    balance = (power_in - power_out)[1000:]
    blocks = balance[: len(balance) // 20 * 20].reshape(20, -1).mean(axis=1)
    err = blocks.std(ddof=1) / np.sqrt(20)
    assert abs(balance.mean()) < 4 * err
    # no secular drift of the energy: second and last quarter agree within their block spread
    q = len(energy) // 4
    eblocks = energy[q:][: (len(energy) - q) // 20 * 20].reshape(20, -1).mean(axis=1)
    assert abs(energy[-q:].mean() - energy[q:2 * q].mean()) < 4 * eblocks.std(ddof=1)


def test_energy_balance_is_exact_per_step(ladder):
    """Euler: E_{k+1} - E_k = dt P_k + dt^2/2 v.Mv, P = Pi (Mu).n - |Mu|^2; summed over 2 10^4 steps."""
    dt = 0.01
    traj = simulate_ladder(ladder, pi=PI, noise=1e-3, n_steps=20_000, seed=12)
    energy, power_in, power_out = _energy(ladder, traj)
    m = dynamical_matrix(ladder)
    u = traj.u.reshape(len(traj.t), -1)
    v = np.diff(u, axis=0) / dt
    quad = np.sum(v * (m @ v.T).T, axis=1)
    predicted = dt * np.cumsum(power_in[:-1] - power_out[:-1] + 0.5 * dt * quad)
    assert np.max(np.abs(energy[1:] - energy[0] - predicted)) < 1e-10 * np.max(energy)


def test_no_prestress_zero_modes():
    floppy = Ladder(2, 12, prestretch=1.0, spacing=10.0)
    with pytest.warns(FloppyModeWarning):
        traj = simulate_ladder(floppy, pi=PI, noise=0.0, n_steps=5000, seed=13)
    assert np.all(np.isfinite(traj.u))
    # along a zero mode nothing pulls back: phi0 . u grows by exactly dt Pi phi0 . n each Euler step
    w, vec = np.linalg.eigh(dynamical_matrix(floppy).toarray())
    zero = vec[:, np.abs(w) < 1e-10]
    assert zero.shape[1] == 12  # the in-phase transverse branch is floppy without prestretch
    u = traj.u.reshape(len(traj.t), -1) @ zero
    n = np.stack([np.cos(traj.theta), np.sin(traj.theta)], -1).reshape(len(traj.t), -1) @ zero
    assert np.allclose(u[1:], 0.01 * PI * np.cumsum(n[:-1], axis=0), rtol=0, atol=1e-10)
    with pytest.raises(ParameterError, match="zero \\(floppy\\) modes"):
        force_balance(floppy, traj.theta[-1], pi=PI)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        simulate_ladder(Ladder(2, 12), pi=PI, noise=0.0, n_steps=10, seed=0)  # no warning when stable
