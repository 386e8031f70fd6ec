"""Delay and scales of commanded velocities, estimated from a log's landmark sightings.

Real logs whose odometry holds velocity *commands* (``[source] odometry_is_commands``,
the "Real robots" chapter) lead and overstate the motion. Two sightings of one static
landmark a short time apart see the robot's own motion, which calibrates the commands
without a reference pose.

- :func:`calibrate_commands`: the fit, :class:`CommandCalibration` its result;
- :func:`apply_command_calibration`: a log with its commands delayed and scaled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..geometry import wrap_angle
from ..logs import Log

__all__ = ["CommandCalibration", "apply_command_calibration", "calibrate_commands"]


@dataclass(frozen=True)
class CommandCalibration:
    """Delay and scale of commanded velocities, estimated from a log.

    The result of :func:`calibrate_commands`; :func:`apply_command_calibration` applies it.
    The ``*_std`` fields are the standard errors of a delete-one-block jackknife over
    :data:`JACKKNIFE_BLOCKS` stretches of the log's time, which keeps the correlation of
    sightings close in time (consecutive pairs share a sighting) out of the figure.
    """

    delay_s: float
    """How long the motion lags the command stamped with it."""
    v_scale: float
    """True speed / commanded speed."""
    omega_scale: float
    """True yaw rate / commanded yaw rate."""
    pairs: int
    """Pairs of consecutive sightings of one landmark the fit used."""
    delay_std_s: float = math.nan
    v_scale_std: float = math.nan
    omega_scale_std: float = math.nan


JACKKNIFE_BLOCKS = 10
"""Stretches of time the jackknife leaves out one at a time."""

DELAY_STEP_S = 0.01
"""Spacing of the delays tried; the best is refined between its neighbours."""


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


class _Pairs:
    """Pairs of sightings of one landmark and the commands integrated between them."""

    def __init__(self, log, max_gap_s: float):
        odo, obs = log.odometry, log.landmark_obs
        if odo is None or obs is None or not len(obs):
            raise ValueError("calibrate_commands needs odometry.csv and landmark_obs.csv")
        self.t_odo = odo["t"].to_numpy(dtype=float)
        step = np.diff(self.t_odo)
        self.cum_v = np.concatenate([[0.0], np.cumsum(odo["v"].to_numpy()[:-1] * step)])
        self.cum_w = np.concatenate([[0.0], np.cumsum(odo["omega"].to_numpy()[:-1] * step)])
        o = obs.sort_values(["landmark_id", "t"], kind="stable")
        t, r = o["t"].to_numpy(dtype=float), o["range"].to_numpy(dtype=float)
        b, lid = o["bearing"].to_numpy(dtype=float), o["landmark_id"].to_numpy()
        gap = np.diff(t)
        i = np.flatnonzero((lid[1:] == lid[:-1]) & (gap > 0) & (gap <= max_gap_s))
        if len(i) < 20:
            raise ValueError(f"only {len(i)} pairs of sightings within {max_gap_s} s: too few")
        j = i + 1
        self.t_i, self.t_j = t[i], t[j]
        self.d_r, self.d_b = r[j] - r[i], wrap_angle(b[j] - b[i])
        self.b_m, self.r_m = 0.5 * (b[i] + b[j]), 0.5 * (r[i] + r[j])

    def __len__(self) -> int:
        return len(self.t_i)

    def fit(self, delay_s: float, keep: np.ndarray) -> tuple[float, float, float]:
        """(clipped bearing score, k_v, k_w) at one delay over the pairs ``keep``."""

        def travel(cum):
            return (np.interp(self.t_j[keep] - delay_s, self.t_odo, cum)
                    - np.interp(self.t_i[keep] - delay_s, self.t_odo, cum))  # fmt: skip

        dV, dW = travel(self.cum_v), travel(self.cum_w)
        b_m, r_m = self.b_m[keep], self.r_m[keep]
        (kv,), _ = _robust_lstsq((-dV * np.cos(b_m) / r_m)[:, None], self.d_r[keep] / r_m)
        (kw,), score = _robust_lstsq(-dW[:, None], self.d_b[keep] - kv * dV * np.sin(b_m) / r_m)
        return score, float(kv), float(kw)

    def best(self, delays_s: np.ndarray, keep: np.ndarray) -> tuple[float, float, float]:
        """(delay, k_v, k_w) with the least score over ``delays_s``; the delay refined by
        the parabola through the best grid point and its two neighbours."""
        scores = np.array([self.fit(d, keep)[0] for d in delays_s])
        m = int(np.argmin(scores))
        delay = float(delays_s[m])
        if 0 < m < len(delays_s) - 1:
            s0, s1, s2 = scores[m - 1 : m + 2]
            curve = s0 - 2.0 * s1 + s2
            if curve > 0.0:
                delay += 0.5 * (s0 - s2) / curve * float(delays_s[m + 1] - delays_s[m])
        _, kv, kw = self.fit(delay, keep)
        return delay, kv, kw


def calibrate_commands(
    log,
    max_gap_s: float = 1.0,
    delays_s: np.ndarray | None = None,
    jackknife: bool = True,
) -> CommandCalibration:
    """Estimate the command delay and scales of a log from its landmark sightings alone.

    A calibration step (no reference pose is used): between two sightings of one
    landmark ``dt <= max_gap_s`` apart, a static landmark at range r and bearing b moves
    in the robot's frame by the robot's own motion,

        dr = -k_v cos(b) dV,        db = -k_w dW + k_v sin(b) / r dV,

    with dV, dW the commanded travel and turn integrated (zero-order hold) over the
    interval shifted by the delay. For each candidate delay the scales follow by robust
    linear least squares (range equation for ``k_v``, then the bearing equation for
    ``k_w``); the delay with the least clipped bearing residual wins, refined between
    its grid neighbours. The uncertainties come from refitting with each of
    :data:`JACKKNIFE_BLOCKS` stretches of time left out, near the best delay
    (``jackknife=False``: not computed, NaN; an estimator that only applies the values
    saves the refits).

    Returns
    -------
    CommandCalibration
    """
    pairs = _Pairs(log, max_gap_s)
    grid = np.arange(0.0, 0.5, DELAY_STEP_S) if delays_s is None else np.asarray(delays_s)
    everything = np.ones(len(pairs), dtype=bool)
    delay, kv, kw = pairs.best(grid, everything)
    if not jackknife:
        return CommandCalibration(delay, kv, kw, len(pairs))
    near = grid[np.abs(grid - delay) <= 5.5 * DELAY_STEP_S]
    if len(near) < 3:
        near = grid
    block = np.minimum(
        (np.argsort(np.argsort(pairs.t_i)) * JACKKNIFE_BLOCKS) // len(pairs), JACKKNIFE_BLOCKS - 1
    )
    left_out = np.array([pairs.best(near, block != g) for g in range(JACKKNIFE_BLOCKS)])
    g = JACKKNIFE_BLOCKS
    std = np.sqrt((g - 1) / g * np.sum((left_out - left_out.mean(axis=0)) ** 2, axis=0))
    return CommandCalibration(delay, kv, kw, len(pairs), *map(float, std))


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
