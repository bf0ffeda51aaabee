"""Ladder structure, dynamical matrix and normal modes against the closed forms of a stretched ladder."""

import numpy as np
import pytest
import scipy.sparse as sp

from hexbug_tracking.errors import LatticeError, ParameterError
from hexbug_tracking.lattice import (
    FloppyModeWarning,
    Ladder,
    SpringNetwork,
    dynamical_matrix,
    ladder_mode_closed_form,
    normal_modes,
)

ALPHA = 1.28


@pytest.mark.parametrize("width, length", [(1, 1), (1, 7), (2, 12), (3, 12), (4, 9)])
def test_spectrum_matches_closed_form(width, length):
    modes = normal_modes(Ladder(width, length, ALPHA))
    transverse, longitudinal = ladder_mode_closed_form(width, length, ALPHA)
    np.testing.assert_allclose(modes.omega2, np.sort(np.r_[transverse, longitudinal]), atol=1e-10, rtol=0)
    # the labels split the spectrum exactly as the closed form does
    np.testing.assert_allclose(np.sort(modes.omega2[modes.kind == "transverse"]), transverse, atol=1e-10)
    np.testing.assert_allclose(np.sort(modes.omega2[modes.kind == "longitudinal"]), longitudinal, atol=1e-10)


def test_in_phase_transverse_and_longitudinal_harmonics():
    length = 12
    modes = normal_modes(Ladder(2, length, ALPHA))
    m = np.arange(1, length + 1)
    s2 = np.sin(np.pi * m / (2 * (length + 1))) ** 2
    in_phase = (modes.kind == "transverse") & (modes.branch == 0)
    np.testing.assert_allclose(modes.omega2[in_phase], 4 * (1 - 1 / ALPHA) * s2, atol=1e-10)
    np.testing.assert_array_equal(modes.harmonic[in_phase], m)
    longitudinal = modes.kind == "longitudinal"
    np.testing.assert_allclose(modes.omega2[longitudinal], np.repeat(4 * s2, 2), atol=1e-10)
    np.testing.assert_array_equal(modes.harmonic[longitudinal], np.repeat(m, 2))


def test_paper_ladder_lowest_modes():
    """W = 2, L = 12: omega_1^2 ~ 0.0127 (paper: ~0.01), then transverse m=2 and the longitudinal pair."""
    modes = normal_modes(Ladder(2, 12, ALPHA))
    assert modes.omega2[0] == pytest.approx(4 * (1 - 1 / ALPHA) * np.sin(np.pi / 26) ** 2, abs=1e-12)
    assert modes.omega2[0] == pytest.approx(0.012713, abs=1e-6)
    assert (modes.kind[0], modes.harmonic[0], modes.branch[0]) == ("transverse", 1, 0)
    assert modes.omega2[1] == pytest.approx(0.050113, abs=1e-6) and modes.kind[1] == "transverse"
    assert modes.omega2[2] == pytest.approx(0.058116, abs=1e-6) and modes.kind[2] == "longitudinal"
    # the lowest mode moves every node the same way across the ladder, most in the middle
    shape = modes.vectors[1::2, 0].reshape(2, 12)
    np.testing.assert_allclose(shape[0], shape[1], atol=1e-12)
    assert np.all(shape > 0) and np.argmax(shape[0]) in (5, 6)
    np.testing.assert_allclose(modes.vectors[0::2, 0], 0, atol=1e-12)


def test_dynamical_matrix_is_sparse_symmetric_and_balanced():
    network = Ladder(3, 8, ALPHA)
    matrix = dynamical_matrix(network)
    assert sp.issparse(matrix) and matrix.shape == (48, 48)
    assert abs(matrix - matrix.T).max() < 1e-15
    assert matrix.nnz < 48 * 48 / 4
    np.testing.assert_allclose(network.residual_forces(), 0, atol=1e-12)


def test_bond_contribution_formula_on_a_single_oblique_bond():
    """One free node tied to one anchor: M = k [e e^T + (1 - l0/l)(I - e e^T)]."""
    angle = 0.3
    e = np.array([np.cos(angle), np.sin(angle)])
    l, l0, k = 2.0, 1.5, 0.7
    net = SpringNetwork(positions=[[0.0, 0.0]], anchors=[l * e], bonds=[[0, 1]], rest_lengths=[l0], stiffness=[k])
    expected = k * (np.outer(e, e) + (1 - l0 / l) * (np.eye(2) - np.outer(e, e)))
    np.testing.assert_allclose(dynamical_matrix(net).toarray(), expected, atol=1e-15)


