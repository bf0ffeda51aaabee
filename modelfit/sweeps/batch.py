"""A resumable task runner on Dask: one small Parquet file per finished task, retries, a merged table.

Used by :mod:`modelfit.sweeps.sweep` (parameter sweeps) and :func:`modelfit.sweeps.videos.track_batch`
(batches of videos). A :class:`Task` is a module-level function with its parameters and seed; it runs
serially or on a ``dask.distributed`` cluster (a :class:`~distributed.LocalCluster` of one-thread worker
processes by default, or an existing scheduler). The driver writes each result as it arrives:
``OUTDIR/tasks/<task_id>.parquet`` (the row, written last: the "finished" marker) and
``OUTDIR/tasks/<task_id>.<curve>.parquet`` for each curve; a task that still fails after its retries
gets ``OUTDIR/tasks/<task_id>.failed.parquet`` (its row with the error) and is run again next time.
At the end the rows are merged, in task order, into ``OUTDIR/results.parquet`` and the curves into
``OUTDIR/<curve>.parquet``.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import time
import traceback
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd

from hexbug_tracking.errors import ParameterError
from hexbug_tracking.io.files import atomic_write
from hexbug_tracking.progress import progress as progress_bar

__all__ = ["Task", "SweepResult", "open_client", "client_for", "serial_execution", "run_tasks", "read_results",
           "digest"]

logger = logging.getLogger(__name__)


def digest(obj) -> str:
    """SHA-256 of the canonical JSON of ``obj``: the stable identity of a task's inputs.

    Examples
    --------
    >>> digest({"b": 1, "a": 2.0}) == digest({"a": 2.0, "b": 1})
    True
    """
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=float)
    return hashlib.sha256(text.encode()).hexdigest()


@dataclass(frozen=True)
class Task:
    """One unit of work: ``func(params, seed=seed, **kwargs)`` reduced to observables and curves.

    Attributes
    ----------
    task_id : str
        Stable identifier (hash of everything that determines the result).
    index : int
        Position in the sweep (rows of the merged table follow it).
    params : dict
        The row's parameter columns (scalars).
    seed : int
    func : callable
        Module-level function ``func(params, *, seed, **kwargs) -> {"observables", "curves"}``.
    kwargs : dict
        Extra keyword arguments (run settings, output wishes).
    """

    task_id: str
    index: int
    params: dict
    seed: int
    func: Callable
    kwargs: dict = field(default_factory=dict)


def _execute(task: Task, retries: int) -> dict:
    """Run one task with up to ``retries`` retries; never raises for an ordinary exception."""
    errors = []
    start_wall, start_cpu = time.perf_counter(), time.process_time()
    for attempt in range(1, retries + 2):
        try:
            point = {k: v for k, v in task.params.items() if k not in ("model", "replica")}
            out = task.func(point, seed=task.seed, **task.kwargs)
            status, error = "ok", ""
            break
        except Exception as exc:  # recorded in the table, never swallowed
            errors.append(f"{type(exc).__name__}: {exc}")
            logger.debug("task %s attempt %d failed:\n%s", task.task_id, attempt, traceback.format_exc())
            out, status, error = {}, "failed", errors[-1]
    return {"task_id": task.task_id, "status": status, "error": error, "attempts": attempt,
            "observables": dict(out.get("observables", {})), "curves": dict(out.get("curves", {})),
            "wall_s": time.perf_counter() - start_wall, "cpu_s": time.process_time() - start_cpu,
            "host": os.uname().nodename, "pid": os.getpid()}


def _execute_batch(tasks: list, retries: int) -> list:
    """Run a batch of tasks one after the other on one worker: one submission, one reply."""
    return [_execute(task, retries) for task in tasks]


def _batches(todo: list, size: int | None, n_workers: int) -> list:
    """``todo`` in batches of ``size`` tasks (default: about four batches per worker, at least one task)."""
    if size is None:
        size = max(1, len(todo) // (4 * max(1, n_workers)))
    return [todo[i:i + size] for i in range(0, len(todo), size)]


def _task_row(task: Task, result: dict) -> pd.DataFrame:
    row = {"task_id": task.task_id, "index": task.index, **task.params, "seed": task.seed,
           "status": result["status"], "error": result["error"], "attempts": result["attempts"]}
    row.update(result["observables"])
    row.update({"wall_s": result["wall_s"], "cpu_s": result["cpu_s"], "host": result["host"]})
    return pd.DataFrame([row])


def _write_result(tasks_dir: Path, task: Task, result: dict) -> None:
    if result["status"] == "ok":
        for name, curve in result["curves"].items():
            frame = pd.DataFrame({"task_id": task.task_id, **{k: np.asarray(v) for k, v in curve.items()}})
            atomic_write(tasks_dir / f"{task.task_id}.{name}.parquet", lambda tmp: frame.to_parquet(tmp, index=False))
        stale = tasks_dir / f"{task.task_id}.failed.parquet"
        target = tasks_dir / f"{task.task_id}.parquet"  # written last: the "finished" marker
    else:
        stale, target = None, tasks_dir / f"{task.task_id}.failed.parquet"
    row = _task_row(task, result)
    atomic_write(target, lambda tmp: row.to_parquet(tmp, index=False))
    if stale is not None and stale.exists():
        stale.unlink()


@dataclass
class SweepResult:
    """What a run did.

    Attributes
    ----------
    table : DataFrame
        The merged tidy table (one row per task, in sweep order).
    curves : dict[str, DataFrame]
        One long table per curve family (``task_id`` + the curve's columns).
    n_tasks, n_skipped, n_run, n_failed : int
        Tasks in the sweep, found finished before the run, run now, and failed after retries.
    outdir : Path
    """

    table: pd.DataFrame
    curves: dict
    n_tasks: int
    n_skipped: int
    n_run: int
    n_failed: int
    outdir: Path


def open_client(*, scheduler: str | None = None, workers: int | None = None):
    """A Dask client: to ``scheduler`` (``tcp://host:8786``) or a new local cluster.

    The local cluster has ``workers`` processes (default: this machine's cores) of one thread each,
    no dashboard, no profiler, quiet logs. The caller closes the client (and its cluster) when done.
    """
    import dask
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            return Client(scheduler, timeout="20s")
        except (OSError, TimeoutError) as exc:
            raise ParameterError(f"cannot reach the Dask scheduler at {scheduler} ({exc}); check the address "
                                 "and that the scheduler is running") from None
    n = workers or os.cpu_count() or 1
    # no statistical profiler in the workers: its thread samples every 10 ms and costs the tasks CPU.
    # No MALLOC_TRIM_THRESHOLD_ (the nanny sets 64 KiB by default): any fixed value turns off glibc's
    # dynamic mmap threshold, so every large numpy array of a task is mmap-ed and page-faulted afresh;
    # it cost the sweep tasks 8-10 % more CPU than the same tasks in one process (bench_sweep.py).
    with dask.config.set({"distributed.worker.daemon": False, "distributed.worker.profile.enabled": False,
                          "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}):
        # no dashboard, and its HTTP server on a free port: other clusters may hold 8787
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                               silence_logs=logging.CRITICAL,  # no heartbeat noise when the cluster closes
                               scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"})
    return Client(cluster)


def run_tasks(tasks: list[Task], outdir: str | os.PathLike, *, client=None, serial: bool = False,
              retries: int = 1, progress: bool | None = None, desc: str = "tasks",
              batch_size: int | None = None) -> SweepResult:
    """Run tasks, writing each one to ``OUTDIR/tasks/`` as it finishes, skipping finished ones.

    Parameters
    ----------
    tasks : list of Task
    outdir : path
    client : distributed.Client, optional
        Where to run; required unless ``serial``.
    serial : bool
        Run in this process, in order (for tests and debugging).
    retries : int
        Retries of a failing task before it is reported as failed.
    progress : bool, optional
        Show a progress bar over tasks (default: when stderr is a terminal).
    batch_size : int, optional
        Tasks per submission to the cluster, run one after the other on one worker (default: about
        four batches per worker, so that scheduling and serialization stay a small part of short
        tasks while the last batches still balance the workers). Results are the same for any size.

    Returns
    -------
    SweepResult
        Also written: ``OUTDIR/results.parquet`` and one ``OUTDIR/<curve>.parquet`` per curve family.
    """
    if batch_size is not None and int(batch_size) < 1:
        raise ParameterError(f"batch_size must be >= 1 task, got {batch_size}")
    outdir = Path(outdir)
    tasks_dir = outdir / "tasks"
    tasks_dir.mkdir(parents=True, exist_ok=True)
    todo = [t for t in tasks if not (tasks_dir / f"{t.task_id}.parquet").exists()]
    n_skipped = len(tasks) - len(todo)
    disable = None if progress is None else not progress
    bar = progress_bar(total=len(tasks), initial=n_skipped, desc=desc, disable=disable, unit="task")
    try:
        if serial or not todo:
            for task in todo:
                _write_result(tasks_dir, task, _execute(task, retries))
                bar.update(1)
        else:
            _run_distributed(client, todo, tasks_dir, retries, bar, batch_size)
    finally:
        bar.close()
    return _merge(tasks, outdir, n_skipped=n_skipped, n_run=len(todo))


def _run_distributed(client, todo, tasks_dir, retries, bar, batch_size) -> None:
    from distributed import as_completed

    if client is None:
        raise ParameterError("run_tasks needs a Dask client unless serial=True")
    n_workers = len(client.scheduler_info().get("workers", {}))
    by_key = {}
    futures = []
    for batch in _batches(todo, batch_size, n_workers):
        key = f"hexbug-batch-{batch[0].task_id}-{len(batch)}"
        future = client.submit(_execute_batch, batch, retries, key=key, pure=False)
        by_key[future.key] = batch
        futures.append(future)
    try:
        for future in as_completed(futures):
            batch = by_key[future.key]
            if future.status == "finished":
                results = future.result()
            else:  # the worker died or the batch could not be run: report its tasks, do not drop them
                exc = future.exception()
                results = [{"task_id": task.task_id, "status": "failed", "error": f"{type(exc).__name__}: {exc}",
                            "attempts": retries + 1, "observables": {}, "curves": {}, "wall_s": np.nan,
                            "cpu_s": np.nan, "host": ""} for task in batch]
            for task, result in zip(batch, results):
                _write_result(tasks_dir, task, result)
            bar.update(len(batch))
            future.release()
    finally:
        client.cancel([f for f in futures if not f.done()])


def _merge(tasks: list[Task], outdir: Path, *, n_skipped: int, n_run: int) -> SweepResult:
    tasks_dir = outdir / "tasks"
    rows, curves = [], {}
    for task in tasks:
        done = tasks_dir / f"{task.task_id}.parquet"
        failed = tasks_dir / f"{task.task_id}.failed.parquet"
        if done.exists():
            rows.append(pd.read_parquet(done))
            for path in sorted(tasks_dir.glob(f"{task.task_id}.*.parquet")):
                name = path.name[len(task.task_id) + 1:-len(".parquet")]
                if name != "failed":
                    curves.setdefault(name, []).append(pd.read_parquet(path))
        elif failed.exists():
            rows.append(pd.read_parquet(failed))
    table = pd.concat(rows, ignore_index=True) if rows else pd.DataFrame()
    if len(table):
        table = table.sort_values("index", kind="stable").reset_index(drop=True)
    merged = {name: pd.concat(parts, ignore_index=True) for name, parts in curves.items()}
    atomic_write(outdir / "results.parquet", lambda tmp: table.to_parquet(tmp, index=False))
    for name, frame in merged.items():
        atomic_write(outdir / f"{name}.parquet", lambda tmp, f=frame: f.to_parquet(tmp, index=False))
    n_failed = int((table["status"] != "ok").sum()) if len(table) else 0
    return SweepResult(table=table, curves=merged, n_tasks=len(tasks), n_skipped=n_skipped, n_run=n_run,
                       n_failed=n_failed, outdir=outdir)

def serial_execution(*, workers: int | None, scheduler: str | None, serial: bool) -> bool:
    """Whether to run in this process: the one check of ``--workers``, ``--scheduler`` and ``--serial``.

    Examples
    --------
    >>> serial_execution(workers=0, scheduler=None, serial=False)
    True
    """
    if workers is not None and workers < 0:
        raise ParameterError(f"--workers must be >= 0 (0 = serial), got {workers}")
    if scheduler is not None and (serial or workers == 0):
        raise ParameterError("--scheduler runs on a cluster; drop --serial / --workers 0")
    return bool(serial or workers == 0)


@contextmanager
def client_for(*, client=None, scheduler: str | None = None, workers: int | None = None, serial: bool = False,
               needed: bool = True):
    """Yield the client to use (None when serial or nothing to run); closes what it opened."""
    if serial or client is not None or not needed:
        yield None if serial else client
        return
    own = open_client(scheduler=scheduler, workers=workers)
    try:
        yield own
    finally:
        cluster = own.cluster
        own.close()
        if cluster is not None and scheduler is None:
            cluster.close()


def read_results(outdir: str | os.PathLike) -> tuple[pd.DataFrame, dict[str, pd.DataFrame]]:
    """The merged table and curve families of a finished sweep folder.

    Examples
    --------
    >>> from modelfit.sweeps.sweep import parse_sweep, run_sweep
    >>> sweep = parse_sweep({"sweep": {"model": "rail", "seed": 1}, "grid": {"Pi": [2.0], "D": [0.1]},
    ...                      "run": {"duration": 50.0}})
    >>> _ = run_sweep(sweep, "sweep_out", serial=True, progress=False)
    >>> table, curves = read_results("sweep_out")
    >>> len(table), sorted(curves)
    (1, ['spectrum'])
    """
    outdir = Path(outdir)
    path = outdir / "results.parquet"
    if not path.exists():
        raise ParameterError(f"{outdir}: no results.parquet; run the sweep first")
    curves = {p.stem: pd.read_parquet(p) for p in sorted(outdir.glob("*.parquet")) if p.stem != "results"}
    return pd.read_parquet(path), curves
