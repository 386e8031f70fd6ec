"""The Lyapunov function of the go-to-pose law (Aicardi et al. 1995; thesis Sec. 4.8).

    V     = rho^2 / 2 + (gamma^2 + k3 delta^2) / 2
    dV/dt = -rho v cos(gamma) - gamma omega + (gamma + k3 delta) v sin(gamma) / rho

The second line is the chain rule through the error dynamics of Eq. 25 for *any*
(v, omega); under the law of :func:`~indoorloc.navigation.controller.aicardi_law` it
reduces to ``-k1 cos^2(gamma) rho^2 - k2 gamma^2``.
"""

from __future__ import annotations

import numpy as np

from .controller import ControllerParams, branch_errors, choose_branch, polar_errors

__all__ = ["lyapunov_along", "lyapunov_rate", "lyapunov_rate_closed_loop", "lyapunov_value"]


def lyapunov_value(rho, gamma, delta, k3: float):
    """V = (rho^2 + gamma^2 + k3 delta^2) / 2 (arrays broadcast)."""
    rho, gamma, delta = (np.asarray(a, dtype=float) for a in (rho, gamma, delta))
    out = 0.5 * (rho**2 + gamma**2 + k3 * delta**2)
    return float(out) if out.ndim == 0 else out


def lyapunov_rate(rho, gamma, delta, v_m_s, omega_rad_s, k3: float):
    """dV/dt for speeds (v, omega) in the branch's frame (chain rule through Eq. 25)."""
    rho, gamma, delta, v, w = (
        np.asarray(a, dtype=float) for a in (rho, gamma, delta, v_m_s, omega_rad_s)
    )
    out = -rho * v * np.cos(gamma) - gamma * w + (gamma + k3 * delta) * v * np.sin(gamma) / rho
    return float(out) if out.ndim == 0 else out


def lyapunov_rate_closed_loop(rho, gamma, params: ControllerParams):
    """dV/dt under the unsaturated law: -k1 cos^2(gamma) rho^2 - k2 gamma^2."""
    rho, gamma = np.asarray(rho, dtype=float), np.asarray(gamma, dtype=float)
    out = -params.k1 * np.cos(gamma) ** 2 * rho**2 - params.k2 * gamma**2
    return float(out) if out.ndim == 0 else out


def lyapunov_along(poses, goal, params: ControllerParams, reverse: bool | None = None):
    """V at each pose (N, 3) of a trajectory towards ``goal``, in one branch.

    The branch defaults to the one the controller latches at the first pose.
    """
    poses = np.atleast_2d(np.asarray(poses, dtype=float))
    if reverse is None:
        reverse = choose_branch(poses[0], goal, params)
    errs = np.array([branch_errors(*polar_errors(p, goal), reverse) for p in poses])
    return lyapunov_value(errs[:, 0], errs[:, 1], errs[:, 2], params.k3)
