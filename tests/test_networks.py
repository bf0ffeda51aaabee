"""Structures beyond the ideal ladder: bending terms, builders, network files, any network through the pipeline.

Known answers: the bending terms' matrix is the Hessian of the angular-spring energy (finite
differences of the geometric energy); the W dependence of the transverse stiffness is checked
against an independent reference, the exact beam-element frame with the ring rotations eliminated
(dense, written here from the textbook element); the ideal ladder's spectrum stays W-independent.
"""

from __future__ import annotations

import itertools
import json
import subprocess
import sys

import numpy as np
import pytest
import scipy.linalg as sla

from hexbug_tracking.errors import LatticeError, ParameterError
from hexbug_tracking.io.network import network_from_dict, network_to_dict, read_network, write_network
from hexbug_tracking.lattice import Ladder, dynamical_matrix, dynamical_matrix_terms, normal_modes
from hexbug_tracking.networks import Chain, TriangularLattice, build_network
from modelfit.sweeps.report_width import _RATIO_GRID, BEAM_BOUND_4_3, width_ratio

RING = 0.33  # the experiment's rings: outer radius ~2.8 cm on an 8.5 cm spacing


def _angle_energy(network, u):
    """Geometric energy (1/2) sum c (angle - rest angle)^2 of the bending terms at displacements u (N, 2)."""
    n = network.n_nodes
    ref = np.vstack([network.positions, network.anchors])
    pts = ref.copy()
    pts[:n] += u

    def direction(p, j, o):
        d = p[o] - p[j]
        return np.arctan2(d[1], d[0])

    energy = 0.0
    for (i, j, k), c in zip(network.angles, network.angle_stiffness):
        if k == -1:
            change = direction(pts, j, i) - direction(ref, j, i)
        else:
            change = (direction(pts, j, k) - direction(pts, j, i)) - (direction(ref, j, k) - direction(ref, j, i))
        energy += 0.5 * c * np.angle(np.exp(1j * change)) ** 2
    return energy


@pytest.mark.parametrize("network", [Ladder(3, 4, bending=0.02, ring_radius=0.3),
                                     TriangularLattice(2, bending=0.01, ring_radius=0.2)], ids=["ladder", "triangular"])
def test_bending_matrix_is_the_hessian_of_the_angular_springs(network):
    n = network.n_nodes
    h = 1e-4
    hess = np.zeros((2 * n, 2 * n))
    for a in range(2 * n):
        for b in range(a, 2 * n):
            ea, eb = np.zeros(2 * n), np.zeros(2 * n)
            ea[a], eb[b] = h, h
            f = lambda v: _angle_energy(network, v.reshape(n, 2))
            hess[a, b] = hess[b, a] = (f(ea + eb) - f(ea - eb) - f(eb - ea) + f(-ea - eb)) / (4 * h * h)
    bending = dynamical_matrix(network).toarray() - dynamical_matrix(network.ideal()).toarray()
    assert np.abs(bending).max() > 0.1
    np.testing.assert_allclose(bending, hess, atol=1e-6 * np.abs(bending).max())


def _frame_reference(width, length, flexural_rigidity, ring_radius):
    """The exact beam-element frame of a W x L ladder: every spring a clamped Euler-Bernoulli beam between
    rigid rings (arms R; the end bars have none) under its tension, ring rotations eliminated exactly."""
    net = Ladder(width, length)
    n = net.n_nodes
    pts = np.vstack([net.positions, net.anchors])
    k_full = np.zeros((3 * n, 3 * n))
    for b, (i, j) in enumerate(net.bonds):
        d = pts[j] - pts[i]
        l = np.linalg.norm(d)
        e = d / l
        nn = np.array([-e[1], e[0]])
        tension = net.stiffness[b] * (l - net.rest_lengths[b])
        ri = ring_radius if i < n else 0.0
        rj = ring_radius if j < n else 0.0
        lf = l - ri - rj
        local = np.zeros((6, 6))  # axial, transverse, rotation at each end
        local[np.ix_([0, 3], [0, 3])] += net.stiffness[b] * np.array([[1, -1], [-1, 1]])
        c = flexural_rigidity / lf ** 3
        local[np.ix_([1, 2, 4, 5], [1, 2, 4, 5])] += c * np.array(
            [[12, 6 * lf, -12, 6 * lf], [6 * lf, 4 * lf ** 2, -6 * lf, 2 * lf ** 2],
             [-12, -6 * lf, 12, -6 * lf], [6 * lf, 2 * lf ** 2, -6 * lf, 4 * lf ** 2]])
        local[np.ix_([1, 4], [1, 4])] += tension / lf * np.array([[1, -1], [-1, 1]])
        local[2, 2] += tension * ri  # the tension pulls each ring's arm into the spring's line
        local[5, 5] += tension * rj
        t = np.zeros((6, 6))
        t[0, 0:2], t[1, 0:2], t[1, 2], t[2, 2] = e, nn, ri, 1.0
        t[3, 3:5], t[4, 3:5], t[4, 5], t[5, 5] = e, nn, -rj, 1.0
        glob = t.T @ local @ t
        dofs = [3 * p + q if p < n else -1 for p in (i, j) for q in range(3)]
        for a in range(6):
            for bb in range(6):
                if dofs[a] >= 0 and dofs[bb] >= 0:
                    k_full[dofs[a], dofs[bb]] += glob[a, bb]
    tr = [3 * p + q for p in range(n) for q in (0, 1)]
    ro = [3 * p + 2 for p in range(n)]
    kxx, kxr, krr = k_full[np.ix_(tr, tr)], k_full[np.ix_(tr, ro)], k_full[np.ix_(ro, ro)]
    return kxx - kxr @ np.linalg.solve(krr, kxr.T)


