"""Where a fix sensor sits on the robot, estimated from a log without a reference pose.

A camera that reads fiducial markers (the ENMT482 TurtleBot's) gives its OWN pose, not
the base's: when the robot turns about its axle, a camera mounted ``m`` away from it
moves on a circle of radius ``|m|``. A filter that takes the camera for the base applies
the odometry's turns at the wrong point, and every fix is biased by the lever arm turned
by the heading. Logs often do not state the mount.

The marker itself calibrates it (a planar hand-eye calibration, Tsai & Lenz 1989; here
posed on points rather than poses): between two sightings ``i``, ``j`` of one static
marker a short time apart, the marker's position ``p`` in the camera frame and the base's
motion ``B_ij`` from the on-board odometry must agree,

    M (+) p_i  =  B_ij (+) M (+) p_j,

with ``M = (m_x, m_y, phi)`` the camera's mounting pose in the base frame and ``(+)``
pose composition applied to a point. The marker's orientation is not used (it is the
noisiest part of a fiducial's pose), nor is the marker map (its errors cancel between two
sightings of one marker), nor any reference pose. The odometry's speed and yaw-rate
scales are fitted alongside as nuisance parameters: a yaw-rate scale error turns a
marker 2 m ahead sideways as a lever arm does, and only the spread of ranges separates
them. A delay between the fixes' and the odometry's clocks is found by trying a grid of
delays (as :func:`~indoorloc.calibration.commands.calibrate_commands` does for commands).

- :func:`calibrate_mount`: the fit, :class:`MountCalibration` its result;
- :func:`calibrate_mount_yaw`: a Northstar beacon's mounting yaw alone, from fixes that
  carry the sensor's heading in the room frame (no marker in the sensor's frame);
- :func:`apply_mount`: a log with the mount in its ``meta.toml``, as
  :class:`~indoorloc.fusion.ekf.EKF` and its subclasses read it (and, optionally, its
  fixes on the odometry's clock);
- :func:`sensor_track`: an estimate of the base moved to the sensor's point (for a
  reference that tracks the sensor, not the base).
"""

from __future__ import annotations

import copy
from dataclasses import asdict, dataclass, replace

import numpy as np
import pandas as pd
from scipy.optimize import least_squares

from ..fusion.base import localize
from ..fusion.ekf import EKF, EKFParams
from ..fusion.noise import with_sample_rates
from ..geometry import angle_diff, compose, relative
from ..logs import Log
from ..logs.sensors import sensors_for

__all__ = [
    "MountCalibration",
    "apply_mount",
    "calibrate_mount",
    "calibrate_mount_yaw",
    "odometry_track",
    "sensor_track",
    "sighting_pairs",
]

MARKER_COLUMNS = ("beacon_id", "rel_x", "rel_y", "range")
"""Columns of ``beacon.csv`` the calibration needs: the marker's id and its position in
the camera frame (x forward, y left), and its distance."""


@dataclass(frozen=True)
class MountCalibration:
    """A sensor's mounting pose and clock offset, estimated by :func:`calibrate_mount`."""

    x_m: float
    """Forward offset of the sensor from the base's origin (the axle centre)."""
    y_m: float
    """Leftward offset."""
    theta_rad: float
    """Yaw of the sensor's x axis from the base's."""
    std: tuple[float, float, float]
    """Formal 1-sigma of (x_m, y_m, theta_rad) from the fit's Jacobian, taking the pairs
    as independent; successive sightings share their errors, so it is optimistic (the
    spread between two halves of a log is the honest figure)."""
    delay_s: float
    """How long before its stamp a fix was taken, against the odometry's clock (the
    EKF's ``latency_s``); negative: the odometry is the late one."""
    speed_scale: float
    """Odometry travel scale that makes the two agree (nuisance: it also absorbs a
    camera whose ranges are stretched)."""
    yaw_scale: float
    """Odometry turn scale that makes the two agree (nuisance)."""
    pairs: int
    """Pairs of sightings of one marker the fit used."""
    residual_m: float
    """Robust spread of a pair's residual (1.4826 MAD, metres, at the median range)."""

    @property
    def mount(self) -> tuple[float, float, float]:
        """(x_m, y_m, theta_rad), the ``[sensors.<name>.mount]`` table's order."""
        return self.x_m, self.y_m, self.theta_rad


