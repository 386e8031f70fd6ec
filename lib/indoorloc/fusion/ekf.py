"""An extended Kalman filter that fuses wheels, gyro, beacon fixes and landmarks consistently.

Beyond the thesis (Sec. 4.6-4.7): instead of switching between sensors by distance from
home (methods 1 and 2), one filter weighs every sensor by a covariance that follows it.

State ``[x_m, y_m, theta_rad, gyro_bias_rad_s]``:

* **prediction** at every motion or gyro message, with the wheel travel held from the
  last wheel/odometry message and the heading rate from the gyro minus the estimated
  bias (the thesis's gyro error model, Eq. 9-11: a constant bias, here a slow random
  walk). Without a recent gyro sample the wheels' own yaw rate (Eq. 7-8) is used.
  Position follows the mid-point arc (Eq. 3-7, "midpoint" of
  :mod:`indoorloc.estimators.odometry`);
* **zero-rate update**: while the wheel encoders report no motion the robot cannot
  turn, so each gyro sample measures the bias directly (the thesis subtracts a bias
  measured at standstill, Sec. 4.3; here every stop refines it);
* **beacon fix** (Northstar, thesis Sec. 2.1.2.2): the sensor's x, y, theta in the room
  frame, through the sensor's mounting pose, with the log's ``var_*`` columns as R when
  present, else :class:`BeaconNoise` (noise grows with distance from the projector,
  Sec. 4.7). Northstar's heading-sign ambiguity (Sec. 4.7.2) is met by testing the
  reading's reflections and keeping the one nearest the prediction, or dropping the
  heading when two are equally plausible. A fix stamped ``latency_s`` after it was
  taken (``[sensors.<beacon>.params]`` in meta.toml) is carried forward by the
  dead-reckoned motion since, rather than applied to the wrong pose;
* **landmark** range and bearing from the sensor's mounting pose, against the map
  (``landmarks.csv``, passed as ``landmarks``).

Every update is chi-square gated at the measurement's degrees of freedom, uses the
Joseph form (filterpy's shape), keeps P symmetric, wraps angles in the state and in the
innovation, and records its normalised innovation squared (NIS) in :attr:`EKF.nis_log`.
After :attr:`EKFParams.reacquire_after` gated-out fixes in a row the filter is lost
(kidnapped) and restarts from the fix. The log's ``[calibration]`` table (wheel scales,
epsilon, gyro bias and scale) is applied to the inputs. An unknown mounting yaw is found
by :func:`calibrate_mount_yaw` (a calibration step) or carried as a state by
:class:`ColouredBeaconEKF`, which also models Northstar's slowly varying errors;
:class:`ThinnedColouredEKF` (``ekf_coloured_thinned``) also spaces the fixes it applies
by wheel travel (:attr:`EKFParams.min_fix_travel_m`), an online measurement policy for
fixes whose errors are shared from one to the next.

Real logs (the "Real robots" chapter): odometry that holds velocity *commands* (``[source]
odometry_is_commands``) gets the looser ``command_*`` motion noise; their delay and scales
are estimated from the log's landmark sightings by :func:`calibrate_commands` (a
calibration step) and, over the run, as states of :class:`ScaleEKF`, which also carries
the camera's range scale. Sensors whose successive readings share their error are
weighed by ``fix_var_factor`` (:data:`SCALE_EKF_PARAMS`).

The hot path (prediction, zero-rate update) is written in plain floats on the ten
distinct entries of P: numpy's per-call overhead (~1 us) would cost more than the whole
4x4 arithmetic. :class:`FilterpyEKF` runs the same equations through
``filterpy.kalman.ExtendedKalmanFilter`` and can carry a gyro scale-factor state; the
tests check that the two agree.
"""

from __future__ import annotations

import bisect
import math
import warnings
from collections import deque
from dataclasses import dataclass, field, replace

import numpy as np
import pandas as pd
from filterpy.kalman import ExtendedKalmanFilter
from scipy.stats import chi2

from ..geometry import wrap_angle
from ..logs.sensors import sensor_mount, sensor_param
from .base import MOTION, Estimator, register_method
from .motion_input import STATIONARY_SPEED_M_S, WHEEL_TIMEOUT_S, MotionInput
from .noise import beacon_variances, landmark_variances, resolve
from .odometry import Calibration

__all__ = [
    "EKF",
    "SCALE_EKF_PARAMS",
    "THINNED_FIX_PARAMS",
    "BeaconErrorParams",
    "BeaconNoise",
    "ColouredBeaconEKF",
    "EKFParams",
    "FilterpyEKF",
    "GyroScaleParams",
    "OdometryScaleParams",
    "ScaleEKF",
    "ThinnedColouredEKF",
    "beacon_model",
    "landmark_model",
    "process_noise",
    "sensor_mount",
    "sensor_param",
    "unicycle_step",
]

TWO_PI = 2.0 * math.pi


def _wrap(a: float) -> float:
    # math on one float is ~20x cheaper than geometry.wrap_angle's numpy round trip
    return (a + math.pi) % TWO_PI - math.pi


