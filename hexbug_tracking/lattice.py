"""Spring networks, the active ladder, its dynamical matrix and its normal modes.

A :class:`SpringNetwork` is any spring network: free nodes at reference positions, clamped anchors,
bonds (pairs of node or anchor indices) with a rest length and a stiffness, and optional bending
terms (three-body angular springs, :mod:`hexbug_tracking.bending`: the bending and shear of real
springs between finite rings). The dynamical matrix of the prestressed network and its normal
modes are what both the tracker (mode projections of measured polarities) and the simulator (the
elastic force ``-M u``) use. Other builders (triangular patch, chain, the builders by name) are in
:mod:`hexbug_tracking.networks`, the network file in :mod:`hexbug_tracking.io.network`.

Conventions (docs/architecture.md): the state vector is laid out node by node, ``x`` of node ``i`` at
index ``2 i`` and ``y`` at ``2 i + 1``; stiffness is in units of ``k``, so that ``omega^2`` is in
units of ``k / gamma`` (overdamped dynamics).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve

from .bending import CLAMP, bending_gradients, bending_terms, end_stiffness
from .errors import LatticeError, ParameterError

__all__ = [
    "SpringNetwork",
    "Ladder",
    "relax",
    "with_bending",
    "NormalModes",
    "FloppyModeWarning",
    "dynamical_matrix",
    "dynamical_matrix_terms",
    "normal_modes",
    "ladder_mode_closed_form",
    "DEFAULT_PRESTRETCH",
]

#: Prestretch ``alpha = l_eq / l0`` of the ladders of the paper (~1.28): the default wherever a
#: structure does not say its own.
DEFAULT_PRESTRETCH = 1.28

#: Eigenvalues below this (in units of k) count as zero (floppy) modes.
ZERO_MODE_TOL = 1e-10
#: Relative tolerance under which two eigenvalues are treated as degenerate.
DEGENERACY_RTOL = 1e-8
#: Above this many degrees of freedom, ``normal_modes(k=...)`` uses a sparse eigensolver.
DENSE_MAX_DOF = 400


class FloppyModeWarning(UserWarning):
    """The network has zero-frequency (floppy) modes: it is not mechanically stable."""


@dataclass(frozen=True, eq=False)
class SpringNetwork:
    """A spring network with free nodes, clamped anchors and optional bending terms.

    Parameters
    ----------
    positions : (N, 2) float array
        Reference positions of the free nodes (the mechanical equilibrium), any length unit.
        Image convention: ``x`` to the right, ``y`` down.
    bonds : (B, 2) int array
        End points of each bond. An index ``i < N`` is free node ``i``; ``N + a`` is anchor ``a``.
    rest_lengths : (B,) float array
        Rest length ``l0`` of each bond, same unit as ``positions``.
    stiffness : (B,) float array
        Spring constant of each bond in units of ``k``.
    anchors : (A, 2) float array
        Positions of the clamped anchors.
    shape : (int, int) or None
        ``(W, L)`` when the free nodes form a W x L lattice in row-major order, else ``None``.
    spacing : float
        Lattice spacing (same unit as ``positions``), when the network is a lattice.
    prestretch : float
        ``alpha = l_eq / l0`` of the stretched bonds, when meaningful.
    angles : (T, 3) int array
        Bending terms ``(i, j, k)``: the angle at node ``j`` between its bonds to ``i`` and ``k``, or
        ``(i, j, -1)``: the direction of the bond from anchor ``j`` to ``i`` (a clamped end); see
        :mod:`hexbug_tracking.bending`. Their rest angles are the reference ones.
    angle_stiffness : (T,) float array
        Energy ``(1/2) c (angle change)^2`` of each term: ``c`` in units of k times the length unit squared.
    bond_class, angle_class : tuple of str
        A class name per bond and per bending term (e.g. ``"row"``, ``"rung"``), default ``"bond"`` and
        ``"bending"``: what the structure inference (:mod:`modelfit.fit.structure`) fits one
        coefficient for.
    name : str
        What the network is (e.g. ``"ladder 2 x 12"``), for the metadata and the figures.
    linear_response : bool
        The stiffnesses and tensions are the coefficients of a measured linear response
        (:func:`modelfit.fit.structure.measured_network`), not forces in mechanical equilibrium at
        the reference positions: the network is its dynamical matrix (simulated linearly only).

    Examples
    --------
    >>> import numpy as np
    >>> chain = SpringNetwork(positions=[[0.0, 0.0], [1.0, 0.0]], bonds=[[2, 0], [0, 1], [1, 3]],
    ...                       rest_lengths=[0.8, 0.8, 0.8], stiffness=[1.0, 1.0, 1.0], anchors=[[-1.0, 0.0], [2.0, 0.0]])
    >>> chain.n_nodes, bool(np.allclose(chain.residual_forces(), 0))
    (2, True)
    """

    positions: np.ndarray
    bonds: np.ndarray
    rest_lengths: np.ndarray
    stiffness: np.ndarray
    anchors: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    shape: tuple[int, int] | None = None
    spacing: float = 1.0
    prestretch: float = 1.0
    angles: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), dtype=np.int64))
    angle_stiffness: np.ndarray = field(default_factory=lambda: np.zeros(0))
    bond_class: tuple = ()
    angle_class: tuple = ()
    name: str = ""
    linear_response: bool = False

    def __post_init__(self):
        positions = np.asarray(self.positions, dtype=float)
        anchors = np.asarray(self.anchors, dtype=float).reshape(-1, 2)
        bonds = np.asarray(self.bonds, dtype=np.int64).reshape(-1, 2)
        rest = np.asarray(self.rest_lengths, dtype=float).reshape(-1)
        stiff = np.asarray(self.stiffness, dtype=float).reshape(-1)
        angles = np.asarray(self.angles, dtype=np.int64).reshape(-1, 3)
        angle_stiff = np.asarray(self.angle_stiffness, dtype=float).reshape(-1)
        if positions.ndim != 2 or positions.shape[1] != 2 or len(positions) == 0:
            raise LatticeError(f"positions must be an (N, 2) array with N >= 1, got shape {positions.shape}")
        n_total = len(positions) + len(anchors)
        if len(rest) != len(bonds) or len(stiff) != len(bonds):
            raise LatticeError(
                f"bonds ({len(bonds)}), rest_lengths ({len(rest)}) and stiffness ({len(stiff)}) must have the same length"
            )
        if bonds.size and (bonds.min() < 0 or bonds.max() >= n_total):
            raise LatticeError(f"bond indices must lie in [0, {n_total}) (N nodes + anchors)")
        if np.any(bonds[:, 0] == bonds[:, 1]):
            raise LatticeError("a bond joins a node to itself")
        if np.any(rest <= 0) or np.any(stiff <= 0):
            raise LatticeError("rest lengths and stiffnesses must be positive")
        lengths = self._lengths(positions, anchors, bonds)
        if np.any(lengths <= 0):
            raise LatticeError("two bonded points sit at the same reference position")
        if self.shape is not None and self.shape[0] * self.shape[1] != len(positions):
            raise LatticeError(f"shape {self.shape} does not match {len(positions)} nodes")
        self._check_angles(angles, angle_stiff, n_total, len(positions))
        bond_class = tuple(str(c) for c in self.bond_class) or ("bond",) * len(bonds)
        angle_class = tuple(str(c) for c in self.angle_class) or ("bending",) * len(angles)
        if len(bond_class) != len(bonds) or len(angle_class) != len(angles):
            raise LatticeError(f"bond_class ({len(bond_class)}) and angle_class ({len(angle_class)}) must name every "
                               f"bond ({len(bonds)}) and bending term ({len(angles)})")
        object.__setattr__(self, "bond_class", bond_class)
        object.__setattr__(self, "angle_class", angle_class)
        for name, value in [("positions", positions), ("anchors", anchors), ("bonds", bonds),
                            ("rest_lengths", rest), ("stiffness", stiff), ("angles", angles),
                            ("angle_stiffness", angle_stiff)]:
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @staticmethod
    def _check_angles(angles, stiffness, n_total, n_free):
        if len(stiffness) != len(angles):
            raise LatticeError(f"angles ({len(angles)}) and angle_stiffness ({len(stiffness)}) must have the same length")
        if not len(angles):
            return
        if angles.min() < CLAMP or angles.max() >= n_total or np.any(angles[:, :2] < 0):
            raise LatticeError(f"bending-term indices must lie in [0, {n_total}) (the third may be -1: a clamp)")
        if np.any(~np.isfinite(stiffness)) or np.any(stiffness < 0):
            raise LatticeError("bending stiffnesses must be finite and >= 0")
        clamp = angles[:, 2] == CLAMP
        if np.any(angles[clamp, 1] < n_free) or np.any(angles[~clamp, 1] >= n_free):
            raise LatticeError("a bending term's vertex j is a free node, or an anchor for a clamp (i, j, -1)")
        if np.any(angles[:, 0] == angles[:, 1]) or np.any(angles[~clamp, 2] == angles[~clamp, 1]) \
                or np.any(angles[~clamp, 0] == angles[~clamp, 2]):
            raise LatticeError("a bending term (i, j, k) needs three different nodes")

    @property
    def has_bending(self) -> bool:
        """True when the network has bending terms (three-body angular springs)."""
        return len(self.angles) > 0

    def replace(self, **changes) -> "SpringNetwork":
        """A copy with some fields changed (``stiffness=``, ``angle_stiffness=``, ...)."""
        import dataclasses

        return dataclasses.replace(self, **changes)

    def ideal(self) -> "SpringNetwork":
        """The same network without its bending terms: point nodes and central forces (the paper's idealization)."""
        if not self.has_bending:
            return self
        name = self.name.replace(" with bending", "")
        return self.replace(angles=np.zeros((0, 3), dtype=np.int64), angle_stiffness=np.zeros(0), angle_class=(),
                            name=name)

    def scaled(self, spacing: float) -> "SpringNetwork":
        """The same network with every length scaled so that its spacing is ``spacing`` (same dynamical matrix)."""
        f = float(spacing) / self.spacing
        if f == 1.0:
            return self
        return self.replace(positions=self.positions * f, anchors=self.anchors * f, rest_lengths=self.rest_lengths * f,
                            angle_stiffness=self.angle_stiffness * f * f, spacing=float(spacing))

    @staticmethod
    def _lengths(positions, anchors, bonds):
        points = np.vstack([positions, anchors])
        return np.linalg.norm(points[bonds[:, 1]] - points[bonds[:, 0]], axis=1)

    @property
    def n_nodes(self) -> int:
        """Number of free nodes N."""
        return len(self.positions)

    @property
    def bond_lengths(self) -> np.ndarray:
        """(B,) reference length ``l`` of each bond."""
        return self._lengths(self.positions, self.anchors, self.bonds)

    @property
    def bond_directions(self) -> np.ndarray:
        """(B, 2) unit vector from the first to the second end of each bond."""
        points = np.vstack([self.positions, self.anchors])
        d = points[self.bonds[:, 1]] - points[self.bonds[:, 0]]
        return d / np.linalg.norm(d, axis=1)[:, None]

    def residual_forces(self) -> np.ndarray:
        """(N, 2) net spring force on each free node in the reference state (units of k).

        Zero for a network whose reference positions are a mechanical equilibrium.
        """
        tension = self.stiffness * (self.bond_lengths - self.rest_lengths)
        f = tension[:, None] * self.bond_directions
        force = np.zeros((self.n_nodes + len(self.anchors), 2))
        np.add.at(force, self.bonds[:, 0], f)
        np.add.at(force, self.bonds[:, 1], -f)
        return force[: self.n_nodes]

    def row_col(self) -> tuple[np.ndarray, np.ndarray]:
        """(N,) row and column of each node of a lattice network (row-major order)."""
        if self.shape is None:
            raise LatticeError("this network is not a W x L lattice: it has no (row, col)")
        node = np.arange(self.n_nodes)
        return node // self.shape[1], node % self.shape[1]


def Ladder(width: int, length: int, prestretch: float = DEFAULT_PRESTRETCH, *, spacing: float = 1.0,
           stiffness: float = 1.0, rung_stiffness: float | None = None, rung_prestretch: float = 1.0,
           bending: float = 0.0, ring_radius: float = 0.0) -> SpringNetwork:
    """The active ladder: W rows x L free columns on a square lattice, clamped at both ends.

    Reading of the paper's geometry (Fig. 1a and Sec. II B): the nodes sit on a square lattice of
    spacing ``l_eq``; each of the W rows is a chain of L free nodes tied at both ends, by one more
    spring each, to a clamped anchor one spacing outside the ladder (the clamped bars of the
    experiment). The ``(L + 1)`` longitudinal springs of each row have rest length
    ``l0 = l_eq / alpha`` and so are stretched by ``alpha = prestretch`` (:data:`DEFAULT_PRESTRETCH`);
    the rungs joining neighbouring rows are at their rest length (nothing holds the ladder open across
    its width) unless ``rung_prestretch`` says otherwise. This is the reading under which the lowest mode is the first in-phase transverse
    mode with ``omega_1^2 = 4 (1 - 1/alpha) sin^2(pi / (2 (L + 1))) ~ 0.0127`` for L = 12, as in the
    paper ("~ 0.01"), and the transverse stiffness does not depend on W, as the paper notes for the
    idealized network.

    Parameters
    ----------
    width, length : int
        Number of rows W >= 1 and of free columns L >= 1.
    prestretch : float
        ``alpha = l_eq / l0 >= 1`` of the longitudinal springs. ``1`` gives floppy transverse modes.
    spacing : float
        Lattice spacing ``l_eq`` in the unit of the positions (e.g. l_a for the model).
    stiffness : float
        Spring constant of the longitudinal springs, units of k.
    rung_stiffness : float, optional
        Spring constant of the rungs (default: ``stiffness``).
    rung_prestretch : float
        ``l_eq / l0`` of the rungs (>= 1; default 1: at rest). Stretched rungs pull the rows
        together against the end bars: the reference positions are then the relaxed equilibrium of
        the geometric network (:func:`relax`), rows bowed inwards, not the square lattice.
    bending : float
        Flexural rigidity ``B`` of the springs in units of ``k l_eq^3`` (default 0: central forces
        only). With ``ring_radius``, the three-body terms of :mod:`hexbug_tracking.bending`: each
        spring's end stiffness is ``6 B l^2 / l_f^3``, ``l_f`` its free length between the rings.
    ring_radius : float
        Outer radius ``R`` of the rings in units of ``l_eq`` (0 <= R < 0.5; default 0: point nodes);
        the end bars have no ring (``l_f = l - R`` for the two end springs of a row).

    Returns
    -------
    SpringNetwork
        Nodes in row-major order (node = row * L + col); row 0 is the top row (smallest y) and
        column 0 the left column (smallest x). Bond classes ``"row"`` (the longitudinal springs,
        those to the end bars included) and ``"rung"``.

    Examples
    --------
    >>> ladder = Ladder(2, 12)
    >>> ladder.n_nodes, ladder.shape, len(ladder.bonds)
    (24, (2, 12), 38)
    >>> real = Ladder(2, 12, bending=0.01, ring_radius=0.33)  # the springs bend, the rings are 0.66 l_eq wide
    >>> len(real.angles), round(float(normal_modes(real, k=1).omega2[0]), 4)
    (76, 0.0219)
    """
    width, length = int(width), int(length)
    if width < 1 or length < 1:
        raise ParameterError(f"a ladder needs width >= 1 and length >= 1, got width={width}, length={length}")
    if not np.isfinite(prestretch) or prestretch < 1:
        raise ParameterError(f"prestretch must be >= 1 (springs stretched, not compressed), got {prestretch}")
    if spacing <= 0 or stiffness <= 0:
        raise ParameterError("spacing and stiffness must be positive")
    if not np.isfinite(rung_prestretch) or rung_prestretch < 1:
        raise ParameterError(f"rung_prestretch must be >= 1 (rungs stretched or at rest), got {rung_prestretch}")
    if not (np.isfinite(bending) and bending >= 0):
        raise ParameterError(f"bending (the springs' flexural rigidity, units of k l_eq^3) must be >= 0, got {bending}")
    if not (np.isfinite(ring_radius) and 0 <= ring_radius < 0.5):
        raise ParameterError(f"ring_radius must lie in [0, 0.5) lattice spacings (rings must not touch), "
                             f"got {ring_radius}")
    rung_stiffness = stiffness if rung_stiffness is None else rung_stiffness
    rows, cols = np.divmod(np.arange(width * length), length)
    positions = np.column_stack([cols * spacing, rows * spacing]).astype(float)
    n = width * length
    # anchors: left of column 0 then right of column L-1, for each row
    anchors = np.vstack([
        np.column_stack([np.full(width, -spacing), np.arange(width) * spacing]),
        np.column_stack([np.full(width, length * spacing), np.arange(width) * spacing]),
    ])
    bonds, rest, stiff = [], [], []
    l0 = spacing / prestretch
    for r in range(width):
        chain = [n + r] + [r * length + c for c in range(length)] + [n + width + r]
        for a, b in zip(chain[:-1], chain[1:]):
            bonds.append((a, b)); rest.append(l0); stiff.append(stiffness)
    for r in range(width - 1):
        for c in range(length):
            bonds.append((r * length + c, (r + 1) * length + c)); rest.append(spacing / rung_prestretch)
            stiff.append(rung_stiffness)
    classes = ("row",) * (width * (length + 1)) + ("rung",) * ((width - 1) * length)
    name = f"ladder {width} x {length}" + (f", rungs stretched {rung_prestretch:g}" if rung_prestretch != 1 else "")
    network = SpringNetwork(positions=positions, anchors=anchors, bonds=np.array(bonds),
                            rest_lengths=np.array(rest), stiffness=np.array(stiff), shape=(width, length),
                            spacing=float(spacing), prestretch=float(prestretch), bond_class=classes, name=name)
    if rung_prestretch != 1:
        network = relax(network)
    if bending > 0:
        network = with_bending(network, bending, ring_radius)
    return network


def with_bending(network: SpringNetwork, bending: float, ring_radius: float = 0.0) -> SpringNetwork:
    """``network`` with the three-body terms of springs of flexural rigidity ``bending`` between rings.

    Parameters
    ----------
    network : SpringNetwork
        Its bending terms, if any, are replaced.
    bending : float
        Flexural rigidity ``B`` of every spring, units of ``k l^3`` (``l`` = ``network.spacing``).
    ring_radius : float
        Ring radius in units of ``network.spacing``; anchors have none.

    Returns
    -------
    SpringNetwork
        With ``angles``, ``angle_stiffness`` and ``angle_class`` from
        :func:`hexbug_tracking.bending.bending_terms` (end stiffness ``6 B l^2 / l_f^3`` per spring).

    Examples
    --------
    >>> net = with_bending(Ladder(1, 3), 0.01)
    >>> len(net.angles), sorted(set(net.angle_class))
    (5, ['row clamp', 'row-row 180'])
    """
    s = network.spacing
    lengths = network.bond_lengths
    free_ends = np.sum(network.bonds < network.n_nodes, axis=1)
    free = lengths - free_ends * ring_radius * s
    if np.any(free <= 0):
        raise ParameterError(f"ring_radius = {ring_radius} leaves no free spring between two rings (the shortest "
                             f"bond is {lengths.min() / s:.3g} spacings long)")
    kappa = end_stiffness(lengths, free, bending * s ** 3) * network.stiffness
    points = np.vstack([network.positions, network.anchors])
    terms, c, classes = bending_terms(points, network.bonds, network.n_nodes, kappa, network.bond_class)
    name = network.ideal().name + " with bending"
    return network.replace(angles=terms, angle_stiffness=c, angle_class=tuple(classes), name=name)


def relax(network: SpringNetwork, *, tol: float = 1e-12, max_iter: int = 50) -> SpringNetwork:
    """The network at the mechanical equilibrium of its (geometric) springs, anchors held: Newton's method.

    The reference positions of a :class:`SpringNetwork` must be an equilibrium (the dynamical matrix
    is the Hessian there). Starting from the given positions, ``x <- x + M(x)^-1 F(x)`` with ``F`` the
    net spring force and ``M`` the Hessian of the spring energy (the dynamical-matrix formula holds
    at any configuration), until ``|F| < tol`` times the largest bond tension.

    Raises
    ------
    LatticeError
        No equilibrium nearby (the network collapses, or the iteration does not converge).

    Examples
    --------
    >>> net = Ladder(2, 4, rung_prestretch=1.2)   # stretched rungs pull the two rows together
    >>> gap = net.positions[4:, 1] - net.positions[:4, 1]
    >>> bool(gap.max() < 1.0), float(abs(net.residual_forces()).max()) < 1e-10
    (True, True)
    """
    net = network.ideal()
    scale = max(float(np.max(np.abs(net.stiffness * (net.bond_lengths - net.rest_lengths)))), 1e-300)
    for _ in range(max_iter):
        force = net.residual_forces()
        if np.abs(force).max() <= tol * scale:
            break
        try:
            step = spsolve(dynamical_matrix(net).tocsc(), force.ravel()).reshape(-1, 2)
        except (RuntimeError, ValueError):
            step = np.full_like(force, np.nan)
        if not np.all(np.isfinite(step)):
            raise LatticeError(f"{network.name or 'the network'}: no mechanical equilibrium near the given positions "
                               "(the Hessian is singular: a floppy or collapsing network)")
        net = net.replace(positions=net.positions + step)
    else:
        raise LatticeError(f"{network.name or 'the network'}: the relaxation to mechanical equilibrium did not converge "
                           f"in {max_iter} Newton steps")
    return network.replace(positions=net.positions)


def dynamical_matrix(network: SpringNetwork) -> sp.csr_matrix:
    """Dynamical matrix of the prestressed network, (2N, 2N) sparse, units of k.

    Each bond contributes ``k [e e^T + (1 - l0/l)(I - e e^T)]``: its stiffness along the bond
    direction ``e`` and its tension ``k (l - l0)`` divided by its length across it. Each bending term
    contributes ``c g g^T``, ``g`` the gradient of its angle (:func:`hexbug_tracking.bending.bending_gradients`).

    Returns
    -------
    scipy.sparse.csr_matrix
        Symmetric positive semi-definite for a stretched network; index ``2 i`` is ``x`` of node
        ``i`` and ``2 i + 1`` its ``y``.

    Examples
    --------
    >>> m = dynamical_matrix(Ladder(2, 12))
    >>> m.shape, bool(abs(m - m.T).max() == 0)
    ((48, 48), True)
    """
    n = network.n_nodes
    e = network.bond_directions
    tension_ratio = 1.0 - network.rest_lengths / network.bond_lengths
    eye = np.eye(2)
    outer = e[:, :, None] * e[:, None, :]
    blocks = network.stiffness[:, None, None] * (outer + tension_ratio[:, None, None] * (eye - outer))
    rows, cols, vals = [], [], []
    ab = np.arange(2)
    for (i, j), k_b in zip(network.bonds, blocks):
        for p, q, sign in ((i, i, 1.0), (j, j, 1.0), (i, j, -1.0), (j, i, -1.0)):
            if p < n and q < n:
                rows.append((2 * p + ab)[:, None].repeat(2, 1).ravel())
                cols.append((2 * q + ab)[None, :].repeat(2, 0).ravel())
                vals.append(sign * k_b.ravel())
    if network.has_bending:
        r, c, v = _bending_entries(network, network.angle_stiffness)
        rows.append(r), cols.append(c), vals.append(v)
    matrix = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                           shape=(2 * n, 2 * n)).tocsr()
    matrix.sum_duplicates()
    matrix.eliminate_zeros()
    return matrix


