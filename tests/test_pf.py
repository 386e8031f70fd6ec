"""The particle filter: global localization from a uniform prior, recovery after a
kidnapping (thesis Sec. 2.1.1), and its resampler."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from indoorloc.experiments.consistent_filter import MatchedConfig, matched_log
from indoorloc.fusion import localize, make
from indoorloc.fusion.pf import ParticleFilter, PFParams, low_variance_resample

KIDNAP_S = 30.0
# Northstar alone localizes only in its good field: keep the wander within ~2 m of home
BEACON = MatchedConfig(
    duration_s=60.0,
    stop_every_s=10.0,
    stop_s=3.0,
    kidnap_at_s=KIDNAP_S,
    floor_min_m=(-1.0, -1.0),
    floor_max_m=(2.0, 2.0),
)
LANDMARKS = replace(
    BEACON,
    beacon_period_s=0.0,
    landmark_period_s=0.2,
    floor_min_m=(-0.5, -0.5),
    floor_max_m=(3.5, 3.5),
)


def _error(log):
    est = make("pf", log, landmarks=log.landmarks)
    out = localize(log, est)
    gt = log.ground_truth
    e = np.hypot(out.x - np.interp(out.t, gt.t, gt.x), out.y - np.interp(out.t, gt.t, gt.y))
    return out.t.to_numpy(), e.to_numpy(), est


@pytest.mark.parametrize("seed", [0, 1])
def test_beacon_pf_finds_the_pose_from_nothing_and_after_a_kidnap(seed):
    t, e, est = _error(matched_log(np.random.default_rng(seed), BEACON))
    assert e[0] > 0.5  # the start really is uninformed (the floor's centre)
    for t0 in (2.0, KIDNAP_S + 2.0):  # within 2 s (20 fixes) of no prior / of the kidnap
        window = (t > t0) & (t < t0 + 25.0)
        assert np.mean(e[window] < 0.1) > 0.95
        assert e[window].max() < 0.3
    assert est.injected > 0


@pytest.mark.parametrize("seed", [0, 1])
def test_landmark_pf_finds_the_pose_from_nothing_and_after_a_kidnap(seed):
    """Range and bearing alone: the pose is pinned once two landmarks have been seen
    from different places, which takes the wander up to ~25 s from a uniform start; a
    kidnap is noticed (w_fast drops below w_slow) and repaired within 5 s."""
    t, e, _ = _error(matched_log(np.random.default_rng(seed), LANDMARKS))
    assert np.all(e[(t > 25.0) & (t < KIDNAP_S)] < 0.1)
    assert e[(t > KIDNAP_S) & (t < KIDNAP_S + 0.5)].max() > 0.5  # it was moved
    after = (t > KIDNAP_S + 5.0) & (t < 60.0)
    assert np.mean(e[after] < 0.1) > 0.95


def test_spurious_fixes_and_heading_flips_do_not_derail_it():
    cfg = replace(BEACON, kidnap_at_s=None, spurious_frac=0.1, flip_prob=0.5)
    t, e, _ = _error(matched_log(np.random.default_rng(3), cfg))
    assert np.sqrt(np.mean(e[t > 2.0] ** 2)) < 0.05


def test_same_seed_same_estimate():
    log = matched_log(np.random.default_rng(5), replace(BEACON, duration_s=5.0))
    runs = [localize(log, make("pf", log, params=PFParams(seed=s))) for s in (7, 7, 8)]
    assert runs[0].equals(runs[1])
    assert not runs[0].equals(runs[2])


def test_known_start_is_tracked_without_global_search():
    log = matched_log(np.random.default_rng(6), replace(BEACON, kidnap_at_s=None))
    est = ParticleFilter(log.robot, log.meta, PFParams(uniform_start=False))
    out = localize(log, est)
    gt = log.ground_truth
    e = np.hypot(out.x - np.interp(out.t, gt.t, gt.x), out.y - np.interp(out.t, gt.t, gt.y))
    assert e.max() < 0.15


@settings(max_examples=100, deadline=None)
@given(
    st.lists(st.floats(0.0, 1.0), min_size=1, max_size=50).filter(lambda w: sum(w) > 1e-6),
    st.integers(0, 2**31),
)
def test_low_variance_resampler_copies_each_particle_n_w_times(w, seed):
    """Systematic resampling: particle i is drawn floor(N w_i) or ceil(N w_i) times."""
    w = np.asarray(w) / np.sum(w)
    idx = low_variance_resample(w, np.random.default_rng(seed))
    counts = np.bincount(idx, minlength=len(w))
    assert counts.sum() == len(w)
    assert np.all(np.abs(counts - len(w) * w) < 1.0 + 1e-9)


def test_the_logs_calibration_corrects_the_motion_as_in_the_ekf():
    # wheel scales and epsilon from [calibration], for either motion stream; the gyro's
    # bias and scale too (the thesis's 0.3 deg/s only when the table has no bias)
    meta = {"calibration": {"c_left": 0.9, "c_right": 0.95, "epsilon": 1.05,
                            "gyro_bias_rad_s": 0.01, "gyro_scale": 1.02}}  # fmt: skip
    pf = ParticleFilter(meta=meta, params=PFParams(n_particles=10, uniform_start=False))
    pf.start(0.0, np.zeros(3))
    b = pf.robot.wheelbase_m
    pf.on_odometry(0.1, {"v": 0.2, "omega": 0.4})
    vl, vr = 0.9 * (0.2 - 0.2 * b), 0.95 * (0.2 + 0.2 * b)
    assert pf.motion.v_m_s == pytest.approx(0.5 * (vl + vr), rel=1e-12)
    assert pf.motion.w_rad_s == pytest.approx((vr - vl) / (1.05 * b), rel=1e-12)
    by_wheels = ParticleFilter(meta=meta, params=PFParams(n_particles=10, uniform_start=False))
    by_wheels.start(0.0, np.zeros(3))
    by_wheels.on_wheels(0.1, {"v_left": 0.2 - 0.2 * b, "v_right": 0.2 + 0.2 * b})
    assert by_wheels.motion.v_m_s == pytest.approx(0.5 * (vl + vr), rel=1e-12)
    assert pf.calibration["gyro_bias_rad_s"] == pytest.approx(0.01 / 1.02)
    bare = ParticleFilter(meta={}, params=PFParams(n_particles=10))
    assert bare.calibration["gyro_bias_rad_s"] == PFParams().gyro_bias_rad_s
