"""Manual drive and auto-wander (thesis GUI module 1), with safe mode on top."""

import math

import numpy as np
import pytest

from indoorloc.geometry import transform_points
from indoorloc.navigation.obstacles import Box, ObstacleMap
from indoorloc.navigation.wander import (
    DriveSession,
    ManualDrive,
    Wander,
    WanderParams,
    drive_widget,
)
from indoorloc.robot import PIONEER_3DX
from indoorloc.sensors.sonar import SonarParams

LAB = ObstacleMap(
    boxes=(Box(-0.8, -0.9, -0.4, 1.0), Box(0.6, 0.6, 1.1, 2.0), Box(0.3, -1.2, 0.7, -0.8))
)
FREE = np.full(8, 5.0)


def test_manual_buttons_map_to_speeds():
    m = ManualDrive(speed_m_s=0.2, turn_rate_rad_s=0.5)
    assert m.command("forward") == (0.2, 0.0) and m.command("back") == (-0.2, 0.0)
    assert m.command("left") == (0.0, 0.5) and m.command("right") == (0.0, -0.5)
    assert m.command("stop") == (0.0, 0.0)
    with pytest.raises(ValueError, match="unknown drive action 'up'"):
        m.command("up")


def test_wander_goes_straight_when_free_and_turns_to_the_freer_side_when_blocked():
    wd = Wander(WanderParams(speed_m_s=0.3))
    assert wd.command(FREE) == (0.3, 0.0)
    blocked = FREE.copy()
    blocked[3] = 0.4  # right-centre beam (-10 deg)
    blocked[0] = 1.0  # something on the right too
    v, w = wd.command(blocked)
    assert v == 0.0 and w > 0.0  # left is freer
    # The direction is kept while still blocked, even if the right now looks freer.
    blocked2 = FREE.copy()
    blocked2[4] = 0.4
    blocked2[7] = 1.0
    assert wd.command(blocked2)[1] > 0.0
    assert wd.command(FREE) == (0.3, 0.0)


def test_wander_steers_away_from_a_side_wall_in_proportion():
    p = WanderParams()
    wd = Wander(p)
    r = FREE.copy()
    r[7] = 0.25  # +90 deg sonar: wall on the left, 0.1 m inside side_range
    v, w = wd.command(r)
    assert v == p.speed_m_s
    assert w == pytest.approx(-p.steer_gain_rad_s_per_m * (p.side_range_m - 0.25))


def test_five_minutes_of_wandering_in_the_lab_keep_clear_of_everything():
    session = DriveSession(LAB.ray_cast, (-1.5, -1.5, 0.0))
    session.advance("wander", 0.2, 0.0, 300.0)
    poses = np.array(session.poses)
    mounts = np.array(SonarParams().mount_xy_m)
    closest = min(LAB.clearance(transform_points(q, mounts)).min() for q in poses)
    # The wanderer turns before its own 0.5 m front / 0.35 m side ranges are crossed by
    # much, so the safe mode (0.1 m) never has to act.
    assert closest > 0.2
    assert "safe" not in session.modes
    travelled = np.sum(np.hypot(*np.diff(poses[:, :2], axis=0).T))
    assert travelled > 0.5 * 0.2 * 300.0  # it roams rather than turning on the spot


def test_the_widget_buttons_drive_the_session():
    session = DriveSession(LAB.ray_cast, (-1.5, -1.5, 0.0))
    box = drive_widget(session, hold_s=1.0)
    box.buttons["forward"].click()
    # 1 s at 0.1 m/s from rest, ramped at 0.3 m/s^2 in 0.1 s periods: 0.03+0.06+0.09+0.1*7.
    travelled = 0.1 * (0.03 + 0.06 + 0.09 + 7 * 0.1)
    assert session.poses[-1][0] - (-1.5) == pytest.approx(travelled, abs=1e-9)
    box.buttons["stop"].click()
    assert session.poses[-1][0] == pytest.approx(session.poses[-4][0], abs=1e-12)
    box.speed.value = 0.2
    box.buttons["left"].click()
    assert session.poses[-1][2] > math.radians(20.0)
    n = len(session.poses)
    box.wander.click()
    assert len(session.poses) == n + 100 and session.modes[-1] == "wander"
    assert "heading" in box.status.value


def test_safe_mode_overrides_manual_driving_into_a_box():
    session = DriveSession(LAB.ray_cast, (0.0, -1.0, 0.0))  # facing the crate 0.3 m ahead
    session.advance("manual", 0.1, 0.0, 8.0)
    assert "safe" in session.modes
    mounts = np.array(SonarParams().mount_xy_m)
    closest = min(LAB.clearance(transform_points(q, mounts)).min() for q in session.poses)
    braking = 0.1**2 / (2 * PIONEER_3DX.max_accel_m_s2)
    assert closest > 0.1 - braking - 0.01
    with pytest.raises(ValueError, match="mode"):
        session.advance("joystick", 0.1, 0.0, 1.0)
