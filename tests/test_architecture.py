"""The layout's import rules (docs/architecture.md), checked on the sources with ``ast``.

Every import counts, function-local ones included: no cycle between modules; ``hexbug_tracking``
never imports ``modelfit``; no library module imports a ``cli`` or ``commands`` module; inside
``modelfit``, ``model`` imports only ``hexbug_tracking``, ``fit`` and ``scenes`` may add ``model``,
``sweeps`` and ``bench`` may add ``fit`` and ``scenes``; no private name (or private module of
another subpackage) is imported across modules; no module-level ``__getattr__`` outside a package
``__init__``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("hexbug_tracking", "modelfit")
#: Inside modelfit: what each subpackage may import besides hexbug_tracking and itself.
MODELFIT_ALLOWED = {"model": set(), "fit": {"model"}, "scenes": {"model"},
                    "sweeps": {"model", "fit", "scenes"}, "bench": {"model", "fit", "scenes"}}


def _modules() -> dict[str, Path]:
    out = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


MODULES = _modules()


def _imports(name: str, path: Path):
    """(target module, imported names, line) of every import in the module, relative ones resolved."""
    is_package = path.name == "__init__.py"
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, [], node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".") if is_package else name.split(".")[:-1]
                base = base[:len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            yield target, [a.name for a in node.names], node.lineno


def _resolve(target: str, names) -> list[str]:
    """The suite's modules an import reaches: the module itself, or submodules imported by name."""
    out = []
    for name in names:
        if f"{target}.{name}" in MODULES:
            out.append(f"{target}.{name}")
    if not out or any(f"{target}.{n}" not in MODULES for n in names):
        t = target
        while t and t not in MODULES:
            t = t.rpartition(".")[0]
        if t:
            out.append(t)
    return out


def _graph() -> dict[str, set[str]]:
    graph = {m: set() for m in MODULES}
    for name, path in MODULES.items():
        for target, names, _ in _imports(name, path):
            for t in _resolve(target, names):
                # a module's own package __init__ is not an edge (Python runs it first anyway)
                if t != name and not name.startswith(t + "."):
                    graph[name].add(t)
    return graph


GRAPH = _graph()


def _subpackage(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 2 or (len(parts) == 2 and (ROOT / parts[0] / parts[1]).is_dir()) else None


def _is_interface(module: str) -> bool:
    parts = module.split(".")
    return "commands" in parts or parts[-1] == "cli"


def test_there_are_modules_to_check():
    assert len(MODULES) > 40 and sum(map(len, GRAPH.values())) > 100


def test_no_import_cycles():
    state, stack, cycles = {}, [], []

    def visit(m):
        state[m] = 1
        stack.append(m)
        for t in sorted(GRAPH[m]):
            if state.get(t) == 1:
                cycles.append(stack[stack.index(t):] + [t])
            elif t not in state:
                visit(t)
        stack.pop()
        state[m] = 2

    for m in sorted(GRAPH):
        if m not in state:
            visit(m)
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


def test_measurement_never_imports_the_model():
    bad = [(m, t) for m, ts in GRAPH.items() if m.startswith("hexbug_tracking") for t in ts if t.startswith("modelfit")]
    assert not bad


def test_library_never_imports_the_command_line():
    bad = [(m, t) for m, ts in GRAPH.items() if not _is_interface(m) for t in ts if _is_interface(t)]
    assert not bad


def test_modelfit_subpackages_import_one_way():
    bad = []
    for m, ts in GRAPH.items():
        if not m.startswith("modelfit.") or _is_interface(m):
            continue
        own = _subpackage(m)
        for t in ts:
            other = _subpackage(t) if t.startswith("modelfit.") else None
            if other is None or other == own:
                continue
            if own is None:  # a top-level module (demo): anything but the command line
                continue
            if other not in MODELFIT_ALLOWED.get(own, set()):
                bad.append((m, t))
    assert not bad, f"imports against the layout: {bad}"


def test_no_private_names_across_modules():
    bad = []
    for name, path in MODULES.items():
        for target, names, line in _imports(name, path):
            if not target.startswith(PACKAGES):
                continue
            for n in names:
                if n.startswith("_") and n != "__version__" and f"{target}.{n}" not in MODULES:
                    bad.append(f"{name}:{line} imports {target}.{n}")
            for t in _resolve(target, names):
                last = t.rpartition(".")[2]
                # a private module may be imported only from its own subpackage
                if last.startswith("_") and t.rpartition(".")[0] != name.rpartition(".")[0] and t != name:
                    bad.append(f"{name}:{line} imports the private module {t}")
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("module", sorted(m for m, p in MODULES.items() if p.name != "__init__.py"))
def test_no_module_level_getattr_shims(module):
    tree = ast.parse(MODULES[module].read_text())
    assert not [n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == "__getattr__"]


def test_the_graph_sees_function_local_imports():
    # modelfit.fit.compare imports the simulator at its top; a function-local import must count as well
    source = "def f():\n    from .rail import simulate_rail\n"
    found = [t for t, names, _ in _imports("modelfit.model.x", _tmp_module(source)) for t in _resolve(t, names)]
    assert found == ["modelfit.model.rail"]


def _tmp_module(source: str) -> Path:
    import tempfile

    path = Path(tempfile.mkdtemp()) / "x.py"
    path.write_text(source)
    return path
