"""The factor-graph smoother (``smoother``) and its incremental twin (``isam2``)."""

from __future__ import annotations

import math
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from indoorloc import datasets
from indoorloc.evaluation import evaluate
from indoorloc.experiments import consistent_filter as cf
from indoorloc.fusion import localize, make, method_names
from indoorloc.fusion.base import COV_COLUMNS
from indoorloc.fusion.ekf import SCALE_EKF_PARAMS, EKFParams, process_noise, unicycle_step
from indoorloc.fusion.factor_graph import GraphParams, _Motion, dead_reckoning, frame_chain
from indoorloc.logs import Log
from indoorloc.report import analyse

MATCHED = replace(cf.STOPS, duration_s=40.0, landmark_period_s=0.2)
"""Forty seconds of the matched log with beacon fixes and landmarks, stops included."""

INDEPENDENT = GraphParams(beacon_errors=None)
"""The graph with the matched log's own model: its beacon fixes err independently."""


@pytest.fixture(scope="module")
def matched():
    log = cf.matched_log(np.random.default_rng(3), MATCHED)
    est = {}
    filters = {}
    for m in ("ekf", "smoother", "isam2"):
        filters[m] = make(m, log, **({} if m == "ekf" else {"params": INDEPENDENT}))
        est[m] = localize(log, filters[m])
    return log, est, filters


def test_gtsam_is_not_imported_with_the_library():
    code = "import sys, indoorloc, indoorloc.fusion; print('gtsam' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
    assert {"smoother", "isam2"} <= set(method_names())


def test_motion_covariance_is_the_filters_propagated_covariance():
    """The prefix-sum covariance of a run of steps equals P <- F P F^T + Q step by step."""
    rng = np.random.default_rng(0)
    n = 40
    s = {
        "dt": np.full(n, 0.02),
        "dP": rng.uniform(0.0, 0.01, n),
        "w": rng.normal(0.0, 0.5, n),
        "gyro": rng.random(n) < 0.7,
        "q_th": rng.uniform(0.0, 1e-6, n),
    }
    p = EKFParams()
    cal = (0.01, 1.0, 1.0)
    motion = _Motion(s, cal, p)
    x, P = np.array([0.0, 0.0, 0.0, cal[0]]), np.zeros((4, 4))
    for k in range(n):
        x_new, F, g = unicycle_step(x, s["dt"][k], s["dP"][k], s["w"][k], bool(s["gyro"][k]))
        Q = process_noise(p, x, x_new, s["dt"][k], s["dP"][k], s["q_th"][k], g)
        Q[3, 3] = 0.0
        F[:, 3] = 0.0  # the bias is the graph's variable, not noise of the motion
        F[3, 3] = 1.0
        P = F @ P @ F.T + Q
        x = x_new
    assert np.allclose(dead_reckoning(s, cal)[-1, :2], x[:2], atol=1e-12)
    C = motion.covariance(0, n)[0]
    assert np.abs(C - P[:3, :3]).max() < 1e-9 * np.abs(P[:3, :3]).max()


def test_smoother_is_consistent_on_matched_data(matched):
    log, est, filters = matched
    batch = evaluate(log.ground_truth, est["smoother"])
    # data drawn from the model: the marginal covariances tell the truth (3 on average)
    assert 1.5 <= batch["nees_mean"] <= 6.0
    # the gyro bias is a variable of the graph: found within 3 sigma of the truth
    bias = filters["smoother"].calibration_estimate[0]
    assert abs(bias - MATCHED.gyro_bias_rad_s) < math.radians(0.05)


def test_smoother_beats_the_filter_on_matched_data(matched):
    log, est, _ = matched
    ekf = evaluate(log.ground_truth, est["ekf"])
    batch = evaluate(log.ground_truth, est["smoother"])
    # every pose sees the readings after it too: smaller error than the online filter
    # (measured 0.0107 m against 0.0122 m: one reading per target per keyframe is kept)
    assert batch["ate_rmse_m"] < ekf["ate_rmse_m"]


def test_isam2_is_online_and_ends_where_the_batch_ends(matched):
    log, est, _ = matched
    ekf = evaluate(log.ground_truth, est["ekf"])
    inc = evaluate(log.ground_truth, est["isam2"])
    # online, from the past only: as good as the filter, give or take a fifth
    assert inc["ate_rmse_m"] < 1.2 * ekf["ate_rmse_m"]
    assert inc["nees_mean"] < 6.0
    # at the last instant both have seen every reading
    a, b = est["isam2"].iloc[-1], est["smoother"].iloc[-1]
    assert math.hypot(a.x - b.x, a.y - b.y) < 0.01


