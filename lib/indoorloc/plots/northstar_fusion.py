"""Figures of the chapter "Fusing Northstar: methods one and two"."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from ..evaluation import associate
from .tables import method_name

__all__ = ["crossing_two_metres", "error_by_distance", "table3_one_run"]

_THESIS_STYLE = {"color": "black", "ls": "none"}


def error_by_distance(by_window: dict[int, pd.DataFrame], thesis: dict) -> plt.Figure:
    """Northstar's position and heading error against distance from the origin.

    ``by_window`` maps the window length N to :func:`indoorloc.evaluation.error_by_distance`
    tables; ``thesis`` is :data:`indoorloc.experiments.northstar.THESIS`.
    """
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 4))
    for n, t in by_window.items():
        (line,) = ax.plot(t.distance_m, 100 * t.position_median_m, "o-", label=f"N = {n}, median")
        ax.plot(
            t.distance_m,
            100 * t.position_p95_m,
            ".:",
            color=line.get_color(),
            label=f"N = {n}, 95th percentile",
        )
        bx.plot(t.distance_m, t.heading_median_deg, "o-", label=f"N = {n}, median")
    within, at2, at25 = thesis["mean_within_2m"], thesis["up_to_at_2m"], thesis["up_to_at_2p5m"]
    ax.plot(
        [1.0],
        [100 * within["position_m"]],
        marker="*",
        ms=12,
        **_THESIS_STYLE,
        label="thesis: mean within 2 m",
    )
    ax.plot(
        [2.0, 2.5],
        [100 * at2["position_m"], 100 * at25["position_m"]],
        marker="v",
        ms=9,
        **_THESIS_STYLE,
        label="thesis: largest, at 2 and 2.5 m",
    )
    bx.plot(
        [1.0],
        [within["heading_deg"]],
        marker="*",
        ms=12,
        **_THESIS_STYLE,
        label="thesis: mean within 2 m",
    )
    bx.plot(
        [2.0, 2.5],
        [at2["heading_deg"], at25["heading_deg"]],
        marker="v",
        ms=9,
        **_THESIS_STYLE,
        label="thesis: largest, at 2 and 2.5 m",
    )
    ax.set(
        xlabel="distance of the detector from the origin (m)",
        ylabel="position error (cm)",
        yscale="log",
    )
    bx.set(xlabel="distance of the detector from the origin (m)", ylabel="heading error (deg)")
    for a in (ax, bx):
        a.axvline(2.0, color="grey", lw=0.8)
        a.legend(fontsize=7)
        a.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def crossing_two_metres(log, estimates: dict[str, pd.DataFrame], switch_t_s) -> plt.Figure:
    """Each method's position error along experiment 1, with method one's switches."""
    fig, ax = plt.subplots(figsize=(9, 4))
    styles = {"gyrodometry": "-", "northstar": "-", "method1": "--", "method2": "-"}
    for name, ls in styles.items():
        a = associate(log.ground_truth, estimates[name])
        error_cm = 100 * np.maximum(a.position_error_m, 1e-3)
        ax.plot(a.distance_m, error_cm, ls, lw=1, label=method_name(name))
    gt = log.ground_truth
    travelled = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(gt.x), np.diff(gt.y)))])
    for k, t in enumerate(switch_t_s):
        ax.axvline(
            np.interp(t, gt.t, travelled),
            color="grey",
            ls=":",
            lw=1,
            label="method one switches" if k == 0 else None,
        )
    ax.set(
        xlabel="distance travelled (m)",
        ylabel="position error (cm)",
        yscale="log",
        ylim=(0.05, None),
    )
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def table3_one_run(scores: dict, thesis: dict, methods) -> pd.DataFrame:
    """Table 3's cells for one simulated run of each experiment, beside the thesis's range.

    ``scores[experiment][method]`` is :func:`indoorloc.experiments.fusion_thesis.score`.
    """
    rows = []
    for exp, per_method in scores.items():
        for m in methods:
            s = per_method[m]
            lo, hi = thesis[exp][m]
            rows.append(
                {
                    "experiment": exp.replace("experiment", "experiment "),
                    "method": method_name(m),
                    "thesis, range (%)": f"{lo:g}–{hi:g}",
                    "ours, at the end of the run (%)": f"{s['end_pct']:.3g}",
                    "ours, every stop: range (%)": (
                        f"{s['stops_pct']['min']:.2g}–{s['stops_pct']['max']:.2g}"
                    ),
                    "ATE (cm)": f"{100 * s['ate_rmse_m']:.3g}",
                }
            )
    return pd.DataFrame(rows).set_index(["experiment", "method"])
