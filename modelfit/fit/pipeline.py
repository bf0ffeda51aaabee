"""Fit ``Pi`` and ``D`` to a tracked recording: direct estimate, then through the simulator; FIT.json.

:func:`fit_tracks` puts the table on its frame grid and fits its lattice frame once, runs
:func:`modelfit.fit.direct.fit_direct` (step 1, equations of motion) and
:func:`modelfit.fit.indirect.indirect_fit` (step 2, simulator: bias correction, parametric
bootstrap, goodness of fit), and :func:`fit_document` assembles the FIT.json document. The structure
fitted (``structure=``) is the ideal network of the table's metadata (its network without bending
terms: for every file written before networks, the ideal W x L ladder), the structure measured from
the same recording (:func:`modelfit.fit.structure.infer_structure`), or a network file; the
replicas of step 2 are simulated with that very structure. Identifiability (step 3) is carried by
:class:`~modelfit.fit.estimate.Estimate`: a parameter the data cannot determine has ``value None``
(JSON ``null``), ``identifiable false``, an unbounded interval (upper bound ``null`` = infinity) and
the reason, never NaN.
"""

from __future__ import annotations

import math
import time as _time
from pathlib import Path
from dataclasses import dataclass, field

import pandas as pd

from hexbug_tracking.arrays import tracks_to_arrays
from hexbug_tracking.errors import ParameterError
from hexbug_tracking.io.files import to_json, write_json
from hexbug_tracking.io.metadata import Structure, check_exposure
from hexbug_tracking.io.network import read_network
from hexbug_tracking.lattice import SpringNetwork, normal_modes

from .direct import DirectFit, fit_direct
from .estimate import Estimate
from .indirect import IndirectFit, check_budget, indirect_fit
from .structure import infer_structure, measured_network

__all__ = ["FitResult", "fit_tracks", "fit_document", "format_fit", "write_fit_json"]


@dataclass
class FitResult:
    """Both steps of the fit, the structure fitted and the cost.

    Attributes
    ----------
    direct : DirectFit
    indirect : IndirectFit
    structure : Structure
        What the table's metadata names (W, L, prestretch, its network).
    omega1_squared : float
        Lowest eigenvalue of the fitted network's dynamical matrix (units of k, the longitudinal
        spring constant).
    seconds : float
    units : {"px", "model"}
    network : SpringNetwork
        The network fitted (spacing 1; the replicas were simulated with it).
    structure_info : dict
        Which structure was used (``used``: ``"ideal"``, ``"measured"`` or the file) and, for the
        measured one, the structure fit's summary.

    Examples
    --------
    >>> from hexbug_tracking import read_tracks, sample_data_dir
    >>> result = fit_tracks(read_tracks(sample_data_dir() / "sample_scene" / "truth.parquet"), budget=0)
    >>> result.units, round(result.omega1_squared, 6), result.indirect.n_simulations
    ('px', 0.012713, 0)
    """

    direct: DirectFit
    indirect: IndirectFit
    structure: Structure
    omega1_squared: float
    seconds: float
    units: str
    network: SpringNetwork | None = None
    structure_info: dict = field(default_factory=dict)

    @property
    def Pi(self) -> Estimate:
        return self.indirect.Pi

    @property
    def D(self) -> Estimate:
        return self.indirect.D


