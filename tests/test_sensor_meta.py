"""Sensors described in meta.toml: stream, mount and noise keys, read by every estimator."""

from __future__ import annotations

import math
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
from log_fixtures import make_valid_log

from indoorloc.fusion import make, method_names
from indoorloc.fusion.batch import BatchEKF, run_logs
from indoorloc.fusion.ekf import EKF, EKFParams
from indoorloc.fusion.gyrodometry import Gyrodometry, ThesisKFParams
from indoorloc.fusion.methods import Method2
from indoorloc.fusion.noise import per_second_var, resolve, with_sample_rates
from indoorloc.fusion.pf import ParticleFilter, PFParams
from indoorloc.logs import Log, read_log, write_log
from indoorloc.logs.io import check_log
from indoorloc.logs.sensors import (
    SENSOR_KEYS,
    sensor_mount,
    sensor_param,
    sensors_markdown,
    stated_noise,
    streams_without_noise,
)
from indoorloc.robot import PIONEER_3DX

ZERO = {"x_m": 0.0, "y_m": 0.0, "theta_rad": 0.0}
P0_XY = EKFParams().initial_xy_std_m ** 2


def _fix_log(xy_std_m: float, x_fix_m: float = 0.01) -> Log:
    """One beacon fix at the start pose; the beacon's noise stated in meta.toml."""
    meta = {
        "format_version": 1,
        "sensors": {
            "northstar": {"mount": ZERO, "noise": {"xy_std_m": xy_std_m, "theta_std_rad": 0.05}}
        },
    }
    t = np.array([0.0, 0.1])
    streams = {
        "odometry": pd.DataFrame({"t": t, "v": [0.0, 0.0], "omega": [0.0, 0.0]}),
        "beacon": pd.DataFrame({"t": [0.0], "x": [x_fix_m], "y": [0.0], "theta": [0.0]}),
    }
    return Log(meta, streams)


def _after_fix(method: str, log: Log, **kwargs):
    est = make(method, log, **kwargs)
    est.start(0.0, np.zeros(3), np.diag([P0_XY, P0_XY, EKFParams().initial_theta_std_rad ** 2]))
    est.on_beacon(0.0, log.beacon.iloc[0].to_dict())
    return est


@pytest.mark.parametrize("method", ["ekf", "ekf_filterpy", "ukf"])
def test_stated_beacon_noise_sets_the_kalman_gain(method):
    # A fix of x with prior variance P and stated R = s^2: K = P / (P + R), P+ = P R / (P + R).
    out = {}
    for s in (0.03, 0.3):
        est = _after_fix(method, _fix_log(s))
        k = P0_XY / (P0_XY + s * s)
        assert abs(est.pose[0] - k * 0.01) < 1e-9
        assert abs(est.cov[0, 0] - P0_XY * s * s / (P0_XY + s * s)) < 1e-12
        out[s] = (est.cov[0, 0], est.pose[0])
    assert out[0.3][0] > out[0.03][0]  # a noisier beacon leaves more uncertainty
    assert out[0.3][1] < out[0.03][1]  # and moves the estimate less (smaller gain)


def test_batch_ekf_and_pf_read_the_stated_beacon_noise():
    for s in (0.03, 0.3):
        log = _fix_log(s)
        b = BatchEKF(1, meta=log.meta)
        b.start(np.zeros(3))
        b.beacon_update(np.array([[0.01, 0.0, 0.0]]))
        assert abs(b.P[0, 0, 0] - P0_XY * s * s / (P0_XY + s * s)) < 1e-12
    # the particle filter's posterior spread after one fix from a broad prior: sqrt(P R / (P + R))
    prior = 0.3**2
    for s in (0.05, 0.2):
        est = make("pf", _fix_log(s), params=PFParams(n_particles=4000))
        est.start(0.0, np.zeros(3), np.diag([prior, prior, 0.01]))
        est.on_beacon(0.0, {"x": 0.01, "y": 0.0, "theta": 0.0})
        expected = math.sqrt(prior * s * s / (prior + s * s))
        assert abs(math.sqrt(est.cov[0, 0]) / expected - 1.0) < 0.15


