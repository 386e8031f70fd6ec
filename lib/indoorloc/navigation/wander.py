"""Manual drive and auto-wander: the thesis GUI's module 1 (Sec. 3.3).

"The translational speed track bar allows the user to choose the travelling speed ...
an 'auto wander' button ... overwrites all manual control commands and navigates the
robot autonomously on its own with the specified translation speed."

:class:`ManualDrive` turns the GUI's buttons into (v, omega); :class:`Wander` is a
reactive wanderer on the front sonars in the manner of ARIA's wander action (drive at
the chosen speed, turn away from what the sonars see ahead); :class:`DriveSession`
drives a robot with either, safe mode on top, and records it; :func:`drive_widget`
puts a session behind ipywidgets buttons and a speed slider for a live notebook.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ..robot import PIONEER_3DX, DiffDriveParams
from ..sensors.sonar import SonarParams, SonarRing
from .controller import VelocityLimiter
from .safe_mode import SafeMode
from .unicycle import IdealUnicycle

__all__ = ["ACTIONS", "DriveSession", "ManualDrive", "Wander", "WanderParams", "drive_widget"]

ACTIONS = ("forward", "back", "left", "right", "stop")
"""The GUI's direction buttons."""


@dataclass
class ManualDrive:
    """Direction buttons and the speed track bar -> (v_m_s, omega_rad_s)."""

    speed_m_s: float = 0.1
    """Track-bar speed (thesis experiments: 0.1 m/s)."""
    turn_rate_rad_s: float = math.radians(30.0)
    """On-the-spot turn rate of the left/right buttons."""

    def command(self, action: str) -> tuple[float, float]:
        table = {
            "forward": (self.speed_m_s, 0.0),
            "back": (-self.speed_m_s, 0.0),
            "left": (0.0, self.turn_rate_rad_s),
            "right": (0.0, -self.turn_rate_rad_s),
            "stop": (0.0, 0.0),
        }
        try:
            return table[action]
        except KeyError:
            raise ValueError(f"unknown drive action {action!r}; one of {ACTIONS}") from None


@dataclass(frozen=True)
class WanderParams:
    """Reactive wander on the front sonar ring."""

    speed_m_s: float = 0.1
    """Forward speed: the GUI's track bar."""
    avoid_range_m: float = 0.5
    """Anything this close in the four central beams (+/-10, +/-30 deg) stops the robot
    and turns it; at 0.1 m/s and 0.3 m/s^2 braking needs under 2 cm of it."""
    side_range_m: float = 0.35
    """Obstacles this close in the side beams (+/-50, +/-90 deg) steer the robot away."""
    turn_rate_rad_s: float = math.radians(30.0)
    """Turning speed when blocked."""
    steer_gain_rad_s_per_m: float = 1.5
    """Yaw rate per metre of intrusion into ``side_range_m``."""
    sonar_angles_rad: tuple[float, ...] = SonarParams().mount_angles_rad


@dataclass
class Wander:
    """Auto-wander: straight on at the track-bar speed, turn away from what is ahead.

    While blocked, the turning direction (towards the freer side when the block
    began) is kept until the way ahead is clear, so the robot does not dither in a
    corner.
    """

    params: WanderParams = field(default_factory=WanderParams)

    def __post_init__(self):
        self._turn_sign = 0.0
        ang = np.abs(np.asarray(self.params.sonar_angles_rad))
        self._front = ang < math.radians(40.0)
        self._left = np.asarray(self.params.sonar_angles_rad) > 0

    def command(self, ranges_m) -> tuple[float, float]:
        p = self.params
        if ranges_m is None:
            return 0.0, 0.0
        r = np.asarray(ranges_m, dtype=float)
        if r.shape != self._front.shape:
            raise ValueError(f"Wander: expected {self._front.size} sonar ranges, got {r.shape}")
        if np.min(r[self._front]) < p.avoid_range_m:
            if self._turn_sign == 0.0:
                self._turn_sign = 1.0 if r[self._left].mean() >= r[~self._left].mean() else -1.0
            return 0.0, self._turn_sign * p.turn_rate_rad_s
        self._turn_sign = 0.0
        side = ~self._front
        push_left = max(0.0, p.side_range_m - np.min(r[side & ~self._left]))
        push_right = max(0.0, p.side_range_m - np.min(r[side & self._left]))
        return p.speed_m_s, p.steer_gain_rad_s_per_m * (push_left - push_right)


