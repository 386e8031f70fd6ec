"""Wheel odometry of a differential-drive robot: thesis Sec. 2.1.2.1, Eq. 1-8.

The chain is ticks -> wheel travel (Eq. 1) -> travel and turn of the axle centre
(Eq. 2, with the wheelbase factor epsilon of Eq. 8) -> pose (Eq. 3-7). Poses are in
the standard convention (see :mod:`indoorloc.geometry`); :func:`integrate_thesis_eq3_4`
is the thesis's own form, kept to show that the two agree.

Integration schemes for one step of travel ``dP`` and turn ``dtheta`` from heading
``theta``:

``"euler"``
    heading at the start of the step (first order);
``"thesis"``
    heading at the *end* of the step, as Eq. 3-4 write it (``theta_{t+1}``);
``"midpoint"``
    heading at the middle of the step (second order);
``"exact"``
    the circular arc a constant ``dP`` and ``dtheta`` really describe; it equals
    midpoint with the chord shortened by ``sinc(dtheta / 2)``.
"""

from __future__ import annotations

import numpy as np

from ..geometry import wrap_angle
from ..robot import DiffDriveParams

__all__ = [
    "INTEGRATION_METHODS",
    "body_velocity",
    "increments_from_velocity",
    "integrate",
    "integrate_thesis_eq3_4",
    "odometry_from_ticks",
    "wheel_travel_from_ticks",
    "wheel_travel_to_motion",
    "wheel_velocities",
]

INTEGRATION_METHODS = ("exact", "midpoint", "euler", "thesis")


def wheel_travel_from_ticks(dticks_left, dticks_right, params: DiffDriveParams):
    """Eq. 1: wheel travel (m) from per-sample tick increments, ``Delta U = C_m N``."""
    return (
        np.asarray(dticks_left, dtype=float) * params.metres_per_tick_left,
        np.asarray(dticks_right, dtype=float) * params.metres_per_tick_right,
    )


def wheel_travel_to_motion(du_left_m, du_right_m, wheelbase_m: float, epsilon: float = 1.0):
    """Eq. 2 (and Eq. 8): travel ``dP`` (m) and turn ``dtheta`` (rad) of the axle centre.

    ``dP = (dU_R + dU_L) / 2`` and ``dtheta = (dU_R - dU_L) / (D epsilon)``, where
    ``epsilon`` is the thesis's wheelbase calibration factor (1 = uncalibrated).
    """
    du_left_m = np.asarray(du_left_m, dtype=float)
    du_right_m = np.asarray(du_right_m, dtype=float)
    return (du_right_m + du_left_m) / 2.0, (du_right_m - du_left_m) / (wheelbase_m * epsilon)


def body_velocity(v_left_m_s, v_right_m_s, wheelbase_m: float, epsilon: float = 1.0):
    """Eq. 5 and Eq. 7/8: body speed ``V_S`` (m/s) and yaw rate ``W`` (rad/s) from wheel speeds."""
    return wheel_travel_to_motion(v_left_m_s, v_right_m_s, wheelbase_m, epsilon)


def wheel_velocities(v_m_s, omega_rad_s, wheelbase_m: float):
    """Eq. 5 and 7 inverted: wheel speeds ``(V_L, V_R)`` from body speed and yaw rate.

    ``V_L,R = V_S -/+ W D / 2``: how a robot's reported ``(v, omega)``, computed with its
    nominal wheelbase ``D``, splits back into the wheel speeds that calibration corrects.
    Plain arithmetic, so floats stay floats (the filters call it once per message).
    """
    half = 0.5 * wheelbase_m * omega_rad_s
    return v_m_s - half, v_m_s + half


def increments_from_velocity(v_m_s, omega_rad_s, dt_s):
    """Per-step travel and turn from body velocities held over ``dt_s`` (zero-order hold)."""
    dt_s = np.asarray(dt_s, dtype=float)
    return np.asarray(v_m_s, dtype=float) * dt_s, np.asarray(omega_rad_s, dtype=float) * dt_s


