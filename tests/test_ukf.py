"""The UKF: the EKF's model through filterpy's sigma points, with angle-aware hooks."""

from __future__ import annotations

import copy
import math
from dataclasses import replace

import numpy as np
import pytest

from indoorloc.evaluation import associate, nees
from indoorloc.experiments.consistent_filter import MatchedConfig, matched_log
from indoorloc.fusion import localize, make
from indoorloc.fusion.ekf import process_noise, unicycle_step
from indoorloc.fusion.ukf import UKF, _state_mean
from indoorloc.geometry import angle_diff
from indoorloc.logs import Log

CFG = MatchedConfig(duration_s=30.0, stop_every_s=10.0, stop_s=3.0, landmark_period_s=0.2)


@pytest.fixture(scope="module")
def runs():
    """A run whose heading crosses +-pi (start facing -x), through both filters."""
    log = matched_log(np.random.default_rng(2), CFG, start_pose=(1.0, 1.0, math.pi))
    ekf = make("ekf", log, landmarks=log.landmarks)
    ukf = make("ukf", log, landmarks=log.landmarks)
    return log, localize(log, ekf), localize(log, ukf), ekf, ukf


def test_heading_crosses_the_cut(runs):
    log = runs[0]
    th = log.ground_truth.theta.to_numpy()
    assert np.sum(np.abs(np.diff(th)) > math.pi) >= 1


def test_ukf_agrees_with_ekf_where_the_model_is_mildly_nonlinear(runs):
    """Small steps and few-cm uncertainty: the two approximations agree to second order."""
    _, a, b, _, _ = runs
    assert np.array_equal(a.t.to_numpy(), b.t.to_numpy())
    assert np.abs(a.x - b.x).max() < 2e-3 and np.abs(a.y - b.y).max() < 2e-3
    assert np.abs(angle_diff(a.theta.to_numpy(), b.theta.to_numpy())).max() < math.radians(0.2)
    assert np.abs(np.sqrt(a.cov_xx) - np.sqrt(b.cov_xx)).max() < 2e-3


def test_ukf_is_consistent_and_wraps_its_angles(runs):
    log, _, out, _, ukf = runs
    gt = log.ground_truth
    dth = angle_diff(out.theta.to_numpy(), np.interp(out.t, gt.t, np.unwrap(gt.theta)))
    assert np.abs(dth).max() < math.radians(5.0)  # no 2 pi glitch at the cut
    assert np.all((out.theta >= -math.pi) & (out.theta < math.pi))
    assert 1.5 < nees(associate(gt, out)).mean() < 4.5  # one run: a loose band around 3
    nis = ukf.nis_frame()
    lm = nis[(nis.stream == "landmark_obs") & nis.accepted].nis
    assert abs(lm.mean() - 2.0) < 4 * math.sqrt(4.0 / len(lm))


def test_circular_mean_of_sigma_points_across_the_cut():
    sig = np.zeros((3, 4))
    sig[:, 2] = [math.pi - 0.1, -math.pi + 0.1, math.pi]
    m = _state_mean(sig, np.full(3, 1 / 3))
    assert abs(angle_diff(m[2], math.pi)) < 1e-12  # a plain mean would give pi/3


def test_ukf_gates_a_wild_fix_and_keeps_P_symmetric():
    log = matched_log(np.random.default_rng(4), replace(CFG, duration_s=5.0, landmark_period_s=0))
    b = log.beacon.copy()
    b.loc[20, ["x", "y"]] = (3.0, -0.4)
    est = UKF(log.robot, log.meta)
    localize(Log(log.meta, {**log.streams, "beacon": b}), est)
    nis = est.nis_frame()
    assert not nis[np.isclose(nis.t, b.t[20])].accepted.any()
    assert np.array_equal(est.P, est.P.T)
    assert np.linalg.eigvalsh(est.P).min() > 0


@pytest.mark.parametrize("gyro", [True, False])
def test_predict_moves_every_sigma_point_as_filterpy_would(gyro):
    """The UKF's prediction with all sigma points moved at once equals filterpy's own
    ``predict``, which moves them one by one through :func:`unicycle_step`."""
    rng = np.random.default_rng(4)
    est = UKF()
    est.start(0.0, (0.3, -0.2, 3.1))  # a heading near the cut
    A = rng.normal(size=(4, 4)) * [0.05, 0.05, 0.2, 0.01]
    est._set_P(A @ A.T + 1e-6 * np.eye(4))
    ref = copy.deepcopy(est.kf)
    dt, dP, w, q_th = 0.1, 0.05, 0.4, 1e-5
    est._predict(dt, dP, w, gyro, q_th)
    x_new, _, g = unicycle_step(ref.x, dt, dP, w, gyro)
    ref.Q = process_noise(est.params, ref.x, x_new, dt, dP, q_th, g)
    ref.predict(dt=dt, fx=lambda s, _dt: unicycle_step(s, dt, dP, w, gyro)[0])
    assert np.abs(est.kf.x - ref.x).max() < 1e-12
    assert np.abs(est.kf.P - 0.5 * (ref.P + ref.P.T)).max() < 1e-12
