"""The ``hexbug bench`` report: tables and figures from the CSV files the benchmark scripts wrote.

One section per benchmark (:data:`modelfit.bench.run.BENCHMARKS`); each section is drawn on its own,
so a missing file or an unexpected table in one never hides the others. Figures are stamped with the
machine, the versions, the date and the load average during that benchmark
(:func:`modelfit.bench.machine.footer`). Defaults marked in the figures are read from the library's
own signatures.
"""

from __future__ import annotations

import inspect
import traceback
from pathlib import Path

import numpy as np
import pandas as pd

from hexbug_tracking.detect.rings import RingModel
from hexbug_tracking.io.files import atomic_write, write_json
from hexbug_tracking.track import track_video

from ..fit.pipeline import fit_tracks
from ..model.simulate import simulate_ladder
from .machine import footer

__all__ = ["write_report", "markdown_table", "pareto_front", "SECTIONS"]


def _default(func, name):
    """The default of a keyword argument of a library function: what the commands use."""
    return inspect.signature(func).parameters[name].default


#: The simulator's default scheme and step (:func:`modelfit.model.simulate.simulate_ladder`).
SIM_DEFAULT = (_default(simulate_ladder, "integrator"), float(_default(simulate_ladder, "dt")))
#: The tracker's defaults (:func:`hexbug_tracking.track.track_video`, :class:`RingModel`'s search reach).
TRACK_DEFAULT = {"n_angles": _default(track_video, "n_angles"), "iterations": _default(track_video, "iterations"),
                 "search_px": RingModel.__dataclass_fields__["search_px"].default}
#: Default simulation budget of step 2 (:func:`modelfit.fit.pipeline.fit_tracks`).
FIT_DEFAULT_BUDGET = int(_default(fit_tracks, "budget"))
SIM_SHORT = {"strong_u_D0": "strong error of u at D = 0 (l_a)", "weak_mperp2_D1e-3": "relative weak error of "
             "mean(M_perp^2) at D = 1e-3", "weak_peak_freq_D1e-3": "relative weak error of f_peak at D = 1e-3"}
SIM_QUANTITIES = {"strong_u_D0": ("strong error, D = 0: max |u - u_ref| at T = 200 (l_a)", False),
                  "weak_mperp2_D1e-3": ("weak error, D = 1e-3: |<M_perp^2> - ref| / ref", True),
                  "weak_peak_freq_D1e-3": ("weak error, D = 1e-3: |f_peak - ref| / ref", True)}


def pareto_front(cost, error) -> np.ndarray:
    """Indices of the points no other point beats on both cost and error (lower is better).

    Parameters
    ----------
    cost, error : array_like, shape (n,)
        Non-finite points are never on the front.

    Returns
    -------
    ndarray of int
        Front indices sorted by increasing cost (so by decreasing error).
    """
    cost, error = np.asarray(cost, float), np.asarray(error, float)
    ok = np.flatnonzero(np.isfinite(cost) & np.isfinite(error))
    order = ok[np.lexsort((error[ok], cost[ok]))]
    front, best = [], np.inf
    for i in order:
        if error[i] < best:
            front.append(i)
            best = error[i]
    return np.array(front, dtype=int)


def _fmt(x) -> str:
    if isinstance(x, (bool, np.bool_)):
        return "yes" if x else "no"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    if isinstance(x, (float, np.floating)):
        if not np.isfinite(x):
            return "–"
        return f"{x:.3g}" if abs(x) < 1e5 else f"{x:.3e}"
    return str(x).replace("|", "/").replace("<", "&lt;").replace(">", "&gt;")  # not read as HTML tags


def markdown_table(df: pd.DataFrame, *, max_rows: int | None = 60) -> str:
    """A pipe table of ``df`` (numbers to 3 significant digits, NaN as a dash), at most ``max_rows`` rows
    (None: all)."""
    if max_rows is not None and len(df) > max_rows:
        df = df.iloc[:max_rows]
    lines = ["| " + " | ".join(_fmt(str(c)) for c in df.columns) + " |", "|" + "---|" * len(df.columns)]
    for row in df.itertuples(index=False):
        lines.append("| " + " | ".join(_fmt(v) for v in row) + " |")
    return "\n".join(lines)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path, stamp: str) -> str:
    fig.text(0.005, 0.005, stamp, fontsize=6.5, color="0.35", ha="left", va="bottom")
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    _plt().close(fig)
    return path.name


def _restamp(png: Path, out: Path, stamp: str) -> str:
    """A copy of a script's own figure with the stamp strip underneath."""
    plt = _plt()
    img = plt.imread(png)
    h, w = img.shape[:2]
    dpi = 110
    fig = plt.figure(figsize=(w / dpi, h / dpi + 0.3), dpi=dpi)
    ax = fig.add_axes((0, 0.3 / (h / dpi + 0.3), 1, (h / dpi) / (h / dpi + 0.3)))
    ax.imshow(img)
    ax.axis("off")
    fig.text(0.005, 0.01, stamp, fontsize=6.5, color="0.35", ha="left", va="bottom")
    atomic_write(out, lambda tmp: fig.savefig(tmp, dpi=dpi, format="png"))
    plt.close(fig)
    return out.name


