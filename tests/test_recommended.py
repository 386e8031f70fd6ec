"""The recommended estimator: blocks from the streams, self-calibration, NIS health, targets."""

from __future__ import annotations

import math
import warnings
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
from scipy.stats import chi2

from indoorloc import fusion
from indoorloc.evaluation import evaluate
from indoorloc.experiments.consistent_filter import (
    HELD_OUT_VARIANTS,
    STOPS,
    held_out_log,
    matched_log,
)
from indoorloc.fusion.ekf import SCALE_EKF_PARAMS, EKFParams
from indoorloc.fusion.health import HealthMonitor, HealthParams, inflate_pose
from indoorloc.fusion.noise import with_sample_rates
from indoorloc.fusion.params import override
from indoorloc.fusion.recommended import (
    Recommended,
    RecommendedParams,
    choose_blocks,
)
from indoorloc.logs import Log, read_log, write_log
from indoorloc.simulation.scenarios import DISTANCE_SCALE_ERROR, run_scenario


def test_default_method_is_registered_and_exported():
    assert fusion.DEFAULT_METHOD == "recommended"
    assert fusion.DEFAULT_METHOD in fusion.method_names()


def test_blocks_follow_the_streams():
    northstar = {"wheels": ["t"], "beacon": ["t", "x", "y", "theta"]}
    fiducial = {"odometry": ["t"], "beacon": ["t", "x", "y", "theta", "beacon_id"]}
    laser = {"wheels": ["t"], "landmark_obs": ["t", "landmark_id"]}
    assert choose_blocks(northstar, False) == (
        "odometry_scales",
        "beacon_errors",
        "beacon_geometry",
        "fix_thinning",
    )
    assert choose_blocks(fiducial, False) == ("odometry_scales", "range_scale", "fix_thinning")
    assert choose_blocks(laser, True) == ("odometry_scales", "range_scale", "landmark_yaw")
    assert choose_blocks(laser, False) == ()  # sightings without a map cannot be used
    assert choose_blocks({"wheels": ["t"], "gyro": ["t"]}, False) == ()
    # a gyro that states its scale error's spread adds the scale as a state
    meta = {"sensors": {"gyro": {"noise": {"scale_std": 0.005}}}}
    assert choose_blocks({"wheels": ["t"], "gyro": ["t"]}, False, meta) == ("gyro_scale",)
    assert choose_blocks(northstar | {"gyro": ["t"]}, False, meta)[-1] == "gyro_scale"
    assert choose_blocks(northstar, False, meta) == choose_blocks(northstar, False)  # no gyro


def test_stated_gyro_scale_becomes_the_scale_state_and_param_still_wins():
    log = matched_log(np.random.default_rng(0), replace(STOPS, duration_s=5.0))
    noise = {"scale_std": 0.005, "scale_corr_time_s": 300.0}
    log = Log({**log.meta, "sensors": {**log.meta["sensors"], "gyro": {"noise": noise}}},
              log.streams)  # fmt: skip
    plain = fusion.make("ekf", log)  # no scale state: the spread per radian turned
    assert plain.params.gyro_scale_var_per_rad == pytest.approx(0.005**2)
    est = fusion.make(fusion.DEFAULT_METHOD, log)
    assert est.variant.endswith("+gyro_scale")
    block = est.filter._block["gyro_scale"]
    assert (block.params.std, block.params.time_constant_s) == (0.005, 300.0)
    assert est.filter.params.gyro_scale_var_per_rad == 0.0  # the state carries it
    est.start(0.0, (0.0, 0.0, 0.0))
    assert est.filter.P[block.index, block.index] == pytest.approx(0.005**2)
    mine = override(est.params, ["gyro_scale_var_per_rad=3e-5"])
    assert (
        fusion.make(fusion.DEFAULT_METHOD, log, params=mine).filter.params.gyro_scale_var_per_rad
        == 3e-5
    )


