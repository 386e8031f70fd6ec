"""Offline and incremental: the whole log as one factor graph, solved with GTSAM.

An online filter's estimate at time t uses only the past; for a log one already has,
every pose can use every reading. A *factor graph* states the problem as a product of
factors, each a function of a few *variables*, and its maximum is the estimate
(Dellaert & Kaess 2017, *Factor Graphs for Robot Perception*). Here:

variables
    ``X(k)``: the robot's pose (Pose2) at keyframe k; ``L(j)``: landmark j's position;
    ``M``: the landmark sensor's mount (x m, y m, yaw rad), where the log says it does
    not know it (``[source] landmark_mount_stated = false``).
factors
    * *odometry* (BetweenFactorPose2) between consecutive keyframes: the wheels' travel
      and the gyro's turn integrated along the mid-point arc (thesis Eq. 3-7) from the
      filter's own inputs, with the filter's along-track, cross-track ("lateral slack")
      and heading noise propagated over the steps;
    * *landmark sighting* (BearingRangeFactor2D): range and bearing from the sensor,
      through its mount, to a landmark of ``landmarks.csv`` (whose stated position std
      is the landmark's prior);
    * *beacon fix* (PriorFactorPose2): the sensor's pose in the room, through its mount,
      as a prior on the pose (Northstar's heading-sign flips resolved as the filter does);
    * robust (Huber) kernels on every absolute reading: one wild reading costs linearly,
      not quadratically.

Every factor is GTSAM's own except two, whose physics no native factor expresses: a
sighting through an unknown mount (a function of pose, landmark *and* mount), and a
beacon fix whose heading is ambiguous (the sensor's position through the lever arm of
its mount, heading free).

The calibration unknowns of the motion, ``C`` = (gyro bias rad/s, odometry speed scale,
odometry turn scale), one vector for the log (thesis Eq. 9: the bias is constant), are
solved with the poses by alternation: the graph is solved at the current ``C``; ``C``
then minimises the same odometry terms (and its prior, and the standstill gyro samples:
the filter's zero-rate update) given the poses, in closed form (the odometry is linear in
``C`` to first order); the odometry factors are rebuilt at the new ``C`` and the graph
solved again from where it was. Each round lowers the same cost, and with the odometry
factors GTSAM's own, a graph of tens of thousands of factors solves in seconds (a Python
factor on every odometry step, depending on ``C``, was thirty times slower).

Poses are *keyframes*: one at every reading (so a reading needs no dead-reckoned offset)
and one every :attr:`GraphParams.keyframe_travel_m` of travel or
:attr:`GraphParams.keyframe_turn_rad` of turn between them; the output is carried from
the keyframes either side of every instant the filter reports, covariance included.

``smoother`` solves the graph in batch by Levenberg-Marquardt from the EKF's estimate and
reports each pose with its marginal covariance, so its NEES means what a filter's does.
``isam2`` adds the same factors as the robot drives and updates the estimate with
iSAM2 (Kaess et al. 2012): an online method, its estimate at t from the past only.

GTSAM is imported only here, and only when a graph is built.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from ..geometry import wrap_angle
from ..logs.sensors import sensor_mount
from .base import COV_COLUMNS, Estimator, method_class, register_method
from .ekf import EKFParams, process_noise, unicycle_step
from .noise import beacon_variances, landmark_variances, resolve

__all__ = ["BatchSmoother", "GraphParams", "ISAM2Smoother", "sensor_model"]

_CAL_STEP = (1e-4, 1e-4, 1e-4)
"""Finite-difference steps of (bias rad/s, speed scale, turn scale) for the odometry's
Jacobian in ``C``."""


_GTSAM = []


def _gtsam():
    """The gtsam module, imported on first use (kept out of ``import indoorloc``)."""
    if not _GTSAM:
        import gtsam

        _GTSAM.append(gtsam)
    return _GTSAM[0]


def _X(k):
    return _gtsam().symbol("x", k)


def _L(j):
    return _gtsam().symbol("l", j)


@dataclass(frozen=True)
class GraphParams:
    """Every tunable of the factor graph, with units and the reason for its default."""

    keyframe_travel_m: float = 0.05
    """A new pose variable after this much travel (mean of the wheels, turning counts):
    a tenth of a landmark's range error, so the keyframing costs nothing in accuracy."""
    keyframe_turn_rad: float = math.radians(3.0)
    """... or after this much turn: a tenth of a typical heading std between fixes."""
    one_reading_per_keyframe: bool = True
    """Keep one reading of each landmark or marker per travel keyframe (the spans of
    :attr:`keyframe_travel_m` and :attr:`keyframe_turn_rad`). A sensor that repeats one
    error while the robot stands or creeps (a fiducial seen from one viewpoint,
    Northstar's averaged and ceiling-biased fix) gives one reading's worth of news per
    viewpoint, not one per frame; a graph that took them all as independent would be
    sure of that one error."""
    huber_k: float = 1.345
    """Huber threshold in standard deviations (95 % efficiency on Gaussian data)."""
    landmark_map_std_m: float = 0.001
    """Prior std of a landmark whose map states none (a surveyed map: 1 mm)."""
    scale_std: float = 0.01
    """Prior std of the odometry's speed and turn scales around 1 for measured wheel
    motion (1 %: a wheel calibrated by UMBmark or a ruled line, thesis Sec. 4.2)."""
    command_scale_std: float = 0.1
    """... for odometry that holds velocity commands (``[source] odometry_is_commands``):
    10 %, since commands overstate the motion by about that much (Leung et al. 2011)."""
    mount_yaw_std_rad: float = math.radians(3.0)
    """Prior std of the yaw of a mount the log does not state, around the one it assumes:
    a camera mounted by eye points within a few degrees of ahead."""
    range_offset_std_m: float = 0.05
    """Prior std of the landmark sensor's range offset around 0, solved from every log with
    sightings: a camera that ranges to a cylinder's face reads its radius short (MRCLAM's
    barcoded tubes, about 5 cm); a laser's offset is its calibration residual."""
    motion_floor_std: tuple[float, float] = (1e-4, 1e-4)
    """Smallest std (m, rad) of an odometry factor: a stop's zero motion is exact in
    the filter's model; the floor keeps the graph well conditioned."""
    max_iterations: int = 30
    """Levenberg-Marquardt iterations per solve, at most."""
    relative_tolerance: float = 1e-6
    """Stop when an iteration lowers the graph's error by less than this fraction."""
    calibration_rounds: int = 8
    """Solves of the graph at most, the calibration ``C`` and the landmark sensor's
    re-solved between them."""
    calibration_tolerance: tuple[float, float] = (math.radians(0.001), 1e-4)
    """Stop the rounds once the bias (rad/s) and both scales change by less than this."""
    front_end: str = "ekf"
    """The filter that supplies the motion inputs, the initial estimate and the
    heading-flip decisions."""
    ekf_params: EKFParams | None = None
    """Noise of the motion and of the readings (None: :class:`EKFParams`' defaults)."""
    front_end_kwargs: dict = field(default_factory=dict)


