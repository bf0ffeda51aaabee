"""``hexbug bench``: run every accuracy-vs-time benchmark and write one report, ``OUTDIR/REPORT.md``.

Each benchmark is a script in the source tree's ``benchmarks/`` folder with a function
``main(quick, outdir)`` that writes CSV tables (and its own PNG figures) into ``outdir``. Each one
runs here in its own Python process (``OUTDIR/report/<name>/``, its output in ``log.txt``), so a
missing script, an exception, a crash or a time-out is reported in its section and never hides the
others. While it runs, the 1-minute load average of the machine is sampled every 2 s.

The report (:mod:`modelfit.bench.report`) reads the CSV files back and draws, for each knob, error
against cost with the Pareto front and the default's place on it; every figure is stamped with the
machine (CPU model, cores), the versions, the date and the load average during the run.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hexbug_tracking.errors import ParameterError
from hexbug_tracking.io.bundled import source_root
from hexbug_tracking.io.files import write_json

from .machine import LoadSampler, machine_info
from .report import write_report

__all__ = ["Benchmark", "BENCHMARKS", "benchmarks_dir", "run_benchmark", "run_bench"]


@dataclass(frozen=True)
class Benchmark:
    """One benchmark script.

    Attributes
    ----------
    name : str
        Short name (``--only`` and folder name).
    script : str
        File name in the benchmarks folder; it defines ``main(quick, outdir)``.
    title : str
        Section title in the report.
    full_only : bool
        Runs only with ``hexbug bench --full`` (or when named by ``--only``): its full size costs a
        CPU-hour or more, so the default run leaves it out.
    """

    name: str
    script: str
    title: str
    full_only: bool = False


#: The benchmarks, in the order they run and appear in the report.
BENCHMARKS = (
    Benchmark("simulate", "bench_simulate.py", "Simulator: scheme x dt"),
    Benchmark("track", "bench_track.py", "Tracker: refinement and window knobs"),
    Benchmark("scenes", "bench_render.py", "Scenes: cost of each imaging effect"),
    Benchmark("fit", "bench_fit.py", "Fit: data length and simulation budget"),
    Benchmark("sweep", "bench_sweep.py", "Sweeps: tasks per second on 1 and 2 local workers"),
    Benchmark("modes", "bench_modes.py", "Normal modes: full spectrum and lowest modes of big ladders"),
    Benchmark("memory", "bench_memory.py", "Memory: peak resident memory of hexbug track and hexbug fit"),
    Benchmark("structure", "bench_structure.py",
              "Structure: hexbug fit with the ideal, the measured and the separate-stiffness structure"),
    Benchmark("fit_video", "bench_fit_video.py",
              "Fit on tracked video: coverage of the intervals end to end (camera, exposure, regimes)", full_only=True),
)

#: Run one benchmark's ``main`` in a fresh interpreter: argv = script, size (quick, default or full),
#: outdir; ``main(quick, outdir)``, or ``main(False, outdir, full=True)`` at the full size when it takes it.
_RUNNER = """
import inspect, os, runpy, sys
script, size, outdir = sys.argv[1:4]
sys.path.insert(0, os.path.dirname(script))
module = runpy.run_path(script, run_name="hexbug_bench_" + os.path.basename(script)[:-3])
main = module.get("main")
if not callable(main):
    raise SystemExit("BENCH-ERROR: " + script + " defines no main(quick, outdir)")
if size == "full" and "full" in inspect.signature(main).parameters:
    main(False, outdir, full=True)
else:
    main(size == "quick", outdir)