def test_param_overrides_are_typed_and_unknown_keys_named():
    p = RecommendedParams(filter=EKFParams())
    q = override(p, ["fix_var_factor=8", "health.window_n=40", "xy_std_m=0.1", "self_calibrate=no"])
    assert q.filter.fix_var_factor == 8.0 and isinstance(q.filter.fix_var_factor, float)
    assert q.health.window_n == 40 and isinstance(q.health.window_n, int)
    assert q.filter.beacon.xy_std_m == 0.1 and q.self_calibrate is False
    assert override(EKFParams(), ["beacon_latency_s=none"]).beacon_latency_s is None
    with pytest.raises(ValueError, match="did you mean fix_var_factor"):
        override(p, ["fix_var_factr=8"])
    with pytest.raises(ValueError, match="expected int"):
        override(p, ["window_n=4.5"])


def test_param_wins_over_the_logs_stated_noise():
    # the held-out log states its laser's bearing noise; --param states another
    log = held_out_log(0, duration_s=20.0)
    noise = log.meta["sensors"]["landmark_obs"]["noise"]
    stated = noise["bearing_std_rad"]
    for method, inner in (("ekf", lambda e: e), (fusion.DEFAULT_METHOD, lambda e: e.filter)):
        est = fusion.make(method, log)
        assert inner(est).params.landmark_bearing_std_rad == stated
        p = override(est.params, ["landmark_bearing_std_rad=0.2", "gate_prob=0.99"])
        mine = inner(fusion.make(method, log, params=p)).params
        assert mine.landmark_bearing_std_rad == 0.2 and mine.gate_prob == 0.99
        # what --param leaves alone is still what the log states
        assert mine.landmark_range_std_m == noise["range_std_m"]


def test_param_beacon_noise_reaches_the_beacon_error_block():
    # a Northstar-type log without var_* columns: the coloured-noise block splits the
    # fix's variance into its slow and white parts; --param must set the variance split
    log = matched_log(np.random.default_rng(0), replace(STOPS, duration_s=5.0))
    assert "var_x" not in log.beacon
    est = fusion.make(fusion.DEFAULT_METHOD, log)
    p = override(est.params, ["xy_std_m=0.3", "theta_std_rad=0.2"])
    mine = fusion.make(fusion.DEFAULT_METHOD, log, params=p)
    mine.start(0.0, (0.0, 0.0, 0.0))
    f = mine.filter
    block = f._block["beacon_error"]
    i, white = block.index, block.params.white_frac
    assert f.P[i, i] == pytest.approx((1.0 - white) * 0.3**2)  # the slow part's prior
    assert f.P[i + 2, i + 2] == pytest.approx((1.0 - white) * 0.2**2)
    d = block.before_beacon(f, {"x": 0.0, "y": 0.0, "theta": 0.0})  # the white part: R
    assert d["var_x"] == pytest.approx(white * 0.3**2)
    assert d["var_theta"] == pytest.approx(white * 0.2**2)


def test_monitor_stays_quiet_on_consistent_innovations_and_fires_on_large_ones():
    rng = np.random.default_rng(0)
    gates = {2: float(chi2.ppf(0.999, 2))}
    quiet = HealthMonitor(HealthParams(), gates)
    for i, nis in enumerate(rng.chisquare(2, 2000)):
        assert quiet.add(0.1 * i, "landmark_obs", nis, 2) is None
    loud = HealthMonitor(HealthParams(), gates)
    fired = [
        loud.add(0.1 * i, "landmark_obs", nis, 2) for i, nis in enumerate(4 * rng.chisquare(2, 200))
    ]
    assert sum(f is not None for f in fired) >= 5
    # every reading gated out: the window's mean is the gate, the factor gate / dof
    lost = HealthMonitor(HealthParams(window_n=10), gates)
    f = [lost.add(i, "landmark_obs", 1e9, 2) for i in range(10)]
    assert f[-1] == pytest.approx(gates[2] / 2) and f[:-1] == [None] * 9


