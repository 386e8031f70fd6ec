"""The go-to-pose law (thesis Eq. 25-26, Aicardi et al. 1995) against its own theory."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from indoorloc.geometry import compose, wrap_angle
from indoorloc.navigation.controller import (
    ControllerParams,
    GoToPose,
    VelocityLimiter,
    aicardi_law,
    choose_branch,
    polar_errors,
    saturate,
)
from indoorloc.navigation.lyapunov import (
    lyapunov_rate,
    lyapunov_rate_closed_loop,
    lyapunov_value,
)
from indoorloc.navigation.unicycle import simulate_continuous, simulate_discrete
from indoorloc.robot import PIONEER_3DX


def start_goal_pairs():
    """36 pairs: goals at 0.5, 1.5 and 3 m, ahead/left/behind/right, headings 0/+-120 deg.

    The start is not the origin (a pose inside the thesis's 3 m x 3.5 m area, facing
    30 deg), so nothing rests on the frame being special.
    """
    start = np.array([0.4, -0.3, math.radians(30.0)])
    pairs = []
    for dist in (0.5, 1.5, 3.0):
        for bearing in (0.0, 90.0, 180.0, 270.0):
            for heading in (0.0, 120.0, -120.0):
                rel = [
                    dist * math.cos(math.radians(bearing)),
                    dist * math.sin(math.radians(bearing)),
                    math.radians(heading),
                ]
                pairs.append((start, compose(start, rel)))
    return pairs


PAIRS = start_goal_pairs()
DIST_TOL_M = 0.01  # the acceptance: final distance < 1 cm ...
HEADING_TOL_RAD = math.radians(2.0)  # ... and heading error < 2 deg


def test_there_are_36_distinct_pairs():
    goals = {tuple(np.round(g, 9)) for _, g in PAIRS}
    assert len(PAIRS) == 36 and len(goals) == 36


@pytest.mark.parametrize("allow_reverse", [True, False])
def test_continuous_law_converges_and_v_never_rises(allow_reverse):
    params = ControllerParams(allow_reverse=allow_reverse)
    for start, goal in PAIRS:
        run = simulate_continuous(start, goal, params)
        assert run.final_distance_m < DIST_TOL_M
        assert abs(run.final_heading_error_rad) < HEADING_TOL_RAD
        V = run.lyapunov
        # dV/dt <= 0 exactly; integration error (rtol 1e-9) is far below 1e-9 of V(0).
        assert np.all(np.diff(V) <= 1e-9 * V[0]), (start, goal)
        assert V[-1] < 1e-5 * 1.0001


def distance_to_polyline(points, vertices):
    """Distance of each point (N, 2) to the polyline through ``vertices`` (M, 2)."""
    a, b = vertices[:-1], vertices[1:]
    ab = b - a
    ap = points[:, None, :] - a[None, :, :]
    t = np.clip(np.sum(ap * ab, axis=2) / np.maximum(np.sum(ab * ab, axis=1), 1e-300), 0, 1)
    return np.min(np.linalg.norm(ap - t[..., None] * ab, axis=2), axis=1)


def test_speed_saturation_keeps_the_path_and_the_decrease_of_v():
    """Scaling (v, omega) by one factor only re-times the motion (module docstring)."""
    for start, goal in PAIRS[::5]:
        free = simulate_continuous(start, goal)
        sat = simulate_continuous(start, goal, saturated=True, t_max_s=400.0)
        assert np.all(np.abs(sat.v_m_s) <= 0.1 + 1e-12)
        assert np.all(np.abs(sat.omega_rad_s) <= PIONEER_3DX.max_yaw_rate_rad_s + 1e-12)
        assert np.all(np.diff(sat.lyapunov) <= 1e-9 * sat.lyapunov[0])
        # Every saturated sample lies on the unsaturated path (as a polyline).
        assert distance_to_polyline(sat.poses[::10, :2], free.poses[:, :2]).max() < 1e-4
        assert sat.t_s[-1] > free.t_s[-1]


def test_sampled_loop_with_all_p3dx_limits_converges_and_respects_them():
    robot = PIONEER_3DX
    dt = 0.1
    for start, goal in PAIRS:
        run = simulate_discrete(start, goal, dt_s=dt)
        assert run.final_distance_m < DIST_TOL_M, (start, goal)
        assert abs(run.final_heading_error_rad) < HEADING_TOL_RAD, (start, goal)
        assert np.all(np.abs(run.v_m_s) <= 0.1 + 1e-12)  # thesis cruise speed
        assert np.all(np.abs(run.omega_rad_s) <= robot.max_yaw_rate_rad_s + 1e-12)
        assert np.all(np.abs(np.diff(run.v_m_s)) <= robot.max_accel_m_s2 * dt + 1e-12)
        assert np.all(np.abs(np.diff(run.omega_rad_s)) <= robot.max_yaw_accel_rad_s2 * dt + 1e-12)
        assert run.v_m_s[-1] == 0.0 and run.omega_rad_s[-1] == 0.0


def v_where_the_law_acts(run):
    """V at the samples farther from the goal than its tolerance (inside it the robot
    turns on the spot and the bearing of a goal millimetres away means nothing)."""
    far = np.hypot(*(run.poses[:, :2] - run.goal[:2]).T) >= run.params.goal_tolerance_m
    return run.lyapunov[far]


def test_full_speed_sampled_loop_converges_and_v_never_rises():
    """At the P3-DX's 1.2 m/s, with braking planned at half the acceleration limit."""
    params = ControllerParams(cruise_speed_m_s=None)
    for start, goal in PAIRS:
        run = simulate_discrete(start, goal, params)
        assert run.final_distance_m < DIST_TOL_M
        assert abs(run.final_heading_error_rad) < HEADING_TOL_RAD
        assert np.all(np.diff(v_where_the_law_acts(run)) <= 0.0)


