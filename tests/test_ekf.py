"""The EKF: its equations (against filterpy and finite differences), its consistency on
data drawn from its own model, and what it estimates (gyro bias, mounting yaw)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import chi2

from indoorloc.calibration.mount import calibrate_mount_yaw
from indoorloc.evaluation import associate, nees
from indoorloc.experiments.consistent_filter import MatchedConfig, matched_log
from indoorloc.fusion import localize, make
from indoorloc.fusion.batch import run_logs
from indoorloc.fusion.ekf import (
    EKF,
    EKFParams,
    FilterpyEKF,
    GyroScaleParams,
    beacon_model,
    landmark_model,
    unicycle_step,
)
from indoorloc.geometry import angle_diff
from indoorloc.logs import Log

STOPS = MatchedConfig(duration_s=60.0, stop_every_s=10.0, stop_s=3.0)


def _errors(est: pd.DataFrame, gt: pd.DataFrame):
    gx = np.interp(est.t, gt.t, gt.x)
    gy = np.interp(est.t, gt.t, gt.y)
    gth = np.interp(est.t, gt.t, np.unwrap(gt.theta))
    return np.hypot(est.x - gx, est.y - gy).to_numpy(), angle_diff(est.theta.to_numpy(), gth)


def test_fast_path_equals_filterpy_ekf():
    """The compiled filter (no blocks) and filterpy's EKF run the same equations: to 1e-9."""
    cfg = replace(STOPS, landmark_period_s=0.2, flip_prob=0.5, spurious_frac=0.1)
    log = matched_log(np.random.default_rng(3), cfg)
    fast = make("ekf", log, landmarks=log.landmarks)
    ref = make("ekf_filterpy", log, landmarks=log.landmarks)
    a, b = localize(log, fast), localize(log, ref)
    assert len(a) == len(b) > 3000
    assert np.abs(a.to_numpy() - b.to_numpy()).max() < 1e-9
    assert np.abs(fast.P - ref.P).max() < 1e-12
    assert fast.flips == ref.flips > 0


def test_batch_equals_separate_runs():
    logs = [
        matched_log(np.random.default_rng(s), replace(STOPS, flip_prob=0.5, spurious_frac=0.1))
        for s in range(3)
    ]
    out = run_logs(logs)
    for i, log in enumerate(logs):
        est = localize(log, "ekf")
        assert np.array_equal(est.t.to_numpy(), out["t"])
        assert np.abs(est[["x", "y", "theta"]].to_numpy() - out["x"][i, :, :3]).max() < 1e-9
        assert np.abs(est.cov_xx.to_numpy() - out["P"][i, :, 0, 0]).max() < 1e-12


def _numeric_jacobian(f, x, eps=1e-6):
    x = np.asarray(x, dtype=float)
    cols = []
    for j in range(len(x)):
        d = np.zeros_like(x)
        d[j] = eps
        diff = np.asarray(f(x + d)) - np.asarray(f(x - d))
        cols.append(np.angle(np.exp(1j * diff)) / (2 * eps))  # angles: wrap the difference
    return np.column_stack(cols)


poses = st.tuples(
    st.floats(-3, 3), st.floats(-3, 3), st.floats(-math.pi, math.pi), st.floats(-0.05, 0.05)
)
mounts = st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3), st.floats(-math.pi, math.pi))


@settings(max_examples=60, deadline=None)
@given(poses, mounts, st.tuples(st.floats(-4, 4), st.floats(-4, 4)))
def test_measurement_jacobians_match_finite_differences(x, mount, lm):
    x = np.array(x)
    _, H = beacon_model(x, mount)
    assert np.abs(H - _numeric_jacobian(lambda v: beacon_model(v, mount)[0], x)).max() < 1e-6
    (sx, sy, _), _ = beacon_model(x, mount)  # where the sensor sits
    r = math.hypot(lm[0] - sx, lm[1] - sy)
    if r > 0.3:  # bearing is singular on the landmark itself
        _, H = landmark_model(x, mount, lm)
        J = _numeric_jacobian(lambda v: landmark_model(v, mount, lm)[0], x)
        assert np.abs(H - J).max() < 1e-5 * max(1.0, 1.0 / r**2)


