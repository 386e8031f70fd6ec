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

Every factor is GTSAM's own (a Python factor is called back per factor per iteration
and copies the graph's values each time: a hundred of them made a solve four times
slower). A beacon fix whose heading is ambiguous is GTSAM's known-landmark factor: the
fixed point seen at the lever arm of the sensor's mount, heading free.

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
from .ekf import (
    BeaconErrorParams,
    BeaconGeometryParams,
    EKFParams,
    OdometryScaleParams,
    process_noise,
    unicycle_step,
)
from .noise import beacon_variances, landmark_variances, resolve
from .recommended import FIDUCIAL_COLUMNS

__all__ = ["BatchSmoother", "GraphParams", "ISAM2Smoother", "frame_chain", "sensor_model"]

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


def _key(c: str, j: int) -> int:
    """GTSAM's key of variable ``c`` ``j`` (``gtsam.symbol``'s bits, without its call)."""
    return (ord(c) << 56) | j


def _X(k):
    return _key("x", k)


def _L(j):
    return _key("l", j)


def _F(j):
    return _key("f", j)


def _G():
    return _key("g", 0)


def _O():
    return _key("o", 0)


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
    scale_std: float = OdometryScaleParams().std
    """Prior std of the odometry's speed and turn scales around 1: the coloured filter's
    ``odometry_scales`` prior (10 %). UMBmark calibrates the wheels' ratio and the
    wheelbase, not their mean size (the simulated lab robot's is 4.5 % small), and
    velocity commands overstate the motion by about that much (Leung et al. 2011)."""
    mount_yaw_std_rad: float = math.radians(3.0)
    """Prior std of the yaw of a mount the log does not state, around the one it assumes:
    a camera mounted by eye points within a few degrees of ahead."""
    range_offset_std_m: float = 0.05
    """Prior std of the landmark sensor's range offset around 0, solved from every log with
    sightings: a camera that ranges to a cylinder's face reads its radius short (MRCLAM's
    barcoded tubes, about 5 cm); a laser's offset is its calibration residual."""
    beacon_errors: BeaconErrorParams | None = field(default_factory=BeaconErrorParams)
    """Northstar's slowly varying frame error as a chain of graph variables, with the
    coloured filter's own settings (``beacon_error``: correlation length, white share,
    offset priors); None takes every fix as independent."""
    beacon_geometry: BeaconGeometryParams | None = field(default_factory=BeaconGeometryParams)
    """The frame's errors that grow with distance from the projector (scale and heading
    gradient, thesis-appendix Eq. B1-B2, the coloured filter's ``beacon_geometry``) as
    one more variable, entering every variable of the chain; None leaves them out."""
    frame_node_travel_m: float = 0.125
    """Travel between two variables of that chain: a quarter of its correlation length,
    so the error held constant between them moves by at most a few per cent of its std."""
    motion_floor_std: tuple[float, float] = (1e-4, 1e-4)
    """Smallest std (m, rad) of an odometry factor: a stop's zero motion is exact in
    the filter's model; the floor keeps the graph well conditioned."""
    relative_tolerance: float = 1e-5
    """Stop once a round lowers the graph's error by less than this fraction (and the
    calibration has settled)."""
    calibration_rounds: int = 15
    """Rounds at most. A round is one Levenberg-Marquardt iteration of the graph at the
    current calibration, then the calibration ``C`` and the landmark sensor's given the
    poses: the two converge together, each round costing one linear solve."""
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


# --- factors ---------------------------------------------------------------------------------
def _gaussian(cov):
    return _gtsam().noiseModel.Gaussian.Covariance(np.asarray(cov, dtype=float))


def _robust(cov, k: float):
    g = _gtsam()
    return g.noiseModel.Robust.Create(g.noiseModel.mEstimator.Huber.Create(k), _gaussian(cov))


