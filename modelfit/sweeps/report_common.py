"""What the figure sections of the paper report share: the section and its summary rows, Markdown
tables, number formatting, figure helpers (:mod:`modelfit.sweeps.report`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hexbug_tracking.io.files import atomic_write

__all__ = ["Section", "Claim", "fmt", "md_table", "figure", "save", "colors", "verdict", "REGIME_STYLE"]

#: Marker colour and symbol of each regime label in the figures.
REGIME_STYLE = {"disordered": ("0.6", "o"), "frozen-polarized": ("tab:purple", "s"),
                "stochastic-reversals": ("tab:orange", "D"), "oscillating": ("tab:green", "^"),
                "undetermined": ("k", "x")}


@dataclass
class Claim:
    """One row of the report's summary table: a quantity of a paper figure, the paper's value and ours.

    ``verdict`` is "reproduced", "partly", "differs" or "not reproduced yet"; ``why`` says what
    decided it (in one sentence).
    """

    figure: str
    quantity: str
    paper: str
    measured: str
    error: str
    verdict: str
    why: str

    def row(self) -> dict:
        return {"figure": self.figure, "quantity": self.quantity, "paper": self.paper, "measured": self.measured,
                "sampling error": self.error, "verdict": self.verdict, "why": self.why}


@dataclass
class Section:
    """A section of the report: its Markdown body and its rows of the summary table."""

    title: str
    body: str
    claims: list[Claim] = field(default_factory=list)


def fmt(v, digits=3) -> str:
    """A number for a table: 3 significant digits, "--" for None or NaN, integers as they are."""
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "--"
    if isinstance(v, (bool, np.bool_)):
        return str(bool(v))
    if isinstance(v, (int, np.integer)):
        return str(v)
    return f"{v:.{digits}g}"


def md_table(rows: list[dict]) -> str:
    """A Markdown table of rows (dicts with the same keys); strings are written as they are."""
    if not rows:
        return "_(no rows: nothing was measured here)_"
    head = list(rows[0])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r[h] if isinstance(r[h], str) else fmt(r[h]) for h in head) + " |" for r in rows]
    return "\n".join(lines)


def figure(nrows, ncols, size):
    """A constrained-layout figure (no pyplot state) and its (nrows, ncols) axes."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, layout="constrained")
    return fig, fig.subplots(nrows, ncols, squeeze=False)


def save(fig, path: Path) -> None:
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))


def colors(name, n):
    from matplotlib import colormaps

    return colormaps[name](np.linspace(0.35, 1.0, max(n, 1)))


def verdict(measured, error, expected, *, sigmas=2.0) -> str:
    """"reproduced" when ``|measured - expected| <= sigmas * error``, else "differs" (NaN: "differs")."""
    ok = np.isfinite(measured) and np.isfinite(error) and abs(measured - expected) <= sigmas * error
    return "reproduced" if ok else "differs"