def _bending_entries(network: SpringNetwork, weights: np.ndarray):
    """COO entries (rows, cols, values) of ``sum_t w_t g_t g_t^T`` over the network's bending terms."""
    points = np.vstack([network.positions, network.anchors])
    idx, g = bending_gradients(points, network.angles, network.n_nodes)
    a, b = np.meshgrid(np.arange(6), np.arange(6), indexing="ij")
    r, c = idx[:, a.ravel()], idx[:, b.ravel()]
    v = np.asarray(weights, float)[:, None] * g[:, a.ravel()] * g[:, b.ravel()]
    keep = (r >= 0) & (c >= 0)
    return r[keep], c[keep], v[keep]


def dynamical_matrix_terms(network: SpringNetwork) -> list[tuple[str, sp.csr_matrix, float]]:
    """The dynamical matrix split by class: ``dynamical_matrix(network) = sum coefficient * matrix``.

    Per bond class ``c``: ``"c stiffness"``, the sum over its bonds of ``(k_b / k_c) e e^T`` with
    coefficient ``k_c`` (the class's mean spring constant, units of k), and ``"c tension"``, the sum
    of ``(t_b / t_c) (I - e e^T)`` with ``t_b = k_b (1 - l0_b / l_b)`` and coefficient ``t_c`` (its mean;
    unit weights and coefficient 0 for a class at rest). Per bending class: ``"<class>"``, the sum of
    ``(c_t / c_cls) g g^T`` with coefficient ``c_cls`` (mean bending stiffness). These are the
    structure's linear-response parameters that :mod:`modelfit.fit.structure` fits.

    Returns
    -------
    list of (name, (2N, 2N) csr_matrix, float)

    Examples
    --------
    >>> terms = dynamical_matrix_terms(Ladder(2, 12))
    >>> [(name, round(c, 4)) for name, _, c in terms]
    [('row stiffness', 1.0), ('row tension', 0.2188), ('rung stiffness', 1.0), ('rung tension', 0.0)]
    >>> total = sum(c * m for _, m, c in terms)
    >>> bool(abs(total - dynamical_matrix(Ladder(2, 12))).max() < 1e-12)
    True
    """
    n = network.n_nodes
    e = network.bond_directions
    outer = e[:, :, None] * e[:, None, :]
    across = np.eye(2) - outer
    tension = network.stiffness * (1.0 - network.rest_lengths / network.bond_lengths)
    out = []

    def assemble(blocks, members):
        rows, cols, vals = [], [], []
        ab = np.arange(2)
        for (i, j), k_b in zip(network.bonds[members], blocks):
            for p, q, sign in ((i, i, 1.0), (j, j, 1.0), (i, j, -1.0), (j, i, -1.0)):
                if p < n and q < n:
                    rows.append((2 * p + ab)[:, None].repeat(2, 1).ravel())
                    cols.append((2 * q + ab)[None, :].repeat(2, 0).ravel())
                    vals.append(sign * k_b.ravel())
        return _csr(rows, cols, vals, n)

    classes = np.array(network.bond_class)
    for name in dict.fromkeys(network.bond_class):
        members = np.flatnonzero(classes == name)
        k_c = float(np.mean(network.stiffness[members]))
        t_c = float(np.mean(tension[members]))
        at_rest = abs(t_c) <= 1e-12 * k_c
        w_t = network.stiffness[members] / k_c if at_rest else tension[members] / t_c
        out.append((f"{name} stiffness", assemble((network.stiffness[members] / k_c)[:, None, None] * outer[members],
                                                  members), k_c))
        out.append((f"{name} tension", assemble(w_t[:, None, None] * across[members], members),
                    0.0 if at_rest else t_c))
    angle_classes = np.array(network.angle_class)
    for name in dict.fromkeys(network.angle_class):
        members = np.flatnonzero(angle_classes == name)
        c_cls = float(np.mean(network.angle_stiffness[members]))
        weights = np.zeros(len(network.angles))
        weights[members] = network.angle_stiffness[members] / c_cls if c_cls > 0 else 1.0
        r, c, v = _bending_entries(network, weights)
        out.append((name, _csr([r], [c], [v], n), c_cls))
    return out


