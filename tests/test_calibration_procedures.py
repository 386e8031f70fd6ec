"""The calibration procedures on the simulated lab (kinematic twin with random slip)."""

import math

import numpy as np
import pytest

from indoorloc.calibration import square_return_error
from indoorloc.calibration.procedures import (
    SlipParams,
    _trapezoid,
    gyro_turns,
    protractor_turns,
    umbmark_runs,
)
from indoorloc.experiments.calibration import true_robot
from indoorloc.robot import PIONEER_3DX
from indoorloc.sensors.gyro import GyroParams

NO_SLIP = SlipParams(0.0)
E_D, E_B = 1.005, 1.03


def test_squares_match_the_closed_form_geometry():
    """Without slip the simulated return errors are those of the exact square model."""
    true = true_robot(E_D, E_B)
    cw, ccw = umbmark_runs(true, PIONEER_3DX, runs=1, slip=NO_SLIP)
    alpha = math.pi / 2 * (1 - 1 / E_B)  # each believed 90 deg turn is 90/E_b in truth
    radius = true.wheelbase_m / 2 * (E_D + 1) / (E_D - 1)  # curvature of a believed straight
    beta = 4.0 / radius
    # what the model leaves out: a spin on unequal wheels also moves the centre (~0.6 mm)
    assert cw[0] == pytest.approx(square_return_error(alpha, beta, 4.0, True), abs=3e-3)
    assert ccw[0] == pytest.approx(square_return_error(alpha, beta, 4.0, False), abs=3e-3)
    assert np.hypot(*cw[0]) > 1.0  # ... out of more than a metre


def test_slip_scatters_the_returns_in_proportion():
    # the slip is a random walk added to the encoder angles: doubling its size doubles
    # the (small) odometry errors it causes, run by run with the same random numbers
    a = np.concatenate(umbmark_runs(PIONEER_3DX, PIONEER_3DX, runs=2, seed=5))
    b = np.concatenate(
        umbmark_runs(PIONEER_3DX, PIONEER_3DX, runs=2, seed=5, slip=SlipParams(2.0e-3))
    )
    assert np.all(np.hypot(*a.T) > 0.01)  # centimetres: the slip is felt
    assert b == pytest.approx(2 * a, rel=0.02, abs=1e-4)


def test_protractor_turns_see_epsilon():
    angles = np.radians([90, -180, 270, -360, 120])
    odo, ref = protractor_turns(true_robot(E_D, E_B), PIONEER_3DX, angles, 0.0, slip=NO_SLIP)
    assert odo == pytest.approx(angles, abs=math.radians(0.5))  # the turn it planned
    assert odo / ref == pytest.approx(np.full(5, E_B), rel=1e-4)  # Eq. 8: odo = eps * true


def test_trapezoid_turns_exactly_the_angle():
    for angle in (0.3, math.pi, 4 * math.pi):
        p = _trapezoid(angle, math.radians(45), 0.1)
        assert p.sum() * 0.1 == pytest.approx(angle, rel=1e-12)
        assert p.max() <= math.radians(45) * 1.2  # the exact-angle rescale is small


def test_gyro_turns_on_an_ideal_gyro():
    ideal = GyroParams(
        bias_sigma_rad_s=0.0, scale_factor=1.01, scale_error_sigma=0.0, noise_density_rad_s_rthz=0.0
    )
    angles = np.array([2 * math.pi, -2 * math.pi])
    d = gyro_turns(angles, rest_s=10.0, params=ideal)
    b = ideal.bias_rad_s
    assert d["integral_rad"] == pytest.approx(1.01 * angles + b * d["duration_s"], rel=1e-12)
    assert d["true_scale"] == pytest.approx(1.01, rel=1e-15)
    assert np.allclose(d["omega_rest"], b, rtol=1e-15)


def test_physics_engine_squares_agree_with_the_twin():
    """PyBullet (tyres, caster, torque limits) ends a square within a centimetre of the
    kinematic twin, out of a metre of systematic return error."""
    true = true_robot(E_D, E_B)
    twin, _ = umbmark_runs(true, PIONEER_3DX, runs=1, slip=NO_SLIP)
    physics, _ = umbmark_runs(true, PIONEER_3DX, runs=1, engine="pybullet")
    assert np.hypot(*(physics[0] - twin[0])) < 0.01
