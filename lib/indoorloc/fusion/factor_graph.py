"""Offline and incremental: the whole log as one factor graph, solved with GTSAM.

An online filter's estimate at time t uses only the past; for a log one already has,
every pose can use every reading. A *factor graph* states the problem as a product of
factors, each a function of a few *variables*, and its maximum is the estimate
(Dellaert & Kaess 2017, *Factor Graphs for Robot Perception*). Here:

variables
    ``X(k)``: the robot's pose (Pose2) at keyframe k; ``L(j)``: landmark j's position;
    ``C``: the calibration unknowns (gyro bias rad/s, odometry speed scale, odometry
    turn scale), one vector for the log (thesis Eq. 9: the bias is constant).
factors
    * *odometry* between consecutive keyframes: the wheels' travel and the gyro's turn
      integrated along the mid-point arc (thesis Eq. 3-7) from the filter's own inputs,
      with the filter's along-track, cross-track ("lateral slack") and heading noise
      summed over the steps; the relative pose is a function of ``C``, so the bias and
      scales are solved with the poses;
    * *standstill*: while the wheels report no motion the gyro reads its bias (the
      filter's zero-rate update), pooled per stop into one factor on ``C``;
    * *landmark sighting*: range and bearing from the sensor, through its mount, to a
      landmark of ``landmarks.csv`` (whose stated position std is the landmark's prior);
    * *beacon fix*: the sensor's pose in the room, through its mount, as a prior on the
      pose (Northstar's heading-sign flips resolved as the filter does);
    * robust (Huber) kernels on every absolute reading: one wild reading costs linearly,
      not quadratically.

Poses are *keyframes*, one every :attr:`GraphParams.keyframe_travel_m` of travel or
:attr:`GraphParams.keyframe_turn_rad` of turn, so that a 50 Hz log does not put fifty
variables a second into the graph; a reading between keyframes is attached to the last
one through the dead-reckoned motion since, and the output is carried from each keyframe
to every instant the filter reports the same way, covariance included.

``smoother`` solves the graph in batch, from the EKF's estimate, by Gauss-Newton with a
step-halving line search (GTSAM's own optimiser loop is thirty times slower per
iteration with Python factors; the linearisation and the sparse solve are GTSAM's), and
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

from .base import COV_COLUMNS, Estimator, method_class, register_method
from .ekf import EKFParams, process_noise, sensor_mount, unicycle_step

__all__ = ["BatchSmoother", "GraphParams", "ISAM2Smoother", "sensor_model"]

_CAL_STEP = (1e-4, 1e-4, 1e-4)
"""Finite-difference steps of (bias rad/s, speed scale, turn scale) for the odometry
factor's Jacobian in ``C``."""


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


def _c_key():
    return _gtsam().symbol("c", 0)


@dataclass(frozen=True)
class GraphParams:
    """Every tunable of the factor graph, with units and the reason for its default."""

    keyframe_travel_m: float = 0.05
    """A new pose variable after this much travel (mean of the wheels, turning counts):
    a tenth of a landmark's range error, so the keyframing costs nothing in accuracy."""
    keyframe_turn_rad: float = math.radians(3.0)
    """... or after this much turn: a tenth of a typical heading std between fixes."""
    one_reading_per_keyframe: bool = True
    """Keep one reading of each landmark or marker per keyframe. A sensor that repeats
    one error while the robot stands or creeps (a fiducial seen from one viewpoint,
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
    motion_floor_std: tuple[float, float] = (1e-4, 1e-4)
    """Smallest std (m, rad) of an odometry factor: a stop's zero motion is exact in
    the filter's model; the floor keeps the graph well conditioned."""
    max_iterations: int = 30
    relative_tolerance: float = 1e-6
    """Stop when an iteration lowers the graph's error by less than this fraction."""
    front_end: str = "ekf"
    """The filter that supplies the motion inputs, the initial estimate and the
    heading-flip decisions."""
    ekf_params: EKFParams | None = None
    """Noise of the motion and of the readings (None: :class:`EKFParams`' defaults)."""
    front_end_kwargs: dict = field(default_factory=dict)


