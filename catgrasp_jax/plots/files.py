"""Figures without pyplot: a new matplotlib figure, and the one epilogue every picture of the library shares.

The library draws on ``matplotlib.figure.Figure`` objects of its own, never through ``pyplot``, so
importing it or drawing a picture never selects or changes matplotlib's backend (a notebook's inline
backend stays as it was) and no figure is left open in pyplot's registry.
"""

from __future__ import annotations

from pathlib import Path

from matplotlib.figure import Figure

__all__ = ["new_figure", "save_figure"]


def new_figure(figsize: tuple[float, float]) -> Figure:
    """A figure of ``figsize`` inches, not registered with pyplot (``fig.subplots`` / ``add_subplot`` to draw)."""
    return Figure(figsize=figsize)


def save_figure(fig: Figure, path: str | Path, dpi: int = 110) -> Path:
    """Lay ``fig`` out, write it to ``path`` (its folders made); returns the path."""
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path
