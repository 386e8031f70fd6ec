"""The compiled array path: runs of motion messages in one call, every block, the monitor.

:func:`~indoorloc.fusion.localize` hands an estimator with a ``run_stream`` each run of
consecutive motion messages at once (:meth:`EKF.runs`); the EKF's predictions and
updates are compiled kernels (:mod:`indoorloc.fusion.ekf.kernels`). Both must give what
the message-by-message replay and filterpy's EKF (``dense=True``) give.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
from synthetic import SyntheticRun, make_log

from indoorloc.experiments.consistent_filter import STOPS, held_out_log, matched_log
from indoorloc.fusion import DEFAULT_METHOD, localize, make
from indoorloc.fusion.base import COV_COLUMNS
from indoorloc.fusion.ekf import (
    EKF,
    SCALE_EKF_PARAMS,
    process_noise,
    unicycle_mean,
    unicycle_step,
)
from indoorloc.fusion.motion_input import MotionInput
from indoorloc.fusion.recommended import NORTHSTAR_BLOCKS
from indoorloc.fusion.smoother import smooth
from indoorloc.fusion.ukf import UKF, _state_mean
from indoorloc.geometry import wrap_angle
from indoorloc.logs import Log
from indoorloc.robot import PIONEER_3DX


def _one_at_a_time(est):
    """``est`` replayed message by message (no runs)."""
    est.run_stream = lambda *args: None
    return est


def _odd_wheels(log: Log, with_gyro: bool) -> Log:
    """``log`` with what the motion input must meet: a 2 s gap, stamps repeated, one
    sample not finite; without the gyro the wheel messages come in long runs."""
    w = log.wheels.copy()
    t = w.t.to_numpy().copy()
    t[30:-1:25] = t[29:-2:25]  # a stamp repeated
    w["t"] = t
    w = w[~((w.t > 4.0) & (w.t < 6.0))].reset_index(drop=True)
    col = "v_left" if "v_left" in w else "ticks_left"
    w[col] = w[col].astype(float)
    w.loc[len(w) // 2, col] = math.nan
    streams = {**log.streams, "wheels": w}
    if not with_gyro:
        streams.pop("gyro")
    return Log(log.meta, streams)


def _odometry(log: Log) -> Log:
    """``log`` with body velocities instead of wheel speeds."""
    w, half = log.wheels, 0.5 * PIONEER_3DX.wheelbase_m
    v = 0.5 * (w.v_left + w.v_right)
    omega = (w.v_right - w.v_left) / (2.0 * half)
    streams = {k: f for k, f in log.streams.items() if k != "wheels"}
    return Log(log.meta, {**streams, "odometry": w[["t"]].assign(v=v, omega=omega)})


@pytest.mark.parametrize("layout", ["speeds", "ticks", "odometry"])
@pytest.mark.parametrize("with_gyro", [False, True])
@pytest.mark.parametrize("blocks", [(), ("odometry_scales",)])
def test_runs_equal_the_message_by_message_replay(layout, with_gyro, blocks):
    run = SyntheticRun(wheel_layout="ticks" if layout == "ticks" else "speeds", beacon_every=5)
    log = make_log(run)
    log = _odometry(log) if layout == "odometry" else log
    if layout != "odometry":
        log = _odd_wheels(log, with_gyro)
    elif not with_gyro:
        log = Log(log.meta, {k: f for k, f in log.streams.items() if k != "gyro"})
    ests = [make("ekf", log, blocks=blocks), _one_at_a_time(make("ekf", log, blocks=blocks))]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # the sample that is not finite
        a, b = (localize(log, e) for e in ests)
    assert ests[0].run_stream() is not None and ests[1].run_stream() is None
    assert a.shape == b.shape and len(a) > 80
    assert np.abs(a.to_numpy() - b.to_numpy()).max() < 1e-12
    fast, slow = ests
    assert np.abs(fast.kf.x - slow.kf.x).max() < 1e-12
    assert np.abs(fast.P - slow.P).max() < 1e-15
    assert fast._travel_m == pytest.approx(slow._travel_m, abs=1e-12)
    assert [r[:2] for r in fast.nis_log] == [r[:2] for r in slow.nis_log]
    assert len(fast.rejected) == len(slow.rejected) == (layout != "odometry")


def _with_reference_filter(rec):
    """The recommended estimator ``rec`` with its filter run through filterpy."""
    f = rec.filter
    ref = EKF(rec.robot, rec.meta, f.params, f.landmarks, blocks=[b.params for b in f.blocks],
              dense=True)  # fmt: skip
    ref.name = f.name
    rec.filter, rec.late, rec.rejected = ref, ref.late, ref.rejected
    return rec


def _kidnapped_northstar_log() -> Log:
    """Northstar fixes and landmarks, carried away at 20 s, a wheel gap at 40 s."""
    cfg = replace(STOPS, duration_s=60.0, kidnap_at_s=20.0, landmark_period_s=0.5,
                  beacon_latency_s=0.05)  # fmt: skip
    log = matched_log(np.random.default_rng(3), cfg)
    w = log.wheels
    gap = (w.t > 40.0) & (w.t < 41.5)
    return Log(log.meta, {**log.streams, "wheels": w[~gap].reset_index(drop=True)})


@pytest.mark.parametrize(
    "log_fn",
    [_kidnapped_northstar_log, lambda: held_out_log(1, duration_s=120.0)],
    ids=["northstar", "landmarks"],
)
def test_the_default_equals_its_filter_through_filterpy(log_fn):
    """The recommended estimator with every block it chose on (Northstar's
    odometry_scales, beacon_errors, beacon_geometry, fix_thinning with a fix latency;
    the laser's odometry_scales, range_scale and landmark_yaw), its health monitor's inflations and
    resets included: compiled runs and kernels give filterpy's estimates to 1e-9."""
    log = log_fn()
    fast = make(DEFAULT_METHOD, log)
    ref = _with_reference_filter(make(DEFAULT_METHOD, log))
    assert fast.filter.run_stream(fast.streams_available) == "wheels"
    assert ref.run_stream() is None and ref.filter.filterpy and not fast.filter.filterpy
    a, b = localize(log, fast), localize(log, ref)
    assert len(a) == len(b) > 1000
    assert (a["health"] == b["health"]).all()
    num = [c for c in a.columns if c != "health"]
    assert np.abs(a[num].to_numpy() - b[num].to_numpy()).max() < 1e-9
    assert np.abs(fast.filter.kf.x - ref.filter.kf.x).max() < 1e-9
    assert [(e.t_s, e.action) for e in fast.monitor.events] == [
        (e.t_s, e.action) for e in ref.monitor.events
    ]
    if log.beacon is not None:
        assert fast.blocks == NORTHSTAR_BLOCKS
        assert fast.filter.resets >= 1 and fast.filter.fixes_skipped > 0
        assert (a["health"] == "reset").any()
    else:
        assert fast.blocks == ("odometry_scales", "range_scale", "landmark_yaw")


def test_the_default_inflates_alike_on_both_paths():
    """A kidnapping seen only by landmarks: the monitor inflates (no fix to reset to),
    on the compiled path as through filterpy."""
    cfg = replace(STOPS, duration_s=60.0, kidnap_at_s=20.0, kidnap_to=(1.5, 1.0, 0.5),
                  beacon_period_s=0.0, landmark_period_s=0.2)  # fmt: skip
    log = matched_log(np.random.default_rng(0), cfg)
    fast = make(DEFAULT_METHOD, log)
    ref = _with_reference_filter(make(DEFAULT_METHOD, log))
    a, b = localize(log, fast), localize(log, ref)
    assert (a["health"] == "inflated").sum() >= 1
    assert (a["health"] == b["health"]).all()
    num = [c for c in a.columns if c != "health"]
    assert np.abs(a[num].to_numpy() - b[num].to_numpy()).max() < 1e-9


def test_a_run_of_samples_is_the_samples_one_by_one():
    """MotionInput.run over a stream's samples gives the steps of wheels() then step()."""
    log = make_log(SyntheticRun(wheel_layout="ticks"))
    w = log.wheels
    data = {c: w[c].to_numpy() for c in w.columns}
    rows = w.to_dict("records")
    one, batch = MotionInput(PIONEER_3DX), MotionInput(PIONEER_3DX)
    for m in (one, batch):
        m.reset(0.0)
        m.wheels(rows[0]["t"], rows[0])  # the first count: a reference only
    expected = []
    for r in rows[1:]:
        one.wheels(r["t"], r)
        expected.append(one.step(r["t"]))
    samples = batch.samples("wheels", data)
    n, steps = batch.run(samples, 1, len(rows))
    assert n == len(rows) - 1
    got = np.column_stack(steps[:5])
    assert np.array_equal(got, np.array(expected, dtype=float))
    assert batch.t_sample_s == one.t_sample_s and batch._t_step == one._t_step
    assert (batch.v_m_s, batch.w_rad_s, batch._ticks) == (one.v_m_s, one.w_rad_s, one._ticks)


@pytest.mark.parametrize("gyro", [False, True])
def test_the_compiled_ukf_prediction_is_the_sigma_point_prediction(gyro):
    """kernels.ukf_predict against filterpy's sigma points moved by unicycle_mean, their
    circular mean and wrapped spread, plus process_noise: near the heading's wrap."""
    ukf = UKF()
    ukf.start(0.0, (0.3, -0.2, 3.1))
    A = np.random.default_rng(1).normal(size=(4, 4))
    ukf.kf.P = 1e-3 * (A @ A.T + np.eye(4))
    ukf.kf.x[3] = 0.01
    x, P = ukf.kf.x.copy(), ukf.kf.P.copy()
    dt, dP, w, q_th = 0.02, 0.004, 0.8, 1e-6
    pts = ukf.kf.points_fn
    sig = unicycle_mean(pts.sigma_points(x, P), dt, dP, w, gyro)
    mean = _state_mean(sig, pts.Wm)
    d = sig - mean
    d[:, 2] = wrap_angle(d[:, 2])
    x_new, _, g_th = unicycle_step(x, dt, dP, w, gyro)
    P_ref = (d * pts.Wc[:, None]).T @ d + process_noise(ukf.params, x, x_new, dt, dP, q_th, g_th)
    ukf._predict(dt, dP, w, gyro, q_th)
    assert abs(wrap_angle(ukf.kf.x[2] - mean[2])) < 1e-12
    assert np.abs(ukf.kf.x[[0, 1, 3]] - mean[[0, 1, 3]]).max() < 1e-12
    assert np.abs(ukf.kf.P - 0.5 * (P_ref + P_ref.T)).max() < 1e-14


def test_the_ukf_runs_equal_its_message_by_message_replay():
    log = held_out_log(2, duration_s=60.0)
    fast, slow = make("ukf", log), _one_at_a_time(make("ukf", log))
    a, b = localize(log, fast), localize(log, slow)
    assert fast.run_stream() == "wheels" and len(a) == len(b) > 1000
    assert np.abs(a.to_numpy() - b.to_numpy()).max() < 1e-12


def _filterpy_update(self, t_s, stream, z, R, hx, angles):
    """UKF._ukf_update through filterpy's ``UnscentedKalmanFilter.update`` and its
    ``unscented_transform`` (sigma points one by one through ``hx``): the reference of
    kernels.ukf_update."""
    from filterpy.kalman import unscented_transform

    kf, idx = self.kf, np.flatnonzero(angles)

    def residual(a, b):
        d = np.subtract(a, b)
        d[idx] = wrap_angle(d[idx])
        return d

    def mean(sigmas, Wm):
        m = Wm @ sigmas
        for i in idx:
            m[i] = math.atan2(Wm @ np.sin(sigmas[:, i]), Wm @ np.cos(sigmas[:, i]))
        return m

    kf.sigmas_f = kf.points_fn.sigma_points(kf.x, kf.P)
    sig_h = np.atleast_2d([hx(s) for s in kf.sigmas_f])
    zp, S = unscented_transform(sig_h, kf.Wm, kf.Wc, R, mean, residual)
    y = residual(z, zp)
    nis = float(y @ np.linalg.solve(S, y))
    ok = nis <= self._gates[len(z)]
    self.nis_log.append((t_s, stream, nis, len(z), ok))
    if ok:
        kf.z_mean, kf.residual_z = mean, residual
        kf.update(np.asarray(z, dtype=float), R=R, hx=hx)
        kf.P = 0.5 * (kf.P + kf.P.T)
    return ok


def test_the_compiled_ukf_update_is_filterpys():
    """kernels.ukf_update against filterpy's update over a log with every update the
    UKF makes (beacon fixes with and without their heading, flips, a kidnapping and
    its resets, landmarks, zero-rate gyro updates at the stops): the same to 1e-9."""
    log = _kidnapped_northstar_log()
    fast, ref = make("ukf", log), make("ukf", log)
    ref._ukf_update = _filterpy_update.__get__(ref)
    a, b = localize(log, fast), localize(log, ref)
    assert len(a) == len(b) > 1000
    assert np.abs(a.to_numpy() - b.to_numpy()).max() < 1e-9
    nis_a, nis_b = fast.nis_frame(), ref.nis_frame()
    assert set(nis_a.stream) == {"beacon", "landmark_obs", "gyro"}
    assert set(nis_a.dof) == {1, 2, 3} and fast.resets >= 1 and fast.flips >= 1
    assert (nis_a.accepted == nis_b.accepted).all()
    assert np.abs(nis_a.nis - nis_b.nis).max() < 1e-9 * max(1.0, nis_b.nis.abs().max())


def _rts_reference(est) -> np.ndarray:
    """The RTS recursion in numpy over the steps ``est`` recorded (Bar-Shalom Sec. 8.6)."""
    t, x, P, F = (np.concatenate([np.asarray(c[k]) for c in est.recorded]) for k in range(4))
    post_x = [*x[1:, 0], est.kf.x]
    post_P = [*P[1:, 0], est.kf.P]
    xs, Ps = post_x[-1].copy(), post_P[-1].copy()
    out = np.empty((len(t), 10))
    for j in range(len(t) - 1, -1, -1):
        if j < len(t) - 1:
            C = np.linalg.solve(P[j + 1, 1], F[j + 1] @ post_P[j]).T
            d = xs - x[j + 1, 1]
            d[2] = wrap_angle(d[2])
            xs = post_x[j] + C @ d
            xs[2] = wrap_angle(xs[2])
            Ps = post_P[j] + C @ (Ps - P[j + 1, 1]) @ C.T
            Ps = 0.5 * (Ps + Ps.T)
        out[j] = (t[j], *xs[:3], Ps[0, 0], Ps[0, 1], Ps[0, 2], Ps[1, 1], Ps[1, 2], Ps[2, 2])
    return out


def test_the_smoother_equals_the_rts_recursion_over_filterpy_steps():
    """smooth() records the steps on the compiled runs and smooths in a kernel: the same
    as the recursion in numpy over steps recorded through filterpy, message by message."""
    log = held_out_log(3, duration_s=60.0)
    ref = EKF(log.robot, log.meta, SCALE_EKF_PARAMS, log.landmarks, blocks=("odometry_scales",),
              dense=True)  # fmt: skip
    ref.recorded = []
    localize(log, ref)
    want = pd.DataFrame(_rts_reference(ref), columns=["t", "x", "y", "theta", *COV_COLUMNS])
    want = want.drop_duplicates("t", keep="last").reset_index(drop=True)
    got = smooth(log, "ekf_scale")
    assert len(got) == len(want) > 2000
    assert np.abs(got.to_numpy() - want.to_numpy()).max() < 1e-9
    online = localize(log, "ekf_scale")
    assert got.cov_xx.mean() < online.cov_xx.mean()  # both sides of every sighting
