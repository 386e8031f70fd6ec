"""The "Real robots" targets on the public logs (skipped where the logs cannot be had).

One configuration for every log (:data:`~indoorloc.fusion.ekf.SCALE_EKF_PARAMS`, the
command calibration and the camera mount estimated from each log itself); ATE against the
log's reference and the NEES, so that an accurate but overconfident filter fails.
"""

from __future__ import annotations

import pytest

from indoorloc import datasets
from indoorloc.fix_noise import fix_settings_held_out, fix_variogram
from indoorloc.fusion.marker_map import point_options
from indoorloc.report import (
    analyse,
    error_by_fix_age,
    fix_error_correlation,
    fix_offset_from_reference,
    held_out,
    sighting_error,
)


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
    # online, with the mount from the log: 0.102 m measured; one minute without a marker
    assert s.loc["ekf_scale", "ate_rmse_m"] < 0.11
    assert s.loc["ekf_scale+rts", "ate_rmse_m"] <= 0.10  # issue 10's target, offline


def test_enmt482_fixes_from_a_standing_robot_repeat_one_error():
    log = _log("enmt482")
    table = fix_variogram(log)
    standing, moving = table.iloc[0], table.loc["0.1-0.25"]
    # measured: 2-4 mm standing against a stated 87 mm per fix; 2-3 cm once moving
    assert max(standing["x_m"], standing["y_m"]) < 0.1 * standing["stated_m"]
    assert min(moving["x_m"], moving["y_m"]) > 3 * max(standing["x_m"], standing["y_m"])


def test_enmt482_fix_settings_held_out_meet_the_target():
    _, held = fix_settings_held_out(_log("enmt482"))
    both = held.loc["both"]
    # issue 10's target online, each half scored with the settings its other half chose
    # (measured 0.0995 m; the stated settings give 0.102 m)
    assert both["ate_rmse_m"] <= 0.10
    # measured NEES 4.1 [2.9, 5.6]: the interval holds 3, the stated settings' does not
    assert both["nees_low"] <= 3.0 <= both["nees_high"]
    assert both["base_nees_low"] > 3.0
    assert both["nees_mean"] < both["base_nees_mean"]


def test_mrclam_fix_settings_held_out_confirm_the_default():
    _, held = fix_settings_held_out(_log("mrclam-ds4-robot3"))
    assert (held.loc[["first", "second"], "fix_var_factor"] == 4.0).all()
    assert held.loc["both", "nees_low"] <= 3.0 <= held.loc["both", "nees_high"]


def test_enmt482_camera_mount_from_the_log_itself_lowers_error_and_nees():
    log = _log("enmt482")
    with_mount = analyse(log, methods=["ekf_scale"], smoothed=())
    stated = analyse(log, methods=["ekf_scale"], smoothed=(), mount=None)
    m = with_mount.calibration["mount"]
    # the camera sits behind the axle (halves of the log: -12 and -15 cm), nearly straight
    assert -0.2 < m["x_m"] < -0.07 and abs(m["y_m"]) < 0.04 and abs(m["theta_rad"]) < 0.03
    assert abs(m["delay_s"]) <= 0.1  # the clocks agree to within an odometry interval
    # the fixes at a zero mount sit on the SLAM pose: it follows the camera's point
    off = fix_offset_from_reference(log)
    assert abs(off["forward_m"]) < 0.02 < abs(m["x_m"]) and abs(off["left_m"]) < 0.02
    a = with_mount.scores.loc["ekf_scale"].astype(float)
    b = stated.scores.loc["ekf_scale"].astype(float)
    assert a["ate_rmse_m"] < 0.9 * b["ate_rmse_m"]
    assert a["nees_mean"] < 0.8 * b["nees_mean"]


def test_enmt482_mount_held_out_on_the_other_half():
    table = held_out(_log("enmt482"))
    both = table[table["scored half"] == "both"].set_index("mount from")
    # calibrated on one half, scored on the other, both halves pooled
    assert both.loc["other half", "ate_rmse_m"] <= 0.10
    assert both.loc["other half", "ate_rmse_m"] < 0.85 * both.loc["stated", "ate_rmse_m"]
    assert both.loc["other half", "nees_mean"] < both.loc["stated", "nees_mean"]


def test_enmt482_fixes_do_not_share_a_constant_marker_map_error():
    """The marker map's covariance taken as a constant error of each marker
    (``ekf_marker``): the log's own innovations reject it (19 % of the fixes gated out
    at 99.9 %, against 0.6 % for ``ekf_scale``), and against the SLAM pose two sightings
    of one marker more than 3 s apart have errors that do not correlate."""
    log = _log("enmt482")
    result = analyse(log, methods=["ekf_scale", "ekf_marker"], smoothed=())
    gated = {}
    for name, f in result.filters.items():
        nis = f.nis_frame()
        gated[name] = 1.0 - nis.loc[nis["stream"] == "beacon", "accepted"].mean()
    assert gated["ekf_scale"] < 0.02 and gated["ekf_marker"] > 0.1
    s = result.scores.astype(float)
    assert s.loc["ekf_marker", "ate_rmse_m"] > s.loc["ekf_scale", "ate_rmse_m"]
    corr = fix_error_correlation(log)
    assert (corr.loc["0-0.3", ["corr_x", "corr_y", "corr_theta"]] > 0.4).all()
    later = corr.loc[["3-10", "10-30", "30-inf"], ["corr_x", "corr_y", "corr_theta"]]
    assert (later.to_numpy() < 0.1).all()


def test_enmt482_point_sightings_against_full_pose_fixes():
    """Each sighting as a point landmark (range and bearing; the marker's orientation
    unused), with the noise the map's position covariance states. That noise is the
    sightings' own spread about the SLAM pose (range: 6.0 cm stated, 6.1 measured);
    online the points score 0.095 m against the fixes' 0.102 and carry a better heading
    into the minute without a marker, but their NEES is higher (11.5 against 7.4), held
    out they do no better, and smoothed worse (0.101 against 0.074 m)."""
    log = _log("enmt482")
    err = sighting_error(log)
    stated, measured = err.loc["point: range (m)", ["stated_std", "robust_std"]]
    assert abs(stated / measured - 1.0) < 0.1
    opts = point_options(log)
    pose = analyse(log, methods=["ekf_scale"])
    pts = analyse(log, methods=["ekf_scale"], points=True, options=opts)
    a, b = pose.scores.astype(float), pts.scores.astype(float)
    assert b.loc["ekf_scale", "ate_rmse_m"] <= 0.10 < a.loc["ekf_scale", "ate_rmse_m"]
    assert b.loc["ekf_scale", "nees_mean"] > 1.3 * a.loc["ekf_scale", "nees_mean"]
    assert b.loc["ekf_scale+rts", "ate_rmse_m"] > 1.2 * a.loc["ekf_scale+rts", "ate_rmse_m"]
    gap_pose = error_by_fix_age(pose.log, pose.estimates["ekf_scale"]).iloc[-1]
    gap_pts = error_by_fix_age(pts.log, pts.estimates["ekf_scale"]).iloc[-1]
    assert gap_pts["heading_rms_deg"] < 0.5 * gap_pose["heading_rms_deg"]
    held = held_out(log, points=True, options=opts)
    both = held[held["scored half"] == "both"].set_index("mount from")
    assert both.loc["other half", "ate_rmse_m"] > 0.095  # the fixes' held-out figure
