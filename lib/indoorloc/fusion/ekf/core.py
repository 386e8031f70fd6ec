"""The EKF itself: prediction, the zero-rate update, beacon and landmark updates.

The filter of :mod:`indoorloc.fusion.ekf` (its docstring gives the model). One class:
configuration switches on its state blocks (:mod:`~indoorloc.fusion.ekf.options`); the
registered methods are presets of it (:mod:`~indoorloc.fusion.ekf.presets`).

Three ways to run the same equations, by configuration:

* no state blocks: plain floats on the ten distinct entries of P (the hot path of
  prediction and zero-rate update; numpy's per-call overhead, ~1 us, would cost more
  than the whole 4x4 arithmetic);
* state blocks: a state vector and P as arrays, the mean, Jacobian and noise of each
  step in floats written into preallocated arrays (F = I but for a few entries), and
  two matrix products for F P F^T;
* ``dense=True``: the reference, through ``filterpy.kalman.ExtendedKalmanFilter`` with
  the model functions of :mod:`~indoorloc.fusion.ekf.models` (:func:`unicycle_step`,
  :func:`process_noise`). The tests check that all three agree; the speed benchmark
  compares the fast paths with it.
"""

from __future__ import annotations

import bisect
import math
import warnings
from collections import deque
from dataclasses import replace

import numpy as np
import pandas as pd
from filterpy.kalman import ExtendedKalmanFilter
from scipy.stats import chi2

from ...geometry import wrap_angle
from ...logs.sensors import sensor_mount, sensor_param
from ..base import MOTION, Estimator
from ..motion_input import MotionInput
from ..noise import beacon_variances, landmark_variances, resolve
from ..odometry import Calibration
from ..params import keep_given
from .models import (
    _landmark_map,
    _wrap,
    beacon_model,
    landmark_model,
    process_noise,
    sensor_xy,
    unicycle_step,
)
from .options import EKFParams, make_blocks

__all__ = [
    "EKF",
]


def _calibration(meta: dict, robot) -> dict:
    """The log's ``[calibration]`` table (thesis Sec. 4.2-4.3, UMBmark) with defaults.

    Wheel travel scales by c_left / c_right, the wheelbase by epsilon (Eq. 8), in the
    motion input; the gyro is divided by its scale, so the bias state starts from
    bias / scale (Eq. 10). ``table`` is the :class:`~indoorloc.fusion.odometry.Calibration`
    the motion input reads.
    """
    cal = Calibration.from_meta(meta)
    return {
        "table": cal,
        "c_left": cal.c_left,
        "c_right": cal.c_right,
        "epsilon": cal.epsilon,
        "wheelbase_m": robot.wheelbase_m * cal.epsilon,
        "gyro_scale": cal.gyro_scale,
        "gyro_bias_rad_s": cal.gyro_bias_rad_s / cal.gyro_scale,
    }


def motion_input(est, params: EKFParams) -> MotionInput:
    """The motion input of a filter ``est`` (robot, calibration, streams) at ``params``."""
    return MotionInput(
        est.robot,
        est.calibration["table"],
        est.streams_available,
        params.wheel_timeout_s,
        params.stationary_speed_m_s,
    )


_UPPER = np.array([0, 1, 2, 3, 5, 6, 7, 10, 11, 15])
"""Flat indices of a 4x4 matrix's upper triangle, row by row (the order of EKF._p)."""
_FULL_FROM_UPPER = np.array([[0, 1, 2, 3], [1, 4, 5, 6], [2, 5, 7, 8], [3, 6, 8, 9]])
"""Where each entry of the full 4x4 P sits in EKF._p."""


def _inv_small(S: np.ndarray) -> np.ndarray:
    """Inverse of a 2x2 or 3x3 innovation covariance by cofactors (numpy's LAPACK call
    costs ten times more at this size); larger ones go to numpy."""
    n = len(S)
    if n == 2:
        (a, b), (c, d) = S.tolist()
        det = a * d - b * c
        return np.array([[d, -b], [-c, a]]) / det
    if n == 3:
        (a, b, c), (d, e, f), (g, h, i) = S.tolist()
        A, B, C = e * i - f * h, f * g - d * i, d * h - e * g
        det = a * A + b * B + c * C
        return (
            np.array(
                [
                    [A, c * h - b * i, b * f - c * e],
                    [B, a * i - c * g, c * d - a * f],
                    [C, b * g - a * h, a * e - b * d],
                ]
            )
            / det
        )
    return np.linalg.inv(S)


def _diag3(a: float, b: float, c: float) -> np.ndarray:
    return np.array([[a, 0.0, 0.0], [0.0, b, 0.0], [0.0, 0.0, c]])


