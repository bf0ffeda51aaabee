"""The N-body ladder simulator: engines, randomness, extras, tracks output, CLI and bad input.

The physics of the paper and the hard cases are in ``test_simulate_physics.py``.
"""

import numpy as np
import pytest

from hexbug_tracking.errors import ParameterError
from hexbug_tracking.io.tracks import read_tracks, tracks_metadata, write_tracks
from hexbug_tracking.lattice import Ladder, dynamical_matrix
from modelfit.model import _noise
from modelfit.model.simulate import (
    DEFAULT_SPACING_LA,
    Trajectory,
    force_balance,
    simulate_ladder,
    stability_bound,
    trajectory_to_tracks,
)

W1 = 0.012712954876101912  # omega_1^2 of the W=2, L=12, alpha=1.28 ladder (closed form, lattice.py)
PI = 4.17 * W1


@pytest.fixture(scope="module")
def ladder():
    return Ladder(2, 12, spacing=DEFAULT_SPACING_LA)


def _angle_diff(a, b):
    return np.abs(np.angle(np.exp(1j * (a - b))))


# --------------------------------------------------------------------------------------------------
# numba kernel == numpy reference for the same random numbers, every integrator and force model
# --------------------------------------------------------------------------------------------------
class EngineCase:
    """Shared test base: each subclass sets the extras; every test runs on both engines."""

    extras: dict = {}
    noise = 1e-3
    n_steps = 3000

    def run(self, network, engine, integrator, **kw):
        return simulate_ladder(network, pi=PI, noise=self.noise, n_steps=self.n_steps, save_every=10, seed=7,
                               integrator=integrator, engine=engine, **{**self.extras, **kw})

    @pytest.mark.parametrize("integrator", ["euler", "heun"])
    def test_numba_equals_numpy(self, ladder, integrator):
        fast = self.run(ladder, "numba", integrator)
        ref = self.run(ladder, "numpy", integrator)
        # the engines differ only by rounding (sum order of M u, rotation of n vs theta + sin/cos)
        assert np.max(np.abs(fast.u - ref.u)) < 1e-10
        assert np.max(_angle_diff(fast.theta, ref.theta)) < 1e-10
        assert np.max(np.abs(fast.n_final - ref.n_final)) < 1e-10
        assert fast.theta.shape == (self.n_steps // 10 + 1, 24) and fast.u.shape == (self.n_steps // 10 + 1, 24, 2)
        # and the trajectory really moved away from the initial state
        assert np.max(np.abs(fast.u[-1])) > 0.1

    def test_auto_is_numba(self, ladder):
        a = self.run(ladder, "auto", "euler")
        b = self.run(ladder, "numba", "euler")
        assert np.array_equal(a.u, b.u) and np.array_equal(a.theta, b.theta)


class TestHarmonic(EngineCase):
    extras = {}


class TestNonlinearSprings(EngineCase):
    extras = {"nonlinear": True}


class TestPinned(EngineCase):
    extras = {"pinned": [0, 5, 13]}

    def test_pinned_nodes_do_not_move(self, ladder):
        traj = self.run(ladder, "numba", "heun")
        assert np.all(traj.u[:, [0, 5, 13]] == 0.0)
        assert np.max(np.abs(traj.u[:, 1])) > 0.01


class TestDeterministicEngines(EngineCase):
    noise = 0.0


def test_nonlinear_springs_reduce_to_harmonic_for_small_displacements():
    """Geometric springs = -M u + O(u^2): the relative difference of the runs grows like u (x10 for Pi x10)."""
    net = Ladder(2, 12, spacing=DEFAULT_SPACING_LA)
    rel, amp = [], []
    for pi in (1e-4, 1e-3):
        kw = dict(pi=pi, noise=0.0, n_steps=50000, save_every=1000, seed=3)
        lin = simulate_ladder(net, **kw)
        nonlin = simulate_ladder(net, nonlinear=True, **kw)
        amp.append(np.max(np.abs(lin.u)))
        rel.append(np.max(np.abs(lin.u - nonlin.u)) / amp[-1])
    assert rel[0] < 1e-4  # u ~ 1e-3 l_a on a 10 l_a spacing
    assert 0.8 < (rel[1] / rel[0]) / (amp[1] / amp[0]) < 1.25


# --------------------------------------------------------------------------------------------------
# randomness
# --------------------------------------------------------------------------------------------------
def test_same_seed_same_trajectory_bit_for_bit(ladder):
    kw = dict(pi=PI, noise=1e-3, n_steps=2000, save_every=50)
    a = simulate_ladder(ladder, seed=11, **kw)
    b = simulate_ladder(ladder, seed=11, **kw)
    c = simulate_ladder(ladder, seed=12, **kw)
    assert np.array_equal(a.u, b.u) and np.array_equal(a.theta, b.theta)
    assert not np.allclose(a.theta, c.theta)


def test_replicas_use_spawned_streams(ladder):
    kw = dict(pi=PI, noise=1e-3, n_steps=1000, save_every=100)
    many = simulate_ladder(ladder, seed=5, replicas=3, **kw)
    assert many.u.shape == (3, 11, 24, 2) and many.theta.shape == (3, 11, 24) and many.n_runs == 3
    children = np.random.SeedSequence(5).spawn(3)
    for r in range(3):  # the runs of one call advance together (vectorised): equal to rounding
        one = simulate_ladder(ladder, seed=children[r], **kw)
        assert np.max(np.abs(many.u[r] - one.u)) < 1e-12 and np.max(_angle_diff(many.theta[r], one.theta)) < 1e-12
    assert not np.allclose(many.theta[0], many.theta[1])
    # the numpy engine draws the same numbers
    ref = simulate_ladder(ladder, seed=5, replicas=3, engine="numpy", **kw)
    assert np.max(np.abs(ref.u - many.u)) < 1e-10


def test_parameter_sets_in_one_call(ladder):
    pis = [1.0 * W1, 3.0 * W1]
    traj = simulate_ladder(ladder, pi=pis, noise=[1e-3, 1e-2], n_steps=500, save_every=100, seed=2, replicas=2)
    assert traj.u.shape[0] == 4
    assert traj.params["pi"] == [pis[0], pis[0], pis[1], pis[1]]
    assert traj.params["noise"] == [1e-3, 1e-3, 1e-2, 1e-2]
    one = traj.run(2)
    assert one.params["pi"] == pis[1] and one.u.shape == (6, 24, 2)
    children = np.random.SeedSequence(2).spawn(4)
    solo = simulate_ladder(ladder, pi=pis[1], noise=1e-2, n_steps=500, save_every=100, seed=children[2])
    assert np.max(_angle_diff(solo.theta, one.theta)) < 1e-12


@pytest.mark.parametrize("engine", ["numba", "numpy"])
@pytest.mark.parametrize("integrator", ["euler", "heun"])
def test_zero_noise_draws_no_random_numbers(ladder, engine, integrator):
    rng = np.random.default_rng(123)
    before = rng.bit_generator.state
    theta0 = np.linspace(-3, 3, 24)
    traj = simulate_ladder(ladder, pi=PI, noise=0.0, n_steps=300, seed=rng, theta0=theta0, engine=engine,
                           integrator=integrator)
    assert rng.bit_generator.state == before
    assert np.all(np.isfinite(traj.u))
    # the paper's random initial state is the only draw: N uniforms
    rng2 = np.random.default_rng(123)
    simulate_ladder(ladder, pi=PI, noise=0.0, n_steps=300, seed=rng2, engine=engine, integrator=integrator)
    check = np.random.default_rng(123)
    check.uniform(-np.pi, np.pi, size=24)
    assert rng2.bit_generator.state == check.bit_generator.state


def _noise_of(seed, n_nodes, n_steps, *, theta_draws=True):
    """The standard normals a run with this seed uses, (n_steps, N), from the numpy reference generator."""
    rng = np.random.default_rng(seed)
    if theta_draws:
        rng.uniform(-np.pi, np.pi, size=n_nodes)
    lanes = _noise.seed_lanes([np.random.SeedSequence(rng.bit_generator.random_raw(4))], n_nodes)[0]
    return np.array([_noise.normals_numpy(lanes) for _ in range(n_steps)])


def test_noise_seeds_the_lanes_from_four_words_of_the_run_generator(ladder):
    rng = np.random.default_rng(9)
    simulate_ladder(ladder, pi=PI, noise=1e-3, n_steps=100, seed=rng, theta0=np.zeros(24))
    check = np.random.default_rng(9)
    check.bit_generator.random_raw(4)
    assert rng.bit_generator.state == check.bit_generator.state


def test_first_euler_step_by_hand(ladder):
    """u1 = dt Pi n0 (u0 = 0); theta1 = theta0 + sqrt(2 D dt) z (n_perp . n = 0)."""
    theta0 = np.linspace(-2.5, 2.5, 24)
    dt, noise = 0.01, 0.02
    traj = simulate_ladder(ladder, pi=PI, noise=noise, n_steps=1, dt=dt, seed=4, theta0=theta0)
    z = _noise_of(4, 24, 1, theta_draws=False)[0]
    assert np.allclose(traj.u[1], dt * PI * np.column_stack([np.cos(theta0), np.sin(theta0)]), rtol=0, atol=1e-15)
    assert np.allclose(traj.theta[1], theta0 + np.sqrt(2 * noise * dt) * z, rtol=0, atol=1e-14)
    # second step: u2 = u1 + dt (Pi n1 - M u1)
    traj2 = simulate_ladder(ladder, pi=PI, noise=0.0, n_steps=2, dt=dt, seed=4, theta0=theta0)
    m = dynamical_matrix(ladder).toarray()
    u1 = traj2.u[1].ravel()
    n1 = np.column_stack([np.cos(traj2.theta[1]), np.sin(traj2.theta[1])]).ravel()
    assert np.allclose(traj2.u[2].ravel(), u1 + dt * (PI * n1 - m @ u1), rtol=0, atol=1e-14)
    v = (PI * n1 - m @ u1).reshape(24, 2)
    w = n1.reshape(24, 2)[:, 0] * v[:, 1] - n1.reshape(24, 2)[:, 1] * v[:, 0]
    assert np.max(_angle_diff(traj2.theta[2], traj2.theta[1] + dt * w)) < 1e-14


def test_continue_from_final_state(ladder):
    kw = dict(pi=PI, noise=0.0, save_every=100)
    whole = simulate_ladder(ladder, n_steps=2000, seed=1, **kw)
    half = simulate_ladder(ladder, n_steps=1000, seed=1, **kw)
    rest = simulate_ladder(ladder, n_steps=1000, theta0=np.arctan2(half.n_final[:, 1], half.n_final[:, 0]),
                           u0=half.u_final.reshape(24, 2), **kw)
    assert np.max(np.abs(rest.u[-1] - whole.u[-1])) < 1e-12


# --------------------------------------------------------------------------------------------------
# stability bound, force balance
# --------------------------------------------------------------------------------------------------
def test_stability_bound_is_two_over_largest_eigenvalue(ladder):
    lam = np.linalg.eigvalsh(dynamical_matrix(ladder).toarray())[-1]
    assert stability_bound(ladder) == pytest.approx(2 / lam, rel=1e-12)
    # pinning nodes removes degrees of freedom: the bound can only grow (eigenvalue interlacing)
    assert stability_bound(ladder, pinned=[3, 4]) >= stability_bound(ladder) * (1 - 1e-12)


def test_force_balance_solves_the_static_equation(ladder):
    theta = np.random.default_rng(0).uniform(-np.pi, np.pi, 24)
    u = force_balance(ladder, theta, pi=PI)
    m = dynamical_matrix(ladder).toarray()
    n = np.column_stack([np.cos(theta), np.sin(theta)]).ravel()
    assert np.allclose(m @ u.ravel(), PI * n, rtol=0, atol=1e-13)


# --------------------------------------------------------------------------------------------------
# tracks table and CLI
# --------------------------------------------------------------------------------------------------
def test_trajectory_to_tracks_round_trip(ladder, tmp_path):
    traj = simulate_ladder(ladder, pi=PI, noise=1e-3, n_steps=400, save_every=20, seed=1)
    table = trajectory_to_tracks(traj, ladder)
    assert list(table.columns) == ["frame", "time", "node", "row", "col", "x", "y", "theta"]
    assert len(table) == 21 * 24
    frame5 = table[table.frame == 5]
    assert np.allclose(frame5[["x", "y"]].to_numpy(), ladder.positions + traj.u[5])
    assert np.allclose(frame5["theta"].to_numpy(), traj.theta[5])
    assert frame5["time"].iloc[0] == pytest.approx(5 * 20 * 0.01)
    meta = tracks_metadata(table)
    assert (meta.units, meta.time_unit, meta.source, meta.producer) == ("model", "model", "simulation",
                                                                         "hexbug simulate")
    assert meta.fps == pytest.approx(1 / (20 * 0.01)) and meta.camera.exposure == 0.0
    assert np.array_equal(meta.reference_positions, ladder.positions)
    back = tracks_metadata(read_tracks(write_tracks(table, tmp_path / "sim.parquet")))
    assert (back.structure.width, back.structure.length, back.structure.prestretch) == (2, 12, ladder.prestretch)
    assert np.allclose(read_tracks(tmp_path / "sim.parquet")[["x", "y", "theta"]].to_numpy(),
                       table[["x", "y", "theta"]].to_numpy())
    assert np.array_equal(back.reference_positions, meta.reference_positions)
    assert back.parameters["pi"] == pytest.approx(PI)
    px = trajectory_to_tracks(traj, ladder, px_per_la=3.0)
    assert tracks_metadata(px).units == "px" and np.allclose(px["x"], 3.0 * table["x"])
    many = simulate_ladder(ladder, pi=PI, noise=1e-3, n_steps=100, save_every=20, seed=1, replicas=2)
    with pytest.raises(ParameterError, match="run="):
        trajectory_to_tracks(many, ladder)
    assert np.allclose(trajectory_to_tracks(many, ladder, run=1)["theta"], many.theta[1].ravel())


def test_cli_simulate_writes_tracks(tmp_path, capsys):
    from modelfit.cli import main

    out = tmp_path / "x.parquet"
    status = main(["simulate", "--width", "2", "--length", "12", "--pi", "0.053", "--noise", "1e-3", "--dt", "0.01",
                   "--steps", "2000", "--save-every", "10", "--seed", "3", "-o", str(out)])
    assert status == 0
    table = read_tracks(out)
    assert tracks_metadata(table).units == "model" and len(table) == 201 * 24
    assert len(tracks_metadata(table).reference_positions) == 24
    direct = simulate_ladder(Ladder(2, 12, spacing=DEFAULT_SPACING_LA), pi=0.053, noise=1e-3, n_steps=2000,
                             save_every=10, seed=3)
    assert np.allclose(table["theta"].to_numpy(), direct.theta.ravel())
    # replicas: one file per replica
    status = main(["simulate", "--pi", "0.053", "--noise", "1e-3", "--steps", "100", "--save-every", "10",
                   "--seed", "3", "--replicas", "2", "--integrator", "heun", "-o", str(tmp_path / "r.csv")])
    assert status == 0
    assert tracks_metadata(read_tracks(tmp_path / "r_r000.csv")).parameters["integrator"] == "heun"
    assert (tmp_path / "r_r001.csv").exists()
    # an unstable time step is a one-line error, exit status 2, and no file
    status = main(["simulate", "--pi", "0.053", "--noise", "0", "--steps", "10", "--dt", "1.0",
                   "-o", str(tmp_path / "bad.parquet")])
    assert status == 2
    err = capsys.readouterr().err
    assert "stability bound" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "bad.parquet").exists()