def test_braking_at_the_full_acceleration_limit_overshoots_the_goal():
    """The ramp lags the command by up to a period: planned at 100 % of the limit the
    robot passes the goal by millimetres at least once in 36 legs, the bearing flips
    and V jumps by about pi^2 / 2."""
    params = ControllerParams(cruise_speed_m_s=None, braking_fraction=1.0)
    jumps = [np.max(np.diff(v_where_the_law_acts(simulate_discrete(s, g, params))))
             for s, g in PAIRS]  # fmt: skip
    assert max(jumps) > 1.0


def test_goal_behind_is_reached_by_backing_up_in_a_straight_line():
    start = np.array([1.0, 2.0, 0.3])
    goal = compose(start, [-1.0, 0.0, 0.0])
    run = simulate_discrete(start, goal)
    assert run.reverse
    assert np.all(run.v_m_s <= 0.0)
    # Distance of every sample from the line through start along its heading.
    d = run.poses[:, :2] - start[:2]
    off_line = np.abs(-math.sin(start[2]) * d[:, 0] + math.cos(start[2]) * d[:, 1])
    assert off_line.max() < 1e-9
    assert run.final_distance_m < DIST_TOL_M


def test_polar_errors_of_known_configurations():
    # Goal 1 m to the left of a robot facing +x; goal heading +y.
    rho, gamma, delta = polar_errors([0.0, 0.0, 0.0], [0.0, 1.0, math.pi / 2])
    assert (rho, gamma, delta) == pytest.approx((1.0, math.pi / 2, 0.0), abs=1e-15)
    # At the goal position the robot just has to turn: delta = 0, gamma = -heading error.
    rho, gamma, delta = polar_errors([2.0, 3.0, 0.5], [2.0, 3.0, 0.2])
    assert (rho, gamma, delta) == pytest.approx((0.0, -0.3, 0.0), abs=1e-15)


finite = st.floats(-5, 5, allow_nan=False)
angle = st.floats(-math.pi, math.pi, allow_nan=False)


@given(finite, finite, angle, finite, finite, angle)
def test_heading_error_is_delta_minus_gamma(x, y, t, xg, yg, tg):
    rho, gamma, delta = polar_errors([x, y, t], [xg, yg, tg])
    if rho > 1e-9:
        assert abs(wrap_angle(delta - gamma - (t - tg))) < 1e-9


@given(
    st.floats(0.01, 5), st.floats(-3.1, 3.1), st.floats(-3.1, 3.1),
    st.floats(-2, 2), st.floats(-3, 3),
)  # fmt: skip
def test_lyapunov_rate_is_the_chain_rule_through_the_unicycle(rho, gamma, delta, v, w):
    """dV/dt from the formula equals a central difference along the true motion."""
    # Robot on the goal's frame: goal at the origin with heading 0.
    bearing = delta
    pose = np.array([-rho * math.cos(bearing), -rho * math.sin(bearing), bearing - gamma])
    goal = np.zeros(3)
    h = 1e-6

    def V_at(s):
        p = pose + s * np.array([v * math.cos(pose[2]), v * math.sin(pose[2]), w])
        r, g, d = polar_errors(p, goal)
        return lyapunov_value(r, g, d, 0.25)

    numeric = (V_at(h) - V_at(-h)) / (2 * h)
    assert lyapunov_rate(rho, gamma, delta, v, w, 0.25) == pytest.approx(numeric, abs=1e-5)