def test_monitor_ignores_a_few_wild_readings_but_not_a_lost_filter():
    # 16 of 20 beacon fixes as predicted, 4 far out (flipped headings): the filter is fine
    gates = {3: float(chi2.ppf(0.999, 3))}
    monitor = HealthMonitor(HealthParams(), gates)
    window = [3.0] * 16 + [1e9] * 4
    assert [monitor.add(i, "beacon", v, 3) for i, v in enumerate(window)] == [None] * 20
    # eleven of twenty out of the gate: the median is at the gate
    f = [monitor.add(i, "beacon", v, 3) for i, v in enumerate([3.0] * 9 + [1e9] * 11)]
    assert f[-1] == pytest.approx((9 * 3.0 + 11 * gates[3]) / 20 / 3)


def test_inflating_the_pose_keeps_correlations_and_other_states():
    P = np.array(
        [[4.0, 1.0, 0.2, 0.1], [1.0, 3.0, 0.1, 0.0], [0.2, 0.1, 1.0, 0.05], [0.1, 0.0, 0.05, 0.5]]
    )
    Q = inflate_pose(P, 9.0)
    np.testing.assert_allclose(np.diag(Q)[:3], 9.0 * np.diag(P)[:3])
    assert Q[3, 3] == P[3, 3]
    corr = lambda M: M / np.sqrt(np.outer(np.diag(M), np.diag(M)))  # noqa: E731
    np.testing.assert_allclose(corr(Q), corr(P), atol=1e-15)


def test_the_odometry_delay_equals_replaying_the_shifted_log():
    # commands that lead the motion by 0.2 s, held online, against the log re-stamped
    log = held_out_log(0, duration_s=30.0)
    wh = log.wheels
    odometry = pd.DataFrame({
        "t": wh["t"],
        "v": 0.5 * (wh["v_left"] + wh["v_right"]),
        "omega": (wh["v_right"] - wh["v_left"]) / log.robot.wheelbase_m,
    })  # fmt: skip
    streams = {k: s for k, s in log.streams.items() if k != "wheels"}
    raw = Log(
        {**log.meta, "calibration": {"odometry_delay_s": 0.2}}, {**streams, "odometry": odometry}
    )
    shifted = Log(log.meta, {**streams, "odometry": odometry.assign(t=odometry["t"] + 0.2)})
    meta = with_sample_rates(raw)  # as make() gives every estimator: stated noise per sample
    off = HealthParams(prob=1.0)  # the monitor never acts: this checks the delay line alone
    rec = Recommended(raw.robot, meta, RecommendedParams(EKFParams(), off), raw.landmarks)
    a = fusion.localize(raw, rec)
    b = fusion.localize(shifted, fusion.make("ekf", shifted))
    both = a.merge(b, on="t", suffixes=("_a", "_b"))
    assert len(both) > 100  # the sighting instants, at least
    for c in ("x", "y", "theta", "cov_xx"):
        np.testing.assert_allclose(both[f"{c}_a"], both[f"{c}_b"], rtol=1e-12, atol=1e-15)


STATED_RIGHT = ("", "many_sightings", "shared_scan_error", "wheel_gap", "mount_yaw")
"""The unseen logs whose stated noise is the truth: there the default must be consistent."""

MEASURED = {  # mean NEES on 200 s, seeds 0 and 1
    "": (3.74, 3.01), "many_sightings": (3.83, 4.28), "shared_scan_error": (4.15, 4.50),
    "wheel_gap": (4.44, 4.44), "mount_yaw": (3.76, 3.06), "noise_half": (4.59, 4.10),
    "noise_double": (3.33, 2.65), "clock_80ms": (6.02, 5.36), "commands": (0.63, 0.63),
}  # fmt: skip


