"""One EKF, configured: state blocks switched on by name or settings, presets of it, and
the UKF reading the EKF's noise and guards."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from indoorloc.experiments.consistent_filter import MatchedConfig, matched_log
from indoorloc.fusion import localize, make
from indoorloc.fusion.ekf import (
    EKF,
    SCALE_EKF_PARAMS,
    BeaconErrorParams,
    EKFParams,
    GyroScaleParams,
    OdometryScaleParams,
    ScaleEKF,
)
from indoorloc.fusion.ukf import UKF
from indoorloc.logs import Message

CFG = MatchedConfig(duration_s=20.0, stop_every_s=10.0, stop_s=3.0, landmark_period_s=0.5)


@pytest.fixture(scope="module")
def log():
    return matched_log(np.random.default_rng(5), CFG)


def test_a_preset_is_the_filter_configured_by_hand(log):
    by_name = localize(log, make("ekf_scale", log))
    by_hand = EKF(log.robot, log.meta, SCALE_EKF_PARAMS, log.landmarks, blocks=("odometry_scales",))
    assert np.array_equal(by_name.to_numpy(), localize(log, by_hand).to_numpy())
    assert make("ekf_scale", log).name == "ekf_scale"


def test_blocks_sit_in_one_order_whatever_order_they_are_given(log):
    lm = log.landmarks
    a = EKF(
        log.robot, log.meta, None, lm, blocks=("beacon_error", GyroScaleParams(), "odometry_scales")
    )
    b = EKF(
        log.robot,
        log.meta,
        None,
        lm,
        blocks=(OdometryScaleParams(), "gyro_scale", BeaconErrorParams()),
    )
    assert [k.name for k in a.blocks] == ["gyro_scale", "odometry_scales", "beacon_error"]
    assert [k.index for k in a.blocks] == [4, 5, 8] and a.n_state == 14
    assert np.array_equal(localize(log, a).to_numpy(), localize(log, b).to_numpy())


def test_every_block_together_tracks_and_keeps_P_symmetric_positive(log):
    est = EKF(log.robot, log.meta, landmarks=log.landmarks,
              blocks=("gyro_scale", "odometry_scales", "beacon_error"))  # fmt: skip
    out = localize(log, est)
    gt = log.ground_truth
    err = np.hypot(out.x - np.interp(out.t, gt.t, gt.x), out.y - np.interp(out.t, gt.t, gt.y))
    assert err.max() < 0.15
    assert np.allclose(est.P, est.P.T, atol=0.0) and np.linalg.eigvalsh(est.P).min() > 0
    kv, kw = est.odometry_scales
    assert abs(kv - 1.0) < 0.05 and abs(kw - 1.0) < 0.1  # the matched log's odometry is true


@pytest.mark.parametrize(
    "blocks",
    [
        ("odometry_scales",),
        ("gyro_scale", "odometry_scales", "beacon_error"),
        ("odometry_scales", "beacon_error", "beacon_geometry"),  # the Northstar default
    ],
)
def test_the_array_path_equals_filterpy_with_blocks(log, blocks):
    """State blocks on the fast array path and through filterpy (``dense=True``): the same
    equations (floats written into F and Q there, :func:`unicycle_step` and
    :func:`process_noise` here), so the same estimates to 1e-9, with fix thinning, a
    fix latency and the shared-error weighting on too."""
    p = replace(EKFParams(), min_fix_travel_m=0.02, beacon_latency_s=0.05, fix_var_factor=2.0)
    fast = EKF(log.robot, log.meta, p, log.landmarks, blocks=blocks)
    ref = EKF(log.robot, log.meta, p, log.landmarks, blocks=blocks, dense=True)
    assert not fast.filterpy and ref.filterpy
    a, b = localize(log, fast), localize(log, ref)
    assert len(a) == len(b) > 1000
    assert np.abs(a.to_numpy() - b.to_numpy()).max() < 1e-9
    assert np.abs(fast.P - ref.P).max() < 1e-12 and np.abs(fast.kf.x - ref.kf.x).max() < 1e-9
    nis = [np.array([r[2] for r in e.nis_log]) for e in (fast, ref)]
    assert len(nis[0]) == len(nis[1]) > 50 and np.abs(nis[0] - nis[1]).max() < 1e-6
    assert fast.fixes_skipped == ref.fixes_skipped > 0


def test_an_unknown_block_is_named():
    with pytest.raises(ValueError, match=r"no state block 'odometry_scale'.*odometry_scales"):
        EKF(blocks=("odometry_scale",))
    with pytest.raises(ValueError, match=r"'gyro_scale' given twice"):
        EKF(blocks=("gyro_scale", GyroScaleParams()))


def test_old_names_build_the_presets(log):
    est = ScaleEKF(log.robot, log.meta, odometry_scale=OdometryScaleParams(std=0.05))
    assert est.dense and est.blocks[0].params.std == 0.05 and est.params == SCALE_EKF_PARAMS


def test_ukf_honours_fix_var_factor_like_the_ekf(log):
    """Every fix told four times its variance: the UKF's covariance follows the EKF's."""
    p4 = replace(EKFParams(), fix_var_factor=4.0)
    ekf4 = EKF(log.robot, log.meta, p4, log.landmarks)
    ukf4 = UKF(log.robot, log.meta, p4, log.landmarks)
    ukf1 = UKF(log.robot, log.meta, EKFParams(), log.landmarks)
    sd = {k: np.sqrt(localize(log, e).cov_xx.to_numpy()[-100:]).mean()
          for k, e in (("ekf4", ekf4), ("ukf4", ukf4), ("ukf1", ukf1))}  # fmt: skip
    assert sd["ukf4"] == pytest.approx(sd["ekf4"], rel=0.05)
    assert sd["ukf4"] > 1.25 * sd["ukf1"]  # sqrt(4) = 2 were the fixes alone to set it


@pytest.mark.parametrize("cls", [EKF, UKF])
def test_a_sensor_on_its_landmark_is_not_an_update(cls):
    """Range zero: the bearing is undefined; both filters skip the sighting."""
    est = cls(landmarks={7: (1.0, 2.0)})
    est.start(0.0, (1.0, 2.0, 0.3))
    used = est.process(
        Message(0.0, "landmark_obs", {"landmark_id": 7, "range": 0.0, "bearing": 0.0})
    )
    assert used is False and not est.nis_log
    assert math.isfinite(est.P.sum())
