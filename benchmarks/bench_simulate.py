"""Benchmark of the N-body ladder simulator: speed, and what accuracy costs.

Run ``python benchmarks/bench_simulate.py [--quick] [--outdir DIR]`` (default
``benchmarks/results``). Writes

* ``simulate_speed.csv`` (+ ``simulate_speed.png``): ns per node-step, measured side by side in one
  run, for the W=2 x L=12 ladder (one trajectory), the W=10 x L=60 ladder, 256 replicas of the
  W=2 ladder and 16 of the W=10 one, numba kernel against the dense numpy reference (one ``M @ u``
  per step), plus W=5 x L=30 for the scaling with N; the numba kernel also at D = 0 (what the
  noise costs), and the floor of this CPU: the flops of a node-step at its peak rate plus one
  normal drawn alone (see :func:`speed`), with the issue's targets (3 ns for replica batches, 6 ns
  for single trajectories);
* ``simulate_accuracy.csv`` (+ ``simulate_accuracy.png``): for Euler-Maruyama and stochastic Heun
  and dt from 1e-3 to 5e-2, the strong error of the deterministic (D = 0) trajectory at T = 200
  against a Heun dt = 2.5e-4 reference, and the weak errors of <M_perp^2> and of the spectral peak
  frequency of M_perp at D = 1e-3 against a Heun dt = 1e-3 reference (with the sampling error of
  each estimate from the spread over replicas), each with its cost.

Costs are CPU seconds of this process (``time.process_time``), not wall time: the machine may be
shared, and a single-threaded kernel costs its own CPU time. Speeds are the minimum over repeats,
numba and numpy alternating in one run; the load average is recorded with them. The numpy
reference is the plain one (dense ``M @ u`` and ``rng.standard_normal(N)`` every step) with a
single-threaded BLAS (set here before numpy is imported).

Parameters: Pi / omega_1^2 = 4.17 (the paper's Fig. 2), model units.
"""

from __future__ import annotations

import os

# The numpy reference runs single-threaded like the numba kernel: a multi-threaded BLAS gemv would
# add the CPU time of its (spinning) helper threads. Only effective when numpy is not yet imported.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse
import time
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.signal import welch

from hexbug_tracking.lattice import Ladder, normal_modes
from hexbug_tracking.io.files import atomic_write
from hexbug_tracking.observables import polarizations
from modelfit.model.simulate import simulate_ladder

__all__ = ["main", "speed", "accuracy"]

W1 = 0.012712954876101912
PI = 4.17 * W1


def _timed(fn):
    """Run fn; return its result and the CPU time of this process (s).

    CPU time rather than wall time: the benchmark machine is shared, and the process time of a
    single-threaded kernel is what it costs, whatever else runs beside it.
    """
    t0 = time.process_time()
    out = fn()
    return out, time.process_time() - t0


#: Floating-point operations per node-step of the numba kernels on the ladder (a fused multiply-add
#: counts 2): M u over 8 nonzero diagonals in groups of 3 (9 slots, 18), velocity and move (8), the
#: angle increment (6), the noise scale (1), the Taylor turn and renormalisation of n (38); Heun
#: evaluates the force, the velocity and the turn twice and averages (10 more).
FLOPS = {"euler": 18 + 8 + 6 + 1 + 38, "heun": 2 * (18 + 8 + 6 + 38) + 1 + 10}
#: The issue's targets, CPU ns per node-step (float64): replica batches and single trajectories.
TARGET_NS = {"replicas": 3.0, "single": 6.0}


