"""What the fit's accuracy costs: error of Pi and D against data length and simulation budget.

Run ``python benchmarks/bench_fit.py [--quick]`` (or ``main(quick, outdir)`` from ``hexbug bench``).
Synthetic recordings straight from the simulator (W = 2, L = 12, a frame every 0.2 gamma/k, exact
positions) with known (Pi, D); for each setting, several seeds:

1. direct estimate vs number of frames: median |relative error| of Pi and D, the median relative
   standard error the fit reports, and the wall time of the direct estimate;
2. step 2 vs simulation budget (replicas): median |error| of the refined values, the width of the
   95 % interval, and the wall time;
3. the regimes where the direct estimate is weak (below threshold, fast rotation far above it) against
   the record length: how often Pi is identifiable, the coverage of the intervals, the direct and the
   fitted errors.

Writes ``fit_vs_frames.csv``, ``fit_vs_budget.csv``, ``fit_regimes.csv`` and ``fit_accuracy.png`` into
``outdir``. CPU times
on one core (a single-threaded BLAS, as issue 17 measures them).
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

__all__ = ["main"]

CASES = [(0.053, 6e-3), (0.3, 0.1)]   # above Pi_c: the NICA regime of Fig. 2 and a high-noise one


def _tracks(pi, noise, frames, seed, replicas, save_every=20, burn_frames=0):
    from hexbug_tracking.lattice import Ladder
    from modelfit.model.simulate import simulate_ladder, trajectory_to_tracks

    net = Ladder(2, 12, 1.28, spacing=10.0)
    traj = simulate_ladder(net, pi=pi, noise=noise, dt=0.01, n_steps=save_every * (frames - 1), save_every=save_every,
                           seed=seed, replicas=replicas, burn_in=save_every * burn_frames)
    return [trajectory_to_tracks(traj, net, run=r) for r in range(replicas)]


def bench_frames(frames_list, seeds):
    from modelfit.fit.direct import fit_direct

    rows = []
    for pi, noise in CASES:
        for frames in frames_list:
            tables = _tracks(pi, noise, frames, seed=1000 + frames, replicas=seeds)
            pe, de, pse, secs, cpus = [], [], [], [], []
            for t in tables:
                t0, c0 = time.perf_counter(), time.process_time()
                f = fit_direct(t)
                secs.append(time.perf_counter() - t0)
                cpus.append(time.process_time() - c0)
                pe.append(abs(f.Pi.value / pi - 1) if f.Pi else np.inf)
                de.append(abs(f.D.value / noise - 1) if f.D else np.inf)
                pse.append(f.Pi.se / pi)
            rows.append({"Pi": pi, "D": noise, "frames": frames, "seeds": seeds,
                         "median_abs_err_Pi": float(np.median(pe)), "median_abs_err_D": float(np.median(de)),
                         "median_rel_se_Pi": float(np.median(pse)), "seconds_direct": float(np.median(secs)),
                         "cpu_seconds_direct": float(np.median(cpus))})
            print(rows[-1], flush=True)
    return pd.DataFrame(rows)


def bench_budget(budgets, seeds, frames):
    from modelfit.fit.pipeline import fit_tracks

    rows = []
    for pi, noise in CASES:
        tables = _tracks(pi, noise, frames, seed=77, replicas=seeds)
        for budget in budgets:
            pe, de, pw, dw, secs, cpus = [], [], [], [], [], []
            for i, t in enumerate(tables):
                t0, c0 = time.perf_counter(), time.process_time()
                r = fit_tracks(t, budget=budget, seed=i)
                secs.append(time.perf_counter() - t0)
                cpus.append(time.process_time() - c0)
                pe.append(abs(r.Pi.value / pi - 1))
                de.append(abs(r.D.value / noise - 1))
                pw.append((r.Pi.interval[1] - r.Pi.interval[0]) / pi)
                dw.append((r.D.interval[1] - r.D.interval[0]) / noise)
            rows.append({"Pi": pi, "D": noise, "frames": frames, "budget": budget, "seeds": seeds,
                         "median_abs_err_Pi": float(np.median(pe)), "median_abs_err_D": float(np.median(de)),
                         "median_rel_width_Pi": float(np.median(pw)), "median_rel_width_D": float(np.median(dw)),
                         "seconds": float(np.median(secs)), "cpu_seconds": float(np.median(cpus))})
            print(rows[-1], flush=True)
    return pd.DataFrame(rows)


#: Regimes where the direct estimate is weak: below threshold (Pi = 0.3 Pi_c, D = 0.01: the direct route
#: cannot resolve Pi, the simulator's confidence belt may) and the collective rotation far above it
#: (Pi = 100 omega_1^2, D = 0.01, a frame every 2.5 time units: the polarities turn ~0.09 turn per frame and
#: the direct D is biased; step 2 iterates it away). (name, Pi, D, steps of dt = 0.01 per frame)
REGIMES = [("below threshold", 0.0136, 0.01, 20), ("fast rotation", 100 * 0.012713, 0.01, 250)]


def bench_regimes(frames_list, seeds, budget=8):
    """Per regime and record length: how often Pi is identifiable, the coverage of the 95 % intervals and
    the median |error| of the direct estimate and of the fit (step 2) over the seeds."""
    from modelfit.fit.pipeline import fit_tracks

    rows = []
    for name, pi, noise, save_every in REGIMES:
        for frames in frames_list:
            tables = _tracks(pi, noise, frames, seed=500 + frames, replicas=seeds, save_every=save_every,
                             burn_frames=max(1, int(200 / (0.01 * save_every))))
            fits, cpus = [], []
            for i, t in enumerate(tables):
                c0 = time.process_time()
                fits.append(fit_tracks(t, budget=budget, seed=i))
                cpus.append(time.process_time() - c0)
            row = {"regime": name, "Pi": pi, "D": noise, "frames": frames, "seeds": seeds, "budget": budget}
            for q, truth in (("Pi", pi), ("D", noise)):
                ests = [getattr(f, q) for f in fits]
                row[f"identifiable_{q}"] = float(np.mean([bool(e) and np.isfinite(e.interval[1]) for e in ests]))
                row[f"coverage_{q}"] = float(np.mean([e.interval[0] <= truth <= e.interval[1] for e in ests]))
                for key, found in ((f"median_abs_err_{q}", ests), (f"median_abs_err_{q}_direct",
                                                                   [getattr(f.direct, q) for f in fits])):
                    errors = [abs(e.value / truth - 1) for e in found if e]  # the seeds where it was resolved
                    row[key] = float(np.median(errors)) if errors else np.nan
            row["methods"] = "; ".join(sorted({f.indirect.interval_method.split(" (")[0] for f in fits}))
            row["cpu_seconds"] = float(np.median(cpus))
            rows.append(row)
            print(rows[-1], flush=True)
    return pd.DataFrame(rows)


def _figure(frames_df, budget_df, path):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 4), layout="constrained")
    ax1, ax2, ax3 = fig.subplots(1, 3)
    for (pi, noise), g in frames_df.groupby(["Pi", "D"]):
        ax1.loglog(g["frames"], g["median_abs_err_Pi"], "o-", label=f"Pi, (Pi, D) = ({pi}, {noise})")
        ax1.loglog(g["frames"], g["median_abs_err_D"], "s--", label=f"D, ({pi}, {noise})")
        ax2.loglog(g["frames"], g["cpu_seconds_direct"], "o-", label=f"CPU ({pi}, {noise})")
        ax2.loglog(g["frames"], g["seconds_direct"], "x:", label=f"wall ({pi}, {noise})")
    ax1.axhline(0.03, color="0.5", lw=0.8, ls=":")
    ax1.axhline(0.05, color="0.5", lw=0.8, ls=":")
    ax1.set_xlabel("frames"); ax1.set_ylabel("median |relative error|"); ax1.legend(fontsize=7)
    ax1.set_title("direct estimate vs data length")
    ax2.set_xlabel("frames"); ax2.set_ylabel("seconds (direct estimate, 24 nodes)")
    ax2.axhline(1.0, color="0.5", lw=0.8, ls=":"); ax2.legend(fontsize=7)
    ax2.set_title("cost of the direct estimate")
    for (pi, noise), g in budget_df.groupby(["Pi", "D"]):
        ax3.plot(g["cpu_seconds"], g["median_rel_width_Pi"], "o-", label=f"Pi interval width ({pi}, {noise})")
        ax3.plot(g["cpu_seconds"], g["median_abs_err_Pi"], "s--", label=f"Pi |error| ({pi}, {noise})")
        for _, row in g.iterrows():
            ax3.annotate(str(int(row["budget"])), (row["cpu_seconds"], row["median_rel_width_Pi"]), fontsize=7)
    ax3.set_xlabel("CPU seconds per fit (labels: simulations)"); ax3.set_ylabel("median |relative error|")
    ax3.set_ylabel("relative to the truth"); ax3.set_yscale("log"); ax3.legend(fontsize=7); ax3.set_title("step 2: vs simulation budget")
    fig.savefig(path, dpi=110)


def main(quick: bool = False, outdir=None) -> dict:
    """Run the benchmark; return the two tables. ``quick``: fewer seeds and shorter data."""
    outdir = Path(outdir or Path(__file__).parent / "results")
    outdir.mkdir(parents=True, exist_ok=True)
    if quick:
        frames_df = bench_frames([1000, 3000], seeds=2)
        budget_df = bench_budget([0, 4], seeds=2, frames=3000)
        regimes_df = bench_regimes([1000], seeds=2, budget=4)
    else:
        frames_df = bench_frames([1000, 3000, 10_000, 30_000], seeds=8)
        budget_df = bench_budget([0, 4, 8, 16], seeds=4, frames=10_000)
        regimes_df = bench_regimes([1000, 3000, 10_000], seeds=6)
    frames_df.to_csv(outdir / "fit_vs_frames.csv", index=False)
    budget_df.to_csv(outdir / "fit_vs_budget.csv", index=False)
    regimes_df.to_csv(outdir / "fit_regimes.csv", index=False)
    _figure(frames_df, budget_df, outdir / "fit_accuracy.png")
    return {"frames": frames_df, "budget": budget_df, "regimes": regimes_df}


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--outdir", default=None)
    a = parser.parse_args()
    main(a.quick, a.outdir)
    sys.exit(0)
