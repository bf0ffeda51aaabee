"""Parameter sweeps and batches: the sweep file, its grid and seeds, run on the Dask runner of :mod:`modelfit.sweeps.batch`.

A *sweep file* (TOML) names a model, its structure, a grid of parameters, the number of replicas,
the run settings and the sweep seed::

    [sweep]
    model = "ladder"          # a name in MODELS: "ladder", "rail", "cg_mode", ...
    seed = 20240611           # the sweep seed (int >= 0)
    replicas = 2              # independent runs per grid point

    [structure]               # model-specific, e.g. width, length, prestretch for the ladder
    width = 2
    length = 12

    [grid]                    # a number, a list, or a range table, per key
    Pi_over_omega2 = {start = 0.5, stop = 5.0, num = 10}
    D = [1e-4, 1e-3, 1e-2]
    N = [6, 24, 54]           # ladder: N nodes at fixed aspect ratio and physical size

    [run]                     # model time units (gamma/k)
    dt = 0.01
    duration = 2000.0
    transient = 200.0

    [output]
    spectrum = true

Keys and defaults: ``[sweep]`` model, seed (required), replicas = 1, retries = 1, name, description;
``[grid]`` exactly one of ``Pi``, ``Pi_over_omega2``, ``Pi_minus_Pic`` (= (Pi - Pi_c) / omega_1^2 with
Pi_c = 2 (omega_1^2 + D)) and ``D``, plus model keys (``N`` for the ladder); ``[run]``
:data:`RUN_DEFAULTS` (dt, duration and transient in model time; save_every in steps; integrator;
engine); ``[output]`` :data:`OUTPUT_DEFAULTS` (``spectrum``: Welch spectrum of M_perp or m;
``segment``: Welch segment in model time, 0 = automatic; ``spectrum_fmax``: keep the stored
spectrum up to this frequency only, 0 = all (the peak is found on the whole spectrum); ``modes``: mean squared polarity
projections on all modes; ``density``, ``density_bins``: histogram of theta (rail); ``phase_density``: the
joint histogram of (v, theta) (rail);
``timeseries``, ``timeseries_every``: thinned series; ``trajectory``: the whole thinned
trajectory, only when asked). Every bad key or value raises :class:`ParameterError` naming it.

Every (grid point, replica) is one *task*: it simulates and reduces the run to a row of observables
plus small named curves (spectra, densities, thinned time series); whole trajectories never travel.
The task seed is drawn from a :class:`numpy.random.SeedSequence` keyed by the sweep seed, a hash of
the task's parameters as written in the file (model, structure, grid point) and its replica number, so a result does not depend on the order in
which tasks run or on where they run: serial, a :class:`~dask.distributed.LocalCluster` or an
existing cluster give bit-identical tables.

Each finished task is written at once to ``OUTDIR/tasks/`` (one small Parquet file per task and
curve); the merged tidy table ``OUTDIR/results.parquet`` (one row per task: parameters, seed,
observables, status, cost) and one Parquet file per curve family (``spectrum.parquet``, ...) are
built from those files at the end. A rerun skips the finished tasks; a failed task is retried and
then reported as a row with ``status = "failed"`` and its error, never dropped.

The model adapters (what a task computes) live in :mod:`modelfit.sweeps.tasks`, their registry in
:mod:`modelfit.sweeps.registry`; any callable ``task(point, *, seed, run, output) -> dict`` can be
plugged in with :func:`~modelfit.sweeps.registry.register_model`.
"""

from __future__ import annotations

import json
import math
import os
import tomllib
from dataclasses import dataclass
from itertools import product
from pathlib import Path

import numpy as np

from hexbug_tracking.errors import ParameterError
from hexbug_tracking.io.files import atomic_write

from .batch import SweepResult, Task, client_for, digest, run_tasks, serial_execution
from .registry import MODELS

__all__ = ["Sweep", "load_sweep", "parse_sweep", "expand_range", "expand_tasks", "task_seed", "run_sweep",
           "RUN_DEFAULTS", "OUTPUT_DEFAULTS", "PI_KEYS"]


