"""Figures of the chapter "Introduction": the thesis's system at a glance."""

from __future__ import annotations

from matplotlib.patches import FancyBboxPatch

from .figures import figure

__all__ = ["system_overview"]

_BOXES = {
    # name: (x, y, label, colour); a box is 0.2 wide and 0.12 high, centred on (x, y)
    "encoders": (0.12, 0.82, "wheel encoders\n(Eq. 1)", "C0"),
    "gyro": (0.12, 0.5, "yaw-rate gyro\n(Sec. 4.3)", "C1"),
    "northstar": (0.12, 0.18, "Northstar detector\n(Sec. 2.1.2.2)", "C2"),
    "odometry": (0.42, 0.82, "calibrated odometry\nε (Eq. 8)", "C0"),
    "bias": (0.42, 0.5, "bias removed\n(0.3 deg/s)", "C1"),
    "kf": (0.64, 0.66, "Kalman filter:\ngyrodometry (Sec. 4.6)", "0.4"),
    "m1": (0.9, 0.42, "method 1: switch\nat 2 m (Sec. 4.7.1)", "C3"),
    "m2": (0.9, 0.14, "method 2: fuse\nall three (Sec. 4.7.2)", "C3"),
}
_ARROWS = (
    ("encoders", "odometry"),
    ("gyro", "bias"),
    ("odometry", "kf"),
    ("bias", "kf"),
    ("kf", "m1"),
    ("kf", "m2"),
    ("northstar", "m1"),
    ("northstar", "m2"),
)


def system_overview():
    """The sensors, their calibrations and the thesis's fusion schemes as a block diagram."""
    fig, ax = figure(size_in=(10.0, 4.6))
    w, h = 0.2, 0.14
    for x, y, label, colour in _BOXES.values():
        ax.add_patch(
            FancyBboxPatch(
                (x - w / 2, y - h / 2), w, h, boxstyle="round,pad=0.01", fc="white", ec=colour, lw=2
            )
        )
        ax.text(x, y, label, ha="center", va="center", fontsize=9)
    for a, b in _ARROWS:
        (xa, ya, *_), (xb, yb, *_) = _BOXES[a], _BOXES[b]
        ax.annotate(
            "",
            (xb - w / 2, yb),
            (xa + w / 2, ya),
            arrowprops=dict(arrowstyle="->", color="0.3", lw=1.2),
        )
    ax.text(0.12, 0.98, "sensors", ha="center", fontsize=10, style="italic")
    ax.text(0.42, 0.98, "calibration", ha="center", fontsize=10, style="italic")
    ax.text(0.77, 0.98, "fusion", ha="center", fontsize=10, style="italic")
    ax.set_xlim(0, 1)
    ax.set_ylim(0.02, 1.02)
    ax.set_axis_off()
    return fig