def test_every_estimator_picks_the_stated_noise_up():
    log = make_valid_log()
    log.meta["sensors"] = {
        "odometry": {"noise": {"v_std_m_s": 0.05, "omega_std_rad_s": 0.03}},
        "gyro": {"noise": {"noise_density_rad_s_rthz": 2e-3, "bias_std_rad_s": 1e-3}},
        "northstar": {"mount": ZERO, "noise": {"xy_std_m": 0.123}},
        "laser": {
            "stream": "landmark_obs",
            "noise": {"range_std_m": 0.03, "bearing_std_rad": 0.04},
        },
    }
    f = 10.0  # the log's odometry and gyro run at 10 Hz; meta.toml does not say so
    seen = set()
    for name in method_names():
        est = make(name, log)
        if isinstance(est, EKF):
            p = est.params
            assert p.beacon.xy_std_m == 0.123 and p.beacon.xy_growth_m_per_m2 == 0.0
            assert p.landmark_range_std_m == 0.03 and p.landmark_range_rel == 0.0
            assert p.landmark_bearing_std_rad == 0.04
            assert p.travel_var_m2_per_s == pytest.approx(0.05**2 / f)
            assert p.wheel_heading_var_rad2_per_s == pytest.approx(0.03**2 / f)
            assert p.travel_var_m2_per_m == 0.0 and p.wheel_heading_var_rad2_per_m == 0.0
            assert p.gyro_rate_var_rad2_s == pytest.approx(4e-6)
            assert p.gyro_sample_std_rad_s == pytest.approx(2e-3 * math.sqrt(f))
            assert p.initial_bias_std_rad_s == 1e-3
        elif isinstance(est, ParticleFilter):
            p = est.params
            assert p.beacon.xy_std_m == 0.123 and p.landmark_bearing_std_rad == 0.04
            assert p.motion.travel_var_m2_per_s == pytest.approx(0.05**2 / f)
        elif isinstance(est, Gyrodometry):  # the thesis's filter, methods 1 and 2
            r = est.kf_params.r_diag
            wheel = 0.05**2 + (0.5 * PIONEER_3DX.wheelbase_m * 0.03) ** 2
            assert r[0] == r[1] == pytest.approx(wheel / 1e-6)  # (mm/s)^2
            assert r[2] == pytest.approx(4e-6 * f)  # the gyro's mean over one wheel cycle
            if isinstance(est, Method2):
                assert est.params.northstar_sigma_m == 0.123
                assert est.params.yaw_sigma_rad_per_sqrt_s == 2e-3
                assert est.params.yaw_bias_sigma_rad_s == 1e-3
        else:
            continue
        seen.add(type(est).__name__)
    assert {"EKF", "UKF", "ParticleFilter", "Gyrodometry", "Method2"} <= seen  # ekf_* are EKFs
    assert BatchEKF(2, meta=with_sample_rates(log)).params.beacon.xy_std_m == 0.123


def test_silent_log_keeps_the_dataclass_defaults():
    log = make_valid_log()
    assert make("ekf", log).params == EKFParams()
    assert make("pf", log).params == PFParams()
    assert make("gyrodometry", log).kf_params == ThesisKFParams()


