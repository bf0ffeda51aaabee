"""``hexbug calibrate``: a camera's intrinsics and lens distortion from views of a calibration board
(:func:`hexbug_tracking.calibration.calibrate_camera`), written to ``camera.json``."""

from __future__ import annotations

from pathlib import Path

NAME = "calibrate"
HELP = "camera intrinsics and lens distortion from images of a checkerboard or ChArUco board"
DESCRIPTION = ("Calibrate the camera that films the ladder: find a checkerboard's (or a ChArUco board's) corners in "
               "each image, fit OpenCV's pinhole model with lens distortion (k1, k2, p1, p2, k3) to all views, and "
               "write camera.json (lengths in pixels) for 'hexbug track --camera'. Take 10-20 views of the flat "
               "board with the experiment's camera at its resolution, tilted different ways and covering the whole "
               "frame, corners included. IMAGES are image files or folders of them. Prints the RMS reprojection "
               "error and how many images showed the board.")


def add_arguments(p) -> None:
    from ..calibration import ARUCO_DICTIONARY, BOARDS

    p.add_argument("images", type=Path, nargs="+", metavar="IMAGES", help="images of the board (files or folders)")
    p.add_argument("-o", "--output", type=Path, required=True, help="the camera file to write (.json)")
    p.add_argument("--board", choices=BOARDS, default="checkerboard", help="the board's kind (default checkerboard)")
    p.add_argument("--pattern", type=str, default="10x7", metavar="COLSxROWS",
                   help="squares across and down, as counted on the board (default 10x7: 9 x 6 inner corners)")
    p.add_argument("--square-mm", type=float, default=None, metavar="MM",
                   help="side of a square in mm (only the unit of the board poses; the intrinsics do not depend on it)")
    p.add_argument("--marker-fraction", type=float, default=0.7, metavar="F",
                   help="ChArUco: marker side over square side (default 0.7)")
    p.add_argument("--dictionary", type=str, default=ARUCO_DICTIONARY,
                   help=f"ChArUco: the cv2.aruco dictionary of the markers (default {ARUCO_DICTIONARY})")
    p.add_argument("--quiet", action="store_true", help="no progress bar, no summary")


def main(args) -> None:
    from ..calibration import calibrate_camera
    from ..camera import write_camera
    from ..errors import ParameterError

    if args.output.suffix.lower() != ".json":
        raise ParameterError(f"-o {args.output}: the camera file is JSON; name it camera.json")
    camera, report = calibrate_camera(args.images, board=args.board, pattern=args.pattern, square_mm=args.square_mm,
                                      marker_fraction=args.marker_fraction, dictionary=args.dictionary,
                                      progress=not args.quiet)
    write_camera(camera, args.output)
    if not args.quiet:
        k, d = camera.matrix, camera.distortion
        print(f"calibrated from {len(report['used'])} of {report['images']} images: RMS reprojection error "
              f"{report['rms_px']:.3f} px; fx {k[0, 0]:.1f} px, fy {k[1, 1]:.1f} px, principal point "
              f"({k[0, 2]:.1f}, {k[1, 2]:.1f}) px; distortion k1 {d[0]:.4f}, k2 {d[1]:.4f}, p1 {d[2]:.5f}, "
              f"p2 {d[3]:.5f}, k3 {d[4]:.4f}")
        if report["rejected"]:
            print(f"no board found in: {', '.join(Path(r).name for r in report['rejected'])}")
        if report["rms_px"] > 0.5:
            print("an RMS error above 0.5 px: blurred or moving views, or a board that is not flat; check the images")
        print(f"wrote {args.output}")
