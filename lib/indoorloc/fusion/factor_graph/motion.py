"""The motion between keyframes, from the filter's recorded steps: dead reckoning (thesis
Eq. 3-7), its covariance (the filter's Q propagated), the calibration ``C`` = (gyro bias
rad/s, speed scale, turn scale of the heading's source) given the poses, and the output
carried between keyframes. NumPy only."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ...geometry import wrap_angle
from ..ekf import EKFParams

if TYPE_CHECKING:
    from .graph import GraphParams

_CAL_STEP = (1e-4, 1e-4, 1e-4)
"""Finite-difference steps of (bias rad/s, speed scale, turn scale) for the odometry's
Jacobian in ``C``."""


def _step_arrays(steps, lo: int = 0, hi: int | None = None) -> dict:
    a = np.array(steps[lo:hi], dtype=float).reshape(-1, 9)
    return {
        "t": a[:, 0], "dt": a[:, 1], "dP": a[:, 2], "w": a[:, 3],
        "gyro": a[:, 4] > 0.5, "q_th": a[:, 5], "ekf": a[:, 6:9],
    }  # fmt: skip


def dead_reckoning(s: dict, cal) -> np.ndarray:
    """Poses (n + 1, 3) after each of the n steps, from the origin, for calibration
    ``cal`` = (gyro bias rad/s, speed scale, turn scale); heading unwrapped.

    The heading increment is ``k_w (w - b) dt`` on the gyro, ``k_w w dt`` on the wheels:
    ``k_w`` scales the yaw rate of the source that gives the heading (the gyro's scale
    error, ``1 / (1 + s)`` of thesis Eq. 10, or the wheels' turn scale); the travel
    ``k_v dP`` along the mid-point heading (thesis Eq. 3-7).
    """
    b, kv, kw = cal
    dth = kw * np.where(s["gyro"], s["w"] - b, s["w"]) * s["dt"]
    th = np.concatenate([[0.0], np.cumsum(dth)])
    m = th[:-1] + 0.5 * dth
    d = kv * s["dP"]
    x = np.concatenate([[0.0], np.cumsum(d * np.cos(m))])
    y = np.concatenate([[0.0], np.cumsum(d * np.sin(m))])
    return np.column_stack([x, y, th])


def gyro_turn_share(s: dict) -> float:
    """Share of the turn (sum of ``|w dt|``) made on the gyro's steps (0 without a turn)."""
    turn = np.abs(s["w"] * s["dt"])
    total = float(turn.sum())
    return float(turn[s["gyro"]].sum()) / total if total > 0 else 0.0


def _relative(track: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pose b in the frame of pose a (rows of ``track``), heading unwrapped."""
    d = track[b, :2] - track[a, :2]
    c, s = np.cos(track[a, 2]), np.sin(track[a, 2])
    return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1],
                            track[b, 2] - track[a, 2]])  # fmt: skip


class _Motion:
    """The motion between any two step indices: relative pose, its Jacobian in the
    calibration, and its covariance, from prefix sums over the steps (vectorised)."""

    def __init__(self, s: dict, cal, p: EKFParams):
        self.cal = np.asarray(cal, dtype=float)
        self.steps = s
        self.track = dead_reckoning(s, self.cal)
        self._shifted: list | None = None
        tr = self.track
        dth = np.diff(tr[:, 2])
        m = tr[:-1, 2] + 0.5 * dth
        d = np.abs(self.cal[1] * s["dP"])
        qa, ql = p.travel_var_m2_per_m * d, p.lateral_var_m2_per_m * d
        c, sn = np.cos(m), np.sin(m)
        q = s["q_th"]
        cx, cy = 0.5 * (tr[:-1, 0] + tr[1:, 0]), 0.5 * (tr[:-1, 1] + tr[1:, 1])
        terms = np.column_stack([
            qa * c * c + ql * sn * sn, (qa - ql) * c * sn, qa * sn * sn + ql * c * c,
            q, q * cx, q * cy, q * cx * cx, q * cx * cy, q * cy * cy,
        ])  # fmt: skip
        self.prefix = np.vstack([np.zeros(9), np.cumsum(terms, axis=0)])
        self._links: tuple | None = None

    def links(self, keys) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The motions between consecutive ``keys`` (step indices): :meth:`relative`,
        :meth:`covariance` and :meth:`jacobian`, computed once per key array."""
        if self._links is None or self._links[0] is not keys:
            a, b = keys[:-1], keys[1:]
            self._links = (keys, self.relative(a, b), self.covariance(a, b), self.jacobian(a, b))
        return self._links[1:]

    def relative(self, a, b) -> np.ndarray:
        """Relative poses (n, 3) from step index a to b."""
        return _relative(self.track, np.atleast_1d(a), np.atleast_1d(b))

    def jacobian(self, a, b) -> np.ndarray:
        """Jacobians (n, 3, 3) of :meth:`relative` in C, by finite differences."""
        if self._shifted is None:
            self._shifted = []
            for j, h in enumerate(_CAL_STEP):
                c = self.cal.copy()
                c[j] += h
                self._shifted.append(dead_reckoning(self.steps, c))
        a, b = np.atleast_1d(a), np.atleast_1d(b)
        r = _relative(self.track, a, b)
        return np.stack(
            [(_relative(t, a, b) - r) / h for t, h in zip(self._shifted, _CAL_STEP, strict=True)],
            axis=2,
        )

    def covariance(self, a, b) -> np.ndarray:
        """Covariance (n, 3, 3) of the motion from a to b, in the frame of pose a.

        Each step's along/cross-track noise, and its heading noise acting on the rest of
        the way through the lever from the step's middle to the end: the filter's Q,
        propagated to first order.
        """
        a, b = np.atleast_1d(a), np.atleast_1d(b)
        S = self.prefix[b] - self.prefix[a]
        wxx, wxy, wyy, q0, qx, qy, qxx, qxy, qyy = S.T
        xb, yb = self.track[b, 0], self.track[b, 1]
        syy = yb * yb * q0 - 2 * yb * qy + qyy  # sum q (y_b - c_y)^2
        sxx = xb * xb * q0 - 2 * xb * qx + qxx
        sxy = xb * yb * q0 - yb * qx - xb * qy + qxy
        n = len(a)
        W = np.empty((n, 3, 3))
        W[:, 0, 0] = wxx + syy
        W[:, 0, 1] = W[:, 1, 0] = wxy - sxy
        W[:, 1, 1] = wyy + sxx
        W[:, 0, 2] = W[:, 2, 0] = -(yb * q0 - qy)
        W[:, 1, 2] = W[:, 2, 1] = xb * q0 - qx
        W[:, 2, 2] = q0
        R = _rot3(-self.track[a, 2])
        return R @ W @ R.transpose(0, 2, 1)


def _rot3(theta) -> np.ndarray:
    theta = np.atleast_1d(theta)
    c, s = np.cos(theta), np.sin(theta)
    R = np.zeros((len(theta), 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1] = c, -s, s, c
    R[:, 2, 2] = 1.0
    return R


def keyframes(s: dict, p: GraphParams) -> np.ndarray:
    """Step indices (poses after that many steps) that become pose variables: the first,
    then one each time the travel or the turn since the last passes its threshold."""
    travel = np.concatenate([[0.0], np.cumsum(np.abs(s["dP"]))])
    turn = np.concatenate([[0.0], np.cumsum(np.abs(s["w"] * s["dt"]))])
    keys, last_d, last_t = [0], 0.0, 0.0
    for i in range(1, len(travel)):
        if travel[i] - last_d >= p.keyframe_travel_m or turn[i] - last_t >= p.keyframe_turn_rad:
            keys.append(i)
            last_d, last_t = travel[i], turn[i]
    return np.array(keys, dtype=int)


def _compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Poses ``a`` (n, 3) composed with ``b`` (n, 3), ``b`` in ``a``'s frame."""
    c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
    return np.column_stack([a[:, 0] + c * b[:, 0] - s * b[:, 1],
                            a[:, 1] + s * b[:, 0] + c * b[:, 1], a[:, 2] + b[:, 2]])  # fmt: skip


def calibration_update(motion: _Motion, keys, kposes, cal0, prior_std, still, sample_std):
    """The calibration C = (bias rad/s, speed scale, turn scale) that minimises, given the
    keyframe poses, the odometry factors' cost (their relative poses linear in C about
    ``motion.cal``), C's prior (``cal0``, ``prior_std``) and the standstill gyro runs
    (each run's mean reads the bias with the std of one sample over sqrt(n)).

    One Gauss-Newton step on C, in closed form; returns C and its covariance (3, 3).
    """
    r, cov, J = motion.links(keys)
    W = np.linalg.inv(cov + np.diag([1e-8, 1e-8, 1e-8]))
    pa, pb = kposes[:-1], kposes[1:]
    c, s = np.cos(pa[:, 2]), np.sin(pa[:, 2])
    dx, dy = pb[:, 0] - pa[:, 0], pb[:, 1] - pa[:, 1]
    h = np.column_stack([c * dx + s * dy, -s * dx + c * dy,
                         wrap_angle(pb[:, 2] - pa[:, 2] - r[:, 2]) + r[:, 2]])  # fmt: skip
    e = h - r  # the motion the poses imply, less the one measured at motion.cal
    JtW = np.einsum("kia,kij->kaj", J, W)
    A = np.einsum("kaj,kjb->ab", JtW, J) + np.diag(1.0 / np.square(prior_std))
    y = np.einsum("kaj,kj->a", JtW, e) + (np.asarray(cal0) - motion.cal) / np.square(prior_std)
    for run in still:
        w = np.array([sm[1] for sm in run])
        info = len(w) / sample_std**2
        A[0, 0] += info
        y[0] += info * (w.mean() - motion.cal[0])
    cov = np.linalg.inv(A)
    return motion.cal + cov @ y, cov


def _standstill_runs(still, gap_s: float) -> list[list]:
    """Standstill gyro samples split into runs (a gap longer than ``gap_s`` splits)."""
    runs: list[list] = []
    for sample in still:
        if runs and sample[0] - runs[-1][-1][0] <= gap_s:
            runs[-1].append(sample)
        else:
            runs.append([sample])
    return runs


def _carry(motion: _Motion, keys, kposes, kcov, t_pose, t_out) -> tuple[np.ndarray, np.ndarray]:
    """Each output instant's pose (n, 3) and covariance (n, 3, 3, room frame) between the
    keyframes k and k + 1 either side of it.

    The pose is carried from k by the dead-reckoned motion, and the mismatch at k + 1 of
    that carried motion is shared out in proportion to the motion's variance so far
    (a random walk pinned at both ends); the covariance is the two keyframes' marginals
    weighed the same way, plus the bridge's own ``a (1 - a) Q`` (``a`` the fraction).
    """
    n_k = len(keys)
    i = np.clip(np.searchsorted(t_pose, t_out + 1e-9, side="right") - 1, 0, len(t_pose) - 1)
    k = np.searchsorted(keys, i, side="right") - 1
    k1 = np.minimum(k + 1, n_k - 1)
    room = _rot3(kposes[:, 2]) @ kcov @ _rot3(kposes[:, 2]).transpose(0, 2, 1)
    pose, Q = _carried(motion, keys[k], i, kposes[k])
    end, QT = _carried(motion, keys[k], keys[k1], kposes[k])
    span = np.trace(QT, axis1=1, axis2=2)
    a = np.where(
        (k1 > k) & (span > 0), np.trace(Q, axis1=1, axis2=2) / np.maximum(span, 1e-300), 0.0
    )
    a = np.clip(a, 0.0, 1.0)
    miss = kposes[k1] - end
    miss[:, 2] = wrap_angle(miss[:, 2])
    pose = pose + a[:, None] * miss
    pose[:, 2] = wrap_angle(pose[:, 2])
    w = a[:, None, None]
    P = (1 - w) * room[k] + w * room[k1] + w * (1 - w) * QT
    return pose, P


def _carried(motion: _Motion, a, b, start) -> tuple[np.ndarray, np.ndarray]:
    """Poses (n, 3) at step indices ``b`` from ``start`` (n, 3) at step indices ``a`` by
    the dead-reckoned motion, and that motion's covariance in the room frame."""
    rel = motion.relative(a, b)
    th = start[:, 2]
    c, s = np.cos(th), np.sin(th)
    x = start[:, 0] + c * rel[:, 0] - s * rel[:, 1]
    y = start[:, 1] + s * rel[:, 0] + c * rel[:, 1]
    R = _rot3(th)
    return np.column_stack([x, y, th + rel[:, 2]]), R @ motion.covariance(a, b) @ R.transpose(
        0, 2, 1
    )
