"""The thesis's estimators: dead reckoning, gyrodometry (KF and switching), Northstar,
methods one and two; and the online contract (batch == online, late and NaN messages)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from filterpy.kalman import KalmanFilter
from hypothesis import given, settings
from hypothesis import strategies as st
from synthetic import SyntheticRun, make_log, pose_error, truth

from indoorloc.experiments.fusion_thesis import (
    THESIS_METHODS,
    gyro_bias_calibration,
    thesis_calibration,
    with_wheel_slip,
)
from indoorloc.fusion import localize, make
from indoorloc.fusion.gyrodometry import (
    GyroAverager,
    ThesisKFParams,
    ThesisRateFilter,
    gyro_sampling,
    steady_state_gain,
)
from indoorloc.fusion.odometry import Calibration
from indoorloc.logs import Log, Message

# one left loop (four quarter turns): a wheelbase error shows as 3 % of 2 pi in heading
LOOP = tuple(seg for _ in range(4) for seg in ((0.2, 0.0, 5.0), (0.1, math.pi / 2 / 5.0, 5.0)))


def errors(log: Log, est: pd.DataFrame) -> np.ndarray:
    gt = log.ground_truth.set_index("t").loc[est["t"]]
    return pose_error(est[["x", "y", "theta"]].to_numpy(), gt[["x", "y", "theta"]].to_numpy())


def odometry_log(run: SyntheticRun) -> Log:
    """The run's wheels replaced by the body velocity a robot computes from them."""
    log = make_log(run)
    w = log.streams.pop("wheels")
    d = run.nominal.wheelbase_m
    log.streams["odometry"] = pd.DataFrame(
        {"t": w.t, "v": (w.v_left + w.v_right) / 2, "omega": (w.v_right - w.v_left) / d}
    )
    return log


# --- dead reckoning -----------------------------------------------------------------


@settings(max_examples=25, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(-0.5, 0.8), st.floats(-1.5, 1.5), st.integers(1, 30).map(lambda n: n / 10)
        ),
        min_size=1,
        max_size=5,
    ),
    st.tuples(st.floats(-2, 2), st.floats(-2, 2), st.floats(-3.1, 3.1)),
)
def test_dead_reckoning_is_exact_on_noiseless_wheel_speeds(segments, pose0):
    log = make_log(SyntheticRun(segments=tuple(segments), pose0=pose0, beacon_every=0))
    e = errors(log, localize(log, "odometry"))
    assert e.max() < 1e-9


def test_dead_reckoning_from_body_velocity_is_exact():
    log = odometry_log(SyntheticRun(segments=LOOP))
    assert errors(log, localize(log, "odometry")).max() < 1e-9


def test_dead_reckoning_from_ticks_is_within_one_tick():
    # counts are rounded: the error stays within about one tick (16 um) and never grows
    run = SyntheticRun(segments=LOOP, wheel_layout="ticks")
    log = make_log(run)
    e = errors(log, localize(log, "odometry"))
    tick_m = run.nominal.metres_per_tick
    assert e[:, 0].max() < 2 * tick_m
    assert e[:, 1].max() < 2 * tick_m / run.nominal.wheelbase_m


def test_wheels_are_preferred_to_odometry_when_both_are_logged():
    run = SyntheticRun(segments=LOOP, true_wheelbase_m=0.33 * 1.03)
    log = make_log(run)
    # a body-velocity stream that is plainly wrong: it must be ignored
    log.streams["odometry"] = pd.DataFrame(
        {"t": log.wheels.t, "v": 2.0 * log.wheels.v_left, "omega": 0.0}
    )
    est = make("odometry", log)
    localize(log, est)
    assert est.motion.stream == "wheels"