def _front_plot(ax, cost, error, labels=None, *, groups=None, default=None, logx=True, logy=True,
                per_group=False, x=None):
    """Scatter (coloured by group), the Pareto front (black line; one per group if ``per_group``) and the
    default (star), at abscissa ``x`` (default: the cost itself; e.g. frames/s for a cost in s/frame).
    Returns the indices on the front(s)."""
    cost, error = np.asarray(cost, float), np.asarray(error, float)
    front_cost = cost
    cost = front_cost if x is None else np.asarray(x, float)
    groups = np.asarray(groups if groups is not None else ["all"] * len(cost)).astype(str)
    for k, g in enumerate(dict.fromkeys(groups)):
        sel = groups == g
        ax.plot(cost[sel], error[sel], "o", color=f"C{k}", label=str(g), ms=5, alpha=0.85)
    if labels is not None:
        for c, e, lab in zip(cost, error, labels):
            if np.isfinite(c) and np.isfinite(e):
                ax.annotate(str(lab), (c, e), textcoords="offset points", xytext=(3, 3), fontsize=6.5)
    if per_group:
        parts = []
        for k, g in enumerate(dict.fromkeys(groups)):
            idx = np.flatnonzero(groups == g)
            f = idx[pareto_front(front_cost[idx], error[idx])]
            ax.plot(cost[f], error[f], "-", color=f"C{k}", lw=1, drawstyle="steps-post", zorder=0,
                    label="Pareto front" if k == 0 else None)
            parts.append(f)
        front = np.concatenate(parts) if parts else np.array([], int)
    else:
        front = pareto_front(front_cost, error)
        if len(front):
            ax.plot(cost[front], error[front], "k-", lw=1, drawstyle="steps-post", label="Pareto front", zorder=0)
    marks = [i for i in np.atleast_1d(default if default is not None else []).astype(int)
             if np.isfinite(cost[i]) and np.isfinite(error[i])]
    if marks:
        n_on = sum(i in set(front) for i in marks)
        where = ("on the front" if n_on == len(marks) else "off the front" if n_on == 0
                 else f"{n_on} of {len(marks)} on the front")
        ax.plot(cost[marks], error[marks], "*", ms=15, mfc="gold", mec="k", ls="none", label=f"default ({where})")
    ok = np.isfinite(cost) & np.isfinite(error)
    from matplotlib.ticker import NullFormatter

    if logx and np.any(ok) and np.all(cost[ok] > 0):
        ax.set_xscale("log")
        ax.xaxis.set_minor_formatter(NullFormatter())
    if logy and np.any(ok) and np.all(error[ok] > 0) and error[ok].max() > 5 * error[ok].min():
        ax.set_yscale("log")
    ax.grid(alpha=0.3)
    return front


# --------------------------------------------------------------------------- simulator
def _sim_accuracy(d: Path) -> pd.DataFrame:
    """simulate_accuracy.csv with its costs: ns per node-step and per node and unit model time."""
    acc = pd.read_csv(d / "simulate_accuracy.csv")
    if "node_steps" not in acc:  # older script: the strong runs are T = 200 on 24 nodes
        acc["node_steps"] = np.where(acc.quantity.str.startswith("strong"), np.round(200 / acc.dt) * 24, np.nan)
    acc["ns_per_node_step"] = acc.seconds / acc.node_steps * 1e9
    acc["ns_per_node_per_time"] = acc.ns_per_node_step / acc.dt
    acc["rel_error"] = np.where(acc.quantity.str.startswith("weak"), acc.error / acc.reference, acc.error)
    acc["rel_stderr"] = np.where(acc.quantity.str.startswith("weak"), acc.stderr / acc.reference, acc.stderr)
    return acc


def _sim_section(d: Path, figdir: Path, stamp: str, quick: bool):
    acc = _sim_accuracy(d)
    speed = pd.read_csv(d / "simulate_speed.csv")
    plt = _plt()
    quantities = [q for q in SIM_QUANTITIES if q in set(acc.quantity)]
    fig, axes = plt.subplots(1, len(quantities), figsize=(4.6 * len(quantities), 4.2), squeeze=False)
    head, on_front = {}, {}
    for ax, q in zip(axes[0], quantities):
        s = acc[acc.quantity == q].reset_index(drop=True)
        is_def = np.flatnonzero((s.integrator == SIM_DEFAULT[0]) & np.isclose(s.dt, SIM_DEFAULT[1]))
        front = _front_plot(ax, s.ns_per_node_per_time, s.rel_error, [f"{dt:g}" for dt in s.dt],
                            groups=s.integrator, default=is_def[0] if len(is_def) else None)
        if SIM_QUANTITIES[q][1]:
            ax.errorbar(s.ns_per_node_per_time, s.rel_error, yerr=s.rel_stderr, fmt="none", ecolor="0.6", lw=0.8)
        ax.set(xlabel="CPU ns per node per unit model time (ns/node-step / dt)", title=SIM_QUANTITIES[q][0])
        ax.title.set_fontsize(8)
        ax.legend(fontsize=7)
        if len(is_def):
            key = f"simulator default ({SIM_DEFAULT[0]}, dt={SIM_DEFAULT[1]:g}): {SIM_SHORT[q]}"
            head[key] = float(s.rel_error[is_def[0]])
            on_front[q] = bool(is_def[0] in set(front))
    fig.suptitle("Simulator: error vs cost of scheme x dt (labels: dt; W=2 x L=12, Pi/omega_1^2 = 4.17)"
                 + (" [quick]" if quick else ""), fontsize=9)
    figs = [_save(fig, figdir / "simulate_pareto.png", stamp)]
    # table: one row per scheme and dt
    wide = acc.pivot_table(index=["integrator", "dt"], columns="quantity", values="rel_error").reset_index()
    sd = acc[acc.quantity.str.startswith("weak")].pivot_table(index=["integrator", "dt"], columns="quantity",
                                                              values="rel_stderr")
    for q in sd.columns:  # the sampling error beside each weak error
        col = sd[q]
        wide.insert(list(wide.columns).index(q) + 1, f"± {q}",
                    [col.get((i, dt), np.nan) for i, dt in zip(wide.integrator, wide.dt)])
    cost = acc[acc.quantity == "strong_u_D0"].set_index(["integrator", "dt"])["ns_per_node_step"]
    wide["ns/node-step"] = [cost.get((i, dt), np.nan) for i, dt in zip(wide.integrator, wide.dt)]
    ref = cost.get(SIM_DEFAULT, np.nan) / SIM_DEFAULT[1]
    wide["cost per model time / default"] = wide["ns/node-step"] / wide.dt / ref
    wide = wide.rename(columns={"strong_u_D0": "strong err u (l_a)", "strong_theta_D0": "strong err theta (rad)",
                                "weak_mperp2_D1e-3": "weak rel err <M_perp^2>",
                                "weak_peak_freq_D1e-3": "weak rel err f_peak",
                                "± weak_mperp2_D1e-3": "± (sampling)", "± weak_peak_freq_D1e-3": "± (sampling) "})
    names = {"numba_ns_per_node_step": "numba ns/node-step", "numba_D0_ns_per_node_step": "numba at D=0",
             "noise_ns_per_node_step": "noise ns", "floor_ns": "floor ns", "ratio_to_floor": "/ floor",
             "target_ns": "target ns", "numpy_ns_per_node_step": "dense numpy ns/node-step",
             "speedup": "speed ratio to dense numpy", "load_before": "load", "load_after": "load after"}
    sp = speed[[c for c in ["case", "integrator", "N", "replicas", *names] if c in speed]].rename(columns=names)
    one = speed[(speed.case.str.contains("W2xL12 single")) & (speed.integrator == "euler")]
    if len(one):
        head["simulator W2xL12 Euler: numba ns per node-step"] = float(one.numba_ns_per_node_step.iloc[0])
        head["simulator W2xL12 Euler: speed ratio to dense numpy (same run)"] = float(one.speedup.iloc[0])
    if "floor_ns" in speed:
        for r in speed[speed.integrator == "euler"].itertuples():
            if r.case != "W2xL12 single":
                head[f"simulator {r.case} Euler: numba ns per node-step"] = float(r.numba_ns_per_node_step)
            head[f"simulator {r.case} Euler: ns per node-step / floor of this CPU"] = float(r.ratio_to_floor)
        head["simulator: floor, one standard normal of the noise lanes alone (ns)"] = float(
            speed.normal_draw_ns.iloc[0])
    weak = acc[acc.quantity.str.startswith("weak")]
    resolved = int((weak.error > 2 * weak.stderr).sum())
    text = ["Error against exact references (a Heun run at a much finer dt; see `bench_simulate.py`), against "
            "the cost of one unit of model time per node (ns per node-step / dt: a smaller dt costs more steps). "
            "Black line: the Pareto front; star: the default "
            f"({SIM_DEFAULT[0]}, dt = {SIM_DEFAULT[1]:g}). Weak errors below "
            f"their sampling error (grey bars) are not resolved: here {resolved} of {len(weak)} weak errors exceed "
            "twice their sampling error, so the weak panels show how small the bias is, not its ranking.",
            "", "Default on the front: " + "; ".join(f"{SIM_SHORT[q]}: {'yes' if v else 'no'}"
                                                     for q, v in on_front.items()),
            "", f"![simulator Pareto](report/{figs[0]})", "", markdown_table(wide), "",
            "Speed, numba kernel against the plain dense numpy reference (one `M @ u` per step) measured in the "
            "same run, CPU ns per node-step at D = 1e-3 (`numba at D=0`: the same run without draws; `noise ns`: "
            "the difference). The floor of this CPU: the kernel's floating-point operations per node-step "
            "(`flops_per_node_step` in the CSV: 61 Euler, 135 Heun) at the peak rate of the 256-bit vectors LLVM "
            "emits here (2 FMA units x 4 doubles x 2 flops per cycle), plus one standard normal drawn alone by the "
            "noise lanes (one SFC64 word, vectorised, and the ziggurat's fast path, whose two table reads stay "
            "scalar: LLVM does not emit gathers for this CPU). Targets of issue 17: 3 ns for replica batches, "
            "6 ns for single trajectories (Euler).", "", markdown_table(sp)]
    return "\n".join(text), head, figs


