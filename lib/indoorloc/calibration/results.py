"""Calibration results as the ``[calibration]`` table the fusion methods read.

The table and its reader are :class:`indoorloc.fusion.odometry.Calibration` (one
definition for writer and reader): ``epsilon`` (Eq. 8, effective wheelbase
``epsilon * wheelbase_m`` of the log's robot), ``c_left``, ``c_right`` (UMBmark's wheel
factors on the nominal travel), ``gyro_bias_rad_s`` and ``gyro_scale`` (Sec. 4.3,
``raw = gyro_scale * rate + gyro_bias_rad_s``). The functions here fill it from what
this package measures. Both odometry calibrations of the book fit it: the thesis's
epsilon alone (``c_left = c_right = 1``), or UMBmark's ``c_L``, ``c_R`` and ``E_b``
(stored as ``epsilon``, since ``b_actual = E_b b_nominal``).
"""

from __future__ import annotations

from dataclasses import replace

from ..fusion.odometry import Calibration
from ..robot import DiffDriveParams
from .epsilon import EpsilonEstimate
from .gyro import BiasEstimate, ScaleEstimate
from .umbmark import UmbmarkResult

__all__ = ["Calibration", "calibrated_robot", "from_epsilon", "from_gyro", "from_umbmark"]

UNCALIBRATED = Calibration()


def from_umbmark(result: UmbmarkResult, base: Calibration = UNCALIBRATED) -> Calibration:
    """UMBmark's wheel factors and wheelbase ratio (E_b as epsilon) on top of ``base``."""
    return replace(base, epsilon=result.e_b, c_left=result.c_left, c_right=result.c_right)


def from_epsilon(estimate: EpsilonEstimate, base: Calibration = UNCALIBRATED) -> Calibration:
    """The thesis's wheelbase factor (Eq. 8) on top of ``base`` (wheels left as they are)."""
    return replace(base, epsilon=estimate.epsilon)


def from_gyro(
    bias: BiasEstimate, scale: ScaleEstimate | None = None, base: Calibration = UNCALIBRATED
) -> Calibration:
    """The gyro's bias at rest and (if measured) its scale factor on top of ``base``."""
    out = replace(base, gyro_bias_rad_s=bias.bias_rad_s)
    return out if scale is None else replace(out, gyro_scale=scale.scale)


def calibrated_robot(robot: DiffDriveParams, calibration: Calibration) -> DiffDriveParams:
    """The robot as calibrated odometry models it: diameters ``c D``, wheelbase ``epsilon b``.

    Driving by odometry built on these parameters is driving by calibrated odometry.
    """
    return robot.with_(
        wheel_diameter_left_m=calibration.c_left * robot.left_diameter_m,
        wheel_diameter_right_m=calibration.c_right * robot.right_diameter_m,
        wheelbase_m=calibration.epsilon * robot.wheelbase_m,
    )