#: Defaults of the ``[run]`` table (model time units).
RUN_DEFAULTS = {"dt": 1e-2, "duration": 1000.0, "transient": 0.0, "save_every": 10, "integrator": "euler",
                "engine": "auto"}
#: Defaults of the ``[output]`` table: which curves a task ships back besides its observables.
OUTPUT_DEFAULTS = {"spectrum": True, "segment": 0.0, "spectrum_fmax": 0.0, "modes": False, "density": False, "density_bins": 90,
                   "phase_density": False, "timeseries": False, "timeseries_every": 1, "trajectory": False}
_SECTIONS = ("sweep", "structure", "grid", "run", "output")
_SWEEP_KEYS = ("model", "seed", "replicas", "name", "description", "retries")
#: Mutually exclusive ways of giving the activity: Pi itself, Pi / omega_1^2, (Pi - Pi_c) / omega_1^2
#: with Pi_c = 2 (omega_1^2 + D) (the coarse-grained threshold, eq:eigenvalue_problem).
PI_KEYS = ("Pi", "Pi_over_omega2", "Pi_minus_Pic")


@dataclass(frozen=True)
class Sweep:
    """A validated sweep file.

    Attributes
    ----------
    name, model : str
    seed : int
    replicas : int
    structure : dict
        Model structure with defaults filled in.
    grid : dict[str, list]
        Expanded grid axes (every value a list of numbers), in file order.
    run, output : dict
        Run settings and wanted curves with defaults filled in.
    retries : int
        How many times a failing task is retried before it is reported as failed.
    source : str
        Path of the file, or ``"<string>"``.
    """

    name: str
    model: str
    seed: int
    replicas: int
    structure: dict
    grid: dict
    run: dict
    output: dict
    retries: int = 1
    description: str = ""
    source: str = "<string>"

    @property
    def n_points(self) -> int:
        """Number of grid points."""
        return math.prod(len(v) for v in self.grid.values())

    @property
    def n_tasks(self) -> int:
        """Number of tasks (grid points x replicas)."""
        return self.n_points * self.replicas


def _err(source: str, key: str, message: str) -> ParameterError:
    return ParameterError(f"{source}: {key}: {message}")


def _number(source, key, value, *, minimum=None, strict=False, integer=False):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _err(source, key, f"expected a number, got {value!r}")
    if integer and not float(value).is_integer():
        raise _err(source, key, f"expected an integer, got {value!r}")
    if not math.isfinite(value):
        raise _err(source, key, f"expected a finite number, got {value!r}")
    if minimum is not None and (value < minimum or (strict and value == minimum)):
        raise _err(source, key, f"must be {'>' if strict else '>='} {minimum}, got {value!r}")
    return int(value) if integer else value


def expand_range(spec: dict, *, key: str = "range", source: str = "<string>") -> list[float]:
    """The values of a range table.

    Parameters
    ----------
    spec : dict
        ``{start, stop, num[, spacing = "linear" | "log"]}`` (both ends included) or
        ``{start, stop, step}`` (``stop`` included when it falls on the grid, to 1e-9 of a step).
    key, source : str
        Names used in error messages.

    Returns
    -------
    list of float
    """
    allowed = {"start", "stop", "num", "step", "spacing"}
    unknown = sorted(set(spec) - allowed)
    if unknown:
        raise _err(source, f"{key}.{unknown[0]}", "unknown range key (use start, stop and num or step, spacing)")
    if "start" not in spec or "stop" not in spec:
        raise _err(source, key, "a range needs start and stop")
    start = _number(source, f"{key}.start", spec["start"])
    stop = _number(source, f"{key}.stop", spec["stop"])
    if ("num" in spec) == ("step" in spec):
        raise _err(source, key, "a range needs exactly one of num and step")
    spacing = spec.get("spacing", "linear")
    if spacing not in ("linear", "log"):
        raise _err(source, f"{key}.spacing", f"must be 'linear' or 'log', got {spacing!r}")
    if "num" in spec:
        num = _number(source, f"{key}.num", spec["num"], minimum=1, integer=True)
        if spacing == "log":
            if start <= 0 or stop <= 0:
                raise _err(source, key, "a log range needs start > 0 and stop > 0")
            values = np.geomspace(start, stop, num)
        else:
            values = np.linspace(start, stop, num)
    else:
        if spacing != "linear":
            raise _err(source, f"{key}.spacing", "a range with step is linear; use num for a log range")
        step = _number(source, f"{key}.step", spec["step"])
        if step == 0 or (stop - start) * step < 0:
            raise _err(source, f"{key}.step", f"step {step} never goes from {start} to {stop}")
        count = int(math.floor((stop - start) / step + 1e-9)) + 1
        values = start + step * np.arange(count)
    return [float(v) for v in values]


