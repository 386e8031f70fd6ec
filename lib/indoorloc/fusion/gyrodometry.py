"""Gyrodometry: odometry with the gyro's yaw rate, two ways.

``gyrodometry``
    The thesis's Kalman filter (Sec. 4.6.1, Eq. 19-24, Fig. 27).
``gyrodometry_switching``
    Borenstein and Feng's rule (Gyrodometry, ICRA 1996): dead-reckon with
    calibrated odometry, and take the gyro's yaw rate only while the two rates differ by
    more than a threshold (a bump or a slip the wheels report and the gyro does not).

How we read the thesis's filter
-------------------------------
The thesis gives the measurement ``Z = [V_L, V_R, theta_dot]`` (wheel speeds and the
gyro's yaw rate), a 3x3 system matrix

    A = [[1, 0, 0], [0, 1, 0], [-1/(D eps), 1/(D eps), 0]],

``K = P^- (P^- + R)^-1`` (Eq. 22, so H = I), and says A comes from Eq. 6, the heading
update. A 3x3 A cannot act on a pose state and also carry Eq. 6's ``dt``; it acts
exactly on the measurement's own quantities. So the state is ``X = [V_L, V_R,
theta_dot]``: the wheel speeds are predicted to persist and the yaw rate is predicted
from them by Eq. 8; the gyro then corrects that prediction (the thesis: "the yaw rate
measured by the gyroscope is used instead of the yaw rate returned from the calibrated
odometry"). The pose follows from the filtered rates by Eq. 3-6. This is the only reading
in which every printed matrix has the shape it needs.

The print's Q has ``1^-4`` as its third diagonal entry; one to any power is one, so we
read the intended ``10^-4`` (beside R's ``10^-5``). The units are not printed. The
robot's ARIA interface reports wheel speeds in mm/s, so Q and R's wheel entries and the
D of A are taken in millimetres, and yaw rates in rad/s. The gains depend only on the
ratio of Q to R within a unit system; the chapter shows how little the other readings
change them.

Each wheel (or odometry) sample closes one filter cycle; gyro samples in between are
averaged over the cycle (their mean rate is the third measurement; :class:`GyroAverager`
for instantaneous and interval-mean samples). A cycle without a
gyro sample updates the wheel speeds only.
"""

from __future__ import annotations

from abc import abstractmethod
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_are

from ..logs.sensors import sensor_value
from .base import MOTION, Estimator, register_method
from .noise import resolve
from .odometry import Calibration, MotionSource, arc_step

__all__ = [
    "GYRO_SAMPLING",
    "SWITCH_THRESHOLD_RAD_S",
    "GyroAverager",
    "Gyrodometry",
    "GyrodometrySwitching",
    "ThesisKFParams",
    "ThesisRateFilter",
    "gyro_sampling",
    "steady_state_gain",
]


GYRO_SAMPLING = ("instant", "interval_mean")
"""What a gyro sample is: the rate at its instant (an ADC reading; the default), or the
mean rate over the interval since the previous sample (a delta-angle output). Logs say
which in ``meta.toml [sensors.gyro] sampling``."""


def gyro_sampling(meta: dict | None) -> str:
    """The gyro's sampling convention from ``meta`` (:data:`GYRO_SAMPLING`)."""
    value = sensor_value(meta, "gyro", "", "sampling", GYRO_SAMPLING[0])
    if value not in GYRO_SAMPLING:
        raise ValueError(
            f"meta.toml: sensors.gyro.sampling: must be one of {', '.join(GYRO_SAMPLING)}, "
            f"found {value!r}"
        )
    return value


class GyroAverager:
    """Mean calibrated yaw rate over the gyro samples since the last :meth:`take`.

    Instantaneous samples are integrated by the trapezoidal rule, so that over a speed
    ramp the mean matches the wheels' (whose counts over a cycle are a mean by nature);
    the first sample, with no predecessor, is held back to :meth:`reset`'s time.
    Interval-mean samples are each held over the interval they end.
    """

    def __init__(self, calibration: Calibration, sampling: str = "instant"):
        if sampling not in GYRO_SAMPLING:
            raise ValueError(f"sampling must be one of {GYRO_SAMPLING}, found {sampling!r}")
        self.calibration = calibration
        self.trapezoid = sampling == "instant"
        self._t_prev: float | None = None
        self._w_prev: float | None = None
        self._angle_rad = 0.0
        self._span_s = 0.0

    def reset(self, t_s: float) -> None:
        self._t_prev, self._w_prev, self._angle_rad, self._span_s = t_s, None, 0.0, 0.0

    def add(self, t_s: float, omega_z_rad_s: float) -> None:
        dt = t_s - self._t_prev
        w = self.calibration.gyro_rate(omega_z_rad_s)
        mean = 0.5 * (w + self._w_prev) if self.trapezoid and self._w_prev is not None else w
        self._t_prev, self._w_prev = t_s, w
        self._angle_rad += mean * dt
        self._span_s += dt

    def take(self) -> float | None:
        """Mean rate (rad/s) since the last call, or None if no time was covered."""
        if self._span_s <= 0.0:
            return None
        rate = self._angle_rad / self._span_s
        self._angle_rad = self._span_s = 0.0
        return rate