def test_eigenvectors_are_orthonormal_with_deterministic_sign():
    modes = normal_modes(Ladder(2, 12, ALPHA))
    np.testing.assert_allclose(modes.vectors.T @ modes.vectors, np.eye(48), atol=1e-10)
    again = normal_modes(Ladder(2, 12, ALPHA))
    np.testing.assert_array_equal(modes.vectors, again.vectors)
    for v in modes.vectors.T:
        j = np.argmax(np.abs(v) >= 0.5 * np.abs(v).max())
        assert v[j] > 0


def test_degenerate_levels_give_a_reproducible_basis_independent_of_the_solver_basis():
    """The longitudinal levels of a W-row ladder are W-fold degenerate; any rotation inside a level must
    give back the same canonical basis."""
    from hexbug_tracking.lattice import _canonicalize_degenerate, _fix_sign

    width = 3
    modes = normal_modes(Ladder(width, 6, ALPHA))
    level = np.flatnonzero(np.isclose(modes.omega2, modes.omega2[modes.kind == "longitudinal"][0], atol=1e-9))
    assert len(level) == width
    rng = np.random.default_rng(0)
    rotation, _ = np.linalg.qr(rng.normal(size=(width, width)))
    rotated = modes.vectors.copy()
    rotated[:, level] = modes.vectors[:, level] @ rotation
    canonical = _fix_sign(_canonicalize_degenerate(modes.omega2, rotated))
    np.testing.assert_allclose(canonical, modes.vectors, atol=1e-10)
    # the canonical basis of a longitudinal level puts each row's chain in its own mode
    for k in level:
        rows_moving = np.flatnonzero(np.abs(modes.vectors[0::2, k].reshape(width, 6)).sum(axis=1) > 1e-8)
        assert len(rows_moving) == 1


def test_single_chain():
    modes = normal_modes(Ladder(1, 5, ALPHA))
    assert len(modes) == 10
    assert modes.omega2[0] == pytest.approx(4 * (1 - 1 / ALPHA) * np.sin(np.pi / 12) ** 2, abs=1e-12)
    assert set(modes.branch) == {0}


def test_no_prestress_has_floppy_transverse_modes():
    with pytest.warns(FloppyModeWarning, match="12 zero"):
        modes = normal_modes(Ladder(2, 12, prestretch=1.0))
    assert modes.is_floppy and modes.n_zero_modes == 12
    assert np.all(modes.omega2[:12] == 0.0)
    assert np.all(modes.kind[:12] == "transverse")
    stiff = normal_modes(Ladder(2, 12, ALPHA))
    assert not stiff.is_floppy and stiff.n_zero_modes == 0


def _projector_basis(block):
    """The canonical basis as first written: greedy pivoting on the explicit projector (the reference)."""
    q, _ = np.linalg.qr(block)
    projector = q @ q.T
    basis = []
    for _ in range(block.shape[1]):
        norms = np.linalg.norm(projector, axis=0)
        j = int(np.argmax(norms >= norms.max() * (1 - 1e-9)))
        v = projector[:, j] / norms[j]
        basis.append(v)
        projector = projector - np.outer(v, v @ projector)
    return np.column_stack(basis)


@pytest.mark.parametrize("case", ["random_span", "ladder_level_with_ties"])
def test_canonical_basis_equals_the_projector_reference(case):
    from hexbug_tracking.lattice import _canonical_basis

    rng = np.random.default_rng(3)
    if case == "random_span":
        block = rng.normal(size=(60, 7))
    else:  # a 4-fold longitudinal level: many pivots tie exactly (mirror-symmetric rows and columns)
        modes = normal_modes(Ladder(4, 9, ALPHA))
        level = np.flatnonzero(np.isclose(modes.omega2, modes.omega2[modes.kind == "longitudinal"][0], atol=1e-9))
        assert len(level) == 4
        block = modes.vectors[:, level] @ np.linalg.qr(rng.normal(size=(4, 4)))[0]
    fast = _canonical_basis(block)
    np.testing.assert_allclose(fast, _projector_basis(block), atol=1e-12)
    np.testing.assert_allclose(fast.T @ fast, np.eye(block.shape[1]), atol=1e-12)


def test_k_is_completed_to_whole_degenerate_levels():
    full = normal_modes(Ladder(2, 12, ALPHA))
    assert np.isclose(full.omega2[2], full.omega2[3])  # modes 3 and 4: the longitudinal pair
    three = normal_modes(Ladder(2, 12, ALPHA), k=3)
    assert len(three) == 4
    np.testing.assert_array_equal(three.vectors, full.vectors[:, :4])
    assert len(normal_modes(Ladder(2, 12, ALPHA), k=2)) == 2