# --------------------------------------------------------------------------- tracker
def _track_default_rows(knob: pd.DataFrame) -> np.ndarray:
    is_def = np.zeros(len(knob), bool)
    for name, value in TRACK_DEFAULT.items():
        is_def |= ((knob.knob == name) & np.isclose(pd.to_numeric(knob.value, errors="coerce"), value)).to_numpy()
    return np.flatnonzero(is_def)


def _track_axes(axes, knob, speed):
    knob = knob.reset_index(drop=True)
    fps = 1e3 / knob.ms_per_frame
    d = _track_default_rows(knob)
    fronts = []
    for ax, col, name in zip(axes, ("rmse_px", "theta_rmse_deg"), ("position RMSE (px)", "polarity RMSE (deg)")):
        fronts.append(_front_plot(ax, 1.0 / fps, knob[col], [f"{v:g}" for v in knob.value], groups=knob.knob,
                                  default=d[0] if len(d) else None, x=fps))
        pipes = speed.set_index("pipeline")
        for pipe, color, label in (("decode", "0.4", "decode only"), ("hexbug", "C3", "hexbug track (with decoding)")):
            if pipe in pipes.index:
                f = pipes.loc[pipe, "fps_steady"]
                ax.axvline(f, color=color, ls="--", lw=1, label=f"{label}: {f:.0f} frames/s")
        if "trackpy" in pipes.index:
            tcol = "rmse_px" if col == "rmse_px" else "theta_axial_rmse_deg"
            tf, te = pipes.loc["trackpy", "fps"], pipes.loc["trackpy", tcol]
            label = f"trackpy pipeline: {tf:.2g} frames/s, {te:.3g} {'px' if col == 'rmse_px' else 'deg axial'}"
            top = np.nanmax(knob[col])
            if np.isfinite(te) and te < 30 * top:
                ax.plot(tf, te, "X", ms=10, color="k", label=label)
            else:  # far above the knobs: say so rather than squash them
                ax.plot([], [], "X", ms=10, color="k", label=label + " (off scale)")
                ax.axvline(tf, color="k", ls=":", lw=1)
        ax.set(xlabel="frames per second (1920x1080, 24 nodes)", ylabel=name)
        ax.legend(fontsize=6.5)
    return d, fronts