@settings(max_examples=60, deadline=None)
@given(
    poses,
    st.floats(-0.1, 0.1),
    st.floats(0.001, 0.5),
    st.floats(-0.3, 0.3),
    st.floats(-2, 2),
    st.booleans(),
)
def test_motion_jacobian_matches_finite_differences(x, s, dt, dP, w, gyro):
    x5 = np.array([*x, s])
    _, F, _ = unicycle_step(x5, dt, dP, w, gyro, scale_tau_s=100.0)
    J = _numeric_jacobian(lambda v: unicycle_step(v, dt, dP, w, gyro, 100.0)[0], x5)
    assert np.abs(F - J).max() < 1e-6


def _nees_runs(logs, out):
    rows = []
    for i, log in enumerate(logs):
        gt = log.ground_truth
        est = pd.DataFrame({"t": out["t"], "x": out["x"][i, :, 0], "y": out["x"][i, :, 1]})
        est["theta"] = out["x"][i, :, 2]
        P = out["P"][i]
        for name, (j, k) in {
            "cov_xx": (0, 0),
            "cov_xy": (0, 1),
            "cov_xt": (0, 2),
            "cov_yy": (1, 1),
            "cov_yt": (1, 2),
            "cov_tt": (2, 2),
        }.items():
            est[name] = P[:, j, k]
        rows.append(nees(associate(gt, est)))
    return np.array(rows)


def test_nees_inside_chi_square_band_on_matched_data():
    """Consistency, not only accuracy (Bar-Shalom et al. 2001, Sec. 5.4).

    30 runs drawn from the filter's own model: the run-averaged NEES at each instant
    lies in the two-sided 95 % band of chi2(3 M) / M for 95 % of the instants when the
    filter is consistent; 88 % leaves room for the instants' correlation in one sample.
    """
    M = 30
    logs = [matched_log(np.random.default_rng(100 + s), STOPS) for s in range(M)]
    ne = _nees_runs(logs, run_logs(logs))
    avg = ne.mean(axis=0)
    lo, hi = chi2.ppf(0.025, 3 * M) / M, chi2.ppf(0.975, 3 * M) / M
    inside = ((avg > lo) & (avg < hi)).mean()
    assert inside > 0.88
    assert 2.7 < ne.mean() < 3.3


def test_nis_averages_its_degrees_of_freedom():
    log = matched_log(np.random.default_rng(7), replace(STOPS, landmark_period_s=0.2))
    est = make("ekf", log, landmarks=log.landmarks)
    localize(log, est)
    nis = est.nis_frame()
    for stream, dof in (("landmark_obs", 2), ("gyro", 1)):
        x = nis[(nis.stream == stream) & nis.accepted].nis
        # mean of n chi2(dof) draws: sd sqrt(2 dof / n); 4 sd
        assert abs(x.mean() - dof) < 4 * math.sqrt(2 * dof / len(x)), stream


def test_gyro_bias_is_learnt_at_the_stops():
    bias = math.radians(0.3)
    log = matched_log(np.random.default_rng(11), replace(STOPS, gyro_bias_rad_s=bias))
    est = make("ekf", log)
    localize(log, est)
    sd = math.sqrt(est.P[3, 3])
    assert abs(est.gyro_bias_rad_s - bias) < 3 * sd
    assert sd < 0.1 * bias  # 13 s of standstill pin it to better than 10 %


def test_mounting_pose_is_honoured_and_its_yaw_calibrated():
    mount = (-0.15, 0.05, math.radians(20.0))
    log = matched_log(np.random.default_rng(5), replace(STOPS, beacon_mount=mount))
    err_right, _ = _errors(localize(log, "ekf"), log.ground_truth)
    wrong = Log({**log.meta, "sensors": {}}, log.streams)
    err_wrong, _ = _errors(localize(wrong, "ekf"), log.ground_truth)
    assert np.sqrt(np.mean(err_right**2)) < 0.03
    assert np.sqrt(np.mean(err_wrong**2)) > 2 * np.sqrt(np.mean(err_right**2))
    yaw, sd = calibrate_mount_yaw(log)
    assert sd < math.radians(2.0)
    assert abs(yaw - mount[2]) < 3 * sd


