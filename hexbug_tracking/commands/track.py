"""``hexbug track``: a video of an active ladder -> the tracks table (ring centres and polarities)."""

from __future__ import annotations

from pathlib import Path

NAME = "track"
HELP = "track ring centres and Hexbug polarities in a video"
DESCRIPTION = ("Track an active-ladder video: find the W x L rings (size, contrast and markers automatic; or the "
               "rings of any --network), assign lattice sites (row 0 / col 0 top-left in the image), follow every "
               "ring to sub-pixel accuracy and every Hexbug's polarity (tail-to-head angle), and write the tracks "
               "table (one row per frame and node, NaN where a node is hidden). Input: a video file (mp4, avi, mkv, "
               "...) or a folder of PNG/TIFF images. Work is kept in OUTPUT.partial/ chunk by chunk; --resume "
               "continues an interrupted run.")


def add_arguments(p) -> None:
    from ..detect.rings import N_ANGLES
    from ..lattice import DEFAULT_PRESTRETCH
    from ..track import DEFAULT_CHUNK

    p.add_argument("video", type=Path, help="video file or folder of images")
    p.add_argument("--width", type=int, default=None, help="number of rows W of the ladder")
    p.add_argument("--length", type=int, default=None, help="number of free columns L")
    p.add_argument("--network", type=Path, default=None, metavar="FILE",
                   help="the filmed spring network (a network file, TOML or JSON: docs/architecture.md), instead "
                        "of --width/--length; its rings are assigned to its sites")
    p.add_argument("-o", "--output", type=Path, required=True, help="tracks table, .parquet or .csv")
    p.add_argument("--prestretch", type=float, default=DEFAULT_PRESTRETCH,
                   help=f"prestretch of the filmed ladder, written to the metadata (default {DEFAULT_PRESTRETCH})")
    p.add_argument("--exposure", type=float, default=None, metavar="F",
                   help="the camera's shutter time as a fraction of the frame interval, 0..1, written to the "
                        "metadata for the fit (default: not known)")
    p.add_argument("--ring-radius", type=float, default=None, metavar="PX",
                   help="outer ring radius in pixels (default: automatic)")
    p.add_argument("--contrast", choices=("auto", "dark", "light"), default="auto",
                   help="dark rings on a light floor, light rings on a dark floor (default: auto)")
    p.add_argument("--roi", type=str, default=None, metavar="X,Y,W,H",
                   help="region of the first frame holding the rings (pixels)")
    p.add_argument("--marker-color", type=str, default=None, metavar="COLOUR",
                   help="head-marker colour: a name (red, green, ...), #rrggbb or r,g,b (default: automatic)")
    p.add_argument("--first", type=int, default=0, metavar="N", help="first frame (0-based, default 0)")
    p.add_argument("--last", type=int, default=None, metavar="N", help="last frame, inclusive (default: the end)")
    p.add_argument("--fps", type=float, default=None, help="frame rate, overriding the file's (image folders: 30)")
    p.add_argument("--rays", type=int, default=N_ANGLES, metavar="N",
                   help=f"rays cast per ring (default {N_ANGLES}; more rays, smaller error on clean footage, "
                        "longer measuring: benchmarks/REPORT.md)")
    p.add_argument("--chunk", type=int, default=DEFAULT_CHUNK, metavar="FRAMES",
                   help=f"frames per chunk of saved work (default {DEFAULT_CHUNK})")
    p.add_argument("--resume", action="store_true", help="continue an interrupted run from OUTPUT.partial/")
    p.add_argument("--camera", type=str, default=None, metavar="CAMERA.json",
                   help="the camera's lens model (hexbug calibrate), or 'none' for a distortion-free lens: adds the "
                        "floor coordinates x_floor, y_floor, theta_floor (a tilted camera's positions on the floor "
                        "plane, fitted to the rest lattice; docs/architecture.md 'Camera geometry')")
    p.add_argument("--reference-frame", type=int, default=None, metavar="N",
                   help="with --camera: fit the floor plane to frame N, the ladder filmed at rest (default: the "
                        "nodes' median positions, right when the ladder moves about its rest shape)")
    p.add_argument("--spacing-cm", type=float, default=None, metavar="CM",
                   help="with --camera: the rest lattice spacing in cm; floor coordinates in cm instead of lattice "
                        "spacings")
    p.add_argument("--annotate", type=Path, default=None, metavar="OUT",
                   help="also draw rings, polarity arrows and trajectories: OUT.mp4/.avi or a folder of PNGs")
    p.add_argument("--quiet", action="store_true", help="no progress bar, no summary")