def test_smoother_finds_a_range_offset_and_a_mount_yaw():
    """A camera that reads every range 5 cm short and sits turned by 1 deg, on a log that
    says it does not know its mount: the graph solves both with the poses, and its track
    is as good as on the true readings."""
    log = cf.matched_log(np.random.default_rng(5), MATCHED)
    obs = log.streams["landmark_obs"].copy()
    obs["range"] -= 0.05
    obs["bearing"] -= math.radians(1.0)
    meta = {**log.meta, "source": {**log.meta.get("source", {}), "landmark_mount_stated": False}}
    biased = Log(meta, {**log.streams, "landmark_obs": obs})
    # (with the beacon frame's heading offset a variable too, the two yaws would trade:
    # only their difference would be observable)
    f = make("smoother", biased, params=INDEPENDENT)
    est = localize(biased, f)
    yaw, offset = f.sensor_estimate[2:]
    assert abs(offset + 0.05) < 0.01
    assert abs(yaw - math.radians(1.0)) < math.radians(0.2)
    clean = evaluate(log.ground_truth, localize(log, "smoother", params=INDEPENDENT))["ate_rmse_m"]
    assert evaluate(log.ground_truth, est)["ate_rmse_m"] < 1.1 * clean


def test_smoother_finds_the_gyros_scale():
    """A gyro that reads every turn 2 % long: the turn scale, a calibration unknown of
    the graph, comes out at 1 / 1.02 (and at 1 on the gyro as logged)."""
    log = cf.matched_log(np.random.default_rng(6), replace(MATCHED, duration_s=120.0))
    gyro = log.streams["gyro"].copy()
    gyro["omega_z"] *= 1.02
    long = Log(log.meta, {**log.streams, "gyro": gyro})
    for lg, truth in ((log, 1.0), (long, 1.0 / 1.02)):
        f = make("smoother", lg, params=INDEPENDENT)
        localize(lg, f)
        assert abs(f.calibration_estimate[2] - truth) < 0.005


def test_mount_yaw_is_solved_with_the_poses():
    """A camera turned by 2 deg on a log that does not state its mount: the yaw is a
    variable of the graph, found within 3 of its marginal std (measured 1.995 deg, std
    0.39 deg), in a few rounds, not at the cap (poses and yaw solved in turn crawl)."""
    log = cf.matched_log(np.random.default_rng(5), MATCHED)
    obs = log.streams["landmark_obs"].copy()
    obs["bearing"] -= math.radians(2.0)
    meta = {**log.meta, "source": {**log.meta.get("source", {}), "landmark_mount_stated": False}}
    biased = Log(meta, {**log.streams, "landmark_obs": obs})
    f = make("smoother", biased, params=INDEPENDENT)
    localize(biased, f)
    sd = math.sqrt(f.sensor_cov[2, 2])
    assert 0.0 < sd < math.radians(0.5)
    assert abs(f.sensor_estimate[2] - math.radians(2.0)) < 3.0 * sd
    assert f.rounds <= 6 < INDEPENDENT.calibration_rounds


def test_linearised_sighting_is_gtsams_bearing_range_factor():
    """The sightings linearised with the mount's unknowns (:func:`_linear_sightings`) are
    GTSAM's own bearing-range factor linearised, plus the unknowns' columns."""
    import gtsam

    from indoorloc.fusion.factor_graph.graph import _L, _S, _X, _linear_sightings, _models

    rng = np.random.default_rng(1)
    n = 6
    X = np.column_stack([rng.normal(size=(n, 2)), rng.uniform(-3.0, 3.0, n)])
    L = 3.0 * rng.normal(size=(n, 2))
    bearing, rng_m = rng.uniform(-1.0, 1.0, n), rng.uniform(1.0, 4.0, n)
    cov = np.tile([[2e-3, 1e-4], [1e-4, 1e-2]], (n, 1, 1))
    dz = rng.normal(size=(n, 2, 2))
    v = gtsam.Values()
    for i in range(n):
        v.insert(_X(i), gtsam.Pose2(*X[i]))
        v.insert(_L(i), L[i])
    v.insert(_S(), np.zeros(2))
    k = np.arange(n)
    lin = _linear_sightings(k, k, X, L, bearing, rng_m, cov, dz, 1e9, v)
    for i, (f, m) in enumerate(zip(lin, _models(cov), strict=True)):
        own = gtsam.BearingRangeFactor2D(_X(i), _L(i), gtsam.Rot2(bearing[i]), rng_m[i], m)
        A, b = own.linearize(v).jacobian()
        A2, b2 = f.linearize(v).jacobian()
        assert np.abs(A2[:, :5] - A).max() < 1e-12 and np.abs(b2 - b).max() < 1e-12
        # the unknowns' columns: the whitened measurement's change, with the sign of h - z
        W = np.linalg.cholesky(np.linalg.inv(cov[i])).T
        assert np.abs(A2[:, 5:] + W @ dz[i]).max() < 1e-12


