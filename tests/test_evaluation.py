"""Evaluation metrics against values worked out by hand."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from indoorloc.evaluation import (
    associate,
    error_by_distance,
    error_pct_at_stops,
    evaluate,
    json_safe,
    nees,
    rpe,
)
from indoorloc.fusion.base import COV_COLUMNS
from indoorloc.geometry import compose


def line_truth(n=101, dt=0.1, speed=0.1):
    t = np.arange(n) * dt
    return pd.DataFrame({"t": t, "x": speed * t, "y": 0.0, "theta": 0.0})


def est_frame(t, x, y, theta, cov=None):
    f = pd.DataFrame({"t": t, "x": x, "y": y, "theta": theta})
    if cov is not None:
        for c, v in zip(COV_COLUMNS, cov, strict=True):
            f[c] = v
    return f


def test_metrics_by_hand():
    gt = line_truth()  # 1 m along x in 10 s
    # errors 0, 0.06, 0.05 (a 3-4-5 triangle) and 0.1 m at 0, 3, 5, 10 s
    est = est_frame(
        [0.0, 3.0, 5.0, 10.0],
        [0.0, 0.3 + 0.06, 0.5 + 0.03, 1.0],
        [0.0, 0.0, 0.04, 0.1],
        [0.0, 0.0, 0.0, math.radians(2.0)],
    )
    r = evaluate(gt, est)
    err = np.array([0.0, 0.06, 0.05, 0.1])
    assert r["ate_rmse_m"] == pytest.approx(math.sqrt(np.mean(err**2)), rel=1e-12)
    assert r["final_error_m"] == pytest.approx(0.1, rel=1e-12)
    assert r["max_error_m"] == pytest.approx(0.1, rel=1e-12)
    assert r["distance_m"] == pytest.approx(1.0, rel=1e-12)
    # Eq. 27: 0.1 m after 1 m = 10 %; mean over rows past 0.25 m: 20 %, 10 %, 10 %
    assert r["error_pct_of_distance"]["final"] == pytest.approx(10.0, rel=1e-12)
    assert r["error_pct_of_distance"]["mean"] == pytest.approx((20 + 10 + 10) / 3, rel=1e-12)
    assert r["heading_rmse_deg"] == pytest.approx(math.sqrt(4.0 / 4), rel=1e-12)
    assert math.isnan(r["nees_mean"])
    assert set(r) == {
        "ate_rmse_m",
        "final_error_m",
        "max_error_m",
        "distance_m",
        "error_pct_of_distance",
        "heading_rmse_deg",
        "nees_mean",
    }


def test_truth_is_interpolated_at_the_estimate_times_and_across_the_heading_wrap():
    gt = pd.DataFrame(
        {
            "t": [0.0, 1.0, 2.0],
            "x": [0.0, 1.0, 3.0],
            "y": [0.0, 0.0, 0.0],
            "theta": [3.0, -3.0, -2.0],
        }
    )
    a = associate(gt, est_frame([0.5, 1.5, 2.5], [0.5, 2.0, 0.0], [0.0] * 3, [math.pi] * 3))
    # the 2.5 s row lies outside the truth and is dropped
    np.testing.assert_allclose(a.t_s, [0.5, 1.5])
    np.testing.assert_allclose(a.truth[:, 0], [0.5, 2.0])
    # halfway from 3.0 to -3.0 the short way round is pi, not 0
    assert abs(abs(a.truth[0, 2]) - math.pi) < 1e-12
    np.testing.assert_allclose(a.distance_m, [0.0, 1.5])


def test_no_overlap_and_bad_columns_are_clear_errors():
    gt = line_truth()
    with pytest.raises(ValueError, match="do not overlap"):
        associate(gt, est_frame([20.0], [0.0], [0.0], [0.0]))
    with pytest.raises(ValueError, match=r"estimate: missing column.*theta"):
        associate(gt, pd.DataFrame({"t": [0.0], "x": [0.0], "y": [0.0]}))
    with pytest.raises(ValueError, match="estimate: line 3: t goes backwards"):
        associate(gt, est_frame([1.0, 0.5], [0, 0], [0, 0], [0, 0]))
    with pytest.raises(ValueError, match="estimate: line 2: non-finite"):
        associate(gt, est_frame([1.0], [math.nan], [0], [0]))


def test_nees_is_the_normalised_squared_error():
    gt = line_truth()
    sx, sy, st_ = 0.02, 0.05, 0.1
    cov = [sx**2, 0.0, 0.0, sy**2, 0.0, st_**2]
    est = est_frame([1.0, 2.0], [0.1 + 0.02, 0.2], [0.0, 0.1], [0.0, -0.05], cov)
    # (0.02/0.02)^2 = 1; (0.1/0.05)^2 + (0.05/0.1)^2 = 4.25
    np.testing.assert_allclose(nees(associate(gt, est)), [1.0, 4.25], rtol=1e-12)
    assert evaluate(gt, est)["nees_mean"] == pytest.approx((1 + 4.25) / 2, rel=1e-12)


def test_nees_with_correlated_covariance_matches_the_inverse():
    gt = line_truth()
    P = np.array([[0.01, 0.004, 0.001], [0.004, 0.02, -0.002], [0.001, -0.002, 0.005]])
    e = np.array([0.05, -0.03, 0.02])
    est = est_frame([3.0], [0.3 + e[0]], [e[1]], [e[2]], P[np.triu_indices(3)])
    assert nees(associate(gt, est))[0] == pytest.approx(e @ np.linalg.inv(P) @ e, rel=1e-10)


@settings(max_examples=30, deadline=None)
@given(st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(-3.1, 3.1)))
def test_rpe_ignores_a_rigid_offset_of_the_whole_trajectory(offset):
    t = np.linspace(0, 10, 51)
    gt = pd.DataFrame({"t": t, "x": np.cos(t / 3), "y": np.sin(t / 2), "theta": t / 4})
    moved = compose(np.asarray(offset), gt[["x", "y", "theta"]].to_numpy())
    est = est_frame(t, moved[:, 0], moved[:, 1], moved[:, 2])
    r = rpe(associate(gt, est), delta_s=1.0)
    assert r["trans_rmse_m"] < 1e-9 and r["rot_rmse_rad"] < 1e-9
    assert r["pairs"] == 46


def test_rpe_of_a_scale_error_is_the_scale_times_the_step():
    gt = line_truth()
    est = est_frame(gt.t, 1.1 * gt.x, gt.y, gt.theta)
    r = rpe(associate(gt, est), delta_s=2.0)
    assert r["trans_rmse_m"] == pytest.approx(0.1 * 0.2, rel=1e-9)


def test_error_pct_at_the_end_of_each_stop():
    # drive 0.5 m, stop 10 s, drive 0.5 m, stop 10 s; the estimate is 2 cm behind at stops
    t = np.arange(0, 30.01, 0.1)
    x = np.interp(t, [0, 5, 15, 20, 30], [0, 0.5, 0.5, 1.0, 1.0])
    gt = pd.DataFrame({"t": t, "x": x, "y": 0.0, "theta": 0.0})
    est = est_frame(t, x - 0.02, 0.0, 0.0)
    stops = error_pct_at_stops(gt, est)
    np.testing.assert_allclose(stops.distance_m, [0.5, 1.0], atol=1e-9)
    np.testing.assert_allclose(stops.error_pct, [4.0, 2.0], rtol=1e-9)


def test_json_safe_replaces_nan_by_none():
    assert json_safe({"a": math.nan, "b": {"c": [1.0, math.inf]}, "d": 2}) == {
        "a": None,
        "b": {"c": [1.0, None]},
        "d": 2,
    }


def test_error_by_distance_bins_by_the_true_distance_from_the_origin():
    gt = line_truth()  # x from 0 to 1 m
    est = est_frame(gt.t, gt.x + np.where(gt.x < 0.5, 0.01, 0.1), gt.y, gt.theta)
    table = error_by_distance(associate(gt, est), [0.0, 0.5, 1.01, 2.0])
    np.testing.assert_allclose(table.distance_m, [0.25, 0.755])  # the empty bin is left out
    np.testing.assert_allclose(table.position_median_m, [0.01, 0.1], rtol=1e-9)
    assert table.n.tolist() == [50, 51]