class DriveSession:
    """A robot in a room, driven from buttons or by the wanderer, with safe mode on top.

    An ideal unicycle (:class:`~.unicycle.IdealUnicycle`) behind the P3-DX's
    acceleration limits, its front sonar ring read every control period against
    ``ray_cast`` (e.g. :meth:`~.obstacles.ObstacleMap.ray_cast`). The safe mode, as in the
    thesis's GUI, overrides both manual commands and the wanderer. Everything driven is
    recorded (``t_s``, ``poses``, ``modes``) for a figure of the session.
    """

    def __init__(
        self,
        ray_cast,
        start_pose=(0.0, 0.0, 0.0),
        sonar: SonarRing | None = None,
        robot: DiffDriveParams = PIONEER_3DX,
        dt_s: float = 0.1,
        safe_mode: SafeMode | None = None,
        wander: Wander | None = None,
    ):
        self.ray_cast = ray_cast
        self.sonar = sonar or SonarRing(SonarParams(), np.random.default_rng(0))
        self.plant = IdealUnicycle(start_pose)
        self.limiter = VelocityLimiter(robot)
        self.dt_s = dt_s
        self.safe_mode = safe_mode if safe_mode is not None else SafeMode()
        self.wander = wander or Wander()
        self.manual = ManualDrive()
        self.t_s = [0.0]
        self.poses = [self.plant.pose]
        self.modes = ["start"]

    def advance(self, mode: str, v_m_s: float, omega_rad_s: float, duration_s: float) -> str:
        """Drive for ``duration_s``: ``mode`` "manual" holds (v, omega); "wander" lets the
        wanderer drive at speed ``v_m_s``. Returns the pose as text (for a status line)."""
        if mode not in ("manual", "wander"):
            raise ValueError(
                f"DriveSession.advance: mode must be 'manual' or 'wander', not {mode!r}"
            )
        if mode == "wander":
            self.wander.params = replace(self.wander.params, speed_m_s=v_m_s)
        for _ in range(round(duration_s / self.dt_s)):
            t = self.t_s[-1]
            ranges = self.sonar.measure(self.plant.pose, self.ray_cast)
            cmd = self.safe_mode.step(t, self.plant.pose, ranges)
            used = "safe" if cmd is not None else mode
            if cmd is None:
                cmd = self.wander.command(ranges) if mode == "wander" else (v_m_s, omega_rad_s)
            v, w = self.limiter.apply(*cmd, self.dt_s)
            self.plant.step(v, w, self.dt_s)
            self.t_s.append(t + self.dt_s)
            self.poses.append(self.plant.pose)
            self.modes.append(used)
        x, y, th = self.plant.pose
        return (
            f"t = {self.t_s[-1]:.1f} s  x = {x:.2f} m  y = {y:.2f} m  "
            f"heading = {math.degrees(th):.0f} deg"
        )


def drive_widget(session: DriveSession, hold_s: float = 1.0):
    """Buttons, a speed slider (the track bar) and "auto wander", for a live notebook.

    Each direction press drives ``session`` for ``hold_s``; "auto wander" lets the
    wanderer drive for ten times that. Returns the widget box (its ``buttons``,
    ``wander``, ``speed`` and ``status`` are attributes, for tests and callers).
    """
    import ipywidgets as w

    speed = w.FloatSlider(value=session.manual.speed_m_s, min=0.05, max=0.5, step=0.05,
                          description="speed m/s")  # fmt: skip
    status = w.Label("ready")

    def press(action):
        def handler(_button):
            session.manual.speed_m_s = speed.value
            v, omega = session.manual.command(action)
            status.value = session.advance("manual", v, omega, hold_s)

        return handler

    buttons = {}
    for action in ACTIONS:
        buttons[action] = w.Button(description=action)
        buttons[action].on_click(press(action))
    wander = w.Button(description="auto wander")

    def on_wander(_button):
        status.value = session.advance("wander", speed.value, 0.0, 10 * hold_s)

    wander.on_click(on_wander)
    grid = w.GridBox(
        [w.Label(""), buttons["forward"], w.Label(""),
         buttons["left"], buttons["stop"], buttons["right"],
         w.Label(""), buttons["back"], wander],
        layout=w.Layout(grid_template_columns="repeat(3, 120px)"),
    )  # fmt: skip
    box = w.VBox([grid, speed, status])
    box.buttons, box.wander, box.speed, box.status = buttons, wander, speed, status
    return box
