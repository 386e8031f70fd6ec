"""The runs of the thesis (and of UMBmark) as scenarios: paths, stops, speed, world.

A scenario is a list of waypoints with a dwell at each, driven by
:class:`WaypointFollower`: turn on the spot to face the next point, drive straight to
it, stop, wait. The follower is **open loop with respect to localization**: it steers on
the simulator's ground truth (``feedback="truth"``: the thesis moved its robot to
marks measured with a ruler) or on plain dead reckoning from the encoders with the
nominal parameters (``feedback="odometry"``: UMBmark, where the robot believes it drives
a square and the truth shows where it really went). Driving on a fused estimate is the
navigation chapter's business.

Scenarios (thesis Sec. 4.9; heading 0 of the thesis is +y, see :mod:`indoorloc.geometry`):

``exp1-y``, ``exp1-x``, ``exp1-diag``
    Experiment 1: 3 m along the floor's y axis, x axis and 45 deg line, a stop every
    10 cm long enough for 20 Northstar samples (Sec. 4.9.1).
``exp2``
    Experiment 2: a path of 25 cm steps with 20 s stops at 0.1 m/s inside a 3 m x 3.5 m
    area (Sec. 4.9.2, 4.9.3). The thesis draws the path only in its Fig. 41, which the
    text does not describe; this path (up the y axis, across, down, back, up) is a
    stand-in of the same kind that meets the carpet, the slippery patch and the crack.
``umbmark-cw``, ``umbmark-ccw``
    UMBmark (Borenstein & Feng 1996): a 4 m square, on-the-spot 90 deg turns, driven on
    odometry, in a hall large enough for it.
``demo``
    Half a minute over the cable cover and round a corner: the sample log in ``data/``.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..estimators.odometry import odometry_from_ticks
from ..geometry import angle_diff, thesis_to_standard
from ..logs import Log
from ..robot import PIONEER_3DX, DiffDriveParams
from .world import LabWorld, thesis_lab, umbmark_hall

__all__ = [
    "DISTANCE_SCALE_ERROR",
    "LAB_ROBOT_TRUE",
    "SCENARIOS",
    "Scenario",
    "Waypoint",
    "WaypointFollower",
    "get_scenario",
    "run_scenario",
]

DISTANCE_SCALE_ERROR = 0.0475
"""How far the nominal wheel diameter overstates the lab robot's effective rolling
diameter, as a fraction: read off the thesis's own Table 3. On experiment 1's straight
lines gyrodometry holds the heading (the gyro) and its error is then only along the
track, the distance scale times the distance: a constant error % of distance, which is
what the thesis reports for it (4.5-5 %, the narrowest band of the table; 4.75 % is its
centre). The thesis's one calibration parameter epsilon corrects the wheelbase (Sec. 4.2: "the
radius of the two wheels are assumed to be the same", and nominal), so nothing removed
such an error; a
loaded tyre rolls on a smaller radius than its nominal one. Table 3's sign is not
known (it reports magnitudes); the tyres are taken to be the smaller."""

_EFFECTIVE_DIAMETER_M = PIONEER_3DX.wheel_diameter_m / (1.0 + DISTANCE_SCALE_ERROR)

LAB_ROBOT_TRUE = PIONEER_3DX.with_(
    wheel_diameter_m=_EFFECTIVE_DIAMETER_M,
    wheel_diameter_left_m=_EFFECTIVE_DIAMETER_M * (1.0 - 0.003),
    wheel_diameter_right_m=_EFFECTIVE_DIAMETER_M * (1.0 + 0.003),
    wheelbase_m=0.342,
)
"""The robot the lab really has: effective tyre diameters :data:`DISTANCE_SCALE_ERROR`
below the nominal 0.195 m, 0.6 % apart (E_d = 1.006), and an effective wheelbase 3.6 %
wider than the nominal 0.330 m (E_b = 1.036). Large enough that uncalibrated odometry
errs by several per cent of the distance, as the thesis saw (Sec. 4.9.3), and UMBmark
has something to find; small enough for UMBmark's small-angle formulas to hold. The
common scale is invisible to UMBmark (a square driven on odometry closes whatever the
size of the wheels) and to the protractor turns; a measured straight line finds it
(:func:`~indoorloc.calibration.procedures.ruled_line`)."""


@dataclass(frozen=True)
class Waypoint:
    """A point to drive to (room frame, metres) and what to do there."""

    x_m: float
    y_m: float
    dwell_s: float = 0.0
    """Standstill after arriving (the thesis waited 20 s per point to take ground truth)."""
    heading_rad: float | None = None
    """Turn on the spot to this heading after arriving (None: keep the arrival heading)."""


@dataclass(frozen=True)
class Scenario:
    """A run: where the robot starts, the points it visits, how fast, in which room."""

    name: str
    description: str
    start_pose: tuple[float, float, float]
    waypoints: tuple[Waypoint, ...]
    speed_m_s: float = 0.1
    """Cruise speed (thesis Sec. 4.9.3: 0.1 m/s)."""
    turn_rate_rad_s: float = math.radians(30.0)
    """Top yaw rate of the on-the-spot turns."""
    feedback: str = "truth"
    """What the follower steers on: "truth" or "odometry" (see module docstring)."""
    world: Callable[[], LabWorld] = thesis_lab
    initial_dwell_s: float = 1.0
    """Standstill before moving (lets a gyro or filter settle; gives a stationary start)."""
    source: str = ""

    @property
    def path_length_m(self) -> float:
        pts = np.array([self.start_pose[:2], *[(w.x_m, w.y_m) for w in self.waypoints]])
        return float(np.hypot(*np.diff(pts, axis=0).T).sum())

    def duration_bound_s(self) -> float:
        """A generous upper bound on the run's length (the follower gives up after it)."""
        turns = (len(self.waypoints) + 1) * math.pi / self.turn_rate_rad_s
        dwell = self.initial_dwell_s + sum(w.dwell_s for w in self.waypoints)
        return 2.0 * (self.path_length_m / self.speed_m_s + turns) + dwell + 30.0


