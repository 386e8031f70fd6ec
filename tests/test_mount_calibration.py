"""A fix camera's mount and clock offset from marker sightings and odometry alone
(:mod:`indoorloc.calibration.mount`), on synthetic logs whose mount is known."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from indoorloc.calibration.mount import (
    MountCalibration,
    apply_mount,
    calibrate_mount,
    odometry_track,
    sensor_track,
)
from indoorloc.fusion import make
from indoorloc.geometry import compose, inverse
from indoorloc.logs import Log

DT_S = 0.1


def synthetic_log(mount, delay_s=0.0, seed=0, duration_s=240.0, rel_std_per_m=0.004):
    """A robot driving and turning left and right among 16 markers, its camera at ``mount``.

    The camera (field of view +-35 deg, 0.5-4 m) sees each marker every 0.1 s, its
    position noisy by ``rel_std_per_m`` x range (per axis); a sighting taken at ``t`` is
    stamped ``t + delay_s``. Odometry reports each 0.1 s interval's speed and yaw rate
    with white noise (1 cm/s, 0.01 rad/s).
    """
    rng = np.random.default_rng(seed)
    n = int(duration_s / DT_S)
    t = np.arange(n + 1) * DT_S
    k = np.arange(n)
    # speed and turn change every few seconds: a clock offset shows only where they change
    v = 0.25 + 0.15 * np.sin(2 * np.pi * k * DT_S / 10.0)
    w = 0.1 + 0.5 * np.sign(np.sin(2 * np.pi * k * DT_S / 8.0)) + 0.2 * np.sin(0.21 * k * DT_S)
    odo_true = pd.DataFrame({"t": t, "v": np.r_[0.0, v], "omega": np.r_[0.0, w]})
    base = odometry_track(odo_true)
    markers = np.column_stack(
        [rng.uniform(-6, 6, 16), rng.uniform(-6, 6, 16), rng.uniform(-np.pi, np.pi, 16)]
    )
    cam = compose(base, np.asarray(mount, dtype=float))
    rows = []
    for i in range(0, n + 1):
        for mid, m in enumerate(markers):
            rel = compose(inverse(cam[i]), m)
            r = math.hypot(rel[0], rel[1])
            if 0.5 < r < 4.0 and abs(math.atan2(rel[1], rel[0])) < math.radians(35):
                rel[:2] += rng.normal(0.0, rel_std_per_m * r, 2)
                fix = compose(m, inverse(rel))
                rows.append((t[i] + delay_s, *fix, mid, r, *rel))
    beacon = pd.DataFrame(
        rows, columns=["t", "x", "y", "theta", "beacon_id", "range", "rel_x", "rel_y", "rel_theta"]
    ).sort_values("t", kind="stable")
    odometry = odo_true.iloc[1:].copy()
    odometry["v"] += rng.normal(0.0, 0.01, n)
    odometry["omega"] += rng.normal(0.0, 0.01, n)
    truth = pd.DataFrame({"t": t, "x": base[:, 0], "y": base[:, 1], "theta": base[:, 2]})
    meta = {"format_version": 1, "source": {"beacon_mount_stated": False}}
    return Log(meta, {"odometry": odometry, "beacon": beacon, "ground_truth": truth})


@pytest.mark.parametrize(
    "mount", [(-0.12, 0.03, 0.04), (0.0, 0.0, 0.0), (0.2, -0.05, -0.03)], ids=str
)
def test_the_mount_is_recovered_from_the_sightings(mount):
    cal = calibrate_mount(synthetic_log(mount))
    err = np.array(cal.mount) - mount
    # 0.4 % of range per axis at ~2 m is 8 mm per sighting, some 2000 pairs of them, but
    # the lever arm shows only through the turn within a pair (a few degrees): a formal
    # std near a centimetre and 7 mrad, and the error inside 3 of them
    assert cal.std[0] < 0.012 and cal.std[1] < 0.008 and cal.std[2] < 0.01, cal.std
    assert np.all(np.abs(err) < 3.0 * np.array(cal.std)), (err, cal.std)
    assert abs(cal.delay_s) <= 0.02  # no clock offset in this log
    assert abs(cal.speed_scale - 1.0) < 0.01 and abs(cal.yaw_scale - 1.0) < 0.01


def test_a_clock_offset_is_found_and_does_not_leak_into_the_mount():
    mount = (-0.12, 0.03, 0.04)
    cal = calibrate_mount(synthetic_log(mount, delay_s=0.1, seed=1))
    assert abs(cal.delay_s - 0.1) <= 0.021  # the grid's step
    err = np.array(cal.mount) - mount
    assert np.all(np.abs(err) < 3.0 * np.array(cal.std)), (err, cal.std)
    # the turns reverse every 4 s at 1 rad/s: a 0.1 s offset swings a marker 2 m ahead
    # by centimetres there, which a fit held at zero delay cannot explain
    held = calibrate_mount(synthetic_log(mount, delay_s=0.1, seed=1), delays_s=[0.0])
    assert held.residual_m > 1.05 * cal.residual_m


def test_half_a_log_still_calibrates_and_too_few_pairs_are_refused():
    mount = (-0.12, 0.03, 0.04)
    log = synthetic_log(mount)
    half = calibrate_mount(log, t_range_s=(0.0, 120.0))
    assert half.pairs < calibrate_mount(log).pairs
    err = np.array(half.mount) - mount
    assert np.all(np.abs(err) < 3.0 * np.array(half.std)), (err, half.std)
    with pytest.raises(ValueError, match="too few"):
        calibrate_mount(log, t_range_s=(0.0, 1.0))
    no_marker = Log(log.meta, {**log.streams, "beacon": log.beacon.drop(columns="rel_x")})
    with pytest.raises(ValueError, match="rel_x"):
        calibrate_mount(no_marker)


def _cal(mount, delay_s=0.0):
    return MountCalibration(*mount, (0.0, 0.0, 0.0), delay_s, 1.0, 1.0, 100, 0.01)


def test_apply_mount_is_what_the_filter_reads_and_aligns_the_clock_causally():
    log = synthetic_log((0.0, 0.0, 0.0), duration_s=20.0)
    out = apply_mount(log, _cal((-0.1, 0.02, 0.03), delay_s=-0.04), align_clock=True)
    assert make("ekf_scale", out).beacon_mount == pytest.approx((-0.1, 0.02, 0.03))
    # the odometry is the late one: every fix held 0.04 s, none moved earlier
    assert np.allclose(out.beacon["t"] - log.beacon["t"], 0.04)
    late = apply_mount(log, _cal((-0.1, 0.02, 0.03), delay_s=0.06), align_clock=True)
    assert make("ekf", late).beacon_latency_s == pytest.approx(0.06)
    assert np.array_equal(late.beacon["t"], log.beacon["t"])
    assert log.meta.get("sensors") is None  # the input log is left alone


@settings(max_examples=40, deadline=None)
@given(
    pose=st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(-3.1, 3.1)),
    mount=st.tuples(st.floats(-0.3, 0.3), st.floats(-0.3, 0.3), st.floats(-0.5, 0.5)),
    seed=st.integers(0, 1000),
)
def test_sensor_track_moves_pose_and_covariance_through_the_mount(pose, mount, seed):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(3, 3)) * [0.05, 0.05, 0.1]
    P = A @ A.T + 1e-6 * np.eye(3)
    cov = {"cov_xx": P[0, 0], "cov_xy": P[0, 1], "cov_xt": P[0, 2], "cov_yy": P[1, 1],
           "cov_yt": P[1, 2], "cov_tt": P[2, 2]}  # fmt: skip
    est = pd.DataFrame([{"t": 0.0, "x": pose[0], "y": pose[1], "theta": pose[2], **cov}])
    out = sensor_track(est, mount).iloc[0]
    assert np.allclose(out[["x", "y", "theta"]].to_numpy(float), compose(pose, mount))
    # against the finite-difference Jacobian of the composition
    J = np.zeros((3, 3))
    for k in range(3):
        d = np.zeros(3)
        d[k] = 1e-6
        J[:, k] = (compose(np.add(pose, d), mount) - compose(np.subtract(pose, d), mount)) / 2e-6
    want = J @ P @ J.T
    got = np.array(
        [[out.cov_xx, out.cov_xy, out.cov_xt], [out.cov_xy, out.cov_yy, out.cov_yt],
         [out.cov_xt, out.cov_yt, out.cov_tt]]
    )  # fmt: skip
    assert np.abs(got - want).max() < 1e-8