@dataclass(frozen=True)
class BeaconNoise:
    """Standard deviation of a Northstar fix against distance from the projector origin.

    Thesis Sec. 4.7: about 5-6 cm and 2-5 deg within ~2 m of the origin; up to 9 cm /
    11 deg at 2 m and 40 cm / 22 deg at 2.5 m; errors start to grow past 1.8 m. A flat
    floor plus a quadratic rise past the knee matches those points.
    """

    xy_std_m: float = 0.06
    """Position std inside the optimum field (thesis: mean 6 cm within 2 m)."""
    theta_std_rad: float = math.radians(4.0)
    """Heading std inside the optimum field (thesis: mean 4 deg)."""
    knee_m: float = 1.8
    """Distance from the origin past which errors grow (thesis: 1.8 m)."""
    xy_growth_m_per_m2: float = 0.7
    """Quadratic growth: 0.06 + 0.7 * 0.7^2 = 0.40 m at 2.5 m (thesis: up to 40 cm)."""
    theta_growth_rad_per_m2: float = math.radians(37.0)
    """Quadratic growth: 4 + 37 * 0.49 = 22 deg at 2.5 m (thesis: up to 22 deg)."""
    origin_xy_m: tuple[float, float] = (0.0, 0.0)
    """Room point under the middle of the projector's two spots (the thesis's home)."""

    def std(self, x_m: float, y_m: float) -> tuple[float, float]:
        """(xy std m, theta std rad) for a detector at (x_m, y_m)."""
        d = np.hypot(x_m - self.origin_xy_m[0], y_m - self.origin_xy_m[1])
        e = np.maximum(0.0, d - self.knee_m) ** 2  # floats or arrays (particles, runs)
        return self.xy_std_m + self.xy_growth_m_per_m2 * e, (
            self.theta_std_rad + self.theta_growth_rad_per_m2 * e
        )


@dataclass(frozen=True)
class EKFParams:
    """Every tunable of :class:`EKF`, with units and the reason for its default."""

    travel_var_m2_per_m: float = 4e-4
    """Along-track variance per metre travelled: 2 cm after 1 m (wheel size error, slip)."""
    lateral_var_m2_per_m: float = 1e-4
    """Cross-track variance per metre (1 cm after 1 m): keeps P well conditioned."""
    travel_var_m2_per_s: float = 0.0
    """Along-track variance per second while moving: a speed sample's own white error
    (``[sensors.NAME.noise] v_std_m_s``, :func:`indoorloc.fusion.noise.per_second_var`)."""
    wheel_heading_var_rad2_per_s: float = 0.0
    """Heading variance per second from the wheels' yaw rate while moving (stated
    ``omega_std_rad_s``, as ``travel_var_m2_per_s``)."""
    gyro_rate_var_rad2_s: float = 1e-6
    """Heading random walk from the gyro (rad^2/s): ADXRS150's 0.05 deg/s/sqrt(Hz) is
    7.6e-7."""
    gyro_scale_var_per_rad: float = 1e-4
    """Heading variance per radian turned on the gyro: a 1 % scale-factor uncertainty
    left after calibration (Eq. 10), spread as a random walk in the angle turned."""
    wheel_heading_var_rad2_per_m: float = 1e-3
    """Heading variance per metre when the wheels give the yaw (no gyro): 1.8 deg/m."""
    wheel_heading_var_rad2_per_rad: float = 4e-3
    """Heading variance per radian turned on the wheels (wheelbase error, Eq. 8)."""
    bias_rw_var_rad2_s3: float = 1e-9
    """Bias random walk (rad/s)^2 per s: Eq. 9 says constant; a little freedom for drift."""
    gyro_sample_std_rad_s: float = 0.006
    """Std of one gyro sample (0.05 deg/s/sqrt(Hz) at ~50 Hz bandwidth): the zero-rate
    update's measurement noise."""
    gyro_timeout_s: float = 0.5
    """Use the wheels' yaw rate when the last gyro sample is older than this."""
    wheel_timeout_s: float = WHEEL_TIMEOUT_S
    """Hold the last wheel/odometry sample's speeds this long at most; past it the robot
    moves no further until the next sample, which then brings the gap's whole travel
    (:class:`~indoorloc.fusion.motion_input.MotionInput`)."""
    stationary_speed_m_s: float = STATIONARY_SPEED_M_S
    """Both wheels slower than this (or no tick) counts as standing still."""
    initial_xy_std_m: float = 0.02
    """Start pose is the surveyed home (thesis Sec. 4.9.3): 2 cm."""
    initial_theta_std_rad: float = math.radians(1.0)
    initial_bias_std_rad_s: float = math.radians(0.5)
    """Prior on the bias: the thesis measured 0.3 deg/s (Sec. 4.3)."""
    beacon: BeaconNoise = BeaconNoise()
    landmark_range_std_m: float = 0.05
    landmark_range_rel: float = 0.02
    """Range std is max(landmark_range_std_m, landmark_range_rel * range)."""
    landmark_bearing_std_rad: float = math.radians(2.0)
    gate_prob: float = 0.999
    """Chi-square gate: accept an innovation inside this quantile for its dof."""
    flip_axis_rad: float = 0.0
    """Northstar measures its heading in its own room frame (x from spot 1 to spot 2) and
    its sign error (Sec. 4.7.2) negates it there: theta -> 2 * axis - theta, axis 0."""
    flip_half_turn: bool = True
    """Also test theta + pi (a detector that swaps its two spots)."""
    reacquire_after: int = 10
    """After this many consecutive gated-out beacon fixes the filter is lost (kidnapped):
    reset the pose to the next fix."""
    beacon_latency_s: float | None = None
    """Age of a beacon fix when it is stamped (Northstar: up to 100 ms); None reads
    ``[sensors.<beacon>.params] latency_s`` from meta.toml, else 0."""
    use_beacon_heading: bool = True
    """False: beacon fixes update position only (used to calibrate a mounting yaw)."""
    fix_var_factor: float = 1.0
    """Multiplies the variance of every absolute update (beacon fix, landmark sighting).
    1 for a sensor whose errors are independent from one reading to the next (the
    simulator's); more for a real one whose successive readings share their error, which
    a filter that takes them as independent would overweight (:data:`SCALE_EKF_PARAMS`)."""
    min_fix_travel_m: float = 0.0
    """Apply a beacon fix only once the wheels have carried the robot this far (mean of
    the two wheels' absolute travel, so turning on the spot counts) since the last
    accepted fix; the first fix, and every fix while the last one was gated out (so a
    lost filter can reacquire), is always applied. 0 applies every fix. For a sensor
    whose fixes share their error at a place (Northstar's moving window and ceiling
    field), so that a stop does not hand the filter hundreds of copies of one bias."""
    command_travel_var_m2_per_m: float = 4e-3
    """Along-track variance per metre when the odometry holds velocity COMMANDS
    (``[source] odometry_is_commands``): a command is not a measurement of the motion
    (acceleration limits, slip, a calibrated but imperfect scale): 6 cm after 1 m."""
    command_lateral_var_m2_per_m: float = 1e-3
    """Cross-track variance per metre on commands (3 cm after 1 m)."""
    command_heading_var_rad2_per_m: float = 4e-2
    """Heading variance per metre on commands (11 deg/m): commanded turns are executed
    loosely, and there is no gyro to catch it."""
    command_heading_var_rad2_per_rad: float = 4e-2
    """Heading variance per radian turned on commands (a 20 % turn-rate error)."""


