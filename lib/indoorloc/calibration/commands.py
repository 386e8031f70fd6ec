"""Delay and scales of commanded velocities, estimated from a log's landmark sightings.

Real logs whose odometry holds velocity *commands* (``[source] odometry_is_commands``,
the "Real robots" chapter) lead and overstate the motion. Two sightings of one static
landmark a short time apart see the robot's own motion, which calibrates the commands
without a reference pose.

- :func:`calibrate_commands`: the fit, :class:`CommandCalibration` its result;
- :func:`apply_command_calibration`: a log with its commands delayed and scaled.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import wrap_angle
from ..logs import Log

__all__ = ["CommandCalibration", "apply_command_calibration", "calibrate_commands"]


@dataclass(frozen=True)
class CommandCalibration:
    """Delay and scale of commanded velocities, estimated from a log.

    The result of :func:`calibrate_commands`; :func:`apply_command_calibration` applies it.
    """

    delay_s: float
    """How long the motion lags the command stamped with it."""
    v_scale: float
    """True speed / commanded speed."""
    omega_scale: float
    """True yaw rate / commanded yaw rate."""
    pairs: int
    """Pairs of consecutive sightings of one landmark the fit used."""


def _robust_lstsq(A: np.ndarray, y: np.ndarray, rounds: int = 4):
    """Least squares, refitted without rows beyond 3 robust sigmas (MAD): the sightings
    have heavy tails (a misread barcode, a partly hidden cylinder)."""
    keep = np.ones(len(y), dtype=bool)
    for _ in range(rounds):
        k, *_ = np.linalg.lstsq(A[keep], y[keep], rcond=None)
        res = y - A @ k
        sigma = 1.4826 * float(np.median(np.abs(res[keep])))
        keep = np.abs(res) <= 3.0 * sigma
    return k, float(np.sum(np.minimum((res / sigma) ** 2, 9.0)))


def calibrate_commands(
    log,
    max_gap_s: float = 1.0,
    delays_s: np.ndarray | None = None,
) -> CommandCalibration:
    """Estimate the command delay and scales of a log from its landmark sightings alone.

    A calibration step (no reference pose is used): between two sightings of one
    landmark ``dt <= max_gap_s`` apart, a static landmark at range r and bearing b moves
    in the robot's frame by the robot's own motion,

        dr = -k_v cos(b) dV,        db = -k_w dW + k_v sin(b) / r dV,

    with dV, dW the commanded travel and turn integrated (zero-order hold) over the
    interval shifted by the delay. For each candidate delay the scales follow by robust
    linear least squares (range equation for ``k_v``, then the bearing equation for
    ``k_w``); the delay with the least clipped bearing residual wins.

    Returns
    -------
    CommandCalibration
    """
    odo, obs = log.odometry, log.landmark_obs
    if odo is None or obs is None or not len(obs):
        raise ValueError("calibrate_commands needs odometry.csv and landmark_obs.csv")
    to = odo["t"].to_numpy(dtype=float)
    step = np.diff(to)
    cum_v = np.concatenate([[0.0], np.cumsum(odo["v"].to_numpy()[:-1] * step)])
    cum_w = np.concatenate([[0.0], np.cumsum(odo["omega"].to_numpy()[:-1] * step)])
    o = obs.sort_values(["landmark_id", "t"], kind="stable")
    t, r = o["t"].to_numpy(dtype=float), o["range"].to_numpy(dtype=float)
    b, lid = o["bearing"].to_numpy(dtype=float), o["landmark_id"].to_numpy()
    gap = np.diff(t)
    i = np.flatnonzero((lid[1:] == lid[:-1]) & (gap > 0) & (gap <= max_gap_s))
    if len(i) < 20:
        raise ValueError(f"only {len(i)} pairs of sightings within {max_gap_s} s: too few")
    j = i + 1
    d_r, d_b = r[j] - r[i], wrap_angle(b[j] - b[i])
    b_m, r_m = 0.5 * (b[i] + b[j]), 0.5 * (r[i] + r[j])
    best = None
    for delay in np.arange(0.0, 0.5, 0.01) if delays_s is None else delays_s:
        dV = np.interp(t[j] - delay, to, cum_v) - np.interp(t[i] - delay, to, cum_v)
        dW = np.interp(t[j] - delay, to, cum_w) - np.interp(t[i] - delay, to, cum_w)
        (kv,), _ = _robust_lstsq((-dV * np.cos(b_m) / r_m)[:, None], d_r / r_m)
        (kw,), score = _robust_lstsq(-dW[:, None], d_b - kv * dV * np.sin(b_m) / r_m)
        if best is None or score < best[0]:
            best = (score, float(delay), float(kv), float(kw))
    _, delay, kv, kw = best
    return CommandCalibration(delay, kv, kw, len(i))


def apply_command_calibration(log, cal: CommandCalibration):
    """A copy of ``log`` with its commands delayed and scaled (recorded in its meta)."""
    odo = log.odometry.copy()
    odo["t"] = odo["t"] + cal.delay_s
    odo["v"] = odo["v"] * cal.v_scale
    odo["omega"] = odo["omega"] * cal.omega_scale
    meta = dict(log.meta)
    meta["command_calibration"] = {
        k: getattr(cal, k) for k in ("delay_s", "v_scale", "omega_scale", "pairs")
    }
    return Log(meta, {**log.streams, "odometry": odo})
