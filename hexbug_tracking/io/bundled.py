"""The source tree the suite runs from: its bundled sample recording, sweeps and benchmarks, its commit.

The suite is installed from its repository (``pip install -e .``); the bundled files live next to
the packages: ``sample_data/`` (the sample recording with its exact truth), ``sweeps/`` (the paper's
sweep files) and ``benchmarks/`` (the benchmark scripts).
"""

from __future__ import annotations

import subprocess
from pathlib import Path

from .. import __version__
from ..errors import VideoError

__all__ = ["source_root", "sample_data_dir", "git_commit", "software_version"]


def source_root() -> Path:
    """The folder that holds the packages (the repository root of a source checkout).

    Examples
    --------
    >>> (source_root() / "hexbug_tracking" / "__init__.py").is_file()
    True
    """
    return Path(__file__).resolve().parents[2]


def sample_data_dir() -> Path:
    """The ``sample_data/`` folder of the source tree.

    It holds ``sample_scene/`` (``video.mp4`` and its exact ``truth.parquet``, made by
    ``hexbug scene sample_data/sample_scene.toml -o sample_data/sample_scene``) and
    ``sample_tracks.parquet``.

    Raises
    ------
    VideoError
        When the folder is absent (an installation without the repository).

    Examples
    --------
    >>> (sample_data_dir() / "sample_scene" / "video.mp4").is_file()
    True
    """
    folder = source_root() / "sample_data"
    if not folder.is_dir():
        raise VideoError(f"bundled sample data not found at {folder}; install the suite from its repository with "
                         "'pip install -e .'")
    return folder


def git_commit(*, short: bool = True, dirty_paths=("hexbug_tracking", "modelfit")) -> str:
    """The commit of the source tree (``+dirty`` when ``dirty_paths`` differ from it); "" outside git.

    Examples
    --------
    >>> isinstance(git_commit(), str)
    True
    """
    root = source_root()
    try:
        commit = subprocess.run(["git", "rev-parse", *(["--short"] if short else []), "HEAD"], cwd=root,
                                capture_output=True, text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", *dirty_paths], cwd=root,
                               capture_output=True, text=True, timeout=10, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""
    return commit + ("+dirty" if dirty else "")


def software_version() -> str:
    """The package version and, in a git checkout, the commit: ``"0.1.0, git abc1234"``.

    Examples
    --------
    >>> software_version().startswith(__version__)
    True
    """
    commit = git_commit()
    return f"{__version__}, git {commit}" if commit else __version__