def beacon_model(x, mount) -> tuple[tuple[float, float, float], np.ndarray]:
    """Predicted beacon reading (sensor x, y, theta in the room) and its Jacobian (3, 4).

    The sensor sits at ``mount`` = (x_m, y_m, theta_rad) in the base frame.
    """
    mx, my, mt = mount
    c, s = math.cos(x[2]), math.sin(x[2])
    a, b = -(s * mx + c * my), c * mx - s * my  # d(sensor x, y)/d(theta)
    H = np.array([[1.0, 0.0, a, 0.0], [0.0, 1.0, b, 0.0], [0.0, 0.0, 1.0, 0.0]])
    return (x[0] + c * mx - s * my, x[1] + s * mx + c * my, _wrap(x[2] + mt)), H


def landmark_model(x, mount, landmark_xy) -> tuple[tuple[float, float], np.ndarray]:
    """Predicted range and bearing from the mounted sensor to a landmark, and H (2, 4)."""
    mx, my, mt = mount
    c, s = math.cos(x[2]), math.sin(x[2])
    a, b = -(s * mx + c * my), c * mx - s * my
    dx = landmark_xy[0] - (x[0] + c * mx - s * my)
    dy = landmark_xy[1] - (x[1] + s * mx + c * my)
    q = dx * dx + dy * dy
    r = math.sqrt(q)
    H = np.array(
        [
            [-dx / r, -dy / r, -(dx * a + dy * b) / r, 0.0],
            [dy / q, -dx / q, (dy * a - dx * b) / q - 1.0, 0.0],
        ]
    )
    return (r, _wrap(math.atan2(dy, dx) - x[2] - mt)), H