def _track_section(d: Path, figdir: Path, stamp: str, quick: bool):
    speed = pd.read_csv(d / "track_speed.csv")
    knob = pd.read_csv(d / "track_knobs.csv")
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.6))
    dflt, fronts = _track_axes(axes, knob, speed)
    fig.suptitle("Tracker: error vs frames per second of its knobs (values labelled; knob rows time tracking "
                 "on decoded frames; dashed: whole pipelines)" + (" [quick]" if quick else ""),
                 fontsize=8.5)
    figs = [_save(fig, figdir / "track_pareto.png", stamp)]
    dec = speed.loc[speed.pipeline == "decode", "fps"]
    dec = float(dec.iloc[0]) if len(dec) else np.nan
    sp = speed.copy()
    # each pipeline against OpenCV's decoding of the same file (the long recording's has its own row)
    base = {n: float(g.fps.iloc[0]) for n, g in speed[speed.pipeline.isin(["decode", "decode_long"])].groupby("frames")}
    sp["fps / decode fps"] = sp.fps_steady / sp.frames.map(base)
    kn = knob[["knob", "value", "ms_per_frame", "rmse_px", "theta_rmse_deg", "found"]].copy()
    kn.insert(3, "frames/s", 1e3 / knob.ms_per_frame)
    kn.insert(4, "tracking fps / decode fps", 1e3 / knob.ms_per_frame / dec)
    kn["default"] = np.isin(np.arange(len(kn)), dflt)
    head = {}
    pipes = speed.set_index("pipeline")
    if "hexbug" in pipes.index:
        head["tracker pipeline (decoding and first-frame search included): fps / decode-only fps"] = float(
            pipes.loc["hexbug", "fps"] / dec)
        head["tracker pipeline (decoding included): steady fps / decode-only fps"] = float(
            pipes.loc["hexbug", "fps_steady"] / dec)
        if "cpu_ms_per_frame" in pipes.columns:
            head["tracker pipeline: CPU ms per frame / decode-only CPU ms per frame"] = float(
                pipes.loc["hexbug", "cpu_ms_per_frame"] / pipes.loc["decode", "cpu_ms_per_frame"])
        head["tracker pipeline: position RMSE (px)"] = float(pipes.loc["hexbug", "rmse_px"])
        head["tracker pipeline: polarity RMSE (deg)"] = float(pipes.loc["hexbug", "theta_rmse_deg"])
    if "hexbug_long" in pipes.index:
        n_long = int(pipes.loc["hexbug_long", "frames"])
        head[f"tracker pipeline on {n_long} frames (first-frame search included): fps / decode-only fps"] = float(
            pipes.loc["hexbug_long", "fps"] / pipes.loc["decode_long", "fps"])
    if "trackpy" in pipes.index:
        head["trackpy pipeline: fps / decode-only fps"] = float(pipes.loc["trackpy", "fps"] / dec)
        head["trackpy pipeline: position RMSE (px)"] = float(pipes.loc["trackpy", "rmse_px"])
    on = [bool(len(dflt) and dflt[0] in set(f)) for f in fronts]
    spread = ""
    if len(dflt) > 1:
        ms = knob.ms_per_frame.to_numpy()[dflt]
        spread = (f" The default configuration is measured {len(dflt)} times (once per knob): {ms.min():.2f} to "
                  f"{ms.max():.2f} ms per frame, the timing noise of this run on a shared machine; differences "
                  "smaller than that are not resolved.")
    text = ["Error against the ground truth of a rendered 1920x1080 H.264 recording (24 nodes; see "
            "`bench_track.py`). Knob rows: one knob changed from the defaults "
            f"({', '.join(f'{k}={v:g}' for k, v in TRACK_DEFAULT.items())}, no downscaling) at a time. "
            "Ratios are to `cv2.VideoCapture` decoding alone on the same file, same run (knob rows time the "
            "tracking of frames already decoded, so their ratio is tracking-only speed over decoding speed). "
            "`decode` uses OpenCV's default FFmpeg threads (one per core), the issue's baseline; the tracker's "
            "reader asks for two more, and `decode_<n>_threads` is decoding alone with that setting. `fps` "
            "includes opening the file and the first frame's ring search, `fps_steady` leaves them out; "
            "`decode_long` and `hexbug_long` are the same on a longer recording (the bench's frames "
            "forwards and backwards in turn, `frames` long), where those one-off costs weigh what they do "
            "on a lab's recording of minutes. "
            "`decode_pyav` is PyAV decoding to planes alone, threaded as the tracker's reader does "
            "(`decode_pyav_1_thread`: one thread, the least CPU per frame), the floor under the tracker; "
            "`cpu_ms_per_frame` is the process's CPU time (all threads) per frame: with both cores busy in "
            "both pipelines, the tracker reaches the decode-only rate only if its CPU per frame is no more "
            "than OpenCV's decoding's." + spread,
            "", f"Default on the front: position {'yes' if on[0] else 'no'}, polarity {'yes' if on[1] else 'no'}.",
            "", f"![tracker Pareto](report/{figs[0]})", "", "Whole pipelines:", "", markdown_table(sp), "",
            "Knobs:", "", markdown_table(kn)]
    if (d / "track_ring_sizes.csv").exists():
        sizes = pd.read_csv(d / "track_ring_sizes.csv")
        fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
        for ax, col, what, unit, target in ((axes[0], "rmse_px", "position", "px", 0.02),
                                            (axes[1], "theta_rmse_deg", "polarity", "deg", 0.5)):
            for k, (name, sub) in enumerate(sizes.groupby("imaging", sort=False)):
                ax.plot(sub.r_out_px, sub[col], "o-", color=f"C{k}", label=name)
            ax.axhline(target, color="0.5", ls="--", lw=1, label=f"clean-frame target {target:g} {unit}")
            ax.set(xscale="log", yscale="log", xlabel="outer ring radius (px)", ylabel=f"{what} RMSE ({unit})")
            ax.legend(fontsize=7)
        fig.suptitle("Tracker accuracy against ring size (2 x 4 ladder, frames in memory; no point: no ring found)"
                     + (" [quick]" if quick else ""), fontsize=9)
        figs.append(_save(fig, figdir / "track_ring_sizes.png", stamp))
        found = sizes[sizes.found > 0]
        if len(found):
            head["tracker: smallest outer ring radius tracked (px)"] = float(found.r_out_px.min())
        text += ["", "Accuracy against the rings' outer radius (`ring_sizes` in `bench_track.py`; a wall of at least "
                 "1.2 px; `ring_search` says whether the ring size was found automatically or had to be given):",
                 "", f"![ring sizes](report/{figs[-1]})", "", markdown_table(sizes)]
    if (d / "track_structures.csv").exists():
        big = pd.read_csv(d / "track_structures.csv")
        text += ["", "Big ladders and frames (camera-like imaging, frames in memory, `structures` in "
                 "`bench_track.py`):", "", markdown_table(big)]
    return "\n".join(text), head, figs


# --------------------------------------------------------------------------- scenes
def _render_axes(ax, table):
    effects = [e for e in dict.fromkeys(table.effect) if e != "none"]
    y = np.arange(len(effects))
    for k, res in enumerate(dict.fromkeys(table.resolution)):
        sub = table[table.resolution == res].set_index("effect")
        base = sub.loc["none", "ms_per_frame"]
        extra = [sub.loc[e, "ms_per_frame"] - (0 if e == "encode_mp4v" else base) for e in effects]
        ax.barh(y + (k - 0.5) * 0.4, extra, 0.4, label=f"{res} (none: {base:.1f} ms)")
    ax.set_yticks(y, effects, fontsize=7)
    ax.axvline(0, color="k", lw=0.8)
    ax.set_xlabel("extra time per frame over no effects (ms)")
    ax.legend(fontsize=7)


