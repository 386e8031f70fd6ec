"""Missions in the simulated lab (kinematic twin), driven on a fused estimate."""

import math
from dataclasses import replace

import numpy as np
import pytest

from indoorloc import fusion
from indoorloc.geometry import angle_diff, transform_points
from indoorloc.navigation.controller import ControllerParams
from indoorloc.navigation.mission import Mission, run_mission
from indoorloc.navigation.obstacles import Box as ObstacleBox
from indoorloc.navigation.safe_mode import SafeMode, SafeState
from indoorloc.robot import PIONEER_3DX
from indoorloc.sensors.sonar import SonarParams
from indoorloc.simulation import KinematicLab, make_simulator, thesis_lab
from indoorloc.simulation.scenarios import LAB_ROBOT_TRUE
from indoorloc.simulation.world import Box

START = (0.0, 0.0, math.pi / 2)  # the thesis's home pose, facing +y
# A fused estimate jitters by millimetres at every beacon fix: 1 cm / 2 deg to arrive.
PARAMS = ControllerParams(goal_tolerance_m=0.01, heading_tolerance_rad=math.radians(2.0))


class Spy:
    """Wraps an estimator and records which streams reached it."""

    def __init__(self, inner):
        self.inner = inner
        self.streams = set()

    def start(self, t_s, pose0, cov0=None):
        self.inner.start(t_s, pose0, cov0)

    def process(self, msg):
        self.streams.add(msg.stream)
        return self.inner.process(msg)

    @property
    def pose(self):
        return self.inner.pose


@pytest.fixture(scope="module")
def ekf_run():
    sim = KinematicLab(robot_true=LAB_ROBOT_TRUE, seed=3, start_pose=START)
    est = Spy(fusion.make("ekf", sim.to_log()))
    mission = Mission.along([(0.0, 0.0), (0.0, 1.0), (0.75, 1.0)], dwell_s=1.0, params=PARAMS)
    return mission, est, run_mission(sim, est, mission)


def test_the_loop_closes_through_the_estimate_never_the_truth(ekf_run):
    mission, est, run = ekf_run
    assert run.finished
    assert [a.index for a in run.arrivals] == list(range(len(mission.waypoints)))
    assert "ground_truth" not in est.streams and "sonar" not in est.streams
    assert {"wheels", "gyro", "beacon"} <= est.streams
    for arr, err in zip(run.arrivals, run.arrival_errors_m(), strict=True):
        wp = mission.waypoints[arr.index]
        # The controller put the *estimate* on the waypoint (inside the tolerance, or
        # its hysteresis band of three tolerances once in position) ...
        est = arr.pose_reached
        assert np.hypot(est[0] - wp.x_m, est[1] - wp.y_m) < 3 * PARAMS.goal_tolerance_m
        assert abs(angle_diff(est[2], wp.theta_rad)) < PARAMS.heading_tolerance_rad
        # ... so, at rest, the truth misses it by the estimation error plus what the
        # estimate moved while braking (beacon fixes), no more.
        k = np.searchsorted(run.t_s, arr.t_rest_s)
        miss = np.hypot(run.true_poses[k, 0] - wp.x_m, run.true_poses[k, 1] - wp.y_m)
        moved = np.hypot(*(arr.pose_rest[:2] - est[:2]))
        assert miss <= err + moved + 3 * PARAMS.goal_tolerance_m


def test_within_2_m_of_the_projector_the_ekf_mission_ends_within_thesis_accuracy(ekf_run):
    """Northstar is good to ~5 cm within 2 m of the origin (thesis Sec. 4.7)."""
    _, _, run = ekf_run
    assert run.arrival_errors_m().max() < 0.10


def test_odometry_with_a_miscalibrated_robot_drives_off_where_it_believes_it_is():
    """Same loop, plain dead reckoning on a robot whose wheelbase is 3.6 % wider than
    nominal and whose tyres are 4.75 % smaller: every turn is short by about 8 %, and
    the truth ends up beside the goal."""
    sim = KinematicLab(robot_true=LAB_ROBOT_TRUE, seed=3, start_pose=START)
    mission = Mission.along([(0.0, 0.0), (0.0, 0.5), (1.0, 0.5)], dwell_s=0.0, params=PARAMS)
    run = run_mission(sim, fusion.make("odometry", sim.to_log()), mission)
    assert run.finished
    final_est = run.estimated_poses[-1]
    assert np.hypot(*(final_est[:2] - [1.0, 0.5])) < PARAMS.goal_tolerance_m
    true_turn = angle_diff(run.true_poses[-1, 2], START[2])
    # Commanded turn -90 deg; the truth turned less: wheel travel shrinks with the
    # tyres, and the wider wheelbase turns less for it.
    ratio = (LAB_ROBOT_TRUE.wheel_diameter_m / PIONEER_3DX.wheel_diameter_m) * (
        PIONEER_3DX.wheelbase_m / LAB_ROBOT_TRUE.wheelbase_m
    )
    assert true_turn == pytest.approx(-math.pi / 2 * ratio, abs=math.radians(1.0))