def test_heading_flips_are_recognised():
    """Half the fixes beyond 1.5 m reflect their heading; the filter takes them back."""
    clean = matched_log(np.random.default_rng(9), STOPS)
    flipped = matched_log(np.random.default_rng(9), replace(STOPS, flip_prob=0.5))
    est = make("ekf", flipped)
    _, dth_flip = _errors(localize(flipped, est), flipped.ground_truth)
    _, dth_clean = _errors(localize(clean, "ekf"), clean.ground_truth)
    n_flipped = int((np.abs(angle_diff(flipped.beacon.theta, clean.beacon.theta)) > 0.2).sum())
    assert n_flipped > 20
    assert est.flips >= 0.8 * n_flipped
    rms = lambda e: float(np.sqrt(np.mean(e**2)))  # noqa: E731
    assert rms(dth_flip) < 1.1 * rms(dth_clean)


def test_ticks_odometry_and_speeds_agree():
    log = matched_log(np.random.default_rng(2), STOPS)
    w = log.wheels
    r = make("ekf", log).robot
    dt = np.diff(np.r_[0.0, w.t])
    ticks = pd.DataFrame(
        {
            "t": np.r_[0.0, w.t],
            "ticks_left": np.r_[0, np.round(np.cumsum(w.v_left * dt) / r.metres_per_tick_left)],
            "ticks_right": np.r_[0, np.round(np.cumsum(w.v_right * dt) / r.metres_per_tick_right)],
        }
    ).astype({"ticks_left": int, "ticks_right": int})
    odo = pd.DataFrame(
        {"t": w.t, "v": 0.5 * (w.v_left + w.v_right), "omega": (w.v_right - w.v_left) / 0.33}
    )
    base = localize(log, "ekf")
    other = {k: v for k, v in log.streams.items() if k != "wheels"}
    by_ticks = localize(Log(log.meta, {**other, "wheels": ticks}), "ekf")
    by_odo = localize(Log(log.meta, {**other, "odometry": odo}), "ekf")
    xy = ["x", "y"]
    assert np.abs(by_odo[xy].to_numpy() - base[xy].to_numpy()).max() < 1e-9
    common = base.t.isin(by_ticks.t).to_numpy()
    # one tick is 16 um of rim travel: quantised counts move the estimate by < 1 mm
    d = by_ticks.set_index("t").loc[base.t[common], xy].to_numpy() - base[common][xy].to_numpy()
    assert np.abs(d).max() < 1e-3
    # the wheel scales of [calibration] apply to either source: the robot's v and omega
    # are its nominal wheels' speeds (a P3-DX server reports them so)
    cal = {**log.meta, "calibration": {"c_left": 0.95, "c_right": 0.96, "epsilon": 1.02}}
    scaled_w = localize(Log(cal, log.streams), "ekf")
    scaled_o = localize(Log(cal, {**other, "odometry": odo}), "ekf")
    assert np.abs(scaled_o[xy].to_numpy() - scaled_w[xy].to_numpy()).max() < 1e-9
    assert np.abs(scaled_o[xy].to_numpy() - base[xy].to_numpy()).max() > 0.01


def test_scale_factor_state_finds_the_gyro_scale_error():
    """A gyro reading 3 % high: the fifth state finds the scale from the beacon fixes."""
    log = matched_log(np.random.default_rng(4), replace(STOPS, duration_s=120.0))
    g = log.gyro.copy()
    g["omega_z"] = 1.03 * (g.omega_z - math.radians(0.3)) + math.radians(0.3)
    scaled = Log(log.meta, {**log.streams, "gyro": g})
    est = FilterpyEKF(scaled.robot, scaled.meta, scale=GyroScaleParams())
    localize(scaled, est)
    assert abs(est.gyro_scale - 0.03) < max(3 * math.sqrt(est.P[4, 4]), 0.005)