def test_landmark_noise_from_residuals_finds_the_stated_noise_on_matched_data():
    """Sightings drawn with the noise the log states: the residuals give it back (the
    variance multipliers near 1), and a log that overstates it by a factor of 4 in
    variance is found out."""
    log = cf.matched_log(np.random.default_rng(4), replace(MATCHED, duration_s=400.0))
    f = make("smoother", log, params=INDEPENDENT)
    localize(log, f)
    assert np.all(np.abs(f.landmark_noise_scale - 1.0) < 0.2)
    stated = f.front.params
    loud = replace(stated, landmark_range_std_m=2 * stated.landmark_range_std_m,
                   landmark_range_rel=2 * stated.landmark_range_rel,
                   landmark_bearing_std_rad=2 * stated.landmark_bearing_std_rad)  # fmt: skip
    g = make("smoother", log, params=replace(INDEPENDENT, ekf_params=loud))
    localize(log, g)
    assert np.all(np.abs(g.landmark_noise_scale - 0.25) < 0.05)


def test_frame_chain_is_the_gauss_markov_process():
    """Priors and links of the beacon frame's chain, summed as information, are the
    inverse covariance of the coloured filter's process: a Gauss-Markov error in travel
    (stationary variance, correlation exp(-d / L)), here at uneven spacing."""
    rng = np.random.default_rng(2)
    n, L, var = 12, 0.5, np.array([4e-4, 9e-4, 1e-3])
    travel = np.concatenate([[0.0], np.cumsum(rng.uniform(0.05, 0.6, n - 1))])
    prior, link = frame_chain(np.diff(travel), np.tile(var, (n, 1)), np.zeros(3), L)
    for a in range(3):
        info = np.diag(1.0 / prior[:, a])
        for j in range(n - 1):
            w = 1.0 / link[j, a]
            info[j, j] += w
            info[j + 1, j + 1] += w
            info[j, j + 1] -= w
            info[j + 1, j] -= w
        cov = var[a] * np.exp(-np.abs(travel[:, None] - travel[None, :]) / L)
        assert np.abs(info @ cov - np.eye(n)).max() < 1e-9


@pytest.fixture(scope="module")
def exp2_log():
    from indoorloc.experiments.fusion_thesis import simulated_run

    return simulated_run("exp2", seed=1)  # the chapter's seed


@pytest.fixture(scope="module")
def exp2(exp2_log):
    return evaluate(exp2_log.ground_truth, localize(exp2_log, "smoother"))


def test_simulated_speed_scale_is_the_true_path_over_the_odometrys(exp2_log):
    from indoorloc.experiments.whole_log import simulated_speed_scale

    odo, gt = exp2_log.streams["odometry"], exp2_log.ground_truth
    travel = float(np.sum(np.abs(odo["v"].to_numpy()[1:]) * np.diff(odo["t"].to_numpy())))
    path = float(np.hypot(*np.diff(gt[["x", "y"]].to_numpy(), axis=0).T).sum())
    assert abs(simulated_speed_scale(exp2_log) - path / travel) < 0.002


def test_smoother_is_consistent_on_simulated_experiment_2(exp2):
    # Northstar's slow frame error as variables of the graph: fixes taken as independent
    # gave a NEES of 230 here; measured 5.2
    assert 1.5 <= exp2["nees_mean"] <= 6.0


@pytest.mark.xfail(
    strict=True,
    reason="target missed: measured 0.57 % of distance (target 0.3; 0.71 % before the gyro's "
    "scale was an unknown). The speed scale comes out 1.8 % above the simulated wheels' "
    "(0.972 against 0.955): Northstar's frame near the projector stretches distances by about "
    "that much, and to fixes and wheels a stretched frame and small wheels are one unknown; "
    "with the speed scale held at the truth, 0.46 %. The graph's own final std is 0.41 % of "
    "the distance: a consistent estimate would end beyond 0.3 % 58 times in 100",
)
def test_smoother_meets_the_target_on_simulated_experiment_2(exp2):
    assert exp2["error_pct_of_distance"]["final"] <= 0.3