@pytest.mark.parametrize("variant", list(HELD_OUT_VARIANTS))
def test_unseen_logs_stay_consistent_and_never_diverge(variant):
    # a laser ahead of the axle, no gyro, wheels noisier and 3 % long, and one thing a new
    # user's log may differ by (HELD_OUT_VARIANTS); nothing is tuned to any of them
    for seed in (0, 1):
        log = held_out_log(seed, duration_s=200.0, variant=variant)
        est = fusion.make(fusion.DEFAULT_METHOD, log)
        frame = fusion.localize(log, est)
        r = evaluate(log.ground_truth, frame)
        assert est.variant == "ekf_scale+landmark_yaw"
        assert (frame["health"] == "ok").all() and not est.monitor.events
        assert r["max_error_m"] < 0.15  # measured 5-11 cm
        if variant in STATED_RIGHT:
            assert 1.5 <= r["nees_mean"] <= 6.0, MEASURED[variant]
        else:
            # noise stated 2x off, an unstated 80 ms clock offset: never far overconfident;
            # commands as good as the wheels here, weighed as commands: cautious (0.6)
            assert r["nees_mean"] <= 8.0, MEASURED[variant]


def test_unseen_log_variants_differ_as_described():
    base = held_out_log(0, duration_s=30.0)
    many = held_out_log(0, duration_s=30.0, variant="many_sightings")
    per_scan = many.landmark_obs.groupby("t").size()
    assert 5.0 <= per_scan.mean() <= 10.0 and base.landmark_obs.groupby("t").size().mean() < 3
    gap = held_out_log(0, duration_s=60.0, variant="wheel_gap").wheels["t"].diff().max()
    assert gap == pytest.approx(5.0, abs=0.05)
    cmd = held_out_log(0, duration_s=30.0, variant="commands")
    assert "wheels" not in cmd.streams and cmd.meta["source"]["odometry_is_commands"]
    late = held_out_log(0, duration_s=30.0, variant="clock_80ms")
    np.testing.assert_allclose(late.landmark_obs["t"], base.landmark_obs["t"] + 0.08)
    with pytest.raises(ValueError, match="no variant"):
        held_out_log(0, variant="sonar")


@pytest.mark.parametrize("to", [(1.2, -0.3, math.pi), (1.5, 1.0, 0.5)])
def test_a_kidnapped_robot_with_only_landmarks_is_found_again(to):
    # carried away at 30 s, the encoders see nothing: every sighting is gated out after
    cfg = replace(STOPS, duration_s=120.0, kidnap_at_s=30.0, kidnap_to=to,
                  beacon_period_s=0.0, landmark_period_s=0.2)  # fmt: skip
    log = matched_log(np.random.default_rng(0), cfg)
    gt = log.ground_truth

    def error_after_60s(frame):
        late = frame[frame["t"] > 60.0]
        return np.hypot(late["x"] - np.interp(late["t"], gt["t"], gt["x"]),
                        late["y"] - np.interp(late["t"], gt["t"], gt["y"])).max()  # fmt: skip

    # lost for good: a sighting cannot reset a pose, and the gate keeps out the rest
    assert error_after_60s(fusion.localize(log, "ekf_scale")) > 1.0  # measured 1.5-4.5 m
    est = fusion.make(fusion.DEFAULT_METHOD, log)
    frame = fusion.localize(log, est)
    assert error_after_60s(frame) < 0.1  # measured 4 cm
    inflated = frame.loc[frame["health"] == "inflated", "t"]
    assert len(inflated) >= 1 and inflated.min() > 30.0  # none before the kidnapping
    assert est.describe()["health"]["landmark_obs"]["inflated"] == len(inflated)


@pytest.fixture(scope="module")
def experiment2_runs():
    """(final error % of distance, mean NEES, filter) of the default on 8 seeds of exp2."""
    runs = []
    for seed in range(8):
        log = run_scenario("exp2", seed=seed)
        est = fusion.make(fusion.DEFAULT_METHOD, log)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            r = evaluate(log.ground_truth, fusion.localize(log, est))
        runs.append((r["error_pct_of_distance"]["final"], r["nees_mean"], est.filter))
    return runs


