"""Closed loops on an ideal unicycle: the controller checked against its own theory.

Two integrators, for two questions:

:func:`simulate_continuous`
    The law in continuous time (``scipy.integrate.solve_ivp``, DOP853), with or without
    the speed saturation of :func:`~indoorloc.navigation.controller.saturate`: the
    setting of the Lyapunov argument.
:func:`simulate_discrete`
    What a robot does: the controller sampled every ``dt_s`` (ARIA's 100 ms cycle), the
    command held in between (zero-order hold), speed *and* acceleration limits. Between
    samples the unicycle moves exactly along the arc of the held (v, omega)
    (:func:`~indoorloc.estimators.odometry.integrate`, method ``"exact"``), so the
    only approximation is the sampling itself.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from ..estimators.odometry import integrate
from ..robot import PIONEER_3DX, DiffDriveParams
from .controller import (
    ControllerParams,
    GoToPose,
    VelocityLimiter,
    aicardi_law,
    branch_errors,
    choose_branch,
    polar_errors,
    saturate,
    speed_limits,
)
from .lyapunov import lyapunov_along

__all__ = ["IdealUnicycle", "Trajectory", "simulate_continuous", "simulate_discrete"]


@dataclass
class Trajectory:
    """A closed-loop run: samples of time, pose and the speeds applied."""

    t_s: np.ndarray
    poses: np.ndarray
    """(N, 3) x_m, y_m, theta_rad."""
    v_m_s: np.ndarray
    omega_rad_s: np.ndarray
    goal: np.ndarray
    reverse: bool
    params: ControllerParams

    @property
    def lyapunov(self) -> np.ndarray:
        """V along the run, in the branch the controller used."""
        return lyapunov_along(self.poses, self.goal, self.params, self.reverse)

    @property
    def final_distance_m(self) -> float:
        return float(np.hypot(*(self.poses[-1, :2] - self.goal[:2])))

    @property
    def final_heading_error_rad(self) -> float:
        return float(np.angle(np.exp(1j * (self.poses[-1, 2] - self.goal[2]))))


class IdealUnicycle:
    """A unicycle that does exactly what it is told: pose advances along exact arcs."""

    def __init__(self, pose0=(0.0, 0.0, 0.0)):
        self.pose = np.asarray(pose0, dtype=float).copy()

    def step(self, v_m_s: float, omega_rad_s: float, dt_s: float) -> np.ndarray:
        self.pose = integrate([v_m_s * dt_s], [omega_rad_s * dt_s], self.pose, "exact")[-1]
        return self.pose


def simulate_continuous(
    start,
    goal,
    params: ControllerParams | None = None,
    robot: DiffDriveParams = PIONEER_3DX,
    saturated: bool = False,
    t_max_s: float = 60.0,
    v_stop: float = 1e-5,
    dt_out_s: float = 0.01,
) -> Trajectory:
    """Integrate the closed loop ``x' = v cos theta, y' = v sin theta, theta' = omega``.

    Stops when V falls below ``v_stop`` (then rho < sqrt(2 v_stop) and so on) or at
    ``t_max_s``. ``saturated`` applies :func:`saturate` with the limits of
    :func:`speed_limits` (cruise speed, robot, braking distance). Tolerances (rtol
    1e-9) keep the integration error far below the changes of V the tests look at.
    """
    params = params or ControllerParams()
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    reverse = choose_branch(start, goal, params)

    def speeds(pose):
        rho, gamma, delta = branch_errors(*polar_errors(pose, goal), reverse)
        v, w = aicardi_law(rho, gamma, delta, params)
        v = -v if reverse else v
        return saturate(v, w, *speed_limits(params, robot, rho)) if saturated else (v, w)

    def rhs(_t, s):
        v, w = speeds(s)
        return [v * np.cos(s[2]), v * np.sin(s[2]), w]

    def converged(_t, s):
        rho, gamma, delta = branch_errors(*polar_errors(s, goal), reverse)
        return 0.5 * (rho**2 + gamma**2 + params.k3 * delta**2) - v_stop

    converged.terminal = True
    converged.direction = -1
    sol = solve_ivp(
        rhs, (0.0, t_max_s), start, method="DOP853", rtol=1e-9, atol=1e-12,
        events=converged, dense_output=True,
    )  # fmt: skip
    t_end = float(sol.t[-1])
    t = np.append(np.arange(0.0, t_end, dt_out_s), t_end)
    poses = sol.sol(t).T
    vw = np.array([speeds(p) for p in poses])
    return Trajectory(t, poses, vw[:, 0], vw[:, 1], goal, reverse, params)


def simulate_discrete(
    start,
    goal,
    params: ControllerParams | None = None,
    robot: DiffDriveParams = PIONEER_3DX,
    dt_s: float = 0.1,
    t_max_s: float = 300.0,
) -> Trajectory:
    """Sampled controller, speed and acceleration limits, exact arcs in between.

    Runs until the controller has declared the leg done and the robot has come to rest
    (the deceleration after "done" is part of the run), or until ``t_max_s``.
    """
    params = params or ControllerParams()
    controller = GoToPose(goal, params, robot)
    limiter = VelocityLimiter(robot)
    plant = IdealUnicycle(start)
    t, poses, vs, ws = [0.0], [plant.pose], [0.0], [0.0]
    for k in range(1, round(t_max_s / dt_s) + 1):
        v, w = limiter.apply(*controller.command(plant.pose), dt_s)
        plant.step(v, w, dt_s)
        t.append(k * dt_s)
        poses.append(plant.pose)
        vs.append(v)
        ws.append(w)
        if controller.done and v == 0.0 and w == 0.0:
            break
    return Trajectory(
        np.array(t), np.array(poses), np.array(vs), np.array(ws),
        controller.goal, bool(controller.reverse), params,
    )  # fmt: skip
