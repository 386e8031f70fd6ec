"""The recommended estimator on the public real logs, with nothing per log beyond meta.toml.

Skipped where the logs cannot be had (set INDOORLOC_DATA_DIR). The estimator calibrates
itself from each log (MRCLAM's command delay and scales, ENMT482's camera mount) and
chooses its state blocks from the streams; the scores are taken as ``indoorloc report``
takes them (scored rows outside the reference's flagged jumps, at the point it tracks).
"""

from __future__ import annotations

import pytest

from indoorloc import datasets, fusion
from indoorloc.report import recommended_verdict


def _log(name):
    if not datasets.available(name):
        pytest.skip(f"{name} not available (set INDOORLOC_DATA_DIR)")
    return datasets.load_log(name)


def test_mrclam_meets_the_target_with_the_default():
    v = recommended_verdict(_log("mrclam-ds4-robot3"))
    assert v["variant"] == "ekf_scale+landmark_yaw"
    assert v["calibration"]["commands"]["pairs"] > 1000
    assert v["ate_rmse_m"] <= 0.07  # measured 0.0676
    assert 2.0 <= v["nees_mean"] <= 4.5  # measured 3.14
    assert not v["divergence_spans_s"]


def test_enmt482_meets_the_target_with_the_default():
    v = recommended_verdict(_log("enmt482"))
    assert "fix_thinning" in v["blocks"] and "mount" in v["calibration"]
    assert v["ate_rmse_m"] <= 0.10  # measured 0.098
    assert v["nees_mean"] <= 6.0  # measured 5.3
    assert fusion.DEFAULT_METHOD == v["method"]
