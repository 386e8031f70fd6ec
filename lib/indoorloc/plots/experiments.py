"""Figures and tables of the chapter "Experiments and results"."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from ..experiments import table3 as t3
from .tables import method_name

__all__ = ["checks_table", "displacement_grid", "error_by_mark", "floors_table", "ranking_from"]

DISPLACEMENT_GROUPS = {
    "dead reckoning and Northstar": [
        "odometry",
        "calibrated_odometry",
        "gyrodometry",
        "gyrodometry_switching",
        "northstar",
    ],
    "fusion": ["method1", "method2", "ekf"],
}
LINES = {"y": "y displacement", "x": "x displacement", "diag": "hypotenuse displacement"}


def displacement_grid(first_trial_per_line: dict) -> plt.Figure:
    """Measured against true displacement on each line of experiment 1 (thesis Fig. 35-40)."""
    fig, axes = plt.subplots(3, 2, figsize=(10, 11), sharex=True)
    for row, (line, what) in enumerate(LINES.items()):
        for col, (title, methods) in enumerate(DISPLACEMENT_GROUPS.items()):
            ax = axes[row, col]
            ax.plot([0, 3], [0, 3], color="0.6", lw=3, alpha=0.5, label="true")
            for m in methods:
                d = t3.displacement(first_trial_per_line[line], m)
                ax.errorbar(d["true_m"], d["measured_m"], yerr=d["std_m"], fmt=".-", ms=3,
                            lw=0.8, capsize=1.5, label=method_name(m))  # fmt: skip
            ax.set_title(f"{title}: {what}", fontsize=10)
            ax.set(ylabel=f"measured {what} (m)")
            ax.legend(fontsize=7)
            ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("true displacement (m)")
    fig.tight_layout()
    return fig


def error_by_mark(trials, methods, within_m: float) -> plt.Figure:
    """Median over seeds of each method's error at every mark, against distance from home."""
    fig, ax = plt.subplots(figsize=(7, 4))
    for m in methods:
        marks = t3.error_by_mark(trials, m)
        ax.plot(marks["from_origin_m"], 100 * marks["error_m"], ".", ms=4, label=method_name(m))
    ax.axvline(within_m, color="0.5", ls="--", lw=1)
    ax.set(xlabel="distance from the origin (m)", ylabel="position error (cm)", yscale="log")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def ranking_from(results, configs, first_stops_m) -> plt.Figure:
    """Mean every-stop Eq. 27 error of each method against the first stop counted."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
    for ax, e in zip(axes, ("experiment1", "experiment2"), strict=True):
        r = t3.ranking_from(results, configs, e, first_stops_m)
        for m in t3.TABLE3_METHODS:
            ax.plot(r.index, r[m], ".-", label=method_name(m))
        ax.set(xlabel="first counted stop (m travelled)")
        ax.set_title(f"experiment {e[-1]}", fontsize=10)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("mean Eq. 27 error over the stops (%)")
    axes[1].legend(fontsize=8)
    fig.tight_layout()
    return fig


_CHECK_NAMES = {
    "odometry worst": "odometry is the worst",
    "method 2 best": "method 2 is the best",
    "method 2 beats method 1": "method 2 beats method 1",
    "northstar good within 2 m, poor at 3 m": "Northstar is good within 2 m, poor at 3 m",
}


def checks_table(by_reading: dict[str, dict]) -> pd.DataFrame:
    """The thesis's ranking claims under each reading of Eq. 27: holds or does not.

    ``by_reading`` maps a reading's label to :func:`indoorloc.experiments.table3.targets`;
    only the thesis's own claims are shown (not our filters' targets).
    """
    rows = {}
    for label, checks in by_reading.items():
        for key, (ok, _) in checks.items():
            exp, claim = key.split(": ", 1)
            if claim not in _CHECK_NAMES:
                continue
            rows.setdefault((f"experiment {exp[-1]}", _CHECK_NAMES[claim]), {})[label] = (
                "holds" if ok else "does not hold"
            )
    frame = pd.DataFrame.from_dict(rows, orient="index")
    frame.index = pd.MultiIndex.from_tuples(frame.index, names=["", "the thesis's claim"])
    return frame


def floors_table(floors: pd.DataFrame) -> pd.DataFrame:
    """Mean experiment-2 error per method on the twin and on PyBullet, both readings."""
    names = {"end": "at the run's end", "stops": "every stop"}
    out = floors.map(lambda v: f"{v:.3g}" if np.isfinite(v) else "")
    out.columns = pd.MultiIndex.from_tuples(
        [(f"{names[r]} (%)", engine) for r, engine in floors.columns]
    )
    out.index = out.index.map(method_name)
    out.index.name = "method"
    return out
