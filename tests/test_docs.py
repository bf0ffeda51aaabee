"""The documentation runs: every code block of docs/tutorial.md, in order, in an empty folder."""

from __future__ import annotations

import re
from pathlib import Path

import matplotlib

DOCS = Path(__file__).resolve().parents[1] / "docs"


def _blocks(path: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)


def test_the_tutorial_has_code_to_run():
    assert len(_blocks(DOCS / "tutorial.md")) >= 6


def test_every_tutorial_block_runs_in_order(tmp_path, monkeypatch, capsys):
    matplotlib.use("Agg")
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    for i, code in enumerate(_blocks(DOCS / "tutorial.md")):
        exec(compile(code, f"docs/tutorial.md block {i + 1}", "exec"), namespace)
    out = capsys.readouterr().out
    assert "regime: oscillating" in out and "Pi = " in out
    for name in ("tracks.parquet", "analysis.png", "FIT.json", "compare/compare.png"):
        assert (tmp_path / name).is_file(), name
