"""Fiducial fixes from a marker map that errs (:mod:`indoorloc.fusion.marker_map`), on
synthetic logs whose map errors are known."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
from synthetic import marker_scene

from indoorloc.evaluation import associate, nees
from indoorloc.fusion import localize, make
from indoorloc.fusion.ekf import SCALE_EKF_PARAMS, EKFParams
from indoorloc.fusion.marker_map import MarkerErrorParams, marker_map, marker_table
from indoorloc.fusion.smoother import smooth
from indoorloc.geometry import compose, inverse
from indoorloc.logs import Log

DT_S = 0.1
WHITE = 0.1
"""Share of a sighting's stated variance that is new in every sighting."""
SIGMA = np.array([[0.04**2, 0.0005, 0.0], [0.0005, 0.03**2, 0.0], [0.0, 0.0, 0.02**2]])
"""Covariance of each marker's mapped pose (x, y, theta): a few cm, about a degree."""


def marker_log(seed: int, duration_s: float = 200.0, corr_time_s: float = math.inf) -> Log:
    """A robot circling among 8 markers whose mapped poses err by a draw from SIGMA.

    The odometry's travel and turn err as :class:`EKFParams` says (white, variance per
    metre and per radian): a consistent filter's NEES then averages 3. The camera (on the
    axle, 0.5-4 m, +-35 deg) reads one sighting of every marker in view every 0.3 s;
    each fix is ``mapped marker (+) inverse(true sighting)`` plus white noise of
    ``WHITE`` times the stated covariance. With a finite ``corr_time_s`` the map error
    is redrawn as a first-order Gauss-Markov process in time instead of held.
    """
    rng = np.random.default_rng(seed)
    p = EKFParams()
    scene = marker_scene(duration_s, DT_S)
    t, base, markers, dp, dth = scene.t, scene.track, scene.markers, scene.travel_m, scene.turn_rad
    # what the odometry reports: the true motion plus the filter's stated motion noise
    n_p = rng.normal(0.0, np.sqrt(p.travel_var_m2_per_m * dp))
    n_th = rng.normal(0.0, np.sqrt(p.wheel_heading_var_rad2_per_m * dp + 4e-3 * np.abs(dth)))
    odometry = pd.DataFrame({"t": t[1:], "v": (dp + n_p) / DT_S, "omega": (dth + n_th) / DT_S})
    L = np.linalg.cholesky(SIGMA)
    shared = math.sqrt(1.0 - WHITE)
    err = shared * rng.standard_normal((8, 3)) @ L.T
    drawn = err.copy()
    phi = math.exp(-3 * DT_S / corr_time_s)
    rows = []
    for i in range(0, len(t), 3):
        if i:
            err = phi * err + math.sqrt(1 - phi * phi) * shared * rng.standard_normal((8, 3)) @ L.T
        for j, rel, _ in scene.visible(i):
            m = markers[j]
            fix = compose(m + err[j], inverse(rel))
            Jm = np.array([[1, 0, m[1] - fix[1]], [0, 1, fix[0] - m[0]], [0, 0, 1.0]])
            total = Jm @ SIGMA @ Jm.T
            fix = fix + rng.multivariate_normal(np.zeros(3), WHITE * total)
            rows.append((t[i], *fix, *np.diag(total), j))
    beacon = pd.DataFrame(
        rows, columns=["t", "x", "y", "theta", "var_x", "var_y", "var_theta", "beacon_id"]
    )
    zero = {"x_m": 0.0, "y_m": 0.0, "theta_rad": 0.0}
    table = marker_table(range(8), markers, np.repeat(SIGMA[None], 8, axis=0))
    meta = {
        "format_version": 1,
        "sensors": {"beacon": {"mount": zero, "markers": table}},
        "synthetic": {"map_error": drawn.tolist()},  # at the start (the test's answer)
    }
    truth = pd.DataFrame({"t": t, "x": base[:, 0], "y": base[:, 1], "theta": base[:, 2]})
    return Log(meta, {"odometry": odometry, "beacon": beacon, "ground_truth": truth})


def mean_nees(log: Log, estimate: pd.DataFrame) -> float:
    a = associate(log.ground_truth, estimate)
    return float(np.mean(nees(a)[a.t_s > 20.0]))  # after the start-up transient


SEEDS = range(6)


@pytest.fixture(scope="module")
def logs():
    return [marker_log(seed) for seed in SEEDS]


