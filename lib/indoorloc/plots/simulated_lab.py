"""Figures of the chapter "The simulated lab" (thesis Sec. 3)."""

from __future__ import annotations

import math

import numpy as np
from matplotlib.patches import Polygon, Rectangle

from ..simulation import thesis_lab
from ..simulation.scenarios import get_scenario
from ..simulation.world import LabWorld
from .figures import figure

__all__ = ["demo_log", "engine_agreement", "exp2_odometry", "lab_top_view", "lab_views"]


def lab_top_view(
    ax, world: LabWorld | None = None, scenarios=("exp1-x", "exp1-y", "exp1-diag", "exp2")
):
    """Top view of the room on ``ax``: grid, floor defects, obstacles, projector, paths.

    Experiment 2 is drawn thin and dashed: its first leg runs along experiment 1's y line.
    """
    w = world or thesis_lab()
    (x0, y0), (x1, y1) = w.floor_min_m, w.floor_max_m
    g = w.grid_spacing_m
    for x in np.arange(math.ceil(x0 / g) * g, x1 + 1e-9, g):
        ax.plot([x, x], [y0, y1], color="0.85", lw=0.6, zorder=0)
    for y in np.arange(math.ceil(y0 / g) * g, y1 + 1e-9, g):
        ax.plot([x0, x1], [y, y], color="0.85", lw=0.6, zorder=0)
    for p in w.patches:
        ax.add_patch(
            Rectangle(
                (p.x_min_m, p.y_min_m),
                p.x_max_m - p.x_min_m,
                p.y_max_m - p.y_min_m,
                color=p.color_rgba[:3],
                alpha=0.6,
                label=p.name,
            )
        )
    for b, style in zip(w.bumps, ("-", "--", ":", "-."), strict=False):
        ax.plot([b.x0_m, b.x1_m], [b.y0_m, b.y1_m], style, lw=3, color="0.3", label=b.name)
    for box in (*w.wall_boxes(), *w.obstacles):
        ax.add_patch(Polygon(box.corners_xy(), color="0.55"))
    for proj in w.projectors:
        ax.plot(proj.x_m, proj.y_m, marker="*", ms=14, color="tab:blue", ls="", label="projector")
    for name in scenarios:
        sc = get_scenario(name)
        pts = np.array([sc.start_pose[:2], *[(p.x_m, p.y_m) for p in sc.waypoints]])
        dashed = name.startswith("exp2")  # thin and dashed over the wide exp1 lines
        ax.plot(
            pts[:, 0],
            pts[:, 1],
            marker=".",
            ls="--" if dashed else "-",
            ms=3,
            lw=1.2 if dashed else 3.0,
            label=name,
        )
    ax.set_aspect("equal")
    ax.set_xlim(x0 - 0.15, x1 + 0.15)
    ax.set_ylim(y0 - 0.15, y1 + 0.15)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    return ax


def lab_views(image, world: LabWorld | None = None):
    """The PyBullet render beside the top view of the room with the experiments' paths."""
    fig, (ax0, ax1) = figure(1, 2, size_in=(12.0, 5.0))
    ax0.imshow(image)
    ax0.set_axis_off()
    ax0.set_title("PyBullet, offscreen render")
    lab_top_view(ax1, world)
    ax1.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    ax1.set_title("top view: defects and the experiments' paths")
    return fig


def engine_agreement(agree: dict):
    """The same commands driven by both engines: the two paths (PyBullet dashed on top)."""
    fig, ax = figure(size_in=(5.0, 4.0))
    for name, style in (("kinematic", "-"), ("pybullet", "--")):
        path = agree["paths"][name]
        ax.plot(path[:, 1], path[:, 2], style, lw=2 if style == "-" else 1.2, label=name)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend()
    return fig


def exp2_odometry(exp2: dict):
    """Uncalibrated odometry's error at each stop of experiment 2 beside Table 3's band."""
    fig, ax = figure(size_in=(6.5, 3.2))
    err = exp2["error_pct"]
    ax.plot(np.arange(1, len(err) + 1), err, ".-", label="simulated odometry")
    ax.axhspan(*exp2["thesis_pct"], color="tab:orange", alpha=0.2, label="thesis, Table 3")
    ax.set_xlabel("stop")
    ax.set_ylabel("odometry error (% of distance)")
    ax.legend(fontsize=8)
    return fig


def demo_log(log, odometry_xyt):
    """A log's streams against its ground truth: the path and the yaw rate."""
    fig, (ax0, ax1) = figure(1, 2, size_in=(11.0, 4.2))
    gt, g, bc = log.ground_truth, log.gyro, log.beacon
    ax0.plot(gt.x, gt.y, "k", label="ground truth")
    ax0.plot(odometry_xyt[:, 0], odometry_xyt[:, 1], "--", label="odometry (nominal robot)")
    ax0.plot(bc.x, bc.y, ".", ms=3, alpha=0.5, label="Northstar fixes")
    ax0.set_aspect("equal")
    ax0.set_xlabel("x (m)")
    ax0.set_ylabel("y (m)")
    ax0.legend(fontsize=8)
    rate = np.gradient(np.unwrap(gt.theta), gt.t)
    ax1.plot(g.t, np.degrees(g.omega_z), ".", ms=3, color="C1", label="gyro")
    ax1.plot(gt.t, np.degrees(rate), "k", lw=1, label="true yaw rate")
    ax1.set_xlabel("t (s)")
    ax1.set_ylabel("yaw rate (deg/s)")
    ax1.legend(fontsize=8)
    return fig