def _scene_section(d: Path, figdir: Path, stamp: str, quick: bool):
    table = pd.read_csv(d / "render_cost.csv")
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 5))
    _render_axes(ax, table)
    ax.set_title("Scenes: cost of each imaging effect alone (encode_mp4v: writing the clean frames)"
                 + (" [quick]" if quick else ""), fontsize=9)
    figs = [_save(fig, figdir / "scenes_cost.png", stamp)]
    wide = table.pivot_table(index="effect", columns="resolution", values="ms_per_frame", sort=False)
    out = pd.DataFrame({"effect": wide.index})
    head = {}
    for res in wide.columns:
        base = wide.loc["none", res]
        out[f"{res} ms/frame"] = wide[res].to_numpy()
        out[f"{res} / none"] = wide[res].to_numpy() / base
        head[f"scenes {res}: frames/s with no effects"] = float(1e3 / base)
    text = ["Time per rendered frame of `SceneVideo.get_frame` with no effects and with each effect alone "
            "(see `bench_render.py`); ratios to the no-effect frame of the same run. There is no error axis: "
            "an effect is a choice of realism, not an approximation.", "", f"![scene costs](report/{figs[0]})", "",
            markdown_table(out)]
    return "\n".join(text), head, figs


# --------------------------------------------------------------------------- fit (generic: its CSV columns)
_TIME_COLS = ("seconds", "time_s", "wall_s", "cpu_s", "elapsed_s", "cost_s")


def _fit_section(d: Path, figdir: Path, stamp: str, quick: bool):
    frames_csv, budget_csv = d / "fit_vs_frames.csv", d / "fit_vs_budget.csv"
    if not (frames_csv.exists() and budget_csv.exists()):
        return _fit_generic(d, figdir, stamp, quick)
    fr, bu = pd.read_csv(frames_csv), pd.read_csv(budget_csv)
    for t in (fr, bu):
        t["case"] = [f"Pi={p:g}, D={n:g}" for p, n in zip(t.Pi, t.D)]
    plt = _plt()
    fig, axes = plt.subplots(2, 2, figsize=(11, 8.4))
    head = {}
    for ax, q in zip(axes[0], ("Pi", "D")):
        _front_plot(ax, fr.cpu_seconds_direct, fr[f"median_abs_err_{q}"], [f"{int(n)}" for n in fr.frames],
                    groups=fr.case, per_group=True)
        ax.set(xlabel="CPU seconds of the direct estimate (labels: frames)",
               ylabel=f"median |relative error| of {q}", title=f"direct estimate vs data length: {q}")
        ax.legend(fontsize=7)
    dflt = np.flatnonzero(bu.budget == FIT_DEFAULT_BUDGET)
    for ax, q in zip(axes[1], ("Pi", "D")):
        _front_plot(ax, bu.cpu_seconds, bu[f"median_rel_width_{q}"], [f"{int(b)}" for b in bu.budget],
                    groups=bu.case, per_group=True, default=dflt if len(dflt) else None)
        ax.set(xlabel=f"CPU seconds per fit (labels: simulation budget; {int(bu.frames.iloc[0])} frames)",
               ylabel=f"median relative width of the 95 % interval of {q}",
               title=f"step 2 vs simulation budget: {q}")
        ax.legend(fontsize=7)
    for ax in axes.flat:
        ax.title.set_fontsize(9)
    fig.suptitle("Fit: error of Pi and D vs seconds (simulated W=2 x L=12 recordings, known truth)"
                 + (" [quick]" if quick else ""), fontsize=9)
    figs = [_save(fig, figdir / "fit_pareto.png", stamp)]
    for case, g in fr.groupby("case", sort=False):
        big = g.loc[g.frames.idxmax()]
        head[f"fit direct, {case}, {int(big.frames)} frames: median rel. error of Pi"] = float(big.median_abs_err_Pi)
        head[f"fit direct, {case}, {int(big.frames)} frames: median rel. error of D"] = float(big.median_abs_err_D)
        head[f"fit direct, {case}, {int(big.frames)} frames: wall seconds"] = float(big.seconds_direct)
    base = bu[bu.budget == 0].set_index("case").cpu_seconds
    # step 2 alone: the fit at a budget less the direct estimate (budget 0) of the same recordings
    bu["step 2 CPU s / direct CPU s"] = [c / base.get(k, np.nan) - 1 for c, k in zip(bu.cpu_seconds, bu.case)]
    for case, g in bu.groupby("case", sort=False):
        top = g.loc[g.budget.idxmax()]
        head[f"fit step 2, {case}, {int(top.frames)} frames, budget {int(top.budget)}: CPU time / direct "
             "estimate's (issue 17 target <= 10)"] = float(top["step 2 CPU s / direct CPU s"])
    text = ["Synthetic recordings from the simulator with known (Pi, D) (see `bench_fit.py`); medians over "
            "seeds. Top: the direct estimate against the number of frames (the requirement: under 1 s for "
            "1e4 frames x 24 nodes). Bottom: step 2 (simulation-based refinement) against its budget of "
            f"simulations, with the interval width it buys; star: the default budget ({FIT_DEFAULT_BUDGET}), "
            "if measured. One Pareto front per (Pi, D) case. CPU times of step 2 (the fit at a budget less the "
            "direct estimate) are quoted as ratios to the direct estimate (budget 0) of the same recordings in "
            "the same run.", "", f"![fit Pareto](report/{figs[0]})", "",
            "Data length:", "", markdown_table(fr.drop(columns="case")), "", "Simulation budget:", "",
            markdown_table(bu.drop(columns="case"))]
    if (d / "fit_regimes.csv").exists():
        rg = pd.read_csv(d / "fit_regimes.csv")
        for r in rg.loc[rg.groupby("regime", sort=False).frames.idxmax()].itertuples():  # the longest records
            head[f"fit, {r.regime}, {int(r.frames)} frames: fraction of seeds with Pi identifiable"] = float(
                r.identifiable_Pi)
            head[f"fit, {r.regime}, {int(r.frames)} frames: coverage of the 95 % interval of D"] = float(r.coverage_D)
        text += ["", "Where the direct estimate is weak, against the record length (budget "
                 f"{int(rg.budget.iloc[0])}): below threshold the direct route cannot resolve Pi and the "
                 "simulator's confidence belt gives a finite interval when the record holds the information "
                 "(`identifiable_Pi`: a finite upper bound); far above threshold, with the polarities turning a "
                 "good part of a turn between frames, the direct D is biased (`median_abs_err_D_direct`) and "
                 "step 2's iterated correction removes it.", "", markdown_table(rg)]
    return "\n".join(text), head, figs


