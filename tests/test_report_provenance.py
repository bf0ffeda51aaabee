"""The committed paper report (reports/paper/REPORT.md) names the commit it was built from: that
commit is in the history, the report was built at the default scale from a clean tree, and nothing
outside reports/ changed since (the code, the sweep files and the paper's numbers are the report's).

This test fails whenever code is committed after the report: rebuild the report from a clean
checkout of the last commit (see modelfit/sweeps/report.py) and commit reports/paper.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
REPORT = ROOT / "reports" / "paper" / "REPORT.md"


def _git(*args) -> subprocess.CompletedProcess:
    return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, timeout=60)


@pytest.fixture(scope="module")
def named_commit():
    if not (ROOT / ".git").exists() or shutil.which("git") is None:
        pytest.skip("not a git checkout (no .git or no git): the report's commit cannot be checked")
    first = REPORT.read_text().splitlines()[0]
    match = re.fullmatch(r"<!-- provenance: commit=([0-9a-f]{40}) scale=(\S+) dirty=(true|false) -->", first)
    assert match, f"the first line of {REPORT.name} does not name its provenance: {first!r}"
    return match.groups()


def test_committed_report_was_built_at_the_default_scale_from_a_clean_tree(named_commit):
    _, scale, dirty = named_commit
    assert scale == "1", f"the committed report was built at --scale {scale}; rebuild it at the default scale"
    assert dirty == "false", "the committed report was built from a dirty tree; rebuild it from a clean checkout"


def test_the_named_commit_is_in_the_history(named_commit):
    commit = named_commit[0]
    assert _git("cat-file", "-e", f"{commit}^{{commit}}").returncode == 0, f"commit {commit} does not exist"
    assert _git("merge-base", "--is-ancestor", commit, "HEAD").returncode == 0, f"{commit} is not an ancestor of HEAD"


def test_nothing_outside_reports_changed_since_the_named_commit(named_commit):
    commit = named_commit[0]
    diff = _git("diff", "--name-only", commit, "HEAD", "--", ".", ":(exclude)reports")
    assert diff.returncode == 0, diff.stderr
    changed = diff.stdout.split()
    assert not changed, (f"{len(changed)} file(s) outside reports/ changed since the report's commit {commit[:10]} "
                         f"(e.g. {', '.join(changed[:5])}): rebuild reports/paper from a clean checkout of HEAD")