# --------------------------------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, match", [
    ({"noise": -1e-3}, "noise D must be finite and >= 0"),
    ({"noise": np.nan}, "noise D must be finite"),
    ({"pi": -0.1}, "pi .* must be finite and >= 0"),
    ({"pi": np.inf}, "pi .* must be finite"),
    ({"dt": 0.0}, "dt must be a positive"),
    ({"dt": -0.01}, "dt must be a positive"),
    ({"n_steps": 0}, "n_steps and save_every must be >= 1"),
    ({"n_steps": 105, "save_every": 10}, "multiple of save_every"),
    ({"integrator": "rk4"}, "integrator must be"),
    ({"engine": "cuda"}, "engine must be one of"),
    ({"pinned": [24]}, "pinned nodes must be node indices"),
    ({"theta0": np.zeros(5)}, "theta0 must be a finite"),
    ({"u0": np.zeros((24, 3))}, "u0 must be a finite"),
    ({"replicas": 0}, "replicas must be >= 1"),
    ({"pi": [0.1, 0.2], "noise": [0.1, 0.2, 0.3]}, "same length"),
])
def test_bad_input(ladder, kwargs, match):
    kw = dict(pi=PI, noise=1e-3, n_steps=100, seed=0)
    kw.update(kwargs)
    with pytest.raises(ParameterError, match=match):
        simulate_ladder(ladder, **kw)


def test_not_a_network():
    with pytest.raises(ParameterError, match="SpringNetwork"):
        simulate_ladder("ladder", pi=0.1, noise=0.0, n_steps=10)


def test_trajectory_type(ladder):
    traj = simulate_ladder(ladder, pi=PI, noise=0.0, n_steps=10, seed=0)
    assert isinstance(traj, Trajectory) and traj.n_runs is None
    with pytest.raises(ParameterError, match="single run"):
        traj.run(0)
