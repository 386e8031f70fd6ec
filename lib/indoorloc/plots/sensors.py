"""Figures of the chapter "Sensors": the robot's mounts, the gyro, Northstar, sonar."""

from __future__ import annotations

import math

import numpy as np
from matplotlib.patches import Circle, Polygon, Rectangle, Wedge

from ..robot import PIONEER_3DX, DiffDriveParams
from .figures import figure

__all__ = [
    "gyro_at_rest",
    "northstar_accuracy",
    "northstar_distance_scatter",
    "northstar_geometry",
    "northstar_light",
    "room_handoff",
    "scale_factor_autocorrelation",
    "sensor_mounts",
    "sonar_cones",
]


def sensor_mounts(rig, sonar_params, robot: DiffDriveParams = PIONEER_3DX, body=None):
    """Top view of the robot in its base frame with every sensor where the rig mounts it.

    ``rig`` is a ``simulation.RigConfig`` (gyro and Northstar mounts), ``sonar_params``
    a ``sensors.sonar.SonarParams`` (transducer positions and directions), ``body`` a
    ``simulation.urdf.BodyGeometry`` (chassis and caster; None = its defaults).
    """
    from ..simulation.urdf import BodyGeometry

    body = body or BodyGeometry()
    fig, ax = figure(size_in=(6.0, 5.2))
    length, width, _ = body.chassis_size_m(robot)
    cx = body.chassis_offset_x_m
    ax.add_patch(
        Rectangle((cx - length / 2, -width / 2), length, width, fc="0.93", ec="0.5", zorder=0)
    )
    r, half_b = robot.wheel_radius_m, robot.wheelbase_m / 2
    for side in (-1, 1):
        ax.add_patch(
            Rectangle(
                (-r, side * half_b - body.wheel_width_m / 2), 2 * r, body.wheel_width_m, color="0.2"
            )
        )
    ax.add_patch(Circle((body.caster_x_m, 0), body.caster_radius_m, fc="0.6", ec="0.2"))
    ax.text(body.caster_x_m, -0.06, "caster", ha="center", fontsize=8)
    for vec, name, colour in (((0.12, 0), r"$x_b$", "C3"), ((0, 0.12), r"$y_b$", "C2")):
        ax.annotate("", vec, (0, 0), arrowprops=dict(arrowstyle="->", color=colour, lw=2))
        ax.text(vec[0] + 0.01, vec[1] + 0.01, name, color=colour, fontsize=11)
    gyro, ns = rig.gyro_mount, rig.northstar_mount
    ax.plot(
        gyro.x_m,
        gyro.y_m,
        "s",
        color="C1",
        ms=9,
        mfc="none",
        mew=2,
        label=f"gyro ({gyro.x_m * 100:.0f}, {gyro.y_m * 100:.0f}) cm",
    )
    ax.plot(
        ns.x_m,
        ns.y_m,
        "o",
        color="C4",
        ms=10,
        label=f"Northstar detector ({ns.x_m * 100:.0f}, {ns.y_m * 100:.0f}) cm",
    )
    ns_tip = (ns.x_m + 0.08 * math.cos(ns.theta_rad), ns.y_m + 0.08 * math.sin(ns.theta_rad))
    ax.annotate("", ns_tip, (ns.x_m, ns.y_m), arrowprops=dict(arrowstyle="->", color="C4"))
    for i, ((mx, my), a) in enumerate(
        zip(sonar_params.mount_xy_m, sonar_params.mount_angles_rad, strict=True)
    ):
        tip = (mx + 0.07 * math.cos(a), my + 0.07 * math.sin(a))
        ax.annotate("", tip, (mx, my), arrowprops=dict(arrowstyle="->", color="C0"))
        ax.plot(mx, my, "^", color="C0", ms=6, label="sonar, pointing" if i == 0 else None)
    ax.set_aspect("equal")
    ax.set_xlim(-0.33, 0.33)
    ax.set_ylim(-0.28, 0.3)
    ax.set_xlabel("$x_b$: forward of the axle (m)")
    ax.set_ylabel("$y_b$: left of the axle's middle (m)")
    ax.legend(fontsize=8, loc="upper left")
    return fig


