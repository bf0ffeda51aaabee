"""The Python API of the package roots: every public name resolves, is documented with a numpydoc
``Examples`` section, and that example runs (doctest) in the default test suite."""

from __future__ import annotations

import doctest
import importlib
import inspect

import pytest

PACKAGES = ("hexbug_tracking", "modelfit")


def _public():
    out = []
    for package in PACKAGES:
        module = importlib.import_module(package)
        for name in module.__all__:
            obj = getattr(module, name)
            if inspect.isclass(obj) and issubclass(obj, BaseException):
                continue  # the error classes: documented in hexbug_tracking.errors
            if inspect.isfunction(obj) or inspect.isclass(obj):
                out.append((package, name, obj))
    return out


PUBLIC = _public()


def test_the_api_is_large_enough_to_be_useful():
    names = {name for _, name, _ in PUBLIC}
    assert {"track_video", "read_tracks", "analyze_tracks", "normal_modes", "simulate_ladder", "fit_tracks",
            "make_scene", "run_sweep"} <= names


def test_importing_a_package_root_imports_nothing_heavy():
    import subprocess
    import sys

    script = ("import sys, hexbug_tracking, modelfit\n"
              "print([m for m in ('numpy', 'pandas', 'scipy', 'cv2', 'numba') if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert out.stdout.strip() == "[]", out.stderr


@pytest.mark.parametrize("package, name, obj", PUBLIC, ids=[f"{p}.{n}" for p, n, _ in PUBLIC])
def test_public_name_has_a_running_example(package, name, obj, tmp_path, monkeypatch):
    doc = inspect.getdoc(obj) or ""
    assert "\nExamples\n--------\n" in doc, f"{package}.{name} has no Examples section"
    monkeypatch.chdir(tmp_path)  # examples that write files write them here
    tests = [t for t in doctest.DocTestFinder(recurse=False).find(obj, name, globs=vars(inspect.getmodule(obj)))
             if t.examples]
    assert tests, f"{package}.{name}: the Examples section holds no doctest"
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    report = []
    for test in tests:
        test.globs = dict(test.globs)
        runner.run(test, out=report.append)
    assert runner.failures == 0, f"{package}.{name}:\n" + "".join(report)