def test_uncalibrated_heading_error_is_the_wheelbase_error_and_calibration_removes_it():
    run = SyntheticRun(segments=LOOP, true_wheelbase_m=0.33 * 1.03)
    log = make_log(run)
    raw = errors(log, localize(log, "odometry"))
    # Eq. 7 with the nominal D turns 3 % too far: 0.03 * 2 pi after the loop
    assert raw[-1, 1] == pytest.approx(0.03 * 2 * math.pi, rel=1e-9)
    log.meta["calibration"] = {"epsilon": 1.03}
    assert errors(log, localize(log, "calibrated_odometry")).max() < 1e-9


def test_wheel_diameter_corrections_make_dead_reckoning_exact_again():
    run = SyntheticRun(segments=LOOP, true_left_scale=0.995, true_right_scale=1.005)
    log = make_log(run)
    assert errors(log, localize(log, "calibrated_odometry")).max(0)[0] > 0.05
    log.meta["calibration"] = {"c_left": 0.995, "c_right": 1.005}
    assert errors(log, localize(log, "calibrated_odometry")).max() < 1e-9


def test_calibration_table_errors_name_the_field():
    with pytest.raises(ValueError, match=r"calibration\.epsilonn: unknown field.*'epsilon'"):
        Calibration.from_meta({"calibration": {"epsilonn": 1.0}})
    with pytest.raises(ValueError, match=r"calibration\.c_left: must be positive"):
        Calibration.from_meta({"calibration": {"c_left": -1.0}})
    with pytest.raises(ValueError, match=r"calibration\.gyro_scale: must be a number"):
        Calibration.from_meta({"calibration": {"gyro_scale": True}})
    c = Calibration(epsilon=1.02, gyro_bias_rad_s=-0.004)
    assert Calibration.from_meta({"calibration": c.to_meta()}) == c
    assert c.gyro_rate(0.1) == pytest.approx((0.1 + 0.004) / 1.0)


# --- gyrodometry --------------------------------------------------------------------


def test_thesis_rate_filter_matches_filterpy_with_the_printed_matrices():
    rng = np.random.default_rng(1)
    d_m = 0.33 * 1.02
    ours = ThesisRateFilter(d_m)
    ref = KalmanFilter(dim_x=3, dim_z=3)
    d_mm = d_m / 1e-3
    ref.F = np.array([[1, 0, 0], [0, 1, 0], [-1 / d_mm, 1 / d_mm, 0]], dtype=float)
    ref.H = np.eye(3)
    ref.Q = np.diag([1.5, 1.5, 1e-4])
    ref.R = np.diag([0.952, 0.952, 1e-5])
    ref.P = ref.Q.copy()
    ref.x = np.zeros((3, 1))
    for _ in range(200):
        v_l, v_r, w = rng.normal(0.2, 0.05), rng.normal(0.2, 0.05), rng.normal(0, 0.3)
        ours.step(v_l, v_r, w)
        ref.predict()
        ref.update(np.array([v_l / 1e-3, v_r / 1e-3, w]))
        assert np.abs(ours.x - ref.x.ravel()).max() < 1e-9
        assert np.abs(ours.P - ref.P).max() < 1e-12


def test_thesis_rate_filter_blends_mostly_gyro_into_the_yaw_rate():
    # A predicts the yaw rate from the wheels, the gyro corrects it with the gain K[2, 2]:
    # R's 1e-5 (rad/s)^2 against Q's 1e-4 makes that gain about 0.9
    f = ThesisRateFilter(0.33)
    for _ in range(100):
        f.step(0.2, 0.2, 0.1)  # wheels say straight, the gyro says 0.1 rad/s
    _, yaw = f.step(0.2, 0.2, 0.1)
    assert 0.85 < f.K[2, 2] < 0.95
    assert 0.085 < yaw < 0.095


@pytest.mark.parametrize("q33", [1e-4, 1.0])
def test_steady_state_gain_is_where_the_filter_settles(q33):
    params = ThesisKFParams(q_diag=(1.5, 1.5, q33))
    K, _ = steady_state_gain(0.33, params)
    f = ThesisRateFilter(0.33, params)
    for _ in range(300):
        f.step(0.2, 0.25, 0.1)
    assert np.abs(f.K - K).max() < 1e-10