"""


def benchmarks_dir() -> Path:
    """The ``benchmarks/`` folder of the source tree this package runs from."""
    return source_root() / "benchmarks"


def _last_error(log: str) -> str:
    lines = [line.strip() for line in log.splitlines() if line.strip()]
    for line in reversed(lines):
        if line.startswith("BENCH-ERROR: "):
            return line[len("BENCH-ERROR: "):]
    for line in reversed(lines):  # the exception line of a traceback
        if not line.startswith(("File ", "^", "~")) and ("Error" in line or "Exception" in line or ":" in line):
            return line[:300]
    return lines[-1][:300] if lines else "no output"


def run_benchmark(bench: Benchmark, *, quick: bool, outdir: str | os.PathLike, scripts_dir: str | os.PathLike,
                  timeout: float, full: bool = False) -> dict:
    """Run one benchmark's ``main(quick, outdir)`` in a fresh Python process.

    Parameters
    ----------
    bench : Benchmark
    quick : bool
    full : bool
        The full size: ``main(False, outdir, full=True)`` when the script's ``main`` takes ``full``.
    outdir : path
        Where the script writes its CSV and PNG files (and where ``log.txt`` goes).
    scripts_dir : path
        Folder holding ``bench.script``.
    timeout : float
        Seconds before the process is stopped and the benchmark reported as failed.

    Returns
    -------
    dict
        name, status (``"ok"``, ``"missing"`` or ``"failed"``), note (why, when not ok), seconds (wall
        time), load (mean and max of the 1-minute load average), outdir.
    """
    outdir = Path(outdir)
    script = Path(scripts_dir) / bench.script
    out = {"name": bench.name, "script": bench.script, "outdir": str(outdir), "seconds": 0.0,
           "load": {"mean": np.nan, "max": np.nan}, "note": ""}
    if not script.is_file():
        return {**out, "status": "missing", "note": f"{bench.script} does not exist yet"}
    outdir.mkdir(parents=True, exist_ok=True)
    log_path = outdir / "log.txt"
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONUNBUFFERED": "1"}
    t0 = time.perf_counter()
    with LoadSampler() as sampler, open(log_path, "w") as log:
        proc = subprocess.Popen([sys.executable, "-c", _RUNNER, str(script.resolve()),
                                 "quick" if quick else "full" if full else "default",
                                 str(outdir.resolve())], stdout=log, stderr=subprocess.STDOUT, env=env,
                                cwd=script.resolve().parents[1], start_new_session=True)
        try:
            rc = proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:  # stop it and what it started (e.g. Dask workers): its own group
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            proc.wait()
            rc = None
    out.update(seconds=time.perf_counter() - t0, load=sampler.summary())
    if rc is None:
        return {**out, "status": "failed", "note": f"stopped after the time-out of {timeout:g} s"}
    if rc != 0:
        return {**out, "status": "failed",
                "note": f"exit status {rc}: {_last_error(log_path.read_text(errors='replace'))}"}
    return {**out, "status": "ok"}


def run_bench(outdir: str | os.PathLike, *, quick: bool = False, only=None, scripts_dir=None,
              timeout: float | None = None, benchmarks=BENCHMARKS, echo=print, report_only: bool = False,
              full: bool = False) -> Path:
    """Run the benchmarks and write ``OUTDIR/REPORT.md`` with its figures under ``OUTDIR/report/``.

    Parameters
    ----------
    outdir : path
        Report folder (created). Each benchmark writes into ``OUTDIR/report/<name>/``.
    quick : bool
        The small settings of every script (a few minutes in all), for smoke tests.
    full : bool
        Also the benchmarks marked ``full_only``, at their full size (hours of CPU).
    only : sequence of str, optional
        Names of the benchmarks to run (default all); the others are listed as not run.
    scripts_dir : path, optional
        Folder of the benchmark scripts (default :func:`benchmarks_dir`).
    timeout : float, optional
        Seconds allowed to each benchmark (default 900 with ``quick``, 2400 otherwise, 4 hours with
        ``full``).
    benchmarks : sequence of Benchmark
    echo : callable
        Progress messages (``print``; ``None`` for silence).
    report_only : bool
        Run nothing: redraw the report from the results of the last run in OUTDIR
        (``OUTDIR/report/runs.json``).

    Returns
    -------
    Path
        The report, ``OUTDIR/REPORT.md``; ``OUTDIR/report/summary.json`` holds the statuses and the
        headline numbers.

    Raises
    ------
    ParameterError
        Unknown benchmark name, OUTDIR is a file, no benchmarks folder, or a time-out <= 0.

    Examples
    --------
    >>> from pathlib import Path
    >>> Path("scripts").mkdir()
    >>> _ = Path("scripts/bench_toy.py").write_text("def main(quick, outdir): pass")
    >>> toy = (Benchmark("toy", "bench_toy.py", "A toy benchmark"),)
    >>> report = run_bench("bench", benchmarks=toy, scripts_dir="scripts", quick=True, echo=None)
    >>> report.name, "A toy benchmark" in report.read_text()
    ('REPORT.md', True)
    """
    names = [b.name for b in benchmarks]
    if only:
        unknown = [n for n in only if n not in names]
        if unknown:
            raise ParameterError(f"unknown benchmark {unknown[0]!r}; choose from {', '.join(names)}")
    outdir = Path(outdir)
    if outdir.exists() and not outdir.is_dir():
        raise ParameterError(f"output {outdir} is a file, not a folder; give a folder with -o")
    scripts_dir = Path(scripts_dir) if scripts_dir is not None else benchmarks_dir()
    if not scripts_dir.is_dir():
        raise ParameterError(f"no benchmarks folder at {scripts_dir}: run from a source checkout or give --scripts")
    if timeout is not None and not timeout > 0:
        raise ParameterError(f"--timeout must be > 0 seconds, got {timeout}")
    if quick and full:
        raise ParameterError("--quick and --full exclude each other")
    timeout = timeout if timeout is not None else (900.0 if quick else 14400.0 if full else 2400.0)
    echo = echo or (lambda *a, **k: None)
    saved = outdir / "report" / "runs.json"
    if report_only:
        if not saved.is_file():
            raise ParameterError(f"no earlier run in {outdir} ({saved} is missing): run hexbug bench first")
        last = json.loads(saved.read_text())
        runs = list(_earlier_runs(saved).values())
        path = write_report(outdir, runs, last["info"], benchmarks=benchmarks, quick=last["quick"],
                            total_seconds=last["total_seconds"])
        echo(f"[bench] redrew {path}", flush=True)
        return path
    earlier = _earlier_runs(saved) if only else {}
    for old in (outdir / "report").glob("*.png"):  # figures of an earlier run
        old.unlink()
    info = machine_info()
    runs = []
    t0 = time.perf_counter()
    for bench in benchmarks:
        if bench.full_only and not full and not only:
            runs.append({"name": bench.name, "script": bench.script, "status": "not run",
                         "note": "runs with hexbug bench --full (hours of CPU) or --only " + bench.name,
                         "seconds": 0.0, "load": {"mean": np.nan, "max": np.nan},
                         "outdir": str(outdir / "report" / bench.name)})
            continue
        if only and bench.name not in only:
            kept = earlier.get(bench.name)
            if kept is not None and kept["status"] != "not run" and (outdir / "report" / bench.name).is_dir():
                note, tag = kept.get("note") or "", "kept from an earlier run (left out by --only)"
                runs.append({**kept, "note": note if tag in note else "; ".join(n for n in (note, tag) if n)})
            else:
                runs.append({"name": bench.name, "script": bench.script, "status": "not run",
                             "note": "left out by --only", "seconds": 0.0, "load": {"mean": np.nan, "max": np.nan},
                             "outdir": str(outdir / "report" / bench.name)})
            continue
        echo(f"[bench] {bench.name} ({bench.script}) ...", flush=True)
        stale = outdir / "report" / bench.name
        if stale.is_dir():  # results of an earlier run must not pass for this one's
            shutil.rmtree(stale)
        r = run_benchmark(bench, quick=quick, outdir=outdir / "report" / bench.name, scripts_dir=scripts_dir,
                          timeout=timeout, full=full)
        runs.append(r)
        echo(f"[bench] {bench.name}: {r['status']} in {r['seconds']:.0f} s (load {r['load']['mean']:.1f})"
             + (f" -- {r['note']}" if r["note"] else ""), flush=True)
    total = time.perf_counter() - t0
    (outdir / "report").mkdir(parents=True, exist_ok=True)
    write_json(saved, {"info": info, "quick": quick, "total_seconds": total, "runs": runs})
    path = write_report(outdir, runs, info, benchmarks=benchmarks, quick=quick, total_seconds=total)
    echo(f"[bench] wrote {path} in {total:.0f} s", flush=True)
    return path


def _earlier_runs(saved: Path) -> dict:
    """The runs recorded in ``runs.json`` by name (empty if there is none or it cannot be read)."""
    try:
        last = json.loads(saved.read_text())
    except (OSError, ValueError):
        return {}
    return {r["name"]: {**r, "load": {k: np.nan if v is None else v for k, v in r["load"].items()}}
            for r in last.get("runs", [])}
