"""Fiducial sightings as point landmarks (:func:`indoorloc.fusion.marker_map.point_landmarks`)
against full-pose fixes, on synthetic logs whose markers' orientations err by known amounts."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from synthetic import marker_scene

from indoorloc.evaluation import associate
from indoorloc.fusion import localize, make
from indoorloc.fusion.marker_map import (
    marker_table,
    point_landmarks,
    point_noise,
    point_noise_params,
)
from indoorloc.geometry import compose, inverse
from indoorloc.logs import Log

DT_S = 0.1
SIGMA_XY_M = 0.02
"""Stated position std of each mapped marker, per axis (isotropic)."""
SIGMA_TH_RAD = math.radians(3.0)
"""Stated heading std of each mapped marker; the draws below err by that much."""
NOISE_M = 0.01
"""White noise of a sighting's position in the camera frame, per axis."""


def fiducial_log(seed: int, heading_error_rad: float = SIGMA_TH_RAD, duration_s=120.0) -> Log:
    """A robot circling among 8 markers whose mapped positions are exact and whose mapped
    headings err by ``heading_error_rad`` times a standard normal draw each.

    Odometry is exact but for a little white noise; the camera (on the axle, 0.5-4 m,
    +-35 deg) sees every marker in view every 0.3 s and reports its pose in the camera
    frame (position noise ``NOISE_M``, orientation exact: the map's heading error is
    the only orientation error). ``beacon.csv`` holds the full-pose fixes
    ``mapped marker (+) inverse(sighting)``, as the ENMT482 importer writes them.
    """
    rng = np.random.default_rng(seed)
    scene = marker_scene(duration_s, DT_S)
    t, base, markers, dp, dth = scene.t, scene.track, scene.markers, scene.travel_m, scene.turn_rad
    odometry = pd.DataFrame(
        {
            "t": t[1:],
            "v": (dp + rng.normal(0.0, 0.005 * np.sqrt(dp))) / DT_S,
            "omega": (dth + rng.normal(0.0, 0.01 * np.sqrt(dp))) / DT_S,
        }
    )
    mapped = markers.copy()
    mapped[:, 2] += heading_error_rad * rng.standard_normal(8)
    cov = np.diag([SIGMA_XY_M**2, SIGMA_XY_M**2, SIGMA_TH_RAD**2])
    rows = []
    for i in range(0, len(t), 3):
        for j, rel, r in scene.visible(i):
            rel[:2] += rng.normal(0.0, NOISE_M, 2)
            fix = compose(mapped[j], inverse(rel))
            lever = (SIGMA_TH_RAD * r) ** 2  # the marker's heading std swung by the range
            var_xy = SIGMA_XY_M**2 + lever
            rows.append((t[i], *fix, var_xy, var_xy, SIGMA_TH_RAD**2, j, r, *rel))
    columns = ["t", "x", "y", "theta", "var_x", "var_y", "var_theta", "beacon_id", "range"]
    beacon = pd.DataFrame(rows, columns=[*columns, "rel_x", "rel_y", "rel_theta"])
    zero = {"x_m": 0.0, "y_m": 0.0, "theta_rad": 0.0}
    table = marker_table(range(8), mapped, np.repeat(cov[None], 8, axis=0))
    meta = {"format_version": 1, "sensors": {"beacon": {"mount": zero, "markers": table}}}
    truth = pd.DataFrame({"t": t, "x": base[:, 0], "y": base[:, 1], "theta": base[:, 2]})
    return Log(meta, {"odometry": odometry, "beacon": beacon, "ground_truth": truth})


def _truth_at(log: Log, t_s: np.ndarray) -> np.ndarray:
    gt = log.ground_truth
    k = np.searchsorted(gt["t"].to_numpy(), t_s - 1e-9)
    return gt[["x", "y", "theta"]].to_numpy()[k]