def _csr(rows, cols, vals, n) -> sp.csr_matrix:
    if not rows:
        return sp.csr_matrix((2 * n, 2 * n))
    matrix = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                           shape=(2 * n, 2 * n)).tocsr()
    matrix.sum_duplicates()
    return matrix


@dataclass(frozen=True, eq=False)
class NormalModes:
    """Normal modes of a spring network, ascending ``omega^2``.

    Attributes
    ----------
    omega2 : (K,) float array
        Eigenvalues of the dynamical matrix, units of k (``omega^2`` in units of k/gamma).
    vectors : (2N, K) float array
        Unit eigenvectors ``phi_k`` (columns), node-by-node layout, deterministic sign, an
        orthonormal and reproducible basis inside degenerate levels.
    kind : (K,) str array
        For a W x L lattice (a long axis, ``x``): ``"transverse"`` when most of the weight lies across
        it (``y``), else ``"longitudinal"``. For a network without one (``shape`` None: a triangular
        patch, a network file without ``shape``): the dominant direction, ``"y"`` or ``"x"``.
    harmonic : (K,) int array
        For a W x L lattice, the number m of half-waves along the length (1..L); 0 otherwise.
    branch : (K,) int array
        For a W x L lattice, the number p of nodes of the profile across the width (0 = all rows
        in phase); 0 otherwise.
    n_zero_modes : int
        Number of modes with ``omega^2 < ZERO_MODE_TOL`` (floppy modes).

    Examples
    --------
    >>> modes = normal_modes(Ladder(2, 12))
    >>> len(modes), str(modes.kind[0]), int(modes.harmonic[0]), int(modes.branch[0])
    (48, 'transverse', 1, 0)
    """

    omega2: np.ndarray
    vectors: np.ndarray
    kind: np.ndarray
    harmonic: np.ndarray
    branch: np.ndarray
    n_zero_modes: int

    @property
    def is_floppy(self) -> bool:
        """True when the network has zero-frequency modes (no restoring force along them)."""
        return self.n_zero_modes > 0

    def __len__(self) -> int:
        return len(self.omega2)

    def table(self):
        """The mode table as a DataFrame with columns index, omega2, kind, harmonic, branch."""
        import pandas as pd

        return pd.DataFrame({"index": np.arange(1, len(self) + 1), "omega2": self.omega2, "kind": self.kind,
                             "harmonic": self.harmonic, "branch": self.branch})


