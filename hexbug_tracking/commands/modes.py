"""``hexbug modes``: the normal-mode table of a ladder, as text, CSV and a figure."""

from __future__ import annotations

from pathlib import Path

NAME = "modes"
HELP = "normal modes of a ladder (table, CSV, figure)"
DESCRIPTION = ("Print the normal modes of a W x L ladder (ascending omega^2 in units of k, kind, harmonic number) "
               "and optionally write modes.csv and modes.png with the lowest mode shapes.")


def add_arguments(p) -> None:
    from ..lattice import DEFAULT_PRESTRETCH

    p.add_argument("--width", type=int, default=None, help="number of rows W (a ladder)")
    p.add_argument("--length", type=int, default=None, help="number of free columns L (a ladder)")
    p.add_argument("--network", type=Path, default=None, metavar="FILE",
                   help="any network from a network file (TOML/JSON) instead of the ideal W x L ladder")
    p.add_argument("--prestretch", type=float, default=DEFAULT_PRESTRETCH,
                   help=f"alpha = l_eq / l0 (default {DEFAULT_PRESTRETCH})")
    p.add_argument("-k", "--modes", type=int, default=None,
                   help="only the lowest K modes, completed to whole degenerate levels")
    p.add_argument("-o", "--output", type=Path, default=None, help="folder for modes.csv and modes.png")


def main(args) -> None:
    from ..io.files import atomic_write
    from ..errors import ParameterError
    from ..io.network import read_network
    from ..lattice import Ladder, normal_modes
    from ..plots import plot_mode_shapes

    if (args.network is None) == (args.width is None or args.length is None):
        raise ParameterError("give either --width and --length (the ideal ladder) or --network FILE")
    network = read_network(args.network) if args.network else Ladder(args.width, args.length, args.prestretch)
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