def _axis(source, key, value, *, minimum=None, integer=False) -> list:
    if isinstance(value, dict):
        values = expand_range(value, key=f"grid.{key}", source=source)
    elif isinstance(value, list):
        values = value
    else:
        values = [value]
    if not values:
        raise _err(source, f"grid.{key}", "an empty list leaves nothing to run")
    out = [_number(source, f"grid.{key}", v, minimum=minimum, integer=integer) for v in values]
    if len(set(out)) != len(out):
        raise _err(source, f"grid.{key}", f"repeated values {out}; use replicas for repeats")
    return out


def parse_sweep(data: dict, *, source: str = "<string>") -> Sweep:
    """Validate a parsed sweep file (a dict as from :mod:`tomllib`) and fill in defaults.

    Raises
    ------
    ParameterError
        Naming the offending key: an unknown section or key, a wrong type, a non-physical value
        (negative D or Pi, dt <= 0, duration shorter than dt, ...), an unknown model.
    """
    unknown = sorted(set(data) - set(_SECTIONS))
    if unknown:
        raise _err(source, unknown[0], f"unknown section (allowed: {', '.join(_SECTIONS)})")
    for name in _SECTIONS:
        if name in data and not isinstance(data[name], dict):
            raise _err(source, name, "must be a table ([name] ...)")
    head = data.get("sweep", {})
    for key in sorted(set(head) - set(_SWEEP_KEYS)):
        raise _err(source, f"sweep.{key}", f"unknown key (allowed: {', '.join(_SWEEP_KEYS)})")
    models = MODELS
    if "model" not in head:
        raise _err(source, "sweep.model", f"missing; name one of {', '.join(sorted(models))}")
    model = head["model"]
    if model not in models:
        raise _err(source, "sweep.model", f"unknown model {model!r}; use one of {', '.join(sorted(models))}")
    spec = models[model]
    if "seed" not in head:
        raise _err(source, "sweep.seed", "missing; give an integer >= 0 so that the sweep can be reproduced")
    seed = _number(source, "sweep.seed", head["seed"], minimum=0, integer=True)
    replicas = _number(source, "sweep.replicas", head.get("replicas", 1), minimum=1, integer=True)
    retries = _number(source, "sweep.retries", head.get("retries", 1), minimum=0, integer=True)

    structure = dict(spec.structure)
    for key, value in data.get("structure", {}).items():
        if key not in spec.structure:
            raise _err(source, f"structure.{key}",
                       f"unknown key for model {model!r} (allowed: {', '.join(spec.structure) or 'none'})")
        default = spec.structure[key]
        structure[key] = _number(source, f"structure.{key}", value, minimum=0, strict=True,
                                 integer=isinstance(default, int))

    raw_grid = data.get("grid", {})
    allowed = tuple(spec.grid) + (PI_KEYS + ("D",) if spec.needs_pi else ())
    grid = {}
    for key, value in raw_grid.items():
        if key not in allowed:
            raise _err(source, f"grid.{key}", f"unknown key for model {model!r} (allowed: {', '.join(allowed)})")
        integer = key == "N"
        minimum = None if key == "Pi_minus_Pic" else 0
        grid[key] = _axis(source, key, value, minimum=minimum, integer=integer)
    if spec.needs_pi:
        given = [k for k in PI_KEYS if k in grid]
        if len(given) != 1:
            raise _err(source, "grid.Pi", f"give exactly one of {', '.join(PI_KEYS)} (got {given or 'none'})")
        if "D" not in grid:
            raise _err(source, "grid.D", "missing; give the noise amplitude(s) D >= 0")

    run = dict(RUN_DEFAULTS)
    for key, value in data.get("run", {}).items():
        if key not in RUN_DEFAULTS:
            raise _err(source, f"run.{key}", f"unknown key (allowed: {', '.join(RUN_DEFAULTS)})")
        run[key] = value
    run["dt"] = _number(source, "run.dt", run["dt"], minimum=0, strict=True)
    run["duration"] = _number(source, "run.duration", run["duration"], minimum=0, strict=True)
    run["transient"] = _number(source, "run.transient", run["transient"], minimum=0)
    run["save_every"] = _number(source, "run.save_every", run["save_every"], minimum=1, integer=True)
    if run["integrator"] not in ("euler", "heun"):
        raise _err(source, "run.integrator", f"must be 'euler' or 'heun', got {run['integrator']!r}")
    if run["engine"] not in ("auto", "numpy", "numba"):
        raise _err(source, "run.engine", f"must be 'auto', 'numpy' or 'numba', got {run['engine']!r}")
    if run["duration"] < 2 * run["dt"] * run["save_every"]:
        raise _err(source, "run.duration", f"{run['duration']} is shorter than two saved samples "
                   f"(dt * save_every = {run['dt'] * run['save_every']})")

    output = dict(OUTPUT_DEFAULTS)
    for key, value in data.get("output", {}).items():
        if key not in OUTPUT_DEFAULTS:
            raise _err(source, f"output.{key}", f"unknown key (allowed: {', '.join(OUTPUT_DEFAULTS)})")
        default = OUTPUT_DEFAULTS[key]
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise _err(source, f"output.{key}", f"expected true or false, got {value!r}")
        else:
            value = _number(source, f"output.{key}", value, minimum=0 if key in ("segment", "spectrum_fmax") else 1,
                            integer=isinstance(default, int))
        output[key] = value
    if output["segment"] > run["duration"]:
        raise _err(source, "output.segment", f"Welch segment {output['segment']} is longer than the run "
                   f"duration {run['duration']}")
    name = head.get("name", Path(source).stem if source != "<string>" else "sweep")
    sweep = Sweep(name=str(name), model=model, seed=seed, replicas=replicas, structure=structure, grid=grid,
                  run=run, output=output, retries=retries, description=str(head.get("description", "")),
                  source=source)
    for point in _points(sweep):  # resolve every grid point once, so that bad ones fail now
        _resolve(sweep, point)
    return sweep