def _fix_sign(vectors: np.ndarray) -> np.ndarray:
    """Make the first component whose size is at least half the largest one positive."""
    size = np.abs(vectors)
    first = np.argmax(size >= 0.5 * size.max(axis=0, initial=0.0), axis=0)
    flip = vectors[first, np.arange(vectors.shape[1])] < 0
    return np.where(flip, -vectors, vectors)


def _canonical_basis(block: np.ndarray) -> np.ndarray:
    """A reproducible orthonormal basis of the span of ``block`` (n, d), independent of the input basis.

    Greedy pivoting on the (unique) projector ``P = Q Q^T`` onto the span: at each step take the
    coordinate axis (in index order, ties broken by the first) whose projection ``P e_j`` is largest,
    normalize it, and deflate ``P`` by it. ``P`` is never formed: ``|P e_j|`` is the norm of row ``j``
    of ``Q`` (``P^2 = P``), ``P e_j = Q q_j``, and deflating ``P`` by ``v = Q q_j / |q_j|`` is
    ``Q <- Q - v q_j^T / |q_j|``, so each step costs O(n d) instead of O(n^2).
    """
    q, _ = np.linalg.qr(block)
    basis = np.empty_like(q)
    for m in range(q.shape[1]):
        norms = np.sqrt(np.einsum("ij,ij->i", q, q))
        j = int(np.argmax(norms >= norms.max() * (1 - 1e-9)))
        row = q[j] / norms[j]
        v = q @ row
        basis[:, m] = v
        q = q - np.outer(v, row)
    return basis