def main(args) -> None:
    import shutil

    from ..annotate import annotate_video
    from ..errors import VideoError
    from ..io.network import read_network
    from ..io.tracks import tracks_format, tracks_metadata, write_tracks
    from ..io.video import TruncatedVideoError
    from ..track import track_video

    tracks_format(args.output)  # an unknown output extension fails before any work
    floor = _floor_step(args)  # so does a bad camera file ...
    network = read_network(args.network) if args.network is not None else None  # ... or network file
    partial = args.output.with_name(args.output.name + ".partial")
    if not args.resume and partial.exists():
        shutil.rmtree(partial)
    try:
        table = track_video(args.video, width=args.width, length=args.length, network=network,
                            ring_radius_px=args.ring_radius,
                            contrast=args.contrast, roi=args.roi, marker_color=args.marker_color, first=args.first,
                            last=args.last, chunk=args.chunk, resume_dir=partial, progress=not args.quiet,
                            fps=args.fps, n_angles=args.rays, prestretch=args.prestretch, exposure=args.exposure)
    except TruncatedVideoError as exc:
        if exc.partial is None:
            raise
        write_tracks(floor(exc.partial), args.output)
        shutil.rmtree(partial, ignore_errors=True)
        raise VideoError(f"{exc}; the tracks of the {exc.frames_read - args.first} readable frames were written to "
                         f"{args.output}") from None
    table = floor(table)
    write_tracks(table, args.output)
    if args.annotate is not None:
        annotate_video(args.video, table, args.annotate, progress=not args.quiet)
    if not args.quiet:
        meta = tracks_metadata(table)
        s, rm = meta.summary, meta.parameters["ring_model"]
        print(f"tracked {s['frames']} frames x {s['nodes']} nodes in {s['elapsed_s']:.1f} s "
              f"({s['frames_per_s']:.1f} frames/s); nodes found per frame: mean {s['found_per_frame_mean']:.2f}, "
              f"min {s['found_per_frame_min']}; {s['missing']} missing positions in {s['gaps']} gaps "
              f"(longest {s['longest_gap']} frames); rings: {'light' if rm['sign'] > 0 else 'dark'}, "
              f"radii {rm['r_in']:.2f}/{rm['r_out']:.2f} px, ladder at {s['lattice_angle_deg']:.2f} deg")
        markers = sum(c is not None for c in meta.parameters["markers"]["colour"])
        print(f"head/tail: markers on {markers} of {s['nodes']} nodes; lowest sign confidence "
              f"{min(s['sign_confidence']):.3f}" + (f"; uncertain for nodes {s['uncertain_heading_nodes']}"
                                                    if s["uncertain_heading_nodes"] else ""))
        if args.camera is not None:
            f = meta.camera.calibration["floor"]
            print(f"floor coordinates in {'cm' if f['units'] == 'cm' else 'lattice spacings'}, plane fitted to the "
                  f"{f['reference']} ({f['n_fitted']} nodes, {f['residual_px']:.3f} px rms), "
                  f"{f['px_per_unit']:.2f} px per {'cm' if f['units'] == 'cm' else 'spacing'} at the frame centre")
        print(f"wrote {args.output}" + (f" and {args.annotate}" if args.annotate is not None else ""))


def _floor_step(args):
    """What turns the tracks into tracks with floor coordinates (``--camera``), or leaves them."""
    from ..errors import ParameterError

    if args.camera is None:
        if args.reference_frame is not None or args.spacing_cm is not None:
            raise ParameterError("--reference-frame and --spacing-cm set the floor coordinates of --camera; give "
                                 "--camera camera.json (or --camera none for a distortion-free lens)")
        return lambda table: table
    from ..camera import read_camera
    from ..floor import floor_coordinates
    from ..io.video import open_source

    camera = None if args.camera.strip().lower() == "none" else read_camera(args.camera)
    with open_source(args.video, fps=args.fps) as src:
        size = (src.shape[1], src.shape[0])
    return lambda table: floor_coordinates(table, camera, reference_frame=args.reference_frame,
                                           spacing_cm=args.spacing_cm, image_size=size)
