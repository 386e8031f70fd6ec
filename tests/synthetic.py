"""Small synthetic logs with a known truth, for fast and exact tests of the estimators.

A true unicycle drives piecewise-constant (v, omega) segments; every sensor sample is
what an ideal sensor reports for the interval that ends at it (mean wheel speeds, mean
yaw rate), plus the errors asked for. With no errors, dead reckoning that integrates
each interval as an arc reproduces the truth to rounding.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from indoorloc.geometry import compose, inverse, wrap_angle
from indoorloc.logs import Log
from indoorloc.robot import PIONEER_3DX, DiffDriveParams


@dataclass(frozen=True)
class SyntheticRun:
    """What to simulate; every error is off by default."""

    segments: tuple = ((0.2, 0.0, 5.0), (0.1, 0.5, 3.0), (0.2, 0.0, 5.0))
    """(v_m_s, omega_rad_s, duration_s) of each segment; durations multiple of dt_s."""
    dt_s: float = 0.1
    nominal: DiffDriveParams = PIONEER_3DX
    true_wheelbase_m: float | None = None
    """Wheelbase of the true robot (None: the nominal one)."""
    true_left_scale: float = 1.0
    """True left wheel diameter / nominal (unequal wheels)."""
    true_right_scale: float = 1.0
    wheel_layout: str = "speeds"  # "speeds" (v_left, v_right) or "ticks"
    gyro_bias_rad_s: float = 0.0
    gyro_scale: float = 1.0
    gyro_noise_rad_s: float = 0.0
    gyro_sampling: str = "interval_mean"
    """Each gyro sample is the interval's mean rate (exact for piecewise-constant rates)."""
    beacon_every: int = 1
    """A beacon fix every this many samples (0: no beacon stream)."""
    beacon_noise_m: float = 0.0
    beacon_noise_rad: float = 0.0
    beacon_noise_per_m: float = 0.0
    """Extra position noise std per metre of distance from the origin."""
    pose0: tuple = (0.0, 0.0, 0.0)
    bumps: tuple = ()
    """(sample index, extra right-wheel travel m): wheel slip the gyro does not see."""
    meta_extra: dict | None = None


def truth(run: SyntheticRun):
    """Times and true poses at every sample, and the true (v, omega) of each interval."""
    v, w = [], []
    for v_m_s, w_rad_s, dur in run.segments:
        n = round(dur / run.dt_s)
        v += [v_m_s] * n
        w += [w_rad_s] * n
    v, w = np.array(v), np.array(w)
    t = np.arange(len(v) + 1) * run.dt_s
    poses = np.empty((len(v) + 1, 3))
    poses[0] = run.pose0
    for k in range(len(v)):
        x, y, th = poses[k]
        d, dth = v[k] * run.dt_s, w[k] * run.dt_s
        half = dth / 2
        chord = d * (math.sin(half) / half if half else 1.0)
        poses[k + 1] = x + chord * math.cos(th + half), y + chord * math.sin(th + half), th + dth
    poses[:, 2] = wrap_angle(poses[:, 2])
    return t, poses, v, w