def sensor_model(meta: dict, stream: str, params: EKFParams) -> dict:
    """Mount and noise of the sensor behind ``stream``: the ONE place the graph reads them.

    The mount from ``[sensors.<name>.mount]``; the noise from ``[sensors.<name>.noise]``
    (keys of the one-estimator schema: beacon ``xy_std_m``, ``theta_std_rad``;
    landmark_obs ``range_std_m``, ``range_rel_std``, ``bearing_std_rad``), else the
    filter's :class:`EKFParams`. A beacon's per-row ``var_*`` columns win over both.
    """
    sensors = (meta or {}).get("sensors", {})
    noise: dict = {}
    for name, s in sensors.items():
        if isinstance(s, dict) and s.get("stream", name) == stream and "noise" in s:
            noise = dict(s["noise"])
            break
    f = params.fix_var_factor
    out = {"mount": sensor_mount(meta, stream)}
    if stream == "beacon":
        out["xy_std_m"] = noise.get("xy_std_m")
        out["theta_std_rad"] = noise.get("theta_std_rad")
    else:
        out["range_std_m"] = noise.get("range_std_m", params.landmark_range_std_m)
        out["range_rel_std"] = noise.get("range_rel_std", params.landmark_range_rel)
        out["bearing_std_rad"] = noise.get("bearing_std_rad", params.landmark_bearing_std_rad)
    out["var_factor"] = f
    return out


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


def keyframes(s: dict, p: GraphParams) -> np.ndarray:
    """Step indices (poses after that many steps) that become pose variables: the first,
    and one each time the travel or the turn since the last passes its threshold."""
    travel = np.concatenate([[0.0], np.cumsum(np.abs(s["dP"]))])
    turn = np.concatenate([[0.0], np.cumsum(np.abs(s["w"] * s["dt"]))])
    keys, last_d, last_t = [0], 0.0, 0.0
    for i in range(1, len(travel)):
        if travel[i] - last_d >= p.keyframe_travel_m or turn[i] - last_t >= p.keyframe_turn_rad:
            keys.append(i)
            last_d, last_t = travel[i], turn[i]
    return np.array(keys, dtype=int)


