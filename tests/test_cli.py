"""The ``hexbug`` command: every subcommand listed and documented, a fast top-level help, and the
structure a file names reaching ``analyze`` and ``fit`` (``--prestretch`` overriding it)."""

from __future__ import annotations

import importlib
import json
import subprocess
import sys

import pandas as pd
import pytest

from hexbug_tracking.lattice import Ladder, normal_modes
from modelfit.cli import COMMAND_MODULES, main


def test_top_level_help_lists_every_command_and_imports_nothing_heavy():
    script = ("import sys\nfrom modelfit.cli import main\n"
              "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
              "heavy = [m for m in ('numpy', 'pandas', 'scipy', 'cv2', 'numba', 'matplotlib', 'dask') if m in sys.modules]\n"
              "print('HEAVY', heavy)\n")
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "HEAVY []" in out.stdout
    for name in COMMAND_MODULES:
        assert f" {importlib.import_module(name).NAME} " in out.stdout.replace("\n", " ")


@pytest.mark.parametrize("module", COMMAND_MODULES, ids=lambda m: m.rpartition(".")[2])
def test_every_command_has_help(module, capsys):
    command = importlib.import_module(module)
    with pytest.raises(SystemExit) as exc:
        main([command.NAME, "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: hexbug {command.NAME}") and command.DESCRIPTION.split()[0] in out


def test_no_command_prints_help_and_exit_2(capsys):
    assert main([]) == 2
    assert "usage: hexbug" in capsys.readouterr().out


def test_the_structure_a_file_names_reaches_analyze_and_fit(tmp_path, capsys):
    """A ladder simulated at prestretch 1.5 is analysed and fitted with the modes of 1.5, without the
    user repeating it; --prestretch on the command line overrides the file."""
    sim = tmp_path / "sim.parquet"
    assert main(["simulate", "--prestretch", "1.5", "--pi", "0.3", "--noise", "0.1", "--steps", "80000",
                 "--save-every", "20", "--seed", "2", "-o", str(sim)]) == 0
    omega1 = {a: float(normal_modes(Ladder(2, 12, a)).omega2[0]) for a in (1.5, 1.28)}
    assert main(["analyze", str(sim), "-o", str(tmp_path / "a")]) == 0
    assert json.loads((tmp_path / "a" / "summary.json").read_text())["prestretch"] == 1.5
    assert pd.read_csv(tmp_path / "a" / "modes.csv")["omega2"][0] == pytest.approx(omega1[1.5], rel=1e-9)
    assert main(["fit", str(sim), "-o", str(tmp_path / "fit.json"), "--budget", "0"]) == 0
    doc = json.loads((tmp_path / "fit.json").read_text())
    assert doc["ladder"]["prestretch"] == 1.5 and doc["ladder"]["omega1_squared"] == pytest.approx(omega1[1.5])
    assert doc["Pi"] == pytest.approx(0.3, rel=0.05) and doc["D"] == pytest.approx(0.1, rel=0.05)
    # the command line overrides the file: fitted with the wrong (1.28) modes
    assert main(["fit", str(sim), "--prestretch", "1.28", "-o", str(tmp_path / "wrong.json"), "--budget", "0"]) == 0
    wrong = json.loads((tmp_path / "wrong.json").read_text())
    assert wrong["ladder"]["prestretch"] == 1.28 and wrong["ladder"]["omega1_squared"] == pytest.approx(omega1[1.28])
    assert main(["analyze", str(sim), "--prestretch", "1.28", "-o", str(tmp_path / "b")]) == 0
    assert json.loads((tmp_path / "b" / "summary.json").read_text())["prestretch"] == 1.28
