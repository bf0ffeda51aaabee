"""Network files: any spring network, in TOML or JSON, validated with one-line errors naming the bad entry.

A network file takes one of two forms. **A builder** and its parameters
(:func:`hexbug_tracking.networks.build_network`)::

    builder = "ladder"        # or "triangular", "chain"
    width = 3
    length = 12
    bending = 0.01            # flexural rigidity of the springs, k l_eq^3
    ring_radius = 0.33        # ring radius, l_eq

**Or the network itself**::

    name = "my ladder"            # optional
    spacing = 1.0                 # optional: the lattice spacing (default: the median bond length)
    shape = [2, 12]               # optional: the free nodes form a W x L lattice, row-major
    nodes = [[0.0, 0.0], [1.0, 0.0], [-1.0, 0.0], [2.0, 0.0]]   # rest positions, every node
    clamped = [2, 3]              # indices into nodes of the clamped ones
    relax = false                 # true: move the free nodes to the springs' equilibrium first
    linear_response = false       # true: a measured linear response (hexbug structure), not an equilibrium

    [bonds]
    ends = [[2, 0], [0, 1], [1, 3]]   # indices into nodes
    stiffness = 1.0               # a number for every bond, or one per bond (units of k)
    prestretch = 1.28             # or rest_length = ...: l0 = |x_j - x_i| / prestretch (default 1)
    class = "row"                 # optional: a name, or one per bond

    [angles]                      # optional bending terms (hexbug_tracking.bending)
    terms = [[2, 0, 1], [0, 1, 3]]    # (i, j, k): the angle at j; (i, j, -1): bond j -> i of clamped j
    stiffness = 0.03              # units of k times the length unit squared
    class = "bending"

    [bending]                     # or: the terms of springs between rings, generated
    flexural_rigidity = 0.01      # k spacing^3
    ring_radius = 0.33            # spacing

Lengths are in any unit (the dynamical matrix is in units of k whatever it is). The rest
positions must be a mechanical equilibrium of the springs (or ``relax = true``); a network that is
not is refused, naming the node; except a measured structure (``linear_response = true``, what
``hexbug structure`` writes), whose tensions are fitted coefficients of its dynamical matrix. In memory (and in a tracks table's metadata) the network is the
plain dictionary of :func:`network_to_dict`, which :func:`network_from_dict` reads back.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from ..bending import CLAMP
from ..errors import LatticeError, ParameterError
from ..lattice import SpringNetwork, relax, with_bending
from .files import atomic_write, to_json
from .schema import Key, read_config, toml_value

__all__ = ["read_network", "write_network", "network_from_dict", "network_to_dict", "EQUILIBRIUM_RTOL"]

#: Largest net spring force on a free node at its rest position, relative to the largest bond tension.
EQUILIBRIUM_RTOL = 1e-6

_TOP = {"name": Key(str, ""), "spacing": Key(float, None, 0, None, lo_open=True), "shape": Key("pair", None),
        "nodes": None, "clamped": None, "relax": Key(bool, False), "linear_response": Key(bool, False), "prestretch": Key(float, None, 1),
        "bonds": Key("table", None), "angles": Key("table", None), "bending": Key("table", None)}
_BONDS = ("ends", "stiffness", "rest_length", "prestretch", "class")
_ANGLES = ("terms", "stiffness", "class")
_BENDING = {"flexural_rigidity": Key(float, None, 0), "ring_radius": Key(float, 0.0, 0, 0.5)}


def read_network(path: str | os.PathLike) -> SpringNetwork:
    """Read a network file (``.toml`` or ``.json``).

    Raises
    ------
    LatticeError
        The file is missing or unreadable, or an entry is wrong: one line that names the file, the
        entry and what is allowed.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "ladder.toml"
    >>> _ = path.write_text('builder = "ladder"\\nwidth = 3\\nlength = 12\\nbending = 0.01\\nring_radius = 0.33\\n')
    >>> read_network(path).name
    'ladder 3 x 12 with bending'
    """
    return network_from_dict(read_config(path, LatticeError, "network"), source=str(path))


def write_network(network: SpringNetwork, path: str | os.PathLike) -> Path:
    """Write ``network`` (its explicit form, :func:`network_to_dict`) to ``.toml`` or ``.json``, atomically.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> from hexbug_tracking.lattice import Ladder, dynamical_matrix
    >>> path = write_network(Ladder(2, 5, bending=0.01), pathlib.Path(tempfile.mkdtemp()) / "net.toml")
    >>> again = read_network(path)
    >>> bool(abs(dynamical_matrix(again) - dynamical_matrix(Ladder(2, 5, bending=0.01))).max() < 1e-12)
    True
    """
    path = Path(path)
    data = network_to_dict(network)
    if path.suffix.lower() == ".json":
        text = json.dumps(data, indent=1)
    else:
        lines = [f"# spring network: {network.name or 'unnamed'} (hexbug_tracking.io.network)"]
        tables = {k: v for k, v in data.items() if isinstance(v, dict)}
        lines += [f"{k} = {toml_value(v)}" for k, v in data.items() if not isinstance(v, dict)]
        for name, table in tables.items():
            lines.append(f"\n[{name}]")
            lines += [f"{k} = {toml_value(v)}" for k, v in table.items()]
        text = "\n".join(lines) + "\n"
    atomic_write(path, lambda tmp: Path(tmp).write_text(text))
    return path


def _compact(values):
    """One value when all are equal, else the list."""
    values = list(values)
    return values[0] if values and all(v == values[0] for v in values) else values


def network_to_dict(network: SpringNetwork) -> dict:
    """The explicit form of a network file as plain data (nodes: the free ones, then the clamped ones).

    Examples
    --------
    >>> from hexbug_tracking.lattice import Ladder
    >>> data = network_to_dict(Ladder(1, 2))
    >>> data["nodes"], data["clamped"], data["bonds"]["ends"]
    ([[0.0, 0.0], [1.0, 0.0], [-1.0, 0.0], [2.0, 0.0]], [2, 3], [[2, 0], [0, 1], [1, 3]])
    """
    n = network.n_nodes
    data = {"name": network.name, "spacing": float(network.spacing), "prestretch": float(network.prestretch)}
    if network.shape is not None:
        data["shape"] = [int(network.shape[0]), int(network.shape[1])]
    data["nodes"] = np.vstack([network.positions, network.anchors]).tolist()
    data["clamped"] = list(range(n, n + len(network.anchors)))
    data["bonds"] = {"ends": network.bonds.tolist(), "stiffness": _compact(network.stiffness.tolist()),
                     "rest_length": _compact(network.rest_lengths.tolist()), "class": _compact(network.bond_class)}
    if network.linear_response:
        data["linear_response"] = True
    if network.has_bending:
        data["angles"] = {"terms": network.angles.tolist(), "stiffness": _compact(network.angle_stiffness.tolist()),
                          "class": _compact(network.angle_class)}
    return to_json(data)


def network_from_dict(data: dict, *, source: str = "<network>") -> SpringNetwork:
    """A network from a file's plain data, either form (see the module docstring).

    Raises
    ------
    LatticeError
        One line naming ``source``, the entry and what is wrong.

    Examples
    --------
    >>> network_from_dict({"nodes": [[0, 0], [1, 0], [2, 0]], "clamped": [0, 2],
    ...                    "bonds": {"ends": [[0, 1], [1, 2]], "prestretch": 1.25}}).n_nodes
    1
    >>> network_from_dict({"nodes": [[0, 0], [1, 0]], "bonds": {"ends": [[0, 3]]}}, source="net.toml")
    Traceback (most recent call last):
    ...
    hexbug_tracking.errors.LatticeError: net.toml: bonds.ends[0] = [0, 3] names node 3, but the file has nodes 0..1
    """
    if not isinstance(data, dict):
        raise LatticeError(f"{source}: a network file is a table of keys, got {type(data).__name__}")
    if "builder" in data:
        return _from_builder(data, source)
    try:
        return _from_explicit(data, source)
    except ValueError as exc:  # a Key check: its message names the entry
        raise LatticeError(f"{source}: {exc}") from None


def _from_builder(data, source):
    from ..networks import build_network

    params = {k: v for k, v in data.items() if k != "builder"}
    try:
        return build_network(str(data["builder"]), **params)
    except (ParameterError, LatticeError) as exc:
        raise LatticeError(f"{source}: {exc}") from None


def _per_item(table, key, count, default, label, spec: Key):
    """A number (or string) for every item, or a list of ``count`` of them, each checked by ``spec``."""
    value = table.get(key, default)
    if isinstance(value, list):
        if len(value) != count:
            raise ValueError(f"{label} has {len(value)} values for {count} entries; give one value or one per entry")
        return [spec.check(v, f"{label}[{i}]") for i, v in enumerate(value)]
    return [spec.check(value, label)] * count


def _indices(value, label, width, n_nodes, allow_clamp=False):
    """An (M, width) int array of node indices from a list of lists, each entry checked."""
    if not isinstance(value, list) or not value:
        raise ValueError(f"{label} must be a non-empty list of [{', '.join('ijk'[:width])}] index lists")
    out = []
    for m, item in enumerate(value):
        ok = isinstance(item, list) and len(item) == width and all(
            isinstance(v, int) and not isinstance(v, bool) for v in item)
        if not ok:
            raise ValueError(f"{label}[{m}] must be a list of {width} node indices, got {item!r}")
        for pos, v in enumerate(item):
            if not (0 <= v < n_nodes or (allow_clamp and pos == 2 and v == CLAMP)):
                raise ValueError(f"{label}[{m}] = {item} names node {v}, but the file has nodes 0..{n_nodes - 1}")
        out.append(item)
    return np.array(out, dtype=np.int64)


def _from_explicit(data, source):
    for key in data:
        if key not in _TOP:
            raise ValueError(f"unknown key {key!r}; allowed keys: builder, {', '.join(_TOP)}")
    top = {k: (spec.check(data[k], k) if k in data else spec.default) for k, spec in _TOP.items() if spec is not None}
    nodes_raw = data.get("nodes")
    if not isinstance(nodes_raw, list) or not nodes_raw:
        raise ValueError("the network has no nodes: give nodes = [[x, y], ...] (or builder = ...)")
    points = np.array([Key("pair", None).check(v, f"nodes[{i}]") for i, v in enumerate(nodes_raw)], dtype=float)
    n_all = len(points)
    clamped = _clamped(data.get("clamped", []), n_all)
    free = np.setdiff1d(np.arange(n_all), clamped)
    if len(free) == 0:
        raise ValueError("every node is clamped: the network has no free node")
    # file index -> network index (free nodes first, in file order; then the clamped ones)
    order = np.r_[free, clamped]
    new = np.empty(n_all, dtype=np.int64)
    new[order] = np.arange(n_all)
    bonds_t = top["bonds"]
    if bonds_t is None:
        raise ValueError("the network has no [bonds] table (ends, stiffness, prestretch or rest_length, class)")
    for key in bonds_t:
        if key not in _BONDS:
            raise ValueError(f"unknown key {key!r} in [bonds]; allowed keys: {', '.join(_BONDS)}")
    ends = _indices(bonds_t.get("ends"), "bonds.ends", 2, n_all)
    n_b = len(ends)
    for m, (i, j) in enumerate(ends):
        if i == j:
            raise ValueError(f"bonds.ends[{m}] = [{i}, {j}] joins node {i} to itself")
        if i in clamped and j in clamped:
            raise ValueError(f"bonds.ends[{m}] = [{i}, {j}] joins two clamped nodes (it does nothing; drop it)")
        if not np.linalg.norm(points[j] - points[i]) > 0:
            raise ValueError(f"bonds.ends[{m}] = [{i}, {j}] joins two nodes at the same position")
    pairs = {tuple(sorted(e)) for e in ends.tolist()}
    if len(pairs) != n_b:
        raise ValueError("bonds.ends names the same pair of nodes twice")
    lengths = np.linalg.norm(points[ends[:, 1]] - points[ends[:, 0]], axis=1)
    stiff = _per_item(bonds_t, "stiffness", n_b, 1.0, "bonds.stiffness", Key(float, None, 0, lo_open=True))
    if "rest_length" in bonds_t and "prestretch" in bonds_t:
        raise ValueError("[bonds] gives both rest_length and prestretch; give one")
    if "rest_length" in bonds_t:
        rest = np.array(_per_item(bonds_t, "rest_length", n_b, None, "bonds.rest_length",
                                  Key(float, None, 0, lo_open=True)))
    else:
        rest = lengths / np.array(_per_item(bonds_t, "prestretch", n_b, 1.0, "bonds.prestretch",
                                            Key(float, None, 0, lo_open=True)))
    classes = _per_item(bonds_t, "class", n_b, "bond", "bonds.class", Key(str, None))
    spacing = top["spacing"] or float(np.median(lengths))
    shape = None
    if top["shape"] is not None:
        w, l_ = top["shape"]
        if not (float(w).is_integer() and float(l_).is_integer() and w >= 1 and l_ >= 1) or w * l_ != len(free):
            raise ValueError(f"shape = {data['shape']} must be [W, L] with W * L = {len(free)} (the free nodes)")
        shape = (int(w), int(l_))
    tension = np.array(stiff) * (lengths - rest)
    prestretch = top["prestretch"] or float(np.max(lengths / rest))
    network = SpringNetwork(positions=points[free], anchors=points[clamped], bonds=new[ends], rest_lengths=rest,
                            stiffness=np.array(stiff), shape=shape, spacing=spacing, prestretch=max(prestretch, 1.0),
                            bond_class=tuple(classes), name=top["name"], linear_response=top["linear_response"])
    if top["relax"]:
        network = relax(network)
    elif not top["linear_response"]:
        force = np.linalg.norm(network.residual_forces(), axis=1)
        worst = int(np.argmax(force))
        if force[worst] > EQUILIBRIUM_RTOL * max(np.abs(tension).max(), np.max(stiff) * spacing * 1e-12):
            raise ValueError(f"nodes[{free[worst]}] feels a net spring force of {force[worst]:.3g} (k x length) at its "
                             "rest position: the rest positions must be a mechanical equilibrium of the springs "
                             "(fix rest_length / prestretch, or set relax = true)")
    if top["angles"] is not None and top["bending"] is not None:
        raise ValueError("give either [angles] (the terms) or [bending] (generate them), not both")
    if top["bending"] is not None:
        b = {k: spec.check(top["bending"].get(k, spec.default), f"bending.{k}") for k, spec in _BENDING.items()}
        for key in top["bending"]:
            if key not in _BENDING:
                raise ValueError(f"unknown key {key!r} in [bending]; allowed keys: {', '.join(_BENDING)}")
        if b["flexural_rigidity"] is None:
            raise ValueError("[bending] needs flexural_rigidity (units of k spacing^3)")
        try:
            network = with_bending(network, b["flexural_rigidity"], b["ring_radius"])
        except ParameterError as exc:
            raise ValueError(str(exc)) from None
    if top["angles"] is not None:
        network = _with_angles(network, top["angles"], new, clamped, n_all)
    return network


def _clamped(value, n_all):
    if not isinstance(value, list):
        raise ValueError(f"clamped must be a list of node indices, got {value!r}")
    for m, v in enumerate(value):
        if not (isinstance(v, int) and not isinstance(v, bool) and 0 <= v < n_all):
            raise ValueError(f"clamped[{m}] = {v!r} is not a node index 0..{n_all - 1}")
    if len(set(value)) != len(value):
        raise ValueError("clamped names a node twice")
    return np.array(sorted(value), dtype=np.int64)


def _with_angles(network, table, new, clamped, n_all):
    for key in table:
        if key not in _ANGLES:
            raise ValueError(f"unknown key {key!r} in [angles]; allowed keys: {', '.join(_ANGLES)}")
    terms = _indices(table.get("terms"), "angles.terms", 3, n_all, allow_clamp=True)
    is_clamped = np.zeros(n_all, bool)
    is_clamped[clamped] = True
    for m, (i, j, k) in enumerate(terms):
        if k == CLAMP and not is_clamped[j]:
            raise ValueError(f"angles.terms[{m}] = [{i}, {j}, -1]: a clamp term needs a clamped vertex, node {j} is free")
        if k != CLAMP and is_clamped[j]:
            raise ValueError(f"angles.terms[{m}] = [{i}, {j}, {k}]: the vertex {j} is clamped; write its terms as "
                             "[i, j, -1]")
        if len({i, j} | ({k} if k != CLAMP else set())) < (2 if k == CLAMP else 3):
            raise ValueError(f"angles.terms[{m}] = [{i}, {j}, {k}] needs different nodes")
    stiff = _per_item(table, "stiffness", len(terms), None, "angles.stiffness", Key(float, None, 0))
    classes = _per_item(table, "class", len(terms), "bending", "angles.class", Key(str, None))
    mapped = np.where(terms == CLAMP, CLAMP, new[np.where(terms == CLAMP, 0, terms)])
    return network.replace(angles=mapped, angle_stiffness=np.array(stiff), angle_class=tuple(classes))