def _line(start_xy, direction_rad, length_m, step_m, dwell_s) -> tuple[Waypoint, ...]:
    n = round(length_m / step_m)
    c, s = math.cos(direction_rad), math.sin(direction_rad)
    return tuple(
        Waypoint(start_xy[0] + c * step_m * i, start_xy[1] + s * step_m * i, dwell_s)
        for i in range(1, n + 1)
    )


def _polyline(corners, step_m, dwell_s) -> tuple[Waypoint, ...]:
    out: list[Waypoint] = []
    for (x0, y0), (x1, y1) in itertools.pairwise(corners):
        length = math.hypot(x1 - x0, y1 - y0)
        out += _line((x0, y0), math.atan2(y1 - y0, x1 - x0), length, step_m, dwell_s)
    return tuple(out)


EXP1_DWELL_S = 2.0
"""Twenty Northstar samples at its 10 Hz per 10 cm mark (thesis Sec. 4.9.1)."""
EXP2_CORNERS = ((0.0, 0.0), (0.0, 3.0), (2.5, 3.0), (2.5, 0.5), (1.0, 0.5), (1.0, 2.0))
"""Corners of the experiment-2 stand-in path (metres); 11 m in 25 cm steps."""


def _umbmark(direction: str) -> Scenario:
    sign = 1.0 if direction == "ccw" else -1.0
    corners = ((4.0, 0.0), (4.0, 4.0 * sign), (0.0, 4.0 * sign), (0.0, 0.0))
    return Scenario(
        name=f"umbmark-{direction}",
        description=f"UMBmark 4 m square, {direction}, driven on nominal odometry",
        start_pose=(0.0, 0.0, 0.0),
        waypoints=(
            *(Waypoint(x, y) for x, y in corners[:-1]),
            Waypoint(0.0, 0.0, dwell_s=1.0, heading_rad=0.0),
        ),
        speed_m_s=0.2,
        feedback="odometry",
        world=umbmark_hall,
        source="Borenstein & Feng 1996 (UMBmark)",
    )


_THESIS_START = tuple(float(v) for v in thesis_to_standard((0.0, 0.0, 0.0)))

SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario(
            "exp1-y",
            "experiment 1: 3 m along the y axis, a stop every 10 cm",
            _THESIS_START,
            _line((0.0, 0.0), math.pi / 2, 3.0, 0.1, EXP1_DWELL_S),
            source="thesis Sec. 4.9.1, Fig. 33",
        ),
        Scenario(
            "exp1-x",
            "experiment 1: 3 m along the x axis, a stop every 10 cm",
            (0.0, 0.0, 0.0),
            _line((0.0, 0.0), 0.0, 3.0, 0.1, EXP1_DWELL_S),
            source="thesis Sec. 4.9.1, Fig. 33",
        ),
        Scenario(
            "exp1-diag",
            "experiment 1: 3 m along the 45 deg line, a stop every 10 cm",
            (0.0, 0.0, math.pi / 4),
            _line((0.0, 0.0), math.pi / 4, 3.0, 0.1, EXP1_DWELL_S),
            source="thesis Sec. 4.9.1, Fig. 33",
        ),
        Scenario(
            "exp2",
            "experiment 2: 25 cm steps, 20 s stops, 0.1 m/s, in a 3 m x 3.5 m area",
            _THESIS_START,
            _polyline(EXP2_CORNERS, 0.25, 20.0),
            source="thesis Sec. 4.9.2-4.9.3, Fig. 41 (path a stand-in)",
        ),
        _umbmark("cw"),
        _umbmark("ccw"),
        Scenario(
            "demo",
            "half a minute: up the y axis over the cable cover, turn, and on",
            _THESIS_START,
            (Waypoint(0.0, 1.9, dwell_s=2.0), Waypoint(1.0, 1.9, dwell_s=2.0)),
            speed_m_s=0.15,
            source="this book",
        ),
    )
}


REALIGN = (math.nan, math.nan)
"""What :meth:`WaypointFollower._drive` returns to ask for a turn on the spot."""


def get_scenario(name: str) -> Scenario:
    try:
        return SCENARIOS[name]
    except KeyError:
        raise KeyError(f"no scenario {name!r}; known: {', '.join(SCENARIOS)}") from None


@dataclass
class WaypointFollower:
    """Turn, drive, stop, dwell: a controller for :meth:`LabSimulator.run`.

    Open loop with respect to localization (module docstring): it reads the truth or
    the nominal dead reckoning, never a fused estimate. Returns wheel-speed commands
    per control period, None when the last dwell is over.

    Parameters
    ----------
    scenario : Scenario
    robot_nominal : DiffDriveParams
        Wheelbase for turning a yaw rate into wheel speeds, and for the odometry feedback.
    """

    scenario: Scenario
    robot_nominal: DiffDriveParams = PIONEER_3DX
    heading_tolerance_rad: float = math.radians(0.3)
    arrive_tolerance_m: float = 0.002
    heading_gain_per_s: float = 2.5
    cross_track_gain_per_m: float = 4.0
    realign_rad: float = math.radians(10.0)
    """Bearing error to the point while driving beyond which the follower turns again."""
    arrivals: list = field(default_factory=list)
    """(t_s, waypoint index) of each arrival: when the robot stopped at a point."""

    def __post_init__(self):
        if self.scenario.feedback not in ("truth", "odometry"):
            raise ValueError(
                f"feedback must be 'truth' or 'odometry', not {self.scenario.feedback!r}"
            )
        self._i = 0
        self._phase = "dwell"
        self._until_s = self.scenario.initial_dwell_s
        self._segment_start = np.asarray(self.scenario.start_pose[:2], dtype=float)
        self._odo_pose = np.asarray(self.scenario.start_pose, dtype=float)
        self._last_ticks: tuple[int, int] | None = None

    @property
    def done(self) -> bool:
        return self._phase == "done"

    def _pose(self, sim) -> np.ndarray:
        if self.scenario.feedback == "truth":
            return sim.pose
        w = sim.latest("wheels")
        ticks = (int(w["ticks_left"]), int(w["ticks_right"]))
        if self._last_ticks is not None and ticks != self._last_ticks:
            self._odo_pose = odometry_from_ticks(
                [self._last_ticks[0], ticks[0]],
                [self._last_ticks[1], ticks[1]],
                self.robot_nominal,
                pose0=self._odo_pose,
            )[-1]
        self._last_ticks = ticks
        return self._odo_pose

    def __call__(self, sim) -> tuple[float, float] | None:
        pose = self._pose(sim)
        t = sim.t_s
        wps = self.scenario.waypoints
        while True:
            if self._phase == "done":
                return None
            if self._phase == "dwell":
                if t + 1e-9 < self._until_s:
                    return (0.0, 0.0)
                if self._i >= len(wps):
                    self._phase = "done"
                    continue
                self._phase = "turn"
            wp = wps[self._i]
            goal = np.array([wp.x_m, wp.y_m])
            if self._phase == "turn":
                delta = goal - pose[:2]
                if np.hypot(*delta) < 0.01:  # already there: nothing to face
                    self._phase = "drive"
                    continue
                err = angle_diff(math.atan2(delta[1], delta[0]), pose[2])
                if abs(err) > self.heading_tolerance_rad:
                    return self._turn(err)
                self._phase = "drive"
            if self._phase == "drive":
                cmd = self._drive(pose, goal)
                if cmd is REALIGN:
                    self._phase = "turn"
                    continue
                if cmd is not None:
                    return cmd
                self._phase = "final_turn" if wp.heading_rad is not None else "arrived"
            if self._phase == "final_turn":
                err = angle_diff(wp.heading_rad, pose[2])
                if abs(err) > self.heading_tolerance_rad:
                    return self._turn(err)
                self._phase = "arrived"
            # arrived
            self.arrivals.append((t, self._i))
            self._segment_start = goal
            self._i += 1
            self._phase = "dwell"
            self._until_s = t + wp.dwell_s

    def _wheels(self, v: float, omega: float) -> tuple[float, float]:
        half = self.robot_nominal.wheelbase_m / 2.0
        return (v - omega * half, v + omega * half)

    def _turn(self, err: float) -> tuple[float, float]:
        rate = self.scenario.turn_rate_rad_s
        omega = float(np.clip(self.heading_gain_per_s * err, -rate, rate))
        # A floor on the rate: below it the ramped wheels would creep to the target forever.
        omega = math.copysign(max(abs(omega), math.radians(1.0)), err)
        return self._wheels(0.0, omega)

    def _drive(self, pose, goal) -> tuple[float, float] | None:
        seg = goal - self._segment_start
        length = float(np.hypot(*seg))
        u = seg / length if length > 1e-9 else np.array([math.cos(pose[2]), math.sin(pose[2])])
        rel = goal - pose[:2]
        along = float(rel @ u)  # distance still to go along the segment
        if along <= self.arrive_tolerance_m:
            return None
        cross = float(u[0] * rel[1] - u[1] * rel[0])  # + when the goal line is to the left
        heading = math.atan2(u[1], u[0]) + math.atan(self.cross_track_gain_per_m * cross)
        err = angle_diff(heading, pose[2])
        bearing_err = angle_diff(math.atan2(rel[1], rel[0]), pose[2])
        if abs(bearing_err) > self.realign_rad and along > 0.02:
            # Knocked off course (a wheel slipped): face the point again on the spot, as
            # the turn phase does. Steering by slowing one wheel needs traction on both.
            return REALIGN
        # Brake so the ramp (max_accel) stops the robot on the point, not beyond it.
        a = self.robot_nominal.max_accel_m_s2
        v = min(self.scenario.speed_m_s, math.sqrt(2.0 * 0.5 * a * along), 0.02 + 2.0 * along)
        v = max(v, 0.005)
        # Never stop or reverse the inner wheel while driving: both wheels keep pushing.
        omega_max = 0.8 * v / (self.robot_nominal.wheelbase_m / 2.0)
        omega = float(np.clip(self.heading_gain_per_s * err, -omega_max, omega_max))
        return self._wheels(v, omega)