def test_large_ladder_sparse_block_solver_matches_closed_form_and_the_dense_basis():
    """W = 10, L = 60, k = 20: mode 20 lies inside a 10-fold longitudinal level, so 24 modes come back;
    the block solver's basis of each level is made canonical, equal to the dense solver's."""
    sparse = normal_modes(Ladder(10, 60, ALPHA), k=20)
    transverse, longitudinal = ladder_mode_closed_form(10, 60, ALPHA)
    exact = np.sort(np.r_[transverse, longitudinal])
    assert np.sum(np.isclose(exact, exact[19], rtol=0, atol=1e-12)) == 10  # the hard case: a 10-fold level at k
    assert len(sparse) == 24 and sparse.vectors.shape == (1200, 24)
    np.testing.assert_allclose(sparse.omega2, exact[:24], atol=1e-12, rtol=0)
    np.testing.assert_allclose(sparse.vectors.T @ sparse.vectors, np.eye(24), atol=1e-12)
    dense = normal_modes(Ladder(10, 60, ALPHA), k=20, method="dense")
    np.testing.assert_allclose(sparse.vectors, dense.vectors, atol=1e-9)
    np.testing.assert_array_equal(sparse.kind, dense.kind)
    np.testing.assert_array_equal(sparse.harmonic, dense.harmonic)


@pytest.mark.slow
def test_lowest_50_modes_of_a_12000_dof_ladder():
    """W = 30, L = 200: mode 50 falls inside the 30-fold second longitudinal level (modes 35-64)."""
    network = Ladder(30, 200, ALPHA)
    modes = normal_modes(network, k=50)
    transverse, longitudinal = ladder_mode_closed_form(30, 200, ALPHA)
    exact = np.sort(np.r_[transverse, longitudinal])
    assert len(modes) == 64 and np.sum(np.isclose(exact, exact[49], rtol=0, atol=1e-12)) == 30
    np.testing.assert_allclose(modes.omega2, exact[:64], atol=1e-12, rtol=0)
    np.testing.assert_allclose(modes.vectors.T @ modes.vectors, np.eye(64), atol=1e-12)
    residual = dynamical_matrix(network) @ modes.vectors - modes.vectors * modes.omega2
    assert np.abs(residual).max() < 1e-10
    # the canonical basis of a longitudinal level puts each row's chain in its own mode
    for k in np.flatnonzero(modes.kind == "longitudinal"):
        rows_moving = np.abs(modes.vectors[0::2, k].reshape(30, 200)).sum(axis=1) > 1e-8
        assert rows_moving.sum() == 1


def test_sparse_and_dense_agree_on_a_floppy_network():
    """No prestress: the 40 in-phase transverse modes are zero modes, one 40-fold level, all returned."""
    with pytest.warns(FloppyModeWarning):
        sparse = normal_modes(Ladder(3, 40, 1.0), k=10, method="sparse")
    with pytest.warns(FloppyModeWarning):
        dense = normal_modes(Ladder(3, 40, 1.0), k=10, method="dense")
    assert len(sparse) == len(dense) == 40 and sparse.n_zero_modes == 40
    np.testing.assert_allclose(sparse.omega2, dense.omega2, atol=1e-9)
    np.testing.assert_allclose(sparse.vectors, dense.vectors, atol=1e-8)


def test_sparse_solver_refuses_a_compressed_network():
    """Rest lengths longer than the bonds: M has negative eigenvalues, which shift-invert from below cannot order."""
    chain = Ladder(1, 300, ALPHA)
    squeezed = SpringNetwork(positions=chain.positions, bonds=chain.bonds, rest_lengths=chain.rest_lengths * 2.0,
                             stiffness=chain.stiffness, anchors=chain.anchors)
    with pytest.raises(LatticeError, match="negative eigenvalues"):
        normal_modes(squeezed, k=5, method="sparse")


@pytest.mark.parametrize("kwargs, message", [
    (dict(width=0, length=3), "width >= 1"),
    (dict(width=2, length=3, prestretch=0.9), "prestretch must be >= 1"),
    (dict(width=2, length=3, prestretch=float("nan")), "prestretch"),
])
def test_bad_ladder_parameters(kwargs, message):
    with pytest.raises(ParameterError, match=message):
        Ladder(**kwargs)


def test_bad_network_descriptions():
    with pytest.raises(LatticeError, match="bond indices"):
        SpringNetwork(positions=[[0, 0]], bonds=[[0, 3]], rest_lengths=[1], stiffness=[1])
    with pytest.raises(LatticeError, match="itself"):
        SpringNetwork(positions=[[0, 0]], bonds=[[0, 0]], rest_lengths=[1], stiffness=[1])
    with pytest.raises(LatticeError, match="same reference position"):
        SpringNetwork(positions=[[0, 0], [0, 0]], bonds=[[0, 1]], rest_lengths=[1], stiffness=[1])
    with pytest.raises(ParameterError, match="k must be"):
        normal_modes(Ladder(2, 3), k=0)