def test_ideal_transverse_stiffness_does_not_depend_on_width():
    """The paper: with central forces on point nodes the transverse stiffness is W-independent."""
    w1 = [normal_modes(Ladder(w, 12), k=1).omega2[0] for w in range(1, 7)]
    np.testing.assert_allclose(w1, 0.012713, atol=1e-6)


def test_bending_between_rings_makes_the_transverse_stiffness_grow_with_width():
    b = 0.003
    model = np.array([normal_modes(Ladder(w, 12, bending=b, ring_radius=RING), k=1).omega2[0] for w in range(1, 7)])
    exact = np.array([sla.eigvalsh(_frame_reference(w, 12, b, RING))[0] for w in range(1, 7)])
    assert np.all(np.diff(model) > 0) and np.all(np.diff(exact) > 0)
    assert model[3] / model[1] > 1.2                       # W = 4 is > 20 % stiffer than W = 2
    np.testing.assert_allclose(model[1:], exact[1:], rtol=0.07)   # W = 2..6 within 7 % of the beam frame
    # point nodes: both models keep the transverse stiffness nearly W-independent
    points = [normal_modes(Ladder(w, 12, bending=b), k=1).omega2[0] for w in (2, 6)]
    points_exact = [sla.eigvalsh(_frame_reference(w, 12, b, 0.0))[0] for w in (2, 6)]
    assert points[1] / points[0] < 1.05 and points_exact[1] / points_exact[0] < 1.05


def test_no_bending_makes_width_4_more_than_15_8_stiffer_than_width_3():
    """The paper report's beam bound (Fig. 1 section): a ladder of W rows bent as a beam has a stiffness per
    node growing as W^2 - 1, everything else less, so omega_1^2(4) / omega_1^2(3) < 15/8, in this model over
    the report's grid and in the exact beam frame from weak to stiff springs, with and without rings."""
    ratios = [width_ratio(*at) for at in itertools.product(*_RATIO_GRID)]
    assert min(ratios) >= 1.0 - 1e-9 and max(ratios) < BEAM_BOUND_4_3
    assert max(ratios) > 1.25                        # the grid does reach the model's strongest width dependence
    frame = [sla.eigvalsh(_frame_reference(4, 12, b, r))[0] / sla.eigvalsh(_frame_reference(3, 12, b, r))[0]
             for b in (1e-3, 1e-2, 1e-1) for r in (0.0, 0.33)]
    assert 1.0 < max(frame) < BEAM_BOUND_4_3


def test_ideal_ladder_is_unchanged():
    """The default ladder is what it was: no bending terms, the same matrix, the closed-form spectrum."""
    ladder = Ladder(2, 12)
    assert not ladder.has_bending and ladder.ideal() is ladder and ladder.name == "ladder 2 x 12"
    assert set(ladder.bond_class) == {"row", "rung"}
    same = Ladder(2, 12, bending=0.0, ring_radius=0.3, rung_prestretch=1.0)
    assert abs(dynamical_matrix(same) - dynamical_matrix(ladder)).max() == 0