def test_unknown_landmark_warns_and_is_skipped():
    log = matched_log(np.random.default_rng(1), replace(STOPS, landmark_period_s=0.5))
    est = EKF(log.robot, log.meta, EKFParams(), landmarks=log.landmarks.iloc[:2])
    with pytest.warns(RuntimeWarning, match="not in the map"):
        localize(log, est)


def test_coloured_ekf_learns_an_unknown_heading_offset():
    """The detector sits 10 deg off its nominal yaw: the plain EKF believes the fixes,
    the coloured one carries the offset as a state and finds it."""
    yaw = math.radians(10.0)
    log = matched_log(np.random.default_rng(13), replace(STOPS, beacon_mount=(-0.1, 0.0, yaw)))
    nominal = {
        **log.meta,
        "sensors": {"northstar": {"mount": {"x_m": -0.1, "y_m": 0.0, "theta_rad": 0.0}}},
    }
    blind = Log(nominal, log.streams)
    plain = make("ekf", blind)
    coloured = make("ekf_coloured", blind)
    _, dth_plain = _errors(localize(blind, plain), log.ground_truth)
    _, dth_col = _errors(localize(blind, coloured), log.ground_truth)
    off, sd = coloured.beacon_errors[5], math.sqrt(coloured.P[-1, -1])
    assert abs(off - yaw) < max(3 * sd, math.radians(1.0))
    assert np.sqrt(np.mean(dth_col**2)) < 0.5 * np.sqrt(np.mean(dth_plain**2))


def test_late_stamped_fixes_are_carried_forward():
    """Fixes stamped 0.1 s after the pose they show (Northstar's latency), at 0.4 m/s:
    4 cm of travel. Carried forward by dead reckoning they are as good as fresh ones."""
    cfg = replace(STOPS, speed_m_s=0.4, beacon_latency_s=0.1)
    log = matched_log(np.random.default_rng(17), cfg)
    fresh = matched_log(np.random.default_rng(17), replace(cfg, beacon_latency_s=0.0))
    rms = lambda e: float(np.sqrt(np.mean(e**2)))  # noqa: E731
    comp = rms(_errors(localize(log, "ekf"), log.ground_truth)[0])
    naive = rms(
        _errors(localize(log, "ekf", params=EKFParams(beacon_latency_s=0.0)), log.ground_truth)[0]
    )
    ideal = rms(_errors(localize(fresh, "ekf"), fresh.ground_truth)[0])
    assert comp < 1.1 * ideal
    assert naive > 1.3 * comp


@settings(max_examples=100, deadline=None)
@given(st.integers(1, 3), st.integers(0, 2**31), st.floats(1e-6, 1e3))
def test_small_inverse_by_cofactors(n, seed, scale):
    """The hand-written 1x1 to 3x3 inverse the update kernel uses, against the identity."""
    from indoorloc.fusion.ekf.kernels import _inverse as _inv_small

    A = np.random.default_rng(seed).normal(size=(n, n))
    S = scale * (A @ A.T + 0.1 * np.eye(n))
    cond = np.linalg.cond(S)
    assert np.abs(_inv_small(S) @ S - np.eye(n)).max() < 1e-12 * cond


def test_cli_localize_reads_the_landmark_map(tmp_path, cli):
    """``indoorloc localize`` with landmarks.csv in the log: the EKF uses the map."""
    from indoorloc.logs import write_log

    cfg = replace(STOPS, duration_s=20.0, beacon_period_s=0.0, landmark_period_s=0.2)
    log = matched_log(np.random.default_rng(6), cfg)
    d = write_log(log, tmp_path / "log")
    code, _, err = cli("localize", d, "--method", "ekf", "--out", tmp_path / "est.csv")
    assert code == 0, err
    est = pd.read_csv(tmp_path / "est.csv")
    err_m, _ = _errors(est, log.ground_truth)
    assert np.sqrt(np.mean(err_m**2)) < 0.04  # without the map: 0.056 m on this log


