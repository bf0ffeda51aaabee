"""``hexbug structure``: the structure's stiffness matrix measured from a recording, beside the ideal network's
(:func:`modelfit.fit.structure.infer_structure`)."""

from __future__ import annotations

from pathlib import Path

NAME = "structure"
HELP = "measure the structure's stiffness (kappa M, its normal modes) from a tracks table"
DESCRIPTION = ("Regress the position equation du/dt = v0 n - kappa M u on the tracked displacements and polarities "
               "(output error: the exact response of each mode to the measured polarities), with M restricted to "
               "the network's bonds (stiffness and tension of each class) and bending terms, intervals from a "
               "jackknife over time blocks. Only kappa M is identified: M is reported in units of the longitudinal "
               "spring constant (the ideal W = 2, L = 12 ladder has omega_1^2 = 0.0127), kappa = k/gamma in 1/s. "
               "Writes into DIR: structure.json, modes.csv (measured and ideal omega_k^2, mode by mode), "
               "structure_modes.png (spectrum and lowest mode shapes, measured against ideal) and "
               "network_measured.toml (for 'hexbug fit --structure FILE'); says how well the ideal network "
               "describes the recording and which modes the data cannot resolve.")


def add_arguments(p) -> None:
    p.add_argument("tracks", type=Path, help="tracks table (.parquet or .csv)")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="DIR", help="output folder")
    p.add_argument("--network", type=Path, default=None, metavar="FILE",
                   help="network file whose bonds and bending terms span M (default: the network the tracks' "
                        "metadata names; without bending terms, those of springs between point rings are added)")
    p.add_argument("--blocks", type=int, default=20, help="time blocks of the jackknife (default 20)")


def main(args) -> None:
    from hexbug_tracking.io.network import read_network
    from hexbug_tracking.io.tracks import read_tracks

    from ..fit.structure import infer_structure
    from ..fit.structure_files import format_structure, write_structure

    network = read_network(args.network) if args.network is not None else None
    table = read_tracks(args.tracks)
    fit = infer_structure(table, network=network, n_blocks=args.blocks, progress=True)
    paths = write_structure(fit, args.output)
    print(format_structure(fit))
    print(f"wrote {', '.join(str(p) for p in paths.values())}")