def test_stated_speed_noise_matches_the_spread_of_dead_reckoning():
    # Eq. N1: white speed error sigma at f_s adds sigma^2 / f_s of travel variance per
    # second. 400 runs of a 10 s straight drive at 10 Hz: the batch EKF's variance of x
    # must equal that, and the spread of its actual errors must agree with it.
    sigma, f, T, runs = 0.04, 10.0, 10.0, 400
    rng = np.random.default_rng(3)
    t = np.arange(int(T * f) + 1) / f
    logs = []
    for _ in range(runs):
        noise = rng.normal(0.0, sigma, len(t))
        meta = {"format_version": 1, "sensors": {"odometry": {"noise": {"v_std_m_s": sigma}}}}
        odo = pd.DataFrame({"t": t, "v": 0.2 + noise, "omega": np.zeros(len(t))})
        logs.append(Log(meta, {"odometry": odo}))
    out = run_logs(logs, pose0=np.zeros(3), history=False)
    p_xx = out["P"][:, 0, 0]
    assert np.allclose(p_xx, P0_XY + per_second_var(sigma, f) * T, rtol=1e-9, atol=0)
    err = out["x"][:, 0] - 0.2 * T
    ratio = float(np.mean(err**2) / (per_second_var(sigma, f) * T))
    assert 0.8 < ratio < 1.2  # chi-square with 400 dof: +-17 % at three sigma


def test_rate_stated_in_meta_wins_over_the_measured_one():
    log = make_valid_log()
    log.meta["sensors"] = {"gyro": {"rate_hz": 40.0, "noise": {"noise_density_rad_s_rthz": 1e-3}}}
    assert make("ekf", log).params.gyro_sample_std_rad_s == pytest.approx(1e-3 * math.sqrt(40))
    del log.meta["sensors"]["gyro"]["rate_hz"]
    assert make("ekf", log).params.gyro_sample_std_rad_s == pytest.approx(1e-3 * math.sqrt(10))
    with pytest.raises(ValueError, match="rate_hz"):  # live, with no log to measure from
        EKF(meta=log.meta)


def test_stated_noise_wins_over_commands_and_variant_settings():
    meta = {
        "source": {"odometry_is_commands": True},
        "sensors": {"odometry": {"rate_hz": 20.0, "noise": {"v_std_m_s": 0.1}},
                    "camera": {"noise": {"range_rel_std": 0.01}}},
    }  # fmt: skip
    p = make("ekf_scale", Log(meta, make_valid_log().streams)).params
    assert p.travel_var_m2_per_m == 0.0 and p.travel_var_m2_per_s == pytest.approx(0.1**2 / 20)
    assert p.command_lateral_var_m2_per_m == p.lateral_var_m2_per_m  # commands' lateral kept
    assert p.landmark_range_rel == 0.01 and p.landmark_range_std_m == 0.0
    assert p.fix_var_factor == 4.0  # not a noise of the sensor: the variant's own setting


def test_motion_noise_is_read_from_the_sensor_that_states_it():
    # a simulated log's wheels sensor states its rate only; the odometry's noise is stated
    meta = {"sensors": {"wheels": {"rate_hz": 10.0}, "odometry": {"noise": {"v_std_m_s": 0.1}}}}
    log = make_valid_log()  # odometry at 10 Hz
    p = make("ekf", Log(meta, log.streams)).params
    assert p.travel_var_m2_per_s == pytest.approx(0.1**2 / 10.0)
    assert streams_without_noise(meta, ["odometry", "gyro", "ground_truth"]) == ["gyro"]


def test_beacon_growth_is_kept_only_when_stated():
    stated = {"sensors": {"beacon": {"noise": {"xy_std_m": 0.05, "theta_growth_rad_per_m2": 0.2}}}}
    b = resolve(stated, EKFParams()).beacon
    assert (b.xy_std_m, b.xy_growth_m_per_m2) == (0.05, 0.0)
    assert b.theta_std_rad == EKFParams().beacon.theta_std_rad and b.theta_growth_rad_per_m2 == 0.2


# --------------------------------------------------------------------------- mounts


