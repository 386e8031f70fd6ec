"""The one way the book's plotting functions make a figure.

A figure is built with :class:`matplotlib.figure.Figure`, not through pyplot, so a
chapter that glues it (``glue("fig-x", fig, display=False)``) shows it once, under its
caption, and not a second time at the end of the cell.
"""

from __future__ import annotations

from matplotlib.figure import Figure

__all__ = ["figure"]


def figure(nrows: int = 1, ncols: int = 1, *, size_in=(6.0, 4.0), **subplots):
    """A figure of ``nrows`` x ``ncols`` axes with constrained layout.

    Parameters
    ----------
    nrows, ncols
        Grid of axes, as in :meth:`matplotlib.figure.Figure.subplots`.
    size_in
        Width and height in inches.
    **subplots
        Passed on to :meth:`~matplotlib.figure.Figure.subplots` (``sharey=True`` ...).

    Returns
    -------
    (Figure, Axes or array of Axes)
    """
    fig = Figure(figsize=size_in, layout="constrained")
    return fig, fig.subplots(nrows, ncols, **subplots)