@settings(max_examples=10, deadline=None)
@given(st.floats(-math.pi, math.pi), st.floats(-5, 5), st.floats(-5, 5))
def test_estimate_turns_with_the_room(phi, tx, ty):
    """Move the whole room (truth, fixes, landmarks, projector, flip axis) by a rigid
    motion: the estimate moves with it and its covariance rotates, R P R^T."""
    cfg = replace(STOPS, duration_s=8.0, landmark_period_s=0.2, flip_prob=0.5)
    log = matched_log(np.random.default_rng(21), cfg)
    c, s = math.cos(phi), math.sin(phi)

    def move(xy):
        x, y = np.asarray(xy[0]), np.asarray(xy[1])
        return tx + c * x - s * y, ty + s * x + c * y

    streams = dict(log.streams)
    b = log.beacon.copy()
    b["x"], b["y"] = move((b.x, b.y))
    b["theta"] = np.angle(np.exp(1j * (b.theta + phi)))
    lm = log.landmarks.copy()
    lm["x"], lm["y"] = move((lm.x, lm.y))
    gt = log.ground_truth.copy()
    gt["x"], gt["y"] = move((gt.x, gt.y))
    gt["theta"] = np.angle(np.exp(1j * (gt.theta + phi)))
    moved = Log(log.meta, {**streams, "beacon": b, "landmarks": lm, "ground_truth": gt})
    base = EKFParams()
    turned = replace(
        base,
        flip_axis_rad=base.flip_axis_rad + phi,
        beacon=replace(base.beacon, origin_xy_m=tuple(float(v) for v in move((0.0, 0.0)))),
    )
    a = localize(log, make("ekf", log))
    est = make("ekf", moved, params=turned)
    m = localize(moved, est)
    ax, ay = move((a.x, a.y))
    assert np.abs(m.x - ax).max() < 1e-7 and np.abs(m.y - ay).max() < 1e-7
    assert np.abs(angle_diff(m.theta.to_numpy(), a.theta.to_numpy() + phi)).max() < 1e-7
    R = np.array([[c, -s], [s, c]])
    Pa = np.array([[a.cov_xx.iloc[-1], a.cov_xy.iloc[-1]], [a.cov_xy.iloc[-1], a.cov_yy.iloc[-1]]])
    Pm = np.array([[m.cov_xx.iloc[-1], m.cov_xy.iloc[-1]], [m.cov_xy.iloc[-1], m.cov_yy.iloc[-1]]])
    assert np.abs(Pm - R @ Pa @ R.T).max() < 1e-10


def test_reported_variances_are_used_when_present():
    """A log whose fixes carry var_x/var_y/var_theta: the filter uses them as R. Here they
    are the model's own values at the true position, so the estimate barely moves; made
    100 times larger, the filter leans on dead reckoning and its covariance grows."""
    cfg = replace(STOPS, write_variances=True)
    log = matched_log(np.random.default_rng(8), cfg)
    plain = Log(log.meta, {**log.streams, "beacon": log.beacon[["t", "x", "y", "theta"]]})
    a, b = localize(log, "ekf"), localize(plain, "ekf")
    # the model evaluated at the true rather than the predicted position: a few mm,
    # small beside the filter's own position sd
    assert np.abs(a.x - b.x).max() < 0.25 * np.sqrt(a.cov_xx).median()
    big = log.beacon.copy()
    big[["var_x", "var_y", "var_theta"]] *= 100.0
    c = localize(Log(log.meta, {**log.streams, "beacon": big}), "ekf")
    assert c.cov_xx.median() > 10 * a.cov_xx.median()


def test_without_a_gyro_the_wheels_steer_and_the_bias_stays_unknown():
    log = matched_log(np.random.default_rng(3), STOPS)
    no_gyro = Log(log.meta, {k: v for k, v in log.streams.items() if k != "gyro"})
    est = make("ekf", no_gyro)
    out = localize(no_gyro, est)
    err, _ = _errors(out, log.ground_truth)
    assert np.sqrt(np.mean(err**2)) < 0.05
    # the bias is not observed at all: its variance only grows by its random walk
    p = est.params
    grown = p.initial_bias_std_rad_s**2 + p.bias_rw_var_rad2_s3 * 60.0
    assert est.P[3, 3] == pytest.approx(grown, rel=1e-6)