def fit_tracks(table: pd.DataFrame, *, budget: int = 16, seed: int = 0, separate_stiffness: bool = False,
               noise_correction: str = "auto", exposure: float | None = None, engine: str = "auto",
               structure="ideal") -> FitResult:
    """Fit the model to a tracks table (pixels and seconds, or model units).

    Parameters
    ----------
    table : DataFrame
        Tracks table (a plain one with only the tracks columns is fine: the frame rate comes from
        ``time``); its metadata names the structure (W, L, prestretch) that is fitted.
    budget : int
        Simulated replicas for step 2 (0: direct estimate only; else at least 3).
    seed : int
        Seed of the replicas.
    separate_stiffness : bool
        Separate longitudinal / transverse stiffness rates in the direct fit: a one-parameter
        correction of the ideal structure's transverse stiffness (it over-corrects the bending of real
        springs), so only with ``structure="ideal"``; a measured or given structure has its own.
    noise_correction : {"auto", "on", "off"}
        The estimator of the angular noise (see :func:`~modelfit.fit.direct.estimate_direct`):
        ``off`` is the naive one, biased by motion blur and localization noise.
    exposure : float, optional
        The camera's exposure as a fraction of the frame interval, overriding the metadata's (the
        replicas of step 2 are averaged over it; see :mod:`modelfit.fit.noise`).
    engine : str
        Simulator engine.
    structure : {"ideal", "measured"}, path or SpringNetwork
        The structure fitted: ``"ideal"`` (default) the metadata's network without bending terms (for
        today's tracks the ideal ladder; ``--prestretch`` on the command line changes its prestretch);
        ``"measured"`` the structure measured from this recording first
        (:func:`~modelfit.fit.structure.infer_structure`; its ``omega_1^2`` is in the units of the
        longitudinal spring constant); a network file (:mod:`hexbug_tracking.io.network`) or a
        network with as many nodes as the tracks.

    Returns
    -------
    FitResult

    Examples
    --------
    >>> from hexbug_tracking import read_tracks, sample_data_dir
    >>> truth = read_tracks(sample_data_dir() / "sample_scene" / "truth.parquet")
    >>> result = fit_tracks(truth[truth["frame"] < 600], budget=0)  # step 1 only
    >>> lo, hi = result.Pi.interval
    >>> bool(lo < 0.0530 < hi), round(float(result.D.value), 4), result.structure.width
    (True, 0.01, 2)
    """
    t0 = _time.perf_counter()
    budget = check_budget(budget)
    check_exposure(exposure)
    arrays = tracks_to_arrays(table)
    structure_ = arrays.metadata.structure
    network, info = fitted_network(arrays, structure, separate_stiffness=separate_stiffness, engine=engine)
    frame = arrays.lattice_frame()
    options = {"separate_stiffness": separate_stiffness, "noise_correction": noise_correction}
    direct = fit_direct(arrays, network=network, frame=frame, exposure=exposure, **options)
    indirect = indirect_fit(arrays, direct, network=network, spacing=frame.spacing, budget=budget, seed=seed,
                            engine=engine, fit_options=options)
    omega1_squared = float(normal_modes(network, k=1).omega2[0])
    return FitResult(direct, indirect, structure_, omega1_squared, _time.perf_counter() - t0, arrays.metadata.units,
                     network, info)


def fitted_network(arrays, structure="ideal", *, separate_stiffness: bool = False,
                   engine: str = "auto") -> tuple[SpringNetwork, dict]:
    """The network ``fit_tracks(structure=...)`` fits (spacing 1) and what FIT.json says about it.

    The one check of ``--structure`` and of its combination with ``--separate-stiffness``.

    Raises
    ------
    ParameterError
        An unknown keyword, a network of another size, or ``separate_stiffness`` with a structure
        other than the ideal one.

    Examples
    --------
    >>> from hexbug_tracking import read_tracks, sample_data_dir, tracks_to_arrays
    >>> arrays = tracks_to_arrays(read_tracks(sample_data_dir() / "sample_scene" / "truth.parquet"))
    >>> network, info = fitted_network(arrays, "ideal")
    >>> network.name, info["used"]
    ('ladder 2 x 12', 'ideal')
    """
    meta_network = arrays.metadata.structure.network()
    if isinstance(structure, str) and structure in ("ideal", "measured"):
        used = structure
    elif isinstance(structure, SpringNetwork):
        used = structure.name or "network"
    elif isinstance(structure, (str, Path)):
        used = str(structure)
    else:
        raise ParameterError(f"the structure (--structure) is 'ideal', 'measured' or a network file, got {structure!r}")
    if separate_stiffness and used != "ideal":
        raise ParameterError("--separate-stiffness corrects the ideal structure's transverse stiffness by one factor; "
                             f"with --structure {used} the structure has its own: drop --separate-stiffness")
    info = {"used": used}
    if structure == "ideal":
        network = meta_network.ideal()
    elif structure == "measured":
        fit = infer_structure(arrays, network=meta_network, engine=engine)
        network = measured_network(fit)
        info["structure_fit"] = {k: v for k, v in fit.to_dict().items() if k not in ("modes", "diagnostics")}
    else:
        network = structure if isinstance(structure, SpringNetwork) else read_network(structure)
        network = network.scaled(1.0)
        if network.n_nodes != meta_network.n_nodes:
            raise ParameterError(f"the network {used} has {network.n_nodes} nodes, the tracks {meta_network.n_nodes}")
    info["network"] = network.name
    return network, info