def sensor_model(meta: dict, stream: str, params: EKFParams) -> dict:
    """Mount and noise settings of the sensor behind ``stream``: the resolvers every
    estimator uses, :func:`~indoorloc.logs.sensors.sensor_mount` and
    :func:`~indoorloc.fusion.noise.resolve` (the log's stated noise over ``params``).

    Returns ``{"mount": (x_m, y_m, theta_rad), "params": EKFParams, "mount_stated":
    bool}``; the variances of each reading then come from
    :func:`~indoorloc.fusion.noise.beacon_variances` and
    :func:`~indoorloc.fusion.noise.landmark_variances`, as in the filters.
    """
    src = (meta or {}).get("source") or {}
    flag = "beacon_mount_stated" if stream == "beacon" else "landmark_mount_stated"
    return {
        "mount": sensor_mount(meta, stream),
        "params": resolve(meta, params),
        "mount_stated": bool(src.get(flag, True)),
    }


# --- the filter's inputs, recorded -------------------------------------------------------
class _Recorder:
    """Records a filter's prediction steps, standstill gyro samples and readings.

    The filter still runs: its pose is the initial estimate, its heading variance
    decides Northstar's flips. ``listener(kind)`` is called after each record.
    """

    def __init__(self, ekf, listener=None):
        self.ekf = ekf
        self.steps: list[tuple] = []  # t_end, dt, dP, w, gyro, q_th, x, y, theta
        self.still: list[tuple] = []  # t, w (gyro at standstill)
        self.readings: list[tuple] = []  # t, stream, data, ekf pose, ekf theta var
        self.listener = listener
        predict, zru = ekf._predict, ekf._zero_rate_update
        on_beacon, on_landmark = ekf.on_beacon, ekf.on_landmark_obs

        def _predict(dt, dP, w, gyro, q_th):
            predict(dt, dP, w, gyro, q_th)
            x = ekf._x
            self.steps.append((ekf._t_pred, dt, dP, w, gyro, q_th, x[0], x[1], x[2]))

        def _zero_rate(t_s, w):
            self.still.append((t_s, w))
            zru(t_s, w)

        def _reading(handler, stream):
            def on(t_s, d):
                ekf._advance(t_s)
                self.readings.append((t_s, stream, dict(d), tuple(ekf._x[:3]), ekf._theta_var()))
                used = handler(t_s, d)
                if self.listener is not None:
                    self.listener("reading")
                return used

            return on

        ekf._predict, ekf._zero_rate_update = _predict, _zero_rate
        ekf.on_beacon = _reading(on_beacon, "beacon")
        ekf.on_landmark_obs = _reading(on_landmark, "landmark_obs")


def _step_arrays(steps, lo: int = 0, hi: int | None = None) -> dict:
    a = np.array(steps[lo:hi], dtype=float).reshape(-1, 9)
    return {
        "t": a[:, 0], "dt": a[:, 1], "dP": a[:, 2], "w": a[:, 3],
        "gyro": a[:, 4] > 0.5, "q_th": a[:, 5], "ekf": a[:, 6:9],
    }  # fmt: skip


