"""Figures without pyplot: no backend switch, no global state, safe in notebooks and servers.

Every plotting function of the toolkit draws on a :class:`matplotlib.figure.Figure` made here
and writes it with :func:`save` (PNG, PDF or SVG by suffix). Nothing calls ``matplotlib.use``,
so inline figures in Jupyter keep working after a call.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any


def figure(
    nrows: int = 1, ncols: int = 1, *, figsize=(8, 6), layout: str | None = None, **subplots: Any
):
    """A new figure and its axes (``fig.subplots(nrows, ncols, **subplots)``)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout=layout)
    return fig, fig.subplots(nrows, ncols, **subplots)


def blank(figsize=(8, 6), layout: str | None = "constrained"):
    """A new figure without axes, for layouts built by the caller."""
    from matplotlib.figure import Figure

    return Figure(figsize=figsize, layout=layout)


def colors(n: int):
    """``n`` distinct colours (tab10, repeated)."""
    import matplotlib
    import numpy as np

    return matplotlib.colormaps["tab10"](np.arange(n) % 10)


def save(fig, path: str | Path, dpi: int = 110) -> Path:
    """Write ``fig`` to ``path`` (parent folders created) and return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path
