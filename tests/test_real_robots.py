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


def test_mrclam_best_filter_meets_the_target_and_is_consistent():
    result = analyse(_log("mrclam-ds4-robot3"), methods=["odometry", "ekf_scale"])
    # the calibration found a delay and an overstated turn rate from the sightings alone
    assert 0.1 <= result.calibration["delay_s"] <= 0.3
    assert result.calibration["omega_scale"] < 0.95
    s = result.scores.astype(float)
    assert s.loc["odometry", "ate_rmse_m"] > 3.0  # dead reckoning on commands drifts by metres
    assert s.loc["ekf_scale", "ate_rmse_m"] <= 0.08  # issue 10's target
    # a consistent filter averages 3; its run-to-run spread on one log is wide (correlated
    # errors), so accept 1.5-6: overconfidence by a factor 2 fails
    assert 1.5 <= s.loc["ekf_scale", "nees_mean"] <= 6.0


def test_enmt482_scores_leave_out_the_reference_jumps():
    result = analyse(_log("enmt482"), methods=["ekf"])
    s = result.scores.astype(float)
    # the spans around the SLAM reference's jumps hold most of the raw error
    assert 0.6 < result.scored_fraction < 0.9
    assert s.loc["ekf", "ate_rmse_m"] < 0.2 * s.loc["ekf", "ate_all_rows_m"]
    assert s.loc["ekf", "ate_rmse_m"] < 0.15
