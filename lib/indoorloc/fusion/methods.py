"""The thesis's two proposed localization methods (Sec. 4.7, Fig. 29 and 30).

Both combine the relative motion of gyrodometry (the thesis's Kalman filter on wheel
speeds and gyro rate, :class:`~indoorloc.fusion.gyrodometry.Gyrodometry`) with Northstar,
which the thesis found good within 2 m of its origin and "unreliable and not useful"
beyond. The distance that switches them is the current estimate's distance from the
home reference position (the start pose, the thesis's (0, 0); ``home_xy_m`` overrides).

``method1`` (Fig. 29)
    Within ``radius_m`` the output is Northstar's pose (the N-point window); beyond, it
    is gyrodometry's. The print does not say where gyrodometry starts from when the robot
    crosses 2 m; we re-seed its pose with every Northstar fix inside the radius
    (``reseed=True``), so that it carries on from the last good fix. Without that,
    beyond 2 m method one would be plain gyrodometry from the start.
``method2`` (Fig. 30)
    A Kalman filter on the pose ``[x, y, theta]``: gyrodometry's travel and turn predict,
    Northstar's position corrects. Northstar's heading is never used: "the approach
    presented in method two replaced the heading value returned by the Northstar system
    with the calibrated gyro measurement" within 2 m; beyond 2 m the fixes are skipped as
    in method one, and the filter coasts on gyrodometry. The prediction is linearised
    about the estimate (the thesis writes only the linear filter); the noise figures it
    does not print are in :class:`Method2Params`, each with its source.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..geometry import wrap_angle
from ..logs.sensors import sensor_mount
from .base import MOTION, register_method
from .gyrodometry import Gyrodometry
from .noise import resolve
from .northstar import THESIS_WINDOW_N, Northstar

__all__ = ["THESIS_RADIUS_M", "Method1", "Method2", "Method2Params"]

THESIS_RADIUS_M = 2.0
"""Northstar's "optimum field of view" around its origin with one projector (Sec. 4.7)."""


class _HomeRadius:
    """Distance from home decides which sensor is trusted."""

    def _init_home(self, home_xy_m, radius_m):
        if not radius_m > 0:
            raise ValueError(f"radius_m must be positive, found {radius_m!r}")
        self.radius_m = float(radius_m)
        self.home_xy_m = None if home_xy_m is None else np.asarray(home_xy_m, dtype=float)

    def _set_home(self, pose0):
        if self.home_xy_m is None:
            self.home_xy_m = np.asarray(pose0, dtype=float)[:2].copy()

    def distance_from_home_m(self, pose) -> float:
        return math.hypot(pose[0] - self.home_xy_m[0], pose[1] - self.home_xy_m[1])


@register_method("method1")
class Method1(_HomeRadius, Gyrodometry):
    """Northstar within ``radius_m`` of home, gyrodometry beyond (thesis Fig. 29).

    Parameters
    ----------
    radius_m : float
        Switching distance from home (the thesis's 2 m).
    window_n : int
        Northstar's N-point window.
    reseed : bool
        Re-seed gyrodometry's pose with every Northstar fix inside the radius.
    home_xy_m : (2,) or None
        Home position (None: the start pose's).
    """

    requires_streams = (MOTION, ("gyro",), ("beacon",))

    def __init__(
        self,
        robot=None,
        meta=None,
        calibration=None,
        kf=None,
        radius_m: float = THESIS_RADIUS_M,
        window_n: int = THESIS_WINDOW_N,
        reseed: bool = True,
        home_xy_m=None,
    ):
        super().__init__(robot, meta, calibration, kf)
        self._init_home(home_xy_m, radius_m)
        self.northstar = Northstar(self.robot, self.meta, window_n)
        self.reseed = reseed
        self.switch_t_s: list[float] = []
        """Times at which the output changed source (Northstar <-> gyrodometry)."""
        self._inside = True

    def start(self, t_s, pose0, cov0=None):
        super().start(t_s, pose0, cov0)
        self.northstar.start(t_s, pose0, cov0)
        self._set_home(pose0)
        self._inside = True

    @property
    def inside(self) -> bool:
        """Whether the robot is within the radius (judged on gyrodometry's pose)."""
        return self.distance_from_home_m(self._pose) <= self.radius_m

    @property
    def pose(self):
        return self.northstar.pose if self._inside and self.northstar.has_fix else self._pose.copy()

    def _track(self, t_s):
        inside = self.inside
        if inside != self._inside:
            self.switch_t_s.append(t_s)
            self._inside = inside

    def _cycle(self, t_s, inc) -> bool:
        used = super()._cycle(t_s, inc)
        self._track(t_s)
        return used

    def on_beacon(self, t_s, data):
        self.northstar.on_beacon(t_s, data)
        if self.reseed and self.inside and self._motion_current(t_s):
            self.set_pose(self.northstar.pose)
        self._track(t_s)
        return True


