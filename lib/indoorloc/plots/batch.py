"""Figures of a batch's summary (``indoorloc report --summary``): one bar per log.

Both take the frame of :func:`indoorloc.experiments.batch_logs.read_summary` and draw the
logs that were scored (status ``ok``, a reference); a figure is built without pyplot, so
nothing is left open in a long-running process.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

__all__ = ["errors_per_log", "nees_per_log"]

POSE_DOF = 3
"""Degrees of freedom of the pose error (x, y, theta): the mean NEES of a consistent filter."""


def _scored(summary: pd.DataFrame, column: str) -> pd.DataFrame:
    rows = summary[(summary["status"] == "ok") & np.isfinite(summary[column])]
    if rows.empty:
        raise ValueError(f"no log with a finite {column} to plot")
    return rows


def _bars_figure(n: int) -> tuple[Figure, object]:
    fig = Figure(figsize=(6.5, 1.2 + 0.3 * n), layout="constrained")
    return fig, fig.subplots()


def errors_per_log(summary: pd.DataFrame) -> Figure:
    """ATE and final position error (m) of every scored log, as paired horizontal bars."""
    rows = _scored(summary, "ate_m")
    fig, ax = _bars_figure(len(rows))
    y = np.arange(len(rows))
    ax.barh(y - 0.2, rows["ate_m"], height=0.4, label="ATE (RMS over the log)")
    ax.barh(y + 0.2, rows["final_error_m"], height=0.4, label="final error")
    ax.set_yticks(y, rows["log"])
    ax.invert_yaxis()  # first log on top, as in the table
    ax.set(
        xlabel="position error (m)", title=f"Error per log ({', '.join(rows['method'].unique())})"
    )
    fig.legend(fontsize=8, loc="outside lower center", ncols=2)
    return fig


def nees_per_log(summary: pd.DataFrame) -> Figure:
    """Mean NEES of every log with a covariance (log scale), against the consistent 3."""
    rows = _scored(summary, "nees_mean")
    fig, ax = _bars_figure(len(rows))
    y = np.arange(len(rows))
    ax.barh(y, rows["nees_mean"], height=0.6, color="tab:purple")
    ax.axvline(POSE_DOF, color="k", ls="--", lw=1, label=f"consistent filter ({POSE_DOF})")
    ax.set_yticks(y, rows["log"])
    ax.invert_yaxis()
    ax.set(xscale="log", xlabel="mean NEES (pose, 3 dof)", title="NEES per log")
    fig.legend(fontsize=8, loc="outside lower center", ncols=2)
    return fig