def _fit_generic(d: Path, figdir: Path, stamp: str, quick: bool):
    csvs = sorted(d.glob("*.csv"))
    if not csvs:
        raise FileNotFoundError(f"no CSV file in {d}")
    plt = _plt()
    text, head, figs = ["Error of the fitted Pi and D against the true values of simulated data, against the "
                        "seconds each fit costs (see `bench_fit.py`)."], {}, []
    for csv in csvs:
        df = pd.read_csv(csv)
        tcol = next((c for c in _TIME_COLS if c in df), next((c for c in df if "second" in c.lower()), None))
        ecols = [c for c in df if "err" in c.lower() and pd.api.types.is_numeric_dtype(df[c])
                 and "stderr" not in c.lower()][:4]
        gcol = next((c for c in ("knob", "stage", "method", "step") if c in df), None)
        text += ["", f"`{csv.name}`:", "", markdown_table(df)]
        if tcol is None or not ecols:
            continue
        fig, axes = plt.subplots(1, len(ecols), figsize=(4.6 * len(ecols), 4.2), squeeze=False)
        dflt = np.flatnonzero(df["default"].astype(bool)) if "default" in df else []
        for ax, e in zip(axes[0], ecols):
            err = df[e].abs()
            front = _front_plot(ax, df[tcol], err, groups=df[gcol] if gcol else None,
                                default=dflt[0] if len(dflt) else None)
            ax.set(xlabel=tcol, ylabel=e)
            ax.legend(fontsize=7)
            head[f"fit {csv.stem}: smallest {e}"] = float(np.nanmin(err))
            head[f"fit {csv.stem}: Pareto points of {e}"] = float(len(front))
        fig.suptitle(f"Fit: error vs cost ({csv.name})" + (" [quick]" if quick else ""), fontsize=9)
        figs.append(_save(fig, figdir / f"fit_{csv.stem}.png", stamp))
        text += ["", f"![fit {csv.stem}](report/{figs[-1]})"]
    return "\n".join(text), head, figs


# --------------------------------------------------------------------------- sweeps
def _sweep_axes(ax, table):
    """Speed-up over serial against workers: the batched cluster runs joined, ideal dotted, unbatched apart."""
    mode = table["mode"].astype(str)
    cluster = table[mode.str.startswith("local") & ~mode.str.contains("unbatched")]
    top = max(2, int(table["workers"].max()))
    ax.plot([0, top], [0, top], ":", color="0.5", lw=1, label="ideal (x workers)")
    ax.plot(cluster.workers, cluster.ratio_to_serial, "o-", color="C0", label="local cluster")
    for _, r in cluster.iterrows():
        ax.annotate(f"x{r.ratio_to_serial:.2f}", (r.workers, r.ratio_to_serial), textcoords="offset points",
                    xytext=(5, -11), fontsize=8)
    loose = table[mode.str.contains("unbatched")]
    if len(loose):
        ax.plot(loose.workers, loose.ratio_to_serial, "s", color="C3", label="one task per submission")
    ax.axhline(1.0, color="0.3", lw=0.8, label="serial (one core)")
    ax.set(xlim=(0, top + 0.3), ylim=(0, top + 0.3), xlabel="local workers", ylabel="tasks per second / serial")
    ax.legend(fontsize=7)


def _sweep_section(d: Path, figdir: Path, stamp: str, quick: bool):
    table = pd.read_csv(d / "sweep_speed.csv")
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4))
    _sweep_axes(ax, table)
    ax.set_title(f"Sweeps: scaling of the smoke sweep, {int(table.n_tasks.iloc[0])} tasks of "
                 f"{table.task_cpu_s.mean():.2f} s CPU" + (" [quick]" if quick else ""), fontsize=9)
    figs = [_save(fig, figdir / "sweep_speed.png", stamp)]
    head = {f"sweeps {m}: tasks per second": float(v) for m, v in zip(table["mode"], table.tasks_per_s)}
    for m, v in zip(table["mode"], table.ratio_to_serial):
        if m != "serial":
            head[f"sweeps {m}: ratio to serial"] = float(v)
    text = ["`sweeps/smoke.toml` (W = 2, L = 12 ladder) run by `modelfit.sweeps.sweep.run_sweep` serially in one "
            "process (the baseline, one core: single-threaded BLAS like the workers), then on a local Dask "
            "cluster of 1, 2 and 3 worker processes with tasks sent in batches (about four per worker), and on 2 "
            "workers with one task per submission (see `bench_sweep.py`); cluster start-up and a warm-up sweep are "
            "timed apart. The figure is the scaling curve. On a shared machine a worker only helps as much as a "
            "core is free (see the load average).",
            "", f"![sweeps](report/{figs[0]})", "", markdown_table(table)]
    return "\n".join(text), head, figs


