"""Bending and shear of real springs between finite rings: three-body terms of the node positions.

The idealized network of the paper has point nodes and central-force springs: its transverse
stiffness does not depend on the ladder's width W. In the experiment the coil springs are clamped
into 3D-printed rings of finite size, and the springs resist bending and shear; the paper says this
is what makes the transverse stiffness depend on W (text after ``fig:simulation_noise``). A node's
state stays its 2D position: bending enters the dynamical matrix as three-body terms of the
positions (this module), not as rotational degrees of freedom.

**The model, and why.** A coil spring under a small deflection is a slender elastic beam with a
flexural rigidity ``B`` (its shear compliance, large for a coil spring (Haringx 1949), folded into an
effective ``B``). Each spring is clamped at both ends into a rigid ring of radius ``R``, so only its
free length ``l_f = l - R_i - R_j`` bends, and the ring rotates as a whole. The exact beam-element
frame (each ring with a rotation ``psi``) would make rotations degrees of freedom; eliminating them
exactly couples every ring to every other (the inverse of the rotational stiffness is dense), which
neither keeps a node's state its 2D position nor a local, sparse dynamical matrix. What is kept is
the ring-by-ring elimination:

* A spring clamped into a ring resists a rotation ``alpha = psi - dphi`` of the ring relative to the
  spring's chord (``dphi`` the change of the direction of the bond from ring centre to ring centre)
  with an end stiffness ``kappa``. For a spring between two rings both ends turn the same way
  relative to the chord when the rings keep their orientation (an S-shaped, shear-like bend): the
  beam's energy is then ``6 B l^2 / l_f^3 alpha^2``, i.e. ``kappa = 6 B l^2 / l_f^3`` per end. The finite
  ring size enters through ``(l / l_f)^3``: the rings' rigid arms turn a small chord rotation into a
  large bend of the short free part (for the experiment's rings, ``2 R / l ~ 0.66``, a factor ~ 25).
* The ring's rotation has no drive of its own and relaxes: minimizing ``sum_b kappa_b (psi - dphi_b)^2 / 2``
  over ``psi`` at each ring gives ``(1/2) sum_{a < b} (kappa_a kappa_b / sum kappa) (dphi_a - dphi_b)^2``:
  an angular spring on every pair of bonds meeting at the ring, the change of the angle between
  them, a three-body term ``(i, j, k)`` (angle at ring ``j`` between its bonds to ``i`` and ``k``).
* A clamped anchor (the end bar) does not rotate: the term of its bond is
  ``(1/2) kappa dphi^2``, the direction of the bond itself (a two-body term, written ``(i, j, -1)``).

Why angular springs rather than beam elements: angular springs between the bonds of a node are the
beam elements with each ring's rotation eliminated on its own; the exact elimination couples the
rotations of neighbouring rings through the springs' carry-over stiffness (``2 B / l_f`` against
``4 B / l_f`` for an Euler-Bernoulli beam, and ``(2 - Phi) / (4 + Phi)`` of it for a shear-flexible
Timoshenko beam: small for a coil spring, ``Phi`` of order 1 or more). Against the exact beam frame
with rings (``R = 0.33 l``, ``B = 0.003 k l^3``, L = 12; ``tests/test_networks.py``), the lowest
eigenvalue of this model is within 7 % for W = 2..6 (0.0172, 0.0196, 0.0216 against 0.0162, 0.0191,
0.0217 for W = 2, 3, 4; 10 % for the chain, W = 1) and grows with W as the frame's does; at
``B = 0.01 k l^3`` it is stiffer than the frame (by 25 % at W = 2, 7 % at W = 6): the three-body
model is the weak-bending end of the exact frame. With point nodes (``R = 0``) both give a nearly
W-independent transverse stiffness, as the paper says of the idealized network.

Rest angles are the reference angles (no pre-torque); the terms are linear-response only (the
geometric, ``nonlinear=True`` simulator integrates central forces and refuses bending terms).
"""

from __future__ import annotations

import numpy as np

__all__ = ["end_stiffness", "bending_terms", "bending_gradients", "CLAMP"]

#: Third index of a clamp term ``(i, j, CLAMP)``: the direction of bond ``j -> i`` against the fixed frame.
CLAMP = -1


def end_stiffness(lengths, free_lengths, bending: float):
    """End stiffness ``kappa = 6 B l^2 / l_f^3`` of springs clamped into rigid rings (see the module docstring).

    Parameters
    ----------
    lengths : (B,) float array
        Ring-centre to ring-centre length ``l`` of each bond.
    free_lengths : (B,) float array
        Length ``l_f`` of the spring between the rings (``l`` minus the rings' radii), same unit.
    bending : float
        Flexural rigidity ``B`` of the springs, in units of ``k`` times the length unit cubed.

    Returns
    -------
    (B,) float array
        Units of ``k`` times the length unit squared.

    Examples
    --------
    >>> float(end_stiffness([1.0], [1.0], 0.01)[0]), round(float(end_stiffness([1.0], [0.5], 0.01)[0]), 6)
    (0.06, 0.48)
    """
    lengths = np.asarray(lengths, dtype=float)
    free = np.asarray(free_lengths, dtype=float)
    return 6.0 * float(bending) * lengths ** 2 / free ** 3


