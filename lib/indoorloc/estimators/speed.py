"""Shaft speed from encoder pulses: the thesis's estimators (Eq. 12-18) and better ones.

The thesis (Sec. 4.4) differentiates counts over a sampling time (the classical method,
Eq. 13) and proposes three laws that adapt the sampling time to the last estimate:
exponential (Eq. 15), linear (Eq. 16) and non-linear (Eq. 17), with the parameters of
Table 1. The literature it cites does better by timing the edges instead of counting
them: the T method (time between two edges), the M/T method (edges counted over the
time between the first and last of them, Ohmae et al. 1982), a least-squares fit over
time stamps (Merry et al., Mechatronics 20, 2010) and a Kalman-filter observer.

Two kinds of input:

* **window methods** (classical and the three laws) latch a pulse counter at instants
  they choose; they get a ``counter(t_nominal_s) -> counts`` callable (the rig's
  :class:`~indoorloc.simulation.motor_rig.DaqCounter`) and divide by the period they
  *meant* to sample at;
* **edge methods** read the captured edge time stamps and counts, and are evaluated at
  the base sampling instants from the edges captured so far.

Every estimator returns ``(t_s, speed_rad_s)``: when each estimate became available and
its value. Speeds are rad/s throughout; :data:`RPM` converts.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from filterpy.common import Q_continuous_white_noise
from filterpy.kalman import KalmanFilter

__all__ = [
    "LAWS",
    "RPM",
    "TABLE1_HIGH",
    "TABLE1_LOW",
    "AdaptiveParams",
    "KalmanSpeedParams",
    "adaptive_speed",
    "classical_speed",
    "kalman_speed",
    "least_squares_speed",
    "mt_speed",
    "relative_error_percent",
    "sampling_time_exponential",
    "sampling_time_linear",
    "sampling_time_nonlinear",
    "t_method_speed",
]

RPM = 2.0 * math.pi / 60.0
"""One rpm in rad/s."""


def relative_error_percent(estimate, reference) -> np.ndarray:
    """Relative speed error, Eq. 18: ``100 (W_hat - W) / W`` (signed, percent)."""
    est = np.asarray(estimate, float)
    ref = np.asarray(reference, float)
    return 100.0 * (est - ref) / ref


# --- the thesis: classical (Eq. 13) and adaptive sampling time (Eq. 15-17) ------------------


def classical_speed(counter, duration_s: float, period_s: float, rad_per_count: float):
    """Classical finite difference, Eq. 13: ``(N_k - N_{k-1}) 2 pi / (R T_s)``.

    The counter is latched every ``period_s`` (as the program believes) from 0 to
    ``duration_s``; the first estimate is at ``period_s``.
    """
    t = np.arange(0.0, duration_s + period_s / 2, period_s)
    n = counter(t)
    return t[1:], np.diff(n) * rad_per_count / period_s


@dataclass(frozen=True)
class AdaptiveParams:
    """One row of thesis Table 1, in the thesis's own numbers, with our reading of units.

    The table gives no unit for ``K_L`` or for the speed ``w`` in Eq. 15-17, only that
    ``w0`` is in rpm. We read (chapter "Speed from encoder pulses" gives the reasons):
    Eq. 15 compares ``w`` and ``w0`` in the same unit; Eq. 16 takes ``w`` in rad/s (in
    rpm it turns the sampling time negative at the rig's own low speed); Eq. 17 is a
    ratio of two speeds, so it needs no unit.
    """

    k_exp_s: float
    """K_EXP of Eq. 15 (s)."""
    k_l_s2_rad: float
    """K_L of Eq. 16: seconds of sampling time per rad/s of speed."""
    k_nl_s: float
    """K_NL of Eq. 17 (s)."""
    ts0_s: float
    """Initial sampling time T_s0 (s)."""
    w0_rpm: float
    """w0, "average max speed" (rpm)."""

    @property
    def w0_rad_s(self) -> float:
        return self.w0_rpm * RPM


TABLE1_LOW = AdaptiveParams(0.0024, 1.27e-6, 0.001, 0.001, 1620.0)
"""Table 1, low speed (3 V)."""
TABLE1_HIGH = AdaptiveParams(0.003, 1.65e-8, 0.0009, 0.001, 2866.0)
"""Table 1, high speed (5 V)."""


def sampling_time_exponential(w_rad_s, p: AdaptiveParams, mixed_units: bool = False):
    """Eq. 15: ``T_N = K_EXP exp(-w / w0)``.

    ``mixed_units=True`` divides the speed in rad/s by the printed w0 in rpm (what a
    program gets if it types Table 1's w0 next to Eq. 13's rad/s).
    """
    w0 = p.w0_rpm if mixed_units else p.w0_rad_s
    return p.k_exp_s * np.exp(-np.abs(np.asarray(w_rad_s, float)) / w0)


def sampling_time_linear(w_rad_s, p: AdaptiveParams, speed_in_rpm: bool = False):
    """Eq. 16: ``T_N = T_s0 - K_L w`` (w in rad/s, or in rpm with ``speed_in_rpm``)."""
    w = np.abs(np.asarray(w_rad_s, float))
    return p.ts0_s - p.k_l_s2_rad * (w / RPM if speed_in_rpm else w)


def sampling_time_nonlinear(w_rad_s, w_before_rad_s, p: AdaptiveParams):
    """Eq. 17: ``T_N = K_NL w_{n-1} / w``.

    ``w`` is the last estimate and ``w_{n-1}`` the one before it: the window shrinks
    while the speed rises and stretches while it falls; at a steady speed it is K_NL.
    Before two non-zero estimates exist the law falls back to T_s0.
    """
    w = np.abs(np.asarray(w_rad_s, float))
    wb = np.abs(np.asarray(w_before_rad_s, float))
    ok = (w > 0) & (wb > 0)
    return np.where(ok, p.k_nl_s * wb / np.where(ok, w, 1.0), p.ts0_s)


LAWS: dict[str, Callable] = {
    "exponential": lambda w, wb, p: sampling_time_exponential(w, p),
    "linear": lambda w, wb, p: sampling_time_linear(w, p),
    "nonlinear": sampling_time_nonlinear,
}
"""Eq. 15-17 as ``law(last_estimate, estimate_before, params) -> T_N`` (our reading)."""


def adaptive_speed(
    law,
    counter,
    duration_s: float,
    rad_per_count: float,
    params: AdaptiveParams,
    t_min_s: float = 1e-4,
    t_max_s: float = 10e-3,
):
    """Counts over an adaptive sampling time (Eq. 13 with T_N from Eq. 15, 16 or 17).

    Each step sets ``T_N`` from the previous estimates, latches the counter ``T_N``
    after the last latch and divides the count difference by ``T_N``. ``T_N`` is
    clipped to ``[t_min_s, t_max_s]`` (a law that returns zero or less has no meaning).

    Parameters
    ----------
    law : str or callable
        A key of :data:`LAWS` or ``law(w_last, w_before, params) -> T_N``.

    Returns
    -------
    t_s, speed_rad_s, sampling_time_s : arrays (K,)
    """
    f = LAWS[law] if isinstance(law, str) else law
    t, c_last = 0.0, int(counter(np.zeros(1))[0])
    w_last = w_before = 0.0
    ts, ws, tn = [], [], []
    while True:
        period = float(np.clip(f(w_last, w_before, params), t_min_s, t_max_s))
        if t + period > duration_s:
            break
        t += period
        c = int(counter(np.array([t]))[0])
        w = (c - c_last) * rad_per_count / period
        ts.append(t)
        ws.append(w)
        tn.append(period)
        c_last, w_before, w_last = c, w_last, w
    return np.array(ts), np.array(ws), np.array(tn)


# --- edge methods --------------------------------------------------------------------------


def _latest_edge(edge_times_s, t_eval_s) -> np.ndarray:
    """Index of the last edge captured at or before each evaluation time (-1: none)."""
    return np.searchsorted(edge_times_s, t_eval_s, side="right") - 1


def t_method_speed(edge_times_s, edge_counts, t_eval_s, rad_per_count: float) -> np.ndarray:
    """T method: one count pitch over the time between the last two edges.

    Resolution is the capture clock over one edge period; each edge's position error
    enters in full. NaN until two edges exist.
    """
    te, ce = np.asarray(edge_times_s), np.asarray(edge_counts)
    m = _latest_edge(te, t_eval_s)
    ok = m >= 1
    out = np.full(np.shape(t_eval_s), np.nan)
    mm = m[ok]
    out[ok] = (ce[mm] - ce[mm - 1]) * rad_per_count / (te[mm] - te[mm - 1])
    return out


def mt_speed(edge_times_s, edge_counts, t_eval_s, rad_per_count: float) -> np.ndarray:
    """M/T method: counts between the last edges before two sampling instants, over the
    time between those edges. Without a new edge in a period the estimate is held."""
    te, ce = np.asarray(edge_times_s), np.asarray(edge_counts)
    m = _latest_edge(te, t_eval_s)
    out = np.full(np.shape(t_eval_s), np.nan)
    prev = m[:-1]
    cur = m[1:]
    ok = (prev >= 0) & (cur > prev)
    k = np.flatnonzero(ok) + 1
    out[k] = (ce[m[k]] - ce[m[k - 1]]) * rad_per_count / (te[m[k]] - te[m[k - 1]])
    # hold the last value through periods without an edge
    idx = np.where(np.isfinite(out), np.arange(out.size), -1)
    idx = np.maximum.accumulate(idx)
    return np.where(idx >= 0, out[np.maximum(idx, 0)], np.nan)


def least_squares_speed(
    edge_times_s,
    edge_counts,
    t_eval_s,
    rad_per_count: float,
    n_edges: int,
    order: int = 1,
) -> np.ndarray:
    """Least-squares polynomial through the last ``n_edges`` time stamps (Merry et al.).

    Fits ``counts(t)`` with a polynomial of ``order`` over the window of edges and
    returns its slope at the newest edge. Over exactly one revolution of edges a line
    averages the disc's line errors and most of its eccentricity away; the price is a
    delay of about half the window (order 1). NaN until the window is full.
    """
    if order not in (1, 2, 3):
        raise ValueError(f"order must be 1, 2 or 3, got {order}")
    if n_edges < order + 2:
        raise ValueError(f"n_edges must be at least order + 2 = {order + 2}, got {n_edges}")
    te, ce = np.asarray(edge_times_s, float), np.asarray(edge_counts, float)
    m = _latest_edge(te, t_eval_s)
    out = np.full(np.shape(t_eval_s), np.nan)
    ok = m >= n_edges - 1
    mm = m[ok]
    if mm.size == 0:
        return out
    idx = mm[:, None] - np.arange(n_edges)[None, :]
    span = te[mm] - te[mm - n_edges + 1]
    # time relative to the newest edge, scaled by the span (conditioning)
    x = (te[idx] - te[mm][:, None]) / span[:, None]
    y = ce[idx] - ce[mm][:, None]
    v = x[:, :, None] ** np.arange(order + 1)[None, None, :]
    coef = np.linalg.solve(
        np.einsum("kni,knj->kij", v, v), np.einsum("kni,kn->ki", v, y)[..., None]
    )[..., 0]
    out[ok] = coef[:, 1] * rad_per_count / span
    return out


@dataclass(frozen=True)
class KalmanSpeedParams:
    """Kalman-filter speed observer on edge time stamps (constant-velocity model)."""

    accel_psd_rad2_s3: float = 200.0
    """Spectral density q of the white angular acceleration driving the model: sets the
    bandwidth, hence the trade of noise against delay (chapter's figure)."""
    edge_noise_counts: float = 0.02
    """Std of an edge's angle as a measurement, in count pitches: the line error
    (0.01) plus margin for eccentricity, which is not white."""
    initial_speed_std_rad_s: float = 500.0
    """Prior std of the speed at switch-on (the motor may be anywhere below 5000 rpm)."""


def kalman_speed(
    edge_times_s,
    edge_counts,
    t_eval_s,
    rad_per_count: float,
    capture_clock_hz: float,
    params: KalmanSpeedParams | None = None,
) -> np.ndarray:
    """Kalman-filter observer of angle and speed, updated with the newest edge.

    At each evaluation time the filter predicts to the newest captured edge, updates
    with its angle (count times pitch; noise: the edge error and the time stamp's
    rounding, ``w dt / sqrt(12)``) and reports the speed. Built on filterpy's
    ``KalmanFilter`` with ``Q_continuous_white_noise``.
    """
    p = params or KalmanSpeedParams()
    te, ce = np.asarray(edge_times_s, float), np.asarray(edge_counts)
    m = _latest_edge(te, t_eval_s)
    out = np.full(np.shape(t_eval_s), np.nan)
    kf = KalmanFilter(dim_x=2, dim_z=1)
    kf.H = np.array([[1.0, 0.0]])
    r_edge = (p.edge_noise_counts * rad_per_count) ** 2
    started, t_state, last = False, 0.0, -1
    for k, mk in enumerate(m):
        if mk > last >= -1 and mk >= 0:
            if not started:
                kf.x = np.array([[ce[mk] * rad_per_count], [0.0]])
                kf.P = np.diag([rad_per_count**2, p.initial_speed_std_rad_s**2])
                started, t_state = True, te[mk]
            else:
                dt = te[mk] - t_state
                kf.F = np.array([[1.0, dt], [0.0, 1.0]])
                kf.Q = Q_continuous_white_noise(2, dt, p.accel_psd_rad2_s3)
                kf.predict()
                w = float(kf.x[1, 0])
                kf.update(ce[mk] * rad_per_count, R=r_edge + (w / capture_clock_hz) ** 2 / 12)
                t_state = te[mk]
            last = mk
        if started:
            out[k] = kf.x[1, 0]
    return out
