"""``hexbug demo``: the main job on the bundled sample recording (:func:`modelfit.demo.run_demo`)."""

from __future__ import annotations

from pathlib import Path

NAME = "demo"
HELP = "run the main job on the bundled sample recording"
DESCRIPTION = ("Track the bundled sample video (a synthetic 2 x 12 ladder in the oscillating regime with exact ground "
               "truth), analyse the tracks, fit Pi and D through the simulator and draw the experiment-vs-model "
               "figures; print the fitted values beside the truth.")


def add_arguments(p) -> None:
    from ..demo import DEMO_BUDGET

    p.add_argument("-o", "--output", type=Path, default=Path("demo_output"),
                   help="output folder (default: demo_output/)")
    p.add_argument("--budget", type=int, default=DEMO_BUDGET,
                   help=f"simulated replicas of the fit (default {DEMO_BUDGET})")


def main(args) -> None:
    from hexbug_tracking.analysis import format_analysis
    from hexbug_tracking.io.tracks import tracks_metadata

    from ..demo import run_demo
    from ..fit.pipeline import format_fit

    out = run_demo(args.output, budget=args.budget)
    tracks, truth, fit = out["tracks"], out["truth"], out["fit"]
    print(f"hexbug demo: tracked {out['video']} ({tracks_metadata(tracks).summary['frames']} frames) in "
          f"{out['seconds']['track']:.1f} s")
    print(format_analysis(out["analysis"]))
    print(f"outputs in {Path(args.output) / 'analysis'}/")
    print(format_fit(fit))
    for name in ("Pi", "D"):
        est = getattr(fit.indirect, name)
        value = f"{est.value:.4g}" if est else "not identifiable"
        error = f" ({100 * (est.value / truth[name] - 1):+.1f} %)" if est else ""
        print(f"fitted {name} = {value}{error}, truth {truth[name]:.4g}")
    if out["compare_skipped"]:
        print(f"comparison figures skipped: {out['compare_skipped']}")
    cost = ", ".join(f"{k} {v:.1f} s" for k, v in out["seconds"].items())
    print(f"cost: {cost}")
    print(f"outputs in {Path(args.output)}/: " + ", ".join(str(Path(p).relative_to(args.output)) for p in out["files"]))