def _clock_ghz() -> float:
    """The CPU clock from /proc/cpuinfo (GHz), or NaN."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("cpu mhz"):
                return float(line.split(":")[1]) / 1e3
    except (OSError, ValueError):
        pass
    return float("nan")


def normal_draw_ns(lanes: int = 600, steps: int = 20_000) -> dict:
    """CPU ns of one standard normal of the simulator's noise lanes, alone, and of one SFC64 word alone."""
    import numba

    from modelfit.model import _noise

    @numba.njit
    def normals(state, k):
        n = state.shape[1]
        z, scale, words = np.empty(n), np.ones(n), np.empty(n, dtype=np.uint64)
        for _ in range(k):
            _noise.fill_normals(state, z, scale, words, n, _noise.ZIG_W, _noise.ZIG_K, _noise.ZIG_F)
        return z[0]

    @numba.njit
    def words(state, k):
        a, b, c, w = state[0], state[1], state[2], state[3]
        acc = np.uint64(0)
        for _ in range(k):
            for j in range(a.size):
                tmp = a[j] + b[j] + w[j]
                w[j] += np.uint64(1)
                a[j] = b[j] ^ (b[j] >> np.uint64(11))
                b[j] = c[j] + (c[j] << np.uint64(3))
                c[j] = ((c[j] << np.uint64(24)) | (c[j] >> np.uint64(40))) + tmp
                acc ^= tmp
        return acc

    state = _noise.seed_lanes([np.random.SeedSequence(0)], lanes)[0]
    out = {}
    for name, fn in (("normal_ns", normals), ("sfc64_word_ns", words)):
        fn(state, 2)
        best = min(_timed(lambda: fn(state, steps))[1] for _ in range(3))
        out[name] = best / (steps * lanes) * 1e9
    return out


def speed(quick: bool = False, repeats: int = 3) -> pd.DataFrame:
    """ns per node-step of both engines for the benchmark cases (compile time excluded), with the floor.

    Both engines run side by side in this one process, alternating, ``repeats`` times each; the
    minimum CPU time of the repeats is kept (the least disturbed by other processes on a shared
    machine). The numba kernel also runs at D = 0 (no draws): the difference is what the noise costs.
    The floor of a case: its floating-point work at the peak rate of this CPU with the 256-bit
    vectors LLVM uses here (2 FMA units x 4 doubles x 2 flops per cycle), plus one normal drawn alone
    (``normal_draw_ns``). The 1-minute load average before and after each case is recorded.
    """
    # name, W, L, replicas, numba steps, numpy steps, numpy replicas measured; enough numba steps that the
    # set-up of a call (dynamical matrix, its extreme eigenvalues, seeding: ~60 ms for W10xL60) stays
    # below ~5 % of the full runs' time (not in the quick ones)
    cases = [
        ("W2xL12 single", 2, 12, None, 200_000 if quick else 2_000_000, 5_000 if quick else 20_000, None),
        ("W5xL30 single", 5, 30, None, 20_000 if quick else 500_000, 500 if quick else 2_000, None),
        ("W10xL60 single", 10, 60, None, 5_000 if quick else 200_000, 100 if quick else 500, None),
        ("W2xL12 256 replicas", 2, 12, 256, 1_000 if quick else 20_000, 500 if quick else 2_000, 4),
        ("W10xL60 16 replicas", 10, 60, 16, 1_000 if quick else 20_000, 50 if quick else 200, 1),
    ]
    draw = normal_draw_ns()
    peak_flops_per_ns = 16.0 * _clock_ghz()
    rows = []
    for name, w, l, reps, steps_fast, steps_ref, reps_ref in cases:
        net = Ladder(w, l, spacing=10.0)
        n = net.n_nodes
        for integrator in ("euler", "heun"):
            kw = dict(pi=PI, seed=0, integrator=integrator)
            simulate_ladder(net, n_steps=10, replicas=reps, noise=1e-3, **kw)  # compile
            load_before = os.getloadavg()[0]
            sec = sec_ref = sec_d0 = np.inf
            for _ in range(repeats):
                _, t = _timed(lambda: simulate_ladder(net, n_steps=steps_fast, save_every=steps_fast // 10,
                                                      replicas=reps, noise=1e-3, **kw))
                sec = min(sec, t)
                _, t = _timed(lambda: simulate_ladder(net, n_steps=steps_fast, save_every=steps_fast // 10,
                                                      replicas=reps, noise=0.0, **kw))
                sec_d0 = min(sec_d0, t)
                _, t = _timed(lambda: simulate_ladder(net, n_steps=steps_ref, save_every=steps_ref // 10,
                                                      replicas=reps_ref if reps else None, engine="numpy",
                                                      noise=1e-3, **kw))
                sec_ref = min(sec_ref, t)
            load_after = os.getloadavg()[0]
            node_steps = steps_fast * n * (reps or 1)
            fast, det = sec / node_steps * 1e9, sec_d0 / node_steps * 1e9
            ref = sec_ref / (steps_ref * n * (reps_ref or 1)) * 1e9
            flop_floor = FLOPS[integrator] / peak_flops_per_ns
            floor = flop_floor + draw["normal_ns"]
            target = TARGET_NS["replicas" if reps else "single"]
            rows.append({"case": name, "integrator": integrator, "N": n, "replicas": reps or 1,
                         "numba_steps": steps_fast, "numba_seconds": sec, "numba_ns_per_node_step": fast,
                         "numba_D0_ns_per_node_step": det, "noise_ns_per_node_step": fast - det,
                         "numpy_steps": steps_ref, "numpy_replicas_measured": reps_ref or 1,
                         "numpy_seconds": sec_ref, "numpy_ns_per_node_step": ref, "speedup": ref / fast,
                         "flops_per_node_step": FLOPS[integrator], "flop_floor_ns": flop_floor,
                         "normal_draw_ns": draw["normal_ns"], "sfc64_word_ns": draw["sfc64_word_ns"],
                         "floor_ns": floor, "ratio_to_floor": fast / floor, "target_ns": target,
                         "meets_target": bool(fast <= target), "repeats": repeats, "load_before": load_before,
                         "load_after": load_after, "cpus": os.cpu_count(),
                         "blas_threads": os.environ.get("OPENBLAS_NUM_THREADS")})
            print(f"{name:22s} {integrator:5s} numba {fast:6.2f} ns/node-step (D=0 {det:5.2f}; floor {floor:4.2f}, "
                  f"target {target:g})   numpy {ref:8.1f}   x{ref / fast:5.0f}   (load {load_before:.1f} -> "
                  f"{load_after:.1f} on {os.cpu_count()} CPUs)", flush=True)
    return pd.DataFrame(rows)


