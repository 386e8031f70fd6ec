"""The simulated lab without physics: world, URDF, sampling, kinematic twin, scenarios, CLI."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from indoorloc.estimators.odometry import odometry_from_ticks
from indoorloc.geometry import Pose, angle_diff, compose, standard_to_thesis
from indoorloc.logs import read_log, write_log
from indoorloc.logs.io import check_log
from indoorloc.robot import PIONEER_3DX
from indoorloc.simulation import KinematicLab, Mount, RigConfig, SensorModels, make_simulator
from indoorloc.simulation.scenarios import (
    LAB_ROBOT_TRUE,
    SCENARIOS,
    WaypointFollower,
    get_scenario,
    run_scenario,
)
from indoorloc.simulation.sensors_rig import due_steps
from indoorloc.simulation.urdf import pioneer_urdf
from indoorloc.simulation.world import thesis_lab, umbmark_hall

QUIET_RIG = RigConfig(gyro=False, northstar=False, sonar=False)
"""Encoders only: the kinematics under test, not the sensor models."""


class IdealEncoder:
    """Stand-in: floor(ticks) of the true angle, no imperfections."""

    def __init__(self, robot=PIONEER_3DX):
        self.ticks_per_rad = robot.ticks_per_wheel_rev / (2 * math.pi)

    def measure(self, wheel_angle_rad, t_s=None):
        return np.floor(np.asarray(wheel_angle_rad) * self.ticks_per_rad).astype(np.int64)


def ideal_models() -> SensorModels:
    return SensorModels(encoder_left=IdealEncoder(), encoder_right=IdealEncoder())


# --------------------------------------------------------------------------- world, URDF


def test_lab_floor_grid_and_defects_match_the_thesis_room():
    w = thesis_lab()
    assert w.floor_size_m == (4.0, 4.0)  # Sec. 4.9.3
    assert w.grid_spacing_m == 0.5  # Fig. 32
    # every experiment-1 line (3 m from the origin) stays on the floor with the robot on it
    for theta in (0.0, math.pi / 2, math.pi / 4):
        end = 3.0 * np.array([math.cos(theta), math.sin(theta)])
        assert w.inside(*end, margin_m=0.25)
    assert {b.name for b in w.bumps} == {"cable_cover", "crack"}
    assert {p.name for p in w.patches} == {"slippery", "carpet"}
    assert w.flat().bumps == () and w.flat().patches == ()
    # walls close the floor: 4 boxes x 4 edges, plus the obstacle's 4
    assert len(w.segments()) == 4 * 4 + 4 * len(w.obstacles)


def test_urdf_built_from_the_true_parameters():
    robot = PIONEER_3DX.with_(wheel_diameter_left_m=0.194, wheel_diameter_right_m=0.197)
    robot = robot.with_(wheelbase_m=0.35)
    root = ET.fromstring(pioneer_urdf(robot))
    joints = {j.get("name"): j for j in root.iter("joint")}
    y = {
        side: float(joints[f"{side}_wheel_joint"].find("origin").get("xyz").split()[1])
        for side in ("left", "right")
    }
    assert y["left"] - y["right"] == pytest.approx(0.35, abs=1e-9)
    links = {link.get("name"): link for link in root.iter("link")}
    for side, d in (("left", 0.194), ("right", 0.197)):
        sphere = links[f"{side}_wheel"].find("collision/geometry/sphere")
        assert float(sphere.get("radius")) == pytest.approx(d / 2, abs=1e-9)
    total = sum(float(link.find("inertial/mass").get("value")) for link in links.values())
    assert total == pytest.approx(robot.mass_kg, abs=1e-9)


def test_urdf_rejects_a_robot_lighter_than_its_wheels():
    with pytest.raises(ValueError, match="mass_kg"):
        pioneer_urdf(PIONEER_3DX.with_(mass_kg=0.5))


# --------------------------------------------------------------------------- sampling


@settings(max_examples=80, deadline=None)
@given(
    rate_hz=st.one_of(st.floats(0.5, 240.0), st.sampled_from([3.125, 10.0, 50.0, 100 / 3])),
    k_first=st.integers(1, 10**7),
    n=st.integers(1, 3000),
)
def test_due_steps_one_sample_per_sensor_tick(rate_hz, k_first, n):
    """Exactly one sample per tick of the sensor's clock, at the first step after it;
    the cached pattern gives what the formula gives, however far into a run."""
    k_last = k_first + n - 1
    due = due_steps(k_first, k_last, rate_hz, 240.0)
    k = np.arange(k_first, k_last + 1)
    r = rate_hz / 240.0
    assert np.array_equal(due, k[np.floor(k * r + 1e-9) > np.floor((k - 1) * r + 1e-9)])
    ticks = np.floor(np.arange(k_first - 1, k_last + 1) * rate_hz / 240.0 + 1e-9)
    assert len(due) == int(ticks[-1] - ticks[0])
    if len(due):
        # the sample is no later than one physics step after its tick time
        j = np.floor(due * rate_hz / 240.0 + 1e-9)
        assert np.all(due / 240.0 - j / rate_hz < 1 / 240.0 + 1e-9)


def test_ten_hz_on_the_240_hz_clock_is_every_24th_step():
    assert np.array_equal(due_steps(0, 240, 10.0, 240.0), np.arange(0, 241, 24))


# --------------------------------------------------------------------------- commands


def test_ramp_respects_the_acceleration_and_speed_limits():
    sim = KinematicLab(robot_true=PIONEER_3DX, rig=QUIET_RIG, sensors=ideal_models())
    sim.step(5.0, -5.0, 50)  # far above the top speed, opposite signs: 4 s to reach it
    targets = sim._ramp(np.array([[0.0, 0.0]] * 50))  # and back to rest
    r = PIONEER_3DX.wheel_radius_m
    assert np.abs(sim._wheel_rate).max() <= 1e-12
    steps = np.diff(np.vstack([[1.2 / r, -1.2 / r], targets]), axis=0)
    a_max = PIONEER_3DX.max_accel_m_s2 / r * sim.dt_s
    assert np.abs(steps).max() <= a_max * (1 + 1e-12)
    assert np.abs(targets[0]).max() == pytest.approx(1.2 / r - a_max)


def test_drive_rejects_bad_commands():
    sim = KinematicLab(rig=QUIET_RIG, sensors=ideal_models())
    with pytest.raises(ValueError, match="differ in length"):
        sim.drive([0.1, 0.1], [0.1])
    with pytest.raises(ValueError, match="finite"):
        sim.drive([np.nan], [0.1])
    with pytest.raises(ValueError, match="divide"):
        KinematicLab(rig=QUIET_RIG, sensors=ideal_models(), control_rate_hz=7.0)


# --------------------------------------------------------------------------- kinematics


def test_constant_wheel_rates_trace_the_true_circle():
    """Eq. 2, 5, 7 with the TRUE radii and wheelbase: radius b/2 (vR+vL)/(vR-vL)."""
    robot = LAB_ROBOT_TRUE
    sim = KinematicLab(robot_true=robot, rig=QUIET_RIG, sensors=ideal_models())
    sim.step(0.1, 0.2, 20)  # ramp done within 1 s
    k0 = len(sim.readings("ground_truth"))
    sim.step(0.1, 0.2, 100)
    gt = sim.readings("ground_truth").iloc[k0:][["x", "y", "theta"]].to_numpy()
    r_nom = PIONEER_3DX.wheel_radius_m
    v_l = 0.1 / r_nom * robot.left_diameter_m / 2
    v_r = 0.2 / r_nom * robot.right_diameter_m / 2
    radius = robot.wheelbase_m / 2 * (v_r + v_l) / (v_r - v_l)
    centre = gt[0, :2] + radius * np.array([-math.sin(gt[0, 2]), math.cos(gt[0, 2])])
    dist = np.hypot(*(gt[:, :2] - centre).T)
    assert np.abs(dist - radius).max() < 1e-9
    t = sim.readings("ground_truth").t.to_numpy()[k0:]
    rate = np.diff(np.unwrap(gt[:, 2])) / np.diff(t)
    assert rate == pytest.approx(np.full_like(rate, (v_r - v_l) / robot.wheelbase_m), abs=1e-9)


def test_nominal_odometry_misjudges_a_turn_by_the_wheelbase_ratio():
    """On-the-spot turn: odometry's angle / true angle = b_true/b_nom * r_nom/r_mean."""
    robot = PIONEER_3DX.with_(wheelbase_m=0.345)
    sim = KinematicLab(robot_true=robot, rig=QUIET_RIG, sensors=ideal_models())
    sim.step(-0.1, 0.1, 40)
    sim.step(0.0, 0.0, 10)
    w, gt = sim.readings("wheels"), sim.readings("ground_truth")
    odo = odometry_from_ticks(w.ticks_left, w.ticks_right, PIONEER_3DX)
    true_turn = np.unwrap(gt.theta.to_numpy())[-1]
    ratio = np.unwrap(odo[:, 2])[-1] / true_turn
    assert ratio == pytest.approx(0.345 / 0.330, rel=2e-4)  # 1 tick in ~2500 per turn