def _levels(omega2: np.ndarray, scale: float) -> np.ndarray:
    """Start index of each degenerate level of an ascending spectrum, and ``len(omega2)`` last."""
    gaps = np.flatnonzero(np.diff(omega2) > DEGENERACY_RTOL * scale) + 1
    return np.r_[0, gaps, len(omega2)]


def _spectrum_scale(omega2: np.ndarray) -> float:
    return max(1.0, float(np.max(np.abs(omega2)))) if len(omega2) else 1.0


def _canonicalize_degenerate(omega2: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    out = vectors.copy()
    bounds = _levels(omega2, _spectrum_scale(omega2))
    for start, stop in zip(bounds[:-1], bounds[1:]):
        if stop - start > 1:
            out[:, start:stop] = _canonical_basis(out[:, start:stop])
    return out


def _whole_levels(omega2: np.ndarray, k: int, scale: float) -> int:
    """How many of the ascending ``omega2`` the lowest ``k`` modes fill, completed to whole levels."""
    bounds = _levels(omega2, scale)
    return int(bounds[np.searchsorted(bounds, k)])


#: Residual ``|M x - omega^2 x|`` below which the block solver's modes count as converged, relative to
#: the largest diagonal entry of ``M``.
SPARSE_RTOL = 1e-12
_SPARSE_MAX_ITER = 400


def _shifted_solver(matrix: sp.csr_matrix, sigma: float):
    """``X -> (M - sigma I)^-1 X``: banded Cholesky after a reverse Cuthill-McKee ordering.

    Raises LatticeError when ``M - sigma I`` is not positive definite (``M`` has eigenvalues below
    ``sigma``: a compressed, unstable network).
    """
    import scipy.linalg as sla
    from scipy.sparse.csgraph import reverse_cuthill_mckee

    n = matrix.shape[0]
    perm = reverse_cuthill_mckee(matrix.tocsr(), symmetric_mode=True)
    shifted = (matrix.tocsr()[perm][:, perm] - sigma * sp.identity(n, format="csr")).tocoo()
    lower = shifted.row >= shifted.col
    width = int(np.max(shifted.row[lower] - shifted.col[lower]))
    band = np.zeros((width + 1, n))
    band[shifted.row[lower] - shifted.col[lower], shifted.col[lower]] = shifted.data[lower]
    try:
        factor = sla.cholesky_banded(band, lower=True, check_finite=False)
    except np.linalg.LinAlgError:
        raise LatticeError("the dynamical matrix has negative eigenvalues (a compressed, unstable network): "
                           "use method='dense' for its lowest modes") from None
    inverse = np.argsort(perm)

    def solve(x):
        return sla.cho_solve_banded((factor, True), x[perm], check_finite=False)[inverse]

    return solve


def _lowest_sparse(matrix: sp.csr_matrix, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The lowest ``k`` eigenpairs of the PSD ``M``, completed to whole degenerate levels.

    Block shift-invert subspace iteration with Rayleigh-Ritz: ``Y = (M - sigma I)^-1 X`` for a block
    ``X`` of ``p > k`` vectors, then the Ritz pairs of ``M`` on ``span(Y)``, until the residuals of
    every wanted mode and of the first mode above them are below ``SPARSE_RTOL``. A block solver
    converges on a degenerate level as a whole (each mode at the rate
    ``(omega_i^2 - sigma) / (omega_{p+1}^2 - sigma)``), where single-vector Lanczos (ARPACK) finds the
    copies of a level one by one, or misses some. The block grows when the level of mode ``k`` reaches
    its edge. The start block is drawn from a fixed seed, so runs are reproducible; the canonical
    basis of each level makes the result independent of it anyway.
    """
    import scipy.linalg as sla

    n = matrix.shape[0]
    scale = max(float(np.max(np.abs(matrix.diagonal()))), np.finfo(float).tiny)
    sigma = -1e-6 * scale  # just below the spectrum of a PSD M: zero modes included, fastest rates
    solve = _shifted_solver(matrix, sigma)
    p = min(n, 2 * k + 16)
    x = np.random.default_rng(0).standard_normal((n, p))
    theta = None
    for iteration in range(_SPARSE_MAX_ITER):
        y = solve(x)
        if theta is None:  # the first block is far from orthonormal: QR, then an ordinary Rayleigh-Ritz
            y, _ = np.linalg.qr(y)
            theta, w = np.linalg.eigh(y.T @ (matrix @ y))
        else:  # columns scaled by omega^2 - sigma: y is close to orthonormal, the Gram matrix well conditioned
            y *= theta - sigma
            theta, w = sla.eigh(y.T @ (matrix @ y), y.T @ y)
        x = y @ w
        stop = _whole_levels(theta, k, _spectrum_scale(theta))
        residual = np.linalg.norm(matrix @ x[:, :stop + 1] - x[:, :stop + 1] * theta[:stop + 1], axis=0)
        if (stop < p or p == n) and residual.max() <= SPARSE_RTOL * scale:
            return theta[:stop], x[:, :stop]
        if p < n and (stop + 1 >= p or iteration % 100 == 99):  # the block is too small: grow it
            extra = np.random.default_rng(p).standard_normal((n, min(n, 2 * p) - p))
            x, theta, p = np.hstack([x, extra]), None, min(n, 2 * p)
    raise LatticeError(f"the block eigensolver did not converge in {_SPARSE_MAX_ITER} iterations; "
                       "use method='dense'")


def _label(network: SpringNetwork, vectors: np.ndarray):
    weight_y = np.sum(vectors[1::2] ** 2, axis=0)
    if network.shape is not None:  # a lattice with a long axis (x): across it, along it
        kind = np.where(weight_y > 0.5, "transverse", "longitudinal")
    else:  # no long axis: the dominant direction of the network's frame
        kind = np.where(weight_y > 0.5, "y", "x")
    n_modes = vectors.shape[1]
    harmonic = np.zeros(n_modes, dtype=int)
    branch = np.zeros(n_modes, dtype=int)
    if network.shape is not None:
        width, length = network.shape
        cols = np.arange(length)
        rows = np.arange(width)
        along = np.sin(np.pi * np.outer(np.arange(1, length + 1), cols + 1) / (length + 1))  # (m, col)
        across = np.cos(np.pi * np.outer(np.arange(width), rows + 0.5) / width)  # (p, row)
        for k in range(n_modes):
            comp = 1 if kind[k] == "transverse" else 0
            field_ = vectors[comp::2, k].reshape(width, length)
            harmonic[k] = 1 + int(np.argmax(np.sum((field_ @ along.T) ** 2, axis=0)))
            branch[k] = int(np.argmax(np.sum((across @ field_) ** 2, axis=1)))
    return kind, harmonic, branch


def normal_modes(network: SpringNetwork, k: int | None = None, *, method: str = "auto") -> NormalModes:
    """Normal modes of the prestressed network, ascending ``omega^2``.

    Parameters
    ----------
    network : SpringNetwork
    k : int, optional
        Number of lowest modes wanted (default: all 2N), completed to whole degenerate levels: when
        mode ``k`` lies inside a level, the result holds the whole level (``len(result) >= k``), so
        that its canonical basis is defined.
    method : {"auto", "dense", "sparse"}
        ``auto`` uses a dense symmetric eigensolver for all modes or small networks and a block
        shift-invert solver (subspace iteration on a banded Cholesky factor, see
        :func:`_lowest_sparse`) for the lowest ``k`` of a large one. The sparse solver needs a
        positive semi-definite matrix (a stretched or unstretched network, not a compressed one).

    Returns
    -------
    NormalModes
        Warns with :class:`FloppyModeWarning` when there are zero modes (``result.is_floppy``).

    Examples
    --------
    >>> modes = normal_modes(Ladder(2, 12))
    >>> round(float(modes.omega2[0]), 6), str(modes.kind[0])
    (0.012713, 'transverse')
    """
    matrix = dynamical_matrix(network)
    n_dof = matrix.shape[0]
    k = n_dof if k is None else int(k)
    if not 1 <= k <= n_dof:
        raise ParameterError(f"k must be between 1 and 2N = {n_dof}, got {k}")
    if method not in ("auto", "dense", "sparse"):
        raise ParameterError(f"method must be 'auto', 'dense' or 'sparse', got {method!r}")
    use_sparse = method == "sparse" or (method == "auto" and n_dof > DENSE_MAX_DOF and k < n_dof // 4)
    if use_sparse:
        if k >= n_dof - 1:
            raise ParameterError(f"the sparse solver needs k < 2N - 1 = {n_dof - 1}; use method='dense'")
        omega2, vectors = _lowest_sparse(matrix, k)
    else:
        omega2, vectors = np.linalg.eigh(matrix.toarray())
    order = np.argsort(omega2, kind="stable")
    omega2, vectors = omega2[order], vectors[:, order]
    omega2 = np.where(np.abs(omega2) < ZERO_MODE_TOL, 0.0, omega2)
    vectors = _fix_sign(_canonicalize_degenerate(omega2, vectors))
    stop = _whole_levels(omega2, k, _spectrum_scale(omega2))
    omega2, vectors = omega2[:stop], np.ascontiguousarray(vectors[:, :stop])
    n_zero = int(np.sum(omega2 < ZERO_MODE_TOL))
    if n_zero:
        warnings.warn(f"the network has {n_zero} zero (floppy) modes: there is no restoring force along them "
                      "(for a ladder, use prestretch > 1)", FloppyModeWarning, stacklevel=2)
    kind, harmonic, branch = _label(network, vectors)
    for arr in (omega2, vectors, kind, harmonic, branch):
        arr.setflags(write=False)
    return NormalModes(omega2=omega2, vectors=vectors, kind=kind, harmonic=harmonic, branch=branch,
                       n_zero_modes=n_zero)


def ladder_mode_closed_form(width: int, length: int, prestretch: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact spectrum of the ideal stretched ladder of :func:`Ladder` (unit stiffnesses).

    Transverse modes: ``4 (1 - 1/alpha) sin^2(pi m / (2 (L + 1))) + 4 sin^2(pi p / (2 W))``
    (m = 1..L half-waves along the length, p = 0..W-1 across the width; p = 0 is the in-phase
    branch). Longitudinal modes: ``4 sin^2(pi m / (2 (L + 1)))``, each W-fold degenerate (the
    unstretched rungs give no longitudinal coupling between rows).

    Returns
    -------
    transverse, longitudinal : (W*L,) float arrays, sorted ascending
    """
    m = np.arange(1, length + 1)
    p = np.arange(width)
    along = 4 * np.sin(np.pi * m / (2 * (length + 1))) ** 2
    across = 4 * np.sin(np.pi * p / (2 * width)) ** 2
    transverse = (1 - 1 / prestretch) * along[None, :] + across[:, None]
    longitudinal = np.repeat(along[None, :], width, axis=0)
    return np.sort(transverse.ravel()), np.sort(longitudinal.ravel())
