"""A non-editable install carries every subpackage (pyproject.toml finds the packages itself)."""

from __future__ import annotations

import shutil
import site
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _run(*cmd, cwd):
    out = subprocess.run([str(c) for c in cmd], cwd=cwd, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    return out.stdout


def test_wheel_installed_in_a_fresh_venv_imports_every_module(tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name)
    for package in ("hexbug_tracking", "modelfit"):
        shutil.copytree(ROOT / package, src / package, ignore=shutil.ignore_patterns("__pycache__"))
    # build the wheel here (setuptools is a test dependency), install it without -e into a new venv
    _run(sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", tmp_path / "wheels",
         src, cwd=tmp_path)
    wheel = next((tmp_path / "wheels").glob("hexbug_ladder-*.whl"))
    venv = tmp_path / "venv"
    _run(sys.executable, "-m", "venv", "--without-pip", venv, cwd=tmp_path)
    python = venv / "bin" / "python"
    _run(sys.executable, "-m", "pip", "--python", python, "install", "--no-deps", "-q", wheel, cwd=tmp_path)
    # the dependencies come from this environment, after the venv's own site-packages (path lines of a
    # .pth file: this environment's own .pth files, e.g. an editable install of the suite, are not read)
    venv_site = Path(_run(python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])",
                          cwd=tmp_path).strip())
    (venv_site / "zz_test_dependencies.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    modules = sorted(".".join(p.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
                     for package in ("hexbug_tracking", "modelfit") for p in (ROOT / package).rglob("*.py"))
    script = ("import importlib, sys\n"
              f"modules = {modules!r}\n"
              "files = [importlib.import_module(m).__file__ for m in modules]\n"
              f"outside = [f for f in files if not f.startswith({str(venv_site)!r})]\n"
              "assert not outside, outside\n"
              "print(len(files))\n")
    assert _run(python, "-c", script, cwd=tmp_path).strip() == str(len(modules))
    assert "usage: hexbug" in _run(venv / "bin" / "hexbug", "--help", cwd=tmp_path)