def unicycle_step(x, dt: float, dP: float, w: float, gyro: bool, scale_tau_s=None):
    """The prediction's mean and Jacobian for a state of 4 (or 5, with a gyro scale error).

    Heading increment ``(w - b) / (1 + s) dt`` with the gyro (``w`` its raw rate, thesis
    Eq. 10 solved for the true rate), ``w dt`` from the wheels; the position follows
    the mid-point heading. With ``scale_tau_s`` the scale error ``s`` is a first-order
    Gauss-Markov state (Eq. 11) of that time constant.

    Returns
    -------
    x_new : ndarray (n,)
    F : ndarray (n, n)
        d x_new / d x.
    g_th : ndarray (n,)
        d x_new / d(heading increment): how heading noise enters the state.
    """
    x = np.asarray(x, dtype=float)
    n = len(x)
    th, b = x[2], x[3]
    s = x[4] if n > 4 else 0.0
    if gyro:
        rate = (w - b) / (1.0 + s)
        dth_db, dth_ds = -dt / (1.0 + s), -rate * dt / (1.0 + s)
    else:
        rate, dth_db, dth_ds = w, 0.0, 0.0
    dth = rate * dt
    m = th + 0.5 * dth
    dx, dy = dP * math.cos(m), dP * math.sin(m)
    g_th = np.zeros(n)
    g_th[:3] = (-0.5 * dy, 0.5 * dx, 1.0)
    F = np.eye(n)
    F[0, 2], F[1, 2] = -dy, dx
    F[:, 3] += g_th * dth_db
    x_new = x.copy()
    x_new[:3] = (x[0] + dx, x[1] + dy, _wrap(th + dth))
    if n > 4:
        F[:, 4] += g_th * dth_ds
        phi = math.exp(-dt / scale_tau_s)
        F[4, 4] = phi
        x_new[4] = phi * s
    return x_new, F, g_th


def process_noise(p: EKFParams, x, x_new, dt: float, dP: float, q_th: float, g_th) -> np.ndarray:
    """Q of one prediction step (n, n): along/cross-track travel noise rotated by the
    mid-point heading, heading noise through ``g_th``, the bias random walk."""
    m = x[2] + 0.5 * _wrap(x_new[2] - x[2])
    c, s = math.cos(m), math.sin(m)
    G = np.zeros((len(x), 2))
    G[:2, 0] = (c, s)
    G[:2, 1] = (-s, c)
    qa = p.travel_var_m2_per_m * abs(dP) + (p.travel_var_m2_per_s * dt if dP else 0.0)
    Q = G @ np.diag([qa, p.lateral_var_m2_per_m * abs(dP)]) @ G.T
    Q += q_th * np.outer(g_th, g_th)
    Q[3, 3] += p.bias_rw_var_rad2_s3 * dt
    return Q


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
_EYE = {n: np.eye(n) for n in range(1, 11)}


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


@register_method("ekf")
class EKF(Estimator):
    """Extended Kalman filter on (x, y, theta, gyro bias); see the module docstring.

    Parameters
    ----------
    robot, meta
        As for every :class:`~indoorloc.fusion.base.Estimator`; sensor mounts from meta.
    params : EKFParams
        Noise and gating settings.
    landmarks : mapping id -> (x_m, y_m), or a DataFrame with landmark_id, x, y
        The map for ``landmark_obs`` messages (``landmarks.csv``).
    """

    n_state = 4
    requires_streams = (MOTION,)
    uses_landmark_map = True
    """:func:`~indoorloc.fusion.base.make` passes a log's landmarks.csv as ``landmarks``."""
    stream_order = ("odometry", "wheels", "gyro", "beacon", "landmark_obs")
    """At one instant: the wheels close their interval before the gyro sample opens the next."""

    def __init__(self, robot=None, meta=None, params: EKFParams | None = None, landmarks=None):
        super().__init__(robot, meta)
        p = params or EKFParams()
        if (self.meta.get("source") or {}).get("odometry_is_commands"):
            # commanded velocities, not wheel measurements: the looser motion noise
            p = replace(
                p,
                travel_var_m2_per_m=p.command_travel_var_m2_per_m,
                lateral_var_m2_per_m=p.command_lateral_var_m2_per_m,
                wheel_heading_var_rad2_per_m=p.command_heading_var_rad2_per_m,
                wheel_heading_var_rad2_per_rad=p.command_heading_var_rad2_per_rad,
            )
        self.params = resolve(self.meta, p)  # the log's stated noise wins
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

    # --- lifecycle ---------------------------------------------------------------------
    def start(self, t_s: float, pose0, cov0=None) -> None:
        p = self.params
        x, y, th = (float(v) for v in pose0)
        self._x = [x, y, _wrap(th), self.calibration["gyro_bias_rad_s"]]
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
        self._set_P(P)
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
        """Full state covariance (4, 4)."""
        return np.array(self._p)[_FULL_FROM_UPPER]

    @property
    def cov(self) -> np.ndarray:
        return self.P[:3, :3]

    def _set_P(self, P: np.ndarray) -> None:
        # the upper triangle of (P + P^T) / 2: symmetric by construction
        self._p = tuple((0.5 * (P + P.T)).ravel()[_UPPER].tolist())

    def _theta_var(self) -> float:
        return self._p[7]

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
        if self.motion.is_still(t_s):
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
        p = self.params
        x, y, th, b = self._x
        if gyro:
            dth, f23 = (w - b) * dt, -dt  # f23 = d(dth)/d(bias)
        else:
            dth, f23 = w * dt, 0.0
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
        # Q: along/cross-track travel noise rotated to the room frame; heading noise enters
        # x, y through the mid-point heading (dx/dth = -dy/2, dy/dth = dx/2).
        qa = p.travel_var_m2_per_m * abs(dP) + (p.travel_var_m2_per_s * dt if dP else 0.0)
        ql = p.lateral_var_m2_per_m * abs(dP)
        hx, hy = -0.5 * dy, 0.5 * dx
        n00 += qa * c * c + ql * s * s + q_th * hx * hx
        n01 += (qa - ql) * c * s + q_th * hx * hy
        n11 += qa * s * s + ql * c * c + q_th * hy * hy
        n02 += q_th * hx
        n12 += q_th * hy
        n22 += q_th
        self._p = (n00, n01, n02, n03, n11, n12, n13, n22, n23, p33 + p.bias_rw_var_rad2_s3 * dt)

    def _zero_rate_update(self, t_s: float, w_rad_s: float) -> None:
        """At standstill the gyro reads its bias: z = w, h(x) = b, H = e_3 (scalar update).

        For a scalar measurement with the optimal gain the Joseph form reduces exactly to
        P - c c^T / S (c = P e_3); that form is symmetric by construction.
        """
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
        p = self.params
        (px, py, pth), H = beacon_model(self._x, self.beacon_mount)
        px, py, pth, H = self._beacon_errors(px, py, pth, H)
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
        (sx, sy, _), _ = beacon_model(self._x, self.landmark_mount)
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

    def _beacon_errors(self, px, py, pth, H):
        """Add modelled beacon errors to the prediction (none here; see ColouredBeaconEKF)."""
        return px, py, pth, H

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
        self._x = [zx - (c * mx - s * my), zy - (s * mx + c * my), th, self._x[3]]
        P = self.P
        P[:3, :] = 0.0
        P[:, :3] = 0.0
        P[:3, :3] = R  # the fix becomes the prior; a flipped heading fails later and resets again
        self._set_P(P)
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
        """Predicted (range, bearing) of landmark ``lm`` and H (see :class:`ScaleEKF`)."""
        return landmark_model(self._x, self.landmark_mount, lm)

    def _update(self, t_s: float, stream: str, innov, H, R) -> bool:
        """Gated Joseph-form update with innovation ``innov`` (angles already wrapped)."""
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
        x = self._x
        self._x = [x[0] + dx[0], x[1] + dx[1], _wrap(x[2] + dx[2]), x[3] + dx[3]]
        IKH = _EYE[self.n_state] - K @ H
        self._set_P(IKH @ P @ IKH.T + K @ R @ K.T)
        return True

    # --- diagnostics -------------------------------------------------------------------
    def nis_frame(self) -> pd.DataFrame:
        """The NIS of every gated update: t, stream, nis, dof, accepted."""
        return pd.DataFrame(self.nis_log, columns=["t", "stream", "nis", "dof", "accepted"])