def test_one_batch_or_many_steps_give_the_same_log():
    """The lazy sensor sampling does not depend on how the commands arrive."""
    rng = np.random.default_rng(4)
    vl, vr = rng.uniform(-0.3, 0.3, (2, 60))
    a = make_simulator("kinematic", seed=9, start_pose=(0.5, 0.5, 0.0))
    a.drive(vl, vr)
    b = make_simulator("kinematic", seed=9, start_pose=(0.5, 0.5, 0.0))
    for i in range(60):
        b.step(vl[i], vr[i])
        if i % 7 == 0:
            b.latest("beacon")  # asking early must not change anything
    la, lb = a.to_log(), b.to_log()
    assert la.streams.keys() == lb.streams.keys()
    for name in la.streams:
        # equal up to rounding: numpy's vectorised loops round differently by length
        a_, b_ = la.streams[name], lb.streams[name]
        assert list(a_.columns) == list(b_.columns) and len(a_) == len(b_), name
        assert np.allclose(a_.to_numpy(float), b_.to_numpy(float), rtol=1e-12, atol=1e-12), name


def test_new_messages_replay_the_log_in_its_own_order():
    sim = make_simulator("kinematic", seed=2, start_pose=(0.5, 0.5, 0.0))
    got = []
    for _ in range(30):
        sim.step(0.2, 0.25)
        got += [m for m in sim.new_messages() if m.stream != "sonar"]
    # everything stamped up to now, and nothing later (a beacon fix carries latency)
    want = [m for m in sim.to_log().messages() if m.t_s <= sim.t_s + 1e-9]
    assert max(sim.readings("beacon").t) > sim.t_s
    assert [(m.t_s, m.stream) for m in got] == [(m.t_s, m.stream) for m in want]
    assert all(g.data == pytest.approx(w.data) for g, w in zip(got, want, strict=True))
    sonar = sim.readings("sonar")
    assert sonar is not None and len(sonar) == 1 + math.floor(3.0 * 25 / 8)