def test_custom_named_landmark_sensor_gets_its_mount():
    # A laser 0.3 m ahead of the axle sees a landmark at (1.3, 0) 1.0 m dead ahead.
    mount = {"x_m": 0.3, "y_m": 0.0, "theta_rad": 0.0}
    streams = {
        "odometry": pd.DataFrame({"t": [0.0, 0.1], "v": [0.0, 0.0], "omega": [0.0, 0.0]}),
        "landmarks": pd.DataFrame({"landmark_id": [1], "x": [1.3], "y": [0.0]}),
        "landmark_obs": pd.DataFrame(
            {"t": [0.0], "landmark_id": [1], "range": [1.0], "bearing": [0.0]}
        ),
    }
    named = Log({"sensors": {"laser": {"stream": "landmark_obs", "mount": mount}}}, streams)
    bare = Log({}, streams)
    for method in ("ekf", "ukf", "pf", "ekf_scale"):
        assert make(method, named).landmark_mount == (0.3, 0.0, 0.0)
    assert named.mount("landmark_obs").x_m == 0.3
    nis = {}
    for name, log in (("named", named), ("bare", bare)):
        est = make("ekf", log)
        est.start(0.0, np.zeros(3))
        est.on_landmark_obs(0.0, log.landmark_obs.iloc[0].to_dict())
        nis[name] = est.nis_log[-1][2]
    assert nis["named"] < 1e-12  # the sighting is exactly what the mounted laser sees
    assert nis["bare"] > 1.0  # without the mount the range is 0.3 m off


def test_legacy_and_custom_names_give_the_same_estimate():
    log = make_valid_log()
    mount = {"x_m": 0.1, "y_m": 0.05, "theta_rad": 0.1}
    legacy = Log({**log.meta, "sensors": {"camera": {"mount": mount}}}, log.streams)
    custom = Log({**log.meta, "sensors": {"cam0": {"stream": "landmark_obs", "mount": mount}}},
                 log.streams)  # fmt: skip
    from indoorloc.fusion import localize

    a, b = localize(legacy, "ekf"), localize(custom, "ekf")
    assert np.array_equal(a.to_numpy(), b.to_numpy())


def test_one_mount_lookup_prefers_the_stream_name_then_legacy_then_custom():
    at = [{"x_m": x, "y_m": 0.0, "theta_rad": 0.0} for x in (1.0, 2.0, 3.0)]
    meta = {"sensors": {"ns2": {"stream": "beacon", "mount": at[2]}, "northstar": {"mount": at[1]}}}
    assert sensor_mount(meta, "beacon")[0] == 2.0
    assert sensor_mount(meta, "northstar")[0] == 2.0
    meta["sensors"]["beacon"] = {"mount": at[0]}
    assert sensor_mount(meta, "beacon")[0] == 1.0
    assert sensor_mount(meta, "gyro") == (0.0, 0.0, 0.0)
    meta["sensors"]["ns2"]["params"] = {"latency_s": 0.2}
    assert sensor_param(meta, "beacon", "latency_s", 0.0) == 0.2
    assert make("ekf", Log(meta, make_valid_log().streams)).beacon_latency_s == 0.2


# --------------------------------------------------------------------------- validate


def _written(tmp_path, sensors: dict):
    log = make_valid_log()
    log.meta["sensors"] = sensors
    return write_log(log, tmp_path / "log")


def test_unknown_key_warns_with_a_suggestion_and_does_not_fail(tmp_path):
    path = _written(
        tmp_path,
        {"laser": {"stream": "landmark_obs", "mount": ZERO, "noise": {"range_sdt_m": 0.03}},
         "gyro": {"rate_hz": 50.0, "sampling_mode": "instant"}},
    )  # fmt: skip
    _, problems = check_log(path)
    assert problems and all(p.warning for p in problems)
    text = "\n".join(str(p) for p in problems)
    assert "sensors.laser.noise.range_sdt_m" in text and "did you mean 'range_std_m'" in text
    assert "sensors.gyro.sampling_mode" in text and "did you mean 'sampling'" in text
    assert any(p.file == "meta.toml" and p.line is not None for p in problems)
    read_log(path)  # warnings do not stop a reader
    cli = subprocess.run(
        [sys.executable, "-m", "indoorloc", "validate", str(path)], capture_output=True, text=True
    )
    assert cli.returncode == 0 and "warning" in cli.stderr and "range_std_m" in cli.stderr


def test_noise_key_of_another_sensor_kind_warns(tmp_path):
    path = _written(tmp_path, {"gyro": {"noise": {"range_std_m": 0.1}}})
    (p,) = check_log(path)[1]
    assert p.warning and "unknown noise key for a gyro sensor" in p.message


