"""Shared pieces of the ``hexbug`` command: error handling and progress bars.

The console entry point is :func:`modelfit.cli.main` (the model side may import the measurement
side, never the reverse, so the one command that offers both lives there). Each subcommand is a
module with a ``register(subparsers)`` function that adds its parser and sets ``func``; the
subcommands are thin layers over library functions that the tests call directly.
"""

from __future__ import annotations

import argparse
import sys

from tqdm.auto import tqdm

from .errors import HexbugError

__all__ = ["run", "progress"]


def progress(iterable=None, *, total=None, desc=None, disable=None, **kwargs):
    """A tqdm progress bar on stderr; hidden when stderr is not a terminal unless forced."""
    if disable is None:
        disable = not sys.stderr.isatty()
    return tqdm(iterable, total=total, desc=desc, disable=disable, leave=False, **kwargs)


def run(parser: argparse.ArgumentParser, argv=None) -> int:
    """Parse ``argv`` and run the chosen subcommand.

    A :class:`HexbugError` is printed as one line on stderr (no traceback), exit status 2.
    """
    args = parser.parse_args(argv)
    if not hasattr(args, "func"):
        parser.print_help()
        return 2
    try:
        result = args.func(args)
    except HexbugError as exc:
        print(f"hexbug {args.command}: error: {exc}", file=sys.stderr)
        return 2
    return 0 if result is None else int(result)