def _chi2_gates(prob: float) -> dict[int, float]:
    return {k: float(chi2.ppf(prob, k)) for k in (1, 2, 3)}


def _pad(H: np.ndarray, n: int) -> np.ndarray:
    """H with zero columns for the trailing states it leaves out, to ``n`` columns."""
    if H.shape[1] == n:
        return H
    Hn = np.zeros((len(H), n))
    Hn[:, : H.shape[1]] = H
    return Hn


def _heading_step(b: float, s: float, dt: float, w: float, gyro: bool):
    """Heading increment over ``dt`` and its derivatives by the bias and the scale error:
    ``(w - b) / (1 + s) dt`` from the gyro's raw rate ``w`` (Eq. 10), ``w dt`` from the
    wheels'. Floats (:func:`unicycle_step` is the array form)."""
    if not gyro:
        return w * dt, 0.0, 0.0
    k = 1.0 / (1.0 + s)
    rate = (w - b) * k
    return rate * dt, -dt * k, -rate * dt * k


def _pose_noise(p: EKFParams, dt: float, dP: float, c: float, s: float, q_th: float):
    """Q's pose block (q00, q01, q02, q11, q12, q22) for travel ``dP`` along the mid-point
    heading (cos ``c``, sin ``s``): along/cross-track travel noise rotated to the room
    frame, heading noise ``q_th`` entering x, y through the mid-point heading
    (dx/dth = -dy/2, dy/dth = dx/2). Floats (:func:`process_noise` is the array form)."""
    qa = p.travel_var_m2_per_m * abs(dP) + (p.travel_var_m2_per_s * dt if dP else 0.0)
    ql = p.lateral_var_m2_per_m * abs(dP)
    hx, hy = -0.5 * dP * s, 0.5 * dP * c
    return (
        qa * c * c + ql * s * s + q_th * hx * hx,
        (qa - ql) * c * s + q_th * hx * hy,
        q_th * hx,
        qa * s * s + ql * c * c + q_th * hy * hy,
        q_th * hy,
        q_th,
    )


class _StatePassingEKF(ExtendedKalmanFilter):
    """filterpy's EKF with a non-linear mean: ``predict(u)`` sets x to ``u`` = f(x)."""

    def predict_x(self, u=0):
        self.x = u