def _landmark_map(landmarks) -> dict[int, tuple[float, float]]:
    if landmarks is None:
        return {}
    if isinstance(landmarks, pd.DataFrame):
        return {
            int(i): (float(x), float(y))
            for i, x, y in landmarks[["landmark_id", "x", "y"]].itertuples(index=False)
        }
    return {int(k): (float(v[0]), float(v[1])) for k, v in dict(landmarks).items()}


class _StatePassingEKF(ExtendedKalmanFilter):
    """filterpy's EKF with a non-linear mean: ``predict(u)`` sets x to ``u`` = f(x)."""

    def predict_x(self, u=0):
        self.x = u


@dataclass(frozen=True)
class GyroScaleParams:
    """The gyro scale-factor error as a first-order Gauss-Markov state (thesis Eq. 10-11)."""

    std: float = 0.02
    """Stationary std of the scale error (2 %: a typical MEMS gyro's spec)."""
    time_constant_s: float = 1000.0
    """Correlation time T_s of Eq. 11: slow, a calibration error rather than noise."""


@register_method("ekf_filterpy")
class FilterpyEKF(EKF):
    """:class:`EKF`'s equations through ``filterpy.kalman.ExtendedKalmanFilter``.

    The reference the fast filter is tested against, the baseline of the speed benchmark,
    and the place for an optional fifth state: the gyro scale-factor error ``s`` of
    thesis Eq. 10, with ``omega = (omega_gyro - b) / (1 + s)``.
    """

    def __init__(
        self,
        robot=None,
        meta=None,
        params: EKFParams | None = None,
        landmarks=None,
        scale: GyroScaleParams | None = None,
    ):
        self.scale = scale
        self.n_state = 5 if scale else 4
        self.kf = _StatePassingEKF(self.n_state, 1)
        self.kf.x = np.zeros(self.n_state)
        super().__init__(robot, meta, params, landmarks)

    def start(self, t_s: float, pose0, cov0=None) -> None:
        self.kf.x = np.zeros(self.n_state)
        self.kf.P = np.eye(self.n_state)
        super().start(t_s, pose0, cov0)
        P = np.array(self.kf.P)
        P[4:, :] = 0.0
        P[:, 4:] = 0.0
        if self.scale:
            P[4, 4] = self.scale.std**2
        self.kf.P = P

    # state and covariance live in the filterpy object
    @property
    def _x(self):
        return [float(v) for v in self.kf.x[:4]]

    @_x.setter
    def _x(self, value):
        self.kf.x = np.concatenate([np.asarray(value, dtype=float), self.kf.x[4:]])

    @property
    def P(self) -> np.ndarray:
        return self.kf.P.copy()

    def _theta_var(self) -> float:
        return float(self.kf.P[2, 2])

    def _set_P(self, P: np.ndarray) -> None:
        n = self.n_state
        full = np.array(self.kf.P, dtype=float) if np.shape(self.kf.P) == (n, n) else np.eye(n)
        full[: len(P), : len(P)] = P
        self.kf.P = 0.5 * (full + full.T)

    @property
    def gyro_scale(self) -> float:
        return float(self.kf.x[4]) if self.scale else 0.0

    def _predict(self, dt: float, dP: float, w: float, gyro: bool, q_th: float) -> None:
        tau = self.scale.time_constant_s if self.scale else None
        nk = 5 if self.scale else 4  # the kinematic states; any further ones are sensor errors
        x = self.kf.x
        xk, Fk, gk = unicycle_step(x[:nk], dt, dP, w, gyro, tau)
        F, g_th, x_new = np.eye(self.n_state), np.zeros(self.n_state), x.copy()
        F[:nk, :nk], g_th[:nk], x_new[:nk] = Fk, gk, xk
        Q = process_noise(self.params, x, x_new, dt, dP, q_th, g_th)
        if self.scale:
            phi = F[4, 4]
            Q[4, 4] += self.scale.std**2 * (1.0 - phi * phi)
        self._error_states_predict(x_new, F, Q, dt, dP)
        self.kf.F, self.kf.Q = F, Q
        self.kf.predict(u=x_new)

    def _error_states_predict(self, x_new, F, Q, dt: float, dP: float) -> None:
        """Dynamics of extra sensor-error states (none here)."""

    def _zero_rate_update(self, t_s: float, w_rad_s: float) -> None:
        H = np.zeros((1, self.n_state))
        H[0, 3] = 1.0
        self._update(t_s, "gyro", np.array([w_rad_s - self.kf.x[3]]), H[:, :4], None)

    def _update(self, t_s: float, stream: str, innov, H, R) -> bool:
        if R is None:
            R = np.array([[self.params.gyro_sample_std_rad_s**2]])
        Hn = np.zeros((len(innov), self.n_state))
        Hn[:, : H.shape[1]] = H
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
        return True


