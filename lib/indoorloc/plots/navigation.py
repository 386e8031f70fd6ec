"""Figures and tables of the chapter "Driving to a goal"."""

from __future__ import annotations

import math

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from .tables import method_name

__all__ = [
    "arrival_errors",
    "controller_angles",
    "gains",
    "lyapunov_paths",
    "mission_table",
    "missions",
    "planned_route",
    "safe_mode_timeline",
    "saturation",
    "wander",
]


def controller_angles() -> plt.Figure:
    """Diagram of the polar errors ρ, γ, δ of a robot relative to its goal (Eq. 25)."""
    fig, ax = plt.subplots(figsize=(5.5, 4))
    goal = np.array([0.0, 0.0])
    robot, theta = np.array([-1.6, -1.0]), math.radians(60.0)
    ax.annotate("", (0.7, 0.0), tuple(goal), arrowprops={"arrowstyle": "->", "lw": 1.5})
    ax.text(0.72, -0.05, "goal heading", va="top", fontsize=9)
    ax.plot(*goal, "k*", ms=12)
    ax.text(0.05, 0.08, "goal", fontsize=9)
    ax.plot([robot[0], goal[0]], [robot[1], goal[1]], "k--", lw=1)
    mid = (robot + goal) / 2
    ax.text(mid[0] - 0.05, mid[1] + 0.08, "ρ", fontsize=13, ha="right")
    heading = robot + 0.8 * np.array([math.cos(theta), math.sin(theta)])
    ax.annotate("", heading, robot, arrowprops={"arrowstyle": "->", "lw": 1.5, "color": "C0"})
    ax.text(heading[0] + 0.03, heading[1] + 0.03, "robot heading θ", color="C0", fontsize=9)
    ax.plot(*robot, "o", color="C0", ms=8)
    bearing = math.atan2(goal[1] - robot[1], goal[0] - robot[0])
    _arc(ax, robot, 0.45, bearing, theta, "γ")
    ahead = goal + 0.8 * np.array([math.cos(bearing), math.sin(bearing)])
    ax.plot([goal[0], ahead[0]], [goal[1], ahead[1]], color="grey", lw=0.8)
    _arc(ax, goal, 0.35, 0.0, bearing, "δ")
    ax.set(xlim=(-2.0, 1.6), ylim=(-1.4, 1.1), aspect="equal", xlabel="x (m)", ylabel="y (m)")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def _arc(ax, centre, r, a0, a1, label):
    t = np.linspace(a0, a1, 30)
    ax.plot(centre[0] + r * np.cos(t), centre[1] + r * np.sin(t), "k", lw=1)
    m = (a0 + a1) / 2
    ax.text(centre[0] + 1.25 * r * math.cos(m), centre[1] + 1.25 * r * math.sin(m), label,
            fontsize=13, ha="center", va="center")  # fmt: skip


def lyapunov_paths(runs) -> plt.Figure:
    """Paths of the unlimited law to eight goals, and V along each."""
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 4.2))
    for r in runs:
        ax.plot(r.poses[:, 0], r.poses[:, 1], lw=1.2)
        ax.plot(*r.goal[:2], "k+")
        bx.semilogy(r.t_s, r.lyapunov, lw=1.2)
    ax.plot(0, 0, "ko")
    ax.set(aspect="equal", xlabel="x (m)", ylabel="y (m)")
    bx.set(xlabel="time (s)", ylabel="V (dimensionless, log scale)")
    for a in (ax, bx):
        a.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def saturation(free, sat) -> plt.Figure:
    """The same goal driven by the unlimited law and by the law scaled to the limits."""
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 4))
    ax.plot(free.poses[:, 0], free.poses[:, 1], lw=4, alpha=0.4, label="unlimited law")
    ax.plot(sat.poses[:, 0], sat.poses[:, 1], "k--", lw=1.2, label="scaled to 0.1 m/s")
    ax.set(aspect="equal", xlabel="x (m)", ylabel="y (m)")
    bx.semilogy(free.t_s, free.lyapunov, label="unlimited law")
    bx.semilogy(sat.t_s, sat.lyapunov, "k--", label="scaled to 0.1 m/s")
    bx.set(xlabel="time (s)", ylabel="V (dimensionless, log scale)")
    for a in (ax, bx):
        a.legend(fontsize=8)
        a.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def missions(trials: dict) -> plt.Figure:
    """One panel per (method, engine): waypoints, estimated and true path."""
    fig, axes = plt.subplots(1, len(trials), figsize=(3.4 * len(trials), 4.6), sharey=True)
    for ax, ((method, engine), (m, run)) in zip(axes, trials.items(), strict=True):
        wp = np.array([[w.x_m, w.y_m] for w in m.waypoints])
        ax.plot(wp[:, 0], wp[:, 1], "k+", label="waypoints")
        ax.plot(run.estimated_poses[:, 0], run.estimated_poses[:, 1], lw=1.2, label="estimate")
        ax.plot(run.true_poses[:, 0], run.true_poses[:, 1], "--", lw=1.2, label="truth")
        ax.set(aspect="equal", xlabel="x (m)", title=f"{method}, {engine}")
        ax.title.set_fontsize(10)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("y (m)")
    axes[0].legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    return fig