@dataclass(frozen=True)
class ThesisKFParams:
    """The thesis's gyrodometry filter, Sec. 4.6.1 (module docstring for the reading)."""

    q_diag: tuple[float, float, float] = (1.5, 1.5, 1e-4)
    """Process noise Q as printed ("1^-4" read as 1e-4): (mm/s)^2, (mm/s)^2, (rad/s)^2."""
    r_diag: tuple[float, float, float] = (0.952, 0.952, 1e-5)
    """Measurement noise R as printed: encoders then gyro, same units as Q."""
    speed_unit_m_s: float = 1e-3
    """Unit of the wheel-speed entries of Q, R and of D in A: mm/s, ARIA's unit."""
    p0_diag: tuple[float, float, float] | None = None
    """Initial P (None: Q, the uncertainty of one step)."""


class ThesisRateFilter:
    """Eq. 19-24 with the thesis's A, Q and R on the state ``[V_L, V_R, theta_dot]``.

    Internally in the units of :class:`ThesisKFParams` (mm/s, rad/s); :meth:`step`
    takes and returns SI.
    """

    def __init__(self, wheelbase_eff_m: float, params: ThesisKFParams = ThesisKFParams()):
        self.params = params
        d = wheelbase_eff_m / params.speed_unit_m_s  # D eps in the filter's length unit
        self.A = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [-1.0 / d, 1.0 / d, 0.0]])
        self.Q = np.diag(params.q_diag)
        self.R = np.diag(params.r_diag)
        self.x = np.zeros(3)
        self.P = np.diag(params.p0_diag) if params.p0_diag else self.Q.copy()
        self._scale = np.array([params.speed_unit_m_s, params.speed_unit_m_s, 1.0])
        self.K = np.zeros((3, 3))

    def step(self, v_left_m_s: float, v_right_m_s: float, yaw_rate_rad_s: float | None):
        """One cycle: predict (Eq. 21), update (Eq. 22-24); return (V_S m/s, yaw rad/s)."""
        x = self.A @ self.x
        P = self.A @ self.P @ self.A.T + self.Q
        z = np.array([v_left_m_s, v_right_m_s, 0.0 if yaw_rate_rad_s is None else yaw_rate_rad_s])
        z = z / self._scale
        rows = slice(0, 3) if yaw_rate_rad_s is not None else slice(0, 2)
        # H = I (or its first two rows without a gyro sample): K = P H^T (H P H^T + R)^-1
        Pz = P[:, rows]
        K = np.linalg.solve((P[rows, rows] + self.R[rows, rows]).T, Pz.T).T
        self.x = x + K @ (z[rows] - x[rows])
        I_KH = np.eye(3)
        I_KH[:, rows] -= K
        self.P = I_KH @ P  # Eq. 24 as printed (not the Joseph form: the thesis's filter)
        self.P = 0.5 * (self.P + self.P.T)
        self.K = np.zeros((3, 3))
        self.K[:, rows] = K
        v_l, v_r, yaw = self.x * self._scale
        return 0.5 * (v_l + v_r), yaw

    def restart(self, v_left_m_s: float, v_right_m_s: float, yaw_rate_rad_s: float | None):
        """A cycle after a gap in the wheel stream: the rates before it predict nothing.

        The filter's prediction (Eq. 21) holds the speeds of one cycle for the next, with
        Q for one cycle's change; across a gap the robot may have stopped or started, so
        the state restarts from this cycle's measurement (without a gyro sample, the yaw
        rate by Eq. 8), with P = R. Returns (V_S m/s, yaw rad/s) as :meth:`step`.
        """
        u = self.params.speed_unit_m_s
        yaw = yaw_rate_rad_s
        if yaw is None:
            yaw = self.A[2, 0] * v_left_m_s / u + self.A[2, 1] * v_right_m_s / u
        self.x = np.array([v_left_m_s / u, v_right_m_s / u, yaw])
        self.P = self.R.copy()
        self.K = np.eye(3)
        return 0.5 * (v_left_m_s + v_right_m_s), yaw


def steady_state_gain(wheelbase_eff_m: float, params: ThesisKFParams = ThesisKFParams()):
    """Gain K and prior covariance P^- the thesis's filter settles to (all three sensors).

    The discrete algebraic Riccati equation of A, H = I, Q and R (scipy's solver): the
    filter is time-invariant, so after a few cycles its gain no longer depends on the
    data. Returned in the filter's own units (:class:`ThesisKFParams`).
    """
    f = ThesisRateFilter(wheelbase_eff_m, params)
    P = solve_discrete_are(f.A.T, np.eye(3), f.Q, f.R)
    return P @ np.linalg.inv(P + f.R), P