def test_gyrodometry_removes_the_heading_drift_of_a_wheelbase_error():
    run = SyntheticRun(
        segments=LOOP,
        true_wheelbase_m=0.33 * 1.03,
        gyro_bias_rad_s=math.radians(0.3),
        gyro_noise_rad_s=0.002,
    )
    log = make_log(run, seed=3)
    # the bias calibrated to the thesis's accuracy target (0.02 deg/s off)
    log.meta["calibration"] = {"gyro_bias_rad_s": math.radians(0.3 - 0.02)}
    odo = errors(log, localize(log, "odometry"))
    gyro = errors(log, localize(log, "gyrodometry"))
    assert odo[-1, 1] > 0.18  # 3 % of a full turn
    # what is left: 0.02 deg/s over the 40 s run (0.014 rad), and the ~8 % of the
    # wheels' yaw rate that the filter blends in (A's last row, K[2, 2] ~ 0.92)
    assert gyro[-1, 1] < 0.2 * odo[-1, 1]
    assert gyro[:, 0].mean() < 0.2 * odo[:, 0].mean()


def test_switching_uses_the_gyro_only_at_bumps():
    bumps = ((60, 0.02), (130, -0.015))  # one wheel slips 2 cm and 1.5 cm in one sample
    run = SyntheticRun(
        segments=LOOP,
        gyro_bias_rad_s=0.005,
        gyro_noise_rad_s=0.002,
        bumps=bumps,
    )
    log = make_log(run, seed=4)
    log.meta["calibration"] = {"gyro_bias_rad_s": 0.005}
    est = make("gyrodometry_switching", log)
    out = localize(log, est)
    t, *_ = truth(run)
    assert est.switched_t_s == pytest.approx([t[k + 1] for k, _ in bumps])
    odo = errors(log, localize(log, "calibrated_odometry"))
    sw = errors(log, out)
    slip_rad = (0.02 - 0.015) / run.nominal.wheelbase_m
    assert odo[-1, 1] == pytest.approx(slip_rad, rel=0.05)
    assert sw[-1, 1] < 0.1 * odo[-1, 1]


def test_switching_without_bumps_is_calibrated_odometry():
    run = SyntheticRun(segments=LOOP, gyro_bias_rad_s=0.005, gyro_noise_rad_s=0.002)
    log = make_log(run, seed=5)
    log.meta["calibration"] = {"gyro_bias_rad_s": 0.005}
    est = make("gyrodometry_switching", log)
    a = localize(log, est)
    b = localize(log, "calibrated_odometry")
    assert est.switched_t_s == []
    np.testing.assert_array_equal(a[["x", "y", "theta"]], b[["x", "y", "theta"]])


def test_instantaneous_gyro_samples_give_the_exact_mean_over_a_ramp():
    # a yaw rate ramping linearly, sampled at instants: the trapezoid is exact
    cal = Calibration(gyro_bias_rad_s=0.01, gyro_scale=1.02)
    avg = GyroAverager(cal, "instant")
    avg.reset(0.0)

    def rate(t):
        return 0.2 + 0.5 * t

    avg.add(0.0, 1.02 * rate(0.0) + 0.01)
    avg.take()  # the reset instant itself covers no time
    for k in range(1, 20):
        t0, t1 = 0.1 * (k - 1), 0.1 * k
        avg.add(t1, 1.02 * rate(t1) + 0.01)
        assert avg.take() == pytest.approx(rate(0.5 * (t0 + t1)), rel=1e-12)
    with pytest.raises(ValueError, match=r"sensors\.gyro\.sampling: must be one of"):
        gyro_sampling({"sensors": {"gyro": {"sampling": "mean"}}})
    assert gyro_sampling({}) == "instant"


# --- Northstar and the two methods ----------------------------------------------------