def dead_reckoning(s: dict, cal) -> np.ndarray:
    """Poses (n + 1, 3) after each of the n steps, from the origin, for calibration
    ``cal`` = (gyro bias rad/s, speed scale, turn scale); heading unwrapped.

    The heading increment is ``(w - b) dt`` on the gyro, ``k_w w dt`` on the wheels;
    the travel ``k_v dP`` along the mid-point heading (thesis Eq. 3-7, 10).
    """
    b, kv, kw = cal
    dth = np.where(s["gyro"], (s["w"] - b) * s["dt"], kw * s["w"] * s["dt"])
    th = np.concatenate([[0.0], np.cumsum(dth)])
    m = th[:-1] + 0.5 * dth
    d = kv * s["dP"]
    x = np.concatenate([[0.0], np.cumsum(d * np.cos(m))])
    y = np.concatenate([[0.0], np.cumsum(d * np.sin(m))])
    return np.column_stack([x, y, th])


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


def keyframes(s: dict, p: GraphParams, forced=()) -> np.ndarray:
    """Step indices (poses after that many steps) that become pose variables: the first,
    one each time the travel or the turn since the last passes its threshold, and the
    ``forced`` ones (the steps at which readings were taken). The travel keyframes alone
    are returned too: they delimit the spans of :attr:`GraphParams.one_reading_per_keyframe`."""
    travel = np.concatenate([[0.0], np.cumsum(np.abs(s["dP"]))])
    turn = np.concatenate([[0.0], np.cumsum(np.abs(s["w"] * s["dt"]))])
    keys, last_d, last_t = [0], 0.0, 0.0
    for i in range(1, len(travel)):
        if travel[i] - last_d >= p.keyframe_travel_m or turn[i] - last_t >= p.keyframe_turn_rad:
            keys.append(i)
            last_d, last_t = travel[i], turn[i]
    spans = np.array(keys, dtype=int)
    return np.union1d(spans, np.asarray(forced, dtype=int)), spans


# --- factors ---------------------------------------------------------------------------------
def _gaussian(cov):
    return _gtsam().noiseModel.Gaussian.Covariance(np.asarray(cov, dtype=float))


def _robust(cov, k: float):
    g = _gtsam()
    return g.noiseModel.Robust.Create(g.noiseModel.mEstimator.Huber.Create(k), _gaussian(cov))


