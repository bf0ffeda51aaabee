"""Model side of the active-ladder suite: simulator, theory, fits, synthetic scenes, sweeps, benchmarks.

The public functions are importable from here (``from modelfit import fit_tracks``); they are
imported on first use, so that importing the package (and ``hexbug --help``) stays fast. The
subpackages and their import rules are in docs/architecture.md: :mod:`modelfit.model` (the N-body
ladder, the rail, the paper's theory), :mod:`modelfit.fit`, :mod:`modelfit.scenes`,
:mod:`modelfit.sweeps`, :mod:`modelfit.bench`, and the ``hexbug`` command (:mod:`modelfit.cli`).
"""

from __future__ import annotations

from hexbug_tracking.lazy import lazy_exports

#: Public name -> module that defines it (imported on first access).
_API = {
    # the model
    "simulate_ladder": "model.simulate", "trajectory_to_tracks": "model.simulate", "Trajectory": "model.simulate",
    "stability_bound": "model.simulate", "force_balance": "model.simulate",
    "simulate_rail": "model.rail", "integrate_coarse_mode": "model.rail", "coarse_mode_limit_cycle": "model.rail",
    "critical_activity": "model.theory", "eigenvalues": "model.theory", "onset_frequency": "model.theory",
    "normal_form": "model.theory", "rail_theta0": "model.theory", "rail_theta1": "model.theory",
    "rail_density": "model.theory", "rail_current": "model.theory",
    # fits
    "fit_tracks": "fit.pipeline", "FitResult": "fit.pipeline", "fit_document": "fit.pipeline",
    "format_fit": "fit.pipeline", "write_fit_json": "fit.pipeline", "fit_direct": "fit.direct",
    "Estimate": "fit.estimate", "compare_figures": "fit.compare",
    "infer_structure": "fit.structure", "write_structure": "fit.structure_files",
    "format_structure": "fit.structure_files",
    # synthetic recordings
    "load_scene": "scenes.scene", "parse_scene": "scenes.scene", "make_scene": "scenes.recording",
    "scene_video": "scenes.recording", "render_tracks": "scenes.recording",
    # sweeps, batches, the paper report, benchmarks, the demo
    "load_sweep": "sweeps.sweep", "run_sweep": "sweeps.sweep", "read_results": "sweeps.batch",
    "track_batch": "sweeps.videos", "write_report": "sweeps.report", "run_bench": "bench.run",
    "run_demo": "demo",
}

__all__ = list(_API)


__getattr__, __dir__ = lazy_exports(__name__, _API, globals())