@dataclass(frozen=True)
class BeaconErrorParams:
    """Northstar's slowly varying errors as states (coloured measurement noise).

    The thesis's Northstar figures (Sec. 4.7) are errors *after* a 20-point average:
    they do not average away, so they are systematic at a place (ceiling relief,
    projector tilt) and, in heading, partly a constant offset (the detector's yaw in its
    housing). Treating such fixes as independent makes a filter overconfident; carrying
    the errors as states (Bar-Shalom et al. 2001, Sec. 8.3: coloured noise by state
    augmentation) keeps it honest.
    """

    xy: BeaconNoise = field(default_factory=BeaconNoise)
    """Total error std against distance, when the log reports no variances (thesis)."""
    corr_length_m: float = 0.5
    """Travel over which the slowly varying error decorrelates (the ceiling's relief as
    the detector sees it changes; a choice: the thesis gives none)."""
    white_frac: float = 0.5
    """Share of a fix's error variance that is new in every frame; the rest is the slow
    part. The simulator's fixes have a lag-one error correlation of 0.93 at 10 Hz, but
    the exponential correlation is only a model of it: among 0.1, 0.3 and 0.5, one
    half gave the best ATE and NEES on simulated experiment 2, seed 0 (the chapter
    scores seed 1)."""
    offset_xy_std_m: float = 0.1
    """Prior on a constant position offset of the beacon's room frame (a tilted
    projector, a mis-surveyed origin): the thesis's 5-6 cm near home, doubled."""
    theta_offset_std_rad: float = math.radians(5.0)
    """Prior on the constant heading offset (thesis: 2-5 deg heading error near home)."""
    offset_rw_var_s: float = 1e-8
    """Random walk of the offsets (m^2/s and rad^2/s): constants, with a little freedom."""


