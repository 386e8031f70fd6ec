"""Figures of the chapter "Kalman filtering and gyrodometry" (thesis Sec. 4.6)."""

from __future__ import annotations

import numpy as np

from ..evaluation import associate
from .figures import figure
from .tables import method_name

__all__ = ["exp2_paths_and_headings", "qr_settings"]

# Calibrated odometry and the switching rule coincide where the rule never fires: the
# second is drawn dashed over the first.
_STYLE = {
    "odometry": dict(ls="-"),
    "calibrated_odometry": dict(ls="-", lw=3, alpha=0.6),
    "gyrodometry": dict(ls="-"),
    "gyrodometry_switching": dict(ls="--", color="k"),
}


def qr_settings(settings, seed: int = 0):
    """The gyrodometry filter's heading error on a short drive, one panel per (Q33, R33)."""
    from ..teaching import widgets

    fig, axes = figure(1, len(settings), size_in=(14.0, 4.0), sharey=True)
    for ax, (q33, r33) in zip(axes, settings, strict=True):
        widgets.plot_gyrodometry_qr(q33, r33, ax=ax, seed=seed)
    return fig


def exp2_paths_and_headings(truth, estimates: dict):
    """Each method's path beside the truth, and its heading error against time."""
    fig, (ax, bx) = figure(1, 2, size_in=(11.5, 4.8))
    ax.plot(truth.x, truth.y, color="0.6", lw=5, label="truth")
    for m, e in estimates.items():
        style = {"lw": 1.2, **_STYLE.get(m, {})}
        ax.plot(e.x, e.y, label=method_name(m), **style)
        a = associate(truth, e)
        bx.plot(a.t_s, np.degrees(a.heading_error_rad), label=method_name(m), **style)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    bx.plot([], [], color="0.6", lw=5, label="truth (left)")  # one legend for both panels
    bx.set_xlabel("time (s)")
    bx.set_ylabel("heading error (deg)")
    bx.legend(fontsize=8)
    return fig
