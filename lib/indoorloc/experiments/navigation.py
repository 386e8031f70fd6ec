"""Chapter "Driving to a goal" (thesis Sec. 4.8, 3.3, 5): what the book and the CLI run."""

from __future__ import annotations

import math

import numpy as np

from ..geometry import angle_diff
from ..navigation.controller import ControllerParams
from ..navigation.mission import Mission, Waypoint, run_ideal, run_mission
from ..navigation.obstacles import Box, ObstacleMap
from ..navigation.planner import PlannerParams, plan_path
from ..navigation.safe_mode import SafeMode
from ..navigation.unicycle import simulate_continuous, simulate_discrete
from ..navigation.wander import DriveSession
from ..robot import PIONEER_3DX
from ..sensors.sonar import SonarParams, SonarRing
from . import register

TEST_AREA_M = ((0.0, 3.0), (0.0, 3.5))
"""The thesis's test area, 3 m x 3.5 m (Sec. 4.9.3), for random start and goal poses."""
CONVERGED_DIST_M = 0.01
CONVERGED_HEADING_RAD = math.radians(2.0)
"""The issue's acceptance: within 1 cm and 2 deg of the goal."""

FURNISHED_LAB = ObstacleMap(
    boxes=(Box(-0.8, -0.9, -0.4, 1.0), Box(0.6, 0.6, 1.1, 2.0), Box(0.3, -1.2, 0.7, -0.8)),
)
"""A 4 m x 4 m room centred on the origin with a table, a cupboard and a crate."""

ESTIMATOR_PARAMS = ControllerParams(goal_tolerance_m=0.01, heading_tolerance_rad=math.radians(2))
"""Stopping rule when the pose is an estimate: 1 cm / 2 deg (a fused estimate jitters by
millimetres at each beacon fix, so the ideal-robot 5 mm / 1 deg may never be met)."""


