"""The ``hexbug`` console command: one entry point, one subcommand per capability."""

from __future__ import annotations

import argparse
import importlib

from hexbug_tracking import __version__
from hexbug_tracking.cli import run

__all__ = ["main", "build_parser"]

#: Modules that provide a ``register(subparsers)`` function, in the order shown by ``--help``.
COMMAND_MODULES = (
    "hexbug_tracking.commands.modes",
    "hexbug_tracking.commands.track",
    "hexbug_tracking.commands.analyze",
    "modelfit.commands.simulate",
    "modelfit.commands.scene",
    "modelfit.commands.sweep",
    "modelfit.commands.demo",
    "modelfit.commands.fit",
    "modelfit.commands.compare",
    "modelfit.commands.bench",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="hexbug", description="Active-ladder analysis suite: tracking, "
                                     "normal modes, observables, simulation and model fits.")
    parser.add_argument("--version", action="version", version=f"hexbug {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    return parser


def main(argv=None) -> int:
    """Run ``hexbug`` with ``argv`` (default: the process arguments); returns the exit status."""
    return run(build_parser(), argv)


if __name__ == "__main__":
    raise SystemExit(main())
