"""The fit on tracked video: accuracy and coverage of its intervals, end to end, against exact truth.

Run ``python benchmarks/bench_fit_video.py [--quick | --full]`` (or ``main(quick, outdir, full)`` from
``hexbug bench``). For each regime and exposure, and each seed, a camera-like scene is rendered
(``hexbug scene``: H.264 compression, optical blur, sensor noise, motion blur over the exposure),
tracked (``hexbug track``, the exposure given as a lab would) and fitted three ways:

- ``camera``: ``hexbug fit`` as it is (covariance-based estimator, replicas recorded like the camera);
- ``naive``: the plain variance of the angle increments and replicas without exposure averaging
  (``--noise-correction off --exposure 0``): what a fit that ignores the camera gives;
- ``truth``: the same fit of the scene's exact ``truth.parquet`` (no camera at all: its states are the
  instants at the middle of each exposure, its exposure 0): the reference
  accuracy of these seeds.

Frames of 640 x 368 pixels at 5 px/cm (rings of 14 px outer radius, inside the tracker's range of
10-60 px), 30 frames per second. Regimes: ``nica``, the noise-induced oscillation of the paper's W = 2, L = 12 ladder
(Pi / omega_1^2 = 4.17, D = 1e-2), and ``rotation``, the collective rotation far above threshold
(Pi / omega_1^2 = 100, D = 1e-2), filmed so that the polarities turn about a tenth of a turn between
frames; and ``rotation_q95``, the same encoded at quality 95 (x264 crf 18, "visually lossless") instead of
81 (crf 23, x264's default): in the rotation the errors of the codec's inter-frame prediction, which
correlate with the fast turns, are what biases the fit (one seed at exposure 0: Pi +3.3 % at quality
81, +1.8 % at 95, +0.3 % lossless, the truth table's -0.3 %). Exposures 0, 0.5 and 1.0 of the frame
interval.

Writes ``fit_video.csv`` (one row per seed and fit), ``fit_video_summary.csv`` (per regime, exposure
and fit: the median |relative error| of Pi and D, the coverage of the 95 % intervals with its
Clopper-Pearson 95 % band, the fraction of fits the goodness-of-fit check flags) and ``fit_video.png``
into ``outdir``. ``--full`` runs 34 seeds per (regime, exposure), i.e. 102 fits per regime, of 3000
frames each, budget 16 (about 8 hours on 2 cores); the default 4 seeds of 1500 frames; ``--quick`` one seed of 600 frames;
``--seeds N --regimes NAME ...`` another number of seeds of some regimes.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # two workers on two cores: BLAS threads would oversubscribe them

import argparse
import importlib
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd

__all__ = ["main", "REGIMES", "EXPOSURES", "scene_of"]

#: Exposures (fractions of the frame interval) of the camera.
EXPOSURES = (0.0, 0.5, 1.0)
#: Nodes of the W = 2, L = 12 ladder every scene films.
NODES = 24
#: Median of |x| for a standard normal x: a median |error| is this times the standard error.
MEDIAN_ABS_NORMAL = 0.6744897501960817
#: Dynamics and filming of each regime (the rest of the scene is shared).
REGIMES = {
    "nica": {"dynamics": {"Pi_over_omega1_sq": 4.17, "D": 1e-2},
             "camera": {"model_time_per_second": 150.0}, "structure": {"self_alignment_length_cm": 1.0}},
    "rotation": {"dynamics": {"Pi_over_omega1_sq": 100.0, "D": 1e-2},
                 "camera": {"model_time_per_second": 90.0}, "structure": {"self_alignment_length_cm": 0.12}},
    # the same rotation at quality 95 (crf 18, x264's "visually lossless"; the others 81, crf 23)
    "rotation_q95": {"dynamics": {"Pi_over_omega1_sq": 100.0, "D": 1e-2},
                      "camera": {"model_time_per_second": 90.0, "quality": 95},
                      "structure": {"self_alignment_length_cm": 0.12}},
}
#: Fits of each video, and the options that make each.
FITS = {"camera": {}, "naive": {"noise_correction": "off", "exposure": 0.0}, "truth": {}}


def scene_of(regime: str, exposure: float, seed: int, frames: int) -> dict:
    """The scene (as a dict for :func:`modelfit.parse_scene`) of one seed of a setting."""
    r = REGIMES[regime]
    fps = 30.0
    effects = [{"type": "gaussian_blur", "sigma_px": 0.6}, {"type": "sensor_noise", "sigma": 2.0}]
    if exposure > 0:
        effects.append({"type": "motion_blur", "exposure": exposure, "samples": 5})
    return {"structure": {"width": 2, "length": 12, **r["structure"]},
            "dynamics": {"dt": 1e-2, "duration": (frames - 1) * r["camera"]["model_time_per_second"] / fps,
                         "burn_in": 1000.0, "seed": seed, **r["dynamics"]},
            "camera": {"resolution": [640, 368], "px_per_cm": 5.0, "fps": fps, "quality": 81, "seed": seed,
                       **r["camera"]},
            "effects": effects}


def one_seed(job) -> list[dict]:
    """Render, track and fit one seed of a setting; one row per fit."""
    regime, exposure, seed, frames, budget = job
    from hexbug_tracking.arrays import tracks_to_arrays
    from hexbug_tracking.io.tracks import read_tracks
    from hexbug_tracking.track import track_video
    from modelfit.fit.pipeline import fit_tracks
    from modelfit.scenes.recording import make_scene
    from modelfit.scenes.scene import parse_scene

    scene = parse_scene(scene_of(regime, exposure, seed, frames), source=f"{regime} e={exposure} seed {seed}")
    truth_pi, truth_d = scene.dynamics["Pi"], scene.dynamics["D"]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        c0 = time.process_time()
        paths = make_scene(scene, tmp, progress=False)
        c1 = time.process_time()
        tracks = track_video(paths["video"], width=2, length=12, exposure=exposure, progress=False)
        c2 = time.process_time()
        truth = read_tracks(paths["truth"])
        a, b = tracks_to_arrays(tracks), tracks_to_arrays(truth)
        err = np.hypot(*(a.positions - b.positions).transpose(2, 0, 1))
        th_err = np.degrees(np.abs(np.angle(np.exp(1j * (a.theta - b.theta)))))
        track = {"track_rmse_px": float(np.sqrt(np.nanmean(err ** 2))), "track_theta_rmse_deg":
                 float(np.sqrt(np.nanmean(th_err ** 2))), "track_found": float(np.isfinite(err).mean()),
                 "render_cpu_s": c1 - c0, "track_cpu_s": c2 - c1}
        for name, options in FITS.items():
            t0 = time.process_time()
            result = fit_tracks(truth if name == "truth" else tracks, budget=budget, seed=seed, **options)
            row = {"regime": regime, "exposure": exposure, "seed": seed, "frames": frames, "budget": budget,
                   "fit": name, "Pi_true": truth_pi, "D_true": truth_d, "fit_cpu_s": time.process_time() - t0,
                   "method": result.indirect.interval_method,
                   "gof_flagged": not result.indirect.goodness_of_fit.get("model_describes_data", True), **track}
            for q in ("Pi", "D"):
                est = getattr(result, q)
                row[q] = est.value if est else np.nan
                row[f"{q}_lo"], row[f"{q}_hi"] = est.interval
            rows.append({**row, **_noise_floor(result)})
    return rows


def _noise_floor(result) -> dict:
    """The fit's angular noise, its ratio to a frame's diffusion, and the precision bound of D its
    noise model sets (:func:`modelfit.fit.noise.noise_precision_bound`: for the covariance estimator
    the tracking error's autocovariances free up to the lag its long-run variance allows for; 1 for
    the variance, which assumes no noise)."""
    from modelfit.fit._kernels import ANGLE_LAGS
    from modelfit.fit.noise import noise_precision_bound

    noise, d_r = result.direct.noise, result.direct.physical["D_r"].value
    sigma = noise.sigma_theta if noise is not None and np.isfinite(noise.sigma_theta) else 0.0
    ratio = sigma ** 2 / (d_r * result.direct.diagnostics["dt"])
    covariance = noise is not None and noise.estimator == "covariance"
    bound = noise_precision_bound(ratio, noise.exposure, error_lags=ANGLE_LAGS - 1) if covariance else 1.0
    return {"sigma_theta_deg": float(np.degrees(sigma)), "noise_ratio": ratio, "D_bound": bound}


def clopper_pearson(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Exact binomial confidence band of a coverage of k hits in n."""
    from scipy import stats

    a = (1 - level) / 2
    lo = 0.0 if k == 0 else float(stats.beta.ppf(a, k, n - k + 1))
    hi = 1.0 if k == n else float(stats.beta.ppf(1 - a, k + 1, n - k))
    return lo, hi


