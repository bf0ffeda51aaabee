"""What the structure costs and buys: ``hexbug fit`` with the ideal, the measured and the separate-stiffness structure.

Run ``python benchmarks/bench_structure.py [--quick]`` (or ``main(quick, outdir)`` from ``hexbug bench``).
Synthetic recordings of a W = 2, L = 12 ladder whose springs bend between rings 0.66 spacings
wide (``Ladder(2, 12, bending=0.016, ring_radius=0.33)``: omega_1^2 = 0.0253, twice the ideal
0.0127), Pi = 0.3, D = 0.1 (the experiment's noise), 10^4 frames a frame every 0.2 gamma/k, exact
positions; for each seed the same recording is fitted with ``--structure ideal``, ``--structure
measured`` (and, on the first fifth of the seeds, ``--separate-stiffness``), budget 16. Per method: coverage of the 95 % intervals of Pi
and D over the seeds, median and largest relative error, how often the goodness-of-fit check says
the model does not describe the data, the fitted omega_1^2, and the wall time of one fit.

Writes ``structure_fit.csv`` (one row per method) and ``structure_seeds.csv`` (one row per seed and
method) into ``outdir``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

__all__ = ["main", "run_seed", "summarize", "PI", "D", "BENDING"]

PI, D = 0.3, 0.1
BENDING = dict(bending=0.016, ring_radius=0.33)
METHODS = {"ideal": {"structure": "ideal"}, "measured": {"structure": "measured"},
           "separate stiffness": {"separate_stiffness": True}}


def run_seed(seed: int, frames: int, budget: int, methods=tuple(METHODS)) -> list[dict]:
    """Fit one recording with each method; one row per method."""
    from hexbug_tracking.lattice import Ladder, normal_modes
    from modelfit.fit.pipeline import fit_tracks
    from modelfit.model.simulate import simulate_ladder, trajectory_to_tracks

    real = Ladder(2, 12, spacing=10.0, **BENDING)
    w1 = float(normal_modes(real, k=1).omega2[0])
    traj = simulate_ladder(real, pi=PI, noise=D, n_steps=20 * (frames - 1), save_every=20, seed=seed, burn_in=4000)
    table = trajectory_to_tracks(traj, real)
    rows = []
    for name in methods:
        t0 = time.perf_counter()
        r = fit_tracks(table, budget=budget, seed=seed, **METHODS[name])
        gof = r.indirect.goodness_of_fit
        rows.append({"seed": seed, "method": name, "frames": frames, "budget": budget, "Pi": r.Pi.value,
                     "Pi_lo": r.Pi.interval[0], "Pi_hi": r.Pi.interval[1], "D": r.D.value, "D_lo": r.D.interval[0],
                     "D_hi": r.D.interval[1], "omega1_squared": r.omega1_squared, "omega1_squared_true": w1,
                     "gof_p": gof.get("p_value"), "flagged": gof.get("model_describes_data") is False,
                     "seconds": time.perf_counter() - t0})
    return rows


def summarize(seeds: pd.DataFrame) -> pd.DataFrame:
    """One row per method: coverage, errors, flag rate, omega_1^2 and cost."""
    out = []
    for name, g in seeds.groupby("method", sort=False):
        rel_pi, rel_d = g["Pi"] / PI - 1, g["D"] / D - 1
        w_err = g["omega1_squared"] / g["omega1_squared_true"] - 1
        out.append({"method": name, "seeds": len(g), "frames": int(g["frames"].iloc[0]),
                    "coverage_Pi": float(np.mean((g["Pi_lo"] <= PI) & (PI <= g["Pi_hi"]))),
                    "coverage_D": float(np.mean((g["D_lo"] <= D) & (D <= g["D_hi"]))),
                    "median_rel_err_Pi": float(np.median(rel_pi)), "median_rel_err_D": float(np.median(rel_d)),
                    "max_abs_rel_err_Pi": float(np.max(np.abs(rel_pi))),
                    "gof_flagged_fraction": float(np.mean(g["flagged"])),
                    "omega1_squared_median": float(np.median(g["omega1_squared"])),
                    "max_abs_rel_err_omega1_squared": float(np.max(np.abs(w_err))),
                    "median_seconds": float(np.median(g["seconds"]))})
    return pd.DataFrame(out)


def main(quick: bool = False, outdir="benchmarks/results") -> pd.DataFrame:
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    n_seeds, frames, budget = (2, 2000, 3) if quick else (50, 10_000, 16)
    rows = []
    for seed in range(n_seeds):  # the costly separate-stiffness fit on the first fifth of the seeds only
        methods = tuple(METHODS) if seed < max(1, n_seeds // 5) else ("ideal", "measured")
        rows += run_seed(1000 + seed, frames, budget, methods)
        print(rows[-len(methods):], flush=True)
    seeds = pd.DataFrame(rows)
    seeds.to_csv(outdir / "structure_seeds.csv", index=False)
    summary = summarize(seeds)
    summary.to_csv(outdir / "structure_fit.csv", index=False)
    print(summary.to_string(index=False))
    return summary


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("-o", "--outdir", default=str(Path(__file__).parent / "results"))
    args = parser.parse_args()
    main(args.quick, args.outdir)
    sys.exit(0)
