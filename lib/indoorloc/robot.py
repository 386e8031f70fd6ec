"""Differential-drive robot parameters: the one place they are defined.

Defaults describe a Pioneer 3-DX (ActivMedia/Adept MobileRobots), the robot of the
thesis (Sec. 3.1). Sources: the thesis; the P3-DX operations manual and ARIA
parameter files as summarised in ``shared/notes/facts.md``. Where sources disagree
(the track width: 0.316, 0.33 or about 0.357 m) the nominal value is a choice and the
*effective* value is what calibration finds (Chapter "Calibrating odometry").
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace

__all__ = ["PIONEER_3DX", "DiffDriveParams"]


@dataclass(frozen=True)
class DiffDriveParams:
    """Geometry, encoders and limits of a differential-drive robot.

    Every field carries its unit in its name. The conversion factor of thesis
    Eq. 1 is :attr:`metres_per_tick`.
    """

    wheel_diameter_m: float = 0.195
    """Drive wheel diameter D_n (P3-DX: 195 mm)."""
    wheelbase_m: float = 0.330
    """Distance D between the wheels' contact points (Eq. 2, 7); nominal."""
    encoder_ticks_per_rev: int = 500
    """Encoder resolution C_e at the motor shaft (P3-DX: 500 ticks)."""
    gear_ratio: float = 75.0
    """Reduction n between motor and wheel (public P3-DX URDF: about 75:1)."""
    wheel_diameter_left_m: float | None = None
    """Per-wheel diameters when they differ (systematic error); None = nominal."""
    wheel_diameter_right_m: float | None = None
    max_speed_m_s: float = 1.2
    """Top translational speed (P3-DX spec 1.2 m/s)."""
    max_yaw_rate_rad_s: float = math.radians(300.0)
    """Rotational speed limit used by the controllers (ARIA allows up to 500 deg/s)."""
    max_accel_m_s2: float = 0.3
    """Translational acceleration limit (ARIA default TransAccel 300 mm/s^2)."""
    max_yaw_accel_rad_s2: float = math.radians(100.0)
    """Rotational acceleration limit (ARIA default RotAccel 100 deg/s^2)."""
    mass_kg: float = 9.0
    length_m: float = 0.485
    width_m: float = 0.381
    extras: dict = field(default_factory=dict, compare=False)
    """Free-form notes carried into a log's meta.toml (not used in computation)."""

    @property
    def wheel_radius_m(self) -> float:
        return self.wheel_diameter_m / 2.0

    @property
    def left_diameter_m(self) -> float:
        return self.wheel_diameter_left_m or self.wheel_diameter_m

    @property
    def right_diameter_m(self) -> float:
        return self.wheel_diameter_right_m or self.wheel_diameter_m

    @property
    def ticks_per_wheel_rev(self) -> float:
        return self.encoder_ticks_per_rev * self.gear_ratio

    @property
    def metres_per_tick(self) -> float:
        """C_m = pi D_n / (n C_e), thesis Eq. 1 (nominal wheel)."""
        return math.pi * self.wheel_diameter_m / (self.gear_ratio * self.encoder_ticks_per_rev)

    @property
    def metres_per_tick_left(self) -> float:
        return math.pi * self.left_diameter_m / self.ticks_per_wheel_rev

    @property
    def metres_per_tick_right(self) -> float:
        return math.pi * self.right_diameter_m / self.ticks_per_wheel_rev

    def with_(self, **changes) -> DiffDriveParams:
        """A copy with some fields changed (the true robot differs from the nominal)."""
        return replace(self, **changes)

    def to_dict(self) -> dict:
        d = asdict(self)
        d.pop("extras")
        return {k: v for k, v in d.items() if v is not None}

    @classmethod
    def from_dict(cls, d: dict) -> DiffDriveParams:
        known = {f for f in cls.__dataclass_fields__ if f != "extras"}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"unknown robot parameter(s): {', '.join(unknown)}")
        return cls(**d)


PIONEER_3DX = DiffDriveParams()
"""The nominal Pioneer 3-DX of the thesis."""