def landmark_rows(sensor, off, off_cov, r, b, vr, vb):
    """Sightings as the bearing-range factors of the keyframes they hang on.

    A sighting (range ``r`` m, bearing ``b`` rad, their variances ``vr``, ``vb``) taken
    ``off`` (n, 3: the dead-reckoned motion from the keyframe, covariance ``off_cov``
    (n, 3, 3) in the keyframe's frame) after its keyframe, by a sensor mounted at
    ``sensor[:3]`` (x m, y m, yaw rad) that reads ``sensor[3]`` m short: the point it
    saw, in polar form from the keyframe, and its covariance (bearing, range), the
    reading's and the offset's moved through the geometry to first order.

    Returns (bearing rad, range m, covariance (n, 2, 2), usable): a point within 1 mm of
    the keyframe has no bearing.
    """
    mx, my, mth, r_off = sensor
    ox, oy, oth = off[:, 0], off[:, 1], off[:, 2]
    c, s = np.cos(oth), np.sin(oth)
    tx, ty, tth = ox + c * mx - s * my, oy + s * mx + c * my, oth + mth
    rr = r - r_off
    ct, st, cb, sb = np.cos(tth), np.sin(tth), np.cos(b), np.sin(b)
    qx, qy = rr * cb, rr * sb  # the point in the sensor's frame
    px, py = tx + ct * qx - st * qy, ty + st * qx + ct * qy  # ... in the keyframe's
    q2 = np.maximum(px * px + py * py, 1e-12)
    rb = np.sqrt(q2)
    n = len(r)
    dp = np.empty((n, 2, 2))  # d point / d (range, bearing)
    dp[:, 0, 0], dp[:, 0, 1] = ct * cb - st * sb, -rr * (ct * sb + st * cb)
    dp[:, 1, 0], dp[:, 1, 1] = st * cb + ct * sb, rr * (ct * cb - st * sb)
    Jo = np.zeros((n, 2, 3))  # d point / d offset
    Jo[:, 0, 0] = Jo[:, 1, 1] = 1.0
    Jo[:, 0, 2], Jo[:, 1, 2] = -(py - oy), px - ox
    Cp = dp * np.stack([vr * np.ones(n), vb * np.ones(n)], axis=1)[:, None, :] @ dp.transpose(
        0, 2, 1
    ) + Jo @ off_cov @ Jo.transpose(0, 2, 1)
    dpol = np.empty((n, 2, 2))  # d (bearing, range) / d point
    dpol[:, 0, 0], dpol[:, 0, 1] = -py / q2, px / q2
    dpol[:, 1, 0], dpol[:, 1, 1] = px / rb, py / rb
    return np.arctan2(py, px), rb, dpol @ Cp @ dpol.transpose(0, 2, 1), rb > 1e-3


def _sensor_in_keyframe(mount, off):
    """The sensor's pose (n, 3) in its keyframe's frame: the offset, then the mount."""
    c, s = np.cos(off[:, 2]), np.sin(off[:, 2])
    x = off[:, 0] + c * mount[0] - s * mount[1]
    y = off[:, 1] + s * mount[0] + c * mount[1]
    return np.column_stack([x, y, off[:, 2] + mount[2]])


def _offset_jacobian(off, t) -> np.ndarray:
    """d (a point ``t`` (n, 2) of the keyframe's frame, or the keyframe's pose) / d the
    offset ``off`` (n, 3): the point moves with the offset and turns about its start."""
    n = len(off)
    J = np.zeros((n, 3, 3))
    J[:, 0, 0] = J[:, 1, 1] = J[:, 2, 2] = 1.0
    J[:, 0, 2], J[:, 1, 2] = -(t[:, 1] - off[:, 1]), t[:, 0] - off[:, 0]
    return J


def beacon_rows(mount, off, off_cov, z, v):
    """Beacon fixes as pose priors on the keyframes they hang on.

    A fix ``z`` (n, 3: the sensor's x, y and resolved heading in the room, room-frame
    variances ``v``) taken ``off`` after its keyframe (as :func:`landmark_rows`) by a
    sensor mounted at ``mount``: the keyframe pose it implies, ``X = Z (off M)^-1``, and
    that pose's covariance in its own frame (the prior's error frame), the room-frame
    variances moved through the lever arm and the offset's covariance added.
    """
    T = _sensor_in_keyframe(mount, off)
    th = z[:, 2] - T[:, 2]
    c, s = np.cos(th), np.sin(th)
    ux, uy = -(c * T[:, 0] - s * T[:, 1]), -(s * T[:, 0] + c * T[:, 1])  # X - Z, room frame
    n = len(z)
    A = np.zeros((n, 3, 3))
    A[:, 0, 0] = A[:, 1, 1] = A[:, 2, 2] = 1.0
    A[:, 0, 2], A[:, 1, 2] = -uy, ux
    R = _rot3(-th)
    RA = R @ A
    J = _offset_jacobian(off, np.zeros((n, 2)))
    J[:, 0, 2], J[:, 1, 2] = off[:, 1], -off[:, 0]  # the keyframe, the offset before it
    cov = (RA * v[:, None, :]) @ RA.transpose(0, 2, 1) + J @ off_cov @ J.transpose(0, 2, 1)
    return np.column_stack([z[:, 0] + ux, z[:, 1] + uy, th]), cov


