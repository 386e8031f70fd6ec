"""The PyBullet lab: agrees with the twin on a flat floor, the floor defects bite, it is quiet.

Runs are kept to a few simulated seconds each.
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from indoorloc.estimators.odometry import odometry_from_ticks
from indoorloc.geometry import angle_diff
from indoorloc.robot import PIONEER_3DX
from indoorloc.simulation import RigConfig, make_simulator, thesis_lab
from indoorloc.simulation.kinematic import KinematicLab
from indoorloc.simulation.scenarios import LAB_ROBOT_TRUE

pytest.importorskip("pybullet")

from indoorloc.simulation.pybullet_lab import PyBulletLab

ENCODERS_ONLY = RigConfig(gyro=False, northstar=False, sonar=False)


def _commands():
    """7 s: straight at 0.3 m/s, an on-the-spot turn, an arc, a stop."""
    vl = np.r_[np.full(20, 0.3), np.full(15, -0.1), np.full(25, 0.15), np.full(10, 0.0)]
    vr = np.r_[np.full(20, 0.3), np.full(15, 0.1), np.full(25, 0.3), np.full(10, 0.0)]
    return vl, vr


def _truth(engine, world, robot, start=(0.5, 0.5, 0.3)):
    sim = make_simulator(engine, world=world, robot_true=robot, rig=ENCODERS_ONLY, start_pose=start)
    with sim:
        sim.drive(*_commands())
        return sim.readings("ground_truth")[["x", "y", "theta"]].to_numpy()


def test_pybullet_and_the_kinematic_twin_agree_on_a_flat_floor():
    """Same commands, same unequal wheels: within 2 mm and 0.1 deg over 7 s.

    What remains is dynamics the twin leaves out (the chassis' inertia against the
    motors, the contact's compliance): measured 0.7 mm and 0.02 deg.
    """
    flat = thesis_lab().flat()
    kin = _truth("kinematic", flat, LAB_ROBOT_TRUE)
    phy = _truth("pybullet", flat, LAB_ROBOT_TRUE)
    assert kin.shape == phy.shape
    assert np.hypot(*(kin[:, :2] - phy[:, :2]).T).max() < 0.002
    assert np.degrees(np.abs(angle_diff(kin[:, 2], phy[:, 2]))).max() < 0.1
    # and the path is long enough for that to mean something: > 1 m, > 100 deg
    assert np.hypot(*np.diff(kin[:, :2], axis=0).T).sum() > 1.0
    assert np.ptp(np.unwrap(kin[:, 2])) > math.radians(100)


def _odometry_error(start, world, steps):
    """Nominal odometry minus truth after driving ``steps`` [(vl, vr, periods), ...]."""
    with PyBulletLab(
        world=world, robot_true=PIONEER_3DX, rig=ENCODERS_ONLY, start_pose=start
    ) as sim:
        for vl, vr, n in steps:
            sim.step(vl, vr, n)
        w, gt = sim.readings("wheels"), sim.readings("ground_truth")
    truth = gt[["x", "y", "theta"]].to_numpy()
    odo = odometry_from_ticks(w.ticks_left, w.ticks_right, PIONEER_3DX, pose0=truth[0])
    return np.hypot(*(odo[-1, :2] - truth[-1, :2])), angle_diff(odo[-1, 2], truth[-1, 2])


STRAIGHT = [(0.3, 0.3, 40), (0.0, 0.0, 10)]


def test_one_wheel_over_the_cable_cover_turns_the_robot_behind_odometrys_back():
    """A 1 cm bump under the left wheel only: that wheel rolls further than the floor
    distance it covers, so odometry sees a turn the robot did not make (thesis Sec.
    2.1.2.1). The same drive on the flat floor leaves odometry exact."""
    start = (0.6, 1.0, math.pi / 2)  # the cover ends at x = 0.6: left wheel on, right off
    d_bump, th_bump = _odometry_error(start, thesis_lab(), STRAIGHT)
    d_flat, th_flat = _odometry_error(start, thesis_lab().flat(), STRAIGHT)
    assert abs(math.degrees(th_flat)) < 0.02 and d_flat < 0.001
    assert abs(math.degrees(th_bump)) > 0.3
    assert d_bump > 0.005


def test_the_slippery_patch_makes_the_wheels_spin_when_starting_and_stopping():
    start = (1.4, 0.9, math.pi / 2)  # on the patch, facing along it
    stop_go = [(0.2, 0.2, 10), (0.0, 0.0, 10)] * 2
    d_slip, _ = _odometry_error(start, thesis_lab(), stop_go)
    d_flat, _ = _odometry_error(start, thesis_lab().flat(), stop_go)
    assert d_flat < 0.001
    assert d_slip > 0.02  # the encoders count more than the 0.4 m the robot drove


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