def summarize(rows: pd.DataFrame) -> pd.DataFrame:
    """Per regime, exposure (and pooled over exposures) and fit: median |error|, coverage and its band."""
    out = []
    pooled = rows.assign(exposure="all")
    for (regime, exposure, fit), g in pd.concat([rows.astype({"exposure": object}), pooled]).groupby(
            ["regime", "exposure", "fit"], sort=False):
        rec = {"regime": regime, "exposure": exposure, "fit": fit, "n": len(g),
               "gof_flagged": float(g["gof_flagged"].mean())}
        for q in ("Pi", "D"):
            truth = g[f"{q}_true"]
            rec[f"median_abs_err_{q}"] = float(np.nanmedian(np.abs(g[q] / truth - 1)))
            hits = int(((g[f"{q}_lo"] <= truth) & (truth <= g[f"{q}_hi"])).sum())
            lo, hi = clopper_pearson(hits, len(g))
            rec[f"coverage_{q}"] = hits / len(g)
            rec[f"coverage_{q}_band"] = f"[{lo:.2f}, {hi:.2f}]"
            rec[f"coverage_{q}_consistent"] = bool(lo <= 0.95 <= hi)
        # the least median |error| of D any estimator of these increments can have: the exact records'
        # (the variance of (frames - 1) x nodes Gaussian increments) times the camera's noise bound
        increments = (g["frames"] - 1) * NODES
        rec["median_abs_err_D_floor"] = float(np.nanmedian(MEDIAN_ABS_NORMAL * np.sqrt(2 / increments) * g["D_bound"]))
        out.append(rec)
    table = pd.DataFrame(out)
    for col, q in (("Pi", "Pi"), ("D", "D"), ("D_floor", "D")):  # relative to the same seeds' exact truth
        ref = table[table.fit == "truth"].set_index(["regime", "exposure"])[f"median_abs_err_{q}"]
        table[f"err_{col}_vs_truth"] = [v / ref.get((r, e), np.nan) for v, r, e in
                                        zip(table[f"median_abs_err_{col}"], table.regime, table.exposure)]
    return table


