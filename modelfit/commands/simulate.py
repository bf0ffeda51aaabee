"""``hexbug simulate``: simulate the N-body active ladder and write a tracks table
(:func:`modelfit.model.simulate.simulate_ladder`)."""

from __future__ import annotations

from pathlib import Path

__all__ = ["replica_path"]

NAME = "simulate"
HELP = "simulate the model ladder (eq. N_harmonic_approx) and write a tracks table"
DESCRIPTION = ("Integrate du/dt = Pi n - M u, dtheta/dt = n_perp . du/dt + sqrt(2D) xi on a W x L ladder (model "
               "units: time gamma/k, length l_a; lattice spacing 10 l_a) from u = 0 and random orientations, and "
               "write the trajectory as a tracks table (model units, exact reference positions in the metadata) that "
               "'hexbug analyze' reads; --burn-in T drops a start-up transient. With --replicas R > 1, one file per "
               "replica: OUT_r000.parquet, OUT_r001.parquet, ... (replica r uses stream r of "
               "SeedSequence(seed).spawn(R)).")


def add_arguments(p) -> None:
    from hexbug_tracking.lattice import DEFAULT_PRESTRETCH

    from ..model.simulate import DEFAULT_DT, DEFAULT_SPACING_LA

    p.add_argument("--width", type=int, default=2, help="number of rows W (default 2)")
    p.add_argument("--length", type=int, default=12, help="number of free columns L (default 12)")
    p.add_argument("--prestretch", type=float, default=DEFAULT_PRESTRETCH,
                   help=f"alpha = l_eq / l0 (default {DEFAULT_PRESTRETCH})")
    p.add_argument("--network", type=Path, default=None, metavar="FILE",
                   help="simulate this network (a network file, TOML/JSON) instead of the W x L ladder; its lengths "
                        "are rescaled to --spacing")
    p.add_argument("--spacing", type=float, default=DEFAULT_SPACING_LA,
                   help=f"lattice spacing in l_a (default {DEFAULT_SPACING_LA:g})")
    p.add_argument("--pi", type=float, required=True, help="elasto-active coupling Pi = l_e / l_a")
    p.add_argument("--noise", type=float, required=True, help="angular noise D (0: deterministic)")
    p.add_argument("--dt", type=float, default=DEFAULT_DT, help=f"time step in gamma/k (default {DEFAULT_DT:g})")
    p.add_argument("--steps", type=int, required=True, help="number of time steps written")
    p.add_argument("--burn-in", type=float, default=0.0, metavar="T",
                   help="first integrate T units of model time (gamma/k) and drop them: a start-up transient; the "
                        "written times start at T (default 0)")
    p.add_argument("--save-every", type=int, default=1, help="write every K-th step (default 1)")
    p.add_argument("--seed", type=int, default=None, help="random seed (default: fresh entropy)")
    p.add_argument("--replicas", type=int, default=None, help="number of independent replicas")
    p.add_argument("--integrator", choices=("euler", "heun"), default="euler",
                   help="Euler-Maruyama (default) or stochastic Heun")
    p.add_argument("--nonlinear", action="store_true", help="geometric springs instead of the harmonic matrix")
    p.add_argument("--px-per-la", type=float, default=None, help="write x, y in pixels with this scale")
    p.add_argument("-o", "--output", type=Path, required=True, help="output tracks file (.parquet or .csv)")


def replica_path(path: Path, r: int, n_replicas: int) -> Path:
    """File of replica ``r``: ``OUT`` itself for a single run, else ``OUT_r{r:03d}`` + suffix."""
    if n_replicas <= 1:
        return path
    return path.with_name(f"{path.stem}_r{r:03d}{path.suffix}")


def main(args) -> None:
    from hexbug_tracking.io.tracks import tracks_format, write_tracks
    from hexbug_tracking.lattice import Ladder

    from ..model.simulate import simulate_ladder, trajectory_to_tracks

    tracks_format(args.output)  # an unknown output extension fails before any work
    if args.network is not None:
        from hexbug_tracking.io.network import read_network

        network = read_network(args.network).scaled(args.spacing)
    else:
        network = Ladder(args.width, args.length, args.prestretch, spacing=args.spacing)
    long_run = args.steps * network.n_nodes * (args.replicas or 1) > 5e7
    traj = simulate_ladder(network, pi=args.pi, noise=args.noise, dt=args.dt, n_steps=args.steps,
                           save_every=args.save_every, seed=args.seed, integrator=args.integrator,
                           replicas=args.replicas if (args.replicas or 1) > 1 else None,
                           nonlinear=args.nonlinear, progress=long_run, burn_in=round(args.burn_in / args.dt))
    n_rep = traj.n_runs or 1
    for r in range(n_rep):
        table = trajectory_to_tracks(traj, network, px_per_la=args.px_per_la, run=r if traj.n_runs else None)
        out = write_tracks(table, replica_path(args.output, r, n_rep))
        print(f"wrote {out} ({len(traj.t)} frames of {network.n_nodes} nodes, t = {traj.t[0]:g} .. {traj.t[-1]:g} "
              "gamma/k)")
