"""Normal modes of big ladders: the full spectrum of W=10 x L=60 and the lowest modes of W=30 x L=200.

Run:  python benchmarks/bench_modes.py [--quick] [--outdir DIR]
(writes DIR/modes_speed.csv, drawn by the ``hexbug bench`` report; default DIR = benchmarks/results)

Side by side in one run, each case with the solver of ``normal_modes`` and with the first round's
method, which is kept here as the baseline:

- full spectrum: dense ``eigh`` then the canonical basis of every degenerate level by greedy pivoting
  on the explicit ``(2N, 2N)`` projector (``np.outer`` and ``norm`` in a Python loop);
- lowest ``k`` modes: ARPACK shift-invert Lanczos (``eigsh``, ``k + 8`` vectors, shift ``-1e-2``
  times the mean diagonal), then the same projector canonicalization.

Accuracy against the closed form of the ideal ladder (``ladder_mode_closed_form``): the largest
``|omega^2 - exact|`` over the modes returned, the orthonormality ``max |V^T V - I|``, the residual
``max |M v - omega^2 v|``, and whether the level holding mode ``k`` came back whole. Costs are CPU
seconds of this process with a single-threaded BLAS (set before numpy is imported): one core, as
the issue asks; the 1-minute load average is recorded with each row.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import scipy.sparse.linalg as spla

from hexbug_tracking.io.files import atomic_write
from hexbug_tracking.lattice import DEFAULT_PRESTRETCH, Ladder, dynamical_matrix, ladder_mode_closed_form, normal_modes

__all__ = ["main", "speed"]


def _projector_canonical(omega2, vectors):
    """The first round's canonical basis: greedy pivoting on the explicit projector of each level."""
    out = vectors.copy()
    scale = max(1.0, float(np.max(np.abs(omega2))))
    bounds = np.r_[0, np.flatnonzero(np.diff(omega2) > 1e-8 * scale) + 1, len(omega2)]
    for a, b in zip(bounds[:-1], bounds[1:]):
        if b - a < 2:
            continue
        q, _ = np.linalg.qr(out[:, a:b])
        projector = q @ q.T
        for m in range(b - a):
            norms = np.linalg.norm(projector, axis=0)
            j = int(np.argmax(norms >= norms.max() * (1 - 1e-9)))
            v = projector[:, j] / norms[j]
            out[:, a + m] = v
            projector = projector - np.outer(v, v @ projector)
    return out


def _first_round(matrix, k):
    """omega2, vectors as the first round computed them (no sign fixing: it costs nothing here)."""
    if k is None:
        omega2, vectors = np.linalg.eigh(matrix.toarray())
    else:
        n = matrix.shape[0]
        v0 = np.cos(np.arange(n) * 0.7) + 1.5
        omega2, vectors = spla.eigsh(matrix, k=k + 8, sigma=-1e-2 * float(matrix.diagonal().mean()), which="LM", v0=v0)
        order = np.argsort(omega2)
        omega2, vectors = omega2[order], vectors[:, order]
    return omega2, _projector_canonical(omega2, vectors)


def _cpu(fn):
    t0 = time.process_time()
    out = fn()
    return out, time.process_time() - t0


def _accuracy(matrix, omega2, vectors, exact, k):
    n_modes = len(omega2)
    level = np.isclose(exact, exact[(k or len(exact)) - 1], rtol=0, atol=1e-12)
    return {"n_modes": n_modes, "level_size_at_k": int(level.sum()),
            "level_whole": bool(n_modes >= np.flatnonzero(level)[-1] + 1),
            "max_omega2_error": float(np.max(np.abs(omega2 - exact[:n_modes]))),
            "max_orthonormality_error": float(np.max(np.abs(vectors.T @ vectors - np.eye(n_modes)))),
            "max_residual": float(np.max(np.abs(matrix @ vectors - vectors * omega2)))}


def speed(quick: bool = False, repeats: int = 2) -> pd.DataFrame:
    """CPU seconds and accuracy of ``normal_modes`` and of the first round's method, side by side."""
    cases = [("W10xL60 full spectrum", 10, 60, None)]
    cases.append(("W10xL60 lowest 20", 10, 60, 20) if quick else ("W30xL200 lowest 50", 30, 200, 50))
    rows = []
    for name, w, l, k in cases:
        network = Ladder(w, l, DEFAULT_PRESTRETCH)
        matrix = dynamical_matrix(network)
        transverse, longitudinal = ladder_mode_closed_form(w, l, DEFAULT_PRESTRETCH)
        exact = np.sort(np.r_[transverse, longitudinal])
        load_before = os.getloadavg()[0]
        new_s = old_s = np.inf
        for _ in range(1 if quick else repeats):
            modes, s = _cpu(lambda: normal_modes(network, k=k))
            new_s = min(new_s, s)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                (old_w, old_v), s = _cpu(lambda: _first_round(matrix, k))
            old_s = min(old_s, s)
            if k is not None:  # ARPACK is minutes on the big case: once is enough
                break
        new = _accuracy(matrix, modes.omega2, modes.vectors, exact, k)
        old = _accuracy(matrix, old_w, old_v, exact, k)
        same = (float(np.max(np.abs(np.abs(modes.vectors) - np.abs(old_v)))) if k is None else np.nan)
        rows.append({"case": name, "W": w, "L": l, "dof": 2 * w * l, "k": k or 2 * w * l,
                     "first_round": "eigh + projector basis" if k is None else "ARPACK eigsh + projector basis",
                     "cpu_s": new_s, "first_round_cpu_s": old_s, "speedup": old_s / new_s,
                     **new, **{f"first_round_{key}": v for key, v in old.items()},
                     "max_basis_difference_vs_first_round": same, "load_before": load_before,
                     "load_after": os.getloadavg()[0], "blas_threads": os.environ.get("OPENBLAS_NUM_THREADS")})
        r = rows[-1]
        print(f"{name:24s} normal_modes {new_s:7.3f} s ({r['n_modes']} modes, err {r['max_omega2_error']:.1e})   "
              f"first round {old_s:7.2f} s ({r['first_round_n_modes']} modes, level whole: "
              f"{r['first_round_level_whole']})   x{old_s / new_s:.1f}   load {load_before:.1f}", flush=True)
    return pd.DataFrame(rows)


def main(quick: bool = False, outdir=None) -> pd.DataFrame:
    """Measure; write ``modes_speed.csv`` in ``outdir`` (the report draws it)."""
    outdir = Path(outdir) if outdir is not None else Path(__file__).resolve().parent / "results"
    outdir.mkdir(parents=True, exist_ok=True)
    table = speed(quick)
    atomic_write(outdir / "modes_speed.csv", lambda tmp: table.to_csv(tmp, index=False))
    return table


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="W=10 x L=60 only (seconds)")
    parser.add_argument("--outdir", type=Path, default=None, help="output folder (default benchmarks/results)")
    args = parser.parse_args()
    main(quick=args.quick, outdir=args.outdir)