class _GraphBuilder:
    """Turns recorded inputs into factors; shared by the batch and the iSAM2 smoother."""

    def __init__(self, est: Estimator, params: GraphParams):
        self.p = params
        self.ekf_params: EKFParams = est.params
        self.meta = est.meta
        self.beacon = sensor_model(est.meta, "beacon", est.params)
        self.landmark = sensor_model(est.meta, "landmark_obs", est.params)
        self.landmarks_map = est.landmarks
        self.std_map = getattr(est, "landmark_std", {})
        self.latency_s = est.beacon_latency_s
        self.cal0 = np.array([est.calibration["gyro_bias_rad_s"], 1.0, 1.0])
        commands = (self.meta.get("source") or {}).get("odometry_is_commands")
        k_sd = params.command_scale_std if commands else params.scale_std
        self.cal_prior_std = np.array([self.ekf_params.initial_bias_std_rad_s, k_sd, k_sd])
        self.mount_unknown = not self.landmark["mount_stated"]
        self.sensor = np.array([*self.landmark["mount"], 0.0], dtype=float)
        """The landmark sensor's mount (x m, y m, yaw rad) and range offset (m, read less
        true): the stated mount, or the graph's estimate of it, and the estimated offset."""
        self.landmarks_added: set[int] = set()

    def priors(self, pose0) -> list:
        g, ep = _gtsam(), self.ekf_params
        sd = [ep.initial_xy_std_m, ep.initial_xy_std_m, ep.initial_theta_std_rad]
        return [g.PriorFactorPose2(_X(0), g.Pose2(*pose0), _gaussian(np.diag(np.square(sd))))]

    def odometry(self, ki, kj, rel, cov) -> object:
        """The motion from keyframe ki to kj, measured ``rel`` (x, y, theta in ki's
        frame) with covariance ``cov``: GTSAM's between-factor."""
        g = _gtsam()
        fl = np.square([*self.p.motion_floor_std[:1]] * 2 + [self.p.motion_floor_std[1]])
        return g.BetweenFactorPose2(_X(ki), _X(kj), g.Pose2(*rel), _gaussian(cov + np.diag(fl)))

    def reading(self, key: int, offset, reading) -> list:
        """Factors of one reading seen from pose ``key`` through ``offset`` (the dead-
        reckoned motion from the keyframe to the reading, as a Pose2; the identity when
        the reading has a keyframe of its own)."""
        _, stream, d, ekf_pose, ekf_th_var = reading
        if stream == "landmark_obs":
            return self._landmark(key, offset, d)
        return self._beacon(key, offset, d, ekf_pose, ekf_th_var)

    def _landmark(self, key, offset, d) -> list:
        g, lm = _gtsam(), self.landmark
        j = int(d["landmark_id"])
        if j not in self.landmarks_map:
            return []
        r, b = float(d["range"]), float(d["bearing"])
        vr, vb = landmark_variances(lm["params"], r, lm["params"].fix_var_factor)
        T = offset.compose(g.Pose2(*self.sensor[:3]))
        r = r - self.sensor[3]
        pb = T.transformFrom(np.array([r * math.cos(b), r * math.sin(b)]))
        rb = math.hypot(pb[0], pb[1])
        if rb < 1e-3:
            return []
        # (range, bearing) in the sensor -> point in the base -> (bearing, range) from the base
        dps = np.array([[math.cos(b), -r * math.sin(b)], [math.sin(b), r * math.cos(b)]])
        ct, st = math.cos(T.theta()), math.sin(T.theta())
        dpb = np.array([[ct, -st], [st, ct]]) @ dps
        dpol = np.array([[-pb[1] / rb**2, pb[0] / rb**2], [pb[0] / rb, pb[1] / rb]])
        Jm = dpol @ dpb
        out = [
            g.BearingRangeFactor2D(
                _X(key), _L(j), g.Rot2(math.atan2(pb[1], pb[0])), rb,
                _robust(Jm @ np.diag([vr, vb]) @ Jm.T, self.p.huber_k),
            )
        ]  # fmt: skip
        if j not in self.landmarks_added:
            self.landmarks_added.add(j)
            sd = self.std_map.get(j, (self.p.landmark_map_std_m,) * 2)
            xy = np.array(self.landmarks_map[j], dtype=float)
            out.append(g.PriorFactorPoint2(_L(j), xy, _gaussian(np.diag(np.square(sd)))))
        return out

    def _beacon(self, key, offset, d, ekf_pose, ekf_th_var) -> list:
        g, bn = _gtsam(), self.beacon
        bp = bn["params"]
        M = g.Pose2(*bn["mount"])
        T = offset.compose(M)
        zx, zy = float(d["x"]), float(d["y"])
        predicted = _pose(g, ekf_pose).compose(M)  # the sensor where the filter has it
        # at the predicted point, as the filter does: at the measured one, fixes that
        # err towards the projector would count more and pull the track in
        vx, vy, vth = beacon_variances(
            bp.beacon, predicted.x(), predicted.y(), d, bp.fix_var_factor
        )
        z_th, ambiguous = _resolve_heading(
            float(d["theta"]), predicted.theta(), ekf_th_var, vth, bp
        )
        if ambiguous or not bp.use_beacon_heading:
            # the sensor's position through the lever arm, heading free: no native factor
            noise = _robust(np.diag([vx, vy]), self.p.huber_k)
            return [g.CustomFactor(noise, [_X(key)], _fix_error(T, zx, zy))]
        # the pose the fix implies, X = Z T^-1, and its covariance in X's own frame (the
        # frame of the prior's error): the room-frame variances moved through the lever
        Z = g.Pose2(zx, zy, z_th)
        Xz = Z.compose(T.inverse())
        ux, uy = Xz.x() - zx, Xz.y() - zy
        A = np.array([[1.0, 0.0, -uy], [0.0, 1.0, ux], [0.0, 0.0, 1.0]])
        R = _rot3(-Xz.theta())[0]
        cov = R @ A @ np.diag([vx, vy, vth]) @ A.T @ R.T
        return [g.PriorFactorPose2(_X(key), Xz, _robust(cov, self.p.huber_k))]


def _fix_error(T, zx: float, zy: float):
    """Error of a position-only beacon fix on pose X: the sensor's room position at X
    composed with ``T`` (mount and motion since the keyframe), against the fix."""
    tx, ty = T.x(), T.y()

    def error(this, values, H):
        x = values.atPose2(this.keys()[0])
        c, s = math.cos(x.theta()), math.sin(x.theta())
        ox, oy = c * tx - s * ty, s * tx + c * ty  # the lever arm in the room frame
        if H is not None:
            H[0] = np.array([[c, -s, -oy], [s, c, ox]])
        return np.array([x.x() + ox - zx, x.y() + oy - zy])

    return error


def _target(reading) -> int:
    """What a reading sees: the landmark or marker id (-1 for a beacon without one)."""
    d = reading[2]
    return int(d.get("landmark_id", d.get("beacon_id", -1)))


def _resolve_heading(z_th, pred_th, th_var, r_th, p: EKFParams) -> tuple[float, bool]:
    """The beacon heading hypothesis nearest the prediction and whether it is ambiguous
    (the filter's rule, :meth:`~indoorloc.fusion.ekf.EKF._heading_residual`)."""
    cands = [z_th, 2.0 * p.flip_axis_rad - z_th]
    if p.flip_half_turn:
        cands.append(z_th + math.pi)
    res = sorted((abs(math.remainder(c - pred_th, 2 * math.pi)), i) for i, c in enumerate(cands))
    s_th = math.sqrt(th_var + r_th)
    (_, i0), (d1, i1) = res[0], res[1]
    distinct = abs(math.remainder(cands[i0] - cands[i1], 2 * math.pi)) > 3.0 * math.sqrt(r_th)
    return cands[i0], distinct and d1 < 3.0 * s_th