def position_fix_rows(mount, off, off_cov, z, v, heading):
    """Fixes whose heading is ambiguous, as GTSAM's known-landmark factor on the
    keyframe: the fix (room) seen at the sensor's place ``t`` (keyframe frame), error
    ``X^-1 z - t`` in the keyframe's frame; the room-frame variances turned into that
    frame at ``heading`` (the filter's: a heading error turns the ellipse, not its mean)
    and the offset's covariance added. Returns ``t`` (n, 2) and the covariance (n, 2, 2).
    """
    T = _sensor_in_keyframe(mount, off)
    R = _rot3(-heading)[:, :2, :2]
    J = _offset_jacobian(off, T[:, :2])[:, :2, :]
    cov = (R * v[:, None, :2]) @ R.transpose(0, 2, 1) + J @ off_cov @ J.transpose(0, 2, 1)
    return T[:, :2], cov


def frame_chain(d, slow, offset, corr_length_m):
    """Northstar's frame error at the chain's n variables as GTSAM factors' variances.

    The error at variable j is ``o + s_j``: ``o`` constant (the frame's offsets, variance
    ``offset`` (3,): x, y, heading), ``s_j`` Gauss-Markov in travel (variance ``slow``
    (n, 3) at j, correlation ``exp(-d / corr_length_m)`` over travel ``d``), as the
    coloured filter's ``beacon_error`` block has it. As a chain (AR(1)) of stationary
    variance ``sigma^2 = slow + offset`` and the same correlation over each link ``d_j``,
    ``phi = (slow e^{-d/L} + offset) / sigma^2``, its density is exactly that of
    between-factors ``e_{j+1} - e_j`` of variance ``sigma^2 (1 - phi^2) / phi`` and a
    prior on each variable of precision ``(1 - phi) / (2 sigma^2 (1 + phi))`` from each
    of its links, plus ``1 / (2 sigma^2)`` at both ends of the chain (expand the AR(1)'s
    quadratic form). Returns the priors' variances (n, 3) and the links' (n - 1, 3).
    """
    slow = np.atleast_2d(slow)
    offset = np.asarray(offset, dtype=float)
    link = np.sqrt(slow[:-1] * slow[1:])
    var = link + offset
    phi = (link * np.exp(-np.asarray(d, dtype=float) / corr_length_m)[:, None] + offset) / var
    phi = np.clip(phi, 1e-12, 1.0 - 1e-9)
    half = (1.0 - phi) / (2.0 * var * (1.0 + phi))
    info = np.zeros_like(slow)
    info[:-1] += half
    info[1:] += half
    info[0] += 0.5 / (slow[0] + offset)
    info[-1] += 0.5 / (slow[-1] + offset)
    return 1.0 / info, var * (1.0 - phi * phi) / phi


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
        k_sd = params.scale_std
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

    def odometry(self, ki, kj, rel, cov) -> list:
        """The motions from keyframes ``ki`` to ``kj`` (arrays), measured ``rel`` (n, 3:
        x, y, theta in ki's frame) with covariances ``cov`` (n, 3, 3): GTSAM's
        between-factors."""
        g = _gtsam()
        fl = np.square([*self.p.motion_floor_std[:1]] * 2 + [self.p.motion_floor_std[1]])
        cov = cov + np.diag(fl)
        B, P, G = g.BetweenFactorPose2, g.Pose2, g.noiseModel.Gaussian.Covariance
        return [
            B(_X(a), _X(b), P(*r), G(c))
            for a, b, r, c in zip(np.asarray(ki).tolist(), np.asarray(kj).tolist(),
                                  rel.tolist(), cov, strict=True)
        ]  # fmt: skip

    def sightings(self, k, off, off_cov, d) -> list:
        """Bearing-range factors of sightings (``d``: arrays ``landmark_id``, ``range``,
        ``bearing``) from keyframes ``k`` (:func:`landmark_rows`), and a prior on each
        landmark the first time it is seen."""
        g, lm = _gtsam(), self.landmark
        vr, vb = landmark_variances(lm["params"], d["range"], lm["params"].fix_var_factor)
        bearing, rng, cov, ok = landmark_rows(
            self.sensor, off, off_cov, d["range"], d["bearing"], vr, vb
        )
        rob = g.noiseModel.mEstimator.Huber.Create(self.p.huber_k)
        R, G = g.noiseModel.Robust.Create, g.noiseModel.Gaussian.Covariance
        out = []
        rows = zip(np.asarray(k)[ok].tolist(), d["landmark_id"][ok].tolist(),
                   bearing[ok].tolist(), rng[ok].tolist(), cov[ok], strict=True)  # fmt: skip
        for kk, j, be, ra, c in rows:
            out.append(g.BearingRangeFactor2D(_X(kk), _L(j), g.Rot2(be), ra, R(rob, G(c))))
            if j not in self.landmarks_added:
                self.landmarks_added.add(j)
                sd = self.std_map.get(j, (self.p.landmark_map_std_m,) * 2)
                xy = np.array(self.landmarks_map[j], dtype=float)
                out.append(g.PriorFactorPoint2(_L(j), xy, _gaussian(np.diag(np.square(sd)))))
        return out

    def fix_arrays(self, readings) -> dict:
        """Beacon fixes (the recorder's rows) as arrays: ``z`` (n, 3: x, y and the heading
        hypothesis the filter would take), room-frame variances ``v`` (n, 3), the filter's
        heading ``pred_th`` and whether the heading is left ``free`` (ambiguous)."""
        bp = self.beacon["params"]
        M = np.asarray(self.beacon["mount"], dtype=float)
        n = len(readings)
        z, v, pred_th = np.empty((n, 3)), np.empty((n, 3)), np.empty(n)
        free = np.zeros(n, dtype=bool)
        for i, (_, _, d, ekf_pose, ekf_th_var) in enumerate(readings):
            x, y, th = ekf_pose  # the sensor where the filter has it: its variances there,
            c, s = math.cos(th), math.sin(th)  # as the filter does (at the measured place,
            px, py = x + c * M[0] - s * M[1], y + s * M[0] + c * M[1]  # fixes that err
            v[i] = beacon_variances(bp.beacon, px, py, d, bp.fix_var_factor)  # towards the
            z_th, ambiguous = _resolve_heading(  # projector would count more)
                float(d["theta"]), th + M[2], ekf_th_var, v[i, 2], bp
            )
            z[i] = float(d["x"]), float(d["y"]), z_th
            pred_th[i] = th
            free[i] = ambiguous or not bp.use_beacon_heading
        return {"z": z, "v": v, "pred_th": pred_th, "free": free}

    def fixes(self, k, off, off_cov, fx, chain=None) -> list:
        """Factors of beacon fixes (``fx``: :meth:`fix_arrays`) from keyframes ``k``: a
        pose prior each (:func:`beacon_rows`), or, with ``chain`` (the frame variable of
        each fix, and its centre (n, 2)), a between-factor from that variable (the
        fix's slow error is the variable's, its white share the factor's); a
        known-landmark factor where the heading is ambiguous."""
        g = _gtsam()
        M = np.asarray(self.beacon["mount"], dtype=float)
        z, v, pred_th, free = fx["z"], fx["v"], fx["pred_th"], fx["free"]
        be = self.p.beacon_errors
        white = be.white_frac if (chain is not None and be is not None) else 1.0
        rob = g.noiseModel.mEstimator.Huber.Create(self.p.huber_k)
        R, G, P = g.noiseModel.Robust.Create, g.noiseModel.Gaussian.Covariance, g.Pose2
        out = []
        k = np.asarray(k)
        if free.any():  # heading free: the fix's whole variance, on its own
            t, cov = position_fix_rows(M, off[free], off_cov[free], z[free], v[free], pred_th[free])
            for kk, tt, zz, c in zip(k[free].tolist(), t, z[free, :2], cov, strict=True):
                out.append(g.KnownLandmarkFactorPose2(_X(kk), zz, tt, R(rob, G(c))))
        hd = ~free  # heading resolved
        Xz, cov = beacon_rows(M, off[hd], off_cov[hd], z[hd], white * v[hd])
        if chain is None:
            for kk, x, c in zip(k[hd].tolist(), Xz.tolist(), cov, strict=True):
                out.append(g.PriorFactorPose2(_X(kk), P(*x), R(rob, G(c))))
            return out
        node, centre = chain[0][hd], chain[1][hd]
        Xz[:, :2] -= centre  # the pose seen from the frame variable, T(c) E
        for kk, j, x, c in zip(k[hd].tolist(), node.tolist(), Xz.tolist(), cov, strict=True):
            out.append(g.BetweenFactorPose2(_F(j), _X(kk), P(*x), R(rob, G(c))))
        return out

    def frame_factors(self, centre, d, slow) -> list:
        """Northstar's frame error at the chain's variables: variable j is ``T(c_j) E_j``,
        ``E_j`` (x, y, heading; turning about ``c_j`` (n, 2), where its fixes are) the
        error of the fixes on it, with the sign that makes ``E_j T(-c_j) Xz`` the robot's
        pose for a fix that implies ``Xz``. As the coloured filter's blocks have it,

            -E_j = o + s_j + B_j (s, g),

        ``o`` the frame's constant offsets (a variable; prior ``offset_xy_std_m``,
        ``theta_offset_std_rad``), ``s_j`` the slow error (Gauss-Markov in travel ``d``
        (n - 1,) between variables, variance ``slow`` (n, 3): :func:`frame_chain`), and,
        with :attr:`GraphParams.beacon_geometry`, the error that the frame's scale ``s``
        and heading gradient ``g`` (a variable, prior Eq. B2) put at ``p = c_j``, Eq. B1
        to first order: ``B_j = [[p_x, -p_y^2 - D^2/4], [p_y, p_x p_y], [0, p_y]]``.
        Every one of these factors is linear in the variables' local coordinates, so
        each is a linear factor in GTSAM's linear container: priors on ``s_j`` and on its
        change over each link.
        """
        g, be, geo = _gtsam(), self.p.beacon_errors, self.p.beacon_geometry
        prior, link = frame_chain(d, slow, np.zeros(3), be.corr_length_m)
        V = g.noiseModel.Diagonal.Variances
        off = np.array([be.offset_xy_std_m**2] * 2 + [be.theta_offset_std_rad**2])
        out = [g.PriorFactorVector(_O(), np.zeros(3), V(off))]
        n = len(centre)
        B = np.zeros((n, 3, 2))
        if geo is not None:
            _, spacing = geo.geometry(self.meta)
            out.append(g.PriorFactorVector(_G(), np.zeros(2), V(np.square(geo.priors(self.meta)))))
            px, py = centre[:, 0], centre[:, 1]
            B[:, 0, 0], B[:, 0, 1] = px, -py * py - 0.25 * spacing**2
            B[:, 1, 0], B[:, 1, 1], B[:, 2, 1] = py, px * py, py
        eye = np.eye(3)

        def linear(blocks, var):
            lin = g.Values()
            args = []
            for key, A in blocks:
                if key == _O():
                    lin.insert(key, np.zeros(3))
                elif key == _G():
                    lin.insert(key, np.zeros(2))
                else:
                    lin.insert(key, g.Pose2(*centre[gtsam_index(key)], 0.0))
                args += [key, A]
            return g.LinearContainerFactor(g.JacobianFactor(*args, np.zeros(3), V(var)), lin)

        def gtsam_index(key):
            return int(g.Symbol(key).index())

        for j in range(n):
            blocks = [(_F(j), eye), (_O(), eye)] + ([(_G(), B[j])] if geo is not None else [])
            out.append(linear(blocks, prior[j]))
        for j in range(n - 1):
            blocks = [(_F(j), -eye), (_F(j + 1), eye)]
            if geo is not None:
                blocks.append((_G(), B[j + 1] - B[j]))
            out.append(linear(blocks, link[j]))
        return out

    def reading(self, key: int, offset, reading, offset_cov=None) -> list:
        """Factors of one reading seen from pose ``key`` through ``offset`` (the dead-
        reckoned motion from the keyframe to the reading, as a Pose2), with the
        offset's covariance (zero if None); a beacon fix as a pose prior of its own."""
        off = np.array([[offset.x(), offset.y(), offset.theta()]])
        oc = np.zeros((1, 3, 3)) if offset_cov is None else np.asarray(offset_cov)[None]
        d = reading[2]
        if reading[1] == "landmark_obs":
            j = int(d["landmark_id"])
            if j not in self.landmarks_map:
                return []
            arrays = {"landmark_id": np.array([j]), "range": np.array([float(d["range"])]),
                      "bearing": np.array([float(d["bearing"])])}  # fmt: skip
            return self.sightings([key], off, oc, arrays)
        return self.fixes([key], off, oc, self.fix_arrays([reading]))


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


