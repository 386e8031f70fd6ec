"""The one way the book's plotting functions make a figure.

A figure is built with :class:`matplotlib.figure.Figure`, not through pyplot, so a
chapter that glues it (``glue("fig-x", fig, display=False)``) shows it once, under its
caption, and not a second time at the end of the cell.
"""

from __future__ import annotations

import re

from matplotlib.figure import Figure

__all__ = ["animation_html", "figure"]

_CDN_STYLESHEET = re.compile(r'<link rel="stylesheet"\s+href="https?://[^"]*font-awesome[^"]*">')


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


def animation_html(animation) -> str:
    """An animation as self-contained HTML, without matplotlib's CDN stylesheet.

    ``FuncAnimation.to_jshtml()`` links Font Awesome 4 from a CDN for its player's
    buttons; the book's theme already ships Font Awesome (whose classes keep the old
    names), so the page needs nothing from another site.
    """
    html, n = _CDN_STYLESHEET.subn("", animation.to_jshtml())
    if n != 1:
        raise RuntimeError("animation_html: matplotlib's player no longer links the CDN font")
    return html