def _figure(summary: pd.DataFrame, path: Path) -> None:
    from matplotlib.figure import Figure

    regimes = [r for r in REGIMES if (summary.regime == r).any()]
    fig = Figure(figsize=(11, 3.5 * len(regimes)), layout="constrained")
    axes = fig.subplots(len(regimes), 2, squeeze=False)
    colours = {"camera": "#1b9e77", "naive": "#d95f02", "truth": "#7570b3"}
    per = summary[summary.exposure != "all"]
    for col, q in enumerate(("Pi", "D")):
        for row, regime in enumerate(regimes):
            ax = axes[row, col]
            g = per[per.regime == regime]
            for k, (fit, h) in enumerate(g.groupby("fit", sort=False)):
                x = np.arange(len(h)) + (k - 1) * 0.22
                bands = np.array([[float(v) for v in b.strip("[]").split(",")] for b in h[f"coverage_{q}_band"]])
                cov = h[f"coverage_{q}"].to_numpy()
                ax.errorbar(x, cov, yerr=[cov - bands[:, 0], bands[:, 1] - cov], fmt="o", color=colours[fit],
                            capsize=3, label=f"{fit} (median |err| " + ", ".join(
                                f"{v:.3f}" for v in h[f"median_abs_err_{q}"]) + ")")
            ax.axhline(0.95, color="0.3", ls="--", lw=1)
            ax.set_xticks(range(len(EXPOSURES)), [f"exposure {e:g}" for e in EXPOSURES])
            ax.set_ylim(-0.02, 1.02)
            ax.set_ylabel(f"coverage of the 95 % interval of {q}")
            ax.set_title(f"{regime}: {q} (n = {int(g.n.iloc[0])} seeds per exposure)", fontsize=9)
            ax.legend(fontsize=7, loc="lower left")
    fig.suptitle("Fit of tracked video: coverage (Clopper-Pearson 95 % bands) and median |relative error|",
                 fontsize=10)
    fig.savefig(path, dpi=110)