def northstar_geometry(params, detector_distance_m: float = 1.6):
    """Side view of the Northstar geometry and top view of the room frame it defines.

    Left: the spots on the ceiling, the detector at ``detector_distance_m`` from the
    origin with its field of view, and the off-axis angle alpha of each spot. Right:
    the spots seen from above, the room frame (origin under their midpoint, x along the
    pair) and the detector's pose in it.
    """
    fig, (side, top) = figure(1, 2, size_in=(11.0, 4.2), width_ratios=(1.6, 1))
    h_c, h_d, d = params.ceiling_height_m, params.detector_height_m, params.spot_separation_m
    spots = np.array([-d / 2, d / 2])
    side.axhline(0, color="0.3", lw=2)
    side.axhline(h_c, color="0.3", lw=2)
    side.text(-2.4, h_c + 0.06, "ceiling", fontsize=8)
    side.plot(spots, [h_c, h_c], "o", color="C3", ms=8, label="IR spots")
    side.plot([-0.1, 0.1, 0.0, -0.1], [0, 0, 0.15, 0], color="C3")
    for s in spots:
        side.plot([0, s], [0.15, h_c], color="C3", lw=0.6, ls=":")
    side.text(0.05, 0.2, "projector", fontsize=8, color="C3")
    x = detector_distance_m
    side.add_patch(Rectangle((x - 0.25, 0.05), 0.5, h_d - 0.05, fc="0.85", ec="0.4"))
    half = params.fov_rad / 2
    reach = h_c - h_d
    cone = [[x, h_d], [x - reach * math.tan(half), h_c], [x + reach * math.tan(half), h_c]]
    side.add_patch(Polygon(cone, closed=True, fc="C4", alpha=0.1, label="field of view"))
    for s in spots:
        side.plot([x, s], [h_d, h_c], color="C4", lw=1)
    side.plot([x, x], [h_d, h_c], color="0.5", lw=0.8, ls="--")
    alpha = math.atan2(x - spots[0], reach)
    arc = np.linspace(math.pi / 2, math.pi / 2 + alpha, 20)
    side.plot(x + 0.6 * np.cos(arc), h_d + 0.6 * np.sin(arc), color="C4", lw=1.5)
    side.text(x - 0.3, h_d + 0.7, r"$\alpha$", color="C4", fontsize=12)
    side.annotate("", (x + 0.35, h_c), (x + 0.35, h_d), arrowprops=dict(arrowstyle="<->"))
    side.text(x + 0.4, (h_c + h_d) / 2, f"H = {reach:.2f} m", fontsize=9)
    side.text(x - 0.2, 0.1, "detector", fontsize=8)
    side.set_xlim(-2.5, 3.5)
    side.set_ylim(-0.1, h_c + 0.3)
    side.set_xlabel("distance along the floor from the origin (m)")
    side.set_ylabel("height (m)")
    side.set_aspect("equal")
    side.legend(fontsize=8, loc="lower left")
    top.plot(spots, [0, 0], "o", color="C3", ms=8)
    top.text(spots[0], 0.1, "spot 0", ha="center", fontsize=8)
    top.text(spots[1], 0.1, "spot 1", ha="center", fontsize=8)
    for vec, name in (((1.0, 0), "room $x$"), ((0, 1.0), "room $y$")):
        top.annotate("", vec, (0, 0), arrowprops=dict(arrowstyle="->"))
        top.text(vec[0] + 0.03, vec[1] + 0.03, name, fontsize=9)
    pose = np.array([1.1, 0.8, math.radians(30)])
    tip = pose[:2] + 0.4 * np.array([math.cos(pose[2]), math.sin(pose[2])])
    top.plot(*pose[:2], "o", color="C4", ms=8)
    top.annotate("", tip, pose[:2], arrowprops=dict(arrowstyle="->", color="C4", lw=2))
    top.plot([pose[0], pose[0] + 0.4], [pose[1]] * 2, color="C4", lw=0.6, ls="--")
    top.text(pose[0] + 0.42, pose[1] + 0.08, r"$\theta$", color="C4", fontsize=12)
    top.text(pose[0] - 0.1, pose[1] - 0.25, "detector", fontsize=8, color="C4")
    top.set_aspect("equal")
    top.set_xlim(-1.0, 2.0)
    top.set_ylim(-0.8, 1.6)
    top.set_xlabel("room x (m)")
    top.set_ylabel("room y (m)")
    return fig