def sensor_update(poses, landmarks, sightings, prior, prior_std, start, huber_k, steps=5):
    """The landmark sensor's calibration, mount (x m, y m, yaw rad) and range offset (m,
    read less true), that minimises, given the keyframe poses and the landmarks, the
    sightings' cost (Huber, as in the graph) and its prior (``prior``, ``prior_std``; a
    std of 0 holds that unknown at its prior): Gauss-Newton from ``start``, the Huber
    kernel as iteratively reweighted least squares. ``sightings`` rows are (landmark,
    range m, bearing rad, range variance, bearing variance), each seen from the robot's
    pose in that row of ``poses`` (n, 3). Returns the calibration and its covariance
    (4, 4)."""
    L = np.array([landmarks[int(j)] for j in sightings[:, 0]])
    r, b, vr, vb = sightings[:, 1], sightings[:, 2], sightings[:, 3], sightings[:, 4]
    X = poses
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
        _gtsam()  # imported when a graph is to be built, not within the timed solve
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
        keys = keyframes(s, gp)
        # each reading on the keyframe before it (a beacon's time stamp less its latency),
        # through the dead-reckoned motion since that keyframe
        stream = np.array([r[1] for r in rec.readings], dtype=object)
        lat = np.where(stream == "beacon", builder.latency_s, 0.0)
        t_read = np.array([r[0] for r in rec.readings], dtype=float) - lat
        i_read = np.maximum(np.searchsorted(t_pose, t_read + 1e-9, side="right") - 1, 0)
        k_read = np.searchsorted(keys, i_read, side="right") - 1
        kept = self._kept(k_read)
        motion = _Motion(s, builder.cal0, self.front.params)
        lm_ids = [int(r[2].get("landmark_id", -1)) for r in rec.readings]
        fix = np.flatnonzero(kept & (stream == "beacon"))
        mapped = np.isin(lm_ids, list(builder.landmarks_map))
        obs = np.flatnonzero(kept & (stream == "landmark_obs") & mapped)

        def offset(sel):
            a, b = keys[k_read[sel]], i_read[sel]
            return motion.relative(a, b), motion.covariance(a, b)

        fixed = g.NonlinearFactorGraph()
        values = g.Values()
        for f in builder.priors(self._pose0):
            fixed.add(f)
        for k, i in enumerate(keys):
            values.insert(_X(k), _pose(g, ekf_pose[i]))
        if len(fix):
            fx = builder.fix_arrays([rec.readings[n] for n in fix])
            chain = None
            # Northstar's fixes (no marker named) share its frame's slow error; a
            # fiducial's fixes err by marker (the filter's rule, choose_blocks)
            northstar = not any(c in rec.readings[fix[0]][2] for c in FIDUCIAL_COLUMNS)
            if gp.beacon_errors is not None and northstar:
                travel = np.concatenate([[0.0], np.cumsum(np.abs(s["dP"]))])[i_read[fix]]
                chain = self._frame_chain(builder, fx, travel, fixed, values)
            for f in builder.fixes(k_read[fix], *offset(fix), fx, chain):
                fixed.add(f)
        sight = {
            "landmark_id": np.array([lm_ids[n] for n in obs], dtype=int),
            "range": np.array([float(rec.readings[n][2]["range"]) for n in obs]),
            "bearing": np.array([float(rec.readings[n][2]["bearing"]) for n in obs]),
        }
        off_obs, oc_obs = offset(obs)
        for j in np.unique(sight["landmark_id"]).tolist():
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
            if r:
                motion = _Motion(s, cal, self.front.params)
            graph = g.NonlinearFactorGraph(fixed)
            rel, cov = motion.relative(keys[:-1], keys[1:]), motion.covariance(keys[:-1], keys[1:])
            n_k = len(keys)
            for f in builder.odometry(np.arange(n_k - 1), np.arange(1, n_k), rel, cov):
                graph.add(f)
            builder.landmarks_added = set()
            for f in builder.sightings(k_read[obs], off_obs, oc_obs, sight):
                graph.add(f)
            if not r:  # one fill-reducing ordering: every round's graph has the same shape
                ordering = g.Ordering.ColamdNonlinearFactorGraph(graph)
            values, gain = self._iterate(graph, values, ordering)
            kposes = _poses(values, n_k)
            new, self.calibration_cov = calibration_update(
                motion, keys, kposes, builder.cal0, builder.cal_prior_std, still,
                self.front.params.gyro_sample_std_rad_s,
            )  # fmt: skip
            z = np.concatenate([cal, builder.sensor])
            if len(obs):
                lms = {j: values.atPoint2(_L(j)) for j in builder.landmarks_added}
                vr, vb = landmark_variances(
                    builder.landmark["params"], sight["range"],
                    builder.landmark["params"].fix_var_factor,
                )  # fmt: skip
                one = np.ones(len(obs))
                rows = np.column_stack([sight["landmark_id"], sight["range"], sight["bearing"],
                                        vr * one, vb * one])  # fmt: skip
                m, self.sensor_cov = sensor_update(
                    _compose(kposes[k_read[obs]], off_obs), lms, rows, sensor0, ssd,
                    builder.sensor, gp.huber_k,
                )  # fmt: skip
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
            if change[0] < tol[0] and change[1:].max() < tol[1] and gain < gp.relative_tolerance:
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

    def _frame_chain(self, builder, fx, travel, graph, values):
        """Variables of Northstar's frame error along the log (one per
        :attr:`GraphParams.frame_node_travel_m` of travel, centred at the first fix on
        it), their factors added to ``graph`` and their start to ``values``; returns each
        fix's variable and centre, as :meth:`_GraphBuilder.fixes` takes them."""
        g, gp = _gtsam(), self.graph_params
        node = np.zeros(len(travel), dtype=int)
        first, last = [0], travel[0]
        for n in range(1, len(travel)):
            if travel[n] - last >= gp.frame_node_travel_m:
                first.append(n)
                last = travel[n]
            node[n] = len(first) - 1
        first = np.array(first)
        centre = fx["z"][first, :2]
        slow = (1.0 - gp.beacon_errors.white_frac) * fx["v"][first]
        for f in builder.frame_factors(centre, np.diff(travel[first]), slow):
            graph.add(f)
        for j, c in enumerate(centre.tolist()):
            values.insert(_F(j), g.Pose2(c[0], c[1], 0.0))
        values.insert(_O(), np.zeros(3))
        if gp.beacon_geometry is not None:
            values.insert(_G(), np.zeros(2))
        return node, centre[node]

    def _kept(self, k_read) -> np.ndarray:
        """Which readings go into the graph: one of each target per keyframe (see
        :attr:`GraphParams.one_reading_per_keyframe`)."""
        readings = self.recorder.readings
        if not self.graph_params.one_reading_per_keyframe:
            return np.ones(len(readings), dtype=bool)
        seen: set = set()
        keep = np.zeros(len(readings), dtype=bool)
        for n, (rd, k) in enumerate(zip(readings, k_read.tolist(), strict=True)):
            target = (k, rd[1], _target(rd))
            keep[n] = target not in seen
            seen.add(target)
        return keep

    def _iterate(self, graph, values, ordering):
        """One Levenberg-Marquardt iteration (GTSAM's) from ``values``, the variables
        eliminated in ``ordering``; the new values and the fraction of the graph's error
        it removed."""
        g = _gtsam()
        lm = g.LevenbergMarquardtParams()
        lm.setMaxIterations(1)
        lm.setOrdering(ordering)
        opt = g.LevenbergMarquardtOptimizer(graph, values, lm)
        before = opt.error()
        out = opt.optimize()
        self.iterations += opt.iterations()
        return out, (before - opt.error()) / max(before, 1e-300)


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
            for f in self.builder.odometry([self._key], [self._key + 1], r, cov):
                graph.add(f)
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
        off_cov = motion.covariance(0, i)[0] if n else None
        target = (rd[1], _target(rd))
        if not (gp.one_reading_per_keyframe and target in self._seen):
            self._seen.add(target)
            for f in self.builder.reading(self._key, off, rd, off_cov):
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
