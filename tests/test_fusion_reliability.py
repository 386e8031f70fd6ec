"""Reliability of the EKF: P stays symmetric positive definite, bad input never reaches
the state, outliers and outages do little harm, and a lost filter finds itself again."""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from indoorloc.experiments.consistent_filter import MatchedConfig, matched_log
from indoorloc.fusion import localize, make
from indoorloc.fusion.batch import BatchEKF
from indoorloc.fusion.ekf import EKFParams
from indoorloc.logs import Log, Message

CFG = MatchedConfig(duration_s=60.0, stop_every_s=10.0, stop_s=3.0)


def _rmse(est: pd.DataFrame, gt: pd.DataFrame) -> float:
    e = np.hypot(est.x - np.interp(est.t, gt.t, gt.x), est.y - np.interp(est.t, gt.t, gt.y))
    return float(np.sqrt(np.mean(e**2)))


def _assert_spd(P: np.ndarray) -> None:
    assert np.array_equal(P, P.transpose(0, 2, 1))  # symmetric to the last bit
    np.linalg.cholesky(P)  # raises LinAlgError unless every P is positive definite


@settings(max_examples=2, deadline=None)
@given(
    seed=st.integers(0, 2**31),
    log_r_scale=st.floats(-6, 2),
    outage_steps=st.integers(0, 400),
)
def test_P_stays_spd_over_a_million_random_steps(seed, log_r_scale, outage_steps):
    """1000 filters x 1000 random steps: predictions of random length, speed and turn,
    zero-rate and beacon updates with noise from 1e-6 to 1e2 of the nominal, fixes far
    off (gated) and a stretch of pure prediction (a beacon outage)."""
    rng = np.random.default_rng(seed)
    M, steps = 1000, 1000
    ekf = BatchEKF(M)
    ekf.start(rng.normal(0, 1, (M, 3)))
    outage = range(300, 300 + outage_steps)
    for k in range(steps):
        dt = float(rng.uniform(1e-4, 0.5))
        ekf.predict(
            dt, dt * rng.normal(0, 0.5, M), rng.normal(0, 1, M), bool(k % 3), rng.random(M) < 0.1
        )
        u = rng.random()
        if k in outage or u < 0.5:
            pass
        elif u < 0.7:
            ekf.zero_rate_update(rng.normal(0, 0.01, M), rng.random(M) < 0.5)
        else:
            z = ekf.x[:, :3] + rng.normal(0, 0.1, (M, 3)) * (1 + 100 * (rng.random((M, 1)) < 0.1))
            var = np.exp(rng.uniform(log_r_scale - 1, log_r_scale + 1, (M, 3))) * [1e-2, 1e-2, 1e-2]
            ekf.beacon_update(z, var)
        _assert_spd(ekf.P)
    assert ekf.accepted.sum() > 0 and ekf.rejected.sum() > 0


def test_long_outage_keeps_P_spd_and_the_filter_recovers():
    log = matched_log(np.random.default_rng(21), replace(CFG, outage_s=(15.0, 45.0)))
    est = make("ekf", log)
    out = localize(log, est)
    P = out[["cov_xx", "cov_xy", "cov_xt", "cov_yy", "cov_yt", "cov_tt"]].to_numpy()
    full = P[:, [0, 1, 2, 1, 3, 4, 2, 4, 5]].reshape(-1, 3, 3)
    assert np.linalg.eigvalsh(full).min() > 0
    gt = log.ground_truth
    sd_in = np.sqrt(out.cov_xx[(out.t > 40) & (out.t < 45)].mean())
    sd_before = np.sqrt(out.cov_xx[(out.t > 10) & (out.t < 15)].mean())
    assert sd_in > 3 * sd_before  # the filter knows it is dead-reckoning
    after = out[out.t > 50]
    assert _rmse(after, gt) < 0.05  # back to beacon accuracy within 5 s
    assert est.resets == 0  # the grown P lets the first fixes through the gate


def test_non_finite_measurements_are_rejected_and_never_reach_the_state():
    log = matched_log(np.random.default_rng(3), CFG)
    b, g = log.beacon.copy(), log.gyro.copy()
    b.loc[10, "x"] = np.nan
    b.loc[20, "theta"] = np.inf
    g.loc[100, "omega_z"] = -np.inf
    bad = Log(log.meta, {**log.streams, "beacon": b, "gyro": g})
    clean = Log(log.meta, {**log.streams, "beacon": b.drop([10, 20]), "gyro": g.drop([100])})
    est = make("ekf", bad)
    with pytest.warns(RuntimeWarning, match="non-finite") as caught:
        a = localize(bad, est)
    assert len(caught) == 3 and len(est.rejected) == 3
    ref = localize(clean, "ekf")
    assert np.isfinite(a.to_numpy()).all()
    assert np.abs(a.to_numpy() - ref.to_numpy()).max() == 0.0


def test_late_message_is_kept_aside_and_changes_nothing():
    log = matched_log(np.random.default_rng(4), replace(CFG, duration_s=5.0))
    est = make("ekf", log)
    localize(log, est)
    before = est.state, est.P
    late = Message(1.0, "beacon", {"x": 5.0, "y": 5.0, "theta": 0.0})
    assert est.process(late) is False
    assert est.late == [late]
    assert np.array_equal(est.state, before[0]) and np.array_equal(est.P, before[1])


def test_ten_percent_spurious_fixes_cost_less_than_twenty_percent():
    """Same noise draws, with one fix in ten replaced by a uniform draw over the floor."""
    clean, dirty = [], []
    for s in range(6):
        a = matched_log(np.random.default_rng(s), CFG)
        b = matched_log(np.random.default_rng(s), replace(CFG, spurious_frac=0.1))
        clean.append(_rmse(localize(a, "ekf"), a.ground_truth))
        dirty.append(_rmse(localize(b, "ekf"), b.ground_truth))
    assert np.mean(dirty) < 1.2 * np.mean(clean)


def test_kidnapped_ekf_resets_to_the_fixes():
    """Carried away: every fix fails the gate, and after ten the filter restarts."""
    cfg = replace(CFG, kidnap_at_s=30.0)
    log = matched_log(np.random.default_rng(8), cfg)
    est = make("ekf", log)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = localize(log, est)
    assert est.resets == 1
    assert _rmse(out[out.t > 35.0], log.ground_truth) < 0.05


def test_unmodelled_reset_is_not_triggered_by_clean_data():
    log = matched_log(np.random.default_rng(12), replace(CFG, duration_s=120.0))
    est = make("ekf", log, params=EKFParams())
    localize(log, est)
    assert est.resets == 0