def _peak(m_perp, nperseg):
    f, p = welch(m_perp, fs=1.0, nperseg=nperseg, axis=-1)  # samples 1 time unit apart
    k = int(np.argmax(p[1:-1])) + 1
    a, b, c = np.log(p[k - 1:k + 2])
    return (k + 0.5 * (a - c) / (a - 2 * b + c)) * (f[1] - f[0])


def _weak_run(net, integrator, dt, t_total, replicas, seed):
    steps = int(round(t_total / dt))
    save = int(round(1.0 / dt))
    traj, sec = _timed(lambda: simulate_ladder(net, pi=PI, noise=1e-3, dt=dt, n_steps=steps // save * save,
                                               save_every=save, seed=seed, replicas=replicas,
                                               integrator=integrator))
    m_perp = polarizations(traj.theta)[1][:, 500:]  # drop the first 500 time units
    m2 = np.mean(m_perp ** 2, axis=1)
    peaks = np.array([_peak(m, 4096) for m in m_perp])
    return m2, peaks, sec


def accuracy(quick: bool = False) -> pd.DataFrame:
    """Strong (D = 0) and weak (D = 1e-3) errors vs dt and cost for both schemes."""
    net = Ladder(2, 12, spacing=10.0)
    rows = []
    # strong error of the deterministic trajectory at T = 200 from a fixed random initial state
    t_end = 200.0
    theta0 = np.random.default_rng(1).uniform(-np.pi, np.pi, net.n_nodes)
    ref_dt = 2.5e-4
    ref = simulate_ladder(net, pi=PI, noise=0.0, dt=ref_dt, n_steps=int(t_end / ref_dt), save_every=int(t_end / ref_dt),
                          theta0=theta0, integrator="heun")
    dts = [1e-3, 2e-3, 5e-3, 1e-2, 2e-2, 5e-2]
    for integrator in ("euler", "heun"):
        for dt in dts:
            steps = int(round(t_end / dt))
            traj, sec = _timed(lambda: simulate_ladder(net, pi=PI, noise=0.0, dt=dt, n_steps=steps, save_every=steps,
                                                       theta0=theta0, integrator=integrator))
            err_u = float(np.max(np.abs(traj.u[-1] - ref.u[-1])))
            err_th = float(np.max(np.abs(np.angle(np.exp(1j * (traj.theta[-1] - ref.theta[-1]))))))
            rows.append({"quantity": "strong_u_D0", "integrator": integrator, "dt": dt, "error": err_u, "stderr": 0.0,
                         "value": np.nan, "reference": np.nan, "seconds": sec, "node_steps": steps * net.n_nodes})
            rows.append({"quantity": "strong_theta_D0", "integrator": integrator, "dt": dt, "error": err_th,
                         "stderr": 0.0, "value": np.nan, "reference": np.nan, "seconds": sec,
                         "node_steps": steps * net.n_nodes})
    # weak errors at D = 1e-3
    t_total, replicas = (6_000.0, 2) if quick else (20_000.0, 4)
    weak_dts = [1e-2, 5e-2] if quick else [5e-3, 1e-2, 2e-2, 5e-2]
    ref_m2, ref_peak, _ = _weak_run(net, "heun", 2.5e-3 if quick else 1e-3, t_total, replicas, seed=100)
    r_m2, r_m2_err = ref_m2.mean(), ref_m2.std(ddof=1) / np.sqrt(replicas)
    r_pk, r_pk_err = ref_peak.mean(), ref_peak.std(ddof=1) / np.sqrt(replicas)
    for integrator in ("euler", "heun"):
        for i, dt in enumerate(weak_dts):
            m2, peaks, sec = _weak_run(net, integrator, dt, t_total, replicas, seed=200 + i)
            for quantity, val, ref_val, ref_err in (("weak_mperp2_D1e-3", m2, r_m2, r_m2_err),
                                                    ("weak_peak_freq_D1e-3", peaks, r_pk, r_pk_err)):
                err = np.hypot(val.std(ddof=1) / np.sqrt(replicas), ref_err)
                rows.append({"quantity": quantity, "integrator": integrator, "dt": dt,
                             "error": float(abs(val.mean() - ref_val)), "stderr": float(err),
                             "value": float(val.mean()), "reference": float(ref_val), "seconds": sec,
                             "node_steps": int(round(t_total / dt)) // int(round(1.0 / dt)) * int(round(1.0 / dt))
                             * net.n_nodes * replicas})
            print(f"weak {integrator} dt={dt:g}: <M_perp^2> = {m2.mean():.4f} (ref {r_m2:.4f} +- {r_m2_err:.4f}), "
                  f"f_peak = {peaks.mean():.3e} (ref {r_pk:.3e} +- {r_pk_err:.1e}), {sec:.1f} s", flush=True)
    return pd.DataFrame(rows)