@pytest.mark.slow
def test_simulated_experiment2_ends_within_1pct_of_distance_on_8_seeds(experiment2_runs):
    # Eq. 27 at the end of each run, every seed (measured 0.17-0.82 %)
    assert max(final for final, _, _ in experiment2_runs) <= 1.0
    # the wheels' size error (the lab robot's tyres are 4.5 % small) is in the scale state
    k_v = [f.odometry_scales[0] for _, _, f in experiment2_runs]
    truth = 1.0 / (1.0 + DISTANCE_SCALE_ERROR)
    assert max(abs(k - truth) for k in k_v) < 0.03  # measured 0.02-2.3 %


@pytest.mark.slow
def test_simulated_experiment2_is_consistent_on_8_seeds(experiment2_runs):
    # the simulated log states its gyro (noise, bias, scale spread and drift): the
    # filter told the truth carries the scale as a state; measured 2.04 (0.93-4.35).
    # The start pose is stated to 2 cm and 1 deg, the run starting on it exactly: that
    # keeps x and y below 1 (0.1-0.9), the heading is near it (0.4-3.8)
    assert 1.5 <= np.mean([nees for _, nees, _ in experiment2_runs]) <= 6.0
    assert all(f.name.startswith("ekf_coloured_thinned") for _, _, f in experiment2_runs)
    assert all("gyro_scale" in f._block for _, _, f in experiment2_runs)


def test_localize_without_method_runs_the_default(tmp_path, cli):
    d = write_log(held_out_log(3, duration_s=20.0), tmp_path / "log")
    out = tmp_path / "est.csv"
    code, _, err = cli("localize", d, "--out", out)
    assert code == 0, err
    assert "recommended:" in err and "ekf_scale" in err and "health:" in err
    est = pd.read_csv(out)
    assert list(est.columns[:10]) == ["t", "x", "y", "theta", *fusion.base.COV_COLUMNS]
    assert set(est["health"]) <= {"ok", "inflated", "reset"}
    ref = fusion.localize(read_log(d), fusion.DEFAULT_METHOD)
    np.testing.assert_allclose(est["x"], ref["x"], rtol=1e-12)
    assert cli("evaluate", d, "--estimate", out, "--json")[0] == 0  # the extra column is no bother
    code, _, err = cli("localize", d, "--out", out, "--param", "fix_var_factor=1")
    assert code == 0, err
    code, _, err = cli("localize", d, "--out", out, "--param", "fix_var_factr=1")
    assert code == 2 and "did you mean fix_var_factor" in err and len(err.strip().splitlines()) == 1
    code, _, err = cli("localize", d, "--out", out, "--method", "method2")
    assert code == 2 and "method2 needs the gyro stream" in err


def test_recommended_with_params_given_uses_them_exactly():
    log = held_out_log(4, duration_s=20.0)
    p = RecommendedParams(filter=replace(SCALE_EKF_PARAMS, fix_var_factor=1.0))
    est = fusion.make(fusion.DEFAULT_METHOD, log, params=p)
    assert est.filter.params.fix_var_factor == 1.0
    assert math.isclose(
        est.params.filter.landmark_range_std_m, SCALE_EKF_PARAMS.landmark_range_std_m
    )


def test_param_reaches_the_block_settings_and_wins_over_the_stated_scale():
    log = matched_log(np.random.default_rng(0), replace(STOPS, duration_s=5.0))
    noise = {"scale_std": 0.005, "scale_corr_time_s": 300.0}
    log = Log({**log.meta, "sensors": {**log.meta["sensors"], "gyro": {"noise": noise}}},
              log.streams)  # fmt: skip
    est = fusion.make(fusion.DEFAULT_METHOD, log)
    p = override(est.params, ["white_frac=0.3", "gyro_scale.std=0.01", "corr_length_m=2"])
    f = fusion.make(fusion.DEFAULT_METHOD, log, params=p).filter
    assert f._block["beacon_error"].params.white_frac == 0.3
    assert f._block["beacon_error"].params.corr_length_m == 2.0
    assert f._block["gyro_scale"].params.std == 0.01  # --param over the stated 0.005
    assert f._block["gyro_scale"].params.time_constant_s == 300.0  # the stated one
    with pytest.raises(ValueError, match="ambiguous"):
        override(est.params, ["std=0.01"])