def test_dynamical_matrix_terms_sum_to_the_matrix():
    for net in (Ladder(3, 5, bending=0.01, ring_radius=0.3), TriangularLattice(3, bending=0.02),
                Ladder(2, 4, rung_prestretch=1.1)):
        total = sum(c * m for _, m, c in dynamical_matrix_terms(net))
        assert abs(total - dynamical_matrix(net)).max() < 1e-12


def test_stretched_rungs_relax_to_an_equilibrium():
    net = Ladder(3, 8, rung_prestretch=1.15)
    assert np.abs(net.residual_forces()).max() < 1e-10
    y = net.positions[:, 1].reshape(3, 8)
    assert y[0, 4] > y[0, 0] and y[2, 4] < y[2, 0]          # outer rows bowed inwards, most in the middle
    assert normal_modes(net).omega2[0] > 0
    with pytest.raises(ParameterError, match="rung_prestretch"):
        Ladder(2, 4, rung_prestretch=0.9)


def test_triangular_patch_and_chain():
    patch = TriangularLattice(3)
    assert (patch.n_nodes, len(patch.anchors), patch.shape) == (19, 18, None)
    assert np.abs(patch.residual_forces()).max() < 1e-12
    modes = normal_modes(patch)
    assert set(modes.kind) == {"x", "y"}                     # no long axis: the dominant direction
    assert modes.omega2[1] == pytest.approx(modes.omega2[0], rel=1e-9)   # isotropic: the lowest level is a pair
    chain = Chain(7, bending=0.01)
    assert chain.shape == (1, 7) and chain.has_bending
    assert build_network("triangular", side=2).n_nodes == 7
    with pytest.raises(ParameterError, match="unknown network builder"):
        build_network("hexagon")


# ----------------------------------------------------------------------------- network files
@pytest.mark.parametrize("suffix", [".toml", ".json"])
def test_network_file_round_trip(tmp_path, suffix):
    for net in (Ladder(2, 5, bending=0.01, ring_radius=0.3), TriangularLattice(2, bending=0.02),
                Ladder(3, 4, rung_prestretch=1.1)):
        again = read_network(write_network(net, tmp_path / f"net{suffix}"))
        assert abs(dynamical_matrix(again) - dynamical_matrix(net)).max() < 1e-12
        assert again.shape == net.shape and again.name == net.name
        np.testing.assert_array_equal(again.positions, net.positions)


def test_network_file_in_the_documented_form(tmp_path):
    path = tmp_path / "chain.toml"
    path.write_text('name = "two nodes"\nnodes = [[0, 0], [1, 0], [2, 0], [3, 0]]\nclamped = [0, 3]\n'
                    '[bonds]\nends = [[0, 1], [1, 2], [2, 3]]\nprestretch = 1.25\nclass = "row"\n'
                    '[angles]\nterms = [[0, 1, 2], [1, 2, 3], [1, 0, -1]]\nstiffness = [0.1, 0.1, 0.2]\n')
    net = read_network(path)
    assert net.n_nodes == 2 and len(net.anchors) == 2 and net.has_bending and net.angle_class == ("bending",) * 3
    np.testing.assert_allclose(net.rest_lengths, 0.8)
    m = dynamical_matrix(net).toarray()
    assert m[1, 1] > dynamical_matrix(net.ideal()).toarray()[1, 1]   # the bending terms stiffen y


