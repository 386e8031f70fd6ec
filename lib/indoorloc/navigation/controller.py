"""Go-to-pose in polar coordinates: thesis Sec. 4.8, Eq. 25-26, after Aicardi et al. (1995).

The robot at pose (x, y, theta) is steered to a goal (x_g, y_g, theta_g). With the
bearing ``beta = atan2(y_g - y, x_g - x)`` of the goal seen from the robot, the error
coordinates are (Eq. 25)

    rho   = |goal - robot|            distance to the goal
    gamma = beta - theta              error angle: heading against the line to the goal
    delta = beta - theta_g            the line to the goal against the goal's heading

and they evolve as ``rho' = -v cos(gamma)``, ``gamma' = -omega + v sin(gamma) / rho``,
``delta' = v sin(gamma) / rho``. The law of Aicardi, Casalino, Bicchi and Balestrino
(IEEE RAM 2(1), 1995), which the thesis's Eq. 26 prints with typos, is

    v     = k1 rho cos(gamma)
    omega = k2 gamma + k1 (sin(gamma) cos(gamma) / gamma) (gamma + k3 delta)

With ``V = rho^2 / 2 + (gamma^2 + k3 delta^2) / 2`` it gives
``dV/dt = -k1 cos^2(gamma) rho^2 - k2 gamma^2 <= 0`` (:mod:`.lyapunov`), and the goal
(rho, gamma, delta) = 0 is reached with the goal's heading, since theta - theta_g =
delta - gamma.

Limits. The law asks for speeds proportional to the distance, far beyond a Pioneer
3-DX's. :func:`saturate` scales ``v`` and ``omega`` by one common factor: the robot then
traces *the same path* more slowly (a change of time scale), and ``dV/dt`` keeps its
sign. Acceleration limits (:class:`VelocityLimiter`) cannot be written as a time scale;
they make the robot lag the law, and ``V`` may then rise briefly (Chapter "Driving to a
goal" measures by how much).

Driving backwards. The thesis "normalised the error angle to [-90, 90] deg". Here that is
read as: a leg may be driven in reverse, treating the robot's back as its front. In that
branch the robot's and the goal's headings are both turned by pi, so ``gamma`` and
``delta`` shift by pi, the law is applied unchanged, and the sign of ``v`` flips. The
branch is chosen once per leg, the one with the smaller ``V`` (for k3 -> 0 that is
|gamma| <= 90 deg, the thesis's rule) and kept: switching branches mid-leg would make
``V`` jump.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..robot import PIONEER_3DX, DiffDriveParams

__all__ = [
    "ControllerParams",
    "GoToPose",
    "VelocityLimiter",
    "aicardi_law",
    "branch_errors",
    "choose_branch",
    "heading_error",
    "polar_errors",
    "saturate",
    "speed_limits",
]


@dataclass(frozen=True)
class ControllerParams:
    """Gains, branch choice and stopping rule of the go-to-pose controller."""

    k1: float = 1.8
    """Gain on distance, 1/s (thesis Sec. 4.8: 1.8)."""
    k2: float = 1.8
    """Gain on the error angle, 1/s (thesis Sec. 4.8: 1.8)."""
    k3: float = 0.25
    """Weight of delta, dimensionless. The thesis gives none; near the goal the angles obey
    ``s^2 + k2 s + k1^2 k3 = 0``, and 0.25 = k2^2 / (4 k1^2) makes that critically damped."""
    allow_reverse: bool = True
    """Drive a leg backwards when that starts at a lower V (the thesis's +/-90 deg rule)."""
    cruise_speed_m_s: float | None = 0.1
    """Top forward speed on a leg (thesis Sec. 4.9.3: 0.1 m/s); None = the robot's limit."""
    braking_fraction: float = 0.5
    """Plan the braking before a goal at this fraction of the acceleration limit. At 1 the
    ramp's lag of a control period lets the robot pass the goal by millimetres."""
    goal_tolerance_m: float = 0.005
    """A leg is done within this distance of the goal (then the robot only turns on the
    spot, until it is three times as far again) ..."""
    heading_tolerance_rad: float = math.radians(1.0)
    """... and this heading error (the tests ask for 1 cm and 2 deg)."""

    def __post_init__(self):
        for name in ("k1", "k2", "k3", "goal_tolerance_m", "heading_tolerance_rad"):
            if not getattr(self, name) > 0:
                raise ValueError(f"ControllerParams.{name} must be > 0, got {getattr(self, name)}")
        if not 0 < self.braking_fraction <= 1:
            raise ValueError(
                f"ControllerParams.braking_fraction must be in (0, 1], got {self.braking_fraction}"
            )
        if self.cruise_speed_m_s is not None and not self.cruise_speed_m_s > 0:
            raise ValueError("ControllerParams.cruise_speed_m_s must be > 0 or None")


def _wrap(angle_rad: float) -> float:
    return math.remainder(angle_rad, 2.0 * math.pi)


def polar_errors(pose, goal) -> tuple[float, float, float]:
    """(rho_m, gamma_rad, delta_rad) of Eq. 25 for ``pose`` and ``goal`` (x, y, theta).

    Angles are wrapped to [-pi, pi] (``math.remainder``: scalar and fast, as the ODE
    right-hand side calls this often): ``V`` is unchanged by the wrap (it squares them),
    and the robot turns the short way. At rho = 0 the bearing is undefined; it is then taken
    along the goal heading, so delta = 0 and the robot turns on the spot.
    """
    x, y, theta = (float(c) for c in pose)
    xg, yg, theta_g = (float(c) for c in goal)
    dx, dy = xg - x, yg - y
    rho = math.hypot(dx, dy)
    bearing = math.atan2(dy, dx) if rho > 0.0 else theta_g
    return rho, _wrap(bearing - theta), _wrap(bearing - theta_g)


def branch_errors(rho: float, gamma: float, delta: float, reverse: bool):
    """Errors seen by the law in the forward or the reverse branch (module docstring)."""
    if not reverse:
        return rho, gamma, delta
    return rho, _wrap(gamma + math.pi), _wrap(delta + math.pi)


def heading_error(pose, goal) -> float:
    """theta - theta_g wrapped to [-pi, pi]."""
    return _wrap(float(pose[2]) - float(goal[2]))


def aicardi_law(rho, gamma, delta, params: ControllerParams):
    """Eq. 26 as Aicardi et al. (1995) write it: (v_m_s, omega_rad_s) before any limit.

    ``sin(gamma) cos(gamma) / gamma`` is written ``cos(gamma) sinc(gamma / pi)``, which is
    finite (1) at gamma = 0.
    """
    rho, gamma, delta = (np.asarray(a, dtype=float) for a in (rho, gamma, delta))
    k1, k2, k3 = params.k1, params.k2, params.k3
    v = k1 * rho * np.cos(gamma)
    omega = k2 * gamma + k1 * np.cos(gamma) * np.sinc(gamma / np.pi) * (gamma + k3 * delta)
    if v.ndim == 0:
        return float(v), float(omega)
    return v, omega


def speed_limits(
    params: ControllerParams, robot: DiffDriveParams, rho_m: float | None = None
) -> tuple[float, float]:
    """(v_max_m_s, omega_max_rad_s) on a leg.

    The cruise speed capped by the robot's limits and, given the distance ``rho_m``, by
    the speed from which the robot can still brake to rest at the goal,
    ``sqrt(2 f a_max rho)`` with ``f = braking_fraction``. That cap is one more common
    scale (:func:`saturate`), so the path and the decrease of V are kept; without it a
    robot at 1.2 m/s would need 2.4 m (at 0.3 m/s^2) to stop and overshoot.

    The turn rate is capped at ``alpha_max / (k1 + k2)``: near the goal the law's
    ``omega ~ (k1 + k2) gamma`` changes at about ``(k1 + k2) omega``, and a command that
    changes faster than the yaw acceleration limit cannot be followed; the lag then
    feeds a limit cycle (seen at full speed without this cap: +/-80 deg swings about the
    goal heading). Also a common scale.
    """
    v_max = robot.max_speed_m_s
    if params.cruise_speed_m_s is not None:
        v_max = min(v_max, params.cruise_speed_m_s)
    if rho_m is not None:
        decel = params.braking_fraction * robot.max_accel_m_s2
        v_max = min(v_max, math.sqrt(2.0 * decel * rho_m))
    omega_max = min(robot.max_yaw_rate_rad_s, robot.max_yaw_accel_rad_s2 / (params.k1 + params.k2))
    return v_max, omega_max


def saturate(v_m_s, omega_rad_s, v_max_m_s: float, omega_max_rad_s: float):
    """Scale (v, omega) by one factor so that |v| <= v_max and |omega| <= omega_max.

    A common factor keeps the ratio omega / v, hence the path's curvature: the robot
    follows the unsaturated path, only slower, and dV/dt keeps its sign (it is linear in
    (v, omega)). Clipping each channel on its own would bend the path.
    """
    scale = 1.0
    if abs(v_m_s) > v_max_m_s:
        scale = v_max_m_s / abs(v_m_s)
    if abs(omega_rad_s) * scale > omega_max_rad_s:
        scale = omega_max_rad_s / abs(omega_rad_s)
    return v_m_s * scale, omega_rad_s * scale


class VelocityLimiter:
    """Rate limits on commanded speeds: the P3-DX's acceleration limits (ARIA's TransAccel
    and RotAccel), applied per channel as the robot's firmware does.

    ``apply(v, omega, dt)`` returns the speeds actually reached after ``dt_s``, starting
    from the previous output (zero at first).
    """

    def __init__(self, robot: DiffDriveParams = PIONEER_3DX, v0_m_s=0.0, omega0_rad_s=0.0):
        self.robot = robot
        self.v_m_s = float(v0_m_s)
        self.omega_rad_s = float(omega0_rad_s)

    def apply(self, v_cmd_m_s: float, omega_cmd_rad_s: float, dt_s: float):
        if not dt_s > 0:
            raise ValueError(f"VelocityLimiter.apply: dt_s must be > 0, got {dt_s}")
        dv = self.robot.max_accel_m_s2 * dt_s
        dw = self.robot.max_yaw_accel_rad_s2 * dt_s
        self.v_m_s += float(np.clip(v_cmd_m_s - self.v_m_s, -dv, dv))
        self.omega_rad_s += float(np.clip(omega_cmd_rad_s - self.omega_rad_s, -dw, dw))
        return self.v_m_s, self.omega_rad_s


def choose_branch(pose, goal, params: ControllerParams) -> bool:
    """True for the reverse branch: the one starting at the lower V (module docstring)."""
    if not params.allow_reverse:
        return False
    rho, gamma, delta = polar_errors(pose, goal)
    # rho^2 is common to both branches: compare the angle part of V only.
    _, g_rev, d_rev = branch_errors(rho, gamma, delta, True)
    return bool(g_rev**2 + params.k3 * d_rev**2 < gamma**2 + params.k3 * delta**2)


class GoToPose:
    """The go-to-pose controller for one leg: pose in, (v, omega) out.

    Parameters
    ----------
    goal : (3,)
        Goal pose (x_m, y_m, theta_rad).
    params, robot
        Gains and stopping rule; the robot whose limits apply.

    The reverse/forward branch is latched at the first call of :meth:`command`. Within
    ``goal_tolerance_m`` of the goal's position the robot only turns on the spot to the
    goal heading (until it is three tolerances away again); in position and within the
    heading tolerance the command is zero and :attr:`done` is true. A caller ends the
    leg when the controller is done and the robot is at rest (:class:`.MissionRunner`
    latches that).
    """

    def __init__(self, goal, params: ControllerParams | None = None, robot=PIONEER_3DX):
        self.goal = np.asarray(goal, dtype=float)
        if self.goal.shape != (3,) or not np.all(np.isfinite(self.goal)):
            raise ValueError(f"GoToPose: goal must be 3 finite numbers, got {goal!r}")
        self.params = params or ControllerParams()
        self.robot = robot
        self.reverse: bool | None = None
        self.done = False
        self._in_position = False

    def command(self, pose) -> tuple[float, float]:
        """Saturated law at ``pose`` (no acceleration limit: see :class:`VelocityLimiter`)."""
        if self.reverse is None:
            self.reverse = choose_branch(pose, self.goal, self.params)
        rho, gamma, delta = polar_errors(pose, self.goal)
        # Hysteresis: in position below the tolerance, out again only beyond three times
        # it, so that an estimate hovering at the boundary cannot flip between modes.
        tol = self.params.goal_tolerance_m
        self._in_position = rho < (3.0 * tol if self._in_position else tol)
        heading_err = heading_error(pose, self.goal)
        self.done = self._in_position and abs(heading_err) < self.params.heading_tolerance_rad
        if self.done:
            return 0.0, 0.0
        if self._in_position:
            # In position: the bearing of a goal a few millimetres away is noise (a pose
            # estimate jitters by that much), so take the rho = 0 convention of
            # polar_errors: v = 0, turn on the spot with omega = (k1 + k2) gamma.
            # (The same in either branch: turning both headings by pi keeps their difference.)
            errs = (0.0, -heading_err, 0.0)
        else:
            errs = branch_errors(rho, gamma, delta, self.reverse)
        v, omega = aicardi_law(*errs, self.params)
        if self.reverse:
            v = -v
        return saturate(v, omega, *speed_limits(self.params, self.robot, errs[0]))
