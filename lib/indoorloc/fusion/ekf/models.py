"""The EKF's models: how the robot moves and what its sensors read, with their Jacobians.

Motion: the mid-point unicycle step (thesis Eq. 3-7, "midpoint" of
:mod:`indoorloc.estimators.odometry`) with the gyro's error model (Eq. 9-11) and its
process noise. Measurements: a beacon fix (Northstar, Sec. 2.1.2.2) and a landmark's
range and bearing, both from the sensor's mounting pose, and Northstar's noise against
distance from its projector (Sec. 4.7).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

if TYPE_CHECKING:
    from .options import EKFParams

__all__ = [
    "BeaconNoise",
    "beacon_model",
    "landmark_model",
    "process_noise",
    "sensor_xy",
    "unicycle_mean",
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


def unicycle_mean(X, dt: float, dP: float, w: float, gyro: bool) -> np.ndarray:
    """:func:`unicycle_step`'s mean for each row of ``X`` (k, 4): many states at once
    (a UKF's sigma points), in one pass of array arithmetic."""
    X = np.asarray(X, dtype=float)
    th = X[:, 2]
    dth = (w - X[:, 3]) * dt if gyro else np.full(len(X), w * dt)
    m = th + 0.5 * dth
    out = X.copy()
    out[:, 0] += dP * np.cos(m)
    out[:, 1] += dP * np.sin(m)
    out[:, 2] = _wrap(th + dth)
    return out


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


def sensor_xy(x, mount) -> tuple[float, float]:
    """Room position of a sensor mounted at ``mount`` on a robot at state ``x``."""
    c, s = math.cos(x[2]), math.sin(x[2])
    return x[0] + c * mount[0] - s * mount[1], x[1] + s * mount[0] + c * mount[1]


def _landmark_map(landmarks) -> dict[int, tuple[float, float]]:
    if landmarks is None:
        return {}
    if isinstance(landmarks, pd.DataFrame):
        return {
            int(i): (float(x), float(y))
            for i, x, y in landmarks[["landmark_id", "x", "y"]].itertuples(index=False)
        }
    return {int(k): (float(v[0]), float(v[1])) for k, v in dict(landmarks).items()}