def integrate(d_travel_m, d_theta_rad, pose0=(0.0, 0.0, 0.0), method: str = "exact"):
    """Dead-reckon poses from per-step travel and turn (Eq. 3-7, standard convention).

    Parameters
    ----------
    d_travel_m, d_theta_rad : array_like, shape (N,)
        Travel of the axle centre and change of heading in each step.
    pose0 : (3,)
        Start pose (x_m, y_m, theta_rad).
    method : {"exact", "midpoint", "euler", "thesis"}
        Integration scheme (module docstring).

    Returns
    -------
    ndarray, shape (N + 1, 3)
        Poses before the first step and after every step; heading wrapped to [-pi, pi).
    """
    if method not in INTEGRATION_METHODS:
        raise ValueError(f"method must be one of {INTEGRATION_METHODS}, got {method!r}")
    dp = np.asarray(d_travel_m, dtype=float).ravel()
    dth = np.asarray(d_theta_rad, dtype=float).ravel()
    if dp.shape != dth.shape:
        raise ValueError(f"travel and turn differ in length: {dp.size} vs {dth.size}")
    x0, y0, th0 = (float(v) for v in pose0)
    # Heading is a plain running sum, so the whole path vectorises.
    theta = th0 + np.concatenate([[0.0], np.cumsum(dth)])
    start, end = theta[:-1], theta[1:]
    if method == "euler":
        heading, chord = start, dp
    elif method == "thesis":
        heading, chord = end, dp
    elif method == "midpoint":
        heading, chord = start + dth / 2.0, dp
    else:  # exact arc: chord = dP * sin(dtheta/2) / (dtheta/2)
        heading, chord = start + dth / 2.0, dp * np.sinc(dth / (2.0 * np.pi))
    x = x0 + np.concatenate([[0.0], np.cumsum(chord * np.cos(heading))])
    y = y0 + np.concatenate([[0.0], np.cumsum(chord * np.sin(heading))])
    return np.column_stack([x, y, wrap_angle(theta)])


def integrate_thesis_eq3_4(v_m_s, omega_rad_s, dt_s, pose0_thesis=(0.0, 0.0, 0.0)):
    """The thesis's Eq. 3-7 literally, in its own convention (heading 0 = facing +y).

    ``theta_{t+1} = theta_t + W dt``; ``X_{t+1} = X_t - V dt sin(theta_{t+1})``;
    ``Y_{t+1} = Y_t + V dt cos(theta_{t+1})``. A loop on purpose: it is the reference
    the vectorised :func:`integrate` (method ``"thesis"``) is checked against.
    """
    v = np.asarray(v_m_s, dtype=float).ravel()
    w = np.asarray(omega_rad_s, dtype=float).ravel()
    dt = np.broadcast_to(np.asarray(dt_s, dtype=float), v.shape)
    out = np.empty((v.size + 1, 3))
    X, Y, th = (float(c) for c in pose0_thesis)
    out[0] = X, Y, th
    for k in range(v.size):
        th = th + w[k] * dt[k]
        X = X - v[k] * dt[k] * np.sin(th)
        Y = Y + v[k] * dt[k] * np.cos(th)
        out[k + 1] = X, Y, th
    out[:, 2] = wrap_angle(out[:, 2])
    return out


def odometry_from_ticks(
    ticks_left,
    ticks_right,
    params: DiffDriveParams,
    pose0=(0.0, 0.0, 0.0),
    epsilon: float = 1.0,
    method: str = "exact",
):
    """Poses from *cumulative* encoder counts (Eq. 1, 2, 8 and 3-7).

    The first sample is the reference; the result has one pose per sample.
    """
    tl = np.asarray(ticks_left, dtype=float)
    tr = np.asarray(ticks_right, dtype=float)
    du_l, du_r = wheel_travel_from_ticks(np.diff(tl), np.diff(tr), params)
    dp, dth = wheel_travel_to_motion(du_l, du_r, params.wheelbase_m, epsilon)
    return integrate(dp, dth, pose0, method)