BAD = {
    "self_bond": ({"nodes": [[0, 0], [1, 0]], "clamped": [1], "bonds": {"ends": [[0, 0]]}}, r"bonds.ends\[0\] .* itself"),
    "index_out_of_range": ({"nodes": [[0, 0], [1, 0]], "bonds": {"ends": [[0, 3]]}}, r"bonds.ends\[0\] .* node 3"),
    "unknown_key": ({"nodes": [[0, 0]], "bond": {}}, "unknown key 'bond'"),
    "unknown_bond_key": ({"nodes": [[0, 0], [1, 0]], "bonds": {"ends": [[0, 1]], "k": 1}}, "unknown key 'k' in"),
    "bad_node": ({"nodes": [[0, 0], [1]], "bonds": {"ends": [[0, 1]]}}, r"nodes\[1\]"),
    "negative_stiffness": ({"nodes": [[0, 0], [1, 0]], "clamped": [1], "bonds": {"ends": [[0, 1]], "stiffness": -1}},
                           "bonds.stiffness"),
    "stiffness_count": ({"nodes": [[0, 0], [1, 0], [2, 0]], "clamped": [0, 2],
                         "bonds": {"ends": [[0, 1], [1, 2]], "stiffness": [1, 2, 3]}}, "3 values for 2 entries"),
    "both_lengths": ({"nodes": [[0, 0], [1, 0]], "clamped": [1],
                      "bonds": {"ends": [[0, 1]], "prestretch": 1.2, "rest_length": 0.5}}, "both rest_length"),
    "not_in_equilibrium": ({"nodes": [[0, 0], [1, 0], [3, 0]], "clamped": [0, 2],
                            "bonds": {"ends": [[0, 1], [1, 2]], "rest_length": 0.5}}, r"nodes\[1\] feels a net"),
    "clamp_on_free_vertex": ({"nodes": [[0, 0], [1, 0], [2, 0]], "clamped": [0, 2],
                              "bonds": {"ends": [[0, 1], [1, 2]], "prestretch": 1.2},
                              "angles": {"terms": [[0, 1, -1]], "stiffness": 1}}, "clamp term needs a clamped"),
    "shape_mismatch": ({"nodes": [[0, 0], [1, 0], [2, 0]], "clamped": [0, 2], "shape": [2, 2],
                        "bonds": {"ends": [[0, 1], [1, 2]], "prestretch": 1.2}}, "shape"),
    "clamped_twice": ({"nodes": [[0, 0], [1, 0]], "clamped": [1, 1], "bonds": {"ends": [[0, 1]]}}, "twice"),
    "bad_builder_parameter": ({"builder": "ladder", "width": 2, "lenght": 3}, "no parameter 'lenght'"),
    "bad_builder_value": ({"builder": "ladder", "width": 2, "length": 3, "ring_radius": 0.6}, "ring_radius"),
}


@pytest.mark.parametrize("case", list(BAD), ids=list(BAD))
def test_bad_network_file_is_one_line_naming_the_entry(case, tmp_path):
    data, pattern = BAD[case]
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(LatticeError, match=pattern) as err:
        read_network(path)
    assert "\n" not in str(err.value) and str(path) in str(err.value)


def test_bad_network_files_on_the_command_line(tmp_path):
    """The CLI prints one line and exits with status 2 (missing file, broken TOML)."""
    broken = tmp_path / "broken.toml"
    broken.write_text("nodes = [[0, 0]\n")
    for path in (tmp_path / "missing.toml", broken):
        out = subprocess.run([sys.executable, "-m", "modelfit.cli", "structure", str(tmp_path / "x.parquet"),
                              "-o", str(tmp_path / "o"), "--network", str(path)], capture_output=True, text=True)
        assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1, out.stderr
        assert path.name in out.stderr


def test_network_dict_of_a_chain():
    data = network_to_dict(Chain(3))
    assert data["clamped"] == [3, 4] and data["bonds"]["class"] == "row" and data["shape"] == [1, 3]


# ----------------------------------------------------------------------------- any network through the pipeline
@pytest.mark.parametrize("network", [Ladder(3, 6, spacing=10.0, bending=0.01, ring_radius=RING),
                                     TriangularLattice(3, spacing=10.0, bending=0.01, ring_radius=0.3)],
                         ids=["bending_ladder", "triangular"])
def test_simulator_engines_agree_on_any_network(network):
    from modelfit.model.simulate import simulate_ladder

    runs = [simulate_ladder(network, pi=0.05, noise=0.01, n_steps=3000, save_every=300, seed=5, engine=e, replicas=2)
            for e in ("numba", "numpy")]
    np.testing.assert_allclose(runs[0].u, runs[1].u, atol=1e-9)
    np.testing.assert_allclose(runs[0].theta, runs[1].theta, atol=1e-9)
    assert np.abs(runs[0].u).max() > 0.01  # the nodes moved


def test_geometric_simulation_refuses_bending_terms():
    from modelfit.model.simulate import simulate_ladder

    with pytest.raises(ParameterError, match="linear-response"):
        simulate_ladder(Ladder(2, 4, bending=0.01), pi=0.05, noise=0.0, n_steps=10, nonlinear=True)