def _pose(g, row):
    return g.Pose2(float(row[0]), float(row[1]), float(row[2]))


def _poses(values, n: int) -> np.ndarray:
    """The n keyframe poses of ``values`` as rows (x, y, theta)."""
    out = np.empty((n, 3))
    for k in range(n):
        p = values.atPose2(_X(k))
        out[k] = p.x(), p.y(), p.theta()
    return out


def calibration_update(motion: _Motion, keys, kposes, cal0, prior_std, still, sample_std):
    """The calibration C = (bias rad/s, speed scale, turn scale) that minimises, given the
    keyframe poses, the odometry factors' cost (their relative poses linear in C about
    ``motion.cal``), C's prior (``cal0``, ``prior_std``) and the standstill gyro runs
    (each run's mean reads the bias with the std of one sample over sqrt(n)).

    One Gauss-Newton step on C, in closed form; returns C and its covariance (3, 3).
    """
    a, b = keys[:-1], keys[1:]
    r = motion.relative(a, b)
    J = motion.jacobian(a, b)
    W = np.linalg.inv(motion.covariance(a, b) + np.diag([1e-8, 1e-8, 1e-8]))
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


def sensor_update(kposes, landmarks, sightings, prior, prior_std, start, huber_k, steps=5):
    """The landmark sensor's calibration, mount (x m, y m, yaw rad) and range offset (m,
    read less true), that minimises, given the keyframe poses and the landmarks, the
    sightings' cost (Huber, as in the graph) and its prior (``prior``, ``prior_std``; a
    std of 0 holds that unknown at its prior): Gauss-Newton from ``start``, the Huber
    kernel as iteratively reweighted least squares. ``sightings`` rows are (keyframe,
    landmark, range m, bearing rad, range variance, bearing variance). Returns the
    calibration and its covariance (4, 4)."""
    k = sightings[:, 0].astype(int)
    L = np.array([landmarks[int(j)] for j in sightings[:, 1]])
    r, b, vr, vb = sightings[:, 2], sightings[:, 3], sightings[:, 4], sightings[:, 5]
    X = kposes[k]
    c, s = np.cos(X[:, 2]), np.sin(X[:, 2])
    m = np.array(start, dtype=float)
    held = np.asarray(prior_std) == 0
    info0 = np.where(held, 1.0, 1.0 / np.square(np.where(held, 1.0, prior_std)))
    for _ in range(steps):
        px = X[:, 0] + c * m[0] - s * m[1]
        py = X[:, 1] + s * m[0] + c * m[1]
        dx, dy = L[:, 0] - px, L[:, 1] - py
        q2 = dx * dx + dy * dy
        q = np.sqrt(q2)
        eb = wrap_angle(np.arctan2(dy, dx) - X[:, 2] - m[2] - b)
        er = q - (r - m[3])
        # d(bearing, range) / d(mount): through the sensor's place, and the yaw directly
        dbx, dby = dy / q2, -dx / q2  # d bearing / d(px, py)
        drx, dry = -dx / q, -dy / q
        one, zero = np.ones_like(q), np.zeros_like(q)
        Jb = np.column_stack([dbx * c + dby * s, -dbx * s + dby * c, -one, zero])
        Jr = np.column_stack([drx * c + dry * s, -drx * s + dry * c, zero, one])
        wb, wr = 1.0 / vb, 1.0 / vr
        for e, w in ((eb, wb), (er, wr)):  # Huber weights on the whitened residuals
            a = np.abs(e) * np.sqrt(w)
            w *= np.where(a > huber_k, huber_k / np.maximum(a, 1e-300), 1.0)
        A = Jb.T @ (wb[:, None] * Jb) + Jr.T @ (wr[:, None] * Jr) + np.diag(info0)
        y = -(Jb.T @ (wb * eb) + Jr.T @ (wr * er)) + info0 * (np.asarray(prior) - m)
        A[held], A[:, held], y[held] = 0.0, 0.0, 0.0
        A[held, held] = 1.0
        dm = np.linalg.solve(A, y)
        m = m + dm
        if np.abs(dm).max() < 1e-7:
            break
    cov = np.linalg.inv(A)
    cov[held], cov[:, held] = 0.0, 0.0  # held: known exactly
    return m, cov