def _interval(e: Estimate):
    hi = e.interval[1]
    return [float(e.interval[0]), None if not math.isfinite(hi) else float(hi)]


def fit_document(result: FitResult) -> dict:
    """The FIT.json document (a dict with no NaN).

    Examples
    --------
    >>> from hexbug_tracking import read_tracks, sample_data_dir
    >>> doc = fit_document(fit_tracks(read_tracks(sample_data_dir() / "sample_scene" / "truth.parquet"), budget=0))
    >>> doc["interval_method"], doc["ladder"]["width"], doc["units"]["angular_diffusion"]
    ('delete-a-block jackknife of the direct estimate', 2, 'rad^2/s')
    """
    d, ind = result.direct, result.indirect
    w1 = result.omega1_squared
    pi, dd = ind.Pi, ind.D
    pi_c = 2 * (w1 + dd.value) if dd.value is not None else None
    doc = {
        "Pi": pi.value, "D": dd.value,
        "Pi_interval": _interval(pi), "D_interval": _interval(dd),
        "Pi_identifiable": pi.identifiable, "D_identifiable": dd.identifiable,
        "Pi_reason": pi.reason, "D_reason": dd.reason,
        "interval_level": 0.95,
        "interval_method": ind.interval_method,
        "direct": {"Pi": d.Pi.to_dict(), "D": d.D.to_dict()},
        "physical": {k: v.to_dict() for k, v in d.physical.items()},
        "units": d.units,
        "noise_model": d.noise.to_dict() if d.noise is not None else None,
        "ladder": {**{k: v for k, v in result.structure.to_dict().items() if k != "network"}, "omega1_squared": w1},
        "structure": {**result.structure_info, "omega1_squared": w1,
                      "omega1_squared_unit": "the longitudinal spring constant k (k/gamma = kappa)",
                      "has_bending": bool(result.network is not None and result.network.has_bending)},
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
                            "angular increments on the drift predicted from the state at t; angular noise from the "
                            "covariance-based estimator (unbiased under exposure averaging and localization noise) "
                            "or, for exact records, the variance; sampling-interval correction; delete-a-block "
                            "jackknife",
                   "step2": "indirect inference: replicas simulated with the recording's sampling, length, nodes, "
                            "exposure averaging and noise go through the same estimator; at the direct estimate: one "
                            "bias-correction step and a parametric bootstrap; when the direct estimate does not "
                            "resolve Pi: a confidence belt over a grid of Pi; Monte-Carlo goodness of fit of the "
                            "observables",
                   "separate_stiffness": "kappa_perp_factor" in d.physical},
        "belt": ind.belt or None,
        "cost": {"seconds_total": result.seconds, "seconds_direct": d.seconds, "seconds_simulator": ind.seconds,
                 "n_simulations": ind.n_simulations, "simulation": ind.simulation},
        "diagnostics": d.diagnostics,
    }
    return to_json(doc)


def format_fit(result: FitResult) -> str:
    """A few lines for the screen.

    Examples
    --------
    >>> from hexbug_tracking import read_tracks, sample_data_dir
    >>> text = format_fit(fit_tracks(read_tracks(sample_data_dir() / "sample_scene" / "truth.parquet"), budget=0))
    >>> text.splitlines()[0].startswith("Pi = 0.05")
    True
    """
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
    """Write FIT.json atomically (no NaN in it).

    Examples
    --------
    >>> import json, pathlib
    >>> from hexbug_tracking import read_tracks, sample_data_dir
    >>> result = fit_tracks(read_tracks(sample_data_dir() / "sample_scene" / "truth.parquet"), budget=0)
    >>> write_fit_json(result, "FIT.json")
    >>> sorted(json.loads(pathlib.Path("FIT.json").read_text()))[:3]
    ['D', 'D_identifiable', 'D_interval']
    """
    write_json(path, fit_document(result))
