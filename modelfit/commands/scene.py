"""``hexbug scene``: a synthetic recording (video + exact ground truth) from a scene file
(:func:`modelfit.scenes.recording.make_scene`)."""

from __future__ import annotations

from pathlib import Path

NAME = "scene"
HELP = "make a synthetic video with exact ground truth from a scene file"
DESCRIPTION = ("Simulate the scene's ladder and render what its camera sees. Writes, in DIR: the video (video.mp4 "
               "or video.avi), truth.parquet (ring centres in pixels, Hexbug tail-to-head angle, a 'visible' "
               "column), scene_resolved.toml (every default filled in) and trajectory.npz (model units). Only the "
               "imaging effects the scene names are applied.")


def add_arguments(p) -> None:
    p.add_argument("scene", type=Path, help="scene file (TOML); see docs/architecture.md and modelfit/scenes/scene.py "
                                            "for the keys")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="DIR", help="output folder")
    p.add_argument("--frames", type=int, default=None, metavar="N",
                   help="only the first N frames (a quick preview; the same frames as the full video)")
    p.add_argument("--network", type=Path, default=None, metavar="FILE",
                   help="the network to simulate and draw (a network file, TOML/JSON), instead of the scene's "
                        "[structure] network")
    p.add_argument("--preview", type=Path, default=None, metavar="PNG",
                   help="also write the middle frame, annotated with the true centres and polarities")


def main(args) -> None:
    from ..scenes.recording import make_scene
    from ..scenes.scene import load_scene

    scene = load_scene(args.scene, network=args.network)
    paths = make_scene(scene, args.output, frames=args.frames, preview=args.preview)
    for key in ("video", "truth", "scene", "trajectory", "preview"):
        if key in paths:
            print(f"wrote {paths[key]}")