def test_sonar_sees_the_wall_ahead_at_its_true_distance():
    """Kinematic twin: the front sonars (+-10 deg) against the east wall at x = 3.5 m."""
    sim = make_simulator("kinematic", seed=0, start_pose=(2.0, 1.0, 0.0))
    reading = sim.latest("sonar")
    ring = sim.rig.models.sonar.params
    offsets = np.linspace(-1, 1, ring.rays_per_beam) * ring.beam_half_width_rad
    for i in (3, 4):  # the two sonars facing forward
        x0 = ring.mount_xy_m[i][0]
        # the echo comes from the ray of the beam that meets the wall plane first
        nearest = ((3.5 - 2.0 - x0) / np.cos(ring.mount_angles_rad[i] + offsets)).min()
        sigma = ring.noise_sigma_m + ring.noise_sigma_rel * nearest
        assert reading[f"range_{i}"] == pytest.approx(nearest, abs=4 * sigma)


# --------------------------------------------------------------------------- logs


def test_log_is_valid_and_carries_truth_nominal_and_mounts(tmp_path):
    log = run_scenario("demo", seed=1, engine="kinematic")
    path = write_log(log, tmp_path / "demo")
    back, problems = check_log(path)
    assert problems == []
    assert back.robot == PIONEER_3DX  # [robot] is what the software believes
    truth = back.meta["source"]["robot_true"]
    assert truth["wheelbase_m"] == LAB_ROBOT_TRUE.wheelbase_m
    assert back.mount("beacon").x_m == -0.10
    assert set(back.streams) == {"wheels", "odometry", "gyro", "beacon", "ground_truth"}


class EchoNorthstar:
    """Stand-in detector: reports exactly the pose it is given, 0.1 s late."""

    def measure_columns(self, t_s, detector_pose_xyt):
        p = np.asarray(detector_pose_xyt)
        cols = {"t": np.asarray(t_s) + 0.1, "x": p[:, 0], "y": p[:, 1], "theta": p[:, 2]}
        return {**cols, "room": np.zeros(len(p), dtype=int)}


