"""Builders of spring networks beyond the W x L ladder, and every builder by name.

:func:`~hexbug_tracking.lattice.Ladder` (in :mod:`hexbug_tracking.lattice`) is the ladder of the
paper; here are the triangular lattice (the hexagonal patch of the same authors' 2022 work on
selective and collective actuation) and the chain, and :func:`build_network`, which builds any of
them from a name and keyword parameters (what a network file's ``builder`` and a scene's
``[structure]`` table say). Each builder takes ``bending`` and ``ring_radius`` for the bending and
shear of real springs between finite rings (:mod:`hexbug_tracking.bending`).
"""

from __future__ import annotations

import inspect

import numpy as np

from .errors import ParameterError
from .lattice import DEFAULT_PRESTRETCH, Ladder, SpringNetwork, with_bending

__all__ = ["TriangularLattice", "Chain", "BUILDERS", "build_network"]


def TriangularLattice(side: int = 3, prestretch: float = DEFAULT_PRESTRETCH, *, spacing: float = 1.0,
                      stiffness: float = 1.0, bending: float = 0.0, ring_radius: float = 0.0) -> SpringNetwork:
    """A hexagonal patch of the triangular lattice, its rim clamped.

    The free nodes are the sites of a regular hexagon with ``side`` nodes on each edge
    (``3 side (side - 1) + 1`` of them: 19 for ``side = 3``), each joined to its six nearest
    neighbours; the next ring of sites (``6 side`` of them) are clamped anchors. Every spring has
    rest length ``spacing / prestretch``: stretched, so that the patch is stable. This reads the
    hexagonal lattices of Baconnier et al. (2022) as a patch held by a rigid frame around it.

    The network has no long axis: its ``x`` axis (the direction of the lattice rows) is what the
    lattice frame calls ``e_par`` and ``M_par`` projects on, ``e_perp`` is the in-plane normal;
    the patch is isotropic, so ``M_par`` and ``M_perp`` are equivalent. Modes are labelled by their
    dominant direction (``"x"`` or ``"y"``).

    Parameters
    ----------
    side : int
        Nodes on each edge of the hexagon (>= 2).
    prestretch : float
        ``l_eq / l0 > 1`` of every spring.
    spacing, stiffness : float
        Lattice spacing and spring constant (units of k).
    bending, ring_radius : float
        As for :func:`~hexbug_tracking.lattice.Ladder` (flexural rigidity in ``k l_eq^3``, ring
        radius in ``l_eq``).

    Returns
    -------
    SpringNetwork
        Nodes ordered by rows (top to bottom, ``y`` increasing) and along each row (left to right);
        ``shape`` is None; bond class ``"bond"``.

    Examples
    --------
    >>> from hexbug_tracking.lattice import normal_modes
    >>> patch = TriangularLattice(3)
    >>> patch.n_nodes, len(patch.anchors), len(patch.bonds)
    (19, 18, 72)
    >>> str(normal_modes(patch).kind[0])
    'x'
    """
    side = int(side)
    if side < 2:
        raise ParameterError(f"a triangular patch needs side >= 2 nodes per edge, got {side}")
    if not (np.isfinite(prestretch) and prestretch > 1):
        raise ParameterError(f"prestretch must be > 1 (a patch at rest is floppy), got {prestretch}")
    if spacing <= 0 or stiffness <= 0:
        raise ParameterError("spacing and stiffness must be positive")

    def sites(radius):  # axial coordinates (q, r) with hexagonal distance <= radius, by rows then q
        return [(q, r) for r in range(-radius, radius + 1) for q in range(-radius, radius + 1)
                if abs(q + r) <= radius]

    free = sites(side - 1)
    rim = [s for s in sites(side) if max(abs(s[0]), abs(s[1]), abs(s[0] + s[1])) == side]
    index = {s: i for i, s in enumerate(free + rim)}
    n = len(free)

    def xy(q, r):
        return spacing * (q + 0.5 * r), spacing * (np.sqrt(3.0) / 2.0) * r

    bonds = []
    for (q, r), i in index.items():
        for dq, dr in ((1, 0), (0, 1), (-1, 1)):
            j = index.get((q + dq, r + dr))
            if j is not None and min(i, j) < n:
                bonds.append((i, j))
    points = np.array([xy(q, r) for q, r in free + rim])
    network = SpringNetwork(positions=points[:n], anchors=points[n:], bonds=np.array(bonds),
                            rest_lengths=np.full(len(bonds), spacing / prestretch),
                            stiffness=np.full(len(bonds), float(stiffness)), spacing=float(spacing),
                            prestretch=float(prestretch), name=f"triangular patch of {n} nodes (side {side})")
    return with_bending(network, bending, ring_radius) if bending > 0 else network


def Chain(length: int, prestretch: float = DEFAULT_PRESTRETCH, *, spacing: float = 1.0, stiffness: float = 1.0,
          bending: float = 0.0, ring_radius: float = 0.0) -> SpringNetwork:
    """A chain of ``length`` nodes clamped at both ends: the W = 1 ladder.

    Examples
    --------
    >>> chain = Chain(5)
    >>> chain.n_nodes, chain.shape, chain.name
    (5, (1, 5), 'chain of 5 nodes')
    """
    net = Ladder(1, length, prestretch, spacing=spacing, stiffness=stiffness, bending=bending,
                 ring_radius=ring_radius)
    return net.replace(name=f"chain of {int(length)} nodes" + (" with bending" if bending > 0 else ""))


#: Builder name -> function; :func:`build_network` takes the function's keyword parameters.
BUILDERS = {"ladder": Ladder, "triangular": TriangularLattice, "chain": Chain}


def build_network(builder: str, **params) -> SpringNetwork:
    """The network of a builder named ``builder`` with its parameters (what a network file's or a
    scene's ``builder`` says).

    Raises
    ------
    ParameterError
        An unknown builder or parameter (the message lists what is allowed), or a value the
        builder refuses.

    Examples
    --------
    >>> build_network("ladder", width=3, length=12).name
    'ladder 3 x 12'
    >>> build_network("ladder", width=3, lenght=12)
    Traceback (most recent call last):
    ...
    hexbug_tracking.errors.ParameterError: builder 'ladder' has no parameter 'lenght'; its parameters: width, length, prestretch, spacing, stiffness, rung_stiffness, rung_prestretch, bending, ring_radius
    """
    if builder not in BUILDERS:
        raise ParameterError(f"unknown network builder {builder!r}; use one of {', '.join(BUILDERS)}")
    function = BUILDERS[builder]
    allowed = list(inspect.signature(function).parameters)
    for key in params:
        if key not in allowed:
            raise ParameterError(f"builder {builder!r} has no parameter {key!r}; its parameters: {', '.join(allowed)}")
    try:
        return function(**params)
    except TypeError as exc:  # a required parameter is missing
        raise ParameterError(f"builder {builder!r}: {exc}") from None
