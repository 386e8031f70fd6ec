"""Figures of the chapter "Odometry" (thesis Sec. 2.1.2.1, Eq. 1-7)."""

from __future__ import annotations

import numpy as np
from matplotlib.patches import Rectangle

from ..robot import PIONEER_3DX, DiffDriveParams
from .figures import figure

__all__ = ["integration_error", "robot_frames", "systematic_square"]

# The thesis's scheme and Euler's give the same end-point error on a half circle, so
# one is drawn dashed over the other with open markers: both stay visible.
_STYLE = {
    "exact": dict(marker="o", ls="-"),
    "midpoint": dict(marker="s", ls="-"),
    "euler": dict(marker="o", ls="-", lw=3, alpha=0.5),
    "thesis": dict(marker="o", ls="--", mfc="none", color="k"),
}
_LABEL = {
    "exact": "exact arc",
    "midpoint": "midpoint heading",
    "euler": "Euler (start heading)",
    "thesis": "thesis Eq. 3-4 (end heading)",
}


def integration_error(result: dict):
    """End-point error of each dead-reckoning scheme on a half circle, against dt.

    ``result`` is the output of the experiment ``odometry-integration``. Errors at
    rounding level (the exact arc) are drawn at 1e-16 m, the floor of the axis.
    """
    fig, ax = figure(size_in=(6.0, 4.0))
    for method, errors in result["endpoint_error_m"].items():
        ax.loglog(
            result["dt_s"],
            np.maximum(errors, 1e-16),
            label=_LABEL.get(method, method),
            **_STYLE.get(method, {}),
        )
    ax.set_xlabel("sampling period dt (s)")
    ax.set_ylabel("end-point error after a half circle (m)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def systematic_square(demo: dict):
    """True path and odometry on a 4 m square, one panel per direction of travel.

    ``demo`` is the output of ``experiments.odometry.systematic_error_demo``.
    """
    fig, axes = figure(1, len(demo), size_in=(10.0, 4.6), sharey=True)
    names = {"ccw": "counter-clockwise", "cw": "clockwise"}
    for ax, (name, run) in zip(axes, demo.items(), strict=True):
        ax.plot(*run["truth"][:, :2].T, label="true path")
        ax.plot(*run["odometry"][:, :2].T, "--", label="odometry (nominal geometry)")
        ax.plot(0, 0, "k+", ms=12, label="start")
        ax.set_title(f"{names.get(name, name)}: return error {run['return_error_m'] * 100:.0f} cm")
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
    axes[0].set_ylabel("y (m)")
    axes[0].legend(fontsize=8, loc="center")
    return fig


def robot_frames(robot: DiffDriveParams = PIONEER_3DX):
    """Top view of a differential-drive robot: wheels, wheelbase, base frame, both headings.

    The base frame sits in the middle of the drive axle; the library's heading is
    measured anticlockwise from the room's +x axis, the thesis's from +y.
    """
    fig, ax = figure(size_in=(6.0, 5.0))
    theta = np.radians(35.0)
    c, s = np.cos(theta), np.sin(theta)
    rot = np.array([[c, -s], [s, c]])
    origin = np.array([0.55, 0.45])

    def body(points):
        return origin + np.asarray(points) @ rot.T

    half_b, r = robot.wheelbase_m / 2.0, robot.wheel_radius_m
    outline = body([[-0.30, -0.19], [0.18, -0.19], [0.18, 0.19], [-0.30, 0.19], [-0.30, -0.19]])
    ax.plot(*outline.T, color="0.4", lw=1)
    for side in (-1, 1):
        corner = body([[-r, side * half_b - 0.0235]])[0]
        ax.add_patch(
            Rectangle(corner, 2 * r, 0.047, angle=np.degrees(theta), color="0.2", zorder=3)
        )
    ax.plot(*body([[0, -half_b], [0, half_b]]).T, "k:", lw=1)
    ends = body([[-0.14, -half_b], [-0.14, half_b]])
    ax.annotate("", ends[1], ends[0], arrowprops=dict(arrowstyle="<->", lw=0.8))
    ax.text(
        *body([[-0.2, -0.05]])[0],
        f"D = {robot.wheelbase_m * 100:.0f} cm",
        fontsize=9,
        rotation=np.degrees(theta) - 90,
        ha="center",
        va="center",
    )
    ax.text(*body([[0.0, half_b + 0.08]])[0], "left wheel", fontsize=8, ha="center")
    ax.text(*body([[0.0, -half_b - 0.09]])[0], "right wheel", fontsize=8, ha="center")
    for vec, name, colour in (((0.25, 0), r"$x_b$", "C3"), ((0, 0.25), r"$y_b$", "C2")):
        tip = body([vec])[0]
        ax.annotate("", tip, origin, arrowprops=dict(arrowstyle="->", color=colour, lw=2))
        ax.text(*(tip + 0.03), name, color=colour, fontsize=11)
    ax.plot(*origin, "ko", ms=4)
    # Room frame and the two heading conventions.
    for tip, name in (((1.1, 0.0), "room $x$"), ((0.0, 1.1), "room $y$")):
        ax.annotate("", tip, (0, 0), arrowprops=dict(arrowstyle="->", lw=1.2))
        ax.text(tip[0] + 0.02, tip[1] + 0.02, name, fontsize=9)
    ax.plot([origin[0], origin[0] + 0.35], [origin[1]] * 2, color="C0", lw=0.8, ls="--")
    ax.plot([origin[0]] * 2, [origin[1], origin[1] + 0.35], color="C1", lw=0.8, ls="--")
    arc = np.linspace(0, theta, 30)
    ax.plot(*(origin[:, None] + 0.3 * np.array([np.cos(arc), np.sin(arc)])), color="C0")
    ax.text(origin[0] + 0.32, origin[1] + 0.06, r"$\theta$ (library)", color="C0", fontsize=9)
    arc = np.linspace(np.pi / 2, theta, 30)
    ax.plot(*(origin[:, None] + 0.2 * np.array([np.cos(arc), np.sin(arc)])), color="C1")
    ax.text(
        origin[0] - 0.02,
        origin[1] + 0.36,
        r"$\theta_\mathrm{thesis} = \theta - 90°$ (from $+y$)",
        color="C1",
        fontsize=9,
        ha="center",
    )
    ax.set_aspect("equal")
    ax.set_xlim(-0.1, 1.25)
    ax.set_ylim(-0.1, 1.15)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    return fig
