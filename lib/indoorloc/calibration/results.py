"""Calibration results as objects the fusion methods use, and as a log's ``[calibration]``.

A log's ``meta.toml`` may carry a table (every key optional; the defaults mean
"uncalibrated")::

    [calibration]
    epsilon = 1.03          # Eq. 8: odometry divides by wheelbase_m * epsilon
    c_left = 0.9975         # UMBmark: left wheel travel = c_left * nominal travel
    c_right = 1.0025        # UMBmark: right wheel travel = c_right * nominal travel
    wheelbase_m = 0.33      # the wheelbase epsilon multiplies (default: the robot's)
    gyro_bias_rad_s = 0.005 # subtracted from the raw gyro (Sec. 4.3)
    gyro_scale = 1.0        # raw gyro = gyro_scale * true rate + bias (Eq. 10's S + B_s)

Both odometry calibrations of the book fit this one form: the thesis's epsilon alone
(``c_left = c_right = 1``), or UMBmark's ``c_L``, ``c_R`` and ``E_b`` (stored as
``epsilon``, since ``b_actual = E_b b_nominal``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from ..estimators.odometry import wheel_travel_to_motion
from ..robot import DiffDriveParams
from .umbmark import UmbmarkResult

__all__ = ["Calibration", "GyroCalibration", "OdometryCalibration"]

META_TABLE = "calibration"


@dataclass(frozen=True)
class OdometryCalibration:
    """Calibrated odometry: wheel factors (UMBmark) and the wheelbase factor (Eq. 8)."""

    epsilon: float = 1.0
    """Wheelbase factor: the turn is (dU_R - dU_L) / (wheelbase_m epsilon) (Eq. 8)."""
    c_left: float = 1.0
    """Left wheel travel per nominal travel (UMBmark c_L; 1 = nominal diameter)."""
    c_right: float = 1.0
    """Right wheel travel per nominal travel (UMBmark c_R)."""
    wheelbase_m: float | None = None
    """The wheelbase epsilon multiplies; None = the robot's nominal ``wheelbase_m``."""

    def __post_init__(self):
        for name in ("epsilon", "c_left", "c_right"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"calibration.{name} must be a positive number, got {v!r}")
        if self.wheelbase_m is not None and not self.wheelbase_m > 0:
            raise ValueError(f"calibration.wheelbase_m must be positive, got {self.wheelbase_m!r}")

    @classmethod
    def from_umbmark(cls, result: UmbmarkResult) -> OdometryCalibration:
        return cls(result.e_b, result.c_left, result.c_right, result.wheelbase_nominal_m)

    def effective_wheelbase_m(self, robot: DiffDriveParams) -> float:
        return (self.wheelbase_m or robot.wheelbase_m) * self.epsilon

    def motion(self, du_left_m, du_right_m, robot: DiffDriveParams):
        """Calibrated travel and turn (m, rad) from *nominal* wheel travel (Eq. 1 with
        the nominal C_m), by Eq. 2 and Eq. 8."""
        return wheel_travel_to_motion(
            self.c_left * np.asarray(du_left_m, dtype=float),
            self.c_right * np.asarray(du_right_m, dtype=float),
            self.wheelbase_m or robot.wheelbase_m,
            self.epsilon,
        )

    def body_velocity(self, v_left_m_s, v_right_m_s, robot: DiffDriveParams):
        """Calibrated speed and yaw rate (m/s, rad/s) from nominal wheel speeds (Eq. 5, 8)."""
        return self.motion(v_left_m_s, v_right_m_s, robot)

    def robot(self, robot: DiffDriveParams) -> DiffDriveParams:
        """The robot as the calibrated odometry models it (diameters and wheelbase)."""
        return robot.with_(
            wheel_diameter_left_m=self.c_left * robot.left_diameter_m,
            wheel_diameter_right_m=self.c_right * robot.right_diameter_m,
            wheelbase_m=self.effective_wheelbase_m(robot),
        )


@dataclass(frozen=True)
class GyroCalibration:
    """Calibrated gyro: ``omega = (omega_raw - bias) / scale`` (Sec. 4.3, Eq. 10)."""

    bias_rad_s: float = 0.0
    """Output at rest, rad/s (the thesis: about 0.3 deg/s)."""
    scale: float = 1.0
    """Output per unit true rate (1 = no scale error)."""

    def __post_init__(self):
        if not math.isfinite(self.bias_rad_s):
            raise ValueError(f"calibration.gyro_bias_rad_s must be finite, got {self.bias_rad_s!r}")
        if not (math.isfinite(self.scale) and self.scale > 0):
            raise ValueError(f"calibration.gyro_scale must be positive, got {self.scale!r}")

    def correct(self, omega_raw_rad_s):
        """Bias- and scale-corrected yaw rate."""
        return (np.asarray(omega_raw_rad_s, dtype=float) - self.bias_rad_s) / self.scale


_META_KEYS = {
    "epsilon": ("odometry", "epsilon"),
    "c_left": ("odometry", "c_left"),
    "c_right": ("odometry", "c_right"),
    "wheelbase_m": ("odometry", "wheelbase_m"),
    "gyro_bias_rad_s": ("gyro", "bias_rad_s"),
    "gyro_scale": ("gyro", "scale"),
}


@dataclass(frozen=True)
class Calibration:
    """Odometry and gyro calibration together: what ``[calibration]`` in meta.toml holds."""

    odometry: OdometryCalibration = field(default_factory=OdometryCalibration)
    gyro: GyroCalibration = field(default_factory=GyroCalibration)

    def to_meta(self) -> dict:
        """The ``[calibration]`` table (keys of the module docstring; None left out)."""
        parts = {"odometry": asdict(self.odometry), "gyro": asdict(self.gyro)}
        table = {key: parts[p][f] for key, (p, f) in _META_KEYS.items()}
        return {k: float(v) for k, v in table.items() if v is not None}

    @classmethod
    def from_meta(cls, meta: dict) -> Calibration:
        """Read ``meta["calibration"]`` (absent: uncalibrated). Unknown keys are errors."""
        table = meta.get(META_TABLE, {}) or {}
        if not isinstance(table, dict):
            raise ValueError(f"meta.toml: [{META_TABLE}] must be a table")
        unknown = sorted(set(table) - set(_META_KEYS))
        if unknown:
            raise ValueError(
                f"meta.toml [{META_TABLE}]: unknown key(s) {', '.join(unknown)}; "
                f"known: {', '.join(_META_KEYS)}"
            )
        args: dict[str, dict] = {"odometry": {}, "gyro": {}}
        for key, value in table.items():
            part, name = _META_KEYS[key]
            if not isinstance(value, int | float) or isinstance(value, bool):
                raise ValueError(f"meta.toml [{META_TABLE}] {key}: not a number: {value!r}")
            args[part][name] = float(value)
        return cls(OdometryCalibration(**args["odometry"]), GyroCalibration(**args["gyro"]))