# --- batch -----------------------------------------------------------------------------------
@register_method("smoother")
class BatchSmoother(Estimator):
    """Factor-graph smoother over the whole log (GTSAM, batch); offline.

    Runs :attr:`GraphParams.front_end` (the EKF) over the log, then builds the graph of
    the module docstring and solves it from the filter's estimate. ``localize`` returns
    the smoothed poses with marginal covariances at the instants the filter reports.
    """

    uses_landmark_map = True

    def __init__(self, robot=None, meta=None, params: GraphParams | None = None, landmarks=None):
        super().__init__(robot, meta)
        self.graph_params = params or GraphParams()
        gp = self.graph_params
        kw = dict(gp.front_end_kwargs)
        if gp.ekf_params is not None:
            kw["params"] = gp.ekf_params
        self.front = method_class(gp.front_end)(self.robot, self.meta, landmarks=landmarks, **kw)
        self.front.landmark_std = _landmark_std(landmarks)
        self.stream_order = self.front.stream_order
        self.recorder = _Recorder(self.front)
        self.calibration_estimate: np.ndarray | None = None
        """(gyro bias rad/s, speed scale, turn scale) solved with the poses."""
        self.calibration_cov: np.ndarray | None = None
        """Its covariance given the poses (3, 3)."""
        self.sensor_estimate: np.ndarray | None = None
        """The landmark sensor's mount (x m, y m, yaw rad), the graph's estimate where the
        log does not state it, else the stated one; and its range offset (m)."""
        self.sensor_cov: np.ndarray | None = None
        """Its covariance given the poses (4, 4)."""
        self.iterations = 0
        self.rounds = 0
        self.factors = 0
        self.solve_s = math.nan
        """Seconds to build and solve the graph (the filter's run excluded)."""
        self.marginals_s = math.nan
        """Seconds to compute the keyframes' marginal covariances and carry the output."""

    def start(self, t_s, pose0, cov0=None):
        self.front.start(t_s, pose0, cov0)
        self._t0, self._pose0 = float(t_s), np.asarray(pose0, dtype=float)
        self.t_s = float(t_s)

    @property
    def pose(self):
        return self.front.pose

    @property
    def cov(self):
        return self.front.cov

    def process(self, msg):
        used = self.front.process(msg)
        self.t_s = self.front.t_s
        return used

    def result(self, frame: pd.DataFrame) -> pd.DataFrame:
        """Solve the graph and return the smoothed estimate at ``frame``'s instants."""
        return self.solve(frame["t"].to_numpy(dtype=float))

    def solve(self, t_out: np.ndarray) -> pd.DataFrame:
        tic = time.perf_counter()
        g, gp = _gtsam(), self.graph_params
        rec = self.recorder
        if not rec.steps:
            raise ValueError("smoother: the log has no motion step to build a graph on")
        s = _step_arrays(rec.steps)
        builder = _GraphBuilder(self.front, gp)
        t_pose = np.concatenate([[self._t0], s["t"]])
        ekf_pose = np.vstack([self._pose0, s["ekf"]])
        # each reading on the pose of the step it was taken at (a beacon's, its latency before)
        lat = np.array([builder.latency_s if r[1] == "beacon" else 0.0 for r in rec.readings])
        t_read = np.array([r[0] for r in rec.readings]) - lat
        i_read = np.maximum(np.searchsorted(t_pose, t_read + 1e-9, side="right") - 1, 0)
        keys, spans = keyframes(s, gp, i_read)
        k_read = np.searchsorted(keys, i_read)
        kept = self._kept(spans, i_read)
        fixed, _ = self._readings(builder, k_read, kept, "beacon")
        readings, sightings = self._readings(builder, k_read, kept, "landmark_obs")
        values = g.Values()
        for k, i in enumerate(keys):
            values.insert(_X(k), _pose(g, ekf_pose[i]))
        for j in builder.landmarks_added:
            values.insert(_L(j), np.array(self.front.landmarks[j], dtype=float))
        still = _standstill_runs(rec.still, self.front.params.gyro_timeout_s)
        cal, tol = builder.cal0.copy(), np.array(gp.calibration_tolerance)
        sensor0 = builder.sensor.copy()
        # the mount's yaw where the log does not state it; its x, y as stated: for a sensor
        # that sees ahead, x trades against the range offset and y against the yaw
        ssd = np.array([0.0, 0.0, gp.mount_yaw_std_rad if builder.mount_unknown else 0.0,
                        gp.range_offset_std_m])  # fmt: skip
        scale = np.concatenate([builder.cal_prior_std, np.where(ssd > 0, ssd, 1.0)])
        last = None
        for r in range(max(gp.calibration_rounds, 1)):
            self.rounds += 1
            motion = _Motion(s, cal, self.front.params)
            if r and len(sightings):  # the sightings read through the new calibration
                readings, sightings = self._readings(builder, k_read, kept, "landmark_obs")
            graph = g.NonlinearFactorGraph(fixed)
            graph.push_back(readings)
            rel, cov = motion.relative(keys[:-1], keys[1:]), motion.covariance(keys[:-1], keys[1:])
            for k in range(len(keys) - 1):
                graph.add(builder.odometry(k, k + 1, rel[k], cov[k]))
            values = self._optimise(graph, values)
            kposes = _poses(values, len(keys))
            new, self.calibration_cov = calibration_update(
                motion, keys, kposes, builder.cal0, builder.cal_prior_std, still,
                self.front.params.gyro_sample_std_rad_s,
            )  # fmt: skip
            z = np.concatenate([cal, builder.sensor])
            if len(sightings):
                lms = {j: values.atPoint2(_L(j)) for j in builder.landmarks_added}
                m, self.sensor_cov = sensor_update(
                    kposes, lms, sightings, sensor0, ssd, builder.sensor, gp.huber_k
                )
                new = np.concatenate([new, m])
            else:
                new = np.concatenate([new, builder.sensor])
            step = new - z
            if last is not None:
                # the poses absorb part of each change, so the rounds converge linearly;
                # Aitken's extrapolation along the step, at the rate the last two show
                u, v = step / scale, last / scale
                rate = float(np.clip(u @ v / max(v @ v, 1e-300), 0.0, 0.9))
                new = new + rate / (1.0 - rate) * step
                last = None
            else:
                last = step
            cal, builder.sensor = new[:3], new[3:]
            change = np.abs(step)
            if change[0] < tol[0] and change[1:].max() < tol[1]:
                break
        self.calibration_estimate = cal
        self.sensor_estimate = builder.sensor
        self.factors = graph.size()
        self.solve_s = time.perf_counter() - tic
        tic = time.perf_counter()
        marg = g.Marginals(graph, values)
        kcov = np.array([marg.marginalCovariance(_X(k)) for k in range(len(keys))])
        pose, P = _carry(motion, keys, kposes, kcov, t_pose, t_out)
        self.marginals_s = time.perf_counter() - tic
        return pd.DataFrame(
            np.column_stack([t_out, pose, P[:, 0, 0], P[:, 0, 1], P[:, 0, 2],
                             P[:, 1, 1], P[:, 1, 2], P[:, 2, 2]]),
            columns=["t", "x", "y", "theta", *COV_COLUMNS],
        )  # fmt: skip

    def _kept(self, spans, i_read) -> np.ndarray:
        """Which readings go into the graph: one of each target per travel keyframe's
        span (see :attr:`GraphParams.one_reading_per_keyframe`)."""
        readings = self.recorder.readings
        if not self.graph_params.one_reading_per_keyframe:
            return np.ones(len(readings), dtype=bool)
        span = np.searchsorted(spans, i_read, side="right") - 1
        seen: set = set()
        keep = np.zeros(len(readings), dtype=bool)
        for n, (rd, sp) in enumerate(zip(readings, span, strict=True)):
            target = (int(sp), rd[1], _target(rd))
            keep[n] = target not in seen
            seen.add(target)
        return keep

    def _readings(self, builder, k_read, kept, stream: str):
        """The kept readings of ``stream``, each on its own keyframe, as factors (with the
        pose prior, for the beacon); and the sightings (keyframe, landmark, range m,
        bearing rad, their variances)."""
        g = _gtsam()
        graph = g.NonlinearFactorGraph()
        if stream == "beacon":
            for f in builder.priors(self._pose0):
                graph.add(f)
        else:
            builder.landmarks_added = set()
        identity = g.Pose2()
        sightings = []
        for rd, kk, keep in zip(self.recorder.readings, k_read, kept, strict=True):
            if not keep or rd[1] != stream:
                continue
            factors = builder.reading(int(kk), identity, rd)
            for f in factors:
                graph.add(f)
            if factors and rd[1] == "landmark_obs":
                d = rd[2]
                r = float(d["range"])
                vr, vb = landmark_variances(
                    builder.landmark["params"], r, builder.landmark["params"].fix_var_factor
                )
                sightings.append((kk, int(d["landmark_id"]), r, float(d["bearing"]), vr, vb))
        return graph, np.array(sightings, dtype=float).reshape(-1, 6)

    def _optimise(self, graph, values):
        """Levenberg-Marquardt (GTSAM's) from ``values``."""
        g, gp = _gtsam(), self.graph_params
        lm = g.LevenbergMarquardtParams()
        lm.setMaxIterations(gp.max_iterations)
        lm.setRelativeErrorTol(gp.relative_tolerance)
        opt = g.LevenbergMarquardtOptimizer(graph, values, lm)
        out = opt.optimize()
        self.iterations += opt.iterations()
        return out


