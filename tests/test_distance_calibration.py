"""The odometry distance scale from a measured line: calibration.distance, ruled_line."""

from __future__ import annotations

import math

import numpy as np
import pytest

from indoorloc.calibration.distance import distance_scale
from indoorloc.calibration.procedures import ruled_line
from indoorloc.experiments.fusion_thesis import calibrated, full_calibration, thesis_calibration
from indoorloc.fusion import localize
from indoorloc.robot import PIONEER_3DX
from indoorloc.simulation.scenarios import DISTANCE_SCALE_ERROR, LAB_ROBOT_TRUE, run_scenario


def test_fit_is_exact_without_reading_error_and_its_std_matches_the_spread():
    odo = np.array([3.0, 3.01, 2.99])
    assert distance_scale(odo, 0.95 * odo, 0.002).scale == pytest.approx(0.95, rel=1e-14)
    rng = np.random.default_rng(4)
    fits = [distance_scale(odo, 0.95 * odo + rng.normal(0, 0.002, 3), 0.002) for _ in range(4000)]
    spread = np.std([f.scale for f in fits], ddof=1)
    # the standard error of a std from 4000 draws is 1.1 %
    assert spread == pytest.approx(fits[0].std, rel=0.05)


@pytest.mark.parametrize(
    ("odo", "ref", "match"),
    [([3.0, 3.0], [2.9], "differ"), ([3.0, -1.0], [2.9, -0.9], "positive"), ([], [], "one run")],
)
def test_bad_runs_are_clear_errors(odo, ref, match):
    with pytest.raises(ValueError, match=match):
        distance_scale(odo, ref, 0.002)


def test_ruled_line_finds_the_lab_robots_tyres():
    odo, ruler = ruled_line(LAB_ROBOT_TRUE, PIONEER_3DX, seed=3)
    assert odo == pytest.approx(3.0, abs=2e-3)  # what the robot believes it drove
    est = distance_scale(odo, ruler, 0.002)
    true = LAB_ROBOT_TRUE.wheel_diameter_m / PIONEER_3DX.wheel_diameter_m
    assert abs(est.scale - true) < 4 * est.std
    assert est.scale == pytest.approx(1 / (1 + DISTANCE_SCALE_ERROR), abs=1e-3)


def test_full_calibration_removes_the_scale_error_that_the_thesis_keeps():
    log = run_scenario("exp1-y", seed=2)
    truth = log.ground_truth.iloc[-1]
    ends = {}
    for name, cal in (("thesis", thesis_calibration(log, 2)), ("full", full_calibration(log, 2))):
        est = localize(calibrated(log, cal), "calibrated_odometry").iloc[-1]
        # along the line (the distance from home): the tyres' ratio, which neither
        # calibration corrects, bends the path sideways instead
        ends[name] = abs(math.hypot(est.x, est.y) - math.hypot(truth.x, truth.y))
    # 3 m along the y axis: the thesis's calibration keeps the tyres' 4.75 % (14 cm); the
    # scale leaves the ruler's reading error and the bend's shortening (a few mm)
    assert ends["thesis"] == pytest.approx(3.0 * DISTANCE_SCALE_ERROR, rel=0.05)
    assert ends["full"] < 0.005
    # the turns stay right: epsilon grew with the scale
    full, thesis = full_calibration(log, 2), thesis_calibration(log, 2)
    assert full.epsilon / thesis.epsilon == pytest.approx(full.c_left, rel=1e-12)