def mission_table(scores: dict, thesis: dict) -> pd.DataFrame:
    """Per (method, engine): ``mission_scores`` in readable columns, beside Table 3."""
    rows = {}
    for (method, engine), s in scores.items():
        lo, hi = thesis.get(method, (math.nan, math.nan))
        rows[f"{method_name(method)}, {engine}"] = {
            "stops": s["stops"],
            "finished": "yes" if s["finished"] else "no",
            "largest estimate error (cm)": f"{100 * s['estimate_error_m']['max']:.3g}",
            "truth to the last waypoint (cm)": f"{100 * s['truth_to_waypoint_m']['final']:.3g}",
            "Eq. 27 at the stops (%)": (
                f"{s['eq27_percent']['min']:.2g}–{s['eq27_percent']['max']:.2g}"
            ),
            "thesis, Table 3, exp. 2 (%)": "–" if math.isnan(lo) else f"{lo:g}–{hi:g}",
        }
    return pd.DataFrame(rows).T


def arrival_errors(trials: dict) -> pd.DataFrame:
    """Estimate error at every other stop, by the stop's distance from the origin."""
    table = pd.DataFrame(
        {
            f"{method_name(method)}, {engine} (cm)": 100 * run.arrival_errors_m()
            for (method, engine), (_, run) in trials.items()
        }
    )
    mission = next(iter(trials.values()))[0]
    xy = np.array([[w.x_m, w.y_m] for w in mission.waypoints])
    table.index = pd.Index(np.hypot(*xy.T).round(2), name="stop's distance from the origin (m)")
    return table.iloc[1::2].map(lambda v: f"{v:.3g}")


def safe_mode_timeline(run, gap_m, history, states_colours) -> plt.Figure:
    """Clearance of the nearest sonar and the robot's speed, with the safe mode's states."""
    fig, (ax, bx) = plt.subplots(2, 1, figsize=(9, 4.6), sharex=True)
    ax.plot(run.t_s, 100 * np.asarray(gap_m), "k", lw=1.2)
    ax.axhline(10, ls=":", c="grey", label="safe-mode threshold, 10 cm")
    ax.set(ylabel="nearest sonar to\nthe box (cm)")
    bx.plot(run.t_s, 100 * run.v_m_s, lw=1.2, color="C0")
    bx.set(xlabel="time (s)", ylabel="speed (cm/s)")
    for (t0, state, _), nxt in zip(history, [*history[1:], None], strict=True):
        if state in states_colours:
            t1 = nxt[0] if nxt else run.t_s[-1]
            for a in (ax, bx):
                a.axvspan(t0, t1, color=states_colours[state], alpha=0.2,
                          label=state.value if a is ax else None)  # fmt: skip
    ax.legend(ncol=4, fontsize=8, loc="upper right")
    for a in (ax, bx):
        a.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def _room(ax, lab):
    x0, y0, x1, y1 = lab.bounds_m
    for b in lab.boxes:
        ax.add_patch(plt.Rectangle((b.x_min_m, b.y_min_m), b.x_max_m - b.x_min_m,
                                   b.y_max_m - b.y_min_m, color="k"))  # fmt: skip
    ax.set(xlim=(x0, x1), ylim=(y0, y1), aspect="equal", xlabel="x (m)", ylabel="y (m)")


def planned_route(lab, grid, path, route) -> plt.Figure:
    """The blocked grid, the planned path and the path driven."""
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    x0, y0, x1, y1 = lab.bounds_m
    ax.imshow(grid.blocked, origin="lower", extent=(x0, x1, y0, y1), cmap="Greys", alpha=0.35)
    _room(ax, lab)
    ax.plot(path[:, 0], path[:, 1], "o--", c="tab:blue", ms=4, label="planned (A* + shortcuts)")
    ax.plot(route.true_poses[:, 0], route.true_poses[:, 1], c="tab:red", lw=1.2, label="driven")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    return fig


def wander(lab, session) -> plt.Figure:
    """A recorded drive, coloured by who was driving."""
    poses, modes = np.array(session.poses), np.array(session.modes)
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    _room(ax, lab)
    for mode, c in (("manual", "tab:blue"), ("wander", "tab:orange"), ("safe", "tab:red")):
        k = modes == mode
        ax.plot(poses[k, 0], poses[k, 1], ".", ms=1.5, c=c, label=f"{mode} ({k.sum() / 10:.0f} s)")
    ax.legend(loc="lower right", fontsize=8, markerscale=6)
    fig.tight_layout()
    return fig


def gains(cases) -> plt.Figure:
    """Paths from five starts for each gain triple (k1, k2, k3)."""
    from ..teaching import widgets

    fig, axes = plt.subplots(1, len(cases), figsize=(4.3 * len(cases), 4.4), sharey=True)
    for ax, (k1, k2, k3) in zip(axes, cases, strict=True):
        widgets.plot_controller_gains(k1, k2, k3, ax=ax)
    fig.tight_layout()
    return fig
