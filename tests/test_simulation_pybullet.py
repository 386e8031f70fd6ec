"""The PyBullet lab: agrees with the twin on a flat floor, the floor defects bite, it is quiet.

Runs are kept to a few simulated seconds each.
"""

from __future__ import annotations

import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from indoorloc.estimators.odometry import odometry_from_ticks
from indoorloc.robot import PIONEER_3DX
from indoorloc.simulation import RigConfig, thesis_lab
from indoorloc.simulation.kinematic import KinematicLab
from indoorloc.simulation.scenarios import Waypoint, get_scenario, run_scenario

pytest.importorskip("pybullet")

from indoorloc.experiments.simulated_lab import defect_table, engine_agreement
from indoorloc.simulation.pybullet_lab import PyBulletLab

ENCODERS_ONLY = RigConfig(gyro=False, northstar=False, sonar=False)


def test_pybullet_and_the_kinematic_twin_agree_on_a_flat_floor():
    """Same commands, same unequal wheels: within 2 mm and 0.1 deg over 7 s.

    What remains is dynamics the twin leaves out (the chassis' inertia against the
    motors, the contact's compliance): measured 0.7 mm and 0.02 deg.
    """
    agree = engine_agreement()
    kin, phy = agree["paths"]["kinematic"], agree["paths"]["pybullet"]
    assert kin.shape == phy.shape and np.array_equal(kin[:, 0], phy[:, 0])
    assert agree["max_position_diff_m"] < 0.002
    assert agree["max_heading_diff_deg"] < 0.1
    # and the path is long enough for that to mean something: > 1 m, > 100 deg
    assert agree["path_length_m"] > 1.0
    assert np.ptp(np.unwrap(kin[:, 3])) > math.radians(100)


@pytest.fixture(scope="module")
def defects():
    return defect_table()


def test_every_floor_defect_spoils_odometry_and_the_flat_floor_does_not(defects):
    """Each drive over a defect against the same drive on a perfect floor (the nominal
    robot: no systematic error). On the perfect floor odometry ends within 0.2 mm and
    0.01 deg; each defect costs at least 25 times more (thesis Sec. 2.1.2.1)."""
    for name, row in defects.items():
        assert row["flat_position_error_m"] < 2e-4, name
        assert abs(row["flat_heading_error_deg"]) < 0.01, name
        assert row["position_error_m"] > 25 * max(row["flat_position_error_m"], 5e-5), name


def test_how_each_defect_fools_the_encoders(defects):
    # One wheel over a 1 cm cover rolls further than the floor distance it covers:
    # odometry sees a turn the robot did not make.
    assert abs(defects["cable cover under one wheel"]["heading_error_deg"]) > 0.3
    # Wheels spin when speeding up and braking on the wet patch: 0.4 m driven, cm lost.
    assert defects["slippery patch, stop and go"]["position_error_m"] > 0.02
    # Turning on the spot there, the tyres skid: degrees of heading.
    assert abs(defects["slippery patch, turn on the spot"]["heading_error_deg"]) > 1.0
    # Both wheels cross the crack's lip together and the carpet's softness acts on
    # both: distance, not heading.
    for name in ("floor crack", "carpet"):
        assert abs(defects[name]["heading_error_deg"]) < 0.02, name


def test_the_follower_crosses_the_wet_patch_with_stops_on_it():
    """Experiment 2's way back over the patch, a stop every 25 cm: the wheels spin at
    every start and stop (odometry counts more than the robot drove, unlike on a perfect
    floor), yet the robot arrives on every mark."""
    sc = replace(
        get_scenario("exp2"),
        start_pose=(2.5, 1.75, -math.pi / 2),
        waypoints=tuple(Waypoint(2.5, y, dwell_s=1.0) for y in (1.5, 1.25, 1.0, 0.75)),
        initial_dwell_s=0.5,
    )
    over = {}
    for name, world in (("wet", thesis_lab()), ("flat", thesis_lab().flat())):
        log = run_scenario(sc, engine="pybullet", rig=ENCODERS_ONLY, world=world,
                           robot_true=PIONEER_3DX)  # fmt: skip
        gt, w = log.ground_truth, log.wheels
        for t, wp in zip(log.meta["source"]["arrivals_t_s"], sc.waypoints, strict=True):
            at = gt[gt.t >= t + 0.5].iloc[0]
            assert math.hypot(at.x - wp.x_m, at.y - wp.y_m) < 0.01, name
        odo = odometry_from_ticks(w.ticks_left, w.ticks_right, log.robot, pose0=sc.start_pose)
        truth = gt[["x", "y"]].to_numpy()
        over[name] = np.hypot(*(odo[-1, :2] - odo[0, :2])) - np.hypot(*(truth[-1] - truth[0]))
    assert abs(over["flat"]) < 0.002
    assert over["wet"] > 0.01