def test_northstar_window_is_the_mean_of_the_last_n_fixes_through_the_mount():
    run = SyntheticRun(segments=LOOP, beacon_noise_m=0.05, beacon_noise_rad=0.03)
    log = make_log(run, seed=6)
    mount = np.array([-0.10, 0.02, 0.0])
    log.meta["sensors"] = {
        "beacon": {"mount": dict(zip(("x_m", "y_m", "theta_rad"), mount, strict=True))}
    }
    # the fixes are the detector's: the base pose seen through the mount
    b = log.beacon
    c, s = np.cos(b.theta), np.sin(b.theta)
    base = b[["x", "y"]].to_numpy()
    log.streams["beacon"] = b.assign(
        x=base[:, 0] + c * mount[0] - s * mount[1], y=base[:, 1] + s * mount[0] + c * mount[1]
    )
    est = localize(log, "northstar", window_n=5)
    k = 37
    np.testing.assert_allclose(est[["x", "y"]].iloc[k], base[k - 4 : k + 1].mean(0), atol=1e-12)
    th = b.theta.to_numpy()[k - 4 : k + 1]
    assert est.theta.iloc[k] == pytest.approx(math.atan2(np.sin(th).sum(), np.cos(th).sum()))


def _line_log(out_m=3.0, back=False, **kw):
    segs = [(0.1, 0.0, out_m / 0.1)]
    if back:
        segs += [(0.0, math.pi / 5, 5.0), (0.1, 0.0, out_m / 0.1)]
    return make_log(SyntheticRun(segments=tuple(segs), **kw), seed=7)


def test_method1_switches_to_gyrodometry_at_two_metres_and_back():
    log = _line_log(back=True)
    est = make("method1", log, window_n=1)
    out = localize(log, est)
    t = log.ground_truth.t.to_numpy()
    x = log.ground_truth.x.to_numpy()
    t_out = t[np.argmax(np.hypot(x, log.ground_truth.y) > 2.0)]
    assert len(est.switch_t_s) == 2
    assert t_out <= est.switch_t_s[0] <= t_out + 0.1 + 1e-9
    # inside 2 m with perfect fixes, the output is the truth
    inside = out.t < t_out - 0.2
    assert errors(log, out[inside]).max() < 1e-9


def test_method1_ignores_northstar_beyond_two_metres():
    clean = _line_log()
    noisy = _line_log()
    b = noisy.beacon
    far = np.hypot(b.x, b.y) > 2.3
    noisy.streams["beacon"] = b.assign(x=b.x.where(~far, b.x + 0.5))
    a = localize(clean, "method1", window_n=1)
    c = localize(noisy, "method1", window_n=1)
    np.testing.assert_array_equal(a[["x", "y", "theta"]], c[["x", "y", "theta"]])
    # ... and northstar alone does not
    assert (localize(noisy, "northstar", window_n=1).x - a.x).abs().max() > 0.4


def test_method2_beats_method1_and_keeps_a_proper_covariance():
    run = SyntheticRun(
        segments=(
            (0.1, 0.0, 15.0),
            (0.1, math.pi / 2 / 5, 5.0),
            (0.1, 0.0, 15.0),
            (0.1, math.pi / 5, 5.0),
            (0.1, 0.0, 25.0),
        ),
        true_wheelbase_m=0.33 * 1.03,
        gyro_bias_rad_s=math.radians(0.3),
        gyro_noise_rad_s=0.003,
        beacon_noise_m=0.04,
        beacon_noise_rad=math.radians(4),
        beacon_noise_per_m=0.02,
    )
    ate = {}
    for seed in range(3):
        log = make_log(run, seed=seed)
        log.meta["calibration"] = {"epsilon": 1.03, "gyro_bias_rad_s": math.radians(0.3)}
        for m in ("method1", "method2"):
            e = errors(log, localize(log, m))
            ate.setdefault(m, []).append(np.sqrt(np.mean(e[:, 0] ** 2)))
        est = make("method2", log)
        localize(log, est)
        assert est.fixes_used > 0
        assert np.allclose(est.P, est.P.T)
        assert np.linalg.eigvalsh(est.P).min() > 0
    assert np.mean(ate["method2"]) < 0.6 * np.mean(ate["method1"])


