"""The models a sweep can run, by name: what a task simulates, its structure keys and grid keys.

The bundled models (``ladder``, ``ladder_ramp``, ``rail``, ``cg_mode``; their tasks in :mod:`modelfit.sweeps.tasks`)
are registered here; :func:`register_model` adds another (any module-level callable
``task(point, *, seed, run, output) -> dict``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

from hexbug_tracking.lattice import DEFAULT_PRESTRETCH

from .tasks import (cg_mode_task, ladder_ramp_task, ladder_task, rail_task, resolve_cg_mode, resolve_ladder,
                    resolve_ladder_ramp, resolve_rail)

__all__ = ["ModelSpec", "MODELS", "register_model"]


@dataclass(frozen=True)
class ModelSpec:
    """A model that a sweep can run.

    Attributes
    ----------
    name : str
    task : callable
        ``task(point, *, seed, run, output) -> dict`` with keys ``observables`` (dict of scalars)
        and ``curves`` (dict name -> dict of equal-length 1-D arrays). Must be a module-level
        function (it is pickled to the workers).
    structure : dict
        Allowed ``[structure]`` keys with their defaults.
    grid : tuple of str
        Allowed ``[grid]`` keys (besides the activity keys of :data:`~modelfit.sweeps.sweep.PI_KEYS` when ``needs_pi``).
    resolve : callable, optional
        ``resolve(point, structure) -> dict``: the full physical parameters of one grid point
        (e.g. width, length, stiffness and Pi of a size-series ladder). Raises ParameterError.
    needs_pi : bool
        Whether exactly one of :data:`~modelfit.sweeps.sweep.PI_KEYS` and ``D`` are required in the grid.
    """

    name: str
    task: Callable
    structure: dict = field(default_factory=dict)
    grid: tuple = ()
    resolve: Callable | None = None
    needs_pi: bool = True


#: The registry of models by name: the bundled ones, and any added with :func:`register_model`.
MODELS: dict[str, ModelSpec] = {}


def register_model(spec: ModelSpec) -> ModelSpec:
    """Add (or replace) a model in :data:`MODELS`; returns it."""
    MODELS[spec.name] = spec
    return spec


register_model(ModelSpec("ladder", ladder_task, grid=("N",), resolve=resolve_ladder,
                         structure={"width": 2, "length": 12, "prestretch": DEFAULT_PRESTRETCH}))
register_model(ModelSpec("bending_ladder", ladder_task, grid=("width",), resolve=resolve_ladder,
                         structure={"width": 2, "length": 12, "prestretch": DEFAULT_PRESTRETCH, "bending": 0.0,
                                    "ring_radius": 0.0}))
register_model(ModelSpec("ladder_ramp", ladder_ramp_task, grid=("D",), resolve=resolve_ladder_ramp, needs_pi=False,
                         structure={"width": 2, "length": 12, "prestretch": DEFAULT_PRESTRETCH, "ramp_from": 1.0,
                                    "ramp_to": 4.0, "ramp_points": 13}))
register_model(ModelSpec("rail", rail_task, structure={"omega2": 1.0}, resolve=resolve_rail))
register_model(ModelSpec("cg_mode", cg_mode_task, structure={"omega2": 1.0}, resolve=resolve_cg_mode))