def test_sensor_whose_stream_the_log_lacks_warns(tmp_path):
    path = _written(
        tmp_path,
        {"wheels": {"mount": ZERO}, "sonar": {"logged": False}, "imu": {"mount": ZERO}},
    )
    problems = check_log(path)[1]
    fields = {p.field: p for p in problems}
    assert all(p.warning for p in problems)
    assert "wheels.csv missing" in fields["sensors.wheels"].message
    assert "which stream" in fields["sensors.imu"].message
    assert "sensors.sonar" not in fields  # logged = false: not in the log by design


def test_bad_noise_values_are_errors(tmp_path):
    path = _written(tmp_path, {"beacon": {"noise": {"xy_std_m": -0.1, "theta_std_rad": "high"}}})
    problems = [p for p in check_log(path)[1] if not p.warning]
    assert {p.field for p in problems} == {
        "sensors.beacon.noise.xy_std_m",
        "sensors.beacon.noise.theta_std_rad",
    }


def test_simulated_and_sample_logs_validate_without_warnings():
    from pathlib import Path

    sample = Path(__file__).parents[1] / "data" / "demo_pybullet_seed0"
    assert check_log(sample)[1] == []


# --------------------------------------------------------------------------- the appendix


def test_appendix_lists_every_key_with_the_estimators_defaults():
    table = sensors_markdown()
    for key in SENSOR_KEYS:
        assert f"{key.name}` |" in table
    p = EKFParams()
    assert f"`EKFParams.landmark_range_std_m` = {p.landmark_range_std_m:.4g}" in table
    assert f"`BeaconNoise.xy_std_m` = {p.beacon.xy_std_m:.4g}" in table


def test_a_bad_stated_value_is_a_clear_error():
    meta = {"sensors": {"laser": {"stream": "landmark_obs", "noise": {"range_std_m": "3 cm"}}}}
    with pytest.raises(ValueError, match=r"sensors\.laser\.noise\.range_std_m: must be a number"):
        EKF(meta=meta)


def test_stated_noise_reads_only_known_keys_of_the_stream():
    meta = {"sensors": {"laser": {"stream": "landmark_obs",
                                  "noise": {"range_std_m": 0.03, "xy_std_m": 1.0}}}}  # fmt: skip
    assert stated_noise(meta, "landmark_obs") == {"range_std_m": 0.03}
    assert replace(EKFParams(), landmark_range_std_m=0.03, landmark_range_rel=0.0) == resolve(
        meta, EKFParams()
    )


@pytest.mark.slow
def test_stated_landmark_noise_makes_the_filter_consistent():
    # A log whose landmark sensor is three times noisier than EKFParams assumes: silent,
    # the EKF is overconfident (NEES far above 3); told in meta.toml, it is consistent.
    from indoorloc.evaluation import associate, nees
    from indoorloc.experiments.consistent_filter import MatchedConfig, matched_log
    from indoorloc.fusion import localize

    bearing = math.radians(6.0)
    truth = replace(EKFParams(), landmark_range_std_m=0.15, landmark_range_rel=0.0,
                    landmark_bearing_std_rad=bearing)  # fmt: skip
    cfg = MatchedConfig(duration_s=120.0, beacon_period_s=0.0, landmark_period_s=0.2)
    log = matched_log(np.random.default_rng(0), cfg, truth)
    sensors = {k: dict(v) for k, v in log.meta["sensors"].items()}
    sensors["landmark_obs"]["noise"] = {"range_std_m": 0.15, "bearing_std_rad": bearing}
    told = Log({**log.meta, "sensors": sensors}, log.streams)
    score = {
        name: float(np.mean(nees(associate(lg.ground_truth, localize(lg, "ekf")))))
        for name, lg in (("silent", log), ("told", told))
    }
    assert score["silent"] > 8.0
    assert 1.5 < score["told"] < 4.5
