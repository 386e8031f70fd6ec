"""Safe mode: the thesis GUI's module 2 (Sec. 3.3) as a state machine on sonar ranges.

"When the estimated distance is within 100 mm, the mobile robot will pause for one
second and move 200 mm backward and navigate itself away from the obstacle." The eight
front sonars (:mod:`indoorloc.sensors.sonar`) are watched; the states are

``CLEAR``     pass the driving command through; any range <= ``stop_range_m`` -> PAUSE
``PAUSE``     command zero for ``pause_s`` (the robot brakes at its limit, then stands)
``BACK_OFF``  reverse straight at ``back_off_speed_m_s`` until ``back_off_m`` from where
              the back-off began (on the pose estimate; the ring sees nothing behind)
``TURN``      turn on the spot towards the freer side (larger mean range) until the
              heading has changed by ``turn_angle_rad``; then CLEAR

The comparison is ``<=``: the sonar model blanks echoes nearer than its 0.1 m minimum
range *to* 0.1 m, so an obstacle that close reads exactly 0.1 m.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np

from ..geometry import angle_diff
from ..sensors.sonar import SonarParams

__all__ = ["SafeMode", "SafeModeParams", "SafeState"]


class SafeState(enum.Enum):
    CLEAR = "clear"
    PAUSE = "pause"
    BACK_OFF = "back_off"
    TURN = "turn"


@dataclass(frozen=True)
class SafeModeParams:
    """The thesis's safe-mode numbers and the choices it leaves open."""

    stop_range_m: float = 0.10
    """Trigger: any front sonar at or below this (thesis: 100 mm)."""
    pause_s: float = 1.0
    """Standstill after the trigger (thesis: one second)."""
    back_off_m: float = 0.20
    """Reverse this far (thesis: 200 mm)."""
    back_off_speed_m_s: float = 0.1
    """Reversing speed: the thesis's travel speed (Sec. 4.9.3)."""
    turn_angle_rad: float = math.radians(45.0)
    """How far to turn away (thesis: "away from the obstacle", no figure): 45 deg takes the
    obstacle out of the two central beams (+/-10 deg, 25 deg wide)."""
    turn_rate_rad_s: float = math.radians(30.0)
    """Turning speed, as the simulated lab's on-the-spot turns."""
    sonar_angles_rad: tuple[float, ...] = SonarParams().mount_angles_rad
    """Pointing direction of each sonar (robot frame): decides left from right."""

    def __post_init__(self):
        for name in ("stop_range_m", "pause_s", "back_off_m", "back_off_speed_m_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"SafeModeParams.{name} must be > 0, got {getattr(self, name)}")
        if not (self.turn_angle_rad > 0 and self.turn_rate_rad_s > 0):
            raise ValueError("SafeModeParams: turn_angle_rad and turn_rate_rad_s must be > 0")


@dataclass
class SafeMode:
    """The state machine. Call :meth:`step` every control period.

    ``history`` records (t_s, state entered, pose) at every transition, which is what
    the tests and the chapter's timeline read.
    """

    params: SafeModeParams = field(default_factory=SafeModeParams)
    state: SafeState = SafeState.CLEAR
    history: list = field(default_factory=list)

    def __post_init__(self):
        self._t_enter = 0.0
        self._pose_enter = np.zeros(3)
        self._turn_sign = 1.0

    def _enter(self, state: SafeState, t_s: float, pose) -> None:
        self.state = state
        self._t_enter = t_s
        self._pose_enter = np.asarray(pose, dtype=float).copy()
        self.history.append((t_s, state, self._pose_enter))

    @property
    def active(self) -> bool:
        return self.state is not SafeState.CLEAR

    def step(self, t_s: float, pose, ranges_m) -> tuple[float, float] | None:
        """The safe-mode command (v_m_s, omega_rad_s), or None to let the driver drive.

        ``ranges_m``: the newest reading of each front sonar (None when none has
        arrived yet); ``pose``: the robot's pose estimate.
        """
        p = self.params
        if self.state is SafeState.CLEAR:
            if ranges_m is None:
                return None
            r = np.asarray(ranges_m, dtype=float)
            if r.shape != (len(p.sonar_angles_rad),):
                raise ValueError(
                    f"SafeMode: expected {len(p.sonar_angles_rad)} sonar ranges, got {r.shape}"
                )
            if not np.min(r) <= p.stop_range_m:
                return None
            left = np.asarray(p.sonar_angles_rad) > 0
            # Turn towards the side with more room (ties: to the left).
            self._turn_sign = 1.0 if r[left].mean() >= r[~left].mean() else -1.0
            self._enter(SafeState.PAUSE, t_s, pose)
        if self.state is SafeState.PAUSE:
            if t_s - self._t_enter < p.pause_s - 1e-9:
                return 0.0, 0.0
            self._enter(SafeState.BACK_OFF, t_s, pose)
        if self.state is SafeState.BACK_OFF:
            moved = float(np.hypot(*(np.asarray(pose[:2]) - self._pose_enter[:2])))
            if moved < p.back_off_m:
                return -p.back_off_speed_m_s, 0.0
            self._enter(SafeState.TURN, t_s, pose)
        if self.state is SafeState.TURN:
            turned = abs(angle_diff(pose[2], self._pose_enter[2]))
            if turned < p.turn_angle_rad:
                return 0.0, self._turn_sign * p.turn_rate_rad_s
            self._enter(SafeState.CLEAR, t_s, pose)
        return None