@dataclass(frozen=True)
class Method2Params:
    """Noise figures of method two's pose filter (the thesis prints none for it)."""

    radius_m: float = THESIS_RADIUS_M
    """Northstar fixes are used within this distance of home (Sec. 4.7)."""
    northstar_sigma_m: float = 0.06
    """Std of a fix's x and y: the thesis's mean error within 2 m is 6 cm (Sec. 4.7)."""
    travel_sigma_m_per_sqrt_m: float = 0.01
    """Random error of calibrated odometry's travel, growing with the square root of the
    distance: 1 cm after 1 m (non-systematic errors on a flat floor)."""
    yaw_sigma_rad_per_sqrt_s: float = math.radians(0.05)
    """Random walk of the gyro's heading: ADXRS150's 0.05 deg/s/sqrt(Hz) noise density."""
    yaw_bias_sigma_rad_s: float = math.radians(0.02)
    """Residual bias after calibration (0.02 deg/s, the calibration target), entered as
    extra heading variance growing with the time step."""
    initial_sigma: tuple[float, float, float] = (0.01, 0.01, math.radians(1.0))
    """Std of the surveyed home pose (ruler and protractor, Sec. 4.9.3): 1 cm, 1 deg."""


@register_method("method2")
class Method2(_HomeRadius, Gyrodometry):
    """Northstar + calibrated odometry + calibrated gyro in a pose Kalman filter (Fig. 30).

    Parameters
    ----------
    params : Method2Params
        Noise figures and the radius.
    home_xy_m : (2,) or None
        Home position (None: the start pose's).
    """

    requires_streams = (MOTION, ("gyro",), ("beacon",))

    def __init__(
        self,
        robot=None,
        meta=None,
        calibration=None,
        kf=None,
        params: Method2Params | None = None,
        home_xy_m=None,
    ):
        super().__init__(robot, meta, calibration, kf)
        self.params = resolve(self.meta, params or Method2Params())  # stated noise wins
        self._init_home(home_xy_m, self.params.radius_m)
        self.mount = sensor_mount(self.meta, "beacon")
        self.P = np.diag(np.square(self.params.initial_sigma))
        self.fixes_used = 0

    def start(self, t_s, pose0, cov0=None):
        super().start(t_s, pose0, cov0)
        self._set_home(pose0)
        p0 = np.diag(np.square(self.params.initial_sigma)) if cov0 is None else cov0
        self.P = np.array(p0, dtype=float)
        self.fixes_used = 0

    @property
    def cov(self):
        return self.P.copy()

    def advance(self, dt_s, d_travel_m, d_theta_rad):
        """Predict: the arc step and its Jacobians (F on the pose, G on travel and turn)."""
        th = self._pose[2]
        h = th + 0.5 * d_theta_rad
        c, s = math.cos(h), math.sin(h)
        F = np.array([[1.0, 0.0, -d_travel_m * s], [0.0, 1.0, d_travel_m * c], [0.0, 0.0, 1.0]])
        G = np.array([[c, -0.5 * d_travel_m * s], [s, 0.5 * d_travel_m * c], [0.0, 1.0]])
        p = self.params
        var_travel = p.travel_sigma_m_per_sqrt_m**2 * abs(d_travel_m)
        var_turn = p.yaw_sigma_rad_per_sqrt_s**2 * dt_s + (p.yaw_bias_sigma_rad_s * dt_s) ** 2
        super().advance(dt_s, d_travel_m, d_theta_rad)
        P = F @ self.P @ F.T + G @ np.diag([var_travel, var_turn]) @ G.T
        self.P = 0.5 * (P + P.T)

    def on_beacon(self, t_s, data):
        """Correct x, y with a fix inside the radius; its heading is not used (Fig. 30)."""
        if self.distance_from_home_m(self._pose) > self.params.radius_m:
            return False
        if not self._motion_current(t_s):
            return False  # the pose is the last wheel sample's
        mx, my, _ = self.mount
        th = self._pose[2]
        c, s = math.cos(th), math.sin(th)
        # the detector sits at base + R(theta) m; the gyro-based heading places the lever arm
        predicted = self._pose[:2] + np.array([c * mx - s * my, s * mx + c * my])
        H = np.array([[1.0, 0.0, -s * mx - c * my], [0.0, 1.0, c * mx - s * my]])
        R = np.eye(2) * self.params.northstar_sigma_m**2
        S = H @ self.P @ H.T + R
        K = np.linalg.solve(S, H @ self.P).T
        r = np.array([data["x"], data["y"]], dtype=float) - predicted
        self._pose = self._pose + K @ r
        self._pose[2] = wrap_angle(self._pose[2])
        I_KH = np.eye(3) - K @ H
        P = I_KH @ self.P @ I_KH.T + K @ R @ K.T  # Joseph form: stays symmetric PSD
        self.P = 0.5 * (P + P.T)
        self.fixes_used += 1
        return True