def test_the_detector_sees_the_truth_through_its_mount_at_its_own_rate():
    models = ideal_models()
    models.northstar, models.northstar_rate_hz = EchoNorthstar(), 5.0
    mount = Mount(-0.10, 0.03, 0.2)
    sim = KinematicLab(robot_true=LAB_ROBOT_TRUE, sensors=models, start_pose=(0.3, 0.2, 1.0),
                       rig=RigConfig(gyro=False, sonar=False, northstar_mount=mount))  # fmt: skip
    sim.step(0.2, 0.3, 40)
    log = sim.to_log()
    bc, gt = log.beacon, log.ground_truth
    assert np.diff(bc.t) == pytest.approx(np.full(len(bc) - 1, 0.2))  # 5 Hz
    assert log.mount("beacon") == Pose(-0.10, 0.03, 0.2)
    at = gt.set_index(np.round(gt.t, 9)).loc[np.round(bc.t - 0.1, 9)]
    want = compose(at[["x", "y", "theta"]].to_numpy(), mount.as_array())
    assert bc[["x", "y", "theta"]].to_numpy() == pytest.approx(want, abs=1e-12)


def test_a_second_projector_reports_in_its_own_room_frame():
    """Fixes tagged room 1 are the detector's pose seen from that projector's frame."""
    from dataclasses import replace

    from indoorloc.geometry import relative
    from indoorloc.simulation.world import ProjectorSpec

    second = ProjectorSpec(x_m=2.5, y_m=2.5, yaw_rad=0.5, room=1)
    world = replace(thesis_lab(), projectors=(ProjectorSpec(), second))
    sim = make_simulator("kinematic", world=world, seed=1, start_pose=(0.2, 0.2, math.pi / 4))
    sim.step(0.25, 0.25, 140)  # along the diagonal, from under one projector to the other
    log = sim.to_log()
    bc, gt = log.beacon, log.ground_truth
    assert set(bc.room) == {0, 1}
    lag = log.meta["sensors"]["beacon"]["params"]["latency_s"]
    pose = np.column_stack([np.interp(bc.t - lag, gt.t, gt[c]) for c in ("x", "y", "theta")])
    detector = compose(pose, log.mount("beacon").as_array())
    seen = relative(np.array([second.x_m, second.y_m, second.yaw_rad]), detector)
    near = (bc.room == 1).to_numpy() & (np.hypot(seen[:, 0], seen[:, 1]) < 1.0)
    assert near.sum() > 10
    err = np.hypot(bc.x.to_numpy()[near] - seen[near, 0], bc.y.to_numpy()[near] - seen[near, 1])
    # A frame mix-up would be metres off (the projectors stand 3.5 m apart); the bound
    # leaves the detector model's own error (its chapter's business) room.
    assert np.median(err) < 0.5


def test_same_seed_same_files_other_seed_other_files(tmp_path):
    files = {}
    for tag, seed in (("a", 5), ("b", 5), ("c", 6)):
        path = write_log(run_scenario("demo", seed=seed), tmp_path / tag)
        files[tag] = {p.name: p.read_bytes() for p in sorted(path.iterdir())}
    assert files["a"] == files["b"]
    assert files["a"]["gyro.csv"] != files["c"]["gyro.csv"]
    assert files["a"]["ground_truth.csv"] == files["c"]["ground_truth.csv"]  # truth-driven


# --------------------------------------------------------------------------- scenarios


def test_experiment_1_lines_stop_every_10_cm_for_3_m():
    for name, theta in (("exp1-y", math.pi / 2), ("exp1-x", 0.0), ("exp1-diag", math.pi / 4)):
        sc = get_scenario(name)
        pts = np.array([(w.x_m, w.y_m) for w in sc.waypoints])
        assert len(pts) == 30
        steps = np.diff(np.vstack([[0.0, 0.0], pts]), axis=0)
        assert np.hypot(*steps.T) == pytest.approx(np.full(30, 0.1), abs=1e-12)
        assert np.arctan2(steps[:, 1], steps[:, 0]) == pytest.approx(np.full(30, theta))
        assert sc.start_pose[2] == pytest.approx(theta)
    # the y-axis run starts at the thesis's (0, 0, 0): heading 0 faces +y there
    assert standard_to_thesis(get_scenario("exp1-y").start_pose) == pytest.approx([0, 0, 0])


def test_experiment_2_path_25_cm_steps_20_s_stops_inside_3_by_3_5_m():
    sc = get_scenario("exp2")
    pts = np.array([sc.start_pose[:2], *[(w.x_m, w.y_m) for w in sc.waypoints]])
    assert np.hypot(*np.diff(pts, axis=0).T) == pytest.approx(np.full(len(pts) - 1, 0.25))
    assert {w.dwell_s for w in sc.waypoints} == {20.0}
    assert sc.speed_m_s == 0.1
    half_l, half_w = PIONEER_3DX.length_m / 2, PIONEER_3DX.width_m / 2
    extent = np.ptp(pts, axis=0) + 2 * max(half_l, half_w)
    assert extent[0] <= 3.0 + 1e-9 and extent[1] <= 3.5 + 1e-9
    lab = thesis_lab()
    assert all(lab.inside(x, y, margin_m=half_l) for x, y in pts)


