"""Calibrated odometry and gyro objects, and the [calibration] table of meta.toml."""

import math
import tomllib

import numpy as np
import pytest
import tomli_w

from indoorloc.calibration import (
    Calibration,
    GyroCalibration,
    OdometryCalibration,
    square_return_error,
    umbmark_exact,
)
from indoorloc.estimators.odometry import wheel_travel_to_motion
from indoorloc.robot import PIONEER_3DX

D, B = PIONEER_3DX.wheel_diameter_m, PIONEER_3DX.wheelbase_m


def test_calibrated_odometry_reproduces_the_true_robot():
    """With the true factors, nominal wheel travel becomes the true motion exactly."""
    true = PIONEER_3DX.with_(
        wheel_diameter_left_m=0.99 * D, wheel_diameter_right_m=1.01 * D, wheelbase_m=1.03 * B
    )
    cal = OdometryCalibration(epsilon=1.03, c_left=0.99, c_right=1.01)
    rng = np.random.default_rng(0)
    du_l, du_r = rng.normal(0.01, 0.005, (2, 100))  # nominal travel, m
    got = cal.motion(du_l, du_r, PIONEER_3DX)
    want = wheel_travel_to_motion(0.99 * du_l, 1.01 * du_r, 1.03 * B)
    assert np.allclose(got, want, rtol=1e-14, atol=0)
    robot = cal.robot(PIONEER_3DX)
    assert robot.wheelbase_m == pytest.approx(true.wheelbase_m, rel=1e-15)
    assert robot.left_diameter_m == pytest.approx(true.left_diameter_m, rel=1e-15)


def test_umbmark_result_becomes_a_calibration():
    alpha, beta = 0.04, 0.05
    r = umbmark_exact(
        [square_return_error(alpha, beta, 4.0, True)],
        [square_return_error(alpha, beta, 4.0, False)],
        4.0,
        B,
    )
    cal = OdometryCalibration.from_umbmark(r)
    assert cal.effective_wheelbase_m(PIONEER_3DX) == pytest.approx(r.wheelbase_actual_m)
    assert cal.c_right / cal.c_left == pytest.approx(r.e_d, rel=1e-14)


def test_gyro_correction_inverts_the_error_model():
    g = GyroCalibration(bias_rad_s=math.radians(0.3), scale=1.02)
    omega = np.linspace(-1.0, 1.0, 11)
    assert np.allclose(g.correct(1.02 * omega + math.radians(0.3)), omega, atol=1e-15)


def test_meta_table_round_trips_through_toml():
    cal = Calibration(
        OdometryCalibration(1.03, 0.9975, 1.0025, 0.33), GyroCalibration(0.0052, 0.99)
    )
    text = tomli_w.dumps({"format_version": 1, "calibration": cal.to_meta()})
    assert Calibration.from_meta(tomllib.loads(text)) == cal
    assert Calibration.from_meta({}) == Calibration()  # absent: uncalibrated
    assert "wheelbase_m" not in Calibration().to_meta()  # None is left out


@pytest.mark.parametrize(
    ("table", "match"),
    [
        ({"epsilom": 1.0}, "unknown key.*epsilom"),
        ({"epsilon": "1.03"}, "epsilon: not a number"),
        ({"epsilon": -1.0}, "epsilon must be a positive"),
        ({"gyro_scale": 0.0}, "gyro_scale must be positive"),
        ({"gyro_bias_rad_s": math.inf}, "gyro_bias_rad_s must be finite"),
    ],
)
def test_bad_meta_is_named(table, match):
    with pytest.raises(ValueError, match=match):
        Calibration.from_meta({"calibration": table})