# --- factors ---------------------------------------------------------------------------------
def _odometry_error(r0, J, c0):
    """Error of an odometry factor on (X_i, X_j, C): the measured relative pose, a
    function of the calibration to first order, against the poses' relative pose."""

    def error(this, values, H):
        ki, kj, kc = this.keys()
        xi, xj, c = values.atPose2(ki), values.atPose2(kj), values.atVector(kc)
        ci, si = math.cos(xi.theta()), math.sin(xi.theta())
        dx, dy = xj.x() - xi.x(), xj.y() - xi.y()
        hx, hy = ci * dx + si * dy, -si * dx + ci * dy
        pred = r0 + J @ (c - c0)
        dth = xj.theta() - xi.theta() - pred[2]
        e = np.array([hx - pred[0], hy - pred[1], (dth + math.pi) % (2 * math.pi) - math.pi])
        if H is not None:
            cd, sd = math.cos(xj.theta() - xi.theta()), math.sin(xj.theta() - xi.theta())
            H[0] = np.array([[-1.0, 0.0, hy], [0.0, -1.0, -hx], [0.0, 0.0, -1.0]])
            H[1] = np.array([[cd, -sd, 0.0], [sd, cd, 0.0], [0.0, 0.0, 1.0]])
            H[2] = -J
        return e

    return error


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
        self.landmarks_added: set[int] = set()

    def priors(self, pose0) -> list:
        g, ep, p = _gtsam(), self.ekf_params, self.p
        sd = [ep.initial_xy_std_m, ep.initial_xy_std_m, ep.initial_theta_std_rad]
        commands = (self.meta.get("source") or {}).get("odometry_is_commands")
        k_sd = p.command_scale_std if commands else p.scale_std
        c_sd = [ep.initial_bias_std_rad_s, k_sd, k_sd]
        return [
            g.PriorFactorPose2(_X(0), g.Pose2(*pose0), _gaussian(np.diag(np.square(sd)))),
            g.PriorFactorVector(_c_key(), self.cal0, _gaussian(np.diag(np.square(c_sd)))),
        ]

    def odometry(self, ki, kj, r0, J, cov, c0) -> object:
        g = _gtsam()
        fl = np.square([*self.p.motion_floor_std[:1]] * 2 + [self.p.motion_floor_std[1]])
        model = _gaussian(cov + np.diag(fl))
        return g.CustomFactor(model, [_X(ki), _X(kj), _c_key()], _odometry_error(r0, J, c0))

    def standstill(self, samples) -> object:
        """One factor on the bias from a run of standstill gyro samples: their mean, with
        the std of one sample over the square root of their number (the zero-rate
        update's measurement, pooled)."""
        g = _gtsam()
        w = np.array([s[1] for s in samples])
        sd = self.ekf_params.gyro_sample_std_rad_s / math.sqrt(len(w))
        return g.CustomFactor(
            g.noiseModel.Isotropic.Sigma(1, sd), [_c_key()], _bias_error(float(w.mean()))
        )

    def reading(self, key: int, offset, reading) -> list:
        """Factors of one reading seen from pose ``key`` through ``offset`` (the dead-
        reckoned motion from the keyframe to the reading, as a Pose2)."""
        _, stream, d, ekf_pose, ekf_th_var = reading
        if stream == "landmark_obs":
            return self._landmark(key, offset, d)
        return self._beacon(key, offset, d, ekf_pose, ekf_th_var)

    def _landmark(self, key, offset, d) -> list:
        g, lm = _gtsam(), self.landmark
        j = int(d["landmark_id"])
        if j not in self.landmarks_map:
            return []
        T = offset.compose(g.Pose2(*lm["mount"]))
        r, b = float(d["range"]), float(d["bearing"])
        pb = T.transformFrom(np.array([r * math.cos(b), r * math.sin(b)]))
        rb = math.hypot(pb[0], pb[1])
        if rb < 1e-3:
            return []
        sr = max(lm["range_std_m"], lm["range_rel_std"] * r)
        Rs = lm["var_factor"] * np.diag([sr * sr, lm["bearing_std_rad"] ** 2])
        # (range, bearing) in the sensor -> point in the base -> (bearing, range) from the base
        dps = np.array([[math.cos(b), -r * math.sin(b)], [math.sin(b), r * math.cos(b)]])
        ct, st = math.cos(T.theta()), math.sin(T.theta())
        dpb = np.array([[ct, -st], [st, ct]]) @ dps
        dpol = np.array([[-pb[1] / rb**2, pb[0] / rb**2], [pb[0] / rb, pb[1] / rb]])
        Jm = dpol @ dpb
        out = [
            g.BearingRangeFactor2D(
                _X(key), _L(j), g.Rot2(math.atan2(pb[1], pb[0])), rb,
                _robust(Jm @ Rs @ Jm.T, self.p.huber_k),
            )
        ]  # fmt: skip
        if j not in self.landmarks_added:
            self.landmarks_added.add(j)
            sd = self.std_map.get(j, (self.p.landmark_map_std_m,) * 2)
            xy = np.array(self.landmarks_map[j], dtype=float)
            out.append(g.PriorFactorPoint2(_L(j), xy, _gaussian(np.diag(np.square(sd)))))
        return out

    def _beacon(self, key, offset, d, ekf_pose, ekf_th_var) -> list:
        g, bn, ep = _gtsam(), self.beacon, self.ekf_params
        M = g.Pose2(*bn["mount"])
        T = offset.compose(M)
        zx, zy = float(d["x"]), float(d["y"])
        predicted = _pose(g, ekf_pose).compose(M)  # the sensor where the filter has it
        if "var_x" in d:
            vx, vy, vth = float(d["var_x"]), float(d["var_y"]), float(d["var_theta"])
        else:
            # at the predicted point, as the filter does: at the measured one, fixes that
            # err towards the projector would count more and pull the track in
            sxy, sth = ep.beacon.std(predicted.x(), predicted.y())
            sxy = bn["xy_std_m"] if bn["xy_std_m"] is not None else sxy
            sth = bn["theta_std_rad"] if bn["theta_std_rad"] is not None else sth
            vx = vy = sxy * sxy
            vth = sth * sth
        z_th, ambiguous = _resolve_heading(
            float(d["theta"]), predicted.theta(), ekf_th_var, vth, ep
        )
        R = np.diag([vx, vy, vth]) * bn["var_factor"]
        if ambiguous or not ep.use_beacon_heading:
            return [g.CustomFactor(_robust(R[:2, :2], self.p.huber_k), [_X(key)],
                                   _fix_error(T, zx, zy, None))]  # fmt: skip
        return [g.CustomFactor(_robust(R, self.p.huber_k), [_X(key)], _fix_error(T, zx, zy, z_th))]