def random_pairs(rng: np.random.Generator, n: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """``n`` start/goal poses drawn uniformly over the test area and all headings."""
    (x0, x1), (y0, y1) = TEST_AREA_M

    def pose():
        return np.array([rng.uniform(x0, x1), rng.uniform(y0, y1), rng.uniform(-np.pi, np.pi)])

    return [(pose(), pose()) for _ in range(n)]


def convergence_trials(
    seed: int = 0, n: int = 36, params: ControllerParams | None = None, dt_s: float = 0.1
) -> dict:
    """The sampled loop with every P3-DX limit from ``n`` random start/goal pairs.

    Returns per-trial arrays: final distance (m), final heading error (rad), duration
    (s), whether the leg was driven in reverse, and the largest rise of V between two
    samples relative to V at the start (0 when V never rose), counted while the robot
    is farther than the goal tolerance.
    """
    params = params or ControllerParams()
    rng = np.random.default_rng(seed)
    out = {k: [] for k in ("rho_m", "heading_rad", "time_s", "reverse", "v_rise")}
    for start, goal in random_pairs(rng, n):
        run = simulate_discrete(start, goal, params, PIONEER_3DX, dt_s)
        # V only where the law acts: within the goal tolerance the robot turns on the
        # spot and the bearing (hence V's angles) of a goal millimetres away means nothing.
        far = np.hypot(*(run.poses[:, :2] - goal[:2]).T) >= params.goal_tolerance_m
        V = run.lyapunov[far]
        out["rho_m"].append(run.final_distance_m)
        out["heading_rad"].append(run.final_heading_error_rad)
        out["time_s"].append(float(run.t_s[-1]))
        out["reverse"].append(run.reverse)
        out["v_rise"].append(float(max(0.0, np.max(np.diff(V))) / V[0]))
    return {k: np.asarray(v) for k, v in out.items()}


def summarise_trials(trials: dict) -> dict:
    rho, head = trials["rho_m"], np.degrees(np.abs(trials["heading_rad"]))
    ok = (rho < CONVERGED_DIST_M) & (head < math.degrees(CONVERGED_HEADING_RAD))
    return {
        "trials": int(rho.size),
        "converged_fraction": float(ok.mean()),
        "rho_final_m": {"max": float(rho.max()), "mean": float(rho.mean())},
        "heading_final_deg": {"max": float(head.max()), "mean": float(head.mean())},
        "time_s": {"max": float(trials["time_s"].max()), "mean": float(trials["time_s"].mean())},
        "reverse_fraction": float(trials["reverse"].mean()),
        "lyapunov_max_relative_rise": float(trials["v_rise"].max()),
    }


def lyapunov_traces(start=(0.0, 0.0, 0.0), saturated: bool = False, n_goals: int = 8):
    """Continuous-time runs from ``start`` to goals 1.5 m away all round, facing +x."""
    goals = [
        np.array([1.5 * math.cos(b), 1.5 * math.sin(b), 0.0])
        for b in np.linspace(0.0, 2 * math.pi, n_goals, endpoint=False)
    ]
    return [simulate_continuous(start, g, saturated=saturated, t_max_s=400.0) for g in goals]


def planned_route(start_xy=(-1.5, -1.5), goal_xy=(1.5, 1.2), params: PlannerParams | None = None):
    """A* + shortcut through :data:`FURNISHED_LAB`, then driven as 25 cm legs."""
    params = params or PlannerParams()
    path = plan_path(FURNISHED_LAB, start_xy, goal_xy, params)
    mission = Mission.along(path, step_m=0.25, dwell_s=0.0)
    run = run_ideal(mission, (*start_xy, 0.0))
    return path, run


def safe_mode_episode():
    """The robot drives at a box on an ideal unicycle; the safe mode's timeline."""
    lab = ObstacleMap(boxes=(Box(1.0, -0.5, 1.3, 0.5),))
    safe = SafeMode()
    ring = SonarRing(SonarParams(), np.random.default_rng(0))
    run = run_ideal(Mission((Waypoint(1.8, 0.0, 0.0),)), (0.0, 0.1, 0.2), safe_mode=safe,
                    sonar=ring, ray_cast=lab.ray_cast, t_max_s=14.0)  # fmt: skip
    return lab, run, safe.history


def wander_session(seed: int = 0, duration_s: float = 180.0) -> DriveSession:
    """A recorded drive: 5 s forward, a turn by hand, then auto-wander at 0.2 m/s."""
    ring = SonarRing(SonarParams(), np.random.default_rng(seed))
    session = DriveSession(FURNISHED_LAB.ray_cast, (-1.5, -1.5, 0.0), sonar=ring)
    session.advance("manual", 0.1, 0.0, 5.0)
    session.advance("manual", 0.0, math.radians(30.0), 2.0)
    session.advance("wander", 0.2, 0.0, duration_s)
    return session


def mission_in_lab(
    method: str = "ekf",
    engine: str = "kinematic",
    corners=((0.0, 0.0), (0.0, 2.0), (1.5, 2.0)),
    dwell_s: float = 2.0,
    seed: int = 0,
):
    """A thesis-style mission (25 cm steps) in the simulated lab on ``method``'s estimate.

    The robot is the lab's miscalibrated one (``LAB_ROBOT_TRUE``); it starts at the
    thesis's home pose facing +y. Dwell shortened from 20 s (time for a ruler) to keep
    the run short; nothing else depends on it.
    """
    from .. import fusion
    from ..simulation import make_simulator
    from ..simulation.scenarios import LAB_ROBOT_TRUE

    mission = Mission.along(corners, step_m=0.25, dwell_s=dwell_s, params=ESTIMATOR_PARAMS)
    sim = make_simulator(engine, robot_true=LAB_ROBOT_TRUE, seed=seed,
                         start_pose=(0.0, 0.0, math.pi / 2))  # fmt: skip
    try:
        run = run_mission(sim, fusion.make(method, sim.to_log()), mission)
    finally:
        sim.close()
    return mission, run


def mission_scores(mission: Mission, run) -> dict:
    """Per-stop errors of a mission run: estimate vs truth, and truth vs the waypoint."""
    idx = np.searchsorted(run.t_s, [a.t_rest_s for a in run.arrivals])
    wps = np.array([mission.waypoints[a.index].pose for a in run.arrivals])
    miss = np.hypot(*(run.true_poses[idx, :2] - wps[:, :2]).T)
    head = np.degrees(np.abs(angle_diff(run.true_poses[idx, 2], wps[:, 2])))
    eq27 = eq27_error_percent(run)
    return {
        "stops": len(run.arrivals),
        "finished": bool(run.finished),
        "estimate_error_m": {"max": float(run.arrival_errors_m().max())},
        "truth_to_waypoint_m": {"max": float(miss.max()), "final": float(miss[-1])},
        "truth_heading_error_deg": {"max": float(head.max())},
        "duration_s": float(run.t_s[-1]),
        "eq27_percent": {"min": float(eq27.min()), "max": float(eq27.max())},
    }


def eq27_error_percent(run, min_travel_m: float = 0.5) -> np.ndarray:
    """Thesis Eq. 27 at each stop: |truth - estimate| / distance travelled so far, in %.

    Stops before ``min_travel_m`` of travel are left out (the ratio of two small
    numbers says little).
    """
    travelled = np.concatenate(
        [[0.0], np.cumsum(np.hypot(*np.diff(run.true_poses[:, :2], axis=0).T))]
    )
    idx = np.searchsorted(run.t_s, [a.t_rest_s for a in run.arrivals])
    keep = travelled[idx] >= min_travel_m
    return 100.0 * run.arrival_errors_m()[keep] / travelled[idx][keep]


THESIS_TABLE3_EXP2_PERCENT = {"odometry": (5.5, 15.0), "gyrodometry": (5.5, 6.5),
                              "northstar": (4.5, 10.0), "method1": (4.5, 6.5),
                              "method2": (4.0, 4.5)}  # fmt: skip
"""Thesis Table 3, experiment 2: min and max error (Eq. 27) of each method, in %."""


@register("navigation", "go-to-pose convergence from random start/goal pairs (Sec. 4.8)")
def navigation(seed: int = 0, seeds: int = 1, quick: bool = False) -> dict:
    n = 12 if quick else 36 * seeds
    return summarise_trials(convergence_trials(seed, n))
