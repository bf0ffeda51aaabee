"""``hexbug track-batch``: track many videos through the sweep engine
(:func:`modelfit.sweeps.videos.track_batch`)."""

from __future__ import annotations

from pathlib import Path

from .cluster import add_cluster_options, cluster_kwargs

NAME = "track-batch"
HELP = "track many videos through the sweep engine (one Dask task per video)"
DESCRIPTION = ("Track every VIDEO (file or image folder) of a W x L ladder as one Dask task: the worker writes "
               "OUTDIR/tracks/<name>.parquet; OUTDIR/results.parquet has one row per video with its status, error "
               "and tracking summary. A rerun skips the videos already tracked; a failing video is retried, then "
               "reported, and the others go on. On a cluster the videos and OUTDIR must be on a filesystem the "
               "workers see.")


def add_arguments(p) -> None:
    p.add_argument("videos", type=Path, nargs="+", metavar="VIDEO", help="video files or folders of images")
    p.add_argument("--width", type=int, required=True, help="number of rows W of the ladder")
    p.add_argument("--length", type=int, required=True, help="number of free columns L")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="OUTDIR", help="output folder")
    p.add_argument("--ring-radius", type=float, default=None, metavar="PX", help="outer ring radius in pixels")
    p.add_argument("--contrast", choices=("auto", "dark", "light"), default="auto", help="ring contrast")
    p.add_argument("--fps", type=float, default=None, help="frame rate, overriding the files'")
    add_cluster_options(p)


def main(args) -> int:
    from ..sweeps.videos import track_batch

    options = {"ring_radius_px": args.ring_radius, "contrast": args.contrast, "fps": args.fps}
    result = track_batch(args.videos, args.output, width=args.width, length=args.length, **cluster_kwargs(args),
                         **options)
    print(f"{result.n_tasks} videos: {result.n_skipped} already tracked, {result.n_run - result.n_failed} tracked now, "
          f"{result.n_failed} failed")
    for _, row in result.table[result.table["status"] != "ok"].iterrows():
        print(f"  failed {row['video']}: {row['error']}")
    print(f"wrote {result.outdir / 'results.parquet'} and {result.outdir / 'tracks'}/")
    return 1 if result.n_failed else 0
