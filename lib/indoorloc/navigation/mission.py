"""Missions: waypoints with a dwell at each, driven by the go-to-pose controller.

The thesis's experiment 2 (Sec. 4.9.2) moved the robot in 25 cm steps and stopped
20 s at each point to take ground truth. A :class:`Mission` is that list of poses;
:class:`MissionRunner` is the sequencing (drive to a point, come to rest, dwell, next),
with the safe mode (:mod:`.safe_mode`) able to take over while driving.

Two loops drive a runner:

:func:`run_ideal`
    an ideal unicycle whose pose the runner reads directly (the controller's own
    test bench);
:func:`run_mission`
    a simulated lab (:class:`indoorloc.simulation.LabSimulator`, PyBullet or the
    kinematic twin) with a localization method of :mod:`indoorloc.fusion`: the loop
    closes through the *estimate*. The simulator's ground truth is recorded for
    scoring and never reaches the estimator or the controller; the only thing taken
    from outside is the start pose, which the thesis surveyed too (its "home" pose).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from ..robot import PIONEER_3DX, DiffDriveParams
from .controller import ControllerParams, GoToPose, VelocityLimiter
from .safe_mode import SafeMode
from .unicycle import IdealUnicycle

__all__ = [
    "Arrival",
    "Mission",
    "MissionRun",
    "MissionRunner",
    "Waypoint",
    "run_ideal",
    "run_mission",
]


@dataclass(frozen=True)
class Waypoint:
    """A goal pose and the standstill after reaching it."""

    x_m: float
    y_m: float
    theta_rad: float
    dwell_s: float = 0.0

    def __post_init__(self):
        if not all(math.isfinite(v) for v in (self.x_m, self.y_m, self.theta_rad)):
            raise ValueError(f"Waypoint: coordinates must be finite, got {self}")
        if not self.dwell_s >= 0:
            raise ValueError(f"Waypoint.dwell_s must be >= 0, got {self.dwell_s}")

    @property
    def pose(self) -> np.ndarray:
        return np.array([self.x_m, self.y_m, self.theta_rad])


@dataclass(frozen=True)
class Arrival:
    """One waypoint reached: when the estimate was first within tolerance, when the
    robot had braked to rest there (the dwell starts), and the estimate at both."""

    index: int
    t_reached_s: float
    pose_reached: np.ndarray
    t_rest_s: float
    pose_rest: np.ndarray


@dataclass(frozen=True)
class Mission:
    """Waypoints in order, and the controller settings to drive them with."""

    waypoints: tuple[Waypoint, ...]
    params: ControllerParams = field(default_factory=ControllerParams)

    def __post_init__(self):
        if not self.waypoints:
            raise ValueError("Mission: needs at least one waypoint")

    @classmethod
    def along(
        cls,
        corners,
        step_m: float = 0.25,
        dwell_s: float = 20.0,
        params: ControllerParams | None = None,
    ) -> Mission:
        """Points every ``step_m`` (or a little less, to end on each corner) along a polyline.

        Thesis defaults: 25 cm steps, 20 s dwell (Sec. 4.9.2). Each point faces along its
        segment; at the start of every segment a dwell-free waypoint turns the robot on
        the spot to face it, so the legs are straight lines and the corners are turns
        (the controller's path between two poses 25 cm apart and 90 deg apart in heading
        would otherwise swing out of the planned corridor).
        """
        if not step_m > 0:
            raise ValueError(f"Mission.along: step_m must be > 0, got {step_m}")
        pts = np.asarray(corners, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
            raise ValueError(f"Mission.along: corners must be (N >= 2, 2), got {pts.shape}")
        wps: list[Waypoint] = []
        for a, b in itertools.pairwise(pts):
            length = float(np.hypot(*(b - a)))
            if length == 0.0:
                continue
            heading = math.atan2(b[1] - a[1], b[0] - a[0])
            wps.append(Waypoint(float(a[0]), float(a[1]), heading, 0.0))
            n = max(1, math.ceil(length / step_m - 1e-9))
            for k in range(1, n + 1):
                p = a + (b - a) * k / n
                wps.append(Waypoint(float(p[0]), float(p[1]), heading, dwell_s))
        return cls(tuple(wps), params or ControllerParams())

    @property
    def path_length_m(self) -> float:
        p = np.array([[w.x_m, w.y_m] for w in self.waypoints])
        return float(np.sum(np.hypot(*np.diff(p, axis=0).T)))


class MissionRunner:
    """Sequencing of a mission: drive, brake to rest, dwell, next; safe mode may take over.

    :meth:`command` is called once per control period with the pose *estimate* and the
    newest sonar ranges, and returns the (v_m_s, omega_rad_s) to send, after the
    robot's acceleration limits. ``arrivals`` lists an :class:`Arrival` per waypoint.
    """

    def __init__(
        self,
        mission: Mission,
        robot: DiffDriveParams = PIONEER_3DX,
        safe_mode: SafeMode | None = None,
    ):
        self.mission = mission
        self.robot = robot
        self.safe_mode = safe_mode
        self.limiter = VelocityLimiter(robot)
        self.index = 0
        self.phase = "drive"
        self.arrivals: list[Arrival] = []
        self._reached: tuple[float, np.ndarray] | None = None
        self._dwell_until_s = 0.0
        self._controller = self._leg(0)
        self._overridden = False

    def _leg(self, i: int) -> GoToPose:
        return GoToPose(self.mission.waypoints[i].pose, self.mission.params, self.robot)

    @property
    def finished(self) -> bool:
        return self.phase == "done"

    def command(self, t_s: float, pose, dt_s: float, ranges_m=None) -> tuple[float, float]:
        target = (0.0, 0.0)
        if self.phase == "dwell" and t_s + 1e-9 >= self._dwell_until_s:
            self.index += 1
            if self.index == len(self.mission.waypoints):
                self.phase = "done"
            else:
                self._controller = self._leg(self.index)
                self.phase = "drive"
        if self.phase == "brake" and self.limiter.v_m_s == 0.0 == self.limiter.omega_rad_s:
            wp = self.mission.waypoints[self.index]
            t_reached, pose_reached = self._reached
            rest = np.asarray(pose, dtype=float).copy()
            self.arrivals.append(Arrival(self.index, t_reached, pose_reached, t_s, rest))
            self.phase = "dwell"
            self._dwell_until_s = t_s + wp.dwell_s
        if self.phase == "drive":
            override = self.safe_mode.step(t_s, pose, ranges_m) if self.safe_mode else None
            if override is not None:
                target = override
                self._overridden = True
            else:
                if self._overridden:  # back from safe mode: choose the branch afresh
                    self._controller.reverse = None
                    self._overridden = False
                target = self._controller.command(pose)
                if self._controller.done:
                    # Latched: a pose estimate that jumps (a beacon fix) after the goal
                    # was reached must not send the robot chasing it.
                    self.phase = "brake"
                    self._reached = (t_s, np.asarray(pose, dtype=float).copy())
        return self.limiter.apply(*target, dt_s)


@dataclass
class MissionRun:
    """What a mission run recorded, one row per control period."""

    t_s: np.ndarray
    true_poses: np.ndarray
    estimated_poses: np.ndarray
    v_m_s: np.ndarray
    omega_rad_s: np.ndarray
    arrivals: list
    finished: bool
    safe_history: list = field(default_factory=list)

    def arrival_errors_m(self) -> np.ndarray:
        """Distance between true pose and estimate at each stop, once at rest (the
        thesis's Table 3 compares the ruler with the estimate at each stop)."""
        idx = np.searchsorted(self.t_s, [a.t_rest_s for a in self.arrivals])
        return np.hypot(*(self.true_poses[idx, :2] - self.estimated_poses[idx, :2]).T)


def _duration_bound_s(mission: Mission, robot: DiffDriveParams) -> float:
    v = mission.params.cruise_speed_m_s or robot.max_speed_m_s
    dwell = sum(w.dwell_s for w in mission.waypoints)
    # generous: three times the straight-line time, a half turn per waypoint at 10 deg/s
    return 3.0 * mission.path_length_m / v + dwell + len(mission.waypoints) * 18.0 + 30.0


def run_ideal(
    mission: Mission,
    start_pose,
    robot: DiffDriveParams = PIONEER_3DX,
    dt_s: float = 0.1,
    safe_mode: SafeMode | None = None,
    sonar=None,
    ray_cast=None,
    t_max_s: float | None = None,
) -> MissionRun:
    """Drive ``mission`` on an ideal unicycle that reports its true pose.

    With ``sonar`` (a :class:`~indoorloc.sensors.sonar.SonarRing`) and ``ray_cast``
    (e.g. :meth:`~.obstacles.ObstacleMap.ray_cast`) the ring is read every period for
    the safe mode.
    """
    runner = MissionRunner(mission, robot, safe_mode)
    plant = IdealUnicycle(start_pose)
    t_max_s = t_max_s if t_max_s is not None else _duration_bound_s(mission, robot)
    rows = [(0.0, *plant.pose, 0.0, 0.0)]
    t = 0.0
    for k in range(1, round(t_max_s / dt_s) + 1):
        ranges = sonar.measure(plant.pose, ray_cast) if sonar is not None else None
        v, w = runner.command(t, plant.pose, dt_s, ranges)
        plant.step(v, w, dt_s)
        t = k * dt_s
        rows.append((t, *plant.pose, v, w))
        if runner.finished:
            break
    a = np.array(rows)
    return MissionRun(
        a[:, 0], a[:, 1:4], a[:, 1:4].copy(), a[:, 4], a[:, 5], runner.arrivals,
        runner.finished, safe_mode.history if safe_mode else [],
    )  # fmt: skip


def run_mission(
    simulator,
    estimator,
    mission: Mission,
    safe_mode: SafeMode | None = None,
    t_max_s: float | None = None,
) -> MissionRun:
    """Drive ``mission`` in a simulated lab on the pose from ``estimator``.

    Parameters
    ----------
    simulator : indoorloc.simulation.LabSimulator
        Stepped once per control period with wheel-speed commands (its nominal
        wheelbase turns (v, omega) into rim speeds).
    estimator : indoorloc.fusion.Estimator
        Started at the simulator's start pose; fed every new sensor message except the
        ground truth, in time order, before each control decision.
    mission, safe_mode
        What to drive; the safe mode reads the newest ``sonar`` message.
    """
    robot = simulator.robot_nominal
    dt_s = 1.0 / simulator.control_rate_hz
    runner = MissionRunner(mission, robot, safe_mode)
    estimator.start(simulator.t_s, np.asarray(simulator.start_pose, dtype=float))
    t_max_s = t_max_s if t_max_s is not None else _duration_bound_s(mission, robot)
    half_track = robot.wheelbase_m / 2.0
    ranges = None
    rows = []
    for _ in range(round(t_max_s / dt_s)):
        for msg in simulator.new_messages():
            if msg.stream == "ground_truth":
                continue  # truth is for scoring only
            if msg.stream == "sonar":
                n = len(safe_mode.params.sonar_angles_rad) if safe_mode else 0
                ranges = np.array([msg.data[f"range_{i}"] for i in range(n)]) if n else None
                continue
            estimator.process(msg)
        pose = np.asarray(estimator.pose, dtype=float)
        rows.append((simulator.t_s, *simulator.pose, *pose))
        v, w = runner.command(simulator.t_s, pose, dt_s, ranges)
        rows[-1] += (v, w)
        if runner.finished:
            break
        simulator.step(v - w * half_track, v + w * half_track)
    a = np.array(rows)
    return MissionRun(
        a[:, 0], a[:, 1:4], a[:, 4:7], a[:, 7], a[:, 8], runner.arrivals, runner.finished,
        safe_mode.history if safe_mode else [],
    )  # fmt: skip