def gyro_at_rest(t_s, rate_rad_s, unit_biases_rad_s, thesis_bias_deg_s: float = 0.3):
    """A stationary gyro record with its mean, and the turn-on biases of many units."""
    fig, (ax0, ax1) = figure(1, 2, size_in=(10.0, 3.4))
    rate = np.degrees(rate_rad_s)
    ax0.plot(t_s, rate, lw=0.3, color="0.5", label="samples")
    ax0.axhline(thesis_bias_deg_s, color="C3", label=f"thesis: about {thesis_bias_deg_s:g} deg/s")
    ax0.axhline(rate.mean(), color="C0", ls="--", label="mean of this record")
    ax0.set_xlabel("time (s)")
    ax0.set_ylabel("gyro output at rest (deg/s)")
    ax0.legend(loc="upper right", fontsize=8)
    ax1.hist(np.degrees(unit_biases_rad_s), bins=20, color="C0")
    ax1.axvline(thesis_bias_deg_s, color="C3")
    ax1.set_xlabel(f"turn-on bias of {len(unit_biases_rad_s)} units (deg/s)")
    ax1.set_ylabel("units")
    return fig


def scale_factor_autocorrelation(lags_s, acf, corr_time_s: float):
    """Autocorrelation of the simulated scale-factor error against the model's exponential."""
    fig, ax = figure(size_in=(5.5, 3.4))
    lags_s = np.asarray(lags_s)
    ax.plot(lags_s, acf, ".", label="model, 20 h at 1 rad/s")
    ax.plot(
        lags_s,
        np.exp(-lags_s / corr_time_s),
        label=rf"$e^{{-\tau/T_s}}$, $T_s$ = {corr_time_s:g} s",
    )
    ax.set_xlabel(r"lag $\tau$ (s)")
    ax.set_ylabel("autocorrelation of $B_s$")
    ax.legend(fontsize=8)
    return fig


def northstar_light(params, max_distance_m: float = 3.5):
    """Brightness, diffuse share and sign-flip probability against distance to a spot."""
    fig, ax = figure(size_in=(6.0, 3.6))
    r = np.linspace(0, max_distance_m, 200)
    alpha = np.arctan2(r, params.height_above_detector_m)
    ax.semilogy(r, params.brightness(alpha), label="brightness (1 = under the spot)")
    ax.semilogy(r, params.diffuse_share(alpha), "--", label="diffuse share D/(S+D)")
    ax.semilogy(r, params.flip_probability(alpha), "-.", label="heading-sign flip probability")
    edge = params.height_above_detector_m * math.tan(params.fov_rad / 2)
    ax.axvline(edge, color="0.5", ls=":", label="edge of the field of view")
    ax.set_xlabel("horizontal distance from detector to spot (m)")
    ax.set_ylabel("relative brightness, share, probability (1)")
    ax.set_ylim(1e-4, 2)
    ax.legend(fontsize=8)
    return fig


