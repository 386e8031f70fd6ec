"""The EKFs' online fix-spacing policy (``EKFParams.min_fix_travel_m``) on a known path."""

from __future__ import annotations

import numpy as np
import pytest
from synthetic import SyntheticRun, make_log, truth

from indoorloc.fusion import localize, make
from indoorloc.fusion.batch import run_logs
from indoorloc.fusion.ekf import THINNED_FIX_PARAMS, EKFParams

STEP_M = THINNED_FIX_PARAMS.min_fix_travel_m
# 1 m straight at 0.2 m/s, 5 s standing still, then 2 rad on the spot at 0.5 rad/s;
# a noiseless fix at every 0.1 s sample (140 of them)
RUN = SyntheticRun(segments=((0.2, 0.0, 5.0), (0.0, 0.0, 5.0), (0.0, 0.5, 4.0)))
FILTERS = ("ekf", "ekf_filterpy", "ekf_coloured", "ekf_scale", "ukf")


def wheel_travel_m(run: SyntheticRun) -> tuple[np.ndarray, np.ndarray]:
    """Sample times and the mean of the two wheels' absolute travel up to each."""
    t, _, v, w = truth(run)
    half = 0.5 * w * run.nominal.wheelbase_m
    step = 0.5 * (np.abs(v - half) + np.abs(v + half)) * run.dt_s
    return t, np.concatenate([[0.0], np.cumsum(step)])


def beacon_updates(est) -> np.ndarray:
    nis = est.nis_frame()
    fixes = nis[nis["stream"] == "beacon"]
    assert fixes["accepted"].all()  # noiseless fixes: none is gated out
    return fixes["t"].to_numpy()


@pytest.mark.parametrize("name", FILTERS)
def test_fixes_are_spaced_by_wheel_travel(name):
    log = make_log(RUN)
    n_fixes = len(log.beacon)
    est = make(name, log, params=THINNED_FIX_PARAMS)
    localize(log, est)
    applied = beacon_updates(est)
    t, travel = wheel_travel_m(RUN)
    s = np.interp(applied, t, travel)
    total_m = travel[-1]  # 1 m of driving plus the wheels' 2 rad * wheelbase / 2 on the spot
    per_sample_m = np.diff(travel).max()
    assert applied[0] == pytest.approx(log.beacon["t"].iloc[0])  # the first fix always
    # each applied fix after the first: at least STEP_M of wheel travel since the last,
    # and no more than one sample's travel beyond it
    gaps = np.diff(s)
    assert np.all(gaps >= STEP_M - 1e-9) and np.all(gaps <= STEP_M + per_sample_m + 1e-9)
    # so the count follows the path's length, not the 140 fixes: driving, a fix every
    # 2 cm, one in three is applied (1, 4, ..., 49: 17); on the spot the wheels roll
    # 0.5 rad/s * 0.165 m * 0.1 s = 8.25 mm per sample, so the first turning fix comes 4
    # samples in (3 cm were left from driving) and then one per 7 samples: 6 in 40
    assert len(applied) == 17 + 6 <= 1 + total_m / STEP_M
    # none at the stop
    assert not np.any((applied > 5.0 + 1e-9) & (applied <= 10.0 + 1e-9))
    assert est.fixes_skipped == n_fixes - len(applied)


def test_the_batch_filter_refuses_a_spacing_it_does_not_apply():
    with pytest.raises(ValueError, match="min_fix_travel_m"):
        run_logs([make_log(RUN)], params=THINNED_FIX_PARAMS)


def test_the_default_applies_every_fix():
    log = make_log(RUN)
    est = make("ekf", log, params=EKFParams())
    localize(log, est)
    assert len(beacon_updates(est)) == len(log.beacon) and est.fixes_skipped == 0


def test_registered_repair_spaces_its_fixes_like_the_coloured_filter_told_to():
    log = make_log(RUN)
    a, b = make("ekf_coloured_thinned", log), make("ekf_coloured", log, params=THINNED_FIX_PARAMS)
    ea, eb = localize(log, a), localize(log, b)
    assert a.params.min_fix_travel_m == STEP_M > 0
    np.testing.assert_array_equal(beacon_updates(a), beacon_updates(b))
    np.testing.assert_allclose(ea[["x", "y", "theta"]], eb[["x", "y", "theta"]], rtol=0, atol=0)


def test_a_lost_filter_tries_every_fix_until_it_reacquires():
    # Kidnapped at the stop: from t = 6 s the fixes are 1 m off. Still, no fix is due;
    # the first is 4 samples into the turn (10.4 s, as in the count above) and is gated
    # out; then every next fix is tried, not one per STEP_M, so after reacquire_after of
    # them the filter restarts from the fix, and the spacing resumes from there.
    log = make_log(RUN)
    log.beacon.loc[log.beacon["t"] > 6.0, "x"] += 1.0
    est = make("ekf", log, params=THINNED_FIX_PARAMS)
    localize(log, est)
    nis = est.nis_frame()
    fixes = nis[(nis["stream"] == "beacon") & (nis["t"] > 6.0)]
    n = THINNED_FIX_PARAMS.reacquire_after
    lost = fixes[~fixes["accepted"]]
    np.testing.assert_allclose(lost["t"], 10.4 + 0.1 * np.arange(n), atol=1e-9)
    assert est.resets == 1
    after = fixes.loc[fixes["t"] > lost["t"].iloc[-1], "t"].to_numpy()
    np.testing.assert_allclose(np.diff(np.r_[lost["t"].iloc[-1], after]), 0.7, atol=1e-9)
    assert est.pose[0] == pytest.approx(1.0 + 1.0, abs=1e-6)  # on the moved fixes