class EKF(Estimator):
    """Extended Kalman filter on (x, y, theta, gyro bias) and the state blocks configured.

    See :mod:`indoorloc.fusion.ekf` for the model. Without blocks the filter runs on
    plain floats (the fast path); with blocks on a state vector and arrays; with
    ``dense=True`` through ``filterpy.kalman.ExtendedKalmanFilter`` (the same equations:
    the tests check that the three agree, and the speed benchmark compares them).

    Parameters
    ----------
    robot, meta
        As for every :class:`~indoorloc.fusion.base.Estimator`; sensor mounts from meta.
    params : EKFParams
        Noise and gating settings.
    landmarks : mapping id -> (x_m, y_m), or a DataFrame with landmark_id, x, y
        The map for ``landmark_obs`` messages (``landmarks.csv``).
    blocks : sequence of block names or block settings
        State blocks to carry (:mod:`~indoorloc.fusion.ekf.options`): ``"gyro_scale"``,
        ``"odometry_scales"``, ``"beacon_error"``, or their settings
        (:class:`GyroScaleParams`, ...).
    dense : bool
        Run through filterpy (the reference), with or without blocks.
    """

    n_state = 4
    requires_streams = (MOTION,)
    uses_landmark_map = True
    """:func:`~indoorloc.fusion.base.make` passes a log's landmarks.csv as ``landmarks``."""
    stream_order = ("odometry", "wheels", "gyro", "beacon", "landmark_obs")
    """At one instant: the wheels close their interval before the gyro sample opens the next."""

    def __init__(
        self,
        robot=None,
        meta=None,
        params: EKFParams | None = None,
        landmarks=None,
        *,
        blocks=(),
        dense: bool = False,
    ):
        super().__init__(robot, meta)
        p = params or EKFParams()
        if (self.meta.get("source") or {}).get("odometry_is_commands"):
            # commanded velocities, not wheel measurements: the looser motion noise
            p = keep_given(
                p,
                replace(
                    p,
                    travel_var_m2_per_m=p.command_travel_var_m2_per_m,
                    lateral_var_m2_per_m=p.command_lateral_var_m2_per_m,
                    wheel_heading_var_rad2_per_m=p.command_heading_var_rad2_per_m,
                    wheel_heading_var_rad2_per_rad=p.command_heading_var_rad2_per_rad,
                ),
            )
        self.params = resolve(self.meta, p)  # the log's stated noise wins, --param over it
        self.landmarks = _landmark_map(landmarks)
        self.beacon_mount = sensor_mount(self.meta, "beacon")
        self.calibration = _calibration(self.meta, self.robot)
        lat = self.params.beacon_latency_s
        self.beacon_latency_s = (
            sensor_param(self.meta, "beacon", "latency_s", 0.0) if lat is None else lat
        )
        self.landmark_mount = sensor_mount(self.meta, "landmark_obs")
        self._gates = _chi2_gates(self.params.gate_prob)
        self.nis_log: list[tuple[float, str, float, int, bool]] = []
        """(t_s, stream, NIS, dof, accepted) of every gated update."""
        self.flips = 0
        self.resets = 0
        self.blocks = make_blocks(blocks)
        self.dense = bool(dense or self.blocks)
        """Whether the state is a vector (``kf.x``, ``kf.P``), not the plain floats."""
        self.filterpy = bool(dense)
        """Whether the linear algebra runs through filterpy (the reference)."""
        self.n_state = 4
        for b in self.blocks:
            b.index, self.n_state = self.n_state, self.n_state + b.size
        self._block = {b.name: b for b in self.blocks}
        self._scale = self._block.get("gyro_scale")
        if self.dense:
            self.kf = _StatePassingEKF(self.n_state, 1)
            self.kf.x = np.zeros(self.n_state)

    # --- lifecycle ---------------------------------------------------------------------
    def start(self, t_s: float, pose0, cov0=None) -> None:
        p = self.params
        x, y, th = (float(v) for v in pose0)
        x0 = [x, y, _wrap(th), self.calibration["gyro_bias_rad_s"]]
        P = np.diag(
            [
                p.initial_xy_std_m**2,
                p.initial_xy_std_m**2,
                p.initial_theta_std_rad**2,
                p.initial_bias_std_rad_s**2,
            ]
        )
        if cov0 is not None:
            P[:3, :3] = np.asarray(cov0, dtype=float)
        self._start_state(x0, P)
        self.t_s = float(t_s)
        self._t_pred = float(t_s)
        self.motion = motion_input(self, p)
        self.motion.reset(self.t_s)
        self._w_gyro: float | None = None
        self._t_gyro = -math.inf
        self._rejects = 0
        self._travel_m = 0.0  # wheels' mean absolute travel since start (min_fix_travel_m)
        self._travel_at_fix: float | None = None
        self.fixes_skipped = 0
        self.fixes_stale = 0
        # dead-reckoned track (t, x, y, theta) for delayed fixes; kept only with a latency
        self._odo = [float(t_s), x, y, _wrap(th)]
        self._track: deque | None = (
            deque([tuple(self._odo)], maxlen=512) if self.beacon_latency_s > 0 else None
        )
        self.nis_log.clear()
        self.flips = self.resets = 0
        n = self.n_state  # the arrays of the dense path's steps, reused (F = I + a few entries)
        self._I, self._F, self._A = np.eye(n), np.eye(n), np.empty((n, n))
        self._Q, self._g = np.zeros((n, n)), np.zeros(n)
        self._g[2] = 1.0  # d theta / d(heading increment)

    @property
    def pose(self) -> np.ndarray:
        return np.array(self._x[:3])

    @property
    def state(self) -> np.ndarray:
        return np.array(self._x)

    @property
    def gyro_bias_rad_s(self) -> float:
        return self._x[3]

    @property
    def P(self) -> np.ndarray:
        """Full state covariance (n_state, n_state)."""
        if self.dense:
            return self.kf.P.copy()
        return np.array(self._p)[_FULL_FROM_UPPER]

    @property
    def cov(self) -> np.ndarray:
        return self.P[:3, :3]

    def estimate_row(self) -> tuple[float, ...]:
        x = self._x
        if self.dense:
            (a, b, c), (_, d, e), (_, _, f) = self.kf.P[:3, :3].tolist()
            return (x[0], x[1], x[2], a, b, c, d, e, f)
        p = self._p
        return (x[0], x[1], x[2], p[0], p[1], p[2], p[4], p[5], p[7])

    def _start_state(self, x4, P4) -> None:
        """The start state: pose and bias ``x4``, their covariance ``P4`` (4, 4), and each
        block's prior (no correlation between blocks at the start)."""
        if not self.dense:
            self._x = list(x4)
            self._set_P(P4)
            return
        x, P = np.zeros(self.n_state), np.zeros((self.n_state, self.n_state))
        x[:4], P[:4, :4] = x4, 0.5 * (P4 + P4.T)
        for b in self.blocks:
            b.prior(self, x, P)
        self.kf.x, self.kf.P = x, P
        self._x = list(x4)

    def _set_pose_state(self, x4, P) -> None:
        """Replace pose and bias by ``x4`` and the covariance by ``P`` (a reset)."""
        if self.dense:
            self.kf.x[:4] = x4
        self._x = list(x4)
        self._set_P(P)

    def _set_P(self, P: np.ndarray) -> None:
        if self.dense:  # the leading block of the state's covariance
            full = np.array(self.kf.P, dtype=float)
            full[: len(P), : len(P)] = P
            self.kf.P = 0.5 * (full + full.T)
            return
        # the upper triangle of (P + P^T) / 2: symmetric by construction
        self._p = tuple((0.5 * (P + P.T)).ravel()[_UPPER].tolist())

    def _theta_var(self) -> float:
        return float(self.kf.P[2, 2]) if self.dense else self._p[7]

    def _block_state(self, name: str, k: int, default):
        b = self._block.get(name)
        return default if b is None else self.kf.x[b.index + k]

    @property
    def gyro_scale(self) -> float:
        """Gyro scale error ``s`` of Eq. 10 (0 without the ``gyro_scale`` block)."""
        return float(self._block_state("gyro_scale", 0, 0.0))

    @property
    def odometry_scales(self) -> tuple[float, float]:
        """(speed scale, yaw-rate scale) of the ``odometry_scales`` block (1 without it)."""
        return float(self._block_state("odometry_scales", 0, 1.0)), float(
            self._block_state("odometry_scales", 1, 1.0)
        )

    @property
    def range_scale(self) -> float:
        """The landmark sensor's range scale (1 without the ``odometry_scales`` block)."""
        return float(self._block_state("odometry_scales", 2, 1.0))

    @property
    def beacon_errors(self) -> np.ndarray:
        """Beacon errors (ex_m, ey_m, etheta_rad, ox_m, oy_m, otheta_rad) of the
        ``beacon_error`` block."""
        i = self._block["beacon_error"].index
        return self.kf.x[i : i + 6].copy()

    # --- motion ------------------------------------------------------------------------
    def on_odometry(self, t_s: float, d: dict):
        if self.motion.odometry(t_s, d) is None:
            return False
        self._advance(t_s)

    def on_wheels(self, t_s: float, d: dict):
        # the counts are the travel of the interval just ended: the step to t_s closes it
        if self.motion.wheels(t_s, d) is None:
            return False  # the first count is only a reference
        self._advance(t_s)

    def on_gyro(self, t_s: float, d: dict):
        self._advance(t_s)
        w = float(d["omega_z"]) / self.calibration["gyro_scale"]
        self._w_gyro, self._t_gyro = w, t_s
        m = self.motion
        if m.still and t_s <= m.hold_until_s:  # m.is_still(t_s), inline on the hot path
            self._zero_rate_update(t_s, w)

    def _advance(self, t_s: float) -> None:
        """Predict from the last prediction time to ``t_s`` with the held inputs."""
        step = self.motion.step(t_s)
        if step is None:
            return
        self._t_pred = t_s
        dt, dP, w_wheels, travel_m, still = step
        p = self.params
        self._travel_m += travel_m
        if still:  # no wheel motion: no turn (the zero-rate update's premise)
            gyro, w, q_th = False, 0.0, 0.0
        elif self._w_gyro is not None and t_s - self._t_gyro <= p.gyro_timeout_s:
            gyro, w = True, self._w_gyro
            q_th = (p.gyro_rate_var_rad2_s + p.gyro_scale_var_per_rad * abs(w - self._x[3])) * dt
        else:
            gyro, w = False, w_wheels
            q_th = (
                p.wheel_heading_var_rad2_per_m * abs(dP)
                + (p.wheel_heading_var_rad2_per_rad * abs(w * dt))
                + p.wheel_heading_var_rad2_per_s * dt
            )
        if self._track is not None:
            dth = (w - self._x[3]) * dt if gyro else w * dt
            _, ox, oy, oth = self._odo
            m = oth + 0.5 * dth
            self._odo = [t_s, ox + dP * math.cos(m), oy + dP * math.sin(m), oth + dth]
            self._track.append(tuple(self._odo))
        self._predict(dt, dP, w, gyro, q_th)

    def _predict(self, dt: float, dP: float, w: float, gyro: bool, q_th: float) -> None:
        """P <- F P F^T + Q for the mid-point unicycle step, on P's ten distinct entries.

        Heading increment ``(w - b) dt`` when ``gyro`` (``w`` the raw gyro rate), else
        ``w dt`` (the wheels' yaw rate); ``q_th`` is its variance.
        """
        if self.dense:
            if self.filterpy:
                return self._predict_filterpy(dt, dP, w, gyro, q_th)
            return self._predict_dense(dt, dP, w, gyro, q_th)
        p = self.params
        x, y, th, b = self._x
        dth, f23, _ = _heading_step(b, 0.0, dt, w, gyro)  # f23 = d(dth)/d(bias)
        m = th + 0.5 * dth
        c, s = math.cos(m), math.sin(m)
        dx, dy = dP * c, dP * s
        self._x = [x + dx, y + dy, _wrap(th + dth), b]
        # F = I + E; E[0,2] = -dy, E[1,2] = dx, E[0,3] = -dy/2 f23, E[1,3] = dx/2 f23, E[2,3] = f23
        f02, f12 = -dy, dx
        f03, f13 = 0.5 * f02 * f23, 0.5 * f12 * f23
        p00, p01, p02, p03, p11, p12, p13, p22, p23, p33 = self._p
        # A = F P (rows)
        a00 = p00 + f02 * p02 + f03 * p03
        a01 = p01 + f02 * p12 + f03 * p13
        a02 = p02 + f02 * p22 + f03 * p23
        a03 = p03 + f02 * p23 + f03 * p33
        a11 = p11 + f12 * p12 + f13 * p13
        a12 = p12 + f12 * p22 + f13 * p23
        a13 = p13 + f12 * p23 + f13 * p33
        a22 = p22 + f23 * p23
        a23 = p23 + f23 * p33
        # N = A F^T (upper triangle); row 3 of A is row 3 of P
        n00 = a00 + f02 * a02 + f03 * a03
        n01 = a01 + f12 * a02 + f13 * a03
        n02 = a02 + f23 * a03
        n11 = a11 + f12 * a12 + f13 * a13
        n12 = a12 + f23 * a13
        n22 = a22 + f23 * a23
        n03, n13, n23 = a03, a13, a23
        q00, q01, q02, q11, q12, q22 = _pose_noise(p, dt, dP, c, s, q_th)
        self._p = (
            n00 + q00, n01 + q01, n02 + q02, n03, n11 + q11, n12 + q12, n13, n22 + q22, n23,
            p33 + p.bias_rw_var_rad2_s3 * dt,
        )  # fmt: skip

    def _predict_dense(self, dt: float, dP: float, w: float, gyro: bool, q_th: float) -> None:
        """:meth:`_predict` on the state vector and arrays: the blocks' inputs, the
        kinematic states' mean, Jacobian and noise in floats (those of
        :func:`unicycle_step` and :func:`process_noise`, with the gyro scale as the fifth
        state when carried) written into the reused F and Q, each block's dynamics, then
        P <- F P F^T + Q (two products: numpy's per-call cost, not the arithmetic,
        dominates at this size)."""
        kf, blocks = self.kf, self.blocks
        x = kf.x
        dP_in, w_in = dP, w
        for b in blocks:
            dP_in, w_in = b.motion(x, dP_in, w_in, gyro)
        dP_in, w_in = float(dP_in), float(w_in)
        px, py, th, bias = self._x
        scale = self._scale
        sc = float(x[4]) if scale else 0.0
        dth, f_b, f_s = _heading_step(bias, sc, dt, w_in, gyro)
        m = th + 0.5 * dth
        c, s = math.cos(m), math.sin(m)
        dx, dy = dP_in * c, dP_in * s
        gx, gy = -0.5 * dy, 0.5 * dx  # d(x, y) / d(heading increment)
        F, Q, g = self._F, self._Q, self._g
        np.copyto(F, self._I)
        Q.fill(0.0)
        x_new = x.copy()
        x_new[0], x_new[1], x_new[2] = px + dx, py + dy, _wrap(th + dth)
        F[0, 2], F[1, 2] = -dy, dx
        F[0, 3], F[1, 3], F[2, 3] = gx * f_b, gy * f_b, f_b
        if scale:  # Eq. 11: a Gauss-Markov scale error
            phi = math.exp(-dt / scale.params.time_constant_s)
            F[0, 4], F[1, 4], F[2, 4], F[4, 4] = gx * f_s, gy * f_s, f_s, phi
            x_new[4] = phi * sc
        q00, q01, q02, q11, q12, q22 = _pose_noise(self.params, dt, dP_in, c, s, q_th)
        Q[0, 0], Q[1, 1], Q[2, 2] = q00, q11, q22
        Q[0, 1] = Q[1, 0] = q01
        Q[0, 2] = Q[2, 0] = q02
        Q[1, 2] = Q[2, 1] = q12
        Q[3, 3] = self.params.bias_rw_var_rad2_s3 * dt
        g[0], g[1] = gx, gy
        for b in blocks:
            b.predict(x, x_new, F, Q, dt, dP, w, gyro, g)
        P = np.dot(np.dot(F, kf.P, out=self._A), F.T)
        P += Q
        kf.x, kf.P, kf.F = x_new, P, F
        self._x = x_new[:4].tolist()

    def _predict_filterpy(self, dt: float, dP: float, w: float, gyro: bool, q_th: float) -> None:
        """:meth:`_predict` through filterpy: :func:`unicycle_step` (with the gyro scale
        as its fifth state when carried), :func:`process_noise`, each block's dynamics."""
        x, n = self.kf.x, self.n_state
        dP_in, w_in = dP, w
        for b in self.blocks:
            dP_in, w_in = b.motion(x, dP_in, w_in, gyro)
        scale = self._block.get("gyro_scale")
        nk = 5 if scale else 4  # the kinematic states
        tau = scale.params.time_constant_s if scale else None
        xk, Fk, gk = unicycle_step(x[:nk], dt, dP_in, w_in, gyro, tau)
        F, g_th, x_new = np.eye(n), np.zeros(n), x.copy()
        F[:nk, :nk], g_th[:nk], x_new[:nk] = Fk, gk, xk
        Q = process_noise(self.params, x, x_new, dt, dP_in, q_th, g_th)
        for b in self.blocks:
            b.predict(x, x_new, F, Q, dt, dP, w, gyro, g_th)
        self.kf.F, self.kf.Q = F, Q
        self.kf.predict(u=x_new)
        self._x = self.kf.x[:4].tolist()

    def _zero_rate_update(self, t_s: float, w_rad_s: float) -> None:
        """At standstill the gyro reads its bias: z = w, h(x) = b, H = e_3 (scalar update).

        For a scalar measurement with the optimal gain the Joseph form reduces exactly to
        P - c c^T / S (c = P e_3); that form is symmetric by construction.
        """
        if self.dense:
            H = np.zeros((1, 4))
            H[0, 3] = 1.0
            R = np.array([[self.params.gyro_sample_std_rad_s**2]])
            self._update(t_s, "gyro", np.array([w_rad_s - self.kf.x[3]]), H, R)
            return
        r = self.params.gyro_sample_std_rad_s**2
        p00, p01, p02, p03, p11, p12, p13, p22, p23, p33 = self._p
        S = p33 + r
        y = w_rad_s - self._x[3]
        nis = y * y / S
        ok = nis <= self._gates[1]
        self.nis_log.append((t_s, "gyro", nis, 1, ok))
        if not ok:
            return
        g = y / S
        x = self._x
        self._x = [x[0] + p03 * g, x[1] + p13 * g, _wrap(x[2] + p23 * g), x[3] + p33 * g]
        k = 1.0 / S
        self._p = (
            p00 - p03 * p03 * k, p01 - p03 * p13 * k, p02 - p03 * p23 * k, p03 - p03 * p33 * k,
            p11 - p13 * p13 * k, p12 - p13 * p23 * k, p13 - p13 * p33 * k,
            p22 - p23 * p23 * k, p23 - p23 * p33 * k, p33 - p33 * p33 * k,
        )  # fmt: skip

    # --- absolute updates ----------------------------------------------------------------
    def _fix_due(self) -> bool:
        """Whether the next beacon fix is applied: not while the motion input is stale
        (:attr:`~indoorloc.fusion.motion_input.MotionInput.stale`, counted in
        :attr:`fixes_stale`), and only as :attr:`EKFParams.min_fix_travel_m` lets it in."""
        if self.motion.stale:
            self.fixes_stale += 1
            return False
        last = self._travel_at_fix
        if last is None or self._rejects or self._travel_m - last >= self.params.min_fix_travel_m:
            return True
        self.fixes_skipped += 1
        return False

    def on_beacon(self, t_s: float, d: dict):
        self._advance(t_s)
        if not self._fix_due():
            return False
        for b in self.blocks:  # before the prediction: a block may rescale its states
            d = b.before_beacon(self, d)
        p = self.params
        (px, py, pth), H = self._beacon_prediction()
        R = self._beacon_R(d, px, py)
        zx, zy, dth = self._delayed_fix_shift(t_s, float(d["x"]), float(d["y"]), pth)
        r_th, ambiguous = self._heading_residual(float(d["theta"]), pth - dth, R[2, 2])
        if ambiguous or not p.use_beacon_heading:
            ok = self._update(t_s, "beacon", np.array([zx - px, zy - py]), H[:2], R[:2, :2])
        else:
            ok = self._update(t_s, "beacon", np.array([zx - px, zy - py, r_th]), H, R)
        return self._fix_outcome(ok, zx, zy, float(d["theta"]), R)

    def _beacon_R(self, d: dict, px: float, py: float) -> np.ndarray:
        """R (3, 3) of a beacon fix (:func:`indoorloc.fusion.noise.beacon_variances`: the
        log's ``var_*`` columns, else :class:`BeaconNoise` at the predicted sensor position
        (px, py); times ``fix_var_factor``)."""
        p = self.params
        return _diag3(*beacon_variances(p.beacon, px, py, d, p.fix_var_factor))

    def _landmark_R(self, range_m: float) -> np.ndarray:
        """R (2, 2) of a landmark's range and bearing
        (:func:`indoorloc.fusion.noise.landmark_variances`), times ``fix_var_factor``."""
        p = self.params
        return np.diag(landmark_variances(p, range_m, p.fix_var_factor))

    def _landmark_seen(self, t_s: float, d: dict):
        """The mapped position of the landmark a sighting names, advanced to ``t_s``;
        None (with a warning) when the map lacks it, while the motion input is stale,
        or when the sensor sits on it, where its bearing is undefined."""
        lm = self.landmarks.get(int(d["landmark_id"]))
        if lm is None:
            warnings.warn(
                f"{self.name}: landmark {int(d['landmark_id'])} at t={t_s!r} is not in the map",
                RuntimeWarning,
                stacklevel=4,
            )
            return None
        self._advance(t_s)
        if self.motion.stale:
            self.fixes_stale += 1
            return None
        sx, sy = sensor_xy(self._x, self.landmark_mount)
        return None if math.hypot(lm[0] - sx, lm[1] - sy) < 1e-3 else lm

    def _fix_outcome(self, ok: bool, zx: float, zy: float, z_th: float, R) -> bool:
        """Book-keeping after a beacon update: the run of gated-out fixes (a reset to
        the fix after :attr:`EKFParams.reacquire_after`), the travel at the last fix."""
        if ok:
            self._rejects = 0
            self._travel_at_fix = self._travel_m
            return True
        self._rejects += 1
        if self._rejects >= self.params.reacquire_after:
            self._reset_to_fix(zx, zy, z_th, R)
            self._travel_at_fix = self._travel_m
        return False

    def _beacon_prediction(self):
        """Predicted beacon reading (x, y, theta) and H, with the blocks' errors."""
        pred, H = beacon_model(self._x, self.beacon_mount)
        if not self.dense:
            return pred, H
        H = _pad(H, self.n_state)
        for b in self.blocks:
            pred, H = b.beacon(self.kf.x, pred, H)
        return pred, H

    def _delayed_fix_shift(self, t_s: float, zx: float, zy: float, pred_th: float):
        """Carry a fix taken ``beacon_latency_s`` ago forward to ``t_s``.

        The sensor has since moved by what dead reckoning says it moved (the track of
        prediction increments, free of update jumps); that motion, seen from the mounted
        sensor and turned by the predicted heading, is added to the fix. Returns the
        shifted (x, y) and the sensor's turn since the fix (to compare the fix's heading
        with the heading predicted *then*). An approximation to re-running the filter
        from the fix's time, exact for the mean when the increments are.
        """
        if self._track is None:
            return zx, zy, 0.0
        t_m = t_s - self.beacon_latency_s
        tr = self._track
        i = bisect.bisect_left(tr, (t_m,))
        a = tr[max(0, min(i, len(tr) - 1) - 1)] if i else tr[0]
        b = tr[min(i, len(tr) - 1)]
        f = 0.0 if b[0] <= a[0] else min(1.0, max(0.0, (t_m - a[0]) / (b[0] - a[0])))
        then = (a[1] + f * (b[1] - a[1]), a[2] + f * (b[2] - a[2]), a[3] + f * (b[3] - a[3]))
        _, nx, ny, nth = self._odo
        # base motion in the base frame at the fix, then as seen by the mounted sensor
        c, s = math.cos(then[2]), math.sin(then[2])
        bx = c * (nx - then[0]) + s * (ny - then[1])
        by = -s * (nx - then[0]) + c * (ny - then[1])
        dth = nth - then[2]
        mx, my, mt = self.beacon_mount
        cd, sd = math.cos(dth), math.sin(dth)
        sx, sy = bx + cd * mx - sd * my - mx, by + sd * mx + cd * my - my  # in base axes
        cm, sm = math.cos(-mt), math.sin(-mt)
        sx, sy = cm * sx - sm * sy, sm * sx + cm * sy  # in sensor axes
        th_m = pred_th - dth  # sensor heading at the fix
        c, s = math.cos(th_m), math.sin(th_m)
        return zx + c * sx - s * sy, zy + s * sx + c * sy, dth

    def _heading_residual(self, z_th: float, pred_th: float, r_th: float):
        """Residual of the heading hypothesis nearest the prediction, and whether it is ambiguous.

        Candidates: the reading, its reflection about :attr:`EKFParams.flip_axis_rad` and
        (optionally) its half turn. Ambiguous when a second candidate, distinct from the
        first by more than 3 sigma of the sensor, is also inside 3 sigma of the prediction.
        """
        p = self.params
        cands = [z_th, 2.0 * p.flip_axis_rad - z_th]
        if p.flip_half_turn:
            cands.append(z_th + math.pi)
        res = sorted((abs(_wrap(c - pred_th)), i, _wrap(c - pred_th)) for i, c in enumerate(cands))
        s_th = math.sqrt(self._theta_var() + r_th)
        best, second = res[0], res[1]
        distinct = abs(_wrap(cands[best[1]] - cands[second[1]])) > 3.0 * math.sqrt(r_th)
        ambiguous = distinct and second[0] < 3.0 * s_th
        if best[1] != 0 and not ambiguous:
            self.flips += 1
        return best[2], ambiguous

    def _reset_to_fix(self, zx: float, zy: float, z_th: float, R: np.ndarray) -> None:
        """Lost (a run of gated-out fixes): restart the pose from the fix, keep the bias."""
        mx, my, mt = self.beacon_mount
        th = _wrap(z_th - mt)
        c, s = math.cos(th), math.sin(th)
        x4 = [zx - (c * mx - s * my), zy - (s * mx + c * my), th, self._x[3]]
        P = self.P
        P[:3, :] = 0.0
        P[:, :3] = 0.0
        P[:3, :3] = R  # the fix becomes the prior; a flipped heading fails later and resets again
        self._set_pose_state(x4, P)
        self._rejects = 0
        self.resets += 1

    def on_landmark_obs(self, t_s: float, d: dict):
        lm = self._landmark_seen(t_s, d)
        if lm is None:
            return False
        (r, bearing), H = self._landmark_prediction(lm)
        R = self._landmark_R(float(d["range"]))
        innov = np.array([float(d["range"]) - r, _wrap(float(d["bearing"]) - bearing)])
        return self._update(t_s, "landmark_obs", innov, H, R)

    def _landmark_prediction(self, lm):
        """Predicted (range, bearing) of landmark ``lm`` and H, with the blocks' errors."""
        pred, H = landmark_model(self._x, self.landmark_mount, lm)
        if not self.dense:
            return pred, H
        H = _pad(H, self.n_state)
        for b in self.blocks:
            pred, H = b.landmark(self.kf.x, pred, H, lm)
        return pred, H

    def _update(self, t_s: float, stream: str, innov, H, R) -> bool:
        """Gated Joseph-form update with innovation ``innov`` (angles already wrapped)."""
        if self.filterpy:
            return self._update_filterpy(t_s, stream, innov, H, R)
        if self.dense:
            P, H = self.kf.P, _pad(H, self.n_state)
        else:
            P = self.P
        PHt = P @ H.T
        S = H @ PHt + R
        Sinv = _inv_small(S)
        nis = float(innov @ Sinv @ innov)
        dof = len(innov)
        ok = nis <= self._gates[dof]
        self.nis_log.append((t_s, stream, nis, dof, ok))
        if not ok:
            return False
        K = PHt @ Sinv
        dx = K @ innov
        IKH = self._I - K @ H
        P = IKH @ P @ IKH.T + K @ R @ K.T
        if self.dense:
            x = self.kf.x + dx
            x[2] = _wrap(x[2])
            self.kf.x, self.kf.P = x, 0.5 * (P + P.T)
            self._x = x[:4].tolist()
            return True
        x = self._x
        self._x = [x[0] + dx[0], x[1] + dx[1], _wrap(x[2] + dx[2]), x[3] + dx[3]]
        self._set_P(P)
        return True

    def _update_filterpy(self, t_s: float, stream: str, innov, H, R) -> bool:
        """:meth:`_update` through filterpy (its Joseph form); H may leave out the
        trailing states (zero columns)."""
        Hn = _pad(H, self.n_state)
        S = Hn @ self.kf.P @ Hn.T + R
        nis = float(innov @ np.linalg.solve(S, innov))
        dof = len(innov)
        ok = nis <= self._gates[dof]
        self.nis_log.append((t_s, stream, nis, dof, ok))
        if not ok:
            return False
        # innov is z - h(x) already (angles wrapped): pass it as z against a zero h(x).
        self.kf.update(innov, lambda _x: Hn, lambda _x: np.zeros(dof), R=R)
        self.kf.x[2] = wrap_angle(self.kf.x[2])
        self.kf.P = 0.5 * (self.kf.P + self.kf.P.T)
        self._x = self.kf.x[:4].tolist()
        return True

    # --- diagnostics -------------------------------------------------------------------
    def nis_frame(self) -> pd.DataFrame:
        """The NIS of every gated update: t, stream, nis, dof, accepted."""
        return pd.DataFrame(self.nis_log, columns=["t", "stream", "nis", "dof", "accepted"])
