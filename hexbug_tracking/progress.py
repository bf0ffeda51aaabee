"""Progress bars of long work (tracking, simulating, rendering, sweeps), on stderr.

The library shows them; whoever calls the library decides whether they are wanted (``progress=``
arguments). A bar is hidden when stderr is not a terminal unless forced, so logs stay clean.
"""

from __future__ import annotations

import sys

from tqdm.auto import tqdm

__all__ = ["progress"]


def progress(iterable=None, *, total=None, desc=None, disable=None, **kwargs):
    """A tqdm progress bar on stderr, hidden when stderr is not a terminal unless ``disable=False``.

    Parameters
    ----------
    iterable : iterable, optional
        What to iterate over (or None, and call ``update``).
    total : int, optional
        Number of items.
    desc : str, optional
        Label in front of the bar.
    disable : bool, optional
        ``True`` hides the bar, ``False`` shows it; ``None`` shows it only on a terminal.

    Returns
    -------
    tqdm.tqdm

    Examples
    --------
    >>> sum(progress(range(4), desc="counting", disable=True))
    6
    """
    if disable is None:
        disable = not sys.stderr.isatty()
    return tqdm(iterable, total=total, desc=desc, disable=disable, leave=False, **kwargs)
