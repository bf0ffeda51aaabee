"""Reproduce the paper's figures from the bundled sweeps and write a Markdown report.

:func:`write_report` runs the sweep files of ``sweeps/`` through
:func:`modelfit.sweeps.sweep.run_sweep`, draws the figures of every section
(:mod:`modelfit.sweeps.report_ladder`: Figs. 1-3, the phase diagram, the noise-free fixed points,
hysteresis; :mod:`modelfit.sweeps.report_reduced`: Figs. 4-6) and writes ``REPORT.md``: a summary
table of every figure's quantities (paper, measured, sampling error, verdict and why), then one
section per figure with its parameters, replicas and cost. Sweep results are kept in
``OUTDIR/runs/<sweep>/``, so a rerun only draws the figures again (and an interrupted report resumes
where it stopped).

Provenance: the report names the commit it was built from and its scale. The committed report
(``reports/paper`` of the source tree) must be built from a clean checkout: :func:`write_report`
refuses when files outside ``reports/`` differ from the commit, unless ``allow_dirty`` (then the
report says so in its first line); a quick look (``scale``) is marked as such. The test
``tests/test_report_provenance.py`` checks that the commit named by the committed report exists and
that nothing outside ``reports/`` changed since.

Cost: the default report is about 30 CPU-minutes (measured: see the report's header, which states its
CPU time); ``scale`` multiplies every run duration (transients and Welch segments are kept, segments
capped at half the run); ``full=True`` runs :data:`FULL_DURATION` times longer with
:data:`FULL_REPLICAS` times the replicas (~20x: use a cluster). The paper does not state its run
lengths. ``OUTDIR/runs`` takes about 100 MB (stored spectra are trimmed to ``output.spectrum_fmax``).

To add a figure (e.g. ``fig:zero_gravity`` once the network has bending stiffness): write its sweep
file(s) in ``sweeps/``, a function ``section(results, outdir) -> Section`` (see
:mod:`modelfit.sweeps.report_common`), and name both in :data:`FIGURES` and :data:`SECTIONS`.
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import time
from pathlib import Path

import numpy as np
import pandas as pd

from hexbug_tracking.errors import ParameterError
from hexbug_tracking.io.bundled import software_version, source_root
from hexbug_tracking.io.files import atomic_write
from hexbug_tracking.lattice import DEFAULT_PRESTRETCH

from . import report_ladder, report_reduced, report_width
from .batch import open_client, serial_execution
from .estimators import crossing_point, power_law_fit
from .report_common import Section, fmt, md_table
from .sweep import Sweep, expand_tasks, load_sweep, run_sweep

__all__ = ["FIGURES", "SECTIONS", "SWEEPS_DIR", "FULL_DURATION", "FULL_REPLICAS", "COMMITTED_REPORT",
           "scale_sweep", "write_report", "provenance", "crossing_point", "power_law_fit"]

#: Where the bundled sweep files live (the repository's ``sweeps/``).
SWEEPS_DIR = source_root() / "sweeps"
#: ``--full``: durations times this, replicas times :data:`FULL_REPLICAS`.
FULL_DURATION = 5.0
FULL_REPLICAS = 4
#: Section name -> the sweep files it needs, in the order of the report (the paper's figures, then ours).
FIGURES = {
    "fig1": ("fig1_width", "fig1_width_scan", "fig1_threshold"),  # fig:zero_gravity: ladders whose springs bend between finite rings
    "fig2": ("fig2",),
    "fig3": ("fig3_pi", "fig3_noise", "fig3_onset", "fig3_size"),
    "fig4": ("fig4_rail_series", "fig4_5_rail", "fig4_5_rail_weak", "fig4_5_rail_noise"),
    "fig5": ("fig4_5_rail", "fig4_5_rail_weak"),
    "fig6": ("fig6_cg",),
    "phase": ("phase_diagram",),
    "fixed_points": (),
    "hysteresis": ("hysteresis",),
}
#: Section name -> the function that draws it from ``{sweep name: SweepResult}`` and the output folder.
SECTIONS = {
    "fig1": report_width.section_fig1, "fig2": report_ladder.section_fig2, "fig3": report_ladder.section_fig3,
    "fig4": report_reduced.section_fig4, "fig5": report_reduced.section_fig5, "fig6": report_reduced.section_fig6,
    "phase": report_ladder.section_phase, "fixed_points": report_ladder.section_fixed_points,
    "hysteresis": report_ladder.section_hysteresis,
}
#: The report committed with the source tree: built from a clean checkout at the default scale.
COMMITTED_REPORT = source_root() / "reports" / "paper"


def scale_sweep(sweep: Sweep, *, duration: float = 1.0, replicas: int = 1) -> Sweep:
    """A copy of ``sweep`` with run durations times ``duration`` and replicas times ``replicas``.

    The Welch segment is kept (same frequency resolution) unless it would exceed half the run.
    """
    if not (duration > 0 and np.isfinite(duration)):
        raise ParameterError(f"the duration scale must be a positive number, got {duration}")
    run = dict(sweep.run, duration=sweep.run["duration"] * duration)
    output = dict(sweep.output, segment=min(sweep.output["segment"], run["duration"] / 2))
    return dataclasses.replace(sweep, run=run, output=output, replicas=sweep.replicas * int(replicas))




def provenance(root: str | os.PathLike | None = None) -> dict:
    """The commit of a source tree (default this one) and whether anything outside ``reports/`` differs from it.

    Returns
    -------
    dict
        ``commit`` (full hash, "" outside git), ``dirty`` (bool), ``changed`` (the first 20 paths of
        ``git status --porcelain`` outside ``reports/``).
    """
    root = Path(root) if root is not None else source_root()

    def git(*args):
        return subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, timeout=30,
                              check=True).stdout
    try:
        commit = git("rev-parse", "HEAD").strip()
        status = git("status", "--porcelain", "--", ".", ":(exclude)reports").splitlines()
    except (OSError, subprocess.SubprocessError):
        return {"commit": "", "dirty": False, "changed": []}
    return {"commit": commit, "dirty": bool(status), "changed": [line[3:] for line in status][:20]}


def _describe(sweep: Sweep, result, wall: float) -> str:
    grid = "; ".join(f"{k} = " + ", ".join(fmt(v) for v in vals) for k, vals in sweep.grid.items())
    structure = ", ".join(f"{k} = {v}" for k, v in sweep.structure.items())
    cpu = float(np.nansum(result.table.get("cpu_s", pd.Series(dtype=float))))
    task_wall = float(np.nansum(result.table.get("wall_s", pd.Series(dtype=float))))
    scheme = "RK4 (deterministic)" if sweep.model == "cg_mode" else sweep.run["integrator"]
    return (f"- `{sweep.name}` ({sweep.model}; {structure}): {grid}; {sweep.replicas} replica(s), "
            f"dt = {sweep.run['dt']:g}, duration {sweep.run['duration']:g} after a transient of "
            f"{sweep.run['transient']:g} (model time), {scheme}; seed {sweep.seed}. "
            f"{result.n_tasks} tasks ({result.n_failed} failed); cost: CPU {cpu:.0f} s and wall {task_wall:.0f} s "
            f"summed over tasks (wall > CPU when the cores are shared); this invocation ran {result.n_run} tasks in "
            f"{wall:.0f} s and reused {result.n_skipped}.\n")


def write_report(outdir: str | os.PathLike = COMMITTED_REPORT, *, full: bool = False, scale: float | None = None,
                 only=None, scheduler: str | None = None, workers: int | None = None, serial: bool = False,
                 progress: bool | None = None, sweeps_dir: str | os.PathLike = SWEEPS_DIR,
                 allow_dirty: bool = False) -> Path:
    """Run the bundled sweeps and write ``OUTDIR/REPORT.md`` with its figures.

    Parameters
    ----------
    outdir : path
        Default: the committed report, ``reports/paper`` of the source tree.
    full : bool
        The paper's statistics: durations x :data:`FULL_DURATION`, replicas x :data:`FULL_REPLICAS`.
    scale : float, optional
        Multiply every run duration by this (after ``full``); e.g. 0.2 for a quick look.
    only : list of str, optional
        Names from :data:`FIGURES` (default all).
    scheduler, workers, serial, progress
        As for :func:`modelfit.sweeps.sweep.run_sweep`; one client serves all the sweeps.
    sweeps_dir : path
        Folder of the sweep files.
    allow_dirty : bool
        Write the committed report even though files outside ``reports/`` differ from the commit
        (the report's first line then says so).

    Returns
    -------
    Path
        The report file.

    Raises
    ------
    ParameterError
        An unknown figure name, or the committed report asked for from a dirty tree.

    Examples
    --------
    >>> path = write_report("report", only=["fig6"], scale=0.05, serial=True, progress=False)  # a quick look
    >>> path.name, (path.parent / "fig6.png").is_file()
    ('REPORT.md', True)
    """
    outdir = Path(outdir)
    names = list(FIGURES) if not only else list(only)
    for name in names:
        if name not in FIGURES:
            raise ParameterError(f"unknown figure {name!r}; use some of {', '.join(FIGURES)}")
    committed = outdir.resolve() == COMMITTED_REPORT.resolve()
    prov = provenance()
    if committed and prov["dirty"] and not allow_dirty:
        raise ParameterError(f"the committed report must be built from a clean checkout, but {len(prov['changed'])} "
                             f"path(s) outside reports/ differ from {prov['commit'][:10] or 'the commit'} (e.g. "
                             f"{prov['changed'][0]}): commit them, build in a clean clone, write elsewhere with -o, "
                             "or pass --allow-dirty (the report then says so)")
    factor = (FULL_DURATION if full else 1.0) * (1.0 if scale is None else float(scale))
    replicas = FULL_REPLICAS if full else 1
    serial = serial_execution(workers=workers, scheduler=scheduler, serial=serial)
    client = None  # opened on the first sweep that has tasks left to run
    sections, results = {}, {}
    n_run = n_reused = 0
    task_cpu = draw_cpu = 0.0
    start, cpu0 = time.perf_counter(), time.process_time()
    try:
        for name in names:
            described = []
            for sweep_name in FIGURES[name]:
                if sweep_name in results:
                    continue
                sweep = scale_sweep(load_sweep(Path(sweeps_dir) / f"{sweep_name}.toml"), duration=factor,
                                    replicas=replicas)
                run_dir = outdir / "runs" / sweep_name
                pending = [t for t in expand_tasks(sweep) if not (run_dir / "tasks" / f"{t.task_id}.parquet").exists()]
                if pending and not serial and client is None:
                    client = open_client(scheduler=scheduler, workers=workers)
                t0 = time.perf_counter()
                results[sweep_name] = run_sweep(sweep, run_dir, client=client, serial=serial or client is None,
                                                progress=progress)
                n_run += results[sweep_name].n_run
                n_reused += results[sweep_name].n_skipped
                task_cpu += float(np.nansum(results[sweep_name].table.get("cpu_s", pd.Series(dtype=float))))
                described.append(_describe(sweep, results[sweep_name], time.perf_counter() - t0))
            c0 = time.process_time()
            section = SECTIONS[name]({k: results[k] for k in FIGURES[name]}, outdir)
            draw_cpu += time.process_time() - c0
            sections[name] = (section, described)
    finally:
        if client is not None:
            cluster = client.cluster
            client.close()
            if cluster is not None and scheduler is None:
                cluster.close()
    main_cpu = time.process_time() - cpu0
    path = outdir / "REPORT.md"
    text = _assemble(sections, prov=prov, committed=committed, full=full, scale=scale, factor=factor,
                     replicas=replicas, serial=serial, scheduler=scheduler, workers=workers, n_run=n_run,
                     n_reused=n_reused, wall=time.perf_counter() - start, task_cpu=task_cpu, draw_cpu=draw_cpu,
                     main_cpu=main_cpu)
    atomic_write(path, lambda tmp: Path(tmp).write_text(text))
    return path


def _assemble(sections, *, prov, committed, full, scale, factor, replicas, serial, scheduler, workers, n_run,
              n_reused, wall, task_cpu, draw_cpu, main_cpu) -> str:
    where = ("serially" if serial else (f"on {scheduler}" if scheduler else
                                        f"on a local cluster ({workers or os.cpu_count()} workers)"))
    command = f"hexbug report{' --full' if full else ''}{f' --scale {scale:g}' if scale else ''}"
    label = f"full x {factor:g}" if full else f"{factor:g}"
    lines = [f"<!-- provenance: commit={prov['commit'] or 'none'} scale={label} "
             f"dirty={'true' if prov['dirty'] else 'false'} -->"]
    if prov["dirty"]:
        lines.append(f"**WARNING: built from a dirty tree**: {len(prov['changed'])} path(s) outside reports/ differ "
                     f"from commit {prov['commit'][:10]} ({', '.join(prov['changed'][:5])}); the numbers below are "
                     "not those of any commit.\n")
    if factor != 1.0 or full:
        lines.append(f"**Not the default report**: durations x {factor:g}, replicas x {replicas} (`{command}`).\n")
    lines.append("# Reproduction of the paper's figures\n")
    total_cpu = task_cpu + main_cpu
    lines.append(
        f"Built by `{command}` from commit `{prov['commit'] or 'unknown'}` ({'clean checkout' if not prov['dirty'] else 'DIRTY tree'}; "
        f"software {software_version()}), {where}. Cost of this invocation: {wall:.0f} s wall, {n_run} tasks run and "
        f"{n_reused} reused; CPU {task_cpu / 60:.1f} min in the sweep tasks (summed over tasks, as they report "
        f"it) plus {main_cpu / 60:.1f} min in this process (of which {draw_cpu / 60:.1f} min drawing and "
        f"analysing), {total_cpu / 60:.1f} CPU-minutes in all. Durations x {factor:g} and replicas x {replicas} "
        "relative to the sweep files in `sweeps/`. Model units: time gamma/k, frequencies in cycles per unit "
        "time (k/gamma); omega_1^2 = 0.012713 for the W = 2, L = 12 ladder (prestretch "
        f"{DEFAULT_PRESTRETCH}). Raw tables: `runs/<sweep>/results.parquet` (one row per task) and "
        "`runs/<sweep>/<curve>.parquet`.\n")
    lines.append(
        "Definitions (the paper does not give them): a spectral *peak* is the largest interior maximum of the "
        "Welch spectrum standing at least 4x above the spectrum below half its frequency "
        "(`hexbug_tracking.spectrum.find_peak`, with the sigma of a Gaussian fitted around it as its width); a "
        "*hump* is the maximum of the spectrum smoothed over 0.1 in ln f, its centre the vertex of a "
        "log-parabola fitted over it (`find_hump`: robust where a long segment resolves a broad peak into noisy "
        "bins); the *regime* is `hexbug_tracking.regime.classify_regime` (disordered, frozen-polarized, "
        "stochastic-reversals, oscillating = the noise-induced oscillation, or undetermined), whose crossover "
        "between the last two is the regularity of the reversals: dwell-time CV below 0.5 with a spectral peak "
        "at the reversal frequency. Error bars are standard errors over replicas.\n")
    claims = [c for section, _ in sections.values() for c in section.claims]
    if claims:
        lines.append("## Summary: the paper's figures and claims against the measurements\n")
        lines.append(md_table([c.row() for c in claims]) + "\n")
        counts = pd.Series([c.verdict for c in claims]).value_counts()
        lines.append("Verdicts: " + ", ".join(f"{v} {k}" for k, v in counts.items()) + ".\n")
    for section, described in sections.values():
        lines.append(f"## {section.title}\n")
        if described:
            lines.append("".join(described))
        lines.append(section.body)
    return "\n".join(lines)