def odometry_track(
    odometry: pd.DataFrame, speed_scale: float = 1.0, yaw_scale: float = 1.0
) -> np.ndarray:
    """Dead-reckoned base poses (N, 3) at the odometry's times, from (0, 0, 0).

    Each row's ``v`` and ``omega`` hold over the interval the row ends (the log
    format's convention); the arc is integrated exactly (Eq. 3-7). The heading is NOT
    wrapped, so that it interpolates across +-pi.
    """
    t = odometry["t"].to_numpy(dtype=float)
    dt = np.diff(t)
    dp = speed_scale * odometry["v"].to_numpy(dtype=float)[1:] * dt
    dth = yaw_scale * odometry["omega"].to_numpy(dtype=float)[1:] * dt
    th = np.concatenate([[0.0], np.cumsum(dth)])
    mid = th[:-1] + 0.5 * dth
    chord = dp * np.sinc(dth / (2.0 * np.pi))
    x = np.concatenate([[0.0], np.cumsum(chord * np.cos(mid))])
    y = np.concatenate([[0.0], np.cumsum(chord * np.sin(mid))])
    return np.column_stack([x, y, th])


def _interp_poses(t_s: np.ndarray, t_track: np.ndarray, track: np.ndarray) -> np.ndarray:
    return np.column_stack([np.interp(t_s, t_track, track[:, k]) for k in range(3)])


def _rotate(theta: np.ndarray, p: np.ndarray) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.column_stack([c * p[:, 0] - s * p[:, 1], s * p[:, 0] + c * p[:, 1]])


