"""Missions (waypoints with dwell) and the safe mode, on an ideal unicycle."""

import math

import numpy as np
import pytest

from indoorloc.geometry import angle_diff, transform_points
from indoorloc.navigation.mission import Mission, Waypoint, run_ideal
from indoorloc.navigation.obstacles import Box, ObstacleMap
from indoorloc.navigation.planner import PlannerParams, plan_path
from indoorloc.navigation.safe_mode import SafeMode, SafeModeParams, SafeState
from indoorloc.robot import PIONEER_3DX
from indoorloc.sensors.sonar import SonarParams, SonarRing

EXP2_CORNERS = ((0.0, 0.0), (0.0, 3.0), (2.5, 3.0), (2.5, 0.5), (1.0, 0.5), (1.0, 2.0))
"""The simulated lab's stand-in for the thesis's experiment-2 path (Fig. 41)."""


def distance_to_polyline(p, corners) -> float:
    c = np.asarray(corners, dtype=float)
    a, b = c[:-1], c[1:]
    t = np.clip(np.sum((p - a) * (b - a), axis=1) / np.sum((b - a) ** 2, axis=1), 0, 1)
    return float(np.min(np.linalg.norm(p - a - t[:, None] * (b - a), axis=1)))


@pytest.fixture(scope="module")
def thesis_run():
    mission = Mission.along(EXP2_CORNERS, step_m=0.25, dwell_s=20.0)
    return mission, run_ideal(mission, (0.0, 0.0, math.pi / 2))


def test_thesis_mission_has_a_point_every_25_cm_and_a_turn_per_corner(thesis_run):
    mission, _ = thesis_run
    stops = [w for w in mission.waypoints if w.dwell_s > 0]
    assert len(stops) == 44  # 11 m in 25 cm steps
    assert all(w.dwell_s == 20.0 for w in stops)
    p = np.array([[w.x_m, w.y_m] for w in stops])
    steps = np.hypot(*np.diff(np.vstack([[0.0, 0.0], p]), axis=0).T)
    assert steps == pytest.approx(np.full(44, 0.25))
    assert len(mission.waypoints) - len(stops) == 5  # one on-the-spot turn per segment


def test_thesis_mission_visits_every_point_in_order_and_dwells_20_s(thesis_run):
    mission, run = thesis_run
    assert run.finished
    idx = [a.index for a in run.arrivals]
    assert idx == list(range(len(mission.waypoints)))
    for arr, nxt in zip(run.arrivals, [*run.arrivals[1:], None], strict=True):
        wp, t, pose = mission.waypoints[arr.index], arr.t_rest_s, arr.pose_rest
        assert np.hypot(pose[0] - wp.x_m, pose[1] - wp.y_m) < 0.01
        assert abs(angle_diff(pose[2], wp.theta_rad)) < math.radians(2.0)
        if nxt is not None and wp.dwell_s > 0:
            # The robot stands still for the whole dwell, then leaves.
            k = (run.t_s >= t) & (run.t_s < t + wp.dwell_s - 1e-9)
            assert np.all(run.v_m_s[k] == 0.0) and np.all(run.omega_rad_s[k] == 0.0)
            assert nxt.t_reached_s >= t + wp.dwell_s


def test_thesis_mission_keeps_to_the_polyline_and_the_speed(thesis_run):
    _, run = thesis_run
    dev = max(distance_to_polyline(p[:2], EXP2_CORNERS) for p in run.true_poses[::3])
    assert dev < 0.005  # straight legs, turns on the spot
    assert np.max(np.abs(run.v_m_s)) <= 0.1 + 1e-12
    # Time: 880 s of dwell, 11 m at <= 0.1 m/s, turns; no more than a few minutes extra.
    assert 880.0 + 110.0 < run.t_s[-1] < 880.0 + 110.0 + 120.0


def test_planned_path_is_followed_without_touching_the_inflated_obstacles():
    lab = ObstacleMap(boxes=(Box(-0.8, -0.9, -0.4, 1.0), Box(0.3, -1.2, 0.7, -0.8)))
    params = PlannerParams()
    path = plan_path(lab, (-1.5, -1.5), (1.4, 1.4), params)
    mission = Mission.along(path, step_m=0.25, dwell_s=0.0)
    run = run_ideal(mission, (-1.5, -1.5, 0.0))
    assert run.finished
    assert np.hypot(*(run.true_poses[-1, :2] - [1.4, 1.4])) < 0.01
    clearance = lab.clearance(run.true_poses[:, :2])
    # The planner certified robot radius + margin for the polyline; the driven path
    # stays within millimetres of it, so it keeps the robot radius with room to spare.
    assert clearance.min() > params.robot_radius_m + 0.04


def sonar_ring():
    return SonarRing(SonarParams(noise_sigma_m=0.0, noise_sigma_rel=0.0), np.random.default_rng(0))


