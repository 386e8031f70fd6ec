"""Odometry chapter (thesis Sec. 2.1.2.1, Eq. 1-7): integration error and the two conventions."""

from __future__ import annotations

import numpy as np

from ..estimators.odometry import (
    INTEGRATION_METHODS,
    integrate,
    integrate_thesis_eq3_4,
    wheel_travel_to_motion,
)
from ..geometry import standard_to_thesis, thesis_to_standard
from ..robot import PIONEER_3DX, DiffDriveParams
from . import register


def arc_endpoint_error(
    radius_m: float = 1.0, speed_m_s: float = 0.3, dt_s: float = 0.1, method: str = "exact"
) -> float:
    """Distance (m) between the dead-reckoned and the true end of a half circle.

    The robot starts at the origin facing +x and drives a left-turning semicircle of
    ``radius_m`` sampled every ``dt_s``; the true end is (0, 2 R). (A *full* circle is
    no test: every scheme turns it into a regular polygon, which closes.)
    """
    duration_s = np.pi * radius_m / speed_m_s
    n = max(1, round(duration_s / dt_s))
    dt = duration_s / n
    poses = integrate(
        np.full(n, speed_m_s * dt), np.full(n, speed_m_s / radius_m * dt), method=method
    )
    return float(np.hypot(poses[-1, 0], poses[-1, 1] - 2.0 * radius_m))


def endpoint_table(
    dts_s=(0.01, 0.03, 0.1, 0.3, 1.0), radius_m: float = 1.0, speed_m_s: float = 0.3
):
    """Semicircle end-point error of every integration scheme for several sampling periods."""
    return {
        m: [arc_endpoint_error(radius_m, speed_m_s, dt, m) for dt in dts_s]
        for m in INTEGRATION_METHODS
    }


def thesis_convention_agreement(seed: int = 0, n: int = 2000, dt_s: float = 0.05) -> float:
    """Largest pose difference between Eq. 3-4 in the thesis's frame and ours (converted)."""
    rng = np.random.default_rng(seed)
    v = np.abs(rng.normal(0.2, 0.1, n))
    w = rng.normal(0.0, 0.4, n)
    pose0_std = np.array([0.3, -0.2, 0.7])
    ours = integrate(v * dt_s, w * dt_s, pose0_std, method="thesis")
    theirs = thesis_to_standard(integrate_thesis_eq3_4(v, w, dt_s, standard_to_thesis(pose0_std)))
    d = ours - theirs
    d[:, 2] = np.angle(np.exp(1j * d[:, 2]))
    return float(np.abs(d).max())


@register("odometry-integration", "dead-reckoning schemes on a half circle (Eq. 3-7)")
def odometry_integration(seed: int = 0, seeds: int = 1, quick: bool = False) -> dict:
    dts = (0.03, 0.3, 1.0) if quick else (0.01, 0.03, 0.1, 0.3, 1.0)
    return {
        "dt_s": list(dts),
        "endpoint_error_m": endpoint_table(dts),
        "thesis_convention_max_difference": thesis_convention_agreement(seed),
    }


def square_wheel_angles(side_m: float, robot: DiffDriveParams, clockwise: bool = False, steps=50):
    """Wheel rotation increments (rad) that drive a square with on-the-spot turns.

    Planned with the *nominal* robot, as a real controller would: each side turns both
    wheels by ``side / r``; each corner turns them by ``-/+ (b / 2) (pi / 2) / r``.
    Returns arrays (left, right) of per-step increments.
    """
    r = robot.wheel_radius_m
    straight = np.full(steps, side_m / r / steps)
    corner = np.full(steps, (robot.wheelbase_m / 2.0) * (np.pi / 2.0) / r / steps)
    sign = -1.0 if clockwise else 1.0
    left, right = [], []
    for _ in range(4):
        left += [straight, -sign * corner]
        right += [straight, sign * corner]
    return np.concatenate(left), np.concatenate(right)


def wheel_angles_to_poses(dphi_left, dphi_right, robot: DiffDriveParams, epsilon: float = 1.0):
    """Poses a robot with these wheel diameters and wheelbase reaches from wheel rotations."""
    du_l = np.asarray(dphi_left) * robot.left_diameter_m / 2.0
    du_r = np.asarray(dphi_right) * robot.right_diameter_m / 2.0
    dp, dth = wheel_travel_to_motion(du_l, du_r, robot.wheelbase_m, epsilon)
    return integrate(dp, dth)


def systematic_error_demo(
    side_m: float = 4.0, wheelbase_error: float = 0.03, diameter_mismatch: float = 0.005
) -> dict:
    """A 4 m square driven by a robot whose true geometry differs from the nominal one.

    Returns the true path (from the true geometry) and the odometry path (nominal
    geometry, same wheel rotations) for both directions, plus the return errors.
    """
    nominal = PIONEER_3DX
    d = nominal.wheel_diameter_m
    true = nominal.with_(
        wheelbase_m=nominal.wheelbase_m * (1.0 + wheelbase_error),
        wheel_diameter_left_m=d * (1.0 - diameter_mismatch / 2.0),
        wheel_diameter_right_m=d * (1.0 + diameter_mismatch / 2.0),
    )
    out = {}
    for name, cw in (("ccw", False), ("cw", True)):
        left, right = square_wheel_angles(side_m, nominal, clockwise=cw)
        truth = wheel_angles_to_poses(left, right, true)
        odom = wheel_angles_to_poses(left, right, nominal)
        out[name] = {
            "truth": truth,
            "odometry": odom,
            "return_error_m": float(np.hypot(*(truth[-1, :2] - odom[-1, :2]))),
        }
    return out


def odometry_drift_trial(
    seed: int, distance_m: float = 20.0, step_m: float = 0.01, slip_std: float = 0.01
) -> dict:
    """One Monte Carlo trial of non-systematic odometry error.

    A robot drives a straight line; each wheel's travel in every step is off by a random
    fraction (``slip_std``, independent per wheel and step). Returns the end position
    and heading error of odometry against the truth. Pure numpy, CPU-bound: also the
    workload of the Monte Carlo benchmark.
    """
    rng = np.random.default_rng(seed)
    n = int(distance_m / step_m)
    base = PIONEER_3DX.wheelbase_m
    du_l = step_m * (1.0 + slip_std * rng.standard_normal(n))
    du_r = step_m * (1.0 + slip_std * rng.standard_normal(n))
    dp, dth = wheel_travel_to_motion(du_l, du_r, base)
    truth = integrate(dp, dth)[-1]
    odom = np.array([distance_m, 0.0, 0.0])
    return {
        "position_error_m": float(np.hypot(*(truth[:2] - odom[:2]))),
        "heading_error_rad": float(truth[2]),
    }