def test_wheels_roll_on_their_true_radius():
    """Distance per wheel radian = the tyre's radius within 0.01 % (measured 0.0005 %)."""
    with PyBulletLab(world=thesis_lab().flat(), rig=ENCODERS_ONLY, start_pose=(0, 0, 0)) as sim:
        state0 = sim._state()
        sim.step(0.3, 0.3, 40)
        state1 = sim._state()
    travel = np.hypot(*(state1[:2] - state0[:2]))
    angle = (state1[4:6] - state0[4:6]).mean()
    assert travel / angle == pytest.approx(PIONEER_3DX.wheel_radius_m, rel=1e-4)


def test_bullet_ray_cast_agrees_with_the_worlds_outline():
    """Both engines' sonar ray casts see the same walls and obstacle (within 1 mm)."""
    world = thesis_lab()
    kin = KinematicLab(world=world, rig=ENCODERS_ONLY)
    rng = np.random.default_rng(0)
    origins = rng.uniform(-0.3, 2.9, (40, 2))  # in the room, clear of the bin
    angles = rng.uniform(-math.pi, math.pi, 40)
    dirs = np.column_stack([np.cos(angles), np.sin(angles)])
    with PyBulletLab(world=world, rig=ENCODERS_ONLY, start_pose=(1.5, -0.2, 0.0)) as sim:
        # move the robot out of the way: its own body is excluded anyway
        got = sim._ray_cast(origins, dirs, 5.0)
    want = kin._ray_cast(origins, dirs, 5.0)
    assert got == pytest.approx(want, abs=1e-3)


def test_render_shows_the_robot_and_the_grid():
    with PyBulletLab(rig=ENCODERS_ONLY, start_pose=(1.5, 1.5, 0.0)) as sim:
        img = sim.render(160, 120, target=[1.5, 1.5, 0.0], distance_m=2.0, pitch_deg=-89.0)
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8
    r, g, b = (img[..., i].astype(int) for i in range(3))
    red = (r > 120) & (g < 60) & (b < 60)  # the chassis, seen from above, mid-image
    ys, xs = np.nonzero(red)
    assert red.sum() > 100
    assert abs(xs.mean() - 80) < 15 and abs(ys.mean() - 60) < 15
    dark = (r < 70) & (g < 70) & (b < 70) & ~red  # grid lines and tyres
    assert dark.sum() > 50


def test_pybullet_says_nothing_on_stdout_or_stderr():
    code = (
        "from indoorloc.simulation.pybullet_lab import PyBulletLab\n"
        "from indoorloc.simulation import RigConfig\n"
        "s = PyBulletLab(rig=RigConfig(northstar=False))\n"
        "s.step(0.2, 0.2, 5)\n"
        "s.render(32, 24)\n"
        "s.close()\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=120)
    assert out.returncode == 0
    assert out.stdout == b"" and out.stderr == b""


def test_cli_pybullet_log_is_repeatable_and_matches_the_committed_sample(cli, tmp_path):
    """Same scenario and seed: byte-identical files; the sample in data/ is one of them.

    Against the sample only the ground truth is compared (the physics and the follower);
    the sensor files follow the sensor models, and data/README.md says how to refresh
    them when those change.
    """
    runs = []
    for tag in ("one", "two"):
        out = tmp_path / tag
        code, _, err = cli("simulate", "--scenario", "demo", "--engine", "pybullet", "--out", out)
        assert code == 0 and err == ""
        runs.append({p.name: p.read_bytes() for p in sorted(out.iterdir())})
    assert runs[0] == runs[1]
    sample = Path(__file__).resolve().parents[1] / "data" / "demo_pybullet_seed0"
    assert sorted(p.name for p in sample.iterdir()) == sorted(runs[0])
    for name in runs[0]:
        if name.endswith(".csv"):
            a, b = pd.read_csv(sample / name), pd.read_csv(tmp_path / "one" / name)
            assert list(a.columns) == list(b.columns), name
            if name in ("wheels.csv", "odometry.csv", "ground_truth.csv"):  # the rig's rates
                assert a.shape == b.shape and np.array_equal(a.t, b.t), name
    # other CPUs and builds may round differently: a micrometre
    a = pd.read_csv(sample / "ground_truth.csv").to_numpy(float)
    b = pd.read_csv(tmp_path / "one" / "ground_truth.csv").to_numpy(float)
    assert np.allclose(a, b, rtol=0, atol=1e-6)


def test_a_follower_that_cannot_finish_says_where_it_stopped(monkeypatch, cli, tmp_path):
    """A robot boxed in by an obstacle on its path: a message, exit 1, no traceback."""
    from indoorloc.simulation import scenarios
    from indoorloc.simulation.world import Box

    sc = replace(get_scenario("demo"), world=lambda: replace(
        thesis_lab(), obstacles=(Box(0.0, 1.0, (1.0, 0.2, 0.5), name="wall"),)))  # fmt: skip
    monkeypatch.setitem(scenarios.SCENARIOS, "demo", sc)
    code, _, err = cli("simulate", "--scenario", "demo", "--engine", "pybullet",
                       "--out", tmp_path / "x")  # fmt: skip
    assert code == 1 and "stuck at waypoint 0" in err and "Traceback" not in err