def _plot_speed(table, path):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.8))
    sub = table[table.integrator == "euler"]
    x = np.arange(len(sub))
    ax.bar(x - 0.2, sub.numba_ns_per_node_step, 0.4, label="numba (diagonal storage)")
    ax.bar(x + 0.2, sub.numpy_ns_per_node_step, 0.4, label="numpy (dense M @ u)")
    ax.set_yscale("log")
    ax.set_xticks(x, [f"{c}\nN={n}" for c, n in zip(sub.case, sub.N)], fontsize=8)
    ax.set_ylabel("CPU ns per node-step (Euler, D = 1e-3)")
    ax.set_title(f"min of {int(sub.repeats.iloc[0])} side-by-side repeats; load average "
                 f"{sub.load_before.min():.1f}-{sub.load_after.max():.1f} on {int(sub.cpus.iloc[0])} CPUs", fontsize=8)
    ax.axhline(TARGET_NS["single"], color="k", ls=":", lw=1, label=f"target, single: {TARGET_NS['single']:g} ns")
    ax.axhline(TARGET_NS["replicas"], color="k", ls="--", lw=1, label=f"target, replicas: {TARGET_NS['replicas']:g} ns")
    ax.plot(x - 0.2, sub.floor_ns, "_", color="C3", ms=18, mew=2, label="floor (flops at peak + one normal)")
    for xi, s, v in zip(x, sub.speedup, sub.numpy_ns_per_node_step):
        ax.text(xi + 0.2, v * 1.15, f"x{s:.0f}", ha="center", fontsize=8)
    for xi, v in zip(x, sub.numba_ns_per_node_step):
        ax.text(xi - 0.2, v * 1.15, f"{v:.1f} ns", ha="center", fontsize=7)
    ax.set_ylim(1, sub.numpy_ns_per_node_step.max() * 3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=120, format="png"))
    plt.close(fig)