def _fix_error(T, zx: float, zy: float, z_th: float | None):
    """Error of a beacon fix on pose X: the sensor's room position (and heading, unless
    None) at X composed with ``T`` (mount and motion since the keyframe), against the fix.

    In the room frame, where the fix's variances are stated; a Pose2 prior's error would
    be Logmap(z^-1 x), whose position part a large heading error turns and stretches.
    """
    tx, ty, tth = T.x(), T.y(), T.theta()

    def error(this, values, H):
        x = values.atPose2(this.keys()[0])
        c, s = math.cos(x.theta()), math.sin(x.theta())
        ox, oy = c * tx - s * ty, s * tx + c * ty  # the lever arm in the room frame
        e = [x.x() + ox - zx, x.y() + oy - zy]
        J = [[c, -s, -oy], [s, c, ox]]
        if z_th is not None:
            e.append(math.remainder(x.theta() + tth - z_th, 2 * math.pi))
            J.append([0.0, 0.0, 1.0])
        if H is not None:
            H[0] = np.array(J)
        return np.array(e)

    return error


def _bias_error(mean_rad_s: float):
    def error(this, values, H):
        c = values.atVector(this.keys()[0])
        if H is not None:
            H[0] = np.array([[1.0, 0.0, 0.0]])
        return np.array([c[0] - mean_rad_s])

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
        self.iterations = 0
        self.factors = 0
        self.solve_s = math.nan
        """Seconds to build, solve and marginalise the graph (the filter's run excluded)."""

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
        builder.landmarks_map = self.front.landmarks
        keys = keyframes(s, gp)
        t_pose = np.concatenate([[self._t0], s["t"]])
        ekf_pose = np.vstack([self._pose0, s["ekf"]])
        cal = builder.cal0.copy()
        values = g.Values()
        for k, i in enumerate(keys):
            values.insert(_X(k), _pose(g, ekf_pose[i]))
        values.insert(_c_key(), cal)
        for _ in range(2):  # the odometry model, re-linearised once at the solved calibration
            motion = _Motion(s, cal, self.front.params)
            graph = self._graph(builder, motion, s, keys, t_pose, cal)
            for j in builder.landmarks_added:
                if not values.exists(_L(j)):
                    values.insert(_L(j), np.array(self.front.landmarks[j], dtype=float))
            values = self._optimise(graph, values)
            cal = values.atVector(_c_key())
        self.calibration_estimate = cal
        motion = _Motion(s, cal, self.front.params)
        marg = g.Marginals(graph, values)
        kposes = np.array([[values.atPose2(_X(k)).x(), values.atPose2(_X(k)).y(),
                            values.atPose2(_X(k)).theta()] for k in range(len(keys))])  # fmt: skip
        kcov = np.array([marg.marginalCovariance(_X(k)) for k in range(len(keys))])
        pose, P = _carry(motion, keys, kposes, kcov, t_pose, t_out)
        out = pd.DataFrame(
            np.column_stack([t_out, pose, P[:, 0, 0], P[:, 0, 1], P[:, 0, 2],
                             P[:, 1, 1], P[:, 1, 2], P[:, 2, 2]]),
            columns=["t", "x", "y", "theta", *COV_COLUMNS],
        )  # fmt: skip
        self.solve_s = time.perf_counter() - tic
        return out

    def _graph(self, builder, motion, s, keys, t_pose, cal):
        g = _gtsam()
        builder.landmarks_added = set()
        graph = g.NonlinearFactorGraph()
        for f in builder.priors(self._pose0):
            graph.add(f)
        r, J = motion.relative(keys[:-1], keys[1:]), motion.jacobian(keys[:-1], keys[1:])
        cov = motion.covariance(keys[:-1], keys[1:])
        for k in range(len(keys) - 1):
            graph.add(builder.odometry(k, k + 1, r[k], J[k], cov[k], cal))
        for run in _standstill_runs(self.recorder.still, self.front.params.gyro_timeout_s):
            graph.add(builder.standstill(run))
        readings = self.recorder.readings
        if readings:
            lat = np.array([builder.latency_s if r[1] == "beacon" else 0.0 for r in readings])
            t = np.array([r[0] for r in readings]) - lat
            i = np.maximum(np.searchsorted(t_pose, t + 1e-9, side="right") - 1, 0)
            k = np.searchsorted(keys, i, side="right") - 1
            off = motion.relative(keys[k], i)
            seen: set = set()
            for rd, kk, o in zip(readings, k, off, strict=True):
                target = (int(kk), rd[1], _target(rd))
                if self.graph_params.one_reading_per_keyframe and target in seen:
                    continue  # one reading of one target per keyframe (see GraphParams)
                seen.add(target)
                for f in builder.reading(int(kk), _pose(g, o), rd):
                    graph.add(f)
        self.factors = graph.size()
        return graph

    def _optimise(self, graph, values):
        """Gauss-Newton with step halving: GTSAM's linearisation and sparse solve."""
        err = graph.error(values)
        for _ in range(self.graph_params.max_iterations):
            self.iterations += 1
            delta = graph.linearize(values).optimize()
            step, new = 1.0, None
            while step > 1e-3:
                cand = values.retract(delta.scale(step))
                e = graph.error(cand)
                if e <= err:
                    new = cand
                    break
                step *= 0.5
            if new is None:
                break
            gain = err - e
            values, err = new, e
            if gain <= self.graph_params.relative_tolerance * max(err, 1e-12):
                break
        return values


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
    """Each output instant's pose (n, 3) and covariance (n, 3, 3, room frame), carried
    from the last keyframe before it by the dead-reckoned motion (its covariance added)."""
    i = np.clip(np.searchsorted(t_pose, t_out + 1e-9, side="right") - 1, 0, len(t_pose) - 1)
    k = np.searchsorted(keys, i, side="right") - 1
    rel = motion.relative(keys[k], i)
    Q = motion.covariance(keys[k], i)
    th = kposes[k, 2]
    c, s = np.cos(th), np.sin(th)
    x = kposes[k, 0] + c * rel[:, 0] - s * rel[:, 1]
    y = kposes[k, 1] + s * rel[:, 0] + c * rel[:, 1]
    theta = np.remainder(th + rel[:, 2] + math.pi, 2 * math.pi) - math.pi
    R = _rot3(th)
    Pk = R @ kcov[k] @ R.transpose(0, 2, 1)  # body tangent -> room frame
    F = np.repeat(np.eye(3)[None], len(k), axis=0)
    F[:, 0, 2] = -(y - kposes[k, 1])
    F[:, 1, 2] = x - kposes[k, 0]
    P = F @ Pk @ F.transpose(0, 2, 1) + R @ Q @ R.transpose(0, 2, 1)
    return np.column_stack([x, y, theta]), P


