"""The machine a benchmark ran on: CPU, cores, versions, date, and the load average while it ran.

Every figure of ``hexbug bench`` is stamped with :func:`footer`; speeds are ratios measured side by
side in one run, and the load average says how busy the machine was meanwhile.
"""

from __future__ import annotations

import os
import platform
import threading
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from hexbug_tracking import __version__
from hexbug_tracking.io.bundled import git_commit

__all__ = ["machine_info", "footer", "LoadSampler"]


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown CPU"


def machine_info() -> dict:
    """Machine, versions and date of this run.

    Returns
    -------
    dict
        cpu, cores (logical CPUs this process may use), python, numpy, numba, opencv, suite
        (package version and git commit), date (UTC, ISO 8601).
    """
    versions = {}
    for name, module in (("numpy", "numpy"), ("numba", "numba"), ("opencv", "cv2")):
        try:
            versions[name] = __import__(module).__version__
        except ImportError:
            versions[name] = "not installed"
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:
        cores = os.cpu_count() or 1
    commit = git_commit()
    return {"cpu": _cpu_model(), "cores": cores, "python": platform.python_version(), **versions,
            "suite": __version__ + (f" ({commit})" if commit else ""),
            "date": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")}


def footer(info: dict, load: dict | None = None) -> str:
    """One-line stamp for a figure: machine, versions, date and the load average during the run."""
    text = (f"{info['cpu']}, {info['cores']} cores | python {info['python']}, numpy {info['numpy']}, "
            f"numba {info['numba']}, opencv {info['opencv']}, hexbug {info['suite']} | {info['date']}")
    if load and np.isfinite(load.get("mean", np.nan)):
        text += f" | load avg {load['mean']:.1f} (max {load['max']:.1f})"
    return text


class LoadSampler:
    """Samples the 1-minute load average every ``period`` seconds in a thread."""

    def __init__(self, period: float = 2.0):
        self.period, self.samples = period, []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)

    def _loop(self):
        while True:
            self.samples.append(os.getloadavg()[0])
            if self._stop.wait(self.period):
                return

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()
        self.samples.append(os.getloadavg()[0])
        return False

    def summary(self) -> dict:
        s = np.array(self.samples, float)
        return {"mean": float(s.mean()), "max": float(s.max())} if s.size else {"mean": np.nan, "max": np.nan}
