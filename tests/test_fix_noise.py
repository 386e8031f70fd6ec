"""The fix-noise studies (``indoorloc.fix_noise``) and the log score they choose by."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from synthetic import SyntheticRun, make_log, truth

from indoorloc.evaluation import Association, block_bootstrap_mean, log_score
from indoorloc.fix_noise import fix_settings_held_out, fix_variogram
from indoorloc.logs import Log

SIGMA_M = 0.05
STOP = (0.0, 0.0, 5.0)  # a 5 s stop between the moves


def _gaussian_association(cov: np.ndarray, scale: float, n: int, seed: int) -> Association:
    rng = np.random.default_rng(seed)
    e = rng.multivariate_normal(np.zeros(3), cov, size=n)
    truth_ = np.zeros((n, 3))
    return Association(
        np.arange(n, dtype=float),
        e,
        truth_,
        np.broadcast_to(scale * cov, (n, 3, 3)).copy(),
        np.zeros(n),
    )


def test_log_score_is_lowest_for_the_true_covariance_and_matches_its_expectation():
    cov = np.array([[0.04, 0.01, 0.0], [0.01, 0.02, 0.001], [0.0, 0.001, 0.003]])
    means = {s: log_score(_gaussian_association(cov, s, 20000, 1)).mean() for s in (0.25, 1, 4)}
    assert means[1] < means[0.25] and means[1] < means[4]
    expected = 0.5 * (3 + np.linalg.slogdet(2 * np.pi * cov)[1])
    assert means[1] == pytest.approx(expected, abs=0.03)


def _marker_log(seed: int = 0) -> Log:
    """Fixes of one marker with independent errors while moving; standing, every fix
    repeats the first one of the stop (one error, read again and again)."""
    run = SyntheticRun(segments=((0.2, 0.0, 10.0), STOP, (0.2, 0.3, 10.0)), beacon_noise_m=SIGMA_M)
    log = make_log(run, seed)
    t, _, v, w = truth(run)
    fixes = log.beacon.copy()
    stopped = np.flatnonzero(np.isin(fixes["t"], t[1:][(v == 0) & (w == 0)]))
    fixes.loc[stopped, ["x", "y", "theta"]] = fixes.loc[stopped[0], ["x", "y", "theta"]].values
    fixes["var_x"] = fixes["var_y"] = SIGMA_M**2
    fixes["var_theta"] = 0.01
    fixes["beacon_id"] = 7
    streams = dict(log.streams)
    streams["beacon"] = fixes
    streams["odometry"] = pd.DataFrame({"t": t[1:], "v": v, "omega": w})
    return Log(log.meta, streams)


def test_fix_variogram_tells_a_standing_robots_copies_from_independent_fixes():
    table = fix_variogram(_marker_log(), mount=(0.0, 0.0, 0.0))
    standing = table.loc["0-0.01"]
    assert standing["pairs"] > 100
    assert standing["x_m"] < 1e-6 and standing["y_m"] < 1e-6
    moving = table.loc["0.1-0.25"]
    assert moving["pairs"] > 100
    assert min(moving["x_m"], moving["y_m"]) > SIGMA_M
    assert standing["stated_m"] == pytest.approx(SIGMA_M)


def test_fix_variogram_of_independent_fixes_counts_a_turn_on_the_spot_as_travel():
    """Fixes with independent errors differ by sqrt(2) sigma at every travel, and the
    turn on the spot (8 mm of wheel travel per step) moves the view like a drive."""
    run = SyntheticRun(segments=((0.2, 0.0, 20.0), (0.0, 0.5, 10.0)), beacon_noise_m=SIGMA_M)
    log = make_log(run, 2)
    fixes = log.beacon.copy()
    fixes["var_x"] = fixes["var_y"] = SIGMA_M**2
    log = Log(log.meta, {**log.streams, "beacon": fixes})  # no beacon_id: one beacon
    table = fix_variogram(log, mount=(0.0, 0.0, 0.0))
    assert table.loc["0-0.01", "pairs"] >= 90  # the turn's successive fixes
    for travel in ("0-0.01", "0.1-0.25", "0.5-1"):
        for axis in ("x_m", "y_m"):
            assert table.loc[travel, axis] == pytest.approx(math.sqrt(2) * SIGMA_M, rel=0.25)


def test_fix_variogram_needs_fixes():
    log = _marker_log()
    streams = {k: v for k, v in log.streams.items() if k != "beacon"}
    with pytest.raises(ValueError, match="beacon"):
        fix_variogram(Log(log.meta, streams))


def _understated_log() -> Log:
    """Fixes that err four times as far as their stated std, odometry that drifts."""
    run = SyntheticRun(
        segments=((0.2, 0.0, 30.0), (0.2, 0.2, 30.0)), beacon_every=5, beacon_noise_m=SIGMA_M,
        beacon_noise_rad=0.05, gyro_noise_rad_s=0.01, true_wheelbase_m=0.34,
    )  # fmt: skip
    log = make_log(run, 3)
    fixes = log.beacon.copy()
    fixes["var_x"] = fixes["var_y"] = (SIGMA_M / 4) ** 2
    fixes["var_theta"] = (0.05 / 4) ** 2
    return Log(log.meta, {**log.streams, "beacon": fixes})


def test_held_out_fix_settings_find_fixes_four_times_noisier_than_stated():
    """Fixes that err four times as far as their stated std: on either half, the log
    score picks the variance factor 16 over 1 (the stated noise) and 256."""
    log = _understated_log()
    grid = {"fix_var_factor": (1.0, 16.0, 256.0), "min_fix_travel_m": (0.0,)}
    scores, held = fix_settings_held_out(log, method="ekf", grid=grid)
    assert len(scores) == 2 * 3
    assert list(held.index) == ["first", "second", "both"]
    assert (held.loc[["first", "second"], "fix_var_factor"] == 16.0).all()
    # each half is scored with the pick of the other: its row of the grid table
    for half in ("first", "second"):
        row = scores[(scores["half"] == half) & (scores["fix_var_factor"] == 16.0)].iloc[0]
        assert held.loc[half, "log_score"] == pytest.approx(row["log_score"])
        assert held.loc[half, "nees_mean"] < held.loc[half, "base_nees_mean"]
    n = held.loc[["first", "second"], "rows"].to_numpy(dtype=float)
    assert held.loc["both", "rows"] == n.sum()
    pooled = np.sqrt(np.sum(n * held.loc[["first", "second"], "ate_rmse_m"] ** 2) / n.sum())
    assert held.loc["both", "ate_rmse_m"] == pytest.approx(pooled)


def test_block_bootstrap_of_independent_rows_matches_the_standard_error():
    n = 20000
    values = np.random.default_rng(0).standard_normal(n)
    low, high = block_bootstrap_mean(values, np.arange(n) * 0.1)
    assert low < 0.0 < high
    assert (high - low) / 2 == pytest.approx(1.96 / math.sqrt(n), rel=0.3)


def test_block_bootstrap_widens_for_errors_that_persist():
    """Rows that repeat one draw for 10 s: the mean is known only as well as the 200
    draws allow, not the 20000 rows."""
    draws = np.random.default_rng(1).standard_normal(200)
    values = np.repeat(draws, 100)
    low, high = block_bootstrap_mean(values, np.arange(len(values)) * 0.1)
    assert low < draws.mean() < high
    assert (high - low) / 2 == pytest.approx(1.96 / math.sqrt(200), rel=0.35)


def test_held_out_fix_settings_for_the_smoother():
    """Offline the RTS smoother is scored instead: a different estimate, and for fixes
    four times noisier than stated the picks again beat the stated noise held out."""
    log = _understated_log()
    grid = {"fix_var_factor": (1.0, 16.0, 256.0), "min_fix_travel_m": (0.0,)}
    online, _ = fix_settings_held_out(log, method="ekf_scale", grid=grid)
    offline, held = fix_settings_held_out(log, method="ekf_scale", grid=grid, smoothed=True)
    assert not np.allclose(online["ate_rmse_m"], offline["ate_rmse_m"])
    assert held.loc["both", "nees_mean"] < held.loc["both", "base_nees_mean"]
    assert (
        held.loc["both", "log_score"]
        < offline.loc[offline["fix_var_factor"] == 1.0, "log_score"].mean()
    )


def test_held_out_fix_settings_need_reference_rows_on_both_sides_of_the_split():
    log = _understated_log()
    with pytest.raises(ValueError, match="second half"):
        fix_settings_held_out(log, method="ekf", grid={"fix_var_factor": (1.0,)}, split_s=1e6)