# --- the online contract ----------------------------------------------------------------


def _noisy_log():
    run = SyntheticRun(
        segments=LOOP,
        gyro_bias_rad_s=0.004,
        gyro_noise_rad_s=0.002,
        beacon_every=3,
        beacon_noise_m=0.03,
        wheel_layout="ticks",
    )
    return make_log(run, seed=8)


def _replay(log, method, messages):
    est = make(method, log)
    t0 = log.ground_truth.t.iloc[0]
    est.start(t0, log.ground_truth[["x", "y", "theta"]].iloc[0].to_numpy())
    for msg in messages:
        est.process(msg)
    return est


@pytest.mark.parametrize("method", THESIS_METHODS)
def test_online_equals_batch_exactly(method):
    log = _noisy_log()
    batch = localize(log, method)
    est = make(method, log)
    t0 = log.ground_truth.t.iloc[0]
    est.start(t0, log.ground_truth[["x", "y", "theta"]].iloc[0].to_numpy())
    rows = {}
    from indoorloc.fusion.base import replay_order

    for msg in log.messages(replay_order(est)):
        if est.process(msg):
            rows[msg.t_s] = (msg.t_s, *est.pose, *est.cov[np.triu_indices(3)])
    online = np.array(list(rows.values()))
    np.testing.assert_array_equal(online, batch.to_numpy())


@pytest.mark.parametrize("method", ["calibrated_odometry", "gyrodometry", "method2"])
def test_late_messages_are_counted_and_skipped(method):
    log = _noisy_log()
    msgs = list(log.messages(("gyro", "wheels", "beacon")))
    k = next(i for i, m in enumerate(msgs) if m.stream == "wheels" and i > 100)
    late = msgs[k]
    # the same message delivered three messages too late
    shuffled = [*msgs[:k], *msgs[k + 1 : k + 4], late, *msgs[k + 4 :]]
    dropped = [*msgs[:k], *msgs[k + 1 :]]
    a = _replay(log, method, shuffled)
    b = _replay(log, method, dropped)
    assert a.late == [late]
    np.testing.assert_array_equal(a.pose, b.pose)
    np.testing.assert_array_equal(a.cov, b.cov)


@pytest.mark.parametrize("stream", ["gyro", "wheels", "beacon"])
def test_non_finite_measurements_are_rejected_with_a_warning(stream):
    log = _noisy_log()
    msgs = list(log.messages(("gyro", "wheels", "beacon")))
    k = next(i for i, m in enumerate(msgs) if m.stream == stream and i > 60)
    field = {"gyro": "omega_z", "wheels": "ticks_left", "beacon": "x"}[stream]
    bad = Message(msgs[k].t_s, stream, {**msgs[k].data, field: math.nan})
    with pytest.warns(RuntimeWarning, match=f"rejected non-finite {stream}"):
        a = _replay(log, "method2", [*msgs[:k], bad, *msgs[k + 1 :]])
    b = _replay(log, "method2", [*msgs[:k], *msgs[k + 1 :]])
    assert a.rejected == [bad]
    assert np.isfinite(a.pose).all() and np.isfinite(a.cov).all()
    np.testing.assert_array_equal(a.pose, b.pose)


# --- the chapters' calibration and slip helpers ------------------------------------------