# --------------------------------------------------------------------------- normal modes
def _modes_section(d: Path, figdir: Path, stamp: str, quick: bool):
    table = pd.read_csv(d / "modes_speed.csv")
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    x = np.arange(len(table))
    ax.bar(x - 0.2, table.first_round_cpu_s, 0.4, color="0.6", label="first round's method")
    ax.bar(x + 0.2, table.cpu_s, 0.4, color="C0", label="normal_modes")
    ax.set_yscale("log")
    ax.set_xticks(x, [f"{c}\n({n} modes)" for c, n in zip(table.case, table.n_modes)], fontsize=8)
    ax.set_ylabel("CPU seconds (one core)")
    ax.legend(fontsize=7)
    ax.set_title("Normal modes: CPU time side by side" + (" [quick]" if quick else ""), fontsize=9)
    figs = [_save(fig, figdir / "modes_speed.png", stamp)]
    head = {}
    for r in table.itertuples():
        head[f"modes {r.case} ({r.n_modes} modes, whole levels): CPU s"] = float(r.cpu_s)
        head[f"modes {r.case}: first round's CPU s / now (same run)"] = float(r.speedup)
        head[f"modes {r.case}: largest error of omega^2 against the closed form"] = float(r.max_omega2_error)
    cols = ["case", "dof", "k", "n_modes", "level_size_at_k", "cpu_s", "first_round", "first_round_cpu_s", "speedup",
            "max_omega2_error", "max_orthonormality_error", "max_residual", "first_round_n_modes",
            "first_round_level_whole", "first_round_max_omega2_error", "load_before", "load_after"]
    text = ["`hexbug_tracking.lattice.normal_modes` on ideal ladders against the first round's method in the same "
            "run (see `bench_modes.py`): for the full spectrum dense `eigh` with the canonical basis of each "
            "degenerate level by pivoting on the explicit projector; for the lowest k modes ARPACK shift-invert "
            "Lanczos with k + 8 vectors. `normal_modes` computes the canonical basis from the level's "
            "orthonormal basis only (O(n d^2) per level) and the lowest modes with a block shift-invert "
            "subspace iteration on a banded Cholesky factor, completed to whole degenerate levels "
            "(`level_size_at_k`: the size of the level holding mode k). Errors against the closed form "
            "`ladder_mode_closed_form`. CPU time with a single-threaded BLAS.",
            "", f"![modes](report/{figs[0]})", "", markdown_table(table[[c for c in cols if c in table]])]
    return "\n".join(text), head, figs


# --------------------------------------------------------------------------- memory
def _memory_section(d: Path, figdir: Path, stamp: str, quick: bool):
    table = pd.read_csv(d / "memory.csv")
    head = {}
    for r in table.itertuples():
        if r.command != "baseline":
            head[f"memory: hexbug {r.command}, {r.input}: peak resident MB (limit {r.limit_MB:.0f})"] = float(
                r.peak_rss_MB)
        else:
            head["memory: a hexbug process with its libraries loaded, no work: peak resident MB"] = float(r.peak_rss_MB)
    text = ["Peak resident memory (`VmHWM`) of each command in its own process, run as `hexbug` runs it (see "
            "`bench_memory.py`): `hexbug track` on a 1920x1080 H.264 video of a W = 2 x L = 12 ladder, `hexbug fit` "
            "on a simulated recording at the default budget. The ceilings of issue 17: 1 GB and 2 GB. The "
            "baseline row is a process that only loads the libraries (numpy, OpenCV, numba, ...).", "",
            markdown_table(table)]
    return "\n".join(text), head, []


def _structure_section(d: Path, figdir: Path, stamp: str, quick: bool):
    table = pd.read_csv(d / "structure_fit.csv")
    head = {}
    for r in table.itertuples():
        for key, what in (("coverage_Pi", "coverage of the 95 % interval of Pi"),
                          ("coverage_D", "coverage of the 95 % interval of D"),
                          ("median_rel_err_Pi", "median relative error of Pi"),
                          ("gof_flagged_fraction", "fraction of seeds the goodness of fit flags")):
            head[f"structure {r.method}: {what}"] = float(getattr(r, key))
    text = ["`hexbug fit` on recordings of a ladder whose springs bend between finite rings (omega_1^2 = 0.0253, "
            "twice the ideal network's; Pi = 0.3, D = 0.1, 10^4 frames, budget 16; see `bench_structure.py`), with "
            "the ideal structure (`--structure ideal`, the default), the structure measured from the same recording "
            "(`--structure measured`) and the ideal one with a fitted transverse factor (`--separate-stiffness`): "
            "coverage of the intervals over the seeds, the errors, how often the goodness-of-fit check flags the "
            "model, the omega_1^2 used and the seconds of one fit.", "", markdown_table(table)]
    return "\n".join(text), head, []


def _fit_video_section(d: Path, figdir: Path, stamp: str, quick: bool):
    table = pd.read_csv(d / "fit_video_summary.csv")
    head = {}
    for r in table[(table.exposure.astype(str) == "all") & (table.fit == "camera")].itertuples():
        for q in ("Pi", "D"):
            head[f"fit on tracked video, {r.regime}, {r.fit} fit: coverage of the 95 % interval of {q} "
                 f"({r.n} fits)"] = float(getattr(r, f"coverage_{q}"))
            head[f"fit on tracked video, {r.regime}, {r.fit} fit: median relative error of {q}"] = float(
                getattr(r, f"median_abs_err_{q}"))
    text = ["Camera-like scenes (H.264, optical blur, sensor noise, motion blur over exposures 0, 0.5 and 1 of "
            "the frame interval) of the noise-induced oscillation and of the collective rotation far above "
            "threshold (H.264 quality 81, crf 23; `rotation_q95` the same rotation at quality 95, crf 18), "
            "rendered, tracked with `hexbug track` and fitted (see `bench_fit_video.py`): `camera` is "
            "`hexbug fit` as it is, `naive` the fit without the exposure model (`--noise-correction off --exposure "
            "0`), `truth` the same seeds' exact truth tables. Per setting: the median |relative error|, the "
            "coverage of the 95 % intervals with its Clopper-Pearson band, the error relative to the truth "
            "fit's (the goal: within 1.2x, coverage consistent with 95 %) and `gof_flagged`, the fraction of fits "
            "whose goodness-of-fit check says the model does not describe the data (p < 0.01).", "",
            markdown_table(table.drop(columns=["wall_s_total", "cpu_s_per_video"], errors="ignore"))]
    return "\n".join(text), head, []


SECTIONS = {"simulate": _sim_section, "track": _track_section, "scenes": _scene_section, "fit": _fit_section,
            "sweep": _sweep_section, "modes": _modes_section, "memory": _memory_section,
            "structure": _structure_section, "fit_video": _fit_video_section}


