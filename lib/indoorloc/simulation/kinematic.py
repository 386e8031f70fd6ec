"""The kinematic twin: the same robot, interface and log, without a physics engine.

Pure numpy. Each wheel turns at its commanded (ramped) rate; its true radius turns that
into rim speed; rim speeds give the body's speed and yaw rate over the *true* wheelbase
(thesis Eq. 2, 5, 7), and the pose follows the exact arc of each step. There is no
slip and no floor: bumps, cracks, the slippery patch and carpet are the physics
engine's business, so this twin answers "what do the systematic errors and the sensor
noise alone do?" quickly enough for Monte Carlo runs. Walls and obstacles are still
there for the sonars (2-D ray casts against their outlines).
"""

from __future__ import annotations

import numpy as np

from ..estimators.odometry import integrate
from .engine import LabSimulator

__all__ = ["KinematicLab"]


class KinematicLab(LabSimulator):
    """A differential-drive robot integrated in closed form on a flat floor.

    Same constructor and methods as :class:`~.engine.LabSimulator`.
    """

    engine_name = "kinematic"

    def _setup(self) -> None:
        self._wheel_angle = np.zeros(2)
        self._caster = None
        rt = self.robot_true
        self._radii = np.array([rt.left_diameter_m, rt.right_diameter_m]) / 2.0

    def _initial_state(self):
        pose = self.start_pose.copy()
        return pose, np.array([*pose, 0.0, 0.0, 0.0])

    def _advance(self, wheel_rate_targets: np.ndarray) -> np.ndarray:
        rates = np.asarray(wheel_rate_targets, dtype=float)
        d_angle = rates * self.dt_s
        angles = self._wheel_angle + np.cumsum(d_angle, axis=0)
        self._wheel_angle = angles[-1].copy()
        travel = d_angle * self._radii  # rim travel of each wheel per step (m)
        d_p = travel.sum(axis=1) / 2.0
        d_theta = (travel[:, 1] - travel[:, 0]) / self.robot_true.wheelbase_m
        poses = integrate(d_p, d_theta, self._pose, method="exact")[1:]
        yaw_rate = d_theta / self.dt_s
        return np.column_stack([poses, yaw_rate, angles])

    def _ray_cast(self, origins, directions, max_range_m):
        if self._caster is None:
            from ..sensors.sonar import segments_ray_cast

            self._caster = segments_ray_cast(
                np.asarray(self.world.segments(), dtype=float).reshape(-1, 2, 2)
            )
        return self._caster(origins, directions, max_range_m)
