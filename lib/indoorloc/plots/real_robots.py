"""Figures of the chapter "Real robots".

Each takes an :class:`~indoorloc.report.Analysis` or estimates and returns a matplotlib
figure with labelled axes and units.
"""

from __future__ import annotations

import matplotlib.pyplot as plt

from ..report import plot_errors, plot_trajectories

__all__ = ["paths", "trajectories_and_errors"]


def trajectories_and_errors(result, trajectories_title: str = "", errors_title: str = ""):
    """Reference and estimates in the plane (m), and position error against time (m)."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4.5))
    plot_trajectories(a, result, trajectories_title)
    plot_errors(b, result, errors_title)
    fig.tight_layout()
    return fig


def paths(estimates: dict, title: str = ""):
    """Estimated paths of one log without a reference, in the plane (m)."""
    fig, ax = plt.subplots(figsize=(6, 5))
    for (name, est), ls in zip(estimates.items(), ("-", "--", "-."), strict=False):
        ax.plot(est["x"], est["y"], ls=ls, label=name)
    ax.set(xlabel="x (m)", ylabel="y (m)", title=title)
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend()
    fig.tight_layout()
    return fig
