"""Figures of the chapter "The whole log at once"."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from ..evaluation import associate
from .tables import method_name

__all__ = ["errors", "trajectories"]

STYLE = {"ekf": "-", "ekf+rts": "--", "smoother": "-", "isam2": ":"}


def trajectories(log, estimates: dict, title: str = ""):
    """The reference and every estimate, metres, equal axes."""
    fig, ax = plt.subplots(figsize=(6, 5))
    gt = log.ground_truth
    ax.plot(gt["x"], gt["y"], color="k", lw=2.5, alpha=0.3, label="reference")
    for name, est in estimates.items():
        ax.plot(est["x"], est["y"], STYLE.get(name, "-"), lw=0.9, label=method_name(name))
    ax.set(xlabel="x (m)", ylabel="y (m)", title=title)
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def errors(log, estimates: dict, title: str = ""):
    """Position error (cm) and its 2-sigma bound against time, one panel per estimate."""
    gt = log.ground_truth
    fig, axes = plt.subplots(len(estimates), 1, figsize=(8, 1.8 * len(estimates)), sharex=True)
    for ax, (name, est) in zip(np.atleast_1d(axes), estimates.items(), strict=True):
        a = associate(gt, est)
        t = a.t_s - a.t_s[0]
        sd = np.sqrt(a.cov[:, 0, 0] + a.cov[:, 1, 1])
        ax.fill_between(t, 0, 200 * sd, color="C0", alpha=0.2, label="2 sigma (position)")
        ax.plot(t, 100 * a.position_error_m, lw=0.7, color="C3", label="error")
        ax.set_ylabel("cm")
        ax.set_title(method_name(name), loc="left", fontsize=8)
    ax.set_xlabel("time (s)")
    np.atleast_1d(axes)[0].legend(fontsize=7, loc="upper right")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig
