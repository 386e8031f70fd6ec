"""Many EKFs at once: the equations of :mod:`indoorloc.fusion.ekf` over an array of filters.

Monte Carlo studies run one trajectory many times with fresh sensor noise. The runs
share their time stamps, so the message schedule is the same for all of them and only
the numbers differ: :class:`BatchEKF` keeps ``x`` as (M, 4) and ``P`` as (M, 4, 4) and
applies each message to all M filters with one numpy call per equation. The result
equals M separate :class:`~indoorloc.fusion.ekf.EKF` runs (tested to 1e-9).

The motion input is the EKF's (:class:`~indoorloc.fusion.motion_input.MotionInput`),
whose arithmetic works on the M runs' arrays as it does on one run's floats.

Covered: wheels (ticks or speeds) or odometry, gyro with the zero-rate update, beacon
fixes (mount, ``var_*`` columns or :class:`~indoorloc.fusion.ekf.BeaconNoise`,
heading-flip hypotheses, gating, Joseph form), the log's ``[calibration]``. Not
covered: landmark observations and the lost-filter reset (their counts differ from run
to run, so they do not share a schedule), and late-stamped fixes; :func:`run_logs`
refuses such logs.
"""

from __future__ import annotations

import math

import numpy as np

from ..geometry import wrap_angle
from ..logs import Log
from ..logs.sensors import sensor_mount, sensor_param
from ..robot import PIONEER_3DX, DiffDriveParams
from .base import start_pose
from .ekf import EKFParams, _calibration, _chi2_gates
from .motion_input import MotionInput
from .noise import beacon_variances, resolve, with_sample_rates

__all__ = ["BatchEKF", "run_logs"]


class BatchEKF:
    """M extended Kalman filters on (x, y, theta, gyro bias), advanced in lockstep.

    Attributes
    ----------
    x : ndarray (M, 4)
        States.
    P : ndarray (M, 4, 4)
        Covariances.
    """

    def __init__(
        self,
        n_runs: int,
        robot: DiffDriveParams | None = None,
        meta: dict | None = None,
        params: EKFParams | None = None,
    ):
        self.M = int(n_runs)
        self.robot = robot or PIONEER_3DX
        self.params = resolve(meta, params or EKFParams())  # the log's stated noise wins
        self.beacon_mount = sensor_mount(meta, "beacon")
        self._gates = _chi2_gates(self.params.gate_prob)

    def start(self, pose0) -> None:
        p = self.params
        self.x = np.zeros((self.M, 4))
        self.x[:, :3] = np.broadcast_to(np.asarray(pose0, dtype=float), (self.M, 3))
        self.x[:, 2] = wrap_angle(self.x[:, 2])
        d = [p.initial_xy_std_m**2, p.initial_xy_std_m**2, p.initial_theta_std_rad**2]
        self.P = np.broadcast_to(np.diag([*d, p.initial_bias_std_rad_s**2]), (self.M, 4, 4)).copy()
        self.accepted = np.zeros(self.M, dtype=int)
        self.rejected = np.zeros(self.M, dtype=int)

    def predict(self, dt: float, d_travel_m, w, gyro: bool, stationary) -> None:
        """One mid-point step of length ``dt`` for every filter (EKF._predict, vectorised).

        ``d_travel_m`` the step's travel (M,); ``w`` the raw gyro rate when ``gyro`` else
        the wheels' yaw rate (M,); ``stationary`` (M,) bool: no turn, no heading noise.
        """
        p = self.params
        x, P = self.x, self.P
        moving = ~np.asarray(stationary, dtype=bool)
        dP = np.broadcast_to(np.asarray(d_travel_m, dtype=float), (self.M,))
        if gyro:
            dth = np.where(moving, (w - x[:, 3]) * dt, 0.0)
            f23 = np.where(moving, -dt, 0.0)
            rate_var = p.gyro_rate_var_rad2_s + p.gyro_scale_var_per_rad * np.abs(w - x[:, 3])
            q_th = np.where(moving, rate_var * dt, 0.0)
        else:
            dth = np.where(moving, w * dt, 0.0)
            f23 = np.zeros(self.M)
            q_th = np.where(
                moving,
                p.wheel_heading_var_rad2_per_m * np.abs(dP)
                + p.wheel_heading_var_rad2_per_rad * np.abs(dth)
                + p.wheel_heading_var_rad2_per_s * dt,
                0.0,
            )
        m = x[:, 2] + 0.5 * dth
        c, s = np.cos(m), np.sin(m)
        dx, dy = dP * c, dP * s
        F = np.broadcast_to(np.eye(4), (self.M, 4, 4)).copy()
        F[:, 0, 2], F[:, 1, 2] = -dy, dx
        F[:, 0, 3], F[:, 1, 3], F[:, 2, 3] = -0.5 * dy * f23, 0.5 * dx * f23, f23
        P = F @ P @ F.transpose(0, 2, 1)
        qa = p.travel_var_m2_per_m * np.abs(dP) + np.where(dP != 0, p.travel_var_m2_per_s * dt, 0.0)
        ql = p.lateral_var_m2_per_m * np.abs(dP)
        hx, hy = -0.5 * dy, 0.5 * dx
        P[:, 0, 0] += qa * c * c + ql * s * s + q_th * hx * hx
        P[:, 1, 1] += qa * s * s + ql * c * c + q_th * hy * hy
        q01 = (qa - ql) * c * s + q_th * hx * hy
        P[:, 0, 1] += q01
        P[:, 1, 0] += q01
        P[:, 0, 2] += q_th * hx
        P[:, 2, 0] += q_th * hx
        P[:, 1, 2] += q_th * hy
        P[:, 2, 1] += q_th * hy
        P[:, 2, 2] += q_th
        P[:, 3, 3] += p.bias_rw_var_rad2_s3 * dt
        self.P = 0.5 * (P + P.transpose(0, 2, 1))
        x[:, 0] += dx
        x[:, 1] += dy
        x[:, 2] = wrap_angle(x[:, 2] + dth)

    def _update(self, innov, H, R, gate, mask) -> np.ndarray:
        """Gated Joseph-form update of the filters in ``mask``; returns who was accepted.

        ``innov`` (M, m), ``H`` (M, m, 4), ``R`` (M, m, m), ``gate`` (M,) chi-square bound.
        """
        P = self.P
        PHt = P @ H.transpose(0, 2, 1)
        S = H @ PHt + R
        Sinv = np.linalg.inv(S)
        nis = np.einsum("ni,nij,nj->n", innov, Sinv, innov)
        ok = mask & (nis <= gate)
        K = PHt @ Sinv * ok[:, None, None]  # a rejected filter gets K = 0: P, x unchanged
        self.x += np.einsum("nij,nj->ni", K, innov)
        self.x[:, 2] = wrap_angle(self.x[:, 2])
        IKH = np.eye(4) - K @ H
        P = IKH @ P @ IKH.transpose(0, 2, 1) + K @ R @ K.transpose(0, 2, 1)
        self.P = 0.5 * (P + P.transpose(0, 2, 1))
        self.accepted += ok
        self.rejected += mask & ~ok
        return ok

    def zero_rate_update(self, w, mask) -> np.ndarray:
        """At standstill the gyro reads its bias (EKF._zero_rate_update, vectorised)."""
        H = np.zeros((self.M, 1, 4))
        H[:, 0, 3] = 1.0
        R = np.full((self.M, 1, 1), self.params.gyro_sample_std_rad_s**2)
        innov = (np.asarray(w, dtype=float) - self.x[:, 3])[:, None]
        return self._update(innov, H, R, np.full(self.M, self._gates[1]), mask)

    def beacon_update(self, z, var=None, mask=None) -> np.ndarray:
        """Beacon fixes ``z`` (M, 3) of the sensor's x, y, theta; ``var`` (M, 3) or None.

        Heading hypotheses and ambiguity as in :meth:`EKF._heading_residual`; an
        ambiguous heading is dropped by zeroing its row of H and its innovation, which
        gives exactly the position-only update.
        """
        p = self.params
        M = self.M
        mask = np.ones(M, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
        x = self.x
        mx, my, mt = self.beacon_mount
        c, s = np.cos(x[:, 2]), np.sin(x[:, 2])
        px, py = x[:, 0] + c * mx - s * my, x[:, 1] + s * mx + c * my
        row = (
            None
            if var is None
            else {"var_x": var[:, 0], "var_y": var[:, 1], "var_theta": var[:, 2]}
        )
        var = np.column_stack(beacon_variances(p.beacon, px, py, row, p.fix_var_factor))
        R = np.zeros((M, 3, 3))
        R[:, 0, 0], R[:, 1, 1], R[:, 2, 2] = var[:, 0], var[:, 1], var[:, 2]
        pred = x[:, 2] + mt
        cands = [z[:, 2], 2.0 * p.flip_axis_rad - z[:, 2]]
        if p.flip_half_turn:
            cands.append(z[:, 2] + math.pi)
        cands = np.stack(cands, axis=1)  # (M, k)
        res = wrap_angle(cands - pred[:, None])
        order = np.argsort(np.abs(res), axis=1, kind="stable")
        rows = np.arange(M)
        best, second = order[:, 0], order[:, 1]
        s_th = np.sqrt(self.P[:, 2, 2] + var[:, 2])
        sep = np.abs(wrap_angle(cands[rows, best] - cands[rows, second]))
        ambiguous = (sep > 3.0 * np.sqrt(var[:, 2])) & (np.abs(res[rows, second]) < 3.0 * s_th)
        heading = ~ambiguous & p.use_beacon_heading
        H = np.zeros((M, 3, 4))
        H[:, 0, 0] = H[:, 1, 1] = 1.0
        H[:, 0, 2], H[:, 1, 2] = -(s * mx + c * my), c * mx - s * my
        H[:, 2, 2] = heading
        innov = np.column_stack([z[:, 0] - px, z[:, 1] - py, np.where(heading, res[rows, best], 0)])
        R[:, 2, 2] = np.where(heading, R[:, 2, 2], 1.0)
        gate = np.where(heading, self._gates[3], self._gates[2])
        return self._update(innov, H, R, gate, mask)


def _stack(logs: list[Log], stream: str, cols: list[str]) -> np.ndarray | None:
    frames = [lg.streams.get(stream) for lg in logs]
    if frames[0] is None:
        return None
    t0 = frames[0]["t"].to_numpy()
    for i, f in enumerate(frames):
        if f is None or len(f) != len(t0) or not np.array_equal(f["t"].to_numpy(), t0):
            raise ValueError(f"log {i}: {stream} time stamps differ from log 0's")
    return np.stack([f[cols].to_numpy(dtype=float) for f in frames])  # (M, N, k)


def run_logs(
    logs: list[Log], params: EKFParams | None = None, pose0=None, history: bool = True
) -> dict:
    """Run one :class:`BatchEKF` over logs that share their time stamps (Monte Carlo runs).

    Messages are taken in the order :class:`~indoorloc.fusion.ekf.EKF` takes them
    (time, then wheels before gyro before beacon). Returns ``t`` (T,), ``x`` (M, T, 4)
    and ``P`` (M, T, 4, 4): the estimate after each instant, as
    :func:`~indoorloc.fusion.base.localize` reports it; with ``history=False`` only
    the final ``x`` (M, 4) and ``P`` (M, 4, 4), plus ``steps``, the filter steps run.
    """
    if any("landmark_obs" in lg.streams for lg in logs):
        raise ValueError("run_logs covers wheels, odometry, gyro and beacon only (no landmarks)")
    lg0 = logs[0]
    if sensor_param(lg0.meta, "beacon", "latency_s", 0.0) > 0:
        raise ValueError("run_logs has no delayed-fix compensation; use EKF for logs with latency")
    robot = lg0.robot or PIONEER_3DX
    params = params or EKFParams()
    if params.min_fix_travel_m > 0:
        raise ValueError("run_logs applies every beacon fix; use EKF for min_fix_travel_m > 0")
    ekf = BatchEKF(len(logs), robot, with_sample_rates(lg0), params)
    params = ekf.params
    t0 = min(float(f["t"].iloc[0]) for f in lg0.streams.values() if "t" in f and len(f))
    if pose0 is None:  # each run's own first reference pose, as localize() starts
        pose0 = np.array([start_pose(lg)[1] for lg in logs])
    ekf.start(pose0)
    cal = _calibration(lg0.meta, robot)
    ekf.x[:, 3] = cal["gyro_bias_rad_s"]
    wh = lg0.wheels
    arrays = {}
    ticks = False
    if wh is not None:
        ticks = "ticks_left" in wh
        arrays["wheels"] = _stack(
            logs, "wheels", ["ticks_left", "ticks_right"] if ticks else ["v_left", "v_right"]
        )
    if lg0.odometry is not None:
        arrays["odometry"] = _stack(logs, "odometry", ["v", "omega"])
    if lg0.gyro is not None:
        arrays["gyro"] = _stack(logs, "gyro", ["omega_z"])[:, :, 0] / cal["gyro_scale"]
    if lg0.beacon is not None:
        has_var = "var_x" in lg0.beacon
        cols = ["x", "y", "theta"] + (["var_x", "var_y", "var_theta"] if has_var else [])
        arrays["beacon"] = _stack(logs, "beacon", cols)
    order = [s for s in ("odometry", "wheels", "gyro", "beacon") if s in arrays]
    times = np.concatenate([lg0.streams[s]["t"].to_numpy(dtype=float) for s in order])
    which = np.concatenate([np.full(len(lg0.streams[s]), i) for i, s in enumerate(order)])
    row = np.concatenate([np.arange(len(lg0.streams[s])) for s in order])
    sched = np.lexsort((row, which, times))
    motion = MotionInput(
        robot, cal["table"], frozenset(arrays), params.wheel_timeout_s, params.stationary_speed_m_s
    )
    motion.reset(t0)
    w_gyro = None
    t_gyro = -math.inf
    out_t, out_x, out_P = [], [], []
    steps = 0
    cols = {"wheels": ("ticks_left", "ticks_right") if ticks else ("v_left", "v_right")}
    cols["odometry"] = ("v", "omega")

    def advance(t):
        step = motion.step(t)
        if step is None:
            return
        dt, dP, w_wheels, _, still = step
        still = np.broadcast_to(still, (ekf.M,))
        if w_gyro is not None and t - t_gyro <= params.gyro_timeout_s:
            ekf.predict(dt, dP, w_gyro, True, still)
        else:
            ekf.predict(dt, dP, np.broadcast_to(w_wheels, (ekf.M,)), False, still)

    for k in sched:
        stream, i, t = order[which[k]], row[k], float(times[k])
        a = arrays[stream]
        if stream in ("wheels", "odometry"):
            data = dict(zip(cols[stream], a[:, i].T, strict=True))
            if getattr(motion, stream)(t, data) is None:
                continue  # the first count is only a reference
            advance(t)
        elif stream == "gyro":
            advance(t)
            w_gyro, t_gyro = a[:, i], t
            still = np.broadcast_to(motion.is_still(t), (ekf.M,))
            if still.any():
                ekf.zero_rate_update(w_gyro, still)
        else:
            advance(t)
            if motion.stale:  # as EKF._fix_due: no fix on a pose not predicted to it
                continue
            ekf.beacon_update(a[:, i, :3], a[:, i, 3:] if a.shape[2] > 3 else None)
        steps += ekf.M
        if not history:
            continue
        if out_t and out_t[-1] == t:
            out_x[-1], out_P[-1] = ekf.x.copy(), ekf.P.copy()
        else:
            out_t.append(t)
            out_x.append(ekf.x.copy())
            out_P.append(ekf.P.copy())
    if not history:
        return {"x": ekf.x, "P": ekf.P, "steps": steps}
    return {
        "steps": steps,
        "t": np.array(out_t),
        "x": np.stack(out_x, axis=1),
        "P": np.stack(out_P, axis=1),
    }
