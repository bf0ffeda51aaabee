"""``hexbug modes``: the normal-mode table of a ladder, as text, CSV and a figure."""

from __future__ import annotations

from pathlib import Path

from ..lattice import Ladder, normal_modes
from ..tracks import atomic_write


def register(subparsers) -> None:
    p = subparsers.add_parser("modes", help="normal modes of a ladder (table, CSV, figure)",
                              description="Print the normal modes of a W x L ladder (ascending omega^2 in units "
                                          "of k, kind, harmonic number) and optionally write modes.csv and "
                                          "modes.png with the lowest mode shapes.")
    p.add_argument("--width", type=int, required=True, help="number of rows W")
    p.add_argument("--length", type=int, required=True, help="number of free columns L")
    p.add_argument("--prestretch", type=float, default=1.28, help="alpha = l_eq / l0 (default 1.28)")
    p.add_argument("-k", "--modes", type=int, default=None, help="only the lowest K modes")
    p.add_argument("-o", "--output", type=Path, default=None, help="folder for modes.csv and modes.png")
    p.set_defaults(func=main)


def main(args) -> None:
    from ..plots import plot_mode_shapes

    network = Ladder(args.width, args.length, args.prestretch)
    modes = normal_modes(network, k=args.modes)
    table = modes.table()
    print(table.to_string(index=False, float_format=lambda v: f"{v:.6f}"))
    if modes.is_floppy:
        print(f"warning: {modes.n_zero_modes} zero (floppy) modes; the network is not mechanically stable")
    if args.output is not None:
        args.output.mkdir(parents=True, exist_ok=True)
        atomic_write(args.output / "modes.csv", lambda tmp: table.to_csv(tmp, index=False))
        fig = plot_mode_shapes(network, modes, n_shapes=min(6, len(modes)))
        atomic_write(args.output / "modes.png", lambda tmp: fig.savefig(tmp, dpi=120, format="png"))
        print(f"wrote {args.output / 'modes.csv'} and {args.output / 'modes.png'}")
