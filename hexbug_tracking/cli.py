"""The machinery of the ``hexbug`` command: a parser built lazily, and the error contract.

The console entry point is :func:`modelfit.cli.main` (the model side may import the measurement
side, never the reverse, so the one command that offers both lives there). Each subcommand is a
module of a ``commands`` package with ``NAME``, ``HELP`` and ``DESCRIPTION`` (plain strings),
``add_arguments(parser)`` and ``main(args)``; a command module imports only the standard library at
its top, so that ``hexbug --help`` imports nothing heavy, and only the chosen subcommand adds its
arguments (which may need the library's defaults). Subcommands are thin layers over library
functions that the tests call directly; a :class:`~hexbug_tracking.errors.HexbugError` is printed as
one line on stderr, exit status 2; a warning as one line on stderr.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import warnings

from .errors import HexbugError

__all__ = ["build_parser", "run"]


def build_parser(prog: str, description: str, command_modules, argv, *, version: str) -> argparse.ArgumentParser:
    """The ``hexbug`` parser: every subcommand listed, the arguments of the one named in ``argv``.

    Parameters
    ----------
    prog, description : str
    command_modules : sequence of str
        Importable command modules, in the order ``--help`` lists them.
    argv : list of str
        The arguments to be parsed (the first one not starting with ``-`` names the subcommand).
    version : str
    """
    parser = argparse.ArgumentParser(prog=prog, description=description)
    parser.add_argument("--version", action="version", version=f"{prog} {version}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    chosen = next((a for a in argv if not a.startswith("-")), None)
    for name in command_modules:
        module = importlib.import_module(name)
        p = subparsers.add_parser(module.NAME, help=module.HELP, description=module.DESCRIPTION)
        if module.NAME == chosen:
            module.add_arguments(p)
            p.set_defaults(func=module.main)
    return parser


def run(parser: argparse.ArgumentParser, argv) -> int:
    """Parse ``argv`` and run the chosen subcommand; a HexbugError is one line on stderr, status 2, and a
    warning one line on stderr."""
    args = parser.parse_args(argv)
    if not hasattr(args, "func"):
        parser.print_help()
        return 2
    def one_line(message, category, filename, lineno, file=None, line=None):
        print(f"{parser.prog} {args.command}: warning: {message}", file=sys.stderr)

    try:
        with warnings.catch_warnings():
            warnings.showwarning = one_line
            result = args.func(args)
    except HexbugError as exc:
        print(f"{parser.prog} {args.command}: error: {exc}", file=sys.stderr)
        return 2
    return 0 if result is None else int(result)
