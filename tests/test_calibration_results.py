"""Calibration results as the [calibration] table the fusion methods read."""

import math
import tomllib

import numpy as np
import pytest
import tomli_w

from indoorloc.calibration import (
    BiasEstimate,
    Calibration,
    EpsilonEstimate,
    ScaleEstimate,
    calibrated_robot,
    from_epsilon,
    from_gyro,
    from_umbmark,
    square_return_error,
    umbmark_exact,
)
from indoorloc.calibration.procedures import SlipParams, SlippingKinematicLab, drive_square
from indoorloc.estimators.odometry import wheel_travel_to_motion
from indoorloc.experiments.calibration import true_robot
from indoorloc.fusion import localize
from indoorloc.fusion.odometry import MotionSource
from indoorloc.robot import PIONEER_3DX
from indoorloc.simulation.sensors_rig import RigConfig
from indoorloc.simulation.world import umbmark_hall

D, B = PIONEER_3DX.wheel_diameter_m, PIONEER_3DX.wheelbase_m


def test_fusion_reads_what_calibration_writes():
    """A [calibration] table from UMBmark turns nominal wheel travel into the true motion."""
    alpha, beta = 0.04, 0.05
    r = umbmark_exact(
        [square_return_error(alpha, beta, 4.0, True)],
        [square_return_error(alpha, beta, 4.0, False)],
        4.0,
        B,
    )
    cal = from_umbmark(r)
    text = tomli_w.dumps({"format_version": 1, "calibration": cal.to_meta()})
    read = Calibration.from_meta(tomllib.loads(text))
    assert read == cal
    source = MotionSource(PIONEER_3DX, read)
    du_l, du_r = 0.01, 0.012  # nominal wheel travel, m
    true = calibrated_robot(PIONEER_3DX, cal)
    want = wheel_travel_to_motion(
        du_l * true.left_diameter_m / D, du_r * true.right_diameter_m / D, true.wheelbase_m
    )
    cl, cr = du_l * read.c_left, du_r * read.c_right
    assert source.travel(cl, cr) == pytest.approx(float(want[0]), rel=1e-14)
    assert source.turn(cl, cr) == pytest.approx(float(want[1]), rel=1e-14)
    assert true.wheelbase_m == pytest.approx(r.wheelbase_actual_m, rel=1e-15)
    assert cal.c_right / cal.c_left == pytest.approx(r.e_d, rel=1e-14)


def test_builders_compose():
    cal = from_gyro(
        BiasEstimate(math.radians(0.3), 1e-4, 1e-3, 60.0, 600),
        ScaleEstimate(1.01, 1e-3, 4),
        base=from_epsilon(EpsilonEstimate(1.03, 1e-3, 1e-2, 10)),
    )
    assert cal == Calibration(epsilon=1.03, gyro_bias_rad_s=math.radians(0.3), gyro_scale=1.01)
    omega = np.linspace(-1.0, 1.0, 5)
    got = [cal.gyro_rate(w) for w in 1.01 * omega + math.radians(0.3)]
    assert np.allclose(got, omega, atol=1e-15)


def test_fusion_dead_reckoning_with_the_table_follows_the_true_robot():
    """End to end: a simulated log, its [calibration] table, the fusion's dead reckoning."""
    true = true_robot()
    rig = RigConfig(gyro=False, northstar=False, sonar=False)
    sim = SlippingKinematicLab(umbmark_hall(), true, PIONEER_3DX, rig, slip=SlipParams(0.0))
    drive_square(sim, PIONEER_3DX, clockwise=False)
    log = sim.to_log()
    exact = Calibration(
        epsilon=true.wheelbase_m / B,
        c_left=true.left_diameter_m / D,
        c_right=true.right_diameter_m / D,
    )
    log.meta["calibration"] = exact.to_meta()
    plain = localize(log, "odometry")[["x", "y"]].iloc[-1].to_numpy()
    calibrated = localize(log, "calibrated_odometry")[["x", "y"]].iloc[-1].to_numpy()
    assert np.hypot(*(plain - sim.pose[:2])) > 0.1  # nominal odometry: decimetres off
    # what is left: encoder quantisation and imperfections over 17 m of travel
    assert np.hypot(*(calibrated - sim.pose[:2])) < 2e-3