class _GyroMethod(Estimator):
    """Common plumbing: calibrated motion, calibrated gyro averaged per cycle, a pose."""

    stream_order = ("gyro",)
    requires_streams = (MOTION, ("gyro",))

    def __init__(self, robot=None, meta=None, calibration: Calibration | None = None):
        super().__init__(robot, meta)
        self.calibration = calibration or Calibration.from_meta(self.meta)
        self._pose = np.zeros(3)

    def start(self, t_s, pose0, cov0=None):
        self.t_s = float(t_s)
        self._pose = np.asarray(pose0, dtype=float).copy()
        self.motion = MotionSource(self.robot, self.calibration, self.streams_available)
        self.motion.reset(self.t_s)
        self.gyro = GyroAverager(self.calibration, gyro_sampling(self.meta))
        self.gyro.reset(self.t_s)

    @property
    def pose(self):
        return self._pose.copy()

    def set_pose(self, pose) -> None:
        """Re-seed the pose (method 1 does, from Northstar); the rate state is kept."""
        self._pose = np.asarray(pose, dtype=float).copy()

    def on_gyro(self, t_s, data):
        self.gyro.add(t_s, data["omega_z"])
        return True

    def _motion_current(self, t_s: float) -> bool:
        """Whether the pose (moved at each wheel sample) is recent enough at ``t_s`` for
        a fix to correct it: within the motion input's ``wheel_timeout_s``."""
        return t_s - self.motion.t_sample_s <= self.motion.wheel_timeout_s

    def on_wheels(self, t_s, data):
        return self._cycle(t_s, self.motion.wheels(t_s, data))

    def on_odometry(self, t_s, data):
        return self._cycle(t_s, self.motion.odometry(t_s, data))

    def _cycle(self, t_s, inc) -> bool:
        if inc is None or inc[0] <= 0.0:
            return False
        dt, du_l, du_r = inc
        d_travel, d_theta = self.rates(t_s, dt, du_l, du_r, self.gyro.take())
        self.advance(dt, d_travel, d_theta)
        return True

    def advance(self, dt_s: float, d_travel_m: float, d_theta_rad: float) -> None:
        """Move the pose by one cycle's travel and turn (a filter adds its covariance)."""
        self._pose = np.array(arc_step(*self._pose, d_travel_m, d_theta_rad))

    @abstractmethod
    def rates(self, t_s, dt, du_l, du_r, gyro_rate) -> tuple[float, float]:
        """Travel (m) and turn (rad) of one cycle from wheel travel and the mean gyro rate."""


@register_method("gyrodometry")
class Gyrodometry(_GyroMethod):
    """The thesis's Kalman gyrodometry (Sec. 4.6.1); no pose covariance (its P is on rates)."""

    def __init__(self, robot=None, meta=None, calibration=None, kf: ThesisKFParams | None = None):
        super().__init__(robot, meta, calibration)
        self.kf_params = resolve(self.meta, kf or ThesisKFParams(), self.robot)  # stated noise

    def start(self, t_s, pose0, cov0=None):
        super().start(t_s, pose0, cov0)
        self.kf = ThesisRateFilter(self.motion.wheelbase_m, self.kf_params)

    def rates(self, t_s, dt, du_l, du_r, gyro_rate):
        stale = dt > self.motion.wheel_timeout_s  # a gap in the wheel stream
        v_s, yaw = (self.kf.restart if stale else self.kf.step)(du_l / dt, du_r / dt, gyro_rate)
        return v_s * dt, yaw * dt


SWITCH_THRESHOLD_RAD_S = 0.03
"""Default |gyro - odometry| yaw-rate difference above which the gyro is used (~1.7 deg/s).

Far above the gyro's noise over a 10 Hz cycle (ADXRS150: 0.05 deg/s/sqrt(Hz), about
0.1 deg/s) and above a calibrated wheelbase's residual error in a 0.5 rad/s turn; far
below the ~0.6 rad/s that a 2 cm slip of one wheel makes within 0.1 s."""


@register_method("gyrodometry_switching")
class GyrodometrySwitching(_GyroMethod):
    """Calibrated odometry, with the gyro's rate only while it disagrees (B&F 1996).

    Parameters
    ----------
    threshold_rad_s : float
        Switching threshold on |gyro rate - odometry rate| (:data:`SWITCH_THRESHOLD_RAD_S`).
    """

    def __init__(
        self, robot=None, meta=None, calibration=None, threshold_rad_s=SWITCH_THRESHOLD_RAD_S
    ):
        super().__init__(robot, meta, calibration)
        if not threshold_rad_s > 0:
            raise ValueError(f"threshold_rad_s must be positive, found {threshold_rad_s!r}")
        self.threshold_rad_s = threshold_rad_s
        self.switched_t_s: list[float] = []
        """End times of the cycles in which the gyro's rate was used."""

    def rates(self, t_s, dt, du_l, du_r, gyro_rate):
        d_theta = self.motion.turn(du_l, du_r)
        if gyro_rate is not None and abs(gyro_rate - d_theta / dt) > self.threshold_rad_s:
            d_theta = gyro_rate * dt
            self.switched_t_s.append(t_s)
        return self.motion.travel(du_l, du_r), d_theta
