"""Dead reckoning as online estimators: ``odometry`` and ``calibrated_odometry``.

Thesis Sec. 2.1.2.1 (Eq. 1-8) and Sec. 4.2-4.3. Both methods read the wheels
(``wheels.csv``: cumulative ticks or wheel rim speeds) or, when a log has no wheel
stream, the robot's own body velocity (``odometry.csv``: v, omega). ``odometry`` uses
the nominal robot of ``meta.toml [robot]``; ``calibrated_odometry`` also applies the
corrections of ``meta.toml [calibration]`` (:class:`Calibration`).

Ticks become travel in :class:`~indoorloc.fusion.motion_input.MotionInput` (its
docstring gives the sampling convention: a sample is the mean over the interval that
ends at it; a gap's counts span the gap). Each interval is integrated as the
circular arc of constant travel and turn (``"exact"`` in
:mod:`indoorloc.estimators.odometry`), so dead reckoning on noiseless data that holds
its speeds over each interval is exact.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import asdict, dataclass, fields
from typing import ClassVar

import numpy as np

from ..geometry import wrap_angle
from .base import MOTION, Estimator, register_method
from .motion_input import MotionInput
from .noise import stated_gyro_bias

__all__ = ["CalibratedOdometry", "Calibration", "MotionSource", "Odometry", "arc_step"]


@dataclass(frozen=True)
class Calibration:
    """Systematic corrections for the wheels and the gyro: the ``[calibration]`` table.

    A log's ``meta.toml`` may carry them (the calibration chapter writes them)::

        [calibration]
        epsilon = 1.03          # Eq. 8: effective wheelbase = epsilon * wheelbase_m
        c_left = 0.9975         # UMBmark c_L: true left travel = c_left * nominal
        c_right = 1.0025        # UMBmark c_R
        gyro_bias_rad_s = 0.0052  # gyro output at rest, subtracted (Sec. 4.3)
        gyro_scale = 1.0        # gyro output = gyro_scale * true rate + bias (Eq. 10)

    Every field is optional; a missing one keeps its identity value (the bias: the gyro's
    ``[sensors.gyro.noise] bias_rad_s`` when stated).
    """

    epsilon: float = 1.0
    """Wheelbase factor of Eq. 8 (UMBmark's E_b): the yaw rate is (V_R - V_L) / (D epsilon)."""
    c_left: float = 1.0
    """Left wheel travel correction (UMBmark's c_L, unequal wheel diameters)."""
    c_right: float = 1.0
    """Right wheel travel correction (UMBmark's c_R)."""
    gyro_bias_rad_s: float = 0.0
    """Gyro bias, rad/s: the stationary mean the thesis subtracts (about 0.3 deg/s)."""
    gyro_scale: float = 1.0
    """Gyro scale factor S + B_s of Eq. 10 (1 = ideal): reading = scale * rate + bias."""
    odometry_delay_s: float = 0.0
    """How long logged velocity commands lead the motion they command, s (0: odometry
    measures the motion). The recommended estimator holds each odometry message this
    long (:mod:`indoorloc.fusion.recommended`); the others take the stamps as they are."""

    @classmethod
    def from_meta(cls, meta: dict | None) -> Calibration:
        """Read ``meta["calibration"]``; a ValueError names any bad field."""
        table = (meta or {}).get("calibration", {})
        if not isinstance(table, dict):
            raise ValueError("meta.toml: calibration: must be a table")
        known = [f.name for f in fields(cls)]
        values = {}
        for key, value in table.items():
            where = f"meta.toml: calibration.{key}"
            if key not in known:
                close = difflib.get_close_matches(key, known, n=1, cutoff=0.5)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                raise ValueError(f"{where}: unknown field{hint}; known: {', '.join(known)}")
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError(f"{where}: must be a number, found {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"{where}: must be finite, found {value!r}")
            if key not in ("gyro_bias_rad_s", "odometry_delay_s") and value <= 0:
                raise ValueError(f"{where}: must be positive, found {value!r}")
            values[key] = float(value)
        values["gyro_bias_rad_s"] = stated_gyro_bias(meta, 0.0)  # or the gyro's stated bias
        return cls(**values)

    def to_meta(self) -> dict:
        """The ``[calibration]`` table for ``meta.toml``."""
        return asdict(self)

    def gyro_rate(self, omega_measured_rad_s: float) -> float:
        """Calibrated yaw rate from a raw gyro reading (inverse of Eq. 10 without noise)."""
        return (omega_measured_rad_s - self.gyro_bias_rad_s) / self.gyro_scale


IDENTITY = Calibration()

MotionSource = MotionInput
"""The motion input's former name (:class:`~indoorloc.fusion.motion_input.MotionInput`)."""


def arc_step(x: float, y: float, theta: float, d_travel_m: float, d_theta_rad: float):
    """One step along the arc of constant travel and turn (Eq. 3-7, ``"exact"``).

    Scalar on purpose: online estimators call it once per message, where numpy's
    per-call overhead would dominate.
    """
    half = 0.5 * d_theta_rad
    chord = d_travel_m * (math.sin(half) / half if abs(half) > 1e-9 else 1.0 - half * half / 6)
    heading = theta + half
    return (
        x + chord * math.cos(heading),
        y + chord * math.sin(heading),
        float(wrap_angle(theta + d_theta_rad)),
    )


class _DeadReckoning(Estimator):
    calibrated: ClassVar[bool] = False
    requires_streams = (MOTION,)

    def __init__(self, robot=None, meta=None, calibration: Calibration | None = None):
        super().__init__(robot, meta)
        if calibration is None:
            calibration = Calibration.from_meta(self.meta) if self.calibrated else IDENTITY
        self.calibration = calibration
        self.motion: MotionInput | None = None
        self._pose = (0.0, 0.0, 0.0)

    def start(self, t_s, pose0, cov0=None):
        self.t_s = float(t_s)
        self._pose = tuple(np.asarray(pose0, dtype=float).tolist())
        self.motion = MotionInput(self.robot, self.calibration, self.streams_available)
        self.motion.reset(self.t_s)

    @property
    def pose(self):
        return np.array(self._pose)

    def estimate_row(self) -> tuple[float, ...]:
        return (*self._pose, *(math.nan,) * 6)  # no covariance kept

    def _advance(self, inc) -> bool:
        if inc is None:
            return False
        _, du_l, du_r = inc
        m = self.motion
        self._pose = arc_step(*self._pose, m.travel(du_l, du_r), m.turn(du_l, du_r))
        return True

    def on_wheels(self, t_s, data):
        return self._advance(self.motion.wheels(t_s, data))

    def on_odometry(self, t_s, data):
        return self._advance(self.motion.odometry(t_s, data))


@register_method("odometry")
class Odometry(_DeadReckoning):
    """Uncalibrated dead reckoning with the nominal robot (Eq. 1-7); no covariance kept."""


@register_method("calibrated_odometry")
class CalibratedOdometry(_DeadReckoning):
    """Dead reckoning with the corrections of ``[calibration]`` (Eq. 8, UMBmark c_L, c_R)."""

    calibrated = True