def test_safe_mode_sequence_and_timings_in_front_of_a_box():
    lab = ObstacleMap(boxes=(Box(1.0, -0.5, 1.3, 0.5),))
    mission = Mission((Waypoint(1.8, 0.0, 0.0),))  # a goal behind the box
    safe = SafeMode()
    p = safe.params
    dt = 0.1
    run = run_ideal(mission, (0.0, 0.1, 0.2), dt_s=dt, safe_mode=safe,
                    sonar=sonar_ring(), ray_cast=lab.ray_cast, t_max_s=14.0)  # fmt: skip
    states = [h[1] for h in safe.history[:4]]
    assert states == [SafeState.PAUSE, SafeState.BACK_OFF, SafeState.TURN, SafeState.CLEAR]
    (t_p, _, pose_p), (t_b, _, pose_b), (t_t, _, pose_t), (t_c, _, pose_c) = safe.history[:4]
    # The trigger: the first period at which a front sonar read <= 100 mm.
    ring = sonar_ring()
    k = np.searchsorted(run.t_s, t_p - 1e-9)
    assert ring.true_ranges(run.true_poses[k], lab.ray_cast).min() <= p.stop_range_m
    assert ring.true_ranges(run.true_poses[k - 1], lab.ray_cast).min() > p.stop_range_m
    # Pause: exactly one second; the robot brakes at 0.3 m/s^2 then stands still.
    assert t_b - t_p == pytest.approx(p.pause_s, abs=1e-9)
    stand = (run.t_s > t_p + 0.1 / PIONEER_3DX.max_accel_m_s2 + dt) & (run.t_s <= t_b)
    assert stand.sum() >= 5 and np.all(run.v_m_s[stand] == 0.0)
    braking_m = 0.1**2 / (2 * PIONEER_3DX.max_accel_m_s2)
    assert np.hypot(*(pose_b[:2] - pose_p[:2])) <= braking_m + 1e-9
    # Back-off: straight back 200 mm (to within one period's travel).
    backed = np.hypot(*(pose_t[:2] - pose_b[:2]))
    assert p.back_off_m <= backed < p.back_off_m + p.back_off_speed_m_s * dt + 1e-9
    assert abs(angle_diff(pose_t[2], pose_b[2])) < 1e-9
    assert t_t - t_b == pytest.approx(2.2, abs=0.15)  # 0.2 m at 0.1 m/s + the ramp
    # Turn away by 45 deg (to within one period at the turn rate and the ramp).
    turned = abs(angle_diff(pose_c[2], pose_t[2]))
    assert p.turn_angle_rad <= turned < p.turn_angle_rad + math.radians(8.0)
    assert t_c - t_t == pytest.approx(p.turn_angle_rad / p.turn_rate_rad_s, abs=0.35)
    # Never closer than braking distance plus one period short of the trigger.
    mounts = np.array(SonarParams().mount_xy_m)
    near = min(lab.clearance(transform_points(q, mounts)).min() for q in run.true_poses)
    assert near > p.stop_range_m - 0.1**2 / (2 * PIONEER_3DX.max_accel_m_s2) - 0.1 * dt


def test_safe_mode_turns_towards_the_freer_side():
    sm = SafeMode()
    ranges = np.array([5.0, 5.0, 2.0, 0.09, 0.5, 0.3, 0.2, 0.3])  # clutter on the left
    assert sm.step(0.0, [0, 0, 0], ranges) == (0.0, 0.0)
    assert sm.step(1.0, [0, 0, 0], ranges) == (-0.1, 0.0)  # pause over: back off
    v, w = sm.step(2.0, [-0.2, 0, 0], ranges)
    assert v == 0.0 and w < 0.0  # right: the right-hand sonars see more room
    assert sm.step(3.0, [-0.2, 0, -math.pi / 4], ranges) is None
    assert sm.state is SafeState.CLEAR


def test_safe_mode_ignores_far_obstacles_and_missing_readings():
    sm = SafeMode()
    assert sm.step(0.0, [0, 0, 0], None) is None
    assert sm.step(0.1, [0, 0, 0], np.full(8, 0.101)) is None
    assert sm.step(0.2, [0, 0, 0], np.full(8, 0.100)) == (0.0, 0.0)


def test_bad_inputs_are_named():
    with pytest.raises(ValueError, match="8 sonar ranges"):
        SafeMode().step(0.0, [0, 0, 0], [1.0, 2.0])
    with pytest.raises(ValueError, match="pause_s"):
        SafeModeParams(pause_s=0.0)
    with pytest.raises(ValueError, match="dwell_s"):
        Waypoint(0.0, 0.0, 0.0, dwell_s=-1.0)
    with pytest.raises(ValueError, match="corners"):
        Mission.along([[0.0, 0.0]])