def test_a_marker_heading_error_moves_the_pose_fix_by_the_range_and_not_the_point():
    """Mapped headings off by 0.1 rad, sightings without noise: each full-pose fix lies
    ``range * |heading error|`` from the camera (the chord of that turn about the
    marker), while the point sighting's range and bearing are those of the true pose."""
    log = fiducial_log(0, heading_error_rad=0.1)
    b = log.beacon
    noisy = point_landmarks(log)
    # the test's sightings carry position noise: compare the noiseless geometry instead
    pose = _truth_at(log, b["t"].to_numpy())
    err = np.hypot(b["x"] - pose[:, 0], b["y"] - pose[:, 1]).to_numpy()
    mapped = np.array([[v["theta_rad"] for v in log.meta["sensors"]["beacon"]["markers"]
                        .values()]])[0]  # fmt: skip
    ang = np.linspace(0.0, 2 * np.pi, 8, endpoint=False) + np.pi
    d = np.abs(mapped - ang)[b["beacon_id"].to_numpy()]
    chord = 2.0 * b["range"].to_numpy() * np.sin(d / 2.0)
    # the sighting's own 1 cm noise, turned and composed, is all that separates them
    assert np.abs(err - chord).max() < 5 * NOISE_M
    assert np.median(err) > 0.1  # ~2.5 m x ~0.1 rad
    obs = noisy.landmark_obs
    lm = noisy.landmarks.set_index("landmark_id").loc[obs["landmark_id"], ["x", "y"]].to_numpy()
    dx, dy = lm[:, 0] - pose[:, 0], lm[:, 1] - pose[:, 1]
    r_true = np.hypot(dx, dy)
    b_true = np.arctan2(dy, dx) - pose[:, 2]
    assert np.abs(obs["range"] - r_true).max() < 5 * NOISE_M
    bearing_err = np.angle(np.exp(1j * (obs["bearing"].to_numpy() - b_true)))
    assert np.abs(bearing_err * r_true).max() < 5 * NOISE_M
    # no beacon stream is left to count a sighting twice; the camera keeps its mount
    assert "beacon" not in noisy.streams and "camera" in noisy.meta["sensors"]


@pytest.mark.parametrize("seed", range(3))
def test_the_filter_on_point_landmarks_is_not_dragged_by_the_marker_headings(seed):
    """Mapped headings that err by 3 deg (the map states as much): ``ekf_scale`` on the
    full-pose fixes follows each marker's swung fixes (each some 13 cm off at 2.5 m;
    ATE 28-41 mm over seeds 0-2, the filter averaging over markers); on the point
    sightings, with the noise the map's position covariance implies, it keeps to the
    sightings' 1 cm noise (ATE 4-5 mm). Bounds at three times the measured figure and
    twice the measured ratio."""
    log = fiducial_log(seed)
    pose_fix = associate(log.ground_truth, localize(log, "ekf_scale"))
    pts = point_landmarks(log)
    est = make("ekf_scale", pts, params=point_noise_params(log))
    point = associate(pts.ground_truth, localize(pts, est))
    ate_pose = float(np.sqrt(np.mean(pose_fix.position_error_m[pose_fix.t_s > 10] ** 2)))
    ate_point = float(np.sqrt(np.mean(point.position_error_m[point.t_s > 10] ** 2)))
    assert ate_point < 0.015
    assert ate_point < 0.3 * ate_pose


def test_point_noise_projects_the_map_position_covariance_on_the_line_of_sight():
    """Isotropic: range std is the map's, bearing std the map's over the range. Stretched
    along x for a marker seen straight along +x: the range takes the x std, the bearing
    the y std over the range."""
    log = fiducial_log(0, heading_error_rad=0.0)
    s = point_noise(log)
    assert np.allclose(s["std_range_m"], SIGMA_XY_M, rtol=1e-12)
    assert np.allclose(s["std_bearing_rad"] * s["range"], SIGMA_XY_M, rtol=1e-12)
    cov = np.diag([0.05**2, 0.01**2, 0.01])
    meta = {"sensors": {"beacon": {"markers": marker_table([4], [(3.0, 0.0, math.pi)], [cov])}}}
    b = pd.DataFrame({"t": [0.0], "x": [1.0], "y": [0.0], "theta": [0.0], "beacon_id": [4],
                      "rel_x": [2.0], "rel_y": [0.0], "rel_theta": [math.pi]})  # fmt: skip
    one = point_noise(Log(meta, {"beacon": b}))
    assert one["std_range_m"].iloc[0] == pytest.approx(0.05, rel=1e-12)
    assert one["std_bearing_rad"].iloc[0] == pytest.approx(0.01 / 2.0, rel=1e-12)
    p = point_noise_params(log)
    assert p.landmark_range_std_m == pytest.approx(SIGMA_XY_M) and p.landmark_range_rel == 0.0


def test_point_landmarks_refuse_sightings_without_a_marker_position():
    log = fiducial_log(0)
    with pytest.raises(ValueError, match="rel_x"):
        point_landmarks(Log(log.meta, {**log.streams, "beacon": log.beacon.drop(columns="rel_x")}))
    b = log.beacon.copy()
    b.loc[0, "beacon_id"] = 99
    with pytest.raises(ValueError, match=r"markers: no marker \[99\]"):
        point_landmarks(Log(log.meta, {**log.streams, "beacon": b}))
