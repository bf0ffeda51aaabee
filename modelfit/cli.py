"""The ``hexbug`` console command: one entry point, one subcommand per capability.

The parser lists every subcommand from the light command modules and adds the arguments of the
chosen one only (see :mod:`hexbug_tracking.cli`), so ``hexbug --help`` imports nothing heavy.
"""

from __future__ import annotations

from hexbug_tracking import __version__
from hexbug_tracking.cli import build_parser, run

__all__ = ["main", "COMMAND_MODULES"]

#: The command modules, in the order ``hexbug --help`` lists them.
COMMAND_MODULES = (
    "hexbug_tracking.commands.modes",
    "hexbug_tracking.commands.calibrate",
    "hexbug_tracking.commands.track",
    "hexbug_tracking.commands.analyze",
    "modelfit.commands.simulate",
    "modelfit.commands.scene",
    "modelfit.commands.sweep",
    "modelfit.commands.report",
    "modelfit.commands.track_batch",
    "modelfit.commands.demo",
    "modelfit.commands.structure",
    "modelfit.commands.fit",
    "modelfit.commands.compare",
    "modelfit.commands.bench",
)


def main(argv=None) -> int:
    """Run ``hexbug`` with ``argv`` (default: the process arguments); returns the exit status."""
    import sys

    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser("hexbug", "Active-ladder analysis suite: tracking, normal modes, observables, simulation "
                          "and model fits.", COMMAND_MODULES, argv, version=__version__)
    return run(parser, argv)


if __name__ == "__main__":
    raise SystemExit(main())