@register_method("ekf_coloured")
class ColouredBeaconEKF(FilterpyEKF):
    """:class:`FilterpyEKF` plus six beacon-error states: slow errors (ex, ey, etheta)
    and constant offsets (ox, oy, otheta).

    The slow errors are first-order Gauss-Markov in distance travelled,
    ``phi = exp(-|dP| / corr_length_m)``, with a spread that follows the sensor: each
    fix's reported variance (or :class:`BeaconNoise`) times ``1 - white_frac``; when the
    spread changes, the error state is rescaled with it (a scaled Gauss-Markov process).
    The offsets are the frame's tilt or mis-survey and the detector's yaw in its housing:
    the heading offset is the in-filter alternative to :func:`calibrate_mount_yaw`.
    """

    def __init__(self, robot=None, meta=None, params=None, landmarks=None, scale=None,
                 errors: BeaconErrorParams | None = None):  # fmt: skip
        self.errors = resolve(meta, errors or BeaconErrorParams())
        super().__init__(robot, meta, params, landmarks, scale)
        self.i_err = self.n_state
        self.n_state += 6
        self.kf = _StatePassingEKF(self.n_state, 1)
        self.kf.x = np.zeros(self.n_state)

    def start(self, t_s: float, pose0, cov0=None) -> None:
        super().start(t_s, pose0, cov0)
        e, i = self.errors, self.i_err
        sxy, sth = e.xy.std(*sensor_xy(self._x, self.beacon_mount))
        slow = math.sqrt(1.0 - e.white_frac)
        self._slow_std = (slow * sxy, slow * sth)
        P = np.array(self.kf.P)
        P[i:, :] = 0.0
        P[:, i:] = 0.0
        P[i, i] = P[i + 1, i + 1] = self._slow_std[0] ** 2
        P[i + 2, i + 2] = self._slow_std[1] ** 2
        P[i + 3, i + 3] = P[i + 4, i + 4] = e.offset_xy_std_m**2
        P[i + 5, i + 5] = e.theta_offset_std_rad**2
        self.kf.P = P

    @property
    def beacon_errors(self) -> np.ndarray:
        """Current beacon errors (ex_m, ey_m, etheta_rad, ox_m, oy_m, otheta_rad)."""
        return self.kf.x[self.i_err :].copy()

    def _error_states_predict(self, x_new, F, Q, dt: float, dP: float) -> None:
        e, i = self.errors, self.i_err
        phi = math.exp(-abs(dP) / e.corr_length_m)
        sxy, sth = self._slow_std
        F[i, i] = F[i + 1, i + 1] = F[i + 2, i + 2] = phi
        x_new[i : i + 3] *= phi
        Q[i, i] = Q[i + 1, i + 1] = sxy**2 * (1.0 - phi * phi)
        Q[i + 2, i + 2] = sth**2 * (1.0 - phi * phi)
        Q[i + 3, i + 3] = Q[i + 4, i + 4] = Q[i + 5, i + 5] = e.offset_rw_var_s * dt

    def _rescale(self, sxy: float, sth: float) -> None:
        """The slow error's spread changed: rescale its states (x and the rows of P)."""
        i, (oxy, oth) = self.i_err, self._slow_std
        r = np.ones(self.n_state)
        r[i : i + 2] = sxy / oxy if oxy > 0 else 1.0
        r[i + 2] = sth / oth if oth > 0 else 1.0
        self.kf.x = self.kf.x * r
        self.kf.P = self.kf.P * np.outer(r, r)
        self._slow_std = (sxy, sth)

    def _beacon_errors(self, px, py, pth, H):
        i = self.i_err
        ex, ey, eth, ox, oy, oth = self.kf.x[i : i + 6]
        Hn = np.zeros((3, self.n_state))
        Hn[:, :4] = H
        Hn[:, i : i + 3] = Hn[:, i + 3 : i + 6] = np.eye(3)
        return px + ex + ox, py + ey + oy, _wrap(pth + eth + oth), Hn

    def on_beacon(self, t_s: float, d: dict):
        self._advance(t_s)
        if not self._fix_due():
            return False  # before the rescale: a skipped fix leaves the state alone
        e = self.errors
        vx, vy, vth = beacon_variances(e.xy, *sensor_xy(self._x, self.beacon_mount), d)
        vxy = 0.5 * (vx + vy)
        slow = 1.0 - e.white_frac
        self._rescale(math.sqrt(slow * vxy), math.sqrt(slow * vth))
        w = e.white_frac
        return super().on_beacon(
            t_s, {**d, "var_x": w * vxy, "var_y": w * vxy, "var_theta": w * vth}
        )


THINNED_FIX_PARAMS = replace(EKFParams(), min_fix_travel_m=0.05)
""":class:`ThinnedColouredEKF`'s settings: :class:`EKFParams` with one beacon fix per 5 cm
of wheel travel. Northstar's fix is a 20-frame moving average at 10 Hz, so successive
fixes share 19 of their 20 frames, and the ceiling field that biases them varies over
``NorthstarParams.halo_corr_length_m`` (0.5 m): 5 cm is a tenth of that, so at a 20 s
stop the filter meets one fix instead of 200 copies of one bias."""


@register_method("ekf_coloured_thinned")
class ThinnedColouredEKF(ColouredBeaconEKF):
    """:class:`ColouredBeaconEKF` applying one beacon fix per 5 cm of wheel travel
    (:data:`THINNED_FIX_PARAMS`): the bias as a state, and not hundreds of copies of it.
    """

    def __init__(self, robot=None, meta=None, params=None, landmarks=None, scale=None,
                 errors: BeaconErrorParams | None = None):  # fmt: skip
        super().__init__(robot, meta, params or THINNED_FIX_PARAMS, landmarks, scale, errors)


def sensor_xy(x, mount) -> tuple[float, float]:
    """Room position of a sensor mounted at ``mount`` on a robot at state ``x``."""
    c, s = math.cos(x[2]), math.sin(x[2])
    return x[0] + c * mount[0] - s * mount[1], x[1] + s * mount[0] + c * mount[1]