def main(quick: bool = False, outdir=None, full: bool = False, seeds: int | None = None,
         regimes=None) -> pd.DataFrame:
    """Run the benchmark; return the summary table. ``seeds`` per (regime, exposure) and ``regimes``
    (names of :data:`REGIMES`) override the size's defaults (e.g. one regime's coverage band at the
    default length)."""
    outdir = Path(outdir or Path(__file__).parent / "results")
    outdir.mkdir(parents=True, exist_ok=True)
    n_seeds, frames, budget = (1, 600, 4) if quick else ((34, 3000, 16) if full else (4, 1500, 8))
    jobs = [(regime, e, 100 * k + s, frames, budget) for regime in (regimes or REGIMES)
            for k, e in enumerate(EXPOSURES) for s in range(seeds or n_seeds)]
    workers = 1 if quick else max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 1)
    t0 = time.perf_counter()
    rows = []
    # the worker by its module's own name, so that it pickles when hexbug bench runs this file under another
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    worker = importlib.import_module(Path(__file__).stem).one_seed
    with ProcessPoolExecutor(workers) as pool:
        for i, result in enumerate(pool.map(worker, jobs)):
            rows.extend(result)
            print(f"[{i + 1}/{len(jobs)}] {jobs[i][:3]}: " + ", ".join(
                f"{r['fit']} Pi {r['Pi']:.4g} [{r['Pi_lo']:.4g}, {r['Pi_hi']:.4g}] D {r['D']:.4g}" for r in result),
                flush=True)
    table = pd.DataFrame(rows)
    table.to_csv(outdir / "fit_video.csv", index=False)
    summary = summarize(table)
    summary["wall_s_total"] = time.perf_counter() - t0
    summary["cpu_s_per_video"] = float((table.groupby(["regime", "exposure", "seed"])[
        ["render_cpu_s", "track_cpu_s", "fit_cpu_s"]].agg({"render_cpu_s": "first", "track_cpu_s": "first",
                                                          "fit_cpu_s": "sum"}).sum(axis=1)).mean())
    summary.to_csv(outdir / "fit_video_summary.csv", index=False)
    _figure(summary, outdir / "fit_video.png")
    print(summary.to_string(), flush=True)
    return summary


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--full", action="store_true")
    parser.add_argument("--outdir", default=None)
    parser.add_argument("--seeds", type=int, default=None, help="seeds per (regime, exposure)")
    parser.add_argument("--regimes", nargs="+", choices=list(REGIMES), default=None)
    a = parser.parse_args()
    main(a.quick, a.outdir, full=a.full, seeds=a.seeds, regimes=a.regimes)
    sys.exit(0)