def make_log(run: SyntheticRun = SyntheticRun(), seed: int = 0) -> Log:
    """Build the log of ``run``; random errors drawn from ``seed``."""
    rng = np.random.default_rng(seed)
    t, poses, v, w = truth(run)
    b = run.true_wheelbase_m or run.nominal.wheelbase_m
    # rim travel per interval of each wheel of the true robot
    du_l = (v - w * b / 2) * run.dt_s
    du_r = (v + w * b / 2) * run.dt_s
    for k, extra in run.bumps:
        du_r[k] += extra
    streams = {}
    if run.wheel_layout == "speeds":
        streams["wheels"] = pd.DataFrame(
            {"t": t[1:], "v_left": du_l / run.dt_s, "v_right": du_r / run.dt_s}
        )
    else:
        # the encoder counts wheel turns: a bigger true wheel turns less for the same travel
        m_l = run.nominal.metres_per_tick_left * run.true_left_scale
        m_r = run.nominal.metres_per_tick_right * run.true_right_scale
        cl = np.concatenate([[0.0], np.cumsum(du_l)]) / m_l
        cr = np.concatenate([[0.0], np.cumsum(du_r)]) / m_r
        streams["wheels"] = pd.DataFrame(
            {
                "t": t,
                "ticks_left": np.round(cl).astype(int),
                "ticks_right": np.round(cr).astype(int),
            }
        )
    if run.wheel_layout == "speeds" and (run.true_left_scale != 1 or run.true_right_scale != 1):
        # a wheel-speed sensor built on the nominal wheel reports scaled speeds too
        streams["wheels"]["v_left"] /= run.true_left_scale
        streams["wheels"]["v_right"] /= run.true_right_scale
    gyro = run.gyro_scale * w + run.gyro_bias_rad_s
    gyro = gyro + run.gyro_noise_rad_s * rng.standard_normal(len(w))
    streams["gyro"] = pd.DataFrame({"t": t[1:], "omega_z": gyro})
    if run.beacon_every:
        idx = np.arange(run.beacon_every, len(t), run.beacon_every)
        p = poses[idx]
        sigma = run.beacon_noise_m + run.beacon_noise_per_m * np.hypot(p[:, 0], p[:, 1])
        streams["beacon"] = pd.DataFrame(
            {
                "t": t[idx],
                "x": p[:, 0] + sigma * rng.standard_normal(len(idx)),
                "y": p[:, 1] + sigma * rng.standard_normal(len(idx)),
                "theta": wrap_angle(p[:, 2] + run.beacon_noise_rad * rng.standard_normal(len(idx))),
            }
        )
    streams["ground_truth"] = pd.DataFrame(
        {"t": t, "x": poses[:, 0], "y": poses[:, 1], "theta": poses[:, 2]}
    )
    zero = {"x_m": 0.0, "y_m": 0.0, "theta_rad": 0.0}
    meta = {
        "format_version": 1,
        "robot": run.nominal.to_dict(),
        "sensors": {"gyro": {"mount": zero, "sampling": run.gyro_sampling}},
        **(run.meta_extra or {}),
    }
    return Log(meta, streams)


def pose_error(a, b) -> np.ndarray:
    """Position distance and absolute heading difference between pose arrays (N, 3)."""
    a, b = np.atleast_2d(a), np.atleast_2d(b)
    return np.column_stack(
        [np.hypot(*(a[:, :2] - b[:, :2]).T), np.abs(wrap_angle(a[:, 2] - b[:, 2]))]
    )


__all__ = ["SyntheticRun", "make_log", "pose_error", "truth"]


@dataclass(frozen=True)
class MarkerScene:
    """A robot circling among a ring of fiducial markers (the ENMT482 tests' scene)."""

    t: np.ndarray
    """Sample times (N + 1,), ``dt_s`` apart from 0."""
    travel_m: np.ndarray
    """True travel of each of the N steps."""
    turn_rad: np.ndarray
    """True turn of each step."""
    track: np.ndarray
    """True pose (N + 1, 3) at each time (:func:`~indoorloc.calibration.mount.odometry_track`)."""
    markers: np.ndarray
    """True marker poses (n, 3): on a 2.5 m ring round the track's centre, facing in."""

    def visible(self, i: int):
        """(marker index, marker pose in the camera frame, range) of each marker the
        camera on the axle sees from pose ``i``: 0.5-4 m away, within +-35 deg."""
        for j, m in enumerate(self.markers):
            rel = compose(inverse(self.track[i]), m)
            r = math.hypot(rel[0], rel[1])
            if 0.5 < r < 4.0 and abs(math.atan2(rel[1], rel[0])) < math.radians(35):
                yield j, rel, r


def marker_scene(duration_s: float, dt_s: float = 0.1, n_markers: int = 8) -> MarkerScene:
    """The robot's speed and yaw rate wander smoothly (0.15-0.35 m/s, 0.05-0.45 rad/s)."""
    from indoorloc.calibration.mount import odometry_track

    n = int(duration_s / dt_s)
    t = np.arange(n + 1) * dt_s
    k = np.arange(n)
    v = 0.25 + 0.1 * np.sin(2 * np.pi * k * dt_s / 17.0)
    w = 0.25 + 0.2 * np.sin(2 * np.pi * k * dt_s / 11.0)
    track = odometry_track(pd.DataFrame({"t": t, "v": np.r_[0.0, v], "omega": np.r_[0.0, w]}))
    ang = np.linspace(0.0, 2 * np.pi, n_markers, endpoint=False)
    centre = track[:, :2].mean(axis=0)
    markers = np.column_stack(
        [centre[0] + 2.5 * np.cos(ang), centre[1] + 2.5 * np.sin(ang), ang + np.pi]
    )
    return MarkerScene(t, v * dt_s, w * dt_s, track, markers)