def northstar_accuracy(acc: dict, thesis: dict):
    """Model error against distance from the origin beside the thesis's figures.

    ``acc`` is the output of ``experiments.northstar.northstar_accuracy``; ``thesis`` its
    module's ``THESIS``.
    """
    fig, (ax0, ax1, ax2) = figure(1, 3, size_in=(12.0, 3.6))
    d = np.asarray(acc["distance_m"])
    pos, head = acc["position_error_m"], acc["heading_error_deg"]
    up_to = thesis["up_to_at_2m"], thesis["up_to_at_2p5m"]
    ax0.plot(d, 100 * np.asarray(pos["mean"]), "o-", label="model mean")
    ax0.plot(d, 100 * np.asarray(pos["p95"]), "s--", label="model 95th percentile")
    ax0.plot(
        [1.0],
        [100 * thesis["mean_within_2m"]["position_m"]],
        "k*",
        ms=12,
        label="thesis mean within 2 m",
    )
    ax0.plot(
        [2.0, 2.5], [100 * u["position_m"] for u in up_to], "r^", ms=10, label="thesis 'up to'"
    )
    ax0.set_xlabel("distance from origin (m)")
    ax0.set_ylabel("position error (cm)")
    ax0.legend(fontsize=8)
    ax1.plot(d, head["mean"], "o-", label="model mean")
    ax1.plot(d, head["p95"], "s--", label="model 95th percentile")
    ax1.plot(
        [1.0],
        [thesis["mean_within_2m"]["heading_deg"]],
        "k*",
        ms=12,
        label="thesis mean within 2 m",
    )
    ax1.plot([2.0, 2.5], [u["heading_deg"] for u in up_to], "r^", ms=10, label="thesis 'up to'")
    ax1.set_xlabel("distance from origin (m)")
    ax1.set_ylabel("heading error (deg)")
    ax2.plot(d, acc["sign_flip_rate"], "o-", label="model")
    ax2.axvline(thesis["sign_ambiguous_from_m"], color="r", ls=":", label="thesis: from 1.5 m")
    ax2.set_xlabel("distance from origin (m)")
    ax2.set_ylabel("share of wrong-signed frames (1)")
    ax2.legend(fontsize=8)
    return fig


def northstar_distance_scatter(distances_m=(1.0, 2.0, 2.5), seed: int = 0):
    """Position errors of single frames at several distances (one installation)."""
    from ..teaching import widgets

    fig, axes = figure(1, len(distances_m), size_in=(12.0, 4.4), sharey=True)
    for ax, d in zip(axes, distances_m, strict=True):
        widgets.plot_northstar_distance(d, ax=ax, seed=seed)
    return fig


def room_handoff(x_m, fixes, rate_hz: float, latency_s: float):
    """The room the detector reports as it drives out along x and back.

    ``x_m`` is the detector's world x at each frame (out, then back over the same line);
    ``fixes`` the Northstar output for that path.
    """
    fig, ax = figure(size_in=(6.5, 2.8))
    x_m = np.asarray(x_m)
    idx = np.rint((fixes["t"].to_numpy() - latency_s) * rate_hz).astype(int)
    out = idx < len(x_m) // 2
    room = fixes["room"].to_numpy()
    ax.plot(x_m[idx[out]], room[out], "o", ms=3, label="driving out (+x)")
    # Shifted a little so the two directions do not hide each other.
    ax.plot(x_m[idx[~out]], room[~out] + 0.05, "o", ms=3, label="driving back (drawn 0.05 up)")
    ax.set_xlabel("world x of the detector (m)")
    ax.set_ylabel("reported room")
    ax.set_yticks(sorted(set(room)))
    ax.legend(fontsize=8)
    return fig


def sonar_cones(walls, pose, ranges_m, params):
    """Walls, the robot and each sonar's cone cut at the range it read."""
    fig, ax = figure(size_in=(6.8, 4.6))
    for seg in walls:
        ax.plot(*np.asarray(seg).T, "k-")
    c, s = math.cos(pose[2]), math.sin(pose[2])
    half = math.degrees(params.beam_half_width_rad)
    for (mx, my), a, rng_m in zip(
        params.mount_xy_m, params.mount_angles_rad, ranges_m, strict=True
    ):
        centre = np.asarray(pose[:2]) + np.array([c * mx - s * my, s * mx + c * my])
        mid = math.degrees(pose[2] + a)
        ax.add_patch(Wedge(centre, rng_m, mid - half, mid + half, alpha=0.35, color="C0"))
    ax.plot(*pose[:2], "ro", label="robot")
    ax.plot([], [], "k-", label="walls and box")
    ax.add_patch(Wedge((0, 0), 0, 0, 0, alpha=0.35, color="C0", label="sonar cone to its reading"))
    ax.set_aspect("equal")
    ax.set_xlim(-2.2, 2.2)
    ax.set_ylim(-2.2, 2.2)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    return fig