def _straight_log(fix_t):
    """A robot driving along x at 1 m/s for 100 s, its reference, and beacon fixes at
    ``fix_t``."""
    t = np.arange(0.0, 100.0, 0.1)
    gt = pd.DataFrame({"t": t, "x": t, "y": 0.0, "theta": 0.0})
    fixes = pd.DataFrame({"t": fix_t, "x": fix_t, "y": 0.0, "theta": 0.0})
    return Log({}, {"ground_truth": gt, "beacon": fixes}), gt


def test_error_by_fix_gap_splits_the_error_where_the_fixes_are():
    from indoorloc.experiments.whole_log import error_by_fix_gap

    log, gt = _straight_log(np.arange(0.0, 50.0, 0.5))  # fixes in the first half only
    est = gt.copy()
    # 1 cm within 5 s of a fix (to t = 54.5 s), 10 cm farther (454 of the 1000 rows)
    est["y"] = np.where(gt["t"] < 54.55, 0.01, 0.1)
    r = error_by_fix_gap(log, est, gap_s=5.0)
    assert abs(r["near_ate_m"] - 0.01) < 1e-9 and abs(r["far_ate_m"] - 0.1) < 1e-9
    assert abs(r["far_time_share"] - 0.454) < 1e-9
    assert abs(r["far_error_share"] - 454 * 1e-2 / (454 * 1e-2 + 546 * 1e-4)) < 1e-9


def test_final_std_pct_is_the_last_std_over_the_distance():
    from indoorloc.experiments.whole_log import final_std_pct

    log, gt = _straight_log(np.array([0.0]))
    est = gt.copy()
    for c, v in zip(COV_COLUMNS, (9e-4, 0.0, 0.0, 16e-4, 0.0, 1e-4), strict=True):
        est[c] = v
    # 5 cm over the 99.9 m travelled
    assert abs(final_std_pct(log, est) - 100 * 0.05 / 99.9) < 1e-9


def test_isam2_is_consistent_on_simulated_experiment_2():
    from indoorloc.experiments.fusion_thesis import simulated_run

    log = simulated_run("exp2", seed=1)
    inc = evaluate(log.ground_truth, localize(log, "isam2"))
    # Northstar's frame chain grown as the robot drives: fixes taken as independent gave
    # a NEES of 127 here; measured 4.5 (the batch graph 5.3), ATE 0.076 m (0.120 m)
    assert 1.5 <= inc["nees_mean"] <= 6.0
    assert inc["ate_rmse_m"] < 0.1


def test_isam2_frame_chain_is_the_batch_chain():
    """The frame chain's factors as iSAM2 receives them, a variable at a time (each end
    term dropped when the next variable comes), sum to the batch's chain: the same
    information matrix over the chain's variables, the offsets and the gradient."""
    import gtsam

    from indoorloc.fusion.factor_graph import ISAM2Smoother
    from indoorloc.fusion.factor_graph.graph import _F

    log = cf.matched_log(np.random.default_rng(1), replace(MATCHED, duration_s=5.0))
    f = make("isam2", log)
    localize(log, f)  # a smoother with its builder, its chain empty again below
    f._chain = {"n": 0, "end": None}
    rng = np.random.default_rng(7)
    n = 6
    travel = np.cumsum(rng.uniform(0.13, 0.4, n))
    xy = rng.uniform(-2.0, 2.0, (n, 2))
    readings = [(0.0, "beacon", {"x": a, "y": b, "theta": 0.3, "var_x": 1e-4 * (j + 1),
                 "var_y": 2e-4, "var_theta": 1e-3}, (a, b, 0.3), 1e-4)
                for j, (a, b) in enumerate(xy.tolist())]  # fmt: skip
    kept, values, end = [], gtsam.Values(), None
    for j, rd in enumerate(readings):
        graph = gtsam.NonlinearFactorGraph()
        (node, _), new_end = ISAM2Smoother._frame_node(f, rd, travel[j], graph, values)
        assert node == j
        if end is not None:
            kept.pop(end)  # iSAM2 removes the last variable's end term
        end = len(kept) + new_end
        kept.extend(graph.at(i) for i in range(graph.size()))
    fx = f.builder.fix_arrays(readings)
    slow = (1.0 - f.graph_params.beacon_errors.white_frac) * fx["v"]
    batch = f.builder.frame_factors(xy, np.diff(travel), slow)

    def information(factors):
        g = gtsam.NonlinearFactorGraph()
        for x in factors:
            g.add(x)
        A, _ = g.linearize(values).jacobian()
        return A.T @ A

    H_online, H_batch = information(kept), information(batch)
    assert np.abs(H_online - H_batch).max() < 1e-9 * np.abs(H_batch).max()
    assert f._chain["n"] == n and values.exists(_F(n - 1))


