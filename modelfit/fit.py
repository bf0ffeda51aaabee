"""Fit ``Pi`` and ``D`` to a tracked recording: direct estimate, then through the simulator; FIT.json.

``fit_tracks`` runs :func:`modelfit.fit_direct.fit_direct` (step 1, equations of motion) and
:func:`modelfit.fit_indirect.indirect_fit` (step 2, simulator: bias correction, parametric
bootstrap, goodness of fit) and assembles the FIT.json document. Identifiability (step 3) is carried
by :class:`~modelfit.fit_direct.Estimate`: a parameter the data cannot determine has ``value None``
(JSON ``null``), ``identifiable false``, an unbounded interval (upper bound ``null`` = infinity) and
the reason, never NaN.
"""

from __future__ import annotations

import json
import math
import time as _time
from dataclasses import dataclass

import numpy as np
import pandas as pd

from hexbug_tracking.lattice import Ladder, normal_modes

from .fit_direct import DirectFit, Estimate, fit_direct
from .fit_indirect import IndirectFit, indirect_fit

__all__ = ["FitResult", "fit_tracks", "fit_document", "format_fit", "write_fit_json"]


@dataclass
class FitResult:
    """Both steps of the fit and their cost."""

    direct: DirectFit
    indirect: IndirectFit
    width: int
    length: int
    prestretch: float
    seconds: float
    units: str

    @property
    def Pi(self) -> Estimate:
        return self.indirect.Pi

    @property
    def D(self) -> Estimate:
        return self.indirect.D


def fit_tracks(table: pd.DataFrame, *, width: int, length: int, prestretch: float = 1.28, budget: int = 16,
               seed: int = 0, separate_stiffness: bool = False, noise_correction: str = "auto",
               engine: str = "auto") -> FitResult:
    """Fit the model to a tracks table (pixels and seconds, or model units).

    Parameters
    ----------
    table : DataFrame
        Tracks table (a plain one with only the tracks columns is fine: dt from ``time``).
    width, length : int
        W and L of the ladder.
    prestretch : float
        ``alpha`` of the ideal ladder.
    budget : int
        Simulated replicas for step 2 (0: direct estimate only).
    seed : int
        Seed of the replicas.
    separate_stiffness : bool
        Separate longitudinal / transverse stiffness rates in the direct fit.
    noise_correction : {"auto", "on", "off"}
        Localization-noise correction of the angular statistics.
    engine : str
        Simulator engine.

    Returns
    -------
    FitResult
    """
    t0 = _time.perf_counter()
    options = {"separate_stiffness": separate_stiffness, "noise_correction": noise_correction}
    direct = fit_direct(table, width=width, length=length, prestretch=prestretch, **options)
    indirect = indirect_fit(table, width=width, length=length, prestretch=prestretch, budget=budget, seed=seed,
                            direct=direct, engine=engine, fit_options=options)
    units = "model" if table.attrs.get("units") == "model" else "px"
    return FitResult(direct, indirect, width, length, prestretch, _time.perf_counter() - t0, units)


def _interval(e: Estimate):
    hi = e.interval[1]
    return [float(e.interval[0]), None if not math.isfinite(hi) else float(hi)]


def _clean(obj):
    """JSON-ready: numpy scalars to Python, NaN/inf to None (never NaN in FIT.json)."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def fit_document(result: FitResult) -> dict:
    """The FIT.json document (a dict with no NaN)."""
    d, ind = result.direct, result.indirect
    w1 = float(normal_modes(Ladder(result.width, result.length, result.prestretch)).omega2[0])
    pi, dd = ind.Pi, ind.D
    pi_c = 2 * (w1 + dd.value) if dd.value is not None else None
    doc = {
        "Pi": pi.value, "D": dd.value,
        "Pi_interval": _interval(pi), "D_interval": _interval(dd),
        "Pi_identifiable": pi.identifiable, "D_identifiable": dd.identifiable,
        "Pi_reason": pi.reason, "D_reason": dd.reason,
        "interval_level": 0.95,
        "interval_method": ("parametric bootstrap through the simulator (normal in log)" if ind.n_simulations
                            else "delete-a-block jackknife of the direct estimate"),
        "direct": {"Pi": d.Pi.to_dict(), "D": d.D.to_dict()},
        "physical": {k: v.to_dict() for k, v in d.physical.items()},
        "units": {**d.units, "D_r": f"rad^2 per {d.units.get('time', 's')}"},
        "ladder": {"width": result.width, "length": result.length, "prestretch": result.prestretch,
                   "omega1_squared": w1},
        "theory": {"Pi_c": pi_c, "Pi_over_Pi_c": (pi.value / pi_c) if (pi_c and pi.value) else None,
                   "onset_angular_frequency_model": math.sqrt(w1 * dd.value) if dd.value else None,
                   "onset_frequency": (math.sqrt(w1 * dd.value) * d.physical["kappa"].value / (2 * math.pi)
                                       if dd.value and d.physical["kappa"] else None),
                   "onset_frequency_unit": f"cycles per {d.units.get('time', 's')}",
                   "note": "Pi_c = 2 (omega_1^2 + D), onset Omega = omega_1 sqrt(D) (coarse-grained model, model units)"},
        "goodness_of_fit": {k: v for k, v in ind.goodness_of_fit.items() if k != "replica_statistics"},
        "observables": ind.observables,
        "bias_correction": ind.bias,
        "method": {"step1": "direct: output-error fit of the position equation in the normal-mode basis (exact "
                            "per-mode response to the measured polarities, first-order hold) + regression of the "
                            "angular increments on the drift predicted from the state at t, with localization-noise "
                            "(lag-1 autocovariance) and sampling-interval corrections; delete-a-block jackknife",
                   "step2": "indirect inference: one bias-correction step from replicas simulated at the direct "
                            "estimate with the recording's sampling, length, nodes and noise; parametric bootstrap; "
                            "Monte-Carlo goodness of fit of the observables",
                   "separate_stiffness": "kappa_perp_factor" in d.physical},
        "cost": {"seconds_total": result.seconds, "seconds_direct": d.seconds, "seconds_simulator": ind.seconds,
                 "n_simulations": ind.n_simulations, "simulation": ind.simulation},
        "diagnostics": d.diagnostics,
    }
    return _clean(doc)


def format_fit(result: FitResult) -> str:
    """A few lines for the screen."""
    d, ind = result.direct, result.indirect
    lines = [f"Pi = {ind.Pi}", f"D  = {ind.D}"]
    phys = "  ".join(f"{k} = {v.value:.4g} {v.unit}".rstrip() if v else f"{k}: not identifiable"
                     for k, v in d.physical.items() if k in ("v0", "kappa", "l_a", "D_r", "kappa_perp_factor"))
    lines.append("physical: " + phys)
    lines.append(f"direct estimate: Pi = {d.Pi}; D = {d.D}")
    gof = ind.goodness_of_fit.get("verdict")
    if gof:
        lines.append("goodness of fit: " + gof)
    for w in d.diagnostics.get("warnings", []):
        lines.append("warning: " + w)
    lines.append(f"cost: {result.seconds:.1f} s, {ind.n_simulations} simulations")
    return "\n".join(lines)


def write_fit_json(result: FitResult, path) -> None:
    """Write FIT.json atomically."""
    from pathlib import Path

    from hexbug_tracking.tracks import atomic_write

    doc = fit_document(result)
    atomic_write(path, lambda tmp: Path(tmp).write_text(json.dumps(doc, indent=1, allow_nan=False)))

