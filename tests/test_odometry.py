"""Odometry, thesis Eq. 1-8: the physics a dead-reckoning integrator must get right."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from indoorloc.estimators.odometry import (
    INTEGRATION_METHODS,
    body_velocity,
    increments_from_velocity,
    integrate,
    integrate_thesis_eq3_4,
    odometry_from_ticks,
    wheel_travel_from_ticks,
    wheel_travel_to_motion,
    wheel_velocities,
)
from indoorloc.experiments.odometry import (
    arc_endpoint_error,
    systematic_error_demo,
    thesis_convention_agreement,
)
from indoorloc.geometry import standard_to_thesis, thesis_to_standard, wrap_angle
from indoorloc.robot import PIONEER_3DX


def test_conversion_factor_eq1():
    p = PIONEER_3DX
    expected = np.pi * 0.195 / (75.0 * 500)
    assert abs(p.metres_per_tick - expected) < 1e-18
    du_l, du_r = wheel_travel_from_ticks([1000], [2000], p)
    assert abs(du_l[0] - 1000 * expected) < 1e-15 and abs(du_r[0] - 2000 * expected) < 1e-15


def test_eq2_and_eq8_wheelbase_factor():
    dp, dth = wheel_travel_to_motion(0.1, 0.3, wheelbase_m=0.4)
    assert dp == pytest.approx(0.2, abs=1e-15) and dth == pytest.approx(0.5, abs=1e-15)
    _, dth_eps = wheel_travel_to_motion(0.1, 0.3, wheelbase_m=0.4, epsilon=1.25)
    assert dth_eps == pytest.approx(0.4, abs=1e-15)
    v, w = body_velocity(0.2, 0.2, 0.33)
    assert v == pytest.approx(0.2) and w == 0.0
    # and back: the wheel speeds a robot's (v, omega) came from
    vl, vr = wheel_velocities(*body_velocity(0.1, 0.3, 0.4), 0.4)
    assert (vl, vr) == pytest.approx((0.1, 0.3), abs=1e-15)
    assert isinstance(vl, float)  # floats stay floats (called once per filter message)


@pytest.mark.parametrize("method", INTEGRATION_METHODS)
def test_straight_line_is_exact_for_every_scheme(method):
    poses = integrate(np.full(100, 0.01), np.zeros(100), (1.0, 2.0, np.pi / 4), method)
    assert np.allclose(poses[-1], [1.0 + np.sqrt(0.5), 2.0 + np.sqrt(0.5), np.pi / 4], atol=1e-12)


@pytest.mark.parametrize("method", INTEGRATION_METHODS)
def test_turn_on_the_spot_moves_no_position(method):
    # Opposite wheel travel: Delta P = 0, the robot only turns.
    dp, dth = wheel_travel_to_motion(np.full(50, -0.01), np.full(50, 0.01), 0.33)
    poses = integrate(dp, dth, method=method)
    assert np.abs(poses[:, :2]).max() < 1e-15
    assert abs(wrap_angle(poses[-1, 2] - 50 * 0.02 / 0.33)) < 1e-12


def test_exact_arc_lands_on_the_circle_at_any_sampling():
    # Constant-curvature motion: every exact pose lies on the circle of radius v/w.
    r = 0.8
    for n in (3, 17, 400):
        poses = integrate(np.full(n, np.pi * r / n), np.full(n, np.pi / n), method="exact")
        radius = np.hypot(poses[:, 0], poses[:, 1] - r)
        assert np.abs(radius - r).max() < 1e-12
        assert np.allclose(poses[-1, :2], [0.0, 2 * r], atol=1e-12)
        assert abs(wrap_angle(poses[-1, 2] - np.pi)) < 1e-12


def test_full_circle_closes():
    n = 360
    poses = integrate(np.full(n, 2 * np.pi / n), np.full(n, 2 * np.pi / n), method="exact")
    assert np.hypot(*poses[-1, :2]) < 1e-12


@settings(max_examples=60, deadline=None)
@given(
    v=st.floats(0.0, 1.2),
    w=st.floats(-3.0, 3.0),
    duration=st.floats(0.1, 20.0),
    n1=st.integers(1, 50),
    n2=st.integers(51, 400),
)
def test_exact_integration_is_independent_of_resampling(v, w, duration, n1, n2):
    ends = []
    for n in (n1, n2):
        dp, dth = increments_from_velocity(np.full(n, v), np.full(n, w), duration / n)
        ends.append(integrate(dp, dth, (0.3, -0.1, 0.2), "exact")[-1])
    assert np.allclose(ends[0][:2], ends[1][:2], atol=1e-9)
    assert abs(wrap_angle(ends[0][2] - ends[1][2])) < 1e-9


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(-0.2, 0.2), st.floats(-0.5, 0.5)), min_size=2, max_size=60))
def test_splitting_a_path_changes_nothing(steps):
    dp, dth = np.array(steps).T
    k = len(steps) // 2
    whole = integrate(dp, dth, method="exact")
    first = integrate(dp[:k], dth[:k], method="exact")
    second = integrate(dp[k:], dth[k:], first[-1], method="exact")
    assert np.allclose(whole[-1][:2], second[-1][:2], atol=1e-12)
    assert abs(wrap_angle(whole[-1][2] - second[-1][2])) < 1e-12


def test_scheme_orders_of_convergence():
    # Halving dt: Euler's end error halves (first order), midpoint's quarters.
    e = {
        m: [arc_endpoint_error(dt_s=dt, method=m) for dt in (0.1, 0.05)]
        for m in INTEGRATION_METHODS
    }
    assert e["euler"][0] / e["euler"][1] == pytest.approx(2.0, rel=0.02)
    assert e["midpoint"][0] / e["midpoint"][1] == pytest.approx(4.0, rel=0.02)
    assert max(e["exact"]) < 1e-12


def test_thesis_eq3_4_matches_vectorised_scheme():
    assert thesis_convention_agreement(seed=3) < 1e-12
    # One step by hand: facing +y (thesis 0), turn 0.1 rad then move 1 m.
    out = integrate_thesis_eq3_4([1.0], [0.1], 1.0)
    assert np.allclose(out[-1], [-np.sin(0.1), np.cos(0.1), 0.1])
    ours = integrate([1.0], [0.1], thesis_to_standard([0.0, 0.0, 0.0]), method="thesis")
    assert np.allclose(standard_to_thesis(ours[-1]), out[-1])


def test_odometry_from_ticks_drives_a_known_distance():
    p = PIONEER_3DX
    ticks_per_metre = 1.0 / p.metres_per_tick
    t = np.arange(0, 101) * ticks_per_metre / 100
    poses = odometry_from_ticks(np.round(t), np.round(t), p)
    assert abs(poses[-1, 0] - 1.0) < p.metres_per_tick
    assert poses.shape == (101, 3)


def test_unequal_geometry_gives_direction_dependent_return_errors():
    demo = systematic_error_demo()
    assert demo["cw"]["return_error_m"] > 0.05 and demo["ccw"]["return_error_m"] > 0.05
    assert demo["cw"]["return_error_m"] != pytest.approx(demo["ccw"]["return_error_m"], rel=0.1)
    # Odometry with the nominal geometry believes it closed the square.
    assert np.hypot(*demo["cw"]["odometry"][-1, :2]) < 1e-9


def test_integrate_rejects_bad_input():
    with pytest.raises(ValueError, match="method"):
        integrate([0.1], [0.0], method="rk4")
    with pytest.raises(ValueError, match="length"):
        integrate([0.1, 0.2], [0.0])