def _summary_figure(outdir: Path, sec_data: dict, stamp: str, quick: bool) -> str | None:
    """The main plot: one panel per benchmark that ran (2 x 2 at most)."""
    plt = _plt()
    panels = []
    sim = sec_data.get("simulate")
    if sim is not None:
        panels.append("simulate")
    for name in ("track", "sweep", "scenes"):
        if sec_data.get(name) is not None:
            panels.append(name)
    panels = panels[:4]
    if not panels:
        return None
    rows = 1 if len(panels) <= 2 else 2
    fig, axes = plt.subplots(rows, 2, figsize=(12, 4.6 * rows), squeeze=False)
    for ax, name in zip(axes.flat, panels):
        d = Path(sec_data[name])
        if name == "simulate":
            acc = _sim_accuracy(d)
            s = acc[acc.quantity == "strong_u_D0"].reset_index(drop=True)
            cost = s.ns_per_node_per_time
            is_def = np.flatnonzero((s.integrator == SIM_DEFAULT[0]) & np.isclose(s.dt, SIM_DEFAULT[1]))
            _front_plot(ax, cost, s.error, [f"{dt:g}" for dt in s.dt], groups=s.integrator,
                        default=is_def[0] if len(is_def) else None)
            ax.set(xlabel="CPU ns per node per unit model time", ylabel="strong error max |u - u_ref| (l_a)",
                   title="Simulator: scheme x dt (labels: dt)")
            ax.legend(fontsize=7)
        elif name == "track":
            knob, speed = pd.read_csv(d / "track_knobs.csv"), pd.read_csv(d / "track_speed.csv")
            _track_axes([ax], knob, speed)
            ax.set_title("Tracker: knobs vs the decode-only and trackpy pipelines")
        elif name == "sweep":
            _sweep_axes(ax, pd.read_csv(d / "sweep_speed.csv"))
            ax.set_title("Sweeps: speed-up over serial against local workers")
        else:
            _render_axes(ax, pd.read_csv(d / "render_cost.csv"))
            ax.set_title("Scenes: cost of each imaging effect")
        ax.title.set_fontsize(9)
    for ax in list(axes.flat)[len(panels):]:
        ax.axis("off")
    fig.suptitle("hexbug bench: what accuracy costs in time" + (" [quick]" if quick else ""), fontsize=11)
    return _save(fig, outdir / "summary.png", stamp)


def write_report(outdir, runs: list, info: dict, *, benchmarks, quick: bool, total_seconds: float) -> Path:
    """Write ``OUTDIR/REPORT.md``, its figures in ``OUTDIR/report/`` and ``OUTDIR/report/summary.json``.

    Parameters
    ----------
    outdir : path
    runs : list of dict
        What :func:`modelfit.bench.run_benchmark` returned, one per benchmark (in order).
    info : dict
        :func:`modelfit.bench.machine_info`.
    benchmarks : sequence of Benchmark
    quick : bool
    total_seconds : float

    Returns
    -------
    Path
    """
    outdir = Path(outdir)
    figdir = outdir / "report"
    figdir.mkdir(parents=True, exist_ok=True)
    titles = {b.name: b.title for b in benchmarks}
    sections, headline, statuses, ok_dirs = [], {}, [], {}
    for r in runs:
        name = r["name"]
        stamp = footer(info, r["load"])
        body, status, note = "", r["status"], r["note"]
        if status == "ok":
            try:
                body, head, _ = SECTIONS[name](Path(r["outdir"]), figdir, stamp, quick)
                headline.update(head)
                ok_dirs[name] = r["outdir"]
                own = [_restamp(p, figdir / f"{name}_script_{p.name}", stamp)
                       for p in sorted(Path(r["outdir"]).glob("*.png"))]
                if own:
                    body += "\n\nThe script's own figures:\n\n" + "\n".join(
                        f"![{p}](report/{p})" for p in own)
            except Exception as exc:  # a broken table must not hide the other sections
                status, note = "failed", f"report could not read its results: {type(exc).__name__}: {exc}"
                (figdir / f"{name}_report_error.txt").write_text(traceback.format_exc())
        statuses.append({"benchmark": name, "status": status, "wall s": r["seconds"], "load avg (mean)":
                         r["load"]["mean"], "load avg (max)": r["load"]["max"], "note": note or ""})
        if status != "ok":
            body = f"**Not in this report ({status}):** {note}"
            if Path(r["outdir"], "log.txt").exists():
                body += f" Log: `report/{name}/log.txt`."
        load = (f", load average {r['load']['mean']:.1f} (max {r['load']['max']:.1f}) on {info['cores']} cores"
                if np.isfinite(r["load"]["mean"]) else "")
        sections.append(f"## {titles.get(name, name)}\n\n_{r['script']}: {status}, {r['seconds']:.0f} s wall{load}."
                        f"_\n\n{body}\n")
    loads = [r["load"]["mean"] for r in runs if np.isfinite(r["load"]["mean"])]
    stamp = footer(info, {"mean": float(np.mean(loads)) if loads else np.nan,
                          "max": max((r["load"]["max"] for r in runs if np.isfinite(r["load"]["max"])),
                                     default=np.nan)})
    try:
        main_fig = _summary_figure(figdir, ok_dirs, stamp, quick)
    except Exception as exc:
        main_fig = None
        (figdir / "summary_error.txt").write_text(f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}")
    head_df = pd.DataFrame({"quantity": list(headline), "value": list(headline.values())})
    lines = [f"# hexbug bench: what accuracy costs in time{' (quick)' if quick else ''}", "",
             f"Machine: {info['cpu']}, {info['cores']} cores. Versions: python {info['python']}, numpy "
             f"{info['numpy']}, numba {info['numba']}, opencv {info['opencv']}, hexbug {info['suite']}. "
             f"Date: {info['date']}. Total {total_seconds / 60:.1f} min"
             + (" (the benchmarks marked 'kept from an earlier run' below are that run's results)"
                if any("kept from an earlier run" in (r.get("note") or "") for r in runs) else "") + ". "
             f"Rerun: `hexbug bench{' --quick' if quick else ''} -o {outdir.name or '.'}`.", "",
             "Absolute times depend on the machine and on what else runs on it (the load average is given "
             "for every benchmark); speeds are quoted as ratios to a baseline measured in the same run where "
             "one exists. Errors are against exact ground truth or a much finer reference.", "",
             "## Summary", ""]
    if main_fig:
        lines += [f"![main plot](report/{main_fig})", ""]
    lines += [markdown_table(head_df, max_rows=None) if len(head_df) else "No benchmark finished.", "", "## Benchmarks run", "",
              markdown_table(pd.DataFrame(statuses)), ""]
    text = "\n".join(lines + sections)
    path = outdir / "REPORT.md"
    atomic_write(path, lambda tmp: Path(tmp).write_text(text))
    write_json(figdir / "summary.json", {"info": info, "quick": quick, "total_seconds": total_seconds,
                                            "runs": statuses, "headline": headline, "main_figure": main_fig})
    return path