@pytest.mark.parametrize("suffix", [".parquet", ".csv"])
def test_tracks_of_a_triangular_patch_name_their_network(tmp_path, suffix):
    """The metadata carries the network; analysis uses its own modes and rest sites; overrides are refused."""
    from hexbug_tracking.analysis import analyze_tracks
    from hexbug_tracking.io.tracks import read_tracks, tracks_metadata, write_tracks
    from modelfit.model.simulate import simulate_ladder, trajectory_to_tracks

    patch = TriangularLattice(3, spacing=10.0)
    traj = simulate_ladder(patch, pi=0.5, noise=0.05, n_steps=4000, save_every=20, seed=2)
    path = write_tracks(trajectory_to_tracks(traj, patch, px_per_la=4.0), tmp_path / f"patch{suffix}")
    table = read_tracks(path)
    st = tracks_metadata(table).structure
    assert (st.width, st.length, st.name) == (1, 19, patch.name)
    assert abs(dynamical_matrix(st.network()) - dynamical_matrix(patch)).max() < 1e-12
    analysis = analyze_tracks(table)
    assert set(analysis.modes.kind) == {"x", "y"} and analysis.frame.residual_rms < 1e-9
    assert analysis.frame.spacing == pytest.approx(40.0)
    with pytest.raises(LatticeError, match="ideal ladder only"):
        read_tracks(path, prestretch=1.5)


def test_ideal_ladder_metadata_is_what_it_was():
    from hexbug_tracking.io.metadata import Structure

    assert Structure.from_network(Ladder(2, 12, spacing=10.0)).to_dict() == {"width": 2, "length": 12,
                                                                             "prestretch": 1.28}
    assert "network" in Structure.from_network(Ladder(2, 12, bending=0.01)).to_dict()


def test_lattice_frame_of_a_rotated_patch():
    from hexbug_tracking.geometry import lattice_frame

    patch = TriangularLattice(3)
    phi = np.radians(25.0)
    rot = np.array([[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]])
    pts = 37.0 * patch.positions @ rot.T + [300.0, 200.0]
    frame = lattice_frame(pts, (1, 19), sites=patch.positions)
    assert frame.rotation_deg == pytest.approx(25.0) and frame.spacing == pytest.approx(37.0)
    assert frame.residual_rms < 1e-12


def test_bending_ladder_sweep_model():
    """The report's Fig. 1 sweep: W = 2, 3, 4 ladders with bending springs, omega_1^2 of each width's own network."""
    from hexbug_tracking.io.bundled import source_root
    from modelfit.sweeps.report import scale_sweep
    from modelfit.sweeps.sweep import expand_tasks, load_sweep
    from modelfit.sweeps.tasks import ladder_task, resolve_ladder

    sweep = load_sweep(source_root() / "sweeps" / "fig1_width.toml")
    tasks = expand_tasks(sweep)
    assert len(tasks) == 12 and sweep.model == "bending_ladder"
    for w in (2, 3, 4):
        point = resolve_ladder({**sweep.structure, "width": w, "Pi": 0.07, "D": 0.002})
        real = Ladder(w, 12, bending=0.016, ring_radius=RING)
        assert point["omega2"] == pytest.approx(normal_modes(real, k=1).omega2[0], rel=1e-12)
    short = scale_sweep(sweep, duration=0.02)
    out = ladder_task(resolve_ladder({**sweep.structure, "width": 3, "Pi": 0.07, "D": 0.002}), seed=1, run=short.run,
                      output=short.output)
    assert len(out["curves"]["modes"]["index"]) == 72 and out["observables"]["n_samples"] > 10


def test_modes_and_simulate_take_a_network_file(tmp_path):
    from hexbug_tracking.io.tracks import read_tracks, tracks_metadata

    path = write_network(Ladder(3, 12, bending=0.016, ring_radius=RING), tmp_path / "real.toml")
    out = subprocess.run([sys.executable, "-m", "modelfit.cli", "modes", "--network", str(path), "-k", "1"],
                         capture_output=True, text=True)
    assert out.returncode == 0 and "0.030" in out.stdout.splitlines()[1], out.stdout + out.stderr
    out = subprocess.run([sys.executable, "-m", "modelfit.cli", "modes", "--width", "2"], capture_output=True, text=True)
    assert out.returncode == 2 and "--network FILE" in out.stderr
    tracks = tmp_path / "sim.parquet"
    out = subprocess.run([sys.executable, "-m", "modelfit.cli", "simulate", "--network", str(path), "--pi", "0.05",
                          "--noise", "0.01", "--steps", "100", "--save-every", "10", "--seed", "1", "-o", str(tracks)],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert tracks_metadata(read_tracks(tracks)).structure.name == "ladder 3 x 12 with bending"