def test_truth_driven_follower_stops_on_every_mark():
    sc = get_scenario("exp1-diag")
    sim = KinematicLab(robot_true=LAB_ROBOT_TRUE, rig=QUIET_RIG, sensors=ideal_models(),
                       start_pose=sc.start_pose)  # fmt: skip
    follower = WaypointFollower(sc)
    sim.run(follower, sc.duration_bound_s())
    assert follower.done
    gt = sim.readings("ground_truth")
    t_arrive = np.array([t for t, _ in follower.arrivals])
    for t, wp in zip(t_arrive, sc.waypoints, strict=True):
        # standing still on the mark through the dwell (the thesis's ruler reading)
        # arrival = brakes applied at ~2 cm/s: at rest within 2 cm/s / 0.3 m/s^2 < 0.1 s
        during = gt[(gt.t >= t + 0.1) & (gt.t <= t + wp.dwell_s)]
        err = np.hypot(during.x - wp.x_m, during.y - wp.y_m)
        assert err.max() < 0.005
        assert np.ptp(during.x) < 1e-6 and np.ptp(during.y) < 1e-6


def test_umbmark_square_driven_on_odometry_shows_the_wheelbase_error():
    """Wheelbase error only: each believed 90 deg turn is 90 b_nom/b_true (UMBmark type B)."""
    robot = PIONEER_3DX.with_(wheelbase_m=0.342)
    sc = get_scenario("umbmark-ccw")
    log = run_scenario(sc, seed=0, robot_true=robot, rig=QUIET_RIG)
    theta_true = log.ground_truth.theta.iloc[-1]
    # 4 corner turns and the final turn back to 0 sum to 360 deg as the robot believes it
    expected = angle_diff(2 * math.pi * 0.330 / 0.342, 0.0)
    assert math.degrees(angle_diff(theta_true, expected)) == pytest.approx(0.0, abs=1.0)
    # and it believes it is home: the follower closed the square on its odometry
    w = log.wheels
    odo = odometry_from_ticks(w.ticks_left, w.ticks_right, PIONEER_3DX)
    assert np.hypot(*odo[-1, :2]) < 0.01


def test_every_scenario_is_documented_and_unknown_names_fail():
    assert {"exp1-x", "exp1-y", "exp1-diag", "exp2", "umbmark-cw", "umbmark-ccw", "demo"} <= set(
        SCENARIOS
    )
    assert get_scenario("umbmark-cw").world().floor_size_m == umbmark_hall().floor_size_m
    with pytest.raises(KeyError, match="known"):
        get_scenario("exp3")


def test_eq27_on_experiment_2_is_zero_for_a_perfect_robot_and_grows_for_the_lab_one():
    from indoorloc.experiments.simulated_lab import exp2_odometry_error_pct

    perfect = exp2_odometry_error_pct(robot_true=PIONEER_3DX)
    assert len(perfect["error_pct"]) == len(get_scenario("exp2").waypoints)
    assert perfect["max_pct"] < 0.05  # encoder quantisation and eccentricity only
    lab = exp2_odometry_error_pct()
    assert lab["max_pct"] > 20 * perfect["max_pct"]
    # the error of an integrating heading error grows along the path
    assert np.mean(lab["error_pct"][-10:]) > np.mean(lab["error_pct"][:10])


# --------------------------------------------------------------------------- CLI


def test_cli_simulate_writes_identical_logs_for_one_seed(cli, tmp_path):
    outs = []
    for tag in ("one", "two"):
        code, out, err = cli("simulate", "--scenario", "demo", "--seed", 3, "--out", tmp_path / tag)
        assert code == 0 and err == "" and "ground_truth" in out
        outs.append({p.name: p.read_bytes() for p in sorted((tmp_path / tag).iterdir())})
    assert outs[0] == outs[1]
    log = read_log(tmp_path / "one")
    assert log.meta["source"]["scenario"] == "demo" and log.meta["source"]["seed"] == 3


def test_cli_simulate_reports_bad_input(cli, tmp_path):
    code, _, err = cli("simulate", "--scenario", "nope", "--out", tmp_path / "x")
    assert code == 2 and "no scenario 'nope'" in err and "Traceback" not in err
    code, out, err = cli("simulate", "--list")
    assert code == 0 and "exp2" in out
    code, out, err = cli("simulate", "--scenario", "demo")
    assert code == 2 and "--out" in err
