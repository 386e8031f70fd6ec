"""UMBmark (Borenstein & Feng 1996): the formulas, their exact counterpart, and squares
driven by dead reckoning on a robot whose wheels and wheelbase differ from the nominal."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from indoorloc.calibration import (
    calibrated_robot,
    centre_of_gravity,
    emax_syst,
    from_umbmark,
    predicted_return_errors,
    square_return_error,
    umbmark,
    umbmark_exact,
)
from indoorloc.estimators.odometry import integrate, wheel_travel_to_motion
from indoorloc.robot import PIONEER_3DX

L = 4.0
B = PIONEER_3DX.wheelbase_m
D = PIONEER_3DX.wheel_diameter_m


def true_robot(e_d: float, e_b: float):
    """A robot with D_R / D_L = e_d about the nominal mean diameter and wheelbase e_b b."""
    return PIONEER_3DX.with_(
        wheel_diameter_left_m=2 * D / (1 + e_d),
        wheel_diameter_right_m=2 * D * e_d / (1 + e_d),
        wheelbase_m=B * e_b,
    )


def drive_square(true, believed, clockwise: bool, steps: int = 50) -> np.ndarray:
    """Return error of one square driven open-loop on the *believed* odometry.

    Each leg turns both wheels so that odometry with ``believed`` sees L metres straight
    ahead; each turn so that it sees 90 deg on the spot. The same wheel rotations move
    the ``true`` robot. Both paths are integrated exactly (``integrate``).
    """
    sign = -1.0 if clockwise else 1.0
    arc = math.pi / 2 * believed.wheelbase_m / 2
    leg = np.full(steps, L / steps)
    turn = np.full(steps, arc / steps)
    du_l = np.tile(np.concatenate([leg, -sign * turn]), 4)
    du_r = np.tile(np.concatenate([leg, sign * turn]), 4)
    odo = integrate(*wheel_travel_to_motion(du_l, du_r, believed.wheelbase_m))[-1, :2]
    tl = du_l * true.left_diameter_m / believed.left_diameter_m
    tr = du_r * true.right_diameter_m / believed.right_diameter_m
    real = integrate(*wheel_travel_to_motion(tl, tr, true.wheelbase_m))[-1, :2]
    return real - odo


def both_ways(true, believed):
    return (
        np.array([drive_square(true, believed, True)]),
        np.array([drive_square(true, believed, False)]),
    )


def test_centre_of_gravity_and_emax():
    cw = [[2.0, 4.0], [4.0, 4.0]]  # cg (3, 4): r = 5
    ccw = [[0.0, 1.0], [0.0, -1.0]]  # cg (0, 0)
    assert np.allclose(centre_of_gravity(cw), [3.0, 4.0])
    assert emax_syst(cw, ccw) == pytest.approx(5.0, abs=1e-15)


@settings(max_examples=60, deadline=None)
@given(st.floats(0.99, 1.01), st.floats(0.95, 1.05))
def test_paper_formulas_invert_their_first_order_errors(e_d, e_b):
    cw, ccw = predicted_return_errors(e_d, e_b, L, B)
    r = umbmark([cw], [ccw], L, B)
    assert r.e_d == pytest.approx(e_d, abs=1e-12)
    assert r.e_b == pytest.approx(e_b, abs=1e-12)
    assert r.c_right / r.c_left == pytest.approx(e_d, abs=1e-12)
    assert (r.c_left + r.c_right) / 2 == pytest.approx(1.0, abs=1e-15)


@settings(max_examples=40, deadline=None)
@given(st.floats(-0.1, 0.1), st.floats(-0.1, 0.1))
def test_exact_fit_inverts_the_exact_square(alpha, beta):
    cw = square_return_error(alpha, beta, L, True)
    ccw = square_return_error(alpha, beta, L, False)
    r = umbmark_exact([cw], [ccw], L, B)
    # the fit stops within ~1e-9 rad (3000 random cases: worst 8e-10)
    assert r.alpha_rad == pytest.approx(alpha, abs=1e-8)
    assert r.beta_rad == pytest.approx(beta, abs=1e-8)


def test_signs_follow_the_paper():
    # wheelbase too large only: every turn falls short, both clusters at negative x
    cw, ccw = both_ways(true_robot(1.0, 1.02), PIONEER_3DX)
    assert cw[0, 0] < 0 and ccw[0, 0] < 0
    assert umbmark(cw, ccw, L, B).alpha_rad > 0
    # right wheel larger only: legs curve left, beta > 0 and E_d > 1
    cw, ccw = both_ways(true_robot(1.004, 1.0), PIONEER_3DX)
    r = umbmark(cw, ccw, L, B)
    assert r.beta_rad > 0 and r.e_d > 1


def test_exact_fit_recovers_a_dead_reckoned_robot():
    # the robot: 0.5 % wheel-diameter mismatch, 3 % wheelbase error
    cw, ccw = both_ways(true_robot(1.005, 1.03), PIONEER_3DX)
    r = umbmark_exact(cw, ccw, L, B)
    # left over: the wheel-size mismatch also shifts the centre by ~0.7 mm per spin
    assert r.e_d == pytest.approx(1.005, abs=2e-6)
    assert r.e_b == pytest.approx(1.03, abs=2e-5)
    after = both_ways(true_robot(1.005, 1.03), calibrated_robot(PIONEER_3DX, from_umbmark(r)))
    assert r.emax_syst_m > 1.0  # a metre before
    assert emax_syst(*after) < 1e-3  # under a millimetre after


def test_paper_formulas_are_first_order():
    """The linear formulas' error in (E - 1) shrinks in proportion to the error itself."""
    rel = []
    for k in (1.0, 0.1):
        cw, ccw = both_ways(true_robot(1 + 0.005 * k, 1 + 0.03 * k), PIONEER_3DX)
        r = umbmark(cw, ccw, L, B)
        rel.append(abs(r.e_b - 1 - 0.03 * k) / (0.03 * k))
    # at full size the linearisation misses ~20 % of the wheelbase error, ~2 % at a tenth
    assert 0.1 < rel[0] < 0.3
    assert rel[1] / rel[0] == pytest.approx(0.1, rel=0.25)


@pytest.mark.parametrize(
    ("cw", "ccw", "match"),
    [
        ([[1.0, 2.0, 3.0]], [[0.0, 0.0]], "shape"),
        ([[np.nan, 0.0]], [[0.0, 0.0]], "finite"),
        ([[0.0, 0.0]], [], "shape"),
    ],
)
def test_bad_return_errors_are_named(cw, ccw, match):
    with pytest.raises(ValueError, match=match):
        umbmark(cw, ccw, L, B)


def test_impossible_geometry_is_rejected():
    with pytest.raises(ValueError, match="positive"):
        umbmark([[0.0, 0.0]], [[0.0, 0.0]], 0.0, B)
    with pytest.raises(ValueError, match="inside the wheelbase"):
        umbmark([[-3.9, 0.0]], [[3.9, 0.0]], L, 1000.0)