def load_sweep(path: str | os.PathLike) -> Sweep:
    """Read and validate a sweep file (TOML). Raises ParameterError on a bad file.

    Examples
    --------
    >>> from hexbug_tracking.io.bundled import source_root
    >>> sweep = load_sweep(source_root() / "sweeps" / "smoke.toml")
    >>> sweep.model, sweep.n_points, sweep.n_tasks
    ('ladder', 3, 6)
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ParameterError(f"{path}: cannot read the sweep file ({exc.strerror}); check the path") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{path}: not valid TOML ({exc})") from None
    return parse_sweep(data, source=str(path))


def _points(sweep: Sweep):
    keys = list(sweep.grid)
    for values in product(*(sweep.grid[k] for k in keys)):
        yield dict(zip(keys, values))


def _resolve(sweep: Sweep, point: dict) -> dict:
    spec = MODELS[sweep.model]
    full = dict(sweep.structure)
    full.update(point)
    if spec.resolve is not None:
        try:
            full = spec.resolve(full)
        except ParameterError as exc:
            raise ParameterError(f"{sweep.source}: grid point {point}: {exc}") from None
    return full


def task_seed(sweep_seed: int, params: dict, replica: int) -> int:
    """The seed of one task: a 63-bit integer from ``SeedSequence(sweep_seed, spawn_key=(hash(params), replica))``.

    It depends only on the sweep seed, the task's physical parameters (a SHA-256 of their canonical
    JSON) and the replica number, never on the order or place the tasks run.
    """
    words = [int(params_hash, 16) for params_hash in _chunks(digest(params)[:32], 8)]
    sequence = np.random.SeedSequence(int(sweep_seed), spawn_key=(*words, int(replica)))
    return int(sequence.generate_state(1, np.uint64)[0] >> np.uint64(1))


def _chunks(text: str, size: int):
    return [text[i:i + size] for i in range(0, len(text), size)]

def _non_default(settings: dict, defaults: dict) -> dict:
    """The settings that differ from their defaults: a new option, or a default written out, keeps task ids."""
    return {k: v for k, v in settings.items() if k not in defaults or v != defaults[k]}


def expand_tasks(sweep: Sweep) -> list[Task]:
    """All tasks of a sweep: grid points (in file order, last key fastest) x replicas."""
    spec = MODELS[sweep.model]
    tasks = []
    for point in _points(sweep):
        physical = _resolve(sweep, point)
        # seeds and ids hash the parameters exactly as written (not derived floats such as an
        # eigenvalue), so that every machine computes the same ones
        given = {"model": sweep.model, "structure": sweep.structure, "point": point}
        for replica in range(sweep.replicas):
            seed = task_seed(sweep.seed, given, replica)
            task_id = digest({**given, "replica": replica, "seed": seed,
                               "run": _non_default(sweep.run, RUN_DEFAULTS),
                               "output": _non_default(sweep.output, OUTPUT_DEFAULTS)})[:16]
            params = {"model": sweep.model, **physical, "replica": replica}
            tasks.append(Task(task_id=task_id, index=len(tasks), params=params, seed=seed, func=spec.task,
                              kwargs={"run": sweep.run, "output": sweep.output}))
    return tasks

def run_sweep(sweep: Sweep | str | os.PathLike, outdir: str | os.PathLike, *, client=None,
              scheduler: str | None = None, workers: int | None = None, serial: bool = False,
              progress: bool | None = None, batch_size: int | None = None) -> SweepResult:
    """Run a sweep (a :class:`Sweep` or the path of a sweep file) into ``outdir``.

    Parameters
    ----------
    sweep : Sweep or path
    outdir : path
        Output folder: ``results.parquet``, one Parquet per curve family, ``tasks/``, ``sweep.json``.
    client : distributed.Client, optional
        An open client to use (not closed here).
    scheduler : str, optional
        Address of an existing Dask scheduler, e.g. ``tcp://host:8786``.
    workers : int, optional
        Worker processes of the local cluster (default: the machine's cores); ``0`` runs serially.
    serial : bool
        Run in this process.
    progress : bool, optional
        Progress bar over tasks.
    batch_size : int, optional
        Tasks per submission to the cluster (default: about four batches per worker; see
        :func:`modelfit.sweeps.batch.run_tasks`).

    Returns
    -------
    SweepResult

    Examples
    --------
    >>> sweep = parse_sweep({"sweep": {"model": "rail", "seed": 1}, "grid": {"Pi": [0.5, 2.0], "D": [0.1]},
    ...                      "run": {"duration": 50.0}})
    >>> result = run_sweep(sweep, "sweep_out", serial=True, progress=False)
    >>> result.n_tasks, result.n_failed, sorted(result.table["Pi"])
    (2, 0, [0.5, 2.0])
    """
    if not isinstance(sweep, Sweep):
        sweep = load_sweep(sweep)
    serial = serial_execution(workers=workers, scheduler=scheduler, serial=serial)
    outdir = Path(outdir)
    tasks = expand_tasks(sweep)
    outdir.mkdir(parents=True, exist_ok=True)
    description = {"name": sweep.name, "model": sweep.model, "seed": sweep.seed, "replicas": sweep.replicas,
                   "structure": sweep.structure, "grid": sweep.grid, "run": sweep.run, "output": sweep.output,
                   "source": sweep.source, "n_tasks": len(tasks)}
    atomic_write(outdir / "sweep.json", lambda tmp: Path(tmp).write_text(json.dumps(description, indent=1)))
    pending = [t for t in tasks if not (outdir / "tasks" / f"{t.task_id}.parquet").exists()]
    with client_for(client=client, scheduler=scheduler, workers=workers, serial=serial, needed=bool(pending)) as c:
        return run_tasks(tasks, outdir, client=c, serial=serial or c is None, retries=sweep.retries,
                         progress=progress, desc=sweep.name, batch_size=batch_size)