def _plot_accuracy(table, path):
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    colors = {"euler": "C0", "heun": "C3"}
    for integrator, color in colors.items():
        s = table[(table.quantity == "strong_u_D0") & (table.integrator == integrator)]
        axes[0].loglog(s.dt, s.error, "o-", color=color, label=f"{integrator}")
        axes[1].loglog(s.seconds, s.error, "o-", color=color, label=f"{integrator}")
        for quantity, marker in (("weak_mperp2_D1e-3", "s"), ("weak_peak_freq_D1e-3", "^")):
            w = table[(table.quantity == quantity) & (table.integrator == integrator)]
            rel = w.error / w.reference
            axes[2].errorbar(w.dt * (1.05 if integrator == "heun" else 1), rel, yerr=w.stderr / w.reference,
                             fmt=marker + "-", color=color, label=f"{integrator}: {quantity.split('_D')[0]}")
    dts = np.array([1e-3, 5e-2])
    s = table[(table.quantity == "strong_u_D0") & (table.integrator == "euler")]
    axes[0].loglog(dts, s.error.iloc[0] * dts / dts[0], "k:", lw=1, label="slope 1")
    s = table[(table.quantity == "strong_u_D0") & (table.integrator == "heun")]
    axes[0].loglog(dts, s.error.iloc[0] * (dts / dts[0]) ** 2, "k--", lw=1, label="slope 2")
    axes[0].set(xlabel="dt (gamma/k)", ylabel="max |u - u_ref| at T=200 (l_a)", title="strong error, D = 0")
    axes[1].set(xlabel="CPU time (s) for T = 200", ylabel="max |u - u_ref| (l_a)", title="error vs cost, D = 0")
    axes[2].set_xscale("log")
    axes[2].set(xlabel="dt (gamma/k)", ylabel="|relative error| (bars: sampling error)",
                title="weak error, D = 1e-3")
    from matplotlib.ticker import NullFormatter

    for ax in axes:
        ax.legend(fontsize=7)
        ax.xaxis.set_minor_formatter(NullFormatter())  # crowded minor labels on the short log axes
    fig.tight_layout()
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=120, format="png"))
    plt.close(fig)


def main(quick: bool = False, outdir=None) -> dict:
    """Run both benchmarks, write the CSV tables and PNG figures into ``outdir``; return the tables."""
    outdir = Path(outdir) if outdir is not None else Path(__file__).resolve().parent / "results"
    outdir.mkdir(parents=True, exist_ok=True)
    w1 = normal_modes(Ladder(2, 12)).omega2[0]
    assert abs(w1 - W1) < 1e-12
    speed_table = speed(quick)
    atomic_write(outdir / "simulate_speed.csv", lambda tmp: speed_table.to_csv(tmp, index=False))
    _plot_speed(speed_table, outdir / "simulate_speed.png")
    acc_table = accuracy(quick)
    atomic_write(outdir / "simulate_accuracy.csv", lambda tmp: acc_table.to_csv(tmp, index=False))
    _plot_accuracy(acc_table, outdir / "simulate_accuracy.png")
    print(f"wrote {outdir / 'simulate_speed.csv'}, {outdir / 'simulate_accuracy.csv'} and their PNGs")
    return {"speed": speed_table, "accuracy": acc_table}


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller runs (well under a minute)")
    parser.add_argument("--outdir", type=Path, default=None, help="output folder (default benchmarks/results)")
    args = parser.parse_args()
    main(quick=args.quick, outdir=args.outdir)