def run_scenario(
    scenario: str | Scenario,
    seed: int = 0,
    engine: str = "kinematic",
    robot_true: DiffDriveParams | None = None,
    world: LabWorld | None = None,
    **sim_kwargs,
) -> Log:
    """Drive a scenario in an engine and return its log (same seed -> same log).

    ``robot_true`` defaults to :data:`LAB_ROBOT_TRUE`; ``world`` to the scenario's room.
    Raises RuntimeError if the follower has not finished within the scenario's bound.
    """
    from . import make_simulator

    sc = get_scenario(scenario) if isinstance(scenario, str) else scenario
    sim = make_simulator(
        engine,
        world=world or sc.world(),
        robot_true=robot_true or LAB_ROBOT_TRUE,
        seed=seed,
        start_pose=sc.start_pose,
        **sim_kwargs,
    )
    try:
        follower = WaypointFollower(sc, sim.robot_nominal)
        sim.run(follower, sc.duration_bound_s())
        if not follower.done:
            raise RuntimeError(
                f"scenario {sc.name!r}: follower stuck at waypoint {follower._i} "
                f"after {sim.t_s:.0f} s (truth {np.round(sim.pose, 3).tolist()})"
            )
        return sim.to_log(
            {
                "scenario": sc.name,
                "scenario_description": sc.description,
                "feedback": sc.feedback,
                "reference": sc.source,
                "arrivals_t_s": [float(t) for t, _ in follower.arrivals],
            }
        )
    finally:
        sim.close()