@pytest.mark.parametrize("engine", ["kinematic", "pybullet"])
def test_safe_mode_stops_the_robot_before_a_box_placed_in_the_simulated_lab(engine):
    crate = Box(0.0, 0.75, (0.6, 0.2, 0.5), name="crate")  # across the robot's path
    world = replace(thesis_lab().flat(), obstacles=(crate,))
    sim = make_simulator(engine, world=world, robot_true=LAB_ROBOT_TRUE, seed=5,
                         start_pose=START)  # fmt: skip
    mission = Mission((Mission.along([(0.0, 0.0), (0.0, 1.5)], params=PARAMS).waypoints[-1],),
                      params=PARAMS)  # fmt: skip
    safe = SafeMode()
    with sim:
        run = run_mission(sim, fusion.make("ekf", sim.to_log()), mission, safe, t_max_s=20.0)
    states = [h[1] for h in safe.history[:4]]
    assert states == [SafeState.PAUSE, SafeState.BACK_OFF, SafeState.TURN, SafeState.CLEAR]
    (t_p, _, _), (t_b, _, pose_b), (_, _, pose_t), (_, _, pose_c) = safe.history[:4]
    assert t_b - t_p == pytest.approx(1.0, abs=1e-6)
    # Back-off and turn are measured on the estimate, as on the robot.
    assert 0.2 <= np.hypot(*(pose_t[:2] - pose_b[:2])) < 0.2 + 0.02
    assert abs(angle_diff(pose_c[2], pose_t[2])) >= safe.params.turn_angle_rad
    # The ring (3.1 Hz) reads a range up to 0.32 s old, then the robot brakes at
    # 0.3 m/s^2: at 0.1 m/s it can come up to 5 cm nearer than 10 cm, never into the crate.
    footprint = ObstacleBox(-0.3, 0.65, 0.3, 0.85)
    mounts = np.array(SonarParams().mount_xy_m)
    near = min(footprint.distance(transform_points(q, mounts)).min() for q in run.true_poses)
    braking = 0.1**2 / (2 * PIONEER_3DX.max_accel_m_s2)
    assert near > 0.1 - 0.1 / SonarParams().rate_hz - braking - 0.02  # 2 cm: sonar noise


def test_a_mission_in_the_pybullet_lab_on_the_ekf():
    """Rigid-body physics, motors and a caster: the same loop, the same guarantees."""
    sim = make_simulator("pybullet", robot_true=LAB_ROBOT_TRUE, seed=3, start_pose=START)
    mission = Mission.along([(0.0, 0.0), (0.0, 1.0), (0.75, 1.0)], dwell_s=1.0, params=PARAMS)
    with sim:
        run = run_mission(sim, fusion.make("ekf", sim.to_log()), mission)
    assert run.finished and len(run.arrivals) == len(mission.waypoints)
    for arr in run.arrivals:
        wp = mission.waypoints[arr.index]
        est = arr.pose_reached
        assert np.hypot(est[0] - wp.x_m, est[1] - wp.y_m) < 3 * PARAMS.goal_tolerance_m
    assert run.arrival_errors_m().max() < 0.10  # within 1.25 m of the projector


@pytest.mark.parametrize("method", fusion.method_names())
def test_any_registered_estimator_can_drive_a_mission(method):
    """Every localization method of the fusion chapters closes the loop (a 0.5 m leg)."""
    sim = KinematicLab(robot_true=LAB_ROBOT_TRUE, seed=3, start_pose=START)
    mission = Mission.along([(0.0, 0.0), (0.0, 0.5)], dwell_s=0.5, params=PARAMS)
    run = run_mission(sim, fusion.make(method, sim.to_log()), mission, t_max_s=120.0)
    assert run.finished
    assert run.arrival_errors_m().max() < 0.15  # within 0.5 m of the projector
