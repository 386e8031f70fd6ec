"""Poses, wrapping and the thesis's heading convention."""

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from indoorloc.geometry import (
    Pose,
    angle_diff,
    compose,
    inverse,
    relative,
    standard_to_thesis,
    thesis_to_standard,
    transform_points,
    wrap_angle,
)

finite = st.floats(-1e3, 1e3, allow_nan=False)
angles = st.floats(-50.0, 50.0, allow_nan=False)
poses = st.tuples(finite, finite, angles).map(np.array)


@given(angles)
def test_wrap_lands_in_half_open_interval_and_keeps_direction(a):
    w = wrap_angle(a)
    assert -np.pi <= w < np.pi
    assert abs(np.sin(w) - np.sin(a)) < 1e-9 and abs(np.cos(w) - np.cos(a)) < 1e-9


def test_wrap_known_values():
    assert wrap_angle(np.pi) == -np.pi
    assert abs(wrap_angle(3 * np.pi / 2) + np.pi / 2) < 1e-15
    assert abs(angle_diff(np.radians(179), np.radians(-179)) - np.radians(-2)) < 1e-12


@given(poses, poses)
def test_compose_with_inverse_is_identity_and_relative_undoes_compose(a, b):
    ident = compose(a, inverse(a))
    assert np.allclose(ident, 0.0, atol=1e-9)
    c = compose(a, b)
    r = relative(a, c)
    assert np.allclose(r[:2], b[:2], atol=1e-8)
    assert abs(angle_diff(r[2], b[2])) < 1e-9


def test_compose_moves_forward_along_heading():
    a = np.array([1.0, 2.0, np.pi / 2])
    c = compose(a, [0.5, 0.0, 0.0])
    assert np.allclose(c, [1.0, 2.5, np.pi / 2], atol=1e-15)
    assert (Pose(1.0, 2.0, np.pi / 2) @ Pose(0.5, 0.0, 0.0)).y_m == 2.5


def test_transform_points_rotates_then_translates():
    pts = transform_points([1.0, 0.0, np.pi / 2], [[1.0, 0.0], [0.0, 1.0]])
    assert np.allclose(pts, [[1.0, 1.0], [0.0, 0.0]], atol=1e-15)


@given(poses)
def test_thesis_convention_round_trip(p):
    back = thesis_to_standard(standard_to_thesis(p))
    assert np.allclose(back[:2], p[:2])
    assert abs(angle_diff(back[2], p[2])) < 1e-9


def test_thesis_home_faces_plus_y():
    # Thesis Sec. 2.1.2.1: at home (0, 0, 0) the robot faces +y, i.e. 90 deg in our frame.
    assert abs(thesis_to_standard([0.0, 0.0, 0.0])[2] - np.pi / 2) < 1e-15
