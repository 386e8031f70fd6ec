"""The particle filter: global localization from a uniform prior, recovery after a
kidnapping (thesis Sec. 2.1.1), and its resampler."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from indoorloc.experiments.consistent_filter import MatchedConfig, matched_log
from indoorloc.fusion import localize, make, pf
from indoorloc.fusion.pf import ParticleFilter, PFParams, low_variance_resample
from indoorloc.geometry import wrap_angle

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


# --- the compiled per-particle loops against their numpy formulas ----------------------
def _move_numpy(x, dx, dy, dth, g, std):
    g = g * std
    bx, by, bth = dx + g[:, 0], dy + g[:, 1], dth + g[:, 2]
    c, s = np.cos(x[:, 2]), np.sin(x[:, 2])
    x[:, 0] += c * bx - s * by
    x[:, 1] += s * bx + c * by
    x[:, 2] = wrap_angle(x[:, 2] + bth)


def _landmark_likelihood_numpy(x, mount, lx, ly, zr, zb, sr, sb, outlier, density):
    mx, my, mt = mount
    c, s = np.cos(x[:, 2]), np.sin(x[:, 2])
    dx, dy = lx - (x[:, 0] + c * mx - s * my), ly - (x[:, 1] + s * mx + c * my)
    eb = wrap_angle(zb - (np.arctan2(dy, dx) - (x[:, 2] + mt)))
    r = np.hypot(dx, dy)
    lik = np.exp(-0.5 * ((zr - r) / sr) ** 2 - 0.5 * (eb / sb) ** 2) / (2 * math.pi * sr * sb)
    return (1 - outlier) * lik + outlier * density


def _reweigh_numpy(weights, lik):
    w = weights * lik
    total = float(w.sum())
    weights[:] = w / total if total > 0 else 1.0 / len(w)
    return total, 1.0 / float(weights @ weights)


def _mean_cov_numpy(x, w):
    th = math.atan2(float(w @ np.sin(x[:, 2])), float(w @ np.cos(x[:, 2])))
    mean = np.array([float(w @ x[:, 0]), float(w @ x[:, 1]), th])
    e = x - mean
    e[:, 2] = wrap_angle(e[:, 2])
    return mean, (e * w[:, None]).T @ e


def _systematic_numpy(weights, u0):
    c = np.cumsum(weights)
    c[-1] = 1.0
    return np.searchsorted(c, (u0 + np.arange(len(weights))) / len(weights), side="left")


NUMPY_FORMULAS = {
    "_move": _move_numpy,
    "_landmark_likelihood": _landmark_likelihood_numpy,
    "_reweigh": _reweigh_numpy,
    "_mean_cov": _mean_cov_numpy,
    "_systematic": _systematic_numpy,
}


def _particles(rng, n=2000):
    """A cloud across the heading's cut, with a few particles on it."""
    x = np.column_stack([rng.normal(1.0, 0.5, n), rng.normal(2.0, 0.5, n), rng.normal(3.1, 0.3, n)])
    x[:, 2] = wrap_angle(x[:, 2])
    x[:5, 2] = -math.pi
    return x


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_compiled_particle_loops_are_their_numpy_formulas(seed):
    """Each kernel on the same particles and draws as its numpy formula: to 1e-12 (the
    C library's trig against numpy's vectorised trig, sums in another order), and the
    resampler's indices exactly (one cumulative sum, in order, in both)."""
    rng = np.random.default_rng(seed)
    x, g = _particles(rng), rng.normal(size=(2000, 3))
    std = np.array([0.01, 0.005, 0.02])
    a, b = x.copy(), x.copy()
    pf._move(a, 0.05, 0.001, 0.3, g, std)
    _move_numpy(b, 0.05, 0.001, 0.3, g, std)
    assert np.abs(a[:, :2] - b[:, :2]).max() < 1e-12
    assert np.abs(wrap_angle(a[:, 2] - b[:, 2])).max() < 1e-12
    assert np.all((a[:, 2] >= -math.pi) & (a[:, 2] < math.pi))
    args = (x, np.array([0.1, -0.05, 0.2]), 2.5, 1.0, 1.3, -2.9, 0.05, 0.03, 0.05, 0.02)
    la, lb = pf._landmark_likelihood(*args), _landmark_likelihood_numpy(*args)
    assert np.abs(la - lb).max() < 1e-12 * lb.max()
    wa, wb = rng.dirichlet(np.ones(2000)), None
    wb = wa.copy()
    (ta, ea), (tb, eb) = pf._reweigh(wa, la), _reweigh_numpy(wb, la)
    assert abs(ta - tb) < 1e-12 * tb and abs(ea - eb) < 1e-9 * eb
    assert np.abs(wa - wb).max() < 1e-12 * wb.max()
    (ma, ca), (mb, cb) = pf._mean_cov(x, wa), _mean_cov_numpy(x, wb)
    assert np.abs(ma - mb).max() < 1e-12 and np.abs(ca - cb).max() < 1e-12
    for u0 in (0.0, rng.random(), 1.0 - 1e-12):
        assert np.array_equal(pf._systematic(wa, u0), _systematic_numpy(wa, u0))


def test_the_compiled_filter_is_as_accurate_as_its_numpy_formulas(monkeypatch):
    """Not bit for bit (see the module docstring) but alike in what it finds: over four
    seeds of a landmark log with a kidnapping, the position RMSE after the global search
    agrees with that of the filter on the numpy formulas to 10 %, and so does the count
    of particles injected."""
    log = matched_log(np.random.default_rng(5), LANDMARKS)

    def runs():
        out = []
        for seed in range(4):
            est = make("pf", log, landmarks=log.landmarks, params=PFParams(seed=seed))
            est_t = localize(log, est)
            gt = log.ground_truth
            e = np.hypot(est_t.x - np.interp(est_t.t, gt.t, gt.x),
                         est_t.y - np.interp(est_t.t, gt.t, gt.y))  # fmt: skip
            t = est_t.t
            e = e[((t > 25.0) & (t < KIDNAP_S)) | (t > KIDNAP_S + 5.0)]  # found, not moved
            out.append((float(np.sqrt(np.mean(e**2))), est.injected))
        return np.array(out)

    compiled = runs()
    for name, fn in NUMPY_FORMULAS.items():
        monkeypatch.setattr(pf, name, fn)
    reference = runs()
    assert compiled[:, 0].mean() < 0.1  # the search succeeded: a real test of alike
    assert abs(compiled[:, 0].mean() / reference[:, 0].mean() - 1.0) < 0.1
    assert abs(compiled[:, 1].sum() / reference[:, 1].sum() - 1.0) < 0.1