# --- incremental ------------------------------------------------------------------------------
@register_method("isam2")
class ISAM2Smoother(BatchSmoother):
    """The same factor graph grown as the robot drives and updated by iSAM2 (online).

    At every reading, the motion since the last keyframe becomes a new keyframe when it
    passes the keyframe thresholds; the reading's factors go in, and iSAM2 updates the
    affected part of the solution. The pose reported between readings is the latest
    keyframe's estimate carried by the dead-reckoned motion since.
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
        values.insert(_c_key(), self.builder.cal0)
        self.isam.update(graph, values)
        self._key, self._key_step, self._still_done = 0, 0, 0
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
            r, J = motion.relative(0, n), motion.jacobian(0, n)
            cov = motion.covariance(0, n)
            graph.add(self.builder.odometry(self._key, self._key + 1, r[0], J[0], cov[0],
                                            self._cal))  # fmt: skip
            values.insert(_X(self._key + 1), _pose(g, self.front.pose))
            self._key += 1
            self._key_step += n
            self._seen = set()
            n = 0
            s, motion = self._since_key()
        runs = _standstill_runs(self.recorder.still[self._still_done :], math.inf)
        self._still_done = len(self.recorder.still)
        for run in runs:
            graph.add(self.builder.standstill(run))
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
        self._cal = self.isam.calculateEstimateVector(_c_key())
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