def sighting_pairs(
    beacon: pd.DataFrame, max_gap_s: float = 2.0, t_range_s: tuple[float, float] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Row indices ``(i, j)`` into ``beacon`` of consecutive sightings of one marker.

    ``0 < t_j - t_i <= max_gap_s``; with ``t_range_s = (lo, hi)`` both sightings lie in
    ``[lo, hi)`` (to calibrate on part of a log and score on the rest).
    """
    order = np.lexsort((beacon["t"].to_numpy(), beacon["beacon_id"].to_numpy()))
    t = beacon["t"].to_numpy(dtype=float)[order]
    lid = beacon["beacon_id"].to_numpy()[order]
    gap = np.diff(t)
    ok = (lid[1:] == lid[:-1]) & (gap > 0) & (gap <= max_gap_s)
    if t_range_s is not None:
        lo, hi = t_range_s
        ok &= (t[:-1] >= lo) & (t[1:] < hi)
    k = np.flatnonzero(ok)
    return order[k], order[k + 1]


def calibrate_mount(
    log: Log,
    max_gap_s: float = 2.0,
    delays_s=None,
    t_range_s: tuple[float, float] | None = None,
    min_pairs: int = 50,
) -> MountCalibration:
    """Estimate the beacon sensor's mount and clock offset from ``log`` alone.

    Robust non-linear least squares (scipy's ``least_squares``, soft-L1 loss) of the
    point residual ``M (+) p_i - B_ij (+) M (+) p_j`` (module docstring) over the pairs
    of :func:`sighting_pairs`, in the base frame at ``i``, for the parameters
    ``(m_x, m_y, phi, speed_scale, yaw_scale)``. A fiducial's position error grows about
    with its distance (the ENMT482 data's README), so each pair's residual is divided by
    ``sqrt(r_i^2 + r_j^2)``. For each candidate delay (default -0.2 to 0.3 s in 0.02 s
    steps) the odometry is read ``delay`` earlier than the fixes' stamps; the delay with
    the least robust cost wins.

    Parameters
    ----------
    log : Log
        With ``odometry`` and ``beacon`` streams; ``beacon`` must hold
        :data:`MARKER_COLUMNS`.
    max_gap_s : float
        Longest interval between the two sightings of a pair: longer ones carry more
        odometry drift, shorter ones less turn (the lever arm shows only in turns).
    delays_s : array_like, optional
        Candidate delays (s).
    t_range_s : (lo, hi), optional
        Use only sightings in this time span.
    min_pairs : int
        Fewer pairs than this raise ``ValueError``.

    Returns
    -------
    MountCalibration
    """
    odo, b = log.odometry, log.beacon
    if odo is None or b is None or not len(b):
        raise ValueError("calibrate_mount needs odometry.csv and beacon.csv")
    missing = [c for c in MARKER_COLUMNS if c not in b]
    if missing:
        raise ValueError(f"beacon.csv: calibrate_mount needs column(s) {', '.join(missing)}")
    i, j = sighting_pairs(b, max_gap_s, t_range_s)
    if len(i) < min_pairs:
        raise ValueError(f"only {len(i)} pairs of sightings within {max_gap_s} s: too few")
    t_odo = odo["t"].to_numpy(dtype=float)
    t = b["t"].to_numpy(dtype=float)
    p = b[["rel_x", "rel_y"]].to_numpy(dtype=float)
    r = b["range"].to_numpy(dtype=float)
    w = 1.0 / np.sqrt(r[i] ** 2 + r[j] ** 2)
    p_i, p_j = p[i], p[j]

    def residual(q: np.ndarray, delay: float) -> np.ndarray:
        mx, my, phi, kv, kw = q
        track = odometry_track(odo, kv, kw)
        B = relative(
            _interp_poses(t[i] - delay, t_odo, track), _interp_poses(t[j] - delay, t_odo, track)
        )
        m = np.array([mx, my])
        q_i = m + _rotate(np.full(len(i), phi), p_i)
        q_j = m + _rotate(np.full(len(i), phi), p_j)
        res = q_i - (B[:, :2] + _rotate(B[:, 2], q_j))
        return (res * w[:, None]).ravel()

    q0 = np.array([0.0, 0.0, 0.0, 1.0, 1.0])
    # the robust scale from a plain fit at zero delay, then held for every delay so that
    # their costs compare
    first = least_squares(residual, q0, args=(0.0,))
    f_scale = 3.0 * 1.4826 * float(np.median(np.abs(first.fun)))
    grid = np.round(np.arange(-0.2, 0.3001, 0.02), 10) if delays_s is None else delays_s
    best = None
    for delay in np.asarray(grid, dtype=float):
        sol = least_squares(
            residual, first.x, args=(float(delay),), loss="soft_l1", f_scale=f_scale
        )
        if best is None or sol.cost < best[0].cost:
            best = (sol, float(delay))
    sol, delay = best
    sigma = 1.4826 * float(np.median(np.abs(sol.fun)))
    J = sol.jac
    cov = sigma**2 * np.linalg.inv(J.T @ J)
    mx, my, phi, kv, kw = (float(v) for v in sol.x)
    return MountCalibration(
        x_m=mx,
        y_m=my,
        theta_rad=phi,
        std=tuple(float(v) for v in np.sqrt(np.diag(cov))[:3]),
        delay_s=delay,
        speed_scale=kv,
        yaw_scale=kw,
        pairs=len(i),
        residual_m=sigma * float(np.median(np.sqrt(r[i] ** 2 + r[j] ** 2))),
    )


def calibrate_mount_yaw(log, max_range_m: float | None = None, params: EKFParams | None = None):
    """Estimate the beacon's mounting yaw from a log (a calibration step, not a filter state).

    Runs :class:`~indoorloc.fusion.ekf.EKF` with the beacon's position only (its heading
    ignored) and with a zero mounting yaw, so that the robot's heading comes from wheels,
    gyro and the track of fixes; the mounting yaw is then the circular mean of (beacon
    heading - filter heading) over fixes within ``max_range_m`` of the projector (default:
    the knee of :class:`~indoorloc.fusion.ekf.BeaconNoise`, where Northstar's heading is
    reliable and unflipped).

    Returns
    -------
    yaw_rad : float
        Mounting yaw, to write to ``[sensors.northstar.mount] theta_rad``.
    std_rad : float
        A conservative uncertainty: the filter's mean heading std over the fixes used
        (its heading errors are correlated in time, so averaging them gains less than
        sqrt(n); on matched logs the true error is a quarter of this).
    """
    params = params or EKFParams()
    meta = dict(with_sample_rates(log))
    sensors = {k: dict(v) for k, v in meta.get("sensors", {}).items()}
    for name, _ in sensors_for(meta, "beacon"):
        if "mount" in sensors.get(name, {}):
            sensors[name]["mount"] = {**sensors[name]["mount"], "theta_rad": 0.0}
    meta["sensors"] = sensors
    est = EKF(log.robot, meta, replace(params, use_beacon_heading=False))
    track = localize(log, est)
    fixes = log.beacon
    reach = est.params.beacon.knee_m if max_range_m is None else max_range_m  # as stated
    o = est.params.beacon.origin_xy_m
    near = np.hypot(fixes["x"] - o[0], fixes["y"] - o[1]).to_numpy() <= reach
    t = fixes["t"].to_numpy()[near]
    th = np.interp(t, track["t"], np.unwrap(track["theta"]))
    d = angle_diff(fixes["theta"].to_numpy()[near], th)
    if len(d) == 0:
        raise ValueError(f"no beacon fix within {reach} m of the projector to calibrate from")
    sd = np.sqrt(np.interp(t, track["t"], track["cov_tt"]).mean())
    return float(np.angle(np.mean(np.exp(1j * d)))), float(sd)


def apply_mount(log: Log, cal: MountCalibration, align_clock: bool = False) -> Log:
    """A copy of ``log`` whose ``[sensors.beacon.mount]`` is ``cal``'s (recorded in
    ``meta["mount_calibration"]``).

    With ``align_clock`` the fixes are also put on the odometry's clock, causally: a
    positive ``cal.delay_s`` (a fix taken before its stamp) becomes ``[sensors.beacon.params]
    latency_s``, which the EKF meets by carrying the fix forward; a negative one (the
    odometry is the late one) re-stamps every fix ``-delay_s`` later, as an online filter
    would by holding it that long.
    """
    meta = copy.deepcopy(log.meta)
    beacon = meta.setdefault("sensors", {}).setdefault("beacon", {})
    beacon["mount"] = {"x_m": cal.x_m, "y_m": cal.y_m, "theta_rad": cal.theta_rad}
    meta["mount_calibration"] = {k: (list(v) if k == "std" else v) for k, v in asdict(cal).items()}
    streams = dict(log.streams)
    if align_clock and cal.delay_s > 0:
        beacon.setdefault("params", {})["latency_s"] = cal.delay_s
    elif align_clock and cal.delay_s < 0:
        fixes = streams["beacon"].copy()
        fixes["t"] = fixes["t"] - cal.delay_s
        streams["beacon"] = fixes
    return Log(meta, streams)


def sensor_track(estimate: pd.DataFrame, mount) -> pd.DataFrame:
    """An estimate table of the base moved to a sensor mounted at ``mount`` (x, y, theta).

    Poses are ``base (+) mount``; the covariance is carried through the composition's
    Jacobian (the lever arm turned by the heading adds heading variance to x and y).
    """
    mx, my, mt = (float(v) for v in mount)
    out = estimate.copy()
    pose = estimate[["x", "y", "theta"]].to_numpy(dtype=float)
    out[["x", "y", "theta"]] = compose(pose, np.array([mx, my, mt]))
    if "cov_xx" in estimate:
        c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
        a, b = -(s * mx + c * my), c * mx - s * my  # d(sensor x, y) / d(theta)
        xx, xy, xt = (estimate[k].to_numpy(dtype=float) for k in ("cov_xx", "cov_xy", "cov_xt"))
        yy, yt, tt = (estimate[k].to_numpy(dtype=float) for k in ("cov_yy", "cov_yt", "cov_tt"))
        out["cov_xx"] = xx + 2 * a * xt + a * a * tt
        out["cov_xy"] = xy + a * yt + b * xt + a * b * tt
        out["cov_xt"] = xt + a * tt
        out["cov_yy"] = yy + 2 * b * yt + b * b * tt
        out["cov_yt"] = yt + b * tt
    return out
