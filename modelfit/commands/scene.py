"""``hexbug scene``: a synthetic recording (video + exact ground truth) from a scene file."""

from __future__ import annotations

from pathlib import Path

from hexbug_tracking.errors import SceneError


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "scene", help="make a synthetic video with exact ground truth from a scene file",
        description="Simulate the scene's ladder and render what its camera sees. Writes, in DIR: the video "
                    "(video.mp4 or video.avi), truth.parquet (ring centres in pixels, Hexbug tail-to-head angle, "
                    "a 'visible' column), scene_resolved.toml (every default filled in) and trajectory.npz "
                    "(model units). Only the imaging effects the scene names are applied.")
    p.add_argument("scene", type=Path, help="scene file (TOML); see modelfit/scene.py for the keys")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="DIR", help="output folder")
    p.add_argument("--frames", type=int, default=None, metavar="N",
                   help="only the first N frames (a quick preview; the same frames as the full video)")
    p.add_argument("--preview", type=Path, default=None, metavar="PNG",
                   help="also write the middle frame, annotated with the true centres and polarities")
    p.set_defaults(func=main)


def main(args) -> None:
    from ..scene import load_scene, make_scene

    if args.frames is not None and args.frames < 1:
        raise SceneError(f"--frames must be >= 1, got {args.frames}")
    scene = load_scene(args.scene)
    paths = make_scene(scene, args.output, frames=args.frames, preview=args.preview)
    for key in ("video", "truth", "scene", "trajectory", "preview"):
        if key in paths:
            print(f"wrote {paths[key]}")