def bending_terms(points: np.ndarray, bonds: np.ndarray, n_free: int, kappa: np.ndarray, bond_class=None):
    """The three-body terms of springs with end stiffness ``kappa`` (see the module docstring).

    Parameters
    ----------
    points : (N + A, 2) float array
        Free nodes then anchors.
    bonds : (B, 2) int array
        Indices into ``points``.
    n_free : int
        N: indices ``>= n_free`` are clamped anchors.
    kappa : (B,) float array
        End stiffness of each bond (the same at both ends), units of k times length squared.
    bond_class : (B,) sequence of str, optional
        Class of each bond; the terms' classes are built from them.

    Returns
    -------
    terms : (T, 3) int array
        ``(i, j, k)``: the angle at ``j`` between its bonds to ``i`` and ``k``; ``(i, j, -1)`` for the
        direction of the bond from anchor ``j`` to ``i``.
    stiffness : (T,) float array
        ``kappa_a kappa_b / sum_c kappa_c`` over the bonds ``c`` of ring ``j``, or ``kappa`` of a clamp.
    classes : list of str
        ``"<class a>-<class b> <angle in degrees>"`` (the classes sorted), or ``"<class> clamp"``.

    Examples
    --------
    >>> pts = np.array([[0.0, 0.0], [1.0, 0.0], [-1.0, 0.0], [2.0, 0.0]])  # two free nodes, two anchors
    >>> terms, c, cls = bending_terms(pts, np.array([[2, 0], [0, 1], [1, 3]]), 2, np.full(3, 0.06))
    >>> terms.tolist(), c.round(6).tolist(), cls
    ([[2, 0, 1], [0, 1, 3], [0, 2, -1], [1, 3, -1]], [0.03, 0.03, 0.06, 0.06], ['bond-bond 180', 'bond-bond 180', 'bond clamp', 'bond clamp'])
    """
    points = np.asarray(points, dtype=float)
    bonds = np.asarray(bonds, dtype=np.int64).reshape(-1, 2)
    kappa = np.asarray(kappa, dtype=float)
    names = ["bond"] * len(bonds) if bond_class is None else [str(c) for c in bond_class]
    at = {}
    for b, (i, j) in enumerate(bonds):
        at.setdefault(int(i), []).append((b, int(j)))
        at.setdefault(int(j), []).append((b, int(i)))
    terms, stiff, classes = [], [], []
    for j in sorted(at):
        if j >= n_free:
            continue
        ends = at[j]
        total = sum(kappa[b] for b, _ in ends)
        for x in range(len(ends)):
            for y in range(x + 1, len(ends)):
                (a, i), (b, k) = ends[x], ends[y]
                if total <= 0 or kappa[a] * kappa[b] == 0:
                    continue
                d1, d2 = points[i] - points[j], points[k] - points[j]
                angle = abs(np.degrees(np.arctan2(d1[0] * d2[1] - d1[1] * d2[0], d1 @ d2)))
                terms.append((i, j, k))
                stiff.append(kappa[a] * kappa[b] / total)
                classes.append("-".join(sorted((names[a], names[b]))) + f" {angle:.0f}")
    for j in sorted(at):
        if j < n_free:
            continue
        for b, i in at[j]:
            if i < n_free and kappa[b] > 0:
                terms.append((i, j, CLAMP))
                stiff.append(kappa[b])
                classes.append(f"{names[b]} clamp")
    return np.array(terms, dtype=np.int64).reshape(-1, 3), np.array(stiff, dtype=float), classes


def bending_gradients(points: np.ndarray, terms: np.ndarray, n_free: int):
    """Gradients of the angles of ``terms`` with respect to the free nodes' displacements.

    Parameters
    ----------
    points : (N + A, 2) float array
    terms : (T, 3) int array
        As :func:`bending_terms` returns them.
    n_free : int

    Returns
    -------
    rows : (T, 6) int array
        State-vector indices (``2 i``, ``2 i + 1`` of the three nodes; -1 for an anchor or a clamp).
    values : (T, 6) float array
        ``d angle / d u`` at those indices (radians per unit length).

    Examples
    --------
    >>> pts = np.array([[0.0, 0.0], [1.0, 0.0], [-1.0, 0.0]])
    >>> rows, g = bending_gradients(pts, np.array([[2, 0, 1]]), 2)
    >>> rows.tolist(), (g.round(12) + 0.0).tolist()  # only y moves change the straight angle
    ([[-1, -1, 0, 1, 2, 3]], [[0.0, 0.0, 0.0, -2.0, 0.0, 1.0]])
    """
    points = np.asarray(points, dtype=float)
    terms = np.asarray(terms, dtype=np.int64).reshape(-1, 3)
    i, j, k = terms[:, 0], terms[:, 1], terms[:, 2]

    def direction_gradient(o):  # d(direction of bond j -> o) / d x_o  (minus that for x_j)
        d = points[o] - points[j]
        length2 = np.einsum("ij,ij->i", d, d)
        return np.column_stack([-d[:, 1], d[:, 0]]) / length2[:, None]

    g_i = direction_gradient(i)
    clamp = k == CLAMP
    g_k = np.where(clamp[:, None], 0.0, direction_gradient(np.where(clamp, i, k)))
    # angle = direction(j -> k) - direction(j -> i); a clamp: the direction of j -> i itself
    gi = np.where(clamp[:, None], g_i, -g_i)
    gk = g_k
    gj = -(gi + gk)
    rows = np.full((len(terms), 6), -1, dtype=np.int64)
    values = np.column_stack([gi, gj, gk])
    for slot, node in enumerate((i, j, k)):
        free = (node >= 0) & (node < n_free) & ~((slot == 2) & clamp)
        rows[free, 2 * slot] = 2 * node[free]
        rows[free, 2 * slot + 1] = 2 * node[free] + 1
    values = np.where(rows >= 0, values, 0.0)
    return rows, values