def test_gyro_bias_is_the_mean_at_rest():
    run = SyntheticRun(
        segments=((0.0, 0.0, 20.0), *LOOP, (0.0, 0.0, 20.0)),
        wheel_layout="ticks",
        gyro_bias_rad_s=0.005,
        gyro_noise_rad_s=0.003,
    )
    cal = gyro_bias_calibration(make_log(run, seed=9))
    # ~380 samples at rest (two 20 s stops less the 0.5 s margins): sigma ~ 1.5e-4 rad/s
    assert cal.gyro_bias_rad_s == pytest.approx(0.005, abs=6e-4)
    assert cal.epsilon == 1.0


def test_a_wheel_slip_turns_odometry_and_the_switching_rule_catches_it():
    log = make_log(SyntheticRun(segments=LOOP, wheel_layout="ticks", gyro_noise_rad_s=0.001))
    slipped = with_wheel_slip(log, 12.0, 0.02)
    before = errors(log, localize(log, "calibrated_odometry"))[-1, 1]
    after = errors(slipped, localize(slipped, "calibrated_odometry"))[-1, 1]
    assert after - before == pytest.approx(0.02 / 0.33, rel=1e-3)
    est = make("gyrodometry_switching", slipped)
    out = localize(slipped, est)
    assert est.switched_t_s == pytest.approx([12.0])
    assert errors(slipped, out)[-1, 1] < 0.05 * after


def test_thesis_calibration_recovers_epsilon_of_the_simulated_robot():
    from indoorloc.simulation.scenarios import LAB_ROBOT_TRUE, run_scenario

    log = run_scenario("demo", seed=1)
    cal = thesis_calibration(log, seed=1)
    # a turn on the spot is wheel travel over the wheelbase: epsilon carries the tyres'
    # size as well (odometry overstates each wheel's travel by D_nom / D_true)
    tyres = log.robot.wheel_diameter_m / LAB_ROBOT_TRUE.wheel_diameter_m
    assert cal.epsilon == pytest.approx(
        tyres * LAB_ROBOT_TRUE.wheelbase_m / log.robot.wheelbase_m, rel=0.01
    )
    assert abs(cal.gyro_bias_rad_s - math.radians(0.3)) < math.radians(0.2)


@settings(max_examples=15, deadline=None)
@given(
    st.integers(0, 2**16),
    st.sampled_from([1, 5, 50, 0]),  # 0: no beacon at all, a whole-run outage
    st.floats(0.0, 0.3),
)
def test_method2_covariance_stays_symmetric_positive_definite(seed, every, noise_m):
    run = SyntheticRun(
        segments=LOOP, beacon_every=every, beacon_noise_m=noise_m, gyro_noise_rad_s=0.003
    )
    log = make_log(run, seed=seed)
    est = make("method2", log)
    est.start(0.0, np.zeros(3))
    for msg in log.messages(("gyro", "wheels", "beacon")):
        est.process(msg)
        P = est.cov
        assert np.array_equal(P, P.T)
        assert np.linalg.eigvalsh(P).min() > 0


def test_method2_places_the_detector_through_its_lever_arm():
    # a detector 10 cm behind the axle reports its own position: with the mount in
    # meta.toml method two does as well as with a detector on the axle; without it,
    # it is pulled towards the detector
    run = SyntheticRun(segments=LOOP)
    log = make_log(run)
    on_axle = errors(log, localize(log, "method2"))[:, 0].mean()
    mount = (-0.10, 0.03)
    b = log.beacon
    c, s = np.cos(b.theta), np.sin(b.theta)
    log.streams["beacon"] = b.assign(
        x=b.x + c * mount[0] - s * mount[1], y=b.y + s * mount[0] + c * mount[1]
    )
    ignored = errors(log, localize(log, "method2"))[:, 0].mean()
    log.meta["sensors"]["beacon"] = {"mount": {"x_m": mount[0], "y_m": mount[1], "theta_rad": 0}}
    est = make("method2", log)
    modelled = errors(log, localize(log, est))[:, 0].mean()
    assert est.fixes_used == len(b)  # the loop stays within 2 m of home
    assert on_axle < 0.005
    assert modelled < 1.2 * on_axle
    assert ignored > 0.05