@dataclass(frozen=True)
class OdometryScaleParams:
    """The odometry's speed and yaw-rate scale factors as states of :class:`ScaleEKF`."""

    std: float = 0.1
    """Prior std of each scale around 1 (10 %: commanded velocities overstate the motion
    by about that much, Leung et al. 2011; encoders after UMBmark are far better)."""
    rw_var_per_m: float = 1e-6
    """Random walk of each scale per metre travelled (a tyre wears, a battery sags)."""
    range_std: float = 0.05
    """Prior std of the landmark sensor's range scale around 1: a camera that ranges by
    a landmark's apparent size errs in proportion if its focal length is off (5 %)."""


SCALE_EKF_PARAMS = replace(EKFParams(), landmark_range_rel=0.04, fix_var_factor=4.0)
""":class:`ScaleEKF`'s settings: :class:`EKFParams` with real sensors' errors. One MRCLAM
range reading errs by 4 % of the range against Vicon (Leung et al. 2011); successive
readings share their error: the relative range errors of two sightings of one landmark
within 1 s correlate at 0.95 (MRCLAM, against Vicon), the position errors of two
fiducial fixes from one marker at 0.5-0.8 (ENMT482, against its SLAM pose). A filter
that takes such readings as independent overweights them, so it is told four times their
variance (twice the spread: a run of sightings is worth a few). The simulator's sensors
have independent errors and keep the defaults. Held out
(:func:`indoorloc.fix_noise.fix_settings_held_out`), the log score picks this factor on
both halves of MRCLAM; on both halves of ENMT482 it picks a fix weighed less (8 to 16,
or a fix per 0.1 m of travel), since the fiducials at a stop repeat one error."""


@register_method("ekf_scale")
class ScaleEKF(FilterpyEKF):
    """:class:`FilterpyEKF` plus the odometry's speed and yaw-rate scales and the landmark
    sensor's range scale as states.

    Travel is ``k_v dP`` and, without a gyro, the turn ``k_w omega dt``; a landmark's
    range reads ``k_r r``. The absolute updates (landmarks, fixes) observe the scales
    over the run, so an odometry source that misstates the motion (commanded
    velocities; an uncalibrated wheel) and a camera whose ranges are stretched are
    corrected in the filter rather than by hand.
    """

    def __init__(self, robot=None, meta=None, params=None, landmarks=None,
                 odometry_scale: OdometryScaleParams | None = None):  # fmt: skip
        self.odometry_scale = odometry_scale or OdometryScaleParams()
        super().__init__(robot, meta, params or SCALE_EKF_PARAMS, landmarks)
        self.n_state = 7
        self.kf = _StatePassingEKF(self.n_state, 1)
        self.kf.x = np.zeros(self.n_state)

    def start(self, t_s: float, pose0, cov0=None) -> None:
        super().start(t_s, pose0, cov0)
        x, P = np.array(self.kf.x), np.array(self.kf.P)
        x[4:] = 1.0
        P[4:, :] = 0.0
        P[:, 4:] = 0.0
        P[4, 4] = P[5, 5] = self.odometry_scale.std**2
        P[6, 6] = self.odometry_scale.range_std**2
        self.kf.x, self.kf.P = x, P

    @property
    def odometry_scales(self) -> tuple[float, float]:
        """Current (speed scale, yaw-rate scale)."""
        return float(self.kf.x[4]), float(self.kf.x[5])

    @property
    def range_scale(self) -> float:
        return float(self.kf.x[6])

    def _landmark_prediction(self, lm):
        (r, bearing), H = landmark_model(self._x, self.landmark_mount, lm)
        k = self.kf.x[6]
        Hn = np.zeros((2, self.n_state))
        Hn[:, :4] = H
        Hn[0, :4] *= k
        Hn[0, 6] = r
        return (k * r, bearing), Hn

    def _predict(self, dt: float, dP: float, w: float, gyro: bool, q_th: float) -> None:
        x = self.kf.x
        kv, kw = x[4], x[5]
        wk = w if gyro else kw * w
        x4, F4, g4 = unicycle_step(x[:4], dt, kv * dP, wk, gyro)
        n = self.n_state
        F, g_th, x_new = np.eye(n), np.zeros(n), x.copy()
        F[:4, :4], g_th[:4], x_new[:4] = F4, g4, x4
        m = x[2] + 0.5 * _wrap(x4[2] - x[2])
        F[0, 4], F[1, 4] = dP * math.cos(m), dP * math.sin(m)  # d(x, y)/d k_v
        if not gyro:
            F[:4, 5] = g4 * w * dt  # the turn k_w w dt enters like heading noise
        Q = np.zeros((n, n))
        Q[:4, :4] = process_noise(self.params, x[:4], x4, dt, kv * dP, q_th, g4)
        Q[4, 4] = Q[5, 5] = self.odometry_scale.rw_var_per_m * abs(dP)
        self.kf.F, self.kf.Q = F, Q
        self.kf.predict(u=x_new)