def test_beacon_factor_weighs_the_fix_in_the_room_frame():
    """A fix of a sensor mounted off the axle, as GTSAM's pose prior on the robot: for a
    small error of the robot's pose, the factor's cost is the fix's room-frame
    Mahalanobis distance of the sensor's place and heading, lever arm included."""
    import gtsam

    from indoorloc.fusion.factor_graph import _GraphBuilder

    log = cf.matched_log(np.random.default_rng(1), replace(MATCHED, duration_s=5.0))
    meta = {**log.meta, "sensors": {"northstar": {"stream": "beacon", "mount": {
        "x_m": 0.2, "y_m": -0.1, "theta_rad": 0.3}}}}  # fmt: skip
    front = make("ekf", Log(meta, log.streams))
    builder = _GraphBuilder(front, GraphParams())
    x = np.array([1.0, 2.0, 0.7])
    m = np.array([0.2, -0.1, 0.3])
    c, s = math.cos(x[2]), math.sin(x[2])
    z = {"x": x[0] + c * m[0] - s * m[1], "y": x[1] + s * m[0] + c * m[1],
         "theta": x[2] + m[2], "var_x": 4e-4, "var_y": 1e-4, "var_theta": 1e-3}  # fmt: skip
    (factor,) = builder.reading(0, gtsam.Pose2(), (0.0, "beacon", z, tuple(x), 1e-4))
    R = np.diag([4e-4, 1e-4, 1e-3])
    for d in ([0.003, -0.002, 0.0], [0.0, 0.0, 0.004], [0.002, 0.001, -0.003]):
        y = x + np.array(d)
        v = gtsam.Values()
        v.insert(gtsam.symbol("x", 0), gtsam.Pose2(*y))
        cy, sy = math.cos(y[2]), math.sin(y[2])
        e = np.array([y[0] + cy * m[0] - sy * m[1] - z["x"], y[1] + sy * m[0] + cy * m[1] - z["y"],
                      y[2] + m[2] - z["theta"]])  # fmt: skip
        expected = 0.5 * e @ np.linalg.solve(R, e)
        assert abs(factor.error(v) - expected) < 0.02 * expected


def _log(name):
    if not datasets.available(name):
        pytest.skip(f"{name} not available (set INDOORLOC_DATA_DIR)")
    return datasets.load_log(name)


REAL = {"params": GraphParams(ekf_params=SCALE_EKF_PARAMS)}
"""The real-robots chapter's one configuration for real sensors, in the graph."""


@pytest.fixture(scope="module")
def mrclam():
    return analyse(_log("mrclam-ds4-robot3"), ["smoother"], (), options={"smoother": REAL})


def test_mrclam_batch_is_consistent(mrclam):
    s = mrclam.scores.astype(float).loc["smoother"]
    # measured 2.01
    assert 1.5 <= s["nees_mean"] <= 6.0


def test_mrclam_batch_meets_the_target(mrclam):
    # measured 0.036 m (0.051 m with the bearing noise as stated, 2 deg: the residuals
    # say a seventh of that)
    assert mrclam.scores.astype(float).loc["smoother", "ate_rmse_m"] <= 0.045


@pytest.mark.xfail(
    strict=True,
    reason="target missed: measured ATE 0.076 m (target 0.07), the RTS smoother's errors in the "
    "same spans (0.074 m). Within 1 s of a fix 0.069 m; more than 10 s from one 0.122 m "
    "(24 % of the squared error in 10 % of the time), where (465-510 s) the reference's "
    "heading follows the odometry's to 0.02 deg per 10 s: both dead-reckon there. Ruled "
    "out: the fixes' weight (a quarter of their variance: 0.0755 m), a clock (fixes 0.04 "
    "s off the odometry; the track 0.15 s off the reference: 0.082 m), the point the "
    "reference follows (least ATE at the calibrated camera, 0.129 m behind the axle; 2-3 "
    "cm either way: 0.080 m), the turn scale (held at 1: 0.0766 m), a fix noise growing "
    "with the range squared (2.5 cm at 1 m: 0.079 m), the fixes' heading (left out: 0.081"
    " m); the reference scatters about the odometry by 1.6 cm over 2 s",
)
def test_enmt482_batch_meets_the_target():
    r = analyse(_log("enmt482"), ["smoother"], (), options={"smoother": REAL})
    assert r.scores.astype(float).loc["smoother", "ate_rmse_m"] <= 0.07