@given(st.floats(1e-3, 5), st.floats(-3.1, 3.1), st.floats(-3.1, 3.1))
def test_under_the_law_the_rate_is_minus_k1_cos2_rho2_minus_k2_gamma2(rho, gamma, delta):
    params = ControllerParams(k1=1.8, k2=1.8, k3=0.7)
    v, w = aicardi_law(rho, gamma, delta, params)
    rate = lyapunov_rate(rho, gamma, delta, v, w, params.k3)
    assert rate == pytest.approx(lyapunov_rate_closed_loop(rho, gamma, params), abs=1e-9)
    assert rate <= 1e-12


@given(st.floats(-10, 10), st.floats(-20, 20), st.floats(0.05, 2), st.floats(0.1, 6))
def test_saturation_is_one_common_scale(v, w, vmax, wmax):
    vs, ws = saturate(v, w, vmax, wmax)
    assert abs(vs) <= vmax * (1 + 1e-12) and abs(ws) <= wmax * (1 + 1e-12)
    assert vs * w == pytest.approx(ws * v, abs=1e-9)  # same curvature
    if abs(v) <= vmax and abs(w) <= wmax:
        assert (vs, ws) == (v, w)
    else:
        assert max(abs(vs) / vmax, abs(ws) / wmax) == pytest.approx(1.0)


@settings(max_examples=30, deadline=None)
@given(angle, st.floats(0.2, 3.0), angle, angle)
def test_branch_choice_for_small_k3_is_the_thesis_90_degree_rule(bearing, dist, theta, tg):
    params = ControllerParams(k3=1e-9)
    start = np.array([0.0, 0.0, theta])
    goal = np.array([dist * math.cos(bearing), dist * math.sin(bearing), tg])
    gamma = polar_errors(start, goal)[1]
    if abs(abs(gamma) - math.pi / 2) > 1e-6:
        assert choose_branch(start, goal, params) == (abs(gamma) > math.pi / 2)


@settings(max_examples=10, deadline=None)
@given(finite, finite, angle, st.floats(0.3, 2.0), angle, angle)
def test_controller_commutes_with_moving_the_room(x, y, t, dist, bearing, tg):
    """Same relative problem anywhere in the room -> same speeds, same relative path."""
    start0 = np.zeros(3)
    goal0 = np.array([dist * math.cos(bearing), dist * math.sin(bearing), tg])
    frame = np.array([x, y, t])
    a = simulate_discrete(start0, goal0, t_max_s=20.0)
    b = simulate_discrete(compose(frame, start0), compose(frame, goal0), t_max_s=20.0)
    n = min(len(a.t_s), len(b.t_s))
    assert np.allclose(a.v_m_s[:n], b.v_m_s[:n], atol=1e-6)
    assert np.allclose(compose(frame, a.poses[:n])[:, :2], b.poses[:n, :2], atol=1e-6)


def test_limiter_reaches_a_step_command_at_the_acceleration_limit():
    lim = VelocityLimiter(PIONEER_3DX)
    out = [lim.apply(0.1, 1.0, 0.1) for _ in range(10)]
    v = np.array([o[0] for o in out])
    # 0.3 m/s^2 for 0.1 s steps: 0.03, 0.06, 0.09, then the command 0.1.
    assert v[:4] == pytest.approx([0.03, 0.06, 0.09, 0.1])
    assert out[-1][1] == pytest.approx(min(1.0, 10 * PIONEER_3DX.max_yaw_accel_rad_s2 * 0.1))


def test_within_tolerance_the_command_is_zero_and_outside_the_law_resumes():
    ctl = GoToPose([1.0, 0.0, 0.0])
    assert ctl.command([1.0, 0.0, 0.001]) == (0.0, 0.0)
    assert ctl.done
    v, _ = ctl.command([0.9, 0.0, 0.0])
    assert not ctl.done and v == pytest.approx(0.1)


@pytest.mark.parametrize(
    "field, value",
    [
        ("k1", 0.0),
        ("k3", -1.0),
        ("goal_tolerance_m", 0.0),
        ("cruise_speed_m_s", 0),
        ("braking_fraction", 1.5),
    ],
)
def test_bad_parameters_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        ControllerParams(**{field: value})


def test_bad_goal_is_refused():
    with pytest.raises(ValueError, match="goal"):
        GoToPose([1.0, float("nan"), 0.0])