def _landmark_std(landmarks) -> dict[int, tuple[float, float]]:
    if isinstance(landmarks, pd.DataFrame) and {"std_x", "std_y"} <= set(landmarks.columns):
        return {
            int(i): (float(a), float(b))
            for i, a, b in landmarks[["landmark_id", "std_x", "std_y"]].itertuples(index=False)
        }
    return {}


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


# --- incremental ------------------------------------------------------------------------------
@register_method("isam2")
class ISAM2Smoother(BatchSmoother):
    """The same factor graph grown as the robot drives and updated by iSAM2 (online).

    At every reading, the motion since the last keyframe becomes a new keyframe when it
    passes the keyframe thresholds; the reading's factors go in, and iSAM2 updates the
    affected part of the solution. The pose reported between readings is the latest
    keyframe's estimate carried by the dead-reckoned motion since. Online, the motion's
    calibration is the filter's as it goes (its bias estimate, unit scales): the
    alternation of the batch needs the whole log.
    """

    def result(self, frame: pd.DataFrame) -> pd.DataFrame:
        return frame  # online: the rows as they were reported

    def start(self, t_s, pose0, cov0=None):
        super().start(t_s, pose0, cov0)
        g = _gtsam()
        self.recorder.steps.clear()
        self.recorder.still.clear()
        self.recorder.readings.clear()
        self.recorder.listener = self._on_reading
        self.builder = _GraphBuilder(self.front, self.graph_params)
        self.isam = g.ISAM2()
        graph, values = g.NonlinearFactorGraph(), g.Values()
        for f in self.builder.priors(self._pose0):
            graph.add(f)
        values.insert(_X(0), _pose(g, self._pose0))
        self.isam.update(graph, values)
        self._key, self._key_step = 0, 0
        self._seen: set = set()
        self._kpose = self._pose0.copy()
        self._kcov = np.diag(np.square([self.front.params.initial_xy_std_m] * 2
                                       + [self.front.params.initial_theta_std_rad]))  # fmt: skip
        self._cal = self.builder.cal0.copy()
        self._cache = None
        self._now = None
        self.updates = 0
        self.factors = graph.size()

    def _since_key(self):
        """The steps since the last keyframe and their motion model at the current C."""
        n = len(self.recorder.steps)
        if self._cache is not None and self._cache[0] == n:
            return self._cache[1]
        s = _step_arrays(self.recorder.steps, self._key_step)
        motion = _Motion(s, self._cal, self.front.params)
        self._cache = (n, (s, motion))
        return s, motion

    def _on_reading(self, _kind):
        g, gp = _gtsam(), self.graph_params
        rd = self.recorder.readings[-1]
        s, motion = self._since_key()
        n = len(s["t"])
        graph, values = g.NonlinearFactorGraph(), g.Values()
        travel = float(np.abs(s["dP"]).sum())
        turn = float(np.abs(s["w"] * s["dt"]).sum())
        if n and (travel >= gp.keyframe_travel_m or turn >= gp.keyframe_turn_rad):
            r, cov = motion.relative(0, n), motion.covariance(0, n)
            graph.add(self.builder.odometry(self._key, self._key + 1, r[0], cov[0]))
            values.insert(_X(self._key + 1), _pose(g, self.front.pose))
            self._key += 1
            self._key_step += n
            self._seen = set()
            n = 0
            s, motion = self._since_key()
        t = rd[0] - (self.builder.latency_s if rd[1] == "beacon" else 0.0)
        t_steps = s["t"]
        i = int(np.searchsorted(t_steps, t + 1e-9, side="right")) if n else 0
        off = _pose(g, motion.relative(0, i)[0]) if n else g.Pose2()
        target = (rd[1], _target(rd))
        if not (gp.one_reading_per_keyframe and target in self._seen):
            self._seen.add(target)
            for f in self.builder.reading(self._key, off, rd):
                graph.add(f)
        for j in self.builder.landmarks_added:
            if not self.isam.valueExists(_L(j)) and not values.exists(_L(j)):
                values.insert(_L(j), np.array(self.front.landmarks[j], dtype=float))
        if graph.size() == 0:
            return  # a reading thinned out at this keyframe: nothing new to solve
        self.isam.update(graph, values)
        self.updates += 1
        self.factors += graph.size()
        est = self.isam.calculateEstimatePose2(_X(self._key))
        self._kpose = np.array([est.x(), est.y(), est.theta()])
        self._kcov = self.isam.marginalCovariance(_X(self._key))
        self._cal = np.array([self.front.gyro_bias_rad_s, 1.0, 1.0])
        self._cache = None

    def _current(self) -> tuple[np.ndarray, np.ndarray]:
        """Pose and room-frame covariance now: the last reported ones (or, after an
        update, the keyframe's) carried by the steps since, one at a time, so a message
        costs its own steps, not all those since the keyframe (the same propagation as
        :class:`_Motion`'s sums, step by step)."""
        n, now = len(self.recorder.steps), self._now
        if now is not None and now[:2] == (n, self.updates):
            return now[2], now[3]
        if now is None or now[1] != self.updates:
            R = _rot3(self._kpose[2])[0]
            base, pose, P = self._key_step, self._kpose, R @ self._kcov @ R.T
        else:
            base, pose, P = now[0], now[2], now[3]
        b, kv, kw = self._cal
        x = np.array([*pose, b])
        for _t, dt, dP, w, gyro, q_th, *_ in self.recorder.steps[base:n]:
            # one step at a time, P <- F P F^T + Q (the filter's own step and noise)
            w = w if gyro else kw * w
            x_new, F, g = unicycle_step(x, dt, kv * dP, w, bool(gyro))
            Q = process_noise(self.front.params, x, x_new, dt, kv * dP, q_th, g)
            F3 = F[:3, :3]
            P = F3 @ P @ F3.T + Q[:3, :3]
            x = x_new
        pose = x[:3]
        self._now = (n, self.updates, pose, P)
        return pose, P

    @property
    def pose(self):
        return self._current()[0].copy()

    @property
    def cov(self):
        return self._current()[1].copy()