def test_the_marker_table_round_trips_and_refuses_a_bad_covariance():
    table = marker_table([3], [(1.0, 2.0, 0.5)], [SIGMA])
    ((j, (xy, cov)),) = marker_map({"sensors": {"beacon": {"markers": table}}}).items()
    assert j == 3 and np.allclose(xy, (1.0, 2.0)) and np.allclose(cov, SIGMA, rtol=0, atol=0)
    bad = marker_table([3], [(1.0, 2.0, 0.5)], [-SIGMA])
    with pytest.raises(ValueError, match=r"markers\.3"):
        marker_map({"sensors": {"beacon": {"markers": bad}}})
    assert marker_map({}) == {}


def test_map_errors_as_states_give_a_consistent_nees_and_ignoring_them_does_not(logs):
    """Six runs, each ~1000 scored rows whose errors are correlated over tens of seconds:
    the mean over runs of each run's mean NEES. A consistent filter averages 3; its
    per-run means scatter (the map error is one draw per run), so the band is 2-4. The
    same fixes, each taken as independent with its stated variance (``ekf_scale`` with
    ``fix_var_factor`` 1), average a run of sightings of one marker into false certainty."""
    ours, ignored = [], []
    for log in logs:
        ours.append(mean_nees(log, localize(log, make("ekf_marker", log,
                    errors=MarkerErrorParams(white_frac=WHITE)))))  # fmt: skip
        white = make("ekf_scale", log, params=replace(SCALE_EKF_PARAMS, fix_var_factor=1.0))
        ignored.append(mean_nees(log, localize(log, white)))
    assert 2.0 <= np.mean(ours) <= 4.0
    assert np.mean(ignored) > 2.5 * np.mean(ours)


def test_the_filter_learns_the_map_errors_of_the_markers_it_sees(logs):
    """Seen from many poses linked by the odometry, a marker's map error is observable:
    the estimate ends closer to the drawn error than the prior's zero, on average over
    markers and runs, by the filter's own uncertainty."""
    before, after = [], []
    for log in logs:
        est = make("ekf_marker", log, errors=MarkerErrorParams(white_frac=WHITE))
        localize(log, est)
        err = np.array(log.meta["synthetic"]["map_error"])
        for j in range(8):
            before.append(np.sum(err[j, :2] ** 2))
            after.append(np.sum((est.marker_error(j)[:2] - err[j, :2]) ** 2))
    assert np.mean(after) < 0.3 * np.mean(before)  # 0.14 measured


def test_a_decorrelating_map_error_is_followed_and_the_smoother_runs_on_it():
    """A map error redrawn with a 20 s correlation time: the filter told so stays
    consistent, one told that it is constant does not; the RTS smoother, which reads the
    error states' transition, lowers the error and ends on the filter's final estimate."""
    log = marker_log(7, corr_time_s=20.0)
    errors = MarkerErrorParams(white_frac=WHITE, corr_time_s=20.0)
    online = localize(log, make("ekf_marker", log, errors=errors))
    assert 1.5 <= mean_nees(log, online) <= 4.5
    # told the errors are constant, the filter learns them and then trusts what it learnt
    constant = localize(log, make("ekf_marker", log, errors=MarkerErrorParams(white_frac=WHITE)))
    assert mean_nees(log, constant) > 3.0 * mean_nees(log, online)
    smoothed = smooth(log, "ekf_marker", errors=errors)
    last = ["x", "y", "theta"]
    assert np.abs(smoothed.iloc[-1][last] - online.iloc[-1][last]).max() < 1e-9
    e_on = associate(log.ground_truth, online).position_error_m
    e_sm = associate(log.ground_truth, smoothed).position_error_m
    assert np.sqrt(np.mean(e_sm**2)) < np.sqrt(np.mean(e_on**2))


def test_a_log_without_a_marker_map_is_filtered_as_by_ekf_scale(logs):
    log = logs[0]
    meta = {"format_version": 1, "sensors": {"beacon": {"mount": log.meta["sensors"]["beacon"]
                                                        ["mount"]}}}  # fmt: skip
    bare = Log(meta, log.streams)
    a = localize(bare, "ekf_marker")
    b = localize(bare, "ekf_scale")
    assert (
        np.abs(a[["x", "y", "theta"]].to_numpy() - b[["x", "y", "theta"]].to_numpy()).max() < 1e-12
    )
