"""The "Real robots" targets on the public logs (skipped where the logs cannot be had).

One configuration for every log (:data:`~indoorloc.fusion.ekf.SCALE_EKF_PARAMS`, the
command calibration estimated from each log itself); ATE against the log's reference and
the NEES, so that an accurate but overconfident filter fails.
"""

from __future__ import annotations

import pytest

from indoorloc import datasets
from indoorloc.report import analyse


def _log(name):
    if not datasets.available(name):
        pytest.skip(f"{name} not available (set INDOORLOC_DATA_DIR)")
    return datasets.load_log(name)


def test_mrclam_meets_the_target_online_and_is_consistent():
    result = analyse(_log("mrclam-ds4-robot3"), methods=["odometry", "ekf_scale"])
    # the calibration found a delay and an overstated turn rate from the sightings alone
    assert 0.1 <= result.calibration["delay_s"] <= 0.3
    assert result.calibration["omega_scale"] < 0.95
    s = result.scores.astype(float)
    assert s.loc["odometry", "ate_rmse_m"] > 3.0  # dead reckoning on commands drifts by metres
    for name in ("ekf_scale", "ekf_scale+rts"):
        assert s.loc[name, "ate_rmse_m"] <= 0.08  # issue 10's target
        # a consistent filter averages 3; one log's errors are correlated in time, so
        # accept 1.5-6: overconfidence by a factor 2 fails
        assert 1.5 <= s.loc[name, "nees_mean"] <= 6.0
    assert s.loc["ekf_scale+rts", "ate_rmse_m"] < s.loc["ekf_scale", "ate_rmse_m"]


def test_enmt482_meets_the_target_outside_the_reference_jumps():
    result = analyse(_log("enmt482"), methods=["ekf", "ekf_scale"])
    s = result.scores.astype(float)
    # the spans around the SLAM reference's jumps hold most of the raw error
    assert 0.6 < result.scored_fraction < 0.9
    assert s.loc["ekf", "ate_rmse_m"] < 0.2 * s.loc["ekf", "ate_all_rows_m"]
    assert s.loc["ekf_scale", "ate_rmse_m"] < 0.13  # online: one minute without a marker
    assert s.loc["ekf_scale+rts", "ate_rmse_m"] <= 0.10  # issue 10's target, offline
